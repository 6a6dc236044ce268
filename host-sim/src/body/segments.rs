//! The body's segments (what collides, what weighs) and the rigid links that carry them.
//!
//! Build frame (world, metres): y up (the floor is y = 0), x cranial, z the infant's left, the
//! infant lying supine along x with the hip-joint line at x = 0. Every link is created with the
//! identity rotation, so a link's local axes are these world axes in the neutral pose.
//!
//! A *link* is one rigid body. Segments joined by a fixed joint share a link: the head rides
//! on the chest (the neck is fixed, as in the paper: "the neck joint is fixed"), each hand on
//! its forearm and each foot on its shank (wrist and ankle are not among the 22 degrees of
//! freedom). Fusing them is the exact form of a fixed joint and saves the solver four
//! constraints per tick.

use super::anthropometry::Anthropometry;
use rapier3d::prelude::Vector;

/// A collision shape in link coordinates (relative to the link's origin), metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A sphere.
    Ball {
        /// Centre.
        center: Vector,
        /// Radius.
        radius: f32,
    },
    /// A capsule: the points within `radius` of the segment from `a` to `b`.
    Capsule {
        /// One end of the axis.
        a: Vector,
        /// The other end of the axis.
        b: Vector,
        /// Radius.
        radius: f32,
    },
}

/// How a segment's mass is distributed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MassModel {
    /// Uniform density over the segment's shapes (rapier computes the inertia).
    Shapes,
    /// A solid box of these full extents (x, y, z) centred at `center`: the trunk, whose
    /// collision outline is four corner capsules around a body of uniform density.
    SolidBox {
        /// Centre of mass in link coordinates.
        center: Vector,
        /// Full extents along x, y, z.
        extents: Vector,
    },
}

/// One anatomical segment: a name, its shapes and its mass.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Name, e.g. "left thigh".
    pub name: String,
    /// Collision shapes, link coordinates.
    pub shapes: Vec<Shape>,
    /// Mass, kg.
    pub mass: f32,
    /// Mass distribution.
    pub mass_model: MassModel,
}

/// One rigid body of the simulation, carrying one or more segments.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// Name (the main segment's).
    pub name: String,
    /// Origin in the build frame at the neutral pose, m.
    pub origin: Vector,
    /// The segments it carries.
    pub segments: Vec<Segment>,
}

impl Link {
    /// Total mass, kg.
    pub fn mass(&self) -> f32 {
        self.segments.iter().map(|s| s.mass).sum()
    }
}

/// The pose of one link: translation (m) and rotation (unit quaternion x, y, z, w), world
/// frame (y up, the floor at y = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkPose {
    /// Translation of the link origin, m.
    pub translation: [f32; 3],
    /// Rotation as a unit quaternion [x, y, z, w].
    pub rotation: [f32; 4],
}

impl LinkPose {
    /// Maps a point from link coordinates to the world.
    pub fn transform(&self, p: Vector) -> Vector {
        let [x, y, z, w] = self.rotation;
        let q = rapier3d::prelude::Rotation::from_xyzw(x, y, z, w);
        q * p + Vector::from(self.translation)
    }
}

/// Link indices, in build order. The plant and the joint and muscle tables refer to links by
/// these.
pub mod link {
    /// Pelvis (the root of the tree).
    pub const PELVIS: usize = 0;
    /// Abdomen.
    pub const ABDOMEN: usize = 1;
    /// Chest with the head (neck fixed).
    pub const CHEST: usize = 2;
    /// Left upper arm.
    pub const UPPER_ARM_L: usize = 3;
    /// Left forearm with the hand.
    pub const FOREARM_L: usize = 4;
    /// Right upper arm.
    pub const UPPER_ARM_R: usize = 5;
    /// Right forearm with the hand.
    pub const FOREARM_R: usize = 6;
    /// Left thigh.
    pub const THIGH_L: usize = 7;
    /// Left shank with the foot.
    pub const SHANK_L: usize = 8;
    /// Right thigh.
    pub const THIGH_R: usize = 9;
    /// Right shank with the foot.
    pub const SHANK_R: usize = 10;
    /// Number of links.
    pub const COUNT: usize = 11;
}

/// Gap between a resting shape and the floor at build time, m: the body is dropped from 2 mm
/// so that no contact starts in penetration.
pub const DROP_GAP: f32 = 0.002;

/// The neutral-pose directions of the limb bones (unit vectors for the left side; the right
/// side mirrors z). They make the resting posture of a supine 5-month-old: arms out to the
/// side and slightly down, elbows bent with the hands towards the head, hips flexed about 75
/// degrees and slightly abducted, knees bent about 90 degrees with the feet lifted. The flexed-hip
/// neutral matters for rolling (docs/DESIGN.md, "The infant body"): with straight legs the pelvis has no lever to
/// start a roll.
pub mod neutral {
    use rapier3d::prelude::Vector;
    /// Upper arm: lateral, a little caudal and posterior.
    pub fn upper_arm() -> Vector {
        Vector::new(-0.2, -0.2, 1.0).normalize()
    }
    /// Forearm: cranial and lateral (elbow bent about 110 degrees from straight).
    pub fn forearm() -> Vector {
        Vector::new(0.85, 0.0, 0.45).normalize()
    }
    /// Thigh: up (hip flexed), a little caudal and lateral.
    pub fn thigh() -> Vector {
        Vector::new(-0.26, 0.95, 0.18).normalize()
    }
    /// Shank: caudal and a little down and medial (knee flexed about 90 degrees, the feet
    /// lifted, the "legs up" posture of a supine 5-month-old).
    pub fn shank() -> Vector {
        Vector::new(-0.96, -0.26, -0.08).normalize()
    }
    /// Foot: from the ankle towards the toes, perpendicular to the shank (ankle at 90 degrees).
    pub fn foot() -> Vector {
        Vector::new(-0.26, 0.96, 0.0).normalize()
    }
}

/// Mirrors a left-side vector to the right side (z -> -z).
pub fn mirror(v: Vector, side: f32) -> Vector {
    Vector::new(v.x, v.y, v.z * side)
}

/// The trunk's cross-section corner radius as a fraction of its depth: 0.30, so the four
/// corner capsules leave flat faces about 40 % of the depth wide. Flat sides make side-lying a
/// resting posture (docs/DESIGN.md, "The infant body": round trunks made prone absorbing or side-lying a
/// pass-through); with the stiff joints of [`super::joints::stiffness_5mo`], 0.19 split each
/// side-lying rest into two close peaks (97 and 116, 245 and 262 degrees on seed 1) between
/// which most counted transitions were flips of a few degrees, 0.10 rolled a twentieth as
/// often, and 0.30 gave well-separated states without intermediate rests (BENCHMARKS.md,
/// "Issue 13").
pub const TRUNK_CORNER_FRACTION: f32 = 0.30;

/// Landmarks of the assembled body at the neutral pose, in the build frame, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landmarks {
    /// Lumbar joint (pelvis-abdomen).
    pub lumbar: Vector,
    /// Thoracic joint (abdomen-chest).
    pub thoracic: Vector,
    /// Head centre.
    pub head: Vector,
    /// Left shoulder.
    pub shoulder_l: Vector,
    /// Left elbow.
    pub elbow_l: Vector,
    /// Left hip.
    pub hip_l: Vector,
    /// Left knee.
    pub knee_l: Vector,
}

/// A trunk segment: four capsules along x at the corners of a rounded rectangle, mass as a
/// solid box of the outline.
fn trunk_segment(
    name: &str,
    x0: f32,
    x1: f32,
    breadth: f32,
    depth: f32,
    mass: f32,
    center_y: f32,
) -> Segment {
    let r = TRUNK_CORNER_FRACTION * depth;
    let (hy, hz) = (0.5 * depth - r, 0.5 * breadth - r);
    let mut shapes = Vec::with_capacity(4);
    for sy in [1.0f32, -1.0] {
        for sz in [1.0f32, -1.0] {
            let y = center_y + sy * hy;
            let z = sz * hz;
            shapes.push(Shape::Capsule {
                a: Vector::new(x0 + r, y, z),
                b: Vector::new(x1 - r, y, z),
                radius: r,
            });
        }
    }
    Segment {
        name: name.to_string(),
        shapes,
        mass,
        mass_model: MassModel::SolidBox {
            center: Vector::new(0.5 * (x0 + x1), center_y, 0.0),
            extents: Vector::new(x1 - x0, depth, breadth),
        },
    }
}

fn capsule_segment(name: &str, a: Vector, b: Vector, radius: f32, mass: f32) -> Segment {
    Segment {
        name: name.to_string(),
        shapes: vec![Shape::Capsule { a, b, radius }],
        mass,
        mass_model: MassModel::Shapes,
    }
}

/// Limb radii as fractions of stature (at 5 months, m): upper arm 0.023 (14.5 cm arm
/// circumference), forearm 0.020, hand 0.017, thigh 0.036 (23 cm), shank 0.028 (17.5 cm), foot
/// 0.020.
mod radius_fraction {
    pub const UPPER_ARM: f32 = 0.023 / 0.62;
    pub const FOREARM: f32 = 0.020 / 0.62;
    pub const HAND: f32 = 0.017 / 0.62;
    pub const THIGH: f32 = 0.036 / 0.62;
    pub const SHANK: f32 = 0.028 / 0.62;
    pub const FOOT: f32 = 0.020 / 0.62;
}

/// Builds the links of an infant of these dimensions. Link origins are the proximal joint
/// centres (the pelvis's is the hip-line centre); shapes are in link coordinates.
pub fn build_links(a: &Anthropometry) -> (Vec<Link>, Landmarks) {
    let k = a.stature / super::anthropometry::PAPER_STATURE_M;
    // Trunk: pelvis slightly smaller in section than the chest (probe: 0.9), each resting on
    // the floor.
    let pelvis_depth = 0.90 * a.trunk_depth;
    let pelvis_breadth = 0.95 * a.trunk_breadth;
    let abdomen_depth = 0.92 * a.trunk_depth;
    let abdomen_breadth = 0.95 * a.trunk_breadth;
    let y_pelvis = 0.5 * pelvis_depth + DROP_GAP;
    let y_abdomen = 0.5 * abdomen_depth + DROP_GAP;
    let y_chest = 0.5 * a.trunk_depth + DROP_GAP;
    // Small gaps between trunk segments so adjacent outlines do not overlap at rest.
    let seam = 0.004 * k;
    let x_lumbar = a.pelvis_length;
    let x_thoracic = x_lumbar + a.abdomen_length;
    let x_chest_top = x_thoracic + a.chest_length;
    // The buttocks reach behind the hip joints by 4.5 cm (about the thigh's radius).
    let x_pelvis_bottom = -0.045 * k;

    let lumbar = Vector::new(x_lumbar, y_abdomen, 0.0);
    let thoracic = Vector::new(x_thoracic, y_chest, 0.0);
    let origin_pelvis = Vector::new(0.0, y_pelvis, 0.0);
    let pelvis = Link {
        name: "pelvis".into(),
        origin: origin_pelvis,
        segments: vec![trunk_segment(
            "pelvis",
            x_pelvis_bottom,
            x_lumbar - 0.5 * seam,
            pelvis_breadth,
            pelvis_depth,
            a.pelvis_mass,
            y_pelvis,
        )],
    };
    let abdomen = Link {
        name: "abdomen".into(),
        origin: lumbar,
        segments: vec![trunk_segment(
            "abdomen",
            x_lumbar + 0.5 * seam,
            x_thoracic - 0.5 * seam,
            abdomen_breadth,
            abdomen_depth,
            a.abdomen_mass,
            y_abdomen,
        )],
    };
    let head_center = Vector::new(x_chest_top + a.neck, a.head_radius + DROP_GAP, 0.0);
    let chest = Link {
        name: "chest".into(),
        origin: thoracic,
        segments: vec![
            trunk_segment(
                "chest",
                x_thoracic + 0.5 * seam,
                x_chest_top,
                a.trunk_breadth,
                a.trunk_depth,
                a.chest_mass,
                y_chest,
            ),
            Segment {
                name: "head".into(),
                shapes: vec![Shape::Ball { center: head_center, radius: a.head_radius }],
                mass: a.head_mass,
                mass_model: MassModel::Shapes,
            },
        ],
    };
    let mut links = vec![pelvis, abdomen, chest];
    let mut landmarks = Landmarks {
        lumbar,
        thoracic,
        head: head_center,
        shoulder_l: Vector::ZERO,
        elbow_l: Vector::ZERO,
        hip_l: Vector::ZERO,
        knee_l: Vector::ZERO,
    };
    // Arms (left, then right), then legs, in the order of the `link` constants. The limb roots
    // sit inside the trunk outline (docs/DESIGN.md, "The infant body": otherwise the body balances on the lower arm or
    // thigh and side-lying is only a pass-through): shoulders 1.5 cm below the chest top and
    // 1 cm inside its side, 1.2 cm posterior of its centre; hips 3.5 cm from the midline.
    for (side, name) in [(1.0f32, "left"), (-1.0, "right")] {
        let shoulder = Vector::new(
            x_chest_top - 0.015 * k,
            y_chest - 0.012 * k,
            side * (0.5 * a.trunk_breadth - 0.010 * k),
        );
        let d_ua = mirror(neutral::upper_arm(), side);
        let d_fa = mirror(neutral::forearm(), side);
        let elbow = shoulder + d_ua * a.upper_arm;
        let wrist = elbow + d_fa * a.forearm;
        let r_ua = radius_fraction::UPPER_ARM * a.stature;
        let r_fa = radius_fraction::FOREARM * a.stature;
        let r_h = radius_fraction::HAND * a.stature;
        links.push(Link {
            name: format!("{name} upper arm"),
            origin: shoulder,
            segments: vec![capsule_segment(
                &format!("{name} upper arm"),
                shoulder,
                elbow,
                r_ua,
                a.upper_arm_mass,
            )],
        });
        links.push(Link {
            name: format!("{name} forearm"),
            origin: elbow,
            segments: vec![
                capsule_segment(&format!("{name} forearm"), elbow, wrist, r_fa, a.forearm_mass),
                capsule_segment(
                    &format!("{name} hand"),
                    wrist + d_fa * r_h,
                    wrist + d_fa * (a.hand - r_h).max(r_h),
                    r_h,
                    a.hand_mass,
                ),
            ],
        });
        if side > 0.0 {
            landmarks.shoulder_l = shoulder;
            landmarks.elbow_l = elbow;
        }
    }
    for (side, name) in [(1.0f32, "left"), (-1.0, "right")] {
        let hip = Vector::new(0.0, y_pelvis - 0.006 * k, side * 0.035 * k);
        let d_th = mirror(neutral::thigh(), side);
        let d_sh = mirror(neutral::shank(), side);
        let d_ft = mirror(neutral::foot(), side);
        let knee = hip + d_th * a.thigh;
        let ankle = knee + d_sh * a.shank;
        let r_th = radius_fraction::THIGH * a.stature;
        let r_sh = radius_fraction::SHANK * a.stature;
        let r_ft = radius_fraction::FOOT * a.stature;
        links.push(Link {
            name: format!("{name} thigh"),
            origin: hip,
            segments: vec![capsule_segment(
                &format!("{name} thigh"),
                hip,
                knee,
                r_th,
                a.thigh_mass,
            )],
        });
        // The foot capsule runs from the heel (under the ankle) to the toes.
        let heel = ankle + d_sh * (a.heel * 0.5);
        links.push(Link {
            name: format!("{name} shank"),
            origin: knee,
            segments: vec![
                capsule_segment(&format!("{name} shank"), knee, ankle, r_sh, a.shank_mass),
                capsule_segment(
                    &format!("{name} foot"),
                    heel - d_ft * (0.2 * a.foot - r_ft).max(0.0),
                    heel + d_ft * (0.8 * a.foot - r_ft),
                    r_ft,
                    a.foot_mass,
                ),
            ],
        });
        if side > 0.0 {
            landmarks.hip_l = hip;
            landmarks.knee_l = knee;
        }
    }
    // Shapes were placed in build-frame coordinates; express them relative to link origins.
    for l in links.iter_mut() {
        let o = l.origin;
        for s in l.segments.iter_mut() {
            for sh in s.shapes.iter_mut() {
                match sh {
                    Shape::Ball { center, .. } => *center -= o,
                    Shape::Capsule { a, b, .. } => {
                        *a -= o;
                        *b -= o;
                    }
                }
            }
            if let MassModel::SolidBox { center, .. } = &mut s.mass_model {
                *center -= o;
            }
        }
    }
    (links, landmarks)
}
