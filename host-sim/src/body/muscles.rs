//! 146 Hill-type muscles: the contraction model and the muscle table.
//!
//! ## The contraction model
//! Force along the muscle line, N:
//! `F = Fmax (a f_L(l) f_V(v) + f_P(l))`, with
//! - activation dynamics, first order with an activation-dependent time constant (Thelen 2003,
//!   "Adjustment of muscle mechanics model parameters to simulate dynamic contractions in older
//!   adults", J Biomech Eng 125, eq. 1-2): `da/dt = (u - a) / tau`, `tau = tau_act (0.5 + 1.5 a)`
//!   when `u > a`, else `tau_deact / (0.5 + 1.5 a)`; tau_act 15 ms, tau_deact 50 ms (Thelen's
//!   values; Millard et al. 2013 use 15/60). `u` is the paper's normalised neural command in
//!   [0, 1] (section 3.1: "neural impulses frequency normalized 0 - 1");
//! - active force-length `f_L(l) = exp(-(l - 1)^2 / 0.45)` (Thelen 2003, gamma = 0.45), with
//!   `l` the fibre length over its optimal length;
//! - force-velocity: Hill's hyperbola for shortening, `f_V = (1 + v) / (1 - v / A)`, A = 0.25,
//!   zero at `v = -1` (Hill 1938; Thelen 2003's Af), and for lengthening a hyperbola rising to
//!   `f_V(inf) = 1.8` (Thelen's Fmlen) whose slope at 0 equals the shortening side's, so the
//!   curve and its derivative are continuous: `f_V = (1 + 11.25 v) / (1 + 6.25 v)`. `v` is the
//!   lengthening velocity over `v_max = 10 L_opt/s` (Thelen 2003; Millard et al. 2013);
//! - passive force-length `f_P(l) = (exp(k (l - 1) / e0) - 1) / (exp(k) - 1)` above `l = 1`,
//!   0 below, with k = 4 and e0 = 0.6 (Thelen 2003, young adults).
//!
//! The tendon is taken as rigid (a fixed fraction [`TENDON_FRACTION`] of the neutral path
//! length): at 2 ms steps an elastic tendon would be a stiff ODE of its own, and with the
//! short infant paths and small forces its stretch is a fraction of a millimetre. He et al.
//! (2001), whose model the paper's body uses, have the same three factors.
//!
//! ## The muscle table
//! Every muscle crosses one joint. Its line runs from an origin on the proximal link, offset
//! `rho` to the side it acts on and set back `rho^2 / L_i` behind the joint centre, to an
//! insertion on the distal link `L_i` along the bone with the same offset: at the neutral pose
//! the line is parallel to the bone, `rho` from the joint centre. Why this shape:
//! - the moment arm is `rho` at neutral and stays positive for about +-80 degrees around it
//!   (the joint ranges are kept inside that span, see [`super::joints`]);
//! - an agonist and its antagonist (the mirror offset) have equal moment arms at neutral, so
//!   the resting command (mean 0.18) produces no net torque: unbalanced muscles would park
//!   the body in one posture (docs/DESIGN.md, "The infant body");
//! - the set-back makes co-contraction geometrically neutral. For a flexor/extensor pair
//!   bent by `d` from neutral the net torque of equal tensions `F` is about
//!   `2 F (e L_i - rho^2) sin(d) / L` for an origin `e` behind the joint: a line from far up
//!   the parent (`e` large) buckles the joint with a negative stiffness ten times the passive
//!   one, which slams limbs into their limits; an origin at the joint level (`e = 0`) stiffens
//!   it by `2 F rho^2 / L`, which at the random walk's mean command was three times the
//!   passive stiffness and kept the body within 60 degrees of supine; `e = rho^2 / L_i`
//!   leaves the joint's stiffness to its passive viscoelasticity.
//!
//! Twist muscles (axial rotation of the trunk, the shoulder, the hip) are helical: origin and
//! insertion offset on the same circle around the bone, 2 x 40 degrees apart (below 45
//! degrees co-contraction of the two senses stabilises the twist, above it destabilises).
//!
//! Within each action, the muscles are spread symmetrically around the side they act on, so
//! their off-axis torques cancel; each side of the body is the mirror of the other. Each
//! muscle's maximum isometric force is set from the peak torque its action should reach at
//! full activation ([`peak_torque_5mo`]), divided over the action's muscles by their actual
//! moment arms at neutral. Names are those of the anatomical muscles whose action each line
//! stands for; the lines themselves are idealised.

use super::joints::Joint;
use super::segments::{Link, mirror};
use rapier3d::prelude::Vector;

/// Number of muscles: the controller's M (`rollover_core::MUSCLES`). The paper's model has
/// 198; with the neck fixed and the muscles ending at the head and the body stem removed, 146
/// remain (section 3.1). Here the trunk's own muscles are kept (the trunk joints need them)
/// and the count is made up by the limbs, 73 per side.
pub const MUSCLE_COUNT: usize = rollover_core::MUSCLES;

/// Activation time constant, s (Thelen 2003: 15 ms).
pub const TAU_ACT_S: f32 = 0.015;
/// Deactivation time constant, s (Thelen 2003: 50 ms).
pub const TAU_DEACT_S: f32 = 0.050;
/// Width of the active force-length Gaussian, gamma (Thelen 2003: 0.45).
pub const FL_GAMMA: f32 = 0.45;
/// Maximum shortening velocity, optimal fibre lengths per second (Thelen 2003: 10).
pub const V_MAX_PER_S: f32 = 10.0;
/// Hill's curvature constant A of the shortening hyperbola (Thelen 2003: Af = 0.25).
pub const FV_A: f32 = 0.25;
/// Asymptotic eccentric force over isometric force (Thelen 2003: Fmlen = 1.8).
pub const FV_ECCENTRIC_MAX: f32 = 1.8;
/// Passive exponential shape factor k_PE (Thelen 2003: 4).
pub const PASSIVE_K: f32 = 4.0;
/// Passive strain at which the passive force equals Fmax, e0 (Thelen 2003: 0.6).
pub const PASSIVE_STRAIN: f32 = 0.6;
/// Fraction of the neutral path length taken by tendon (rigid): 10 %. Infant limb muscles
/// are fleshy with short tendons; a longer tendon would make the fibre strain over the joint
/// ranges exceed the force-length curve's useful span.
pub const TENDON_FRACTION: f32 = 0.10;
/// Half the angular separation of a twist muscle's origin and insertion around the bone, rad
/// (40 degrees; below 45 co-contraction stabilises the twist).
pub const TWIST_HALF_ANGLE: f32 = 40.0 * core::f32::consts::PI / 180.0;

/// Active force-length factor at normalised fibre length `l`.
pub fn active_force_length(l: f32) -> f32 {
    let d = l - 1.0;
    (-(d * d) / FL_GAMMA).exp()
}

/// Passive force-length factor at normalised fibre length `l` (0 at and below optimal length).
pub fn passive_force_length(l: f32) -> f32 {
    if l <= 1.0 {
        0.0
    } else {
        ((PASSIVE_K * (l - 1.0) / PASSIVE_STRAIN).exp() - 1.0) / (PASSIVE_K.exp() - 1.0)
    }
}

/// Force-velocity factor at normalised lengthening velocity `v` (fibre velocity over
/// `V_MAX_PER_S` optimal lengths per second; negative = shortening).
pub fn force_velocity(v: f32) -> f32 {
    if v <= -1.0 {
        0.0
    } else if v <= 0.0 {
        (1.0 + v) / (1.0 - v / FV_A)
    } else {
        // (1 + c1 v) / (1 + c2 v): value 1 and slope 1 + 1/A at 0, limit FV_ECCENTRIC_MAX.
        let c2 = (1.0 + 1.0 / FV_A) / (FV_ECCENTRIC_MAX - 1.0);
        let c1 = FV_ECCENTRIC_MAX * c2;
        (1.0 + c1 * v) / (1.0 + c2 * v)
    }
}

/// One step of the activation dynamics: activation after `dt` s at constant command `u`
/// (exact for the step's frozen time constant, so any `dt` is stable).
pub fn activation_step(a: f32, u: f32, dt: f32) -> f32 {
    let tau = if u > a { TAU_ACT_S * (0.5 + 1.5 * a) } else { TAU_DEACT_S / (0.5 + 1.5 * a) };
    u + (a - u) * (-dt / tau).exp()
}

/// The constants of one muscle's Hill force, copied out of [`Muscle`] so that the plant's
/// per-step loop reads a few packed floats instead of the whole table entry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HillParams {
    /// Maximum isometric force, N.
    pub fmax: f32,
    /// Optimal fibre length, m.
    pub optimal_length: f32,
    /// Tendon (rigid) length, m.
    pub tendon_length: f32,
    /// Maximum shortening velocity, m/s ([`V_MAX_PER_S`] optimal lengths per second).
    pub v_max: f32,
}

impl HillParams {
    /// The constants of `m`.
    pub fn of(m: &Muscle) -> Self {
        Self {
            fmax: m.fmax,
            optimal_length: m.optimal_length,
            tendon_length: m.tendon_length,
            v_max: V_MAX_PER_S * m.optimal_length,
        }
    }

    /// Force along the path in N for activation `a`, path length `length` m and lengthening
    /// velocity `velocity` m/s (see [`Muscle::force`]).
    #[inline]
    pub fn force(&self, a: f32, length: f32, velocity: f32) -> f32 {
        let l = (length - self.tendon_length) / self.optimal_length;
        let v = velocity / self.v_max;
        let f = a * active_force_length(l) * force_velocity(v) + passive_force_length(l);
        (self.fmax * f).max(0.0)
    }
}

/// One attachment point of a muscle path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attachment {
    /// Link index.
    pub link: usize,
    /// Point in link coordinates, m.
    pub point: Vector,
}

/// One Hill-type muscle.
#[derive(Clone, Debug, PartialEq)]
pub struct Muscle {
    /// Name, e.g. "left iliacus".
    pub name: String,
    /// Index of the joint it crosses.
    pub joint: usize,
    /// What it does, e.g. "flexion".
    pub action: String,
    /// Path: origin first, insertion last, via points (none in this table) between.
    pub path: Vec<Attachment>,
    /// Maximum isometric force, N.
    pub fmax: f32,
    /// Optimal fibre length, m.
    pub optimal_length: f32,
    /// Tendon (rigid) length, m.
    pub tendon_length: f32,
    /// Moment arm about its action axis at the neutral pose, m.
    pub moment_arm: f32,
    /// The action axis (unit, build frame): full activation at optimal length gives a torque
    /// `fmax * moment_arm` about it on the distal link.
    pub action_axis: Vector,
}

impl Muscle {
    /// Force along the path in N for activation `a`, path length `length` m and lengthening
    /// velocity `velocity` m/s. Never negative (muscles only pull).
    pub fn force(&self, a: f32, length: f32, velocity: f32) -> f32 {
        HillParams::of(self).force(a, length, velocity)
    }

    /// Origin (first point of the path).
    pub fn origin(&self) -> Attachment {
        self.path.first().copied().unwrap_or(Attachment { link: 0, point: Vector::ZERO })
    }

    /// Insertion (last point of the path).
    pub fn insertion(&self) -> Attachment {
        self.path.last().copied().unwrap_or(Attachment { link: 0, point: Vector::ZERO })
    }
}

/// Peak torques at full activation, 5 months, N m, summed over an action's muscles
/// (optimal length, isometric). Infant strength data are scarce: spontaneous kicks at 3-4
/// months use hip and knee muscle torques of a few tenths of a N m (Jensen, Schneider, Ulrich,
/// Zernicke & Thelen 1994, "Adaptive dynamics of the leg movement patterns of human infants",
/// J Mot Behav 26; Schneider et al. 1990), which are far from maximal; maximal isometric
/// torques of young children (knee extension 25-40 N m, elbow flexion 8-12 N m around 5-6
/// years, e.g. the isokinetic norms of Molnar & Alexander 1973 and later paediatric
/// dynamometry) scale with body mass x stature, which is about 5 times smaller at 5 months
/// (7 kg x 0.62 m against 20 kg x 1.1 m): about 5-8 N m at the knee and 1.5-2.5 N m at the
/// elbow. The knee and elbow values below are within those ranges. Hips and trunk are about
/// twice the probe's rolling values (docs/DESIGN.md, "The infant body": hips and trunk about 4, shoulders 2.7, knees
/// 2, elbows 1.3 N m, one torque actuator per direction): here each action is shared by two
/// to four independently driven muscles, whose random-walk fluctuations average out (the
/// summed torque's fluctuation falls as 1/sqrt(n) at equal peak), and the probe's lesson is to
/// size strengths for that averaging. With half these values (and stiffer joints) the body
/// stayed within 60 degrees of supine.
pub mod peak_torque_5mo {
    /// Trunk flexion or extension, per trunk joint (both sides together).
    pub const TRUNK_FLEXION: f32 = 10.0;
    /// Trunk lateral bend to one side, per trunk joint.
    pub const TRUNK_LATERAL: f32 = 7.5;
    /// Trunk axial rotation to one side, per trunk joint.
    pub const TRUNK_TWIST: f32 = 6.25;
    /// Shoulder bending (flexion, extension, abduction, adduction).
    pub const SHOULDER_BEND: f32 = 6.0;
    /// Shoulder internal or external rotation.
    pub const SHOULDER_TWIST: f32 = 2.0;
    /// Elbow flexion or extension.
    pub const ELBOW: f32 = 3.0;
    /// Hip flexion or extension.
    pub const HIP_FLEXION: f32 = 10.0;
    /// Hip abduction or adduction.
    pub const HIP_AB_ADDUCTION: f32 = 7.5;
    /// Hip internal or external rotation.
    pub const HIP_TWIST: f32 = 2.5;
    /// Knee flexion or extension.
    pub const KNEE: f32 = 5.0;
}

/// The side of the bone a bending muscle lies on (and bends the distal link towards).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Side {
    /// A fixed direction in the left-side build frame (the trunk's front, back, left).
    Fixed(Vector),
    /// The joint's flexion side (+1) or its opposite (-1).
    Flexion(f32),
    /// `child_dir x flexion_side` (+1) or its opposite (-1): adduction at the limb roots.
    Second(f32),
}

/// How an action moves the distal link.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Motion {
    /// Bend the distal bone towards this side.
    Bend(Side),
    /// Twist about the bone axis, +1 or -1 (right-handed about the child direction).
    Twist(f32),
}

/// One action of one joint, on one body side.
struct Action<'a> {
    action: &'a str,
    motion: Motion,
    /// Muscle names; their number is the action's muscle count on this side.
    names: &'a [&'a str],
    /// Peak torque of the action, N m at 5 months, shared by `shared_by` muscles.
    peak: f32,
    shared_by: usize,
    /// Angular spread of the muscles around the acting side, rad (bending), or the start
    /// angle of the first of `names` around the bone (twist, then spaced evenly).
    spread: f32,
}

/// Geometry of the muscles of one joint: offset and insertion distance, m at 5 months.
#[derive(Clone, Copy)]
struct Reach {
    /// Bending offset from the joint centre.
    rho: f32,
    /// Twist circle radius.
    rho_twist: f32,
    /// Insertion distance along the bone for bending muscles.
    insert: f32,
    /// Insertion distance along the bone for twist muscles.
    insert_twist: f32,
}

/// Rotates `v` about unit `axis` by `angle` rad (Rodrigues).
fn rotate(v: Vector, axis: Vector, angle: f32) -> Vector {
    let (s, c) = angle.sin_cos();
    v * c + axis.cross(v) * s + axis * axis.dot(v) * (1.0 - c)
}

/// Moment arm of a straight origin-insertion line about `axis` through `center`, m: the
/// torque on the insertion's link per newton of tension.
pub fn line_moment_arm(origin: Vector, insertion: Vector, center: Vector, axis: Vector) -> f32 {
    let u = (origin - insertion).normalize_or_zero();
    (insertion - center).cross(u).dot(axis)
}

/// Builds the 146 muscles (73 per side, the right side the mirror of the left).
/// `length_scale` is stature over 62 cm, `torque_scale` body mass x stature over the 5-month
/// value, `strength` a dimensionless factor on every Fmax (1 = the table).
pub fn build_muscles(
    links: &[Link],
    joints: &[Joint],
    length_scale: f32,
    torque_scale: f32,
    strength: f32,
) -> Vec<Muscle> {
    use peak_torque_5mo as pt;
    let d = |x: f32| x.to_radians();
    let mut out = Vec::with_capacity(MUSCLE_COUNT);
    let idx = |name: &str| joints.iter().position(|j| j.name == name);
    for (side, side_name) in [(1.0f32, "left"), (-1.0f32, "right")] {
        // Trunk: each side carries its half of flexion/extension, its own lateral bend and
        // the twist towards its side (ipsilateral rotators) and away from it (contralateral).
        for (jname, reach, flex, ext, lat, ipsi, contra) in [
            (
                "lumbar",
                Reach { rho: 0.035, rho_twist: 0.045, insert: 0.055, insert_twist: 0.045 },
                ["rectus abdominis (lower)", "internal oblique (anterior)"].as_slice(),
                ["erector spinae (lumbar)", "multifidus (lumbar)"].as_slice(),
                ["quadratus lumborum", "iliocostalis lumborum", "internal oblique (lateral)"]
                    .as_slice(),
                ["internal oblique (rotator)", "rotatores (lumbar)"].as_slice(),
                ["external oblique (lower rotator)", "multifidus (lumbar rotator)"].as_slice(),
            ),
            (
                "thoracic",
                Reach { rho: 0.035, rho_twist: 0.045, insert: 0.085, insert_twist: 0.06 },
                ["rectus abdominis (upper)", "external oblique (anterior)"].as_slice(),
                ["erector spinae (thoracic)", "multifidus (thoracic)"].as_slice(),
                ["iliocostalis thoracis", "intercostales (lateral)"].as_slice(),
                ["internal intercostales (rotator)", "rotatores (thoracic)"].as_slice(),
                ["external oblique (upper rotator)", "semispinalis (thoracic rotator)"].as_slice(),
            ),
        ] {
            let Some(ji) = idx(jname) else { continue };
            let j = &joints[ji];
            // Left side; the mirror is applied to the finished points.
            let front = Vector::Y;
            let left = Vector::Z;
            // Flexors sit anterior and towards their side: the acting side is the front,
            // the muscles at 20 and 50 degrees towards the side (both sides: flexion only).
            let actions = [
                Action {
                    action: "flexion",
                    motion: Motion::Bend(Side::Fixed(front)),
                    names: flex,
                    peak: pt::TRUNK_FLEXION,
                    shared_by: 2 * flex.len(),
                    spread: d(35.0),
                },
                Action {
                    action: "extension",
                    motion: Motion::Bend(Side::Fixed(-front)),
                    names: ext,
                    peak: pt::TRUNK_FLEXION,
                    shared_by: 2 * ext.len(),
                    spread: d(35.0),
                },
                Action {
                    action: "lateral bend",
                    motion: Motion::Bend(Side::Fixed(left)),
                    names: lat,
                    peak: pt::TRUNK_LATERAL,
                    shared_by: lat.len(),
                    spread: d(15.0),
                },
                Action {
                    action: "axial rotation (ipsilateral)",
                    motion: Motion::Twist(1.0),
                    names: ipsi,
                    peak: pt::TRUNK_TWIST,
                    shared_by: ipsi.len() + contra.len(),
                    spread: d(45.0),
                },
                Action {
                    action: "axial rotation (contralateral)",
                    motion: Motion::Twist(-1.0),
                    names: contra,
                    peak: pt::TRUNK_TWIST,
                    shared_by: ipsi.len() + contra.len(),
                    spread: d(45.0),
                },
            ];
            for a in &actions {
                push_action(
                    &mut out,
                    links,
                    j,
                    ji,
                    a,
                    reach,
                    length_scale,
                    torque_scale,
                    strength,
                    side,
                    side_name,
                    true,
                );
            }
        }
        let limbs: [(&str, Reach, [Action<'_>; 6]); 2] = [
            (
                "shoulder",
                Reach { rho: 0.015, rho_twist: 0.018, insert: 0.10, insert_twist: 0.03 },
                limb_actions(
                    ["flexion", "extension", "adduction", "abduction"],
                    [
                        &[
                            "pectoralis major (clavicular)",
                            "deltoid (anterior)",
                            "coracobrachialis",
                        ],
                        &["latissimus dorsi", "deltoid (posterior)", "teres major"],
                        &[
                            "pectoralis major (sternal)",
                            "latissimus dorsi (adductor)",
                            "coracobrachialis (adductor)",
                        ],
                        &["deltoid (middle)", "supraspinatus", "deltoid (acromial)"],
                    ],
                    [
                        &["subscapularis", "pectoralis major (rotator)", "teres major (rotator)"],
                        &["infraspinatus", "teres minor", "deltoid (posterior rotator)"],
                    ],
                    pt::SHOULDER_BEND,
                    pt::SHOULDER_BEND,
                    pt::SHOULDER_TWIST,
                ),
            ),
            (
                "hip",
                Reach { rho: 0.020, rho_twist: 0.022, insert: 0.098, insert_twist: 0.03 },
                limb_actions(
                    ["flexion", "extension", "adduction", "abduction"],
                    [
                        &["iliacus", "psoas major", "rectus femoris (hip)"],
                        &[
                            "gluteus maximus",
                            "semimembranosus (hip)",
                            "biceps femoris long head (hip)",
                        ],
                        &["adductor longus", "adductor brevis", "gracilis"],
                        &["gluteus medius", "gluteus minimus", "tensor fasciae latae"],
                    ],
                    [
                        &[
                            "gluteus medius (anterior)",
                            "tensor fasciae latae (rotator)",
                            "adductor magnus (rotator)",
                        ],
                        &["piriformis", "obturator internus", "quadratus femoris"],
                    ],
                    pt::HIP_FLEXION,
                    pt::HIP_AB_ADDUCTION,
                    pt::HIP_TWIST,
                ),
            ),
        ];
        for (jname, reach, actions) in limbs.iter() {
            let Some(ji) = idx(&format!("{side_name} {jname}")) else { continue };
            let j = &joints[ji];
            for a in actions.iter() {
                push_action(
                    &mut out,
                    links,
                    j,
                    ji,
                    a,
                    *reach,
                    length_scale,
                    torque_scale,
                    strength,
                    side,
                    side_name,
                    false,
                );
            }
        }
        for (jname, reach, flex, ext, peak) in [
            (
                "elbow",
                Reach { rho: 0.012, rho_twist: 0.0, insert: 0.105, insert_twist: 0.0 },
                [
                    "biceps brachii (long head)",
                    "biceps brachii (short head)",
                    "brachialis",
                    "brachioradialis",
                ],
                [
                    "triceps (long head)",
                    "triceps (lateral head)",
                    "triceps (medial head)",
                    "anconeus",
                ],
                pt::ELBOW,
            ),
            (
                "knee",
                Reach { rho: 0.015, rho_twist: 0.0, insert: 0.10, insert_twist: 0.0 },
                [
                    "biceps femoris (short head)",
                    "semitendinosus",
                    "gastrocnemius (medial)",
                    "gastrocnemius (lateral)",
                ],
                [
                    "vastus lateralis",
                    "vastus medialis",
                    "vastus intermedius",
                    "rectus femoris (knee)",
                ],
                pt::KNEE,
            ),
        ] {
            let Some(ji) = idx(&format!("{side_name} {jname}")) else { continue };
            let j = &joints[ji];
            for (action, names, sign) in
                [("flexion", flex.as_slice(), 1.0f32), ("extension", ext.as_slice(), -1.0)]
            {
                let a = Action {
                    action,
                    motion: Motion::Bend(Side::Flexion(sign)),
                    names,
                    peak,
                    shared_by: names.len(),
                    spread: d(30.0),
                };
                push_action(
                    &mut out,
                    links,
                    j,
                    ji,
                    &a,
                    reach,
                    length_scale,
                    torque_scale,
                    strength,
                    side,
                    side_name,
                    false,
                );
            }
        }
    }
    out
}

/// The six actions of a ball-jointed limb root: bending towards the flexion side, away from
/// it, towards `child_dir x flexion_side` and away, and the two twists.
fn limb_actions<'a>(
    bend_names: [&'a str; 4],
    names: [&'a [&'a str]; 4],
    twist_names: [&'a [&'a str]; 2],
    peak_flexion: f32,
    peak_side: f32,
    peak_twist: f32,
) -> [Action<'a>; 6] {
    let spread = 25f32.to_radians();
    let sides = [Side::Flexion(1.0), Side::Flexion(-1.0), Side::Second(1.0), Side::Second(-1.0)];
    let peaks = [peak_flexion, peak_flexion, peak_side, peak_side];
    let mk = |i: usize| Action {
        action: bend_names[i],
        motion: Motion::Bend(sides[i]),
        names: names[i],
        peak: peaks[i],
        shared_by: names[i].len(),
        spread,
    };
    [
        mk(0),
        mk(1),
        mk(2),
        mk(3),
        Action {
            action: "internal rotation",
            motion: Motion::Twist(1.0),
            names: twist_names[0],
            peak: peak_twist,
            shared_by: twist_names[0].len(),
            spread: 0.0,
        },
        Action {
            action: "external rotation",
            motion: Motion::Twist(-1.0),
            names: twist_names[1],
            peak: peak_twist,
            shared_by: twist_names[1].len(),
            spread: 0.0,
        },
    ]
}

/// Creates the muscles of one action on one side. Geometry is built for the left side in the
/// build frame (the joint's directions un-mirrored), then mirrored for the right.
/// `trunk_frame`: a midline joint, whose muscles of one side sit on that side's half.
#[allow(clippy::too_many_arguments)]
fn push_action(
    out: &mut Vec<Muscle>,
    links: &[Link],
    j: &Joint,
    ji: usize,
    a: &Action<'_>,
    reach: Reach,
    length_scale: f32,
    torque_scale: f32,
    strength: f32,
    side: f32,
    side_name: &str,
    trunk_frame: bool,
) {
    let center = mirror(j.anchor, side);
    let bone = mirror(j.child_dir, side);
    let flex_side = mirror(j.flexion_side, side);
    let second = bone.cross(flex_side).normalize();
    let rho = reach.rho * length_scale;
    let rho_t = reach.rho_twist * length_scale;
    let ins = reach.insert * length_scale;
    let ins_t = reach.insert_twist * length_scale;
    let n = a.names.len();
    let per_muscle_torque = a.peak * torque_scale * strength / a.shared_by.max(1) as f32;
    for (k, name) in a.names.iter().enumerate() {
        let (o, i, axis) = match a.motion {
            Motion::Bend(s) => {
                let acting = match s {
                    Side::Fixed(v) => v,
                    Side::Flexion(sign) => flex_side * sign,
                    Side::Second(sign) => second * sign,
                };
                let acting = (acting - bone * bone.dot(acting)).normalize();
                // Spread the muscles symmetrically around the acting side, in the plane
                // perpendicular to the bone. For the trunk the spread leans towards the
                // body's own side (left), the mirror taking care of the right.
                let t = if n == 1 { 0.0 } else { k as f32 / (n - 1) as f32 - 0.5 };
                let other = bone.cross(acting);
                let angle = if trunk_frame && a.action != "lateral bend" {
                    // Flexors/extensors: 20 and 50 degrees towards the left side.
                    let toward_left = if other.z >= 0.0 { 1.0 } else { -1.0 };
                    toward_left * (a.spread + t * 2.0 * 15f32.to_radians())
                } else {
                    t * 2.0 * a.spread
                };
                let offset = rotate(acting, bone, angle) * rho;
                // The origin sits rho^2 / L_i behind the joint level: then co-contraction
                // neither stiffens nor buckles the joint (module doc).
                let o = center - bone * (rho * rho / ins) + offset;
                let i = center + bone * ins + offset;
                (o, i, bone.cross(acting))
            }
            Motion::Twist(sense) => {
                // Evenly around the bone (trunk: on the body's own half, at +-spread from
                // the lateral direction), origin and insertion 2 x TWIST_HALF_ANGLE apart.
                let base = if trunk_frame {
                    let t = if n == 1 { 0.0 } else { k as f32 / (n - 1) as f32 - 0.5 };
                    90f32.to_radians() + t * 2.0 * a.spread
                } else {
                    a.spread + k as f32 * core::f32::consts::TAU / n as f32
                };
                let e1 = flex_side;
                // The insertion is ahead of the origin in the twisting sense: the pull
                // drags the insertion back, so the insertion sits at -sense.
                let po = rotate(e1, bone, base + sense * TWIST_HALF_ANGLE) * rho_t;
                let pi = rotate(e1, bone, base - sense * TWIST_HALF_ANGLE) * rho_t;
                (center + po, center + bone * ins_t + pi, bone * sense)
            }
        };
        let arm = line_moment_arm(o, i, center, axis);
        let path_len = (i - o).length();
        let fmax = if arm > 1e-6 { per_muscle_torque / arm } else { 0.0 };
        // Back to the right side if needed, then into link coordinates.
        let (o, i, axis) = (mirror(o, side), mirror(i, side), mirror(axis, side) * side);
        let origin_link = j.parent;
        let insertion_link = j.child;
        let o_local = o - links.get(origin_link).map(|l| l.origin).unwrap_or(Vector::ZERO);
        let i_local = i - links.get(insertion_link).map(|l| l.origin).unwrap_or(Vector::ZERO);
        let tendon = TENDON_FRACTION * path_len;
        out.push(Muscle {
            name: format!("{side_name} {name}"),
            joint: ji,
            action: a.action.to_string(),
            path: vec![
                Attachment { link: origin_link, point: o_local },
                Attachment { link: insertion_link, point: i_local },
            ],
            fmax,
            optimal_length: path_len - tendon,
            tendon_length: tendon,
            moment_arm: arm,
            action_axis: axis,
        });
    }
}

/// The muscles sorted into named groups: each muscle in exactly one group, groups in the
/// order their first muscle appears in the table.
#[derive(Clone, Debug, PartialEq)]
pub struct MuscleGroups {
    /// Group names ("left hip flexion", "trunk, left", ...).
    pub names: Vec<String>,
    /// The group of each muscle (index into `names`), in muscle order.
    pub of_muscle: Vec<usize>,
}

impl MuscleGroups {
    /// One group per side, joint and action ("left lumbar flexion", "right hip abduction"):
    /// the muscles that share an action share its torque, so they are the natural unit of a
    /// coordinated command (52 groups at M = 146).
    pub fn by_action(muscles: &[Muscle], joints: &[Joint]) -> Self {
        Self::from_keys(muscles.iter().map(|m| {
            let side = m.name.split(' ').next().unwrap_or("");
            let joint = joints.get(m.joint).map_or("?", |j| j.name.as_str());
            // Limb joints are named with their side already ("left hip").
            if joint.starts_with(side) {
                format!("{joint} {}", m.action)
            } else {
                format!("{side} {joint} {}", m.action)
            }
        }))
    }

    /// One group per body part and side, the parts a reader names: the trunk, each
    /// shoulder, elbow, hip and knee ("trunk, left", "left shoulder", ...).
    pub fn by_part(muscles: &[Muscle], joints: &[Joint]) -> Self {
        Self::from_keys(muscles.iter().map(|m| {
            let side = m.name.split(' ').next().unwrap_or("");
            let joint = joints.get(m.joint).map_or("?", |j| j.name.as_str());
            if joint.starts_with(side) { joint.to_string() } else { format!("trunk, {side}") }
        }))
    }

    fn from_keys(keys: impl Iterator<Item = String>) -> Self {
        let mut names: Vec<String> = Vec::new();
        let mut of_muscle = Vec::new();
        for k in keys {
            let g = match names.iter().position(|n| *n == k) {
                Some(g) => g,
                None => {
                    names.push(k);
                    names.len() - 1
                }
            };
            of_muscle.push(g);
        }
        Self { names, of_muscle }
    }

    /// Muscles per group.
    pub fn sizes(&self) -> Vec<usize> {
        let mut n = vec![0; self.names.len()];
        for &g in &self.of_muscle {
            n[g] += 1;
        }
        n
    }
}
