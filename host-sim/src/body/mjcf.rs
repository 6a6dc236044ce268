//! The same infant body as a MuJoCo model (MJCF XML), for running it side by side with the
//! rapier plant (`rollover body --mjcf FILE`, `scripts/mujoco-bench.py`).
//!
//! The writer is plain `std` string formatting; every attribute value passes through
//! [`escape`]. What maps to what, and why:
//!
//! ## Frames and bodies
//! Every rapier link becomes one MuJoCo `<body>`, nested along the joint tree (pelvis the
//! root with a `<freejoint>`, abdomen, chest with the head, arms on the chest, legs on the
//! pelvis). All link frames of the build pose ([`super::segments`]: x cranial, y up, z the
//! infant's left) are parallel and sit at the link origins, so a child body's `pos` is the
//! difference of the two link origins and its `quat` is the identity. MuJoCo's world is
//! z up: only the root body is turned, by +90 degrees about x (build y -> world z, build z ->
//! world -y), and gravity is (0, 0, -9.81). Geometry, sites and joint axes inside the bodies
//! are then the build-frame numbers of the rapier model, unchanged.
//!
//! ## Mass and inertia
//! Each body gets an explicit `<inertial>` (with `inertiafromgeom="false"`, so MuJoCo adds
//! nothing from the geoms): the link's mass, its centre of mass and its full inertia tensor
//! about it (`fullinertia`), computed as rapier computes them in [`crate::plant`]: a segment
//! of [`MassModel::Shapes`] spreads its mass evenly over its shapes, each of uniform density
//! (solid sphere, solid capsule = cylinder + two hemispheres); a [`MassModel::SolidBox`]
//! segment is a uniform box and its corner capsules weigh nothing. Summing is done in `f64`.
//!
//! ## Joints
//! rapier's spherical joints here carry one limit and one force-based spring-damper motor
//! per axis (AngX, AngY, AngZ of the parent's frame at neutral), with the angle about axis
//! `n` measured as `2 atan2(q_v . n, q_w)` of the relative rotation. MuJoCo's `ball` joint
//! has only a cone limit on the total rotation angle, which cannot express a +-20 degree
//! twist beside a +-70 degree swing. So each ball joint becomes three `hinge` joints about
//! x, y and z at the same anchor, each with rapier's range, stiffness (`stiffness`, spring
//! to the neutral pose: `springref` 0 = qpos0) and damping. For a rotation about one axis
//! the hinge angle is exactly rapier's angle; for combined rotations the two agree to first
//! order (the hinges compose as intrinsic x-y-z Euler angles, rapier measures quaternion
//! components). Revolute joints map one to one (`hinge` about the same axis). rapier disables
//! contacts between jointed links (`contacts_enabled(false)`); MuJoCo's parent-child filter
//! does the same for nested bodies.
//!
//! ## Contact
//! A `plane` floor (z = 0) and the links' spheres and capsules. Friction 0.8 on every geom
//! (the body's [`super::BodyParams::friction`]); rapier averages the two coefficients of a
//! pair and MuJoCo takes the larger, which for equal coefficients is the same. rapier has no
//! torsional or rolling friction: `condim="3"` and `friction="mu 0 0"`. Self-collision is on
//! for every pair of links not joined by a joint, as in rapier; geoms of one body never
//! collide (as colliders of one rapier body). Contacts are MuJoCo's soft constraints with
//! the default `solref` (0.02 s, damping ratio 1) and `solimp`: rapier's contacts are
//! stiffer, which is one of the known differences between the two runs. Friction stays
//! MuJoCo's default too (a pyramidal cone, `impratio` 1), although rapier's is a hard
//! circular cone: harder MuJoCo friction (`scripts/mujoco-bench.py --cone elliptic
//! --impratio 10`) was no nearer rapier's rolls over 3 seeds (it goes prone, which rapier
//! never does; BENCHMARKS.md, "Issue 25").
//!
//! ## Muscles
//! Each Hill muscle becomes a two-site `<spatial>` tendon from its origin to its insertion
//! (the same straight line rapier pulls along, so the moment arms vary with the pose exactly
//! as in rapier). By default ([`MuscleLaw::Plant`]) its actuator is a pull on the tendon whose
//! tension the driver computes with the plant's own activation dynamics and Hill curves from
//! the tendon's length and velocity, every step: the twin then differs from the plant only
//! where the engines must (contacts, joints, integrator). [`MuscleLaw::MuJoCo`]
//! (`rollover body --mjcf-muscles mujoco`) instead drives it with a MuJoCo muscle actuator (a `<general>` with `dyntype`,
//! `gaintype` and `biastype` "muscle": the `<muscle>` shortcut is the same actuator but does
//! not take `actearly`), rather than a `motor` on a joint with a gain of moment arm x force:
//! only the tendon keeps the line's pose-dependent moment arm, its action on all three DOF of
//! a ball joint, the force-length and force-velocity dependence on the real fibre length and
//! velocity, and the passive force. The actuators are in the controller's command order,
//! `ctrlrange` [0, 1].
//! - **Activation dynamics: identical.** MuJoCo's muscle dynamics is Thelen's / Millard's
//!   `tau = tau_act (0.5 + 1.5 a)` rising, `tau_deact / (0.5 + 1.5 a)` falling
//!   (`timeconst` = [`TAU_ACT_S`], [`TAU_DEACT_S`]), hard switching. `actearly="true"` makes
//!   the force use the activation at the end of the step, as the plant does
//!   ([`super::muscles::activation_step`] runs before the force). MuJoCo integrates the
//!   activation with explicit Euler, the plant exactly over the step; at 2 ms the two differ
//!   by well under 1 % of an activation step.
//! - **Fibre length: identical.** MuJoCo normalises the tendon length `L` as
//!   `range0 + (L - lengthrange0) / L0` with `L0 = (lengthrange1 - lengthrange0) / (range1 -
//!   range0)`. With `lengthrange = tendon + range x optimal_length` (given explicitly, the
//!   compiler's length-range computation is off) this is `(L - tendon) / optimal_length`,
//!   the plant's normalised fibre length (rigid tendon).
//! - **Force curves: MuJoCo's piecewise quadratics fitted to Thelen's.** MuJoCo has no
//!   Gaussian or hyperbolic curves, so its parameters are chosen to match the plant's near
//!   the operating point (fibre lengths stay within about 0.7-1.3 over the joint ranges):
//!   `lmin`, `lmax` = `1 -+ sqrt(2 gamma)` ([`FL_GAMMA`] 0.45: 0.051, 1.949) give the same
//!   curvature at the optimum (`1 - 2 d^2/w^2` against `exp(-d^2/gamma)`; at `d` = 0.3 they
//!   give 0.80 against 0.82); `vmax` is the least-squares fit of MuJoCo's force-velocity
//!   curve to the plant's Hill hyperbola over lengthening velocities within +-0.5 `v_max`
//!   ([`mujoco_vmax`]: 7.7 optimal lengths/s, RMS error 0.08 of Fmax; matching the slope at
//!   zero velocity instead gives 4 L_opt/s and an RMS error of 0.20, because MuJoCo's
//!   shortening curve then reaches zero at 4 instead of 10 L_opt/s: with that value the
//!   MuJoCo body only rocked about supine, see BENCHMARKS.md); `fvmax` =
//!   [`FV_ECCENTRIC_MAX`] 1.8; `fpmax` is the least-squares fit of MuJoCo's passive curve to
//!   Thelen's exponential over fibre lengths 1.0-1.4
//!   ([`passive_fpmax`]). `force` = the muscle's `fmax`.
//!
//! ## Integration
//! `timestep` = the plant's physics step (2 ms), the default Euler integrator (joint damping
//! implicit), MuJoCo's default Newton solver. The commands are held for the 20 ms tick by
//! the driver (ten steps per tick), as in the plant.

use super::Body;
use super::joints::JointKind;
use super::muscles::{
    FL_GAMMA, FV_A, FV_ECCENTRIC_MAX, PASSIVE_K, PASSIVE_STRAIN, TAU_ACT_S, TAU_DEACT_S,
    V_MAX_PER_S,
};
use super::segments::{MassModel, Shape};
use std::fmt::Write as _;

/// Which muscle law the exported actuators carry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MuscleLaw {
    /// The plant's own law, computed by the driver: each actuator is a pull on its tendon,
    /// `ctrl` the tension in N (`gainprm` -1: MuJoCo's positive tendon force lengthens the
    /// tendon), `ctrlrange` 0 to 3 `fmax` (the largest tension the plant's law gives is
    /// 1.8 `fmax` eccentric plus the passive force), its `user` data the muscle's Hill
    /// constants as the plant holds them ([`PLANT_USER`]: `fmax` N, optimal fibre length m,
    /// tendon length m, maximum shortening velocity m/s, each the exact f32). The driver (`scripts/mujoco-bench.py`,
    /// `--muscles plant`) integrates each muscle's activation exactly as
    /// [`super::muscles::activation_step`] and sets the tension from the tendon's length and
    /// velocity with [`super::muscles::HillParams::force`]'s curves every step, so the
    /// muscles are the plant's by construction and only the engines differ. The default.
    #[default]
    Plant,
    /// MuJoCo's own muscle actuators, their piecewise-quadratic curves fitted to the plant's
    /// (module docs, "Muscles"); `ctrl` the neural command in [0, 1].
    MuJoCo,
}

/// What the exported model integrates with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MjcfOptions {
    /// Physics step, s (the plant's [`crate::plant::PlantConfig::physics_step_s`]).
    pub timestep_s: f32,
    /// Gravity, m/s^2 (the plant's [`crate::plant::GRAVITY`]).
    pub gravity: f32,
    /// The actuators' muscle law.
    pub muscles: MuscleLaw,
}

impl Default for MjcfOptions {
    fn default() -> Self {
        Self {
            timestep_s: crate::plant::PlantConfig::default().physics_step_s,
            gravity: crate::plant::GRAVITY,
            muscles: MuscleLaw::default(),
        }
    }
}

/// The upper end of a plant-law actuator's `ctrlrange`, in units of its `fmax`.
pub const PLANT_TENSION_RANGE: f64 = 3.0;

/// The `user` values of a plant-law actuator, in order ([`MuscleLaw::Plant`]).
pub const PLANT_USER: [&str; 4] = ["fmax_n", "optimal_length_m", "tendon_length_m", "v_max_m_s"];

/// The `range` of every muscle actuator (MuJoCo's default operating range; with the explicit
/// `lengthrange` it only fixes which tendon lengths the two ends stand for).
pub const MUSCLE_RANGE: [f64; 2] = [0.75, 1.05];

/// MuJoCo `lmin`/`lmax` half-width: `sqrt(2 gamma)`, the same curvature at optimal length as
/// Thelen's `exp(-(l-1)^2/gamma)`.
pub fn fl_half_width() -> f64 {
    (2.0 * FL_GAMMA as f64).sqrt()
}

/// MuJoCo's force-velocity curve (`mju_muscleGainVelocity`) at normalised velocity `v`
/// (lengthening velocity over `vmax` optimal lengths per second).
pub fn mujoco_force_velocity(v: f64, fvmax: f64) -> f64 {
    let y = fvmax - 1.0;
    if v <= -1.0 {
        0.0
    } else if v <= 0.0 {
        (v + 1.0) * (v + 1.0)
    } else if v <= y {
        fvmax - (y - v) * (y - v) / y
    } else {
        fvmax
    }
}

/// The plant's force-velocity factor ([`super::muscles::force_velocity`]) in `f64`.
fn hill_force_velocity(v: f64) -> f64 {
    let a = FV_A as f64;
    let fe = FV_ECCENTRIC_MAX as f64;
    if v <= -1.0 {
        0.0
    } else if v <= 0.0 {
        (1.0 + v) / (1.0 - v / a)
    } else {
        let c2 = (1.0 + 1.0 / a) / (fe - 1.0);
        (1.0 + fe * c2 * v) / (1.0 + c2 * v)
    }
}

/// RMS difference between MuJoCo's force-velocity curve with `vmax` (optimal lengths per
/// second) and the plant's, over lengthening velocities within +-0.5 `v_max` (201 points).
pub fn force_velocity_rms(vmax: f64) -> f64 {
    let v_max = V_MAX_PER_S as f64;
    let mut sum = 0.0;
    for i in 0..=200 {
        let v = -0.5 + i as f64 / 200.0; // in units of v_max
        let ours = mujoco_force_velocity(v * v_max / vmax, FV_ECCENTRIC_MAX as f64);
        let d = ours - hill_force_velocity(v);
        sum += d * d;
    }
    (sum / 201.0).sqrt()
}

/// MuJoCo `vmax`, optimal lengths per second: the least-squares fit of MuJoCo's
/// force-velocity curve to the plant's ([`force_velocity_rms`]), searched over 2-20 in steps
/// of 0.01 (7.7 for Thelen's constants).
pub fn mujoco_vmax() -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    for i in 200..=2000 {
        let vmax = i as f64 / 100.0;
        let e = force_velocity_rms(vmax);
        if e < best.0 {
            best = (e, vmax);
        }
    }
    best.1
}

/// MuJoCo's passive force-length curve (`mju_musclePassive`) with `fpmax` = 1.
pub fn mujoco_passive_shape(l: f64, lmax: f64) -> f64 {
    let b = 0.5 * (1.0 + lmax);
    if l <= 1.0 {
        0.0
    } else if l <= b {
        let x = (l - 1.0) / (b - 1.0);
        0.5 * x * x
    } else {
        0.5 + (l - b) / (b - 1.0)
    }
}

/// MuJoCo `fpmax`: the least-squares scale of [`mujoco_passive_shape`] onto Thelen's passive
/// exponential ([`super::muscles::passive_force_length`], in `f64`) over fibre lengths
/// 1.0-1.4 (101 points).
pub fn passive_fpmax() -> f64 {
    let lmax = 1.0 + fl_half_width();
    let (k, e0) = (PASSIVE_K as f64, PASSIVE_STRAIN as f64);
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..=100 {
        let l = 1.0 + 0.4 * i as f64 / 100.0;
        let thelen = ((k * (l - 1.0) / e0).exp() - 1.0) / (k.exp() - 1.0);
        let s = mujoco_passive_shape(l, lmax);
        num += s * thelen;
        den += s * s;
    }
    num / den
}

/// Escapes a string for an XML attribute value (in double quotes) or text.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "&#{};", c as u32);
            }
            c => out.push(c),
        }
    }
    out
}

/// A MuJoCo name from a human one: lower case, runs of anything but letters and digits as
/// one `_` ("left rectus abdominis (lower)" -> "left_rectus_abdominis_lower").
pub fn mj_name(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') && !out.is_empty() {
            out.push('_');
        }
    }
    while out.ends_with('_') {
        out.pop();
    }
    out
}

/// A number as MJCF text: the shortest decimal that reads back as the same `f32`.
fn num(x: f64) -> String {
    let v = x as f32;
    if v == 0.0 { "0".to_string() } else { format!("{v}") }
}

fn vec3(v: [f64; 3]) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

fn v64(v: rapier3d::prelude::Vector) -> [f64; 3] {
    [v.x as f64, v.y as f64, v.z as f64]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Mass, centre of mass and inertia tensor about the centre of mass, in link coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, m.
    pub com: [f64; 3],
    /// Inertia tensor about the centre of mass, kg m^2 (symmetric).
    pub inertia: [[f64; 3]; 3],
}

/// A solid of uniform density: mass, centre, tensor about its own centre.
fn solid(mass: f64, com: [f64; 3], inertia: [[f64; 3]; 3]) -> Inertial {
    Inertial { mass, com, inertia }
}

/// Solid capsule of `mass` from `a` to `b`, radius `r` (cylinder + two hemispheres of one
/// density, as parry's `MassProperties::from_capsule`).
fn capsule_inertial(mass: f64, a: [f64; 3], b: [f64; 3], r: f64) -> Inertial {
    let d = sub(b, a);
    let len = dot(d, d).sqrt();
    let com = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])];
    let pi = std::f64::consts::PI;
    let v_cyl = pi * r * r * len;
    let v_ball = 4.0 / 3.0 * pi * r * r * r;
    let rho = mass / (v_cyl + v_ball);
    let (m_c, m_s) = (rho * v_cyl, rho * v_ball);
    let axial = 0.5 * m_c * r * r + 0.4 * m_s * r * r;
    let trans = m_c * (r * r / 4.0 + len * len / 12.0)
        + m_s * (0.4 * r * r + len * len / 4.0 + 3.0 * len * r / 8.0);
    let u = if len > 0.0 { [d[0] / len, d[1] / len, d[2] / len] } else { [0.0, 1.0, 0.0] };
    let mut inertia = [[0.0; 3]; 3];
    for (i, row) in inertia.iter_mut().enumerate() {
        for (j, e) in row.iter_mut().enumerate() {
            let id = if i == j { 1.0 } else { 0.0 };
            *e = trans * (id - u[i] * u[j]) + axial * u[i] * u[j];
        }
    }
    solid(mass, com, inertia)
}

/// Sums solids (parallel-axis theorem about the common centre of mass).
fn combine(parts: &[Inertial]) -> Inertial {
    let mass: f64 = parts.iter().map(|p| p.mass).sum();
    let mut com = [0.0; 3];
    if mass > 0.0 {
        for p in parts {
            for (k, c) in com.iter_mut().enumerate() {
                *c += p.mass * p.com[k] / mass;
            }
        }
    }
    let mut inertia = [[0.0; 3]; 3];
    for p in parts {
        let d = sub(p.com, com);
        let d2 = dot(d, d);
        for (i, row) in inertia.iter_mut().enumerate() {
            for (j, e) in row.iter_mut().enumerate() {
                let id = if i == j { 1.0 } else { 0.0 };
                *e += p.inertia[i][j] + p.mass * (d2 * id - d[i] * d[j]);
            }
        }
    }
    Inertial { mass, com, inertia }
}

/// The mass properties of link `li` as the plant gives them to rapier, in link coordinates.
pub fn link_inertial(body: &Body, li: usize) -> Inertial {
    let mut parts = Vec::new();
    let Some(l) = body.links.get(li) else { return combine(&parts) };
    for s in &l.segments {
        match s.mass_model {
            MassModel::SolidBox { center, extents } => {
                let m = s.mass as f64;
                let e = v64(extents);
                let e2 = [e[0] * e[0], e[1] * e[1], e[2] * e[2]];
                let mut inertia = [[0.0; 3]; 3];
                inertia[0][0] = m / 12.0 * (e2[1] + e2[2]);
                inertia[1][1] = m / 12.0 * (e2[0] + e2[2]);
                inertia[2][2] = m / 12.0 * (e2[0] + e2[1]);
                parts.push(solid(m, v64(center), inertia));
            }
            MassModel::Shapes => {
                let m = s.mass as f64 / s.shapes.len().max(1) as f64;
                for sh in &s.shapes {
                    parts.push(match *sh {
                        Shape::Ball { center, radius } => {
                            let i = 0.4 * m * (radius as f64).powi(2);
                            solid(m, v64(center), [[i, 0.0, 0.0], [0.0, i, 0.0], [0.0, 0.0, i]])
                        }
                        Shape::Capsule { a, b, radius } => {
                            capsule_inertial(m, v64(a), v64(b), radius as f64)
                        }
                    });
                }
            }
        }
    }
    combine(&parts)
}

/// The MuJoCo joints of rapier joint `j`: (name suffix, axis, [lower, upper] rad).
pub fn mj_joints(kind: &JointKind) -> Vec<(&'static str, [f64; 3], [f64; 2])> {
    match *kind {
        JointKind::Ball { limits } => ["x", "y", "z"]
            .into_iter()
            .enumerate()
            .map(|(i, n)| {
                let mut axis = [0.0; 3];
                axis[i] = 1.0;
                (n, axis, [limits[i][0] as f64, limits[i][1] as f64])
            })
            .collect(),
        JointKind::Hinge { axis, limits } => {
            vec![("", v64(axis), [limits[0] as f64, limits[1] as f64])]
        }
    }
}

/// The MuJoCo name of the hinge with `suffix` of joint `joint_name`.
pub fn mj_joint_name(joint_name: &str, suffix: &str) -> String {
    if suffix.is_empty() {
        mj_name(joint_name)
    } else {
        format!("{}_{suffix}", mj_name(joint_name))
    }
}

/// Unique MuJoCo names for the muscles, in command order (`mj_name` of each, with `_2`,
/// `_3`... on a repeat).
pub fn muscle_names(body: &Body) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(body.muscles.len());
    for m in &body.muscles {
        let base = mj_name(&m.name);
        let mut name = base.clone();
        let mut k = 2;
        while out.contains(&name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        out.push(name);
    }
    out
}

/// Writes the MJCF model of `body`.
pub fn to_mjcf(body: &Body, opts: &MjcfOptions) -> String {
    let mut x = String::new();
    let _ = writeln!(
        x,
        "<mujoco model=\"{}\">",
        escape(&format!("rollover infant {} months", body.params.age_months))
    );
    let _ = writeln!(
        x,
        "  <!-- Generated by the rollover body command from host-sim/src/body (the mapping is \
         documented in host-sim/src/body/mjcf.rs). {:.1} cm, {:.3} kg, {} links, {} DOF, {} muscles. -->",
        100.0 * body.crown_heel_length(),
        body.mass(),
        body.links.len(),
        body.dof(),
        body.muscles.len()
    );
    let _ =
        writeln!(x, "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"true\">");
    let _ = writeln!(x, "    <lengthrange mode=\"none\"/>");
    let _ = writeln!(x, "  </compiler>");
    if opts.muscles == MuscleLaw::Plant {
        let _ = writeln!(x, "  <size nuser_actuator=\"{}\"/>", PLANT_USER.len());
    }
    let _ = writeln!(
        x,
        "  <option timestep=\"{}\" gravity=\"0 0 {}\" integrator=\"Euler\"/>",
        num(opts.timestep_s as f64),
        num(-(opts.gravity as f64))
    );
    let friction = num(body.params.friction as f64);
    let _ = writeln!(x, "  <default>");
    let _ = writeln!(
        x,
        "    <geom condim=\"3\" friction=\"{friction} 0 0\" contype=\"1\" conaffinity=\"1\" \
         rgba=\"0.93 0.76 0.65 1\"/>"
    );
    let _ = writeln!(x, "    <site size=\"0.002\" rgba=\"0.6 0.1 0.1 1\"/>");
    let _ = writeln!(x, "    <tendon width=\"0.0015\" rgba=\"0.7 0.2 0.2 1\"/>");
    let _ = writeln!(x, "  </default>");
    let _ = writeln!(x, "  <worldbody>");
    let _ = writeln!(x, "    <light pos=\"0 0 2\" dir=\"0 0 -1\"/>");
    let _ = writeln!(
        x,
        "    <geom name=\"floor\" type=\"plane\" size=\"0 0 0.05\" rgba=\"0.8 0.85 0.9 1\"/>"
    );
    // Children of each link along the joint tree.
    let n = body.links.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    let mut joint_of: Vec<Option<usize>> = vec![None; n];
    for (ji, j) in body.joints.iter().enumerate() {
        if j.child < n {
            parent[j.child] = Some(j.parent);
            joint_of[j.child] = Some(ji);
        }
    }
    let names = muscle_names(body);
    for root in (0..n).filter(|&i| parent[i].is_none()) {
        write_body(&mut x, body, root, &parent, &joint_of, &names, 2);
    }
    let _ = writeln!(x, "  </worldbody>");
    let _ = writeln!(x, "  <tendon>");
    for name in &names {
        let _ = writeln!(
            x,
            "    <spatial name=\"{0}\"><site site=\"{0}_origin\"/><site site=\"{0}_insertion\"/></spatial>",
            escape(name)
        );
    }
    let _ = writeln!(x, "  </tendon>");
    let _ = writeln!(x, "  <actuator>");
    if opts.muscles == MuscleLaw::Plant {
        for (m, name) in body.muscles.iter().zip(&names) {
            let h = super::muscles::HillParams::of(m);
            let _ = writeln!(
                x,
                "    <general name=\"{0}\" tendon=\"{0}\" gaintype=\"fixed\" gainprm=\"-1\" \
                 biastype=\"none\" dyntype=\"none\" ctrllimited=\"true\" ctrlrange=\"0 {1}\" \
                 user=\"{2} {3} {4} {5}\"/>",
                escape(name),
                num(PLANT_TENSION_RANGE * m.fmax as f64),
                num(h.fmax as f64),
                num(h.optimal_length as f64),
                num(h.tendon_length as f64),
                num(h.v_max as f64),
            );
        }
        let _ = writeln!(x, "  </actuator>");
        let _ = writeln!(x, "</mujoco>");
        return x;
    }
    let w = fl_half_width();
    let (lmin, lmax) = (1.0 - w, 1.0 + w);
    let (vmax, fpmax) = (mujoco_vmax(), passive_fpmax());
    for (m, name) in body.muscles.iter().zip(&names) {
        let (lopt, tendon) = (m.optimal_length as f64, m.tendon_length as f64);
        let lr = [tendon + MUSCLE_RANGE[0] * lopt, tendon + MUSCLE_RANGE[1] * lopt];
        // `general` with the muscle types rather than the `<muscle>` shortcut: only
        // `general` takes `actearly`. gainprm and biasprm are the muscle's 9 parameters
        // (range, force, scale, lmin, lmax, vmax, fpmax, fvmax), dynprm its time constants.
        let prm = format!(
            "{} {} {} 1 {} {} {} {} {}",
            num(MUSCLE_RANGE[0]),
            num(MUSCLE_RANGE[1]),
            num(m.fmax as f64),
            num(lmin),
            num(lmax),
            num(vmax),
            num(fpmax),
            num(FV_ECCENTRIC_MAX as f64)
        );
        let _ = writeln!(
            x,
            "    <general name=\"{0}\" tendon=\"{0}\" dyntype=\"muscle\" gaintype=\"muscle\" \
             biastype=\"muscle\" dynprm=\"{1} {2} 0\" gainprm=\"{3}\" biasprm=\"{3}\" \
             lengthrange=\"{4} {5}\" actearly=\"true\" ctrllimited=\"true\" ctrlrange=\"0 1\"/>",
            escape(name),
            num(TAU_ACT_S as f64),
            num(TAU_DEACT_S as f64),
            prm,
            num(lr[0]),
            num(lr[1]),
        );
    }
    let _ = writeln!(x, "  </actuator>");
    let _ = writeln!(x, "</mujoco>");
    x
}

fn write_body(
    x: &mut String,
    body: &Body,
    li: usize,
    parent: &[Option<usize>],
    joint_of: &[Option<usize>],
    names: &[String],
    depth: usize,
) {
    let ind = "  ".repeat(depth);
    let l = &body.links[li];
    let o = v64(l.origin);
    let placement = match parent[li] {
        // The root: build frame (y up) turned to MuJoCo's z up, +90 degrees about x.
        None => format!(
            "pos=\"{}\" quat=\"{} {} 0 0\"",
            vec3([o[0], -o[2], o[1]]),
            num(std::f64::consts::FRAC_1_SQRT_2),
            num(std::f64::consts::FRAC_1_SQRT_2)
        ),
        Some(p) => format!("pos=\"{}\"", vec3(sub(o, v64(body.links[p].origin)))),
    };
    let _ = writeln!(x, "{ind}<body name=\"{}\" {placement}>", escape(&mj_name(&l.name)));
    match joint_of[li] {
        None => {
            let _ = writeln!(x, "{ind}  <freejoint name=\"root\"/>");
        }
        Some(ji) => {
            let j = &body.joints[ji];
            let pos = sub(v64(j.anchor), o);
            for (suffix, axis, range) in mj_joints(&j.kind) {
                let _ = writeln!(
                    x,
                    "{ind}  <joint name=\"{}\" type=\"hinge\" pos=\"{}\" axis=\"{}\" \
                     limited=\"true\" range=\"{} {}\" stiffness=\"{}\" damping=\"{}\"/>",
                    escape(&mj_joint_name(&j.name, suffix)),
                    vec3(pos),
                    vec3(axis),
                    num(range[0]),
                    num(range[1]),
                    num(j.stiffness as f64),
                    num(j.damping as f64)
                );
            }
        }
    }
    let inertial = link_inertial(body, li);
    let i = inertial.inertia;
    let _ = writeln!(
        x,
        "{ind}  <inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {} {} {} {} {}\"/>",
        vec3(inertial.com),
        num(inertial.mass),
        num(i[0][0]),
        num(i[1][1]),
        num(i[2][2]),
        num(i[0][1]),
        num(i[0][2]),
        num(i[1][2])
    );
    for s in &l.segments {
        for (k, sh) in s.shapes.iter().enumerate() {
            let gname = escape(&format!("{}_{k}", mj_name(&s.name)));
            match *sh {
                Shape::Ball { center, radius } => {
                    let _ = writeln!(
                        x,
                        "{ind}  <geom name=\"{gname}\" type=\"sphere\" pos=\"{}\" size=\"{}\"/>",
                        vec3(v64(center)),
                        num(radius as f64)
                    );
                }
                Shape::Capsule { a, b, radius } => {
                    let _ = writeln!(
                        x,
                        "{ind}  <geom name=\"{gname}\" type=\"capsule\" fromto=\"{} {}\" size=\"{}\"/>",
                        vec3(v64(a)),
                        vec3(v64(b)),
                        num(radius as f64)
                    );
                }
            }
        }
    }
    for (m, name) in body.muscles.iter().zip(names) {
        for (att, end) in [(m.origin(), "origin"), (m.insertion(), "insertion")] {
            if att.link == li {
                let _ = writeln!(
                    x,
                    "{ind}  <site name=\"{}_{end}\" pos=\"{}\"/>",
                    escape(name),
                    vec3(v64(att.point))
                );
            }
        }
    }
    for child in (0..body.links.len()).filter(|&c| parent[c] == Some(li)) {
        write_body(x, body, child, parent, joint_of, names, depth + 1);
    }
    let _ = writeln!(x, "{ind}</body>");
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]

    use super::*;
    use crate::body::BodyParams;
    use crate::body::muscles::{MUSCLE_COUNT, passive_force_length};
    use crate::plant::{InfantPlant, PlantConfig};
    use rapier3d::prelude::{ColliderBuilder, MassProperties, Pose, SharedShape, Vector};
    use std::collections::BTreeMap;

    /// One element of the parsed document: its name, attributes and depth.
    #[derive(Debug)]
    struct Element {
        name: String,
        attrs: BTreeMap<String, String>,
        /// Names of the enclosing elements, outermost first.
        path: Vec<String>,
    }

    fn unescape(v: &str) -> String {
        let mut out = String::new();
        let mut rest = v;
        while let Some(i) = rest.find('&') {
            out.push_str(&rest[..i]);
            let j = rest[i..].find(';').unwrap_or_else(|| panic!("unterminated entity in {v}"));
            let ent = &rest[i + 1..i + j];
            out.push(match ent {
                "amp" => '&',
                "lt" => '<',
                "gt" => '>',
                "quot" => '"',
                "apos" => '\'',
                e if e.starts_with('#') => char::from_u32(e[1..].parse().unwrap()).unwrap(),
                e => panic!("unknown entity &{e};"),
            });
            rest = &rest[i + j + 1..];
        }
        out.push_str(rest);
        out
    }

    /// A small strict XML reader for what the writer emits: elements with double-quoted
    /// attributes, comments, no text content. Panics on anything malformed: an unmatched or
    /// misnested tag, a bad attribute, a raw `<` or `&` in a value, a repeated attribute,
    /// text outside tags, more than one root.
    fn parse(xml: &str) -> Vec<Element> {
        let mut out = Vec::new();
        let mut stack: Vec<String> = Vec::new();
        let mut roots = 0;
        let mut rest = xml;
        loop {
            let Some(lt) = rest.find('<') else {
                assert!(rest.trim().is_empty(), "text outside tags: {rest:?}");
                break;
            };
            assert!(rest[..lt].trim().is_empty(), "text outside tags: {:?}", &rest[..lt]);
            rest = &rest[lt..];
            if let Some(c) = rest.strip_prefix("<!--") {
                let end = c.find("-->").unwrap_or_else(|| panic!("unterminated comment"));
                assert!(!c[..end].contains("--"), "'--' inside a comment");
                rest = &c[end + 3..];
                continue;
            }
            let gt = rest.find('>').unwrap_or_else(|| panic!("unterminated tag"));
            let tag = &rest[1..gt];
            rest = &rest[gt + 1..];
            assert!(!tag.contains('<'), "'<' inside tag {tag:?}");
            if let Some(name) = tag.strip_prefix('/') {
                let open = stack.pop().unwrap_or_else(|| panic!("close tag {name} unopened"));
                assert_eq!(open, name.trim(), "misnested tags");
                continue;
            }
            let (body, self_closing) = match tag.strip_suffix('/') {
                Some(b) => (b, true),
                None => (tag, false),
            };
            let name_end = body.find(char::is_whitespace).unwrap_or(body.len());
            let name = &body[..name_end];
            assert!(
                !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
                "bad element name {name:?}"
            );
            let mut attrs = BTreeMap::new();
            let mut a = body[name_end..].trim_start();
            while !a.is_empty() {
                let eq = a.find('=').unwrap_or_else(|| panic!("attribute without '=': {a:?}"));
                let key = a[..eq].trim();
                assert!(
                    !key.is_empty() && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
                    "bad attribute name {key:?} in <{name}>"
                );
                let v = a[eq + 1..].strip_prefix('"').unwrap_or_else(|| panic!("unquoted {key}"));
                let close = v.find('"').unwrap_or_else(|| panic!("unterminated value of {key}"));
                let value = &v[..close];
                assert!(!value.contains('<'), "raw '<' in {key}");
                let value = unescape(value);
                assert!(attrs.insert(key.to_string(), value).is_none(), "repeated {key}");
                let after = &v[close + 1..];
                assert!(
                    after.is_empty() || after.starts_with(char::is_whitespace),
                    "no space after attribute {key}"
                );
                a = after.trim_start();
            }
            if stack.is_empty() {
                roots += 1;
            }
            out.push(Element { name: name.to_string(), attrs, path: stack.clone() });
            if !self_closing {
                stack.push(name.to_string());
            }
        }
        assert!(stack.is_empty(), "unclosed elements: {stack:?}");
        assert_eq!(roots, 1, "one root element");
        out
    }

    fn nums(s: &str) -> Vec<f64> {
        s.split_whitespace().map(|t| t.parse::<f64>().unwrap()).collect()
    }

    fn body5() -> Body {
        Body::new(BodyParams::at_age(5.0)).unwrap()
    }

    /// The plant-law actuators: one pull per tendon, in command order, its tension the
    /// control (gain -1, no bias, no dynamics), up to 3 fmax.
    #[test]
    fn plant_law_actuators_are_tension_controls_on_the_same_tendons() {
        let body = body5();
        let xml = to_mjcf(&body, &MjcfOptions::default());
        let doc = parse(&xml);
        let acts: Vec<&Element> = doc
            .iter()
            .filter(|e| e.name == "general" && e.path.last().is_some_and(|p| p == "actuator"))
            .collect();
        assert_eq!(acts.len(), MUSCLE_COUNT);
        for ((a, m), name) in acts.iter().zip(&body.muscles).zip(muscle_names(&body)) {
            assert_eq!((a.attrs["name"].as_str(), a.attrs["tendon"].as_str()), (&*name, &*name));
            assert_eq!(a.attrs["gaintype"], "fixed");
            assert_eq!(nums(&a.attrs["gainprm"]), [-1.0]);
            assert_eq!(
                (a.attrs["biastype"].as_str(), a.attrs["dyntype"].as_str()),
                ("none", "none")
            );
            let r = nums(&a.attrs["ctrlrange"]);
            assert_eq!(r[0], 0.0);
            assert!((r[1] - PLANT_TENSION_RANGE * m.fmax as f64).abs() < 1e-6 * r[1], "{}", m.name);
            // The Hill constants, bit for bit as f32.
            let h = crate::body::muscles::HillParams::of(m);
            let user: Vec<f32> = nums(&a.attrs["user"]).iter().map(|&v| v as f32).collect();
            assert_eq!(user, [h.fmax, h.optimal_length, h.tendon_length, h.v_max], "{}", m.name);
        }
        // Everything before the actuators but the user data's size is the MuJoCo-law model's.
        let head = |x: &str| {
            let h = &x[..x.find("<actuator>").unwrap()];
            h.lines().filter(|l| !l.contains("<size nuser_actuator")).collect::<String>()
        };
        let mujoco =
            to_mjcf(&body, &MjcfOptions { muscles: MuscleLaw::MuJoCo, ..MjcfOptions::default() });
        assert_eq!(head(&xml), head(&mujoco));
    }

    #[test]
    fn mjcf_has_the_bodies_joints_muscles_and_mass_of_the_rapier_body() {
        let body = body5();
        let xml =
            to_mjcf(&body, &MjcfOptions { muscles: MuscleLaw::MuJoCo, ..MjcfOptions::default() });
        let doc = parse(&xml);
        assert_eq!(doc[0].name, "mujoco");
        let all = |n: &'static str| doc.iter().filter(move |e| e.name == n);

        // One MuJoCo body per rapier link, nested in the worldbody; one free root.
        let bodies: Vec<&Element> = all("body").collect();
        assert_eq!(bodies.len(), body.links.len());
        assert_eq!(bodies.len(), 11);
        assert!(bodies.iter().all(|b| b.path.contains(&"worldbody".to_string())));
        assert_eq!(all("freejoint").count(), 1);

        // 146 muscle actuators on 146 two-site tendons, in command order.
        let acts: Vec<&Element> =
            all("general").filter(|e| e.path.last().is_some_and(|p| p == "actuator")).collect();
        assert_eq!(acts.len(), MUSCLE_COUNT);
        assert_eq!(acts.len(), 146);
        let names = muscle_names(&body);
        let tendons: Vec<&Element> = all("spatial").collect();
        assert_eq!(tendons.len(), 146);
        let sites: BTreeMap<&str, &Element> = all("site")
            .filter(|e| e.path.last().is_some_and(|p| p == "body"))
            .map(|e| (e.attrs["name"].as_str(), e))
            .collect();
        assert_eq!(sites.len(), 2 * 146, "site names unique");
        // Each tendon's path: its origin site, then its insertion site.
        let refs: Vec<&str> = all("site")
            .filter(|e| e.path.last().is_some_and(|p| p == "spatial"))
            .map(|e| e.attrs["site"].as_str())
            .collect();
        let want: Vec<String> =
            names.iter().flat_map(|n| [format!("{n}_origin"), format!("{n}_insertion")]).collect();
        assert_eq!(refs, want);
        for (t, n) in tendons.iter().zip(&names) {
            assert_eq!(&t.attrs["name"], n);
        }
        for (k, (a, m)) in acts.iter().zip(&body.muscles).enumerate() {
            assert_eq!(a.attrs["name"], names[k]);
            assert_eq!(a.attrs["tendon"], names[k]);
            assert_eq!(a.attrs["dyntype"], "muscle");
            assert_eq!(a.attrs["gaintype"], "muscle");
            assert_eq!(a.attrs["biastype"], "muscle");
            let g = nums(&a.attrs["gainprm"]);
            assert_eq!(g.len(), 9);
            assert!((g[2] - m.fmax as f64).abs() <= 1e-6 * m.fmax as f64);
            // Normalised length (L - tendon) / L_opt, as in the plant.
            let lr = nums(&a.attrs["lengthrange"]);
            let l0 = (lr[1] - lr[0]) / (g[1] - g[0]);
            assert!((l0 - m.optimal_length as f64).abs() < 1e-6, "{}", m.name);
            let neutral = (m.tendon_length + m.optimal_length) as f64;
            assert!((g[0] + (neutral - lr[0]) / l0 - 1.0).abs() < 1e-5);
            let dyn_ = nums(&a.attrs["dynprm"]);
            assert_eq!([dyn_[0] as f32, dyn_[1] as f32], [TAU_ACT_S, TAU_DEACT_S]);
            // Each tendon runs from the origin site on the origin link to the insertion site.
            let o = sites[format!("{}_origin", names[k]).as_str()];
            let i = sites[format!("{}_insertion", names[k]).as_str()];
            let link_name = |li: usize| mj_name(&body.links[li].name);
            assert_eq!(o.path.last().unwrap(), "body");
            let owner = |site: &Element| {
                // The innermost enclosing body: find the body element just before the site.
                let pos = doc.iter().position(|e| std::ptr::eq(e, site)).unwrap();
                let depth = site.path.len();
                doc[..pos]
                    .iter()
                    .rev()
                    .find(|e| e.name == "body" && e.path.len() == depth - 1)
                    .map(|e| e.attrs["name"].clone())
                    .unwrap()
            };
            assert_eq!(owner(o), link_name(m.origin().link), "{}", m.name);
            assert_eq!(owner(i), link_name(m.insertion().link), "{}", m.name);
        }

        // Total mass equals the rapier body's (rapier computes it on the first step).
        let xml_mass: f64 = all("inertial").map(|e| nums(&e.attrs["mass"])[0]).sum();
        let mut plant = InfantPlant::new(&body, PlantConfig::default()).unwrap();
        plant.tick(&[0.0; MUSCLE_COUNT]).unwrap();
        let rapier_mass = plant.simulated_mass() as f64;
        assert!((xml_mass - rapier_mass).abs() <= 1e-6 * rapier_mass, "{xml_mass} {rapier_mass}");
        assert!((xml_mass - body.mass() as f64).abs() <= 1e-6 * xml_mass);

        // Every joint range (and stiffness and damping) is the rapier joint's.
        let joints: BTreeMap<&str, &Element> =
            all("joint").map(|e| (e.attrs["name"].as_str(), e)).collect();
        assert_eq!(joints.len(), body.dof());
        assert_eq!(joints.len(), 22);
        for j in &body.joints {
            for (suffix, axis, range) in mj_joints(&j.kind) {
                let e = joints[mj_joint_name(&j.name, suffix).as_str()];
                assert_eq!(e.attrs["type"], "hinge");
                let r = nums(&e.attrs["range"]);
                assert!((r[0] - range[0]).abs() < 1e-7 && (r[1] - range[1]).abs() < 1e-7);
                let want = match j.kind {
                    JointKind::Ball { limits } => {
                        limits[["x", "y", "z"].iter().position(|s| *s == suffix).unwrap()]
                    }
                    JointKind::Hinge { limits, .. } => limits,
                };
                assert_eq!([r[0] as f32, r[1] as f32], want, "{}", j.name);
                let ax = nums(&e.attrs["axis"]);
                assert!((0..3).all(|k| (ax[k] - axis[k]).abs() < 1e-7));
                assert_eq!(nums(&e.attrs["stiffness"])[0] as f32, j.stiffness);
                assert_eq!(nums(&e.attrs["damping"])[0] as f32, j.damping);
                // The hinge sits at the rapier anchor.
                let p = nums(&e.attrs["pos"]);
                let want = j.anchor - body.links[j.child].origin;
                assert!((p[0] - want.x as f64).abs() < 1e-6);
                assert!((p[1] - want.y as f64).abs() < 1e-6);
                assert!((p[2] - want.z as f64).abs() < 1e-6);
            }
        }

        // Contact: a floor plane, friction as in rapier on every geom.
        assert_eq!(
            all("geom").filter(|g| g.attrs.get("type").is_some_and(|t| t == "plane")).count(),
            1
        );
        let geom_default = all("geom").find(|g| g.path.last().is_some_and(|p| p == "default"));
        let f = nums(&geom_default.unwrap().attrs["friction"]);
        assert_eq!([f[0] as f32, f[1] as f32, f[2] as f32], [body.params.friction, 0.0, 0.0]);
        let n_shapes: usize =
            body.links.iter().flat_map(|l| &l.segments).map(|s| s.shapes.len()).sum();
        assert_eq!(
            all("geom").filter(|g| g.path.last().is_some_and(|p| p == "body")).count(),
            n_shapes
        );
        assert!(xml.contains("timestep=\"0.002\""));
    }

    /// The inertial of every link matches what rapier computes from the plant's shapes and
    /// additional mass properties.
    #[test]
    fn mjcf_link_inertia_matches_rapier() {
        let body = body5();
        for (li, l) in body.links.iter().enumerate() {
            let mut mp = MassProperties::default();
            for s in &l.segments {
                match s.mass_model {
                    MassModel::SolidBox { center, extents } => {
                        let e2 = extents * extents;
                        let inertia =
                            Vector::new(e2.y + e2.z, e2.x + e2.z, e2.x + e2.y) * (s.mass / 12.0);
                        mp += MassProperties::new(center, s.mass, inertia);
                    }
                    MassModel::Shapes => {
                        let m = s.mass / s.shapes.len() as f32;
                        for sh in &s.shapes {
                            // The mass the plant gives the collider (`ColliderBuilder::mass`),
                            // placed where the plant places it.
                            mp += match *sh {
                                Shape::Ball { center, radius } => {
                                    ColliderBuilder::new(SharedShape::ball(radius))
                                        .mass(m)
                                        .build()
                                        .mass_properties()
                                        .transform_by(&Pose::from_translation(center))
                                }
                                Shape::Capsule { a, b, radius } => {
                                    ColliderBuilder::new(SharedShape::capsule(a, b, radius))
                                        .mass(m)
                                        .build()
                                        .mass_properties()
                                }
                            };
                        }
                    }
                }
            }
            let ours = link_inertial(&body, li);
            assert!((ours.mass - mp.mass() as f64).abs() < 1e-6 * ours.mass, "{}", l.name);
            let com = mp.local_com;
            for (k, c) in [com.x, com.y, com.z].iter().enumerate() {
                assert!((ours.com[k] - *c as f64).abs() < 1e-6, "{} com", l.name);
            }
            let m = mp.reconstruct_inertia_matrix();
            let scale = ours.inertia[0][0].max(ours.inertia[1][1]).max(ours.inertia[2][2]);
            for i in 0..3 {
                for j in 0..3 {
                    let r = m.col(j)[i] as f64;
                    assert!(
                        (ours.inertia[i][j] - r).abs() < 1e-4 * scale,
                        "{} I[{i}][{j}]: {} vs rapier {r}",
                        l.name,
                        ours.inertia[i][j]
                    );
                }
            }
        }
    }

    #[test]
    fn mjcf_escapes_and_names() {
        assert_eq!(escape("a<b & \"c\" 'd'>"), "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;");
        assert_eq!(mj_name("left rectus abdominis (lower)"), "left_rectus_abdominis_lower");
        assert_eq!(mj_name("  A--b  "), "a_b");
        let body = body5();
        let names = muscle_names(&body);
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len());
        // The reader rejects what is not well-formed.
        for bad in ["<a><b></a></b>", "<a x=\"1\" x=\"2\"/>", "<a x=1/>", "<a/><b/>", "<a>"] {
            assert!(std::panic::catch_unwind(|| parse(bad)).is_err(), "{bad}");
        }
    }

    #[test]
    fn mjcf_muscle_curves_are_fitted() {
        // Same curvature at the optimum.
        let w = fl_half_width();
        assert!((w * w / 2.0 - FL_GAMMA as f64).abs() < 1e-6);
        // Force-velocity: the fitted vmax beats matching the slope at zero (4 L_opt/s).
        let vmax = mujoco_vmax();
        assert!((7.0..8.5).contains(&vmax), "{vmax}");
        assert!(force_velocity_rms(vmax) < 0.09, "{}", force_velocity_rms(vmax));
        assert!(force_velocity_rms(vmax) < 0.5 * force_velocity_rms(4.0));
        for v in [-0.9f32, -0.3, -0.05, 0.0, 0.05, 0.3, 2.0] {
            let d = hill_force_velocity(v as f64) - crate::body::muscles::force_velocity(v) as f64;
            assert!(d.abs() < 1e-5, "{v}");
        }
        // The passive fit stays within 0.04 of Fmax over 1.0-1.4.
        let fp = passive_fpmax();
        assert!((0.4..0.9).contains(&fp), "{fp}");
        for i in 0..=40 {
            let l = 1.0 + 0.01 * i as f64;
            let ours = fp * mujoco_passive_shape(l, 1.0 + w);
            let thelen = passive_force_length(l as f32) as f64;
            assert!((ours - thelen).abs() < 0.04, "{l}: {ours} vs {thelen}");
        }
    }
}
