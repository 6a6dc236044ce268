//! The 22 joint degrees of freedom: where each joint is, its axes, infant ranges of motion and
//! passive viscoelasticity.
//!
//! | joint | DOF | kind |
//! |---|---|---|
//! | thoracic (abdomen-chest), lumbar (pelvis-abdomen) | 3 + 3 | ball |
//! | shoulders | 3 + 3 | ball |
//! | elbows | 1 + 1 | hinge |
//! | hips | 3 + 3 | ball |
//! | knees | 1 + 1 | hinge |
//!
//! The neck, wrists and ankles are fixed (their segments share a link, see
//! [`super::segments`]). Ball joints are limited about the parent's axes at the neutral pose
//! (build frame: x cranial, y anterior when supine, z the infant's left); hinges about their
//! axis, positive = flexion.
//!
//! Ranges of motion (relative to the neutral pose, which is itself flexed) follow infant data
//! where it exists and are kept inside the span where every muscle keeps a positive moment arm
//! (+-75 degrees from neutral, see [`super::muscles`]):
//! - hips and knees of young infants are flexed at rest and lack full extension (physiological
//!   flexion: Waugh, Minkes & Parker 1983, "Measurement of selected hip, knee, and ankle joint
//!   motions in newborns", Pediatrics 72: a hip-extension deficit of about 30 and a knee
//!   deficit of about 20 degrees at birth, shrinking over the first months); hip flexion reaches
//!   about 140 degrees;
//! - the elbow flexes to about 145 degrees and the infant's elbow lacks a few degrees of full
//!   extension;
//! - the infant spine is very mobile; the trunk's total twist (thoracic + lumbar) is +-40
//!   degrees, lateral bend +-31 degrees.
//!
//! Passive stiffness and damping come from an infant model's joint springs ([`stiffness_5mo`]);
//! they scale with body mass x stature, like the torques.

use super::segments::{Landmarks, link, mirror, neutral};
use rapier3d::prelude::Vector;

/// How a joint moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointKind {
    /// Three rotational DOF about the parent's neutral x, y, z axes, each limited to
    /// `limits[i]` = [lower, upper] rad from the neutral pose.
    Ball {
        /// [lower, upper] rad about x, y, z.
        limits: [[f32; 2]; 3],
    },
    /// One rotational DOF about `axis` (unit, parent frame at neutral), positive = flexion,
    /// limited to [lower, upper] rad from the neutral pose.
    Hinge {
        /// Rotation axis, unit.
        axis: Vector,
        /// [lower, upper] rad from neutral.
        limits: [f32; 2],
    },
}

impl JointKind {
    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        match self {
            JointKind::Ball { .. } => 3,
            JointKind::Hinge { .. } => 1,
        }
    }
}

/// One joint between two links.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Name, e.g. "left hip".
    pub name: String,
    /// Proximal link index ([`link`]).
    pub parent: usize,
    /// Distal link index.
    pub child: usize,
    /// Joint centre in the build frame at the neutral pose, m.
    pub anchor: Vector,
    /// Axes and limits.
    pub kind: JointKind,
    /// Unit direction of the child segment from the joint at neutral (the bone axis).
    pub child_dir: Vector,
    /// Unit direction perpendicular to `child_dir` that names the primary bending action:
    /// a muscle on this side flexes the joint (trunk: anterior; shoulder: anterior; hip:
    /// cranial; hinges: the flexion side).
    pub flexion_side: Vector,
    /// Names of the DOF in order (x, y, z for ball joints).
    pub dof_names: Vec<String>,
    /// Passive rotational stiffness towards the neutral pose, N m/rad (each DOF).
    pub stiffness: f32,
    /// Passive rotational damping, N m s/rad (each DOF).
    pub damping: f32,
}

/// Passive stiffness at 5 months, N m/rad, per joint family (each DOF of the joint).
///
/// Taken from MIMo, the multi-modal infant model of Mattern, Schumacher, Triesch et al.
/// ("MIMo: A Multi-Modal Infant Model for Studying Cognitive Development", IEEE TCDS 2024;
/// `mimoEnv/assets/mimo/MIMo_model.xml`, an 18-month-old of 78 cm and 10.9 kg), whose joint
/// springs stand for the whole passive and tonic resistance of the joint: per joint the mean
/// over its DOF (trunk 2.34: lean 3.38, twist 1.45, bend 2.20; hip 2.46: 1.72, 3.51, 2.16; knee
/// 1.63; shoulder 0.107: 0.09, 0.11, 0.12; elbow 0.13) times about 0.57, which is 5 months'
/// mass x stature over MIMo's (4.34 / 8.48 = 0.51) rounded up to the values the ensemble
/// screening used (BENCHMARKS.md, "Issue 13"). Ten to forty times the earlier table
/// (0.018-0.09 N m/rad): with those, limbs flopped between their limits, a fallen leg's
/// gravity torque (about 0.7 N m) beat the hip spring, the body relaxed over 3-8 s and rested
/// half-way through its rolls. Stiff joints couple the limbs to the trunk, so the limbs' random
/// torques roll the body, and a limb no longer props it in a posture that is not a state.
pub mod stiffness_5mo {
    /// Thoracic and lumbar, each DOF.
    pub const TRUNK: f32 = 1.3;
    /// Shoulder.
    pub const SHOULDER: f32 = 0.06;
    /// Elbow.
    pub const ELBOW: f32 = 0.08;
    /// Hip.
    pub const HIP: f32 = 1.4;
    /// Knee.
    pub const KNEE: f32 = 1.0;
}

/// Damping as a fraction of stiffness, s: 0.3 s, MIMo's trunk and knee ratio (damping over
/// stiffness 0.20-0.38 s; its hips 0.35-0.74 s, shoulders and elbows 0.55-0.9 s). In the
/// screening 0.1 s rolled a quarter as often and 0.6 s half as often (BENCHMARKS.md).
pub const DAMPING_TIME_S: f32 = 0.3;

/// Builds the joint table. `torque_scale` is body mass x stature relative to 5 months (the
/// passive stiffness scales like torques).
pub fn build_joints(l: &Landmarks, torque_scale: f32) -> Vec<Joint> {
    let deg = |d: f32| d.to_radians();
    let mk = |name: String,
              parent: usize,
              child: usize,
              anchor: Vector,
              kind: JointKind,
              child_dir: Vector,
              flexion_side: Vector,
              dof_names: Vec<String>,
              k5: f32| {
        let stiffness = k5 * torque_scale;
        Joint {
            name,
            parent,
            child,
            anchor,
            kind,
            child_dir,
            flexion_side,
            dof_names,
            stiffness,
            damping: stiffness * DAMPING_TIME_S,
        }
    };
    let trunk_dofs = |n: &str| {
        vec![
            format!("{n} axial rotation (about x; + to the left)"),
            format!("{n} lateral bend (about y; + to the right)"),
            format!("{n} flexion (about z; + flexion)"),
        ]
    };
    let mut joints = vec![
        mk(
            "lumbar".into(),
            link::PELVIS,
            link::ABDOMEN,
            l.lumbar,
            JointKind::Ball {
                limits: [[deg(-20.0), deg(20.0)], [deg(-17.0), deg(17.0)], [deg(-17.0), deg(25.0)]],
            },
            Vector::X,
            Vector::Y,
            trunk_dofs("lumbar"),
            stiffness_5mo::TRUNK,
        ),
        mk(
            "thoracic".into(),
            link::ABDOMEN,
            link::CHEST,
            l.thoracic,
            JointKind::Ball {
                limits: [[deg(-20.0), deg(20.0)], [deg(-14.0), deg(14.0)], [deg(-14.0), deg(20.0)]],
            },
            Vector::X,
            Vector::Y,
            trunk_dofs("thoracic"),
            stiffness_5mo::TRUNK,
        ),
    ];
    for (side, name, ua, fa) in [
        (1.0f32, "left", link::UPPER_ARM_L, link::FOREARM_L),
        (-1.0, "right", link::UPPER_ARM_R, link::FOREARM_R),
    ] {
        let shoulder = mirror(l.shoulder_l, side);
        let elbow = mirror(l.elbow_l, side);
        let d_ua = mirror(neutral::upper_arm(), side);
        let d_fa = mirror(neutral::forearm(), side);
        // Shoulder flexion side: anterior (+y) made perpendicular to the arm.
        let front = (Vector::Y - d_ua * d_ua.dot(Vector::Y)).normalize();
        joints.push(mk(
            format!("{name} shoulder"),
            link::CHEST,
            ua,
            shoulder,
            JointKind::Ball {
                limits: [[deg(-70.0), deg(70.0)], [deg(-70.0), deg(70.0)], [deg(-45.0), deg(45.0)]],
            },
            d_ua,
            front,
            vec![
                format!("{name} shoulder about x (cranial axis)"),
                format!("{name} shoulder about y (anterior axis)"),
                format!("{name} shoulder about z (lateral axis)"),
            ],
            stiffness_5mo::SHOULDER,
        ));
        let f0 = d_ua.dot(d_fa).clamp(-1.0, 1.0).acos();
        // Hinge axis such that positive rotation bends the forearm further from the upper
        // arm's line: d_ua x d_fa.
        let axis = d_ua.cross(d_fa).normalize();
        joints.push(mk(
            format!("{name} elbow"),
            ua,
            fa,
            elbow,
            JointKind::Hinge { axis, limits: [deg(10.0) - f0, deg(145.0) - f0] },
            d_fa,
            axis.cross(d_fa).normalize(),
            vec![format!("{name} elbow flexion")],
            stiffness_5mo::ELBOW,
        ));
    }
    for (side, name, th, sh) in [
        (1.0f32, "left", link::THIGH_L, link::SHANK_L),
        (-1.0, "right", link::THIGH_R, link::SHANK_R),
    ] {
        let hip = mirror(l.hip_l, side);
        let knee = mirror(l.knee_l, side);
        let d_th = mirror(neutral::thigh(), side);
        let d_sh = mirror(neutral::shank(), side);
        // Hip flexion side: cranial (+x) made perpendicular to the thigh.
        let cranial = (Vector::X - d_th * d_th.dot(Vector::X)).normalize();
        joints.push(mk(
            format!("{name} hip"),
            link::PELVIS,
            th,
            hip,
            JointKind::Ball {
                limits: [[deg(-35.0), deg(35.0)], [deg(-45.0), deg(45.0)], [deg(-60.0), deg(60.0)]],
            },
            d_th,
            cranial,
            vec![
                format!("{name} hip about x (cranial axis)"),
                format!("{name} hip about y (anterior axis)"),
                format!("{name} hip about z (lateral axis)"),
            ],
            stiffness_5mo::HIP,
        ));
        let g0 = d_th.dot(d_sh).clamp(-1.0, 1.0).acos();
        let axis = d_th.cross(d_sh).normalize();
        joints.push(mk(
            format!("{name} knee"),
            th,
            sh,
            knee,
            JointKind::Hinge { axis, limits: [deg(15.0) - g0, deg(150.0) - g0] },
            d_sh,
            axis.cross(d_sh).normalize(),
            vec![format!("{name} knee flexion")],
            stiffness_5mo::KNEE,
        ));
    }
    joints
}

/// Total degrees of freedom of a joint table.
pub fn total_dof(joints: &[Joint]) -> usize {
    joints.iter().map(|j| j.kind.dof()).sum()
}
