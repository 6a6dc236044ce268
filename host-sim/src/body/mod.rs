//! The infant body: segments, joints and muscles of a 0-12-month-old, built from code.
//!
//! - [`anthropometry`]: stature, mass and segment dimensions by age (WHO growth standards
//!   scaled to the paper's 5-month model, AnthroKids proportions, Sun & Jensen 1994 masses);
//! - [`segments`]: the shapes (spheres and capsules) and the rigid links carrying them;
//! - [`joints`]: the 22 degrees of freedom, their ranges and passive viscoelasticity;
//! - [`muscles`]: the 146 Hill-type muscles;
//! - [`mjcf`]: the same body as a MuJoCo model (MJCF), for running it side by side.
//!
//! [`Body::new`] assembles them for one age; [`crate::plant::InfantPlant`] puts the result in a
//! rapier world.
//!
//! ## What mattered for rolling over
//! The facts gathered with the crude probe (docs/DESIGN.md, "The infant body") carried over; with Hill muscles on
//! lines some new ones appeared. In the order they were found:
//! - **Trunk shape.** A flat-sided trunk (four corner capsules per trunk segment, a
//!   rounded-rectangle section about 13 cm deep x 14 cm wide at 5 months): back, front and
//!   both sides are faces the body can rest on, which gives the theta density its several
//!   peaks.
//! - **Limb roots inside the trunk outline** (shoulders 1 cm inside the chest's side, hips
//!   3.5 cm from the midline) and a **flexed-hip, legs-up neutral**.
//! - **Muscle geometry that neither parks, stiffens nor buckles** (see [`muscles`]): equal
//!   agonist/antagonist moment arms at neutral and mirrored sides, so the resting command
//!   gives no net torque; and origins set back `rho^2 / L_i` behind the joint so that
//!   co-contraction adds no geometric stiffness. With origins at the joint level the
//!   co-contraction stiffness (about 0.3 N m/rad at the hip at the mean command) kept every
//!   run within 60 degrees of supine, whatever the strength up to 3x.
//! - **Strength sized for the averaging of many muscles.** Each action is shared by two to
//!   four independently driven muscles, so the summed torque fluctuates about 1/sqrt(n) as
//!   much as one actuator of the same peak. At the probe's peak torques the body only rocked
//!   (theta within 110-250 degrees); at the table's values ([`muscles::peak_torque_5mo`]:
//!   hips and trunk 7.5-10, shoulders 6, knees 5, elbows 3 N m per action) it rolls. Knee and
//!   elbow stay single-digit.
//! - **Passive joints from an infant model, stiff enough to couple limbs to the trunk**
//!   ([`joints::stiffness_5mo`]: MIMo's joint springs scaled to 5 months, 0.06-1.4 N m/rad,
//!   damping 0.3 s of stiffness). The earlier table (0.02-0.09 N m/rad) let limbs flop between
//!   their limits and a fallen leg prop the body half-way through a roll (issue 13: 26
//!   successes in 3000 s, median transit 119 ticks); with these, and the rounder trunk corners
//!   of [`segments::TRUNK_CORNER_FRACTION`], the same random walk rolls several times as
//!   often and completes its rolls (BENCHMARKS.md, "Issue 13").
//! - **Joint limits that hold.** With rapier's default corrective velocity (3 rad/s) fast
//!   limbs passed their limits by up to a radian; [`crate::plant::MAX_CORRECTIVE_VELOCITY`]
//!   fixes that (and the rolling statistics survived it).
//! - **Friction about 0.8** ([`FLOOR_FRICTION`]).
//!
//! What the body does is judged by an ensemble of seeds, never by one seed's bits (the body is
//! chaotic): `scripts/ensemble.py` prints, per seed and pooled, the density's peaks, the
//! stable states, the transitions and their transit times; BENCHMARKS.md ("Issue 13") keeps
//! the tables of every body change.

pub mod anthropometry;
pub mod joints;
pub mod mjcf;
pub mod muscles;
pub mod segments;

use anthropometry::{AgeOutOfRange, Anthropometry, PAPER_MASS_KG, PAPER_STATURE_M};
use joints::{Joint, JointKind};
use muscles::{MUSCLE_COUNT, Muscle};
use rapier3d::prelude::Vector;
use segments::{Landmarks, Link};

/// Coulomb friction coefficient between the body and the floor (and between segments): 0.8,
/// skin on a blanket or mat. The probe (docs/DESIGN.md, "The infant body"): 0.8 rolled; 1.5 suppressed rolling (the body sticks
/// and pivots instead of rolling over its side).
pub const FLOOR_FRICTION: f32 = 0.8;

/// Everything a body is built from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyParams {
    /// Age in months, [0, 12].
    pub age_months: f32,
    /// Factor on every muscle's maximum force (1 = the table of [`muscles::peak_torque_5mo`],
    /// scaled with age).
    pub strength: f32,
    /// Friction coefficient of every segment.
    pub friction: f32,
}

impl BodyParams {
    /// The paper's model at `age_months`, with the default strength and friction.
    pub fn at_age(age_months: f32) -> Self {
        Self { age_months, strength: 1.0, friction: FLOOR_FRICTION }
    }
}

/// Why a body could not be built.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyError {
    /// The age is outside [0, 12] months.
    Age(AgeOutOfRange),
    /// A parameter is not finite or out of its range.
    Param(&'static str),
    /// The generated muscle table is inconsistent (a bug in the tables, caught at build).
    Table(String),
}

impl std::fmt::Display for BodyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BodyError::Age(e) => write!(f, "{e}"),
            BodyError::Param(p) => write!(f, "invalid body parameter: {p}"),
            BodyError::Table(t) => write!(f, "inconsistent body table: {t}"),
        }
    }
}

impl std::error::Error for BodyError {}

/// The assembled infant at the neutral (build) pose.
#[derive(Clone, Debug)]
pub struct Body {
    /// The parameters it was built from.
    pub params: BodyParams,
    /// Size and segment dimensions.
    pub anthropometry: Anthropometry,
    /// Rigid links (see [`segments::link`] for the indices).
    pub links: Vec<Link>,
    /// Joint table.
    pub joints: Vec<Joint>,
    /// Muscle table, [`MUSCLE_COUNT`] entries, the order of the controller's commands.
    pub muscles: Vec<Muscle>,
    /// Landmarks at the neutral pose.
    pub landmarks: Landmarks,
}

/// Peak torques a joint DOF can produce at full activation (optimal length, isometric), N m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeakTorque {
    /// About the DOF's positive direction.
    pub positive: f32,
    /// About its negative direction (a positive number).
    pub negative: f32,
}

impl Body {
    /// Builds the body.
    pub fn new(params: BodyParams) -> Result<Self, BodyError> {
        let a = Anthropometry::at_age(params.age_months).map_err(BodyError::Age)?;
        if !(params.strength.is_finite() && params.strength > 0.0 && params.strength <= 10.0) {
            return Err(BodyError::Param("strength must be in (0, 10]"));
        }
        if !(params.friction.is_finite() && (0.0..=5.0).contains(&params.friction)) {
            return Err(BodyError::Param("friction must be in [0, 5]"));
        }
        let length_scale = a.stature / PAPER_STATURE_M;
        let torque_scale = length_scale * a.mass / PAPER_MASS_KG;
        let (links, landmarks) = segments::build_links(&a);
        let joints = joints::build_joints(&landmarks, torque_scale);
        let muscles =
            muscles::build_muscles(&links, &joints, length_scale, torque_scale, params.strength);
        if muscles.len() != MUSCLE_COUNT {
            return Err(BodyError::Table(format!(
                "{} muscles generated, the controller drives {MUSCLE_COUNT}",
                muscles.len()
            )));
        }
        // A minimum moment arm of 1 mm: a muscle with less would need an absurd force for its
        // share of the torque (a geometry bug, not a body).
        if let Some(m) = muscles.iter().find(|m| !(m.moment_arm > 1e-3 && m.fmax.is_finite())) {
            return Err(BodyError::Table(format!(
                "muscle '{}' has moment arm {} m at neutral",
                m.name, m.moment_arm
            )));
        }
        Ok(Self { params, anthropometry: a, links, joints, muscles, landmarks })
    }

    /// Total mass of the links, kg.
    pub fn mass(&self) -> f32 {
        self.links.iter().map(|l| l.mass()).sum()
    }

    /// Crown-heel length of the model with the legs extended along the trunk, m: the head's
    /// vertex to the head centre, down the trunk joints to the hip line, then the thigh, shank
    /// and heel lengths measured between the model's own joint centres.
    pub fn crown_heel_length(&self) -> f32 {
        let a = &self.anthropometry;
        let lm = &self.landmarks;
        let vertex = lm.head.x + a.head_radius;
        let hip_line = lm.hip_l.x;
        let thigh = (lm.knee_l - lm.hip_l).length();
        let ankle_to_knee = a.shank;
        (vertex - hip_line) + thigh + ankle_to_knee + a.heel
    }

    /// Degrees of freedom of the joint table.
    pub fn dof(&self) -> usize {
        joints::total_dof(&self.joints)
    }

    /// The DOF axes of joint `j` in the build frame (ball: x, y, z; hinge: its axis).
    pub fn dof_axes(joint: &Joint) -> Vec<Vector> {
        match joint.kind {
            JointKind::Ball { .. } => vec![Vector::X, Vector::Y, Vector::Z],
            JointKind::Hinge { axis, .. } => vec![axis],
        }
    }

    /// Peak torques of every DOF of joint index `ji` at the neutral pose: for each direction
    /// the sum over the joint's muscles of `fmax` times their moment arm about that direction,
    /// counting the muscles that help.
    pub fn peak_torques(&self, ji: usize) -> Vec<PeakTorque> {
        let Some(j) = self.joints.get(ji) else { return Vec::new() };
        let axes = Self::dof_axes(j);
        let mut out = vec![PeakTorque { positive: 0.0, negative: 0.0 }; axes.len()];
        for m in self.muscles.iter().filter(|m| m.joint == ji) {
            let (o, i) = (m.origin(), m.insertion());
            let ow = o.point + self.links[o.link].origin;
            let iw = i.point + self.links[i.link].origin;
            for (k, axis) in axes.iter().enumerate() {
                let arm = muscles::line_moment_arm(ow, iw, j.anchor, *axis);
                if arm > 0.0 {
                    out[k].positive += m.fmax * arm;
                } else {
                    out[k].negative -= m.fmax * arm;
                }
            }
        }
        out
    }

    /// Net torque on each DOF of joint `ji` at the neutral pose when every muscle has the same
    /// activation (N m per unit activation): zero for a balanced musculature.
    pub fn uniform_activation_torque(&self, ji: usize) -> Vec<f32> {
        self.peak_torques(ji).iter().map(|p| p.positive - p.negative).collect()
    }
}

/// One segment shape placed in the world, for drawing.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedShape {
    /// Segment name.
    pub segment: String,
    /// Link index.
    pub link: usize,
    /// The shape in world coordinates, m.
    pub shape: segments::Shape,
}

impl Body {
    /// Link poses at the neutral (build) pose: identity rotations at the link origins.
    pub fn neutral_poses(&self) -> Vec<segments::LinkPose> {
        self.links
            .iter()
            .map(|l| segments::LinkPose {
                translation: [l.origin.x, l.origin.y, l.origin.z],
                rotation: [0.0, 0.0, 0.0, 1.0],
            })
            .collect()
    }

    /// Every segment shape placed at `poses` (one per link, in link order).
    pub fn placed_shapes(&self, poses: &[segments::LinkPose]) -> Vec<PlacedShape> {
        let mut out = Vec::new();
        for (li, (l, p)) in self.links.iter().zip(poses).enumerate() {
            for s in &l.segments {
                for sh in &s.shapes {
                    let shape = match *sh {
                        segments::Shape::Ball { center, radius } => {
                            segments::Shape::Ball { center: p.transform(center), radius }
                        }
                        segments::Shape::Capsule { a, b, radius } => segments::Shape::Capsule {
                            a: p.transform(a),
                            b: p.transform(b),
                            radius,
                        },
                    };
                    out.push(PlacedShape { segment: s.name.clone(), link: li, shape });
                }
            }
        }
        out
    }
}
