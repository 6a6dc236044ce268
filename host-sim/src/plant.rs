//! The plant: the infant body in a rapier3d world behind the 20 ms tick.
//!
//! [`InfantPlant::tick`] takes the 146 commands of one controller tick, holds them for 20 ms
//! of simulated time while the physics advances in [`PlantConfig::physics_step_s`] steps
//! (2 ms: the probe measured the same rolling statistics at 1 and 2 ms, at twice the speed),
//! and answers with the next [`SensorFrame`]: the sequence number +1 and gravity in the head
//! frame (x anterior, y the head's left, z cranial; see `rollover_core::sense`). The head rides
//! on the chest (the neck is fixed), so its frame is the chest link's: at the build pose the
//! chest's local +y is anterior, +z the infant's left and +x cranial.
//!
//! Every physics step: each muscle's activation advances (activation dynamics), its path
//! length and lengthening velocity are read from the two links, and its Hill force is applied
//! at both attachment points, equal and opposite along the line (rapier's user forces persist,
//! so they are reset first; the forces are summed per link with rapier's own arithmetic and
//! written once per link, bit for bit what one `add_force_at_point` per muscle end gives).
//! Passive joint viscoelasticity is rapier's force-based joint motor towards the neutral
//! pose, limits are rapier joint limits.
//!
//! Speed: rapier's step takes most of the plant's time (the joint rows rebuilt and solved on
//! every substep, the narrow phase of the collider pairs, the contact constraints), the 146
//! muscles the rest; BENCHMARKS.md ("Issue 8, part 3: where the time goes") has the shares. The
//! runs are chaotic (a one-ulp change of the muscle forces gives another run for the same
//! seed), so everything that changes bits (a 4 ms step, `filter_jointed_pairs`, fewer
//! stabilization passes) is an option here, not the default.
//!
//! Determinism: rapier is built with `enhanced-determinism` (workspace `Cargo.toml`) and
//! nothing here depends on time, threads or hash order, so the same body, commands and steps
//! give the same bits on one machine.
//!
//! Health, checked after every tick: every position and velocity finite, no link faster than
//! [`PlantConfig::max_speed_m_s`] or spinning faster than [`PlantConfig::max_spin_rad_s`], no
//! joint's two anchors further apart than [`PlantConfig::max_joint_separation_m`]. A failure is
//! a [`PlantError`] naming the tick and the body part; the plant is then not to be ticked
//! again.

use crate::body::Body;
use crate::body::joints::JointKind;
use crate::body::muscles::{HillParams, MUSCLE_COUNT, activation_step};
use crate::body::segments::MassModel;
use crate::body::segments::{Shape, link};
use rapier3d::prelude::*;
use rollover_core::config::TICK_S;
use rollover_core::{CommandFrame, SensorFrame};

/// Largest velocity (m/s, or rad/s for angular limits) rapier may use to correct a joint or
/// contact violation: 20, about half the fastest a muscle can swing a limb (v_max L_opt / rho
/// = 10 x 0.08 / 0.02 = 40 rad/s). With rapier's default 3, limits were passed by up to 1 rad.
pub const MAX_CORRECTIVE_VELOCITY: f32 = 20.0;

/// Standard gravity, m/s^2.
pub const GRAVITY: f32 = 9.81;

/// How the plant integrates and what it tolerates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantConfig {
    /// Physics step, s; must divide the 20 ms tick.
    pub physics_step_s: f32,
    /// Solver iterations per step (rapier's default is 4): 8. Fewer leave the joint
    /// constraints unconverged, which changes the limbs' dynamics, not only the joints'
    /// separation: floating without floor or gravity under the same commands, every joint's
    /// rotation after 0.1 s is 1.39 deg (median over the joints) from 30 iterations' at 3
    /// iterations, 0.43 at 6 and 0.25 at 8, and the MuJoCo twin's is 0.25 deg from 8
    /// iterations' (`scripts/mujoco-bench.py --in-air`; BENCHMARKS.md, "Issue 25": the
    /// plant had 3 until then, and the twin repeated its recorded rolls less often).
    pub solver_iterations: usize,
    /// Largest tolerated distance between a joint's two anchors, m (2 cm: the probe's worst
    /// was 5 mm; more means the joint is coming apart).
    pub max_joint_separation_m: f32,
    /// Largest tolerated link speed, m/s (20 m/s: a kicking infant's foot reaches 1-2 m/s,
    /// the probe's worst link 7 m/s; beyond 20 the integration has blown up).
    pub max_speed_m_s: f32,
    /// Largest tolerated link angular speed, rad/s (300 rad/s, ten times any limb's
    /// plausible rate).
    pub max_spin_rad_s: f32,
    /// Keep jointed links (and the pelvis and chest) out of the broad phase with per-link
    /// collision groups (default off). Their contacts are disabled by the joints anyway, so
    /// the model is the same, but the broad phase no longer keeps their ~75 of ~180 collider
    /// pairs (6 % of the step). Off by default because the remaining pairs are then ordered
    /// differently in rapier's contact graph, which changes the rounding of the contact
    /// solve: same model, different bits, and (the runs being chaotic) a different run for
    /// the same seed.
    pub filter_jointed_pairs: bool,
    /// Stabilization (relax) passes per solver iteration (rapier's default, 1). 0 saves 9 %
    /// of the step but leaves the bias velocities of the position correction in the bodies.
    pub stabilization_iterations: usize,
    /// No floor and no gravity: the body floats where it was built and moves by its muscles
    /// alone (default off). `rollover in-air` compares the limbs' dynamics without contact
    /// with the MuJoCo twin's this way.
    pub in_air: bool,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            physics_step_s: 0.002,
            solver_iterations: 8,
            max_joint_separation_m: 0.02,
            max_speed_m_s: 20.0,
            max_spin_rad_s: 300.0,
            filter_jointed_pairs: false,
            stabilization_iterations: 1,
            in_air: false,
        }
    }
}

impl PlantConfig {
    /// An empty rapier world with the plant's gravity (-y, [`GRAVITY`]) and solver settings:
    /// the one place they are set, so that a probe of the joints (`tests/joint_damping.rs`)
    /// steps exactly as the plant does.
    pub fn physics_world(&self) -> PhysicsWorld {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, if self.in_air { 0.0 } else { -GRAVITY }, 0.0);
        world.integration_parameters.dt = self.physics_step_s;
        world.integration_parameters.num_solver_iterations = self.solver_iterations;
        // Joint limits are solver constraints whose position correction rapier caps at
        // 3 m/s (rad/s for angles) by default; a light limb driven by infant-range torques
        // swings faster than that, and hips then passed their limits by up to a radian.
        // MAX_CORRECTIVE_VELOCITY lets the limits catch up within a step or two.
        world.integration_parameters.normalized_max_corrective_velocity = MAX_CORRECTIVE_VELOCITY;
        // No continuous collision detection: rapier's CCD only acts on a body moving more than
        // half its thinnest collider (the hand: 1.7 cm) in one step, against fixed colliders;
        // the fastest link (3.4 m/s in 3000 s runs) covers 7 mm per 2 ms step, and the floor is
        // a half-space that cannot be tunnelled through. The CCD pass then only costs its
        // per-step checks (1.6 % of the step); without it the runs are bit-identical.
        world.integration_parameters.max_ccd_substeps = 0;
        world.integration_parameters.num_internal_stabilization_iterations =
            self.stabilization_iterations;
        world
    }
}

/// The rapier joint of one body joint: its limits, and its passive spring-damper as a
/// force-based motor towards the neutral pose on every axis (`stiffness` N m/rad, `damping`
/// N m s/rad), anchored at `anchor1` and `anchor2` in the parent's and the child's frames (m);
/// the two links do not collide.
pub fn rapier_joint(
    kind: &JointKind,
    anchor1: Vector,
    anchor2: Vector,
    stiffness: f32,
    damping: f32,
) -> GenericJoint {
    let (k, d) = (stiffness, damping);
    match *kind {
        JointKind::Ball { limits } => {
            let mut b = SphericalJointBuilder::new()
                .local_anchor1(anchor1)
                .local_anchor2(anchor2)
                .contacts_enabled(false);
            for (i, ax) in
                [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ].into_iter().enumerate()
            {
                b = b
                    .limits(ax, limits[i])
                    .motor_model(ax, MotorModel::ForceBased)
                    .motor_position(ax, 0.0, k, d);
            }
            b.into()
        }
        JointKind::Hinge { axis, limits } => RevoluteJointBuilder::new(axis)
            .local_anchor1(anchor1)
            .local_anchor2(anchor2)
            .limits(limits)
            .contacts_enabled(false)
            .motor_model(MotorModel::ForceBased)
            .motor_position(0.0, k, d)
            .into(),
    }
}

/// What went wrong in the plant.
#[derive(Clone, Debug, PartialEq)]
pub enum PlantError {
    /// The configuration is unusable.
    Config(String),
    /// A command was NaN or infinite (muscle index).
    BadCommand {
        /// Tick that received it.
        tick: u64,
        /// Muscle index.
        muscle: usize,
    },
    /// A position or velocity became NaN or infinite.
    NonFinite {
        /// Tick at which it was detected.
        tick: u64,
        /// Link name.
        part: String,
    },
    /// A joint's anchors drifted apart.
    JointSeparated {
        /// Tick.
        tick: u64,
        /// Joint name.
        part: String,
        /// Separation, m.
        separation_m: f32,
    },
    /// A link moved implausibly fast.
    Runaway {
        /// Tick.
        tick: u64,
        /// Link name.
        part: String,
        /// Speed (m/s) or spin (rad/s).
        speed: f32,
        /// "m/s" or "rad/s".
        unit: &'static str,
    },
}

impl std::fmt::Display for PlantError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlantError::Config(s) => write!(f, "plant configuration: {s}"),
            PlantError::BadCommand { tick, muscle } => {
                write!(f, "tick {tick}: command of muscle {muscle} is not finite")
            }
            PlantError::NonFinite { tick, part } => {
                write!(f, "tick {tick}: {part} has a NaN or infinite position or velocity")
            }
            PlantError::JointSeparated { tick, part, separation_m } => write!(
                f,
                "tick {tick}: {part} joint came apart ({:.1} mm between its anchors)",
                separation_m * 1e3
            ),
            PlantError::Runaway { tick, part, speed, unit } => {
                write!(f, "tick {tick}: {part} runaway at {speed:.1} {unit}")
            }
        }
    }
}

impl std::error::Error for PlantError {}

pub use crate::body::segments::LinkPose;

/// A complete, restorable state of the plant: the rapier sets (bodies with their velocities,
/// colliders, joints, contacts with their warm-start impulses, broad phase and islands), the
/// muscle activations and the counters. Restoring it and applying the same commands
/// reproduces the same ticks.
#[derive(Clone)]
pub struct PlantState {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd_solver: CCDSolver,
    activation: Vec<f32>,
    seq: u32,
    tick: u64,
}

impl PlantState {
    /// The tick count at which it was taken.
    pub fn tick(&self) -> u64 {
        self.tick
    }
}

/// A muscle resolved to link indices (into [`InfantPlant::links`]), with its Hill constants.
#[derive(Clone, Copy, Debug)]
struct MuscleRt {
    origin: usize,
    origin_point: Vector,
    insertion: usize,
    insertion_point: Vector,
    hill: HillParams,
}

/// What the muscle loop reads of one link, copied once per physics step.
#[derive(Clone, Copy, Debug)]
struct LinkKinematics {
    pose: Pose,
    vels: RigidBodyVelocity<f32>,
    world_com: Vector,
}

/// The muscle forces on one link, summed over a physics step.
#[derive(Clone, Copy, Debug)]
struct LinkLoad {
    force: Vector,
    torque: Vector,
}

impl LinkLoad {
    const ZERO: Self = Self { force: Vector::ZERO, torque: Vector::ZERO };
}

/// A joint resolved to rapier handles, for the health check.
#[derive(Clone, Debug)]
struct JointRt {
    name: String,
    parent: RigidBodyHandle,
    child: RigidBodyHandle,
    anchor1: Vector,
    anchor2: Vector,
}

/// The infant in its rapier world.
pub struct InfantPlant {
    body: Body,
    config: PlantConfig,
    world: PhysicsWorld,
    links: Vec<RigidBodyHandle>,
    joints: Vec<JointRt>,
    muscles: Vec<MuscleRt>,
    activation: Vec<f32>,
    /// Per-step scratch of the muscle loop (one entry per link), kept to avoid allocation.
    kinematics: Vec<LinkKinematics>,
    loads: Vec<LinkLoad>,
    steps_per_tick: u32,
    seq: u32,
    tick: u64,
}

impl InfantPlant {
    /// Puts `body` on the floor, supine, at its neutral pose, at rest, all muscles relaxed.
    pub fn new(body: &Body, config: PlantConfig) -> Result<Self, PlantError> {
        let steps = TICK_S / config.physics_step_s;
        let steps_per_tick = steps.round();
        if !(config.physics_step_s > 0.0 && (steps - steps_per_tick).abs() < 1e-3)
            || steps_per_tick < 1.0
        {
            return Err(PlantError::Config(format!(
                "physics step {} s does not divide the {TICK_S} s tick",
                config.physics_step_s
            )));
        }
        if config.solver_iterations == 0 {
            return Err(PlantError::Config("solver iterations must be >= 1".into()));
        }
        let mut world = config.physics_world();

        // Collision groups. By default group 2 is the floor and group 1 the body: body parts
        // collide with the floor and with each other, and the pairs joined by a joint are
        // excluded by `contacts_enabled(false)` (in the narrow phase, pair by pair, every
        // step). With `filter_jointed_pairs`, link i is group bit i and the floor bit 31, and a
        // link's filter leaves out the links it is jointed to and, for the pelvis and the
        // chest, each other (the abdomen lies between them): the broad phase then never makes
        // those pairs.
        let n_links = body.links.len();
        if config.filter_jointed_pairs && n_links > 31 {
            return Err(PlantError::Config(format!("{n_links} links: at most 31")));
        }
        let all_links = (1u32 << n_links) - 1;
        let mut link_filter: Vec<u32> = (0..n_links).map(|i| all_links & !(1 << i)).collect();
        let mut exclude = |a: usize, b: usize| {
            if a < n_links && b < n_links {
                link_filter[a] &= !(1 << b);
                link_filter[b] &= !(1 << a);
            }
        };
        for j in &body.joints {
            exclude(j.parent, j.child);
        }
        exclude(link::PELVIS, link::CHEST);
        const FLOOR_BIT: u32 = 1 << 31;
        let floor_groups = if config.filter_jointed_pairs {
            InteractionGroups::new(
                Group::from_bits_truncate(FLOOR_BIT),
                Group::from_bits_truncate(all_links),
                InteractionTestMode::And,
            )
        } else {
            InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And)
        };
        let friction = body.params.friction;
        // The floor is a half-space (y <= 0): an unbounded plane whose contacts with the
        // body's capsules and spheres are cheaper to compute than a large box's.
        if !config.in_air {
            world.insert(
                RigidBodyBuilder::fixed(),
                ColliderBuilder::new(SharedShape::halfspace(Vector::Y))
                    .friction(friction)
                    .collision_groups(floor_groups),
            );
        }

        let mut links = Vec::with_capacity(body.links.len());
        for (li, l) in body.links.iter().enumerate() {
            let body_groups = if config.filter_jointed_pairs {
                InteractionGroups::new(
                    Group::from_bits_truncate(1 << li),
                    Group::from_bits_truncate(link_filter[li] | FLOOR_BIT),
                    InteractionTestMode::And,
                )
            } else {
                InteractionGroups::new(
                    Group::GROUP_1,
                    Group::GROUP_1 | Group::GROUP_2,
                    InteractionTestMode::And,
                )
            };
            let mut rb = RigidBodyBuilder::dynamic()
                .translation(l.origin)
                .can_sleep(false)
                .angular_damping(0.0);
            for s in &l.segments {
                if let MassModel::SolidBox { center, extents } = s.mass_model {
                    let e2 = extents * extents;
                    let inertia =
                        Vector::new(e2.y + e2.z, e2.x + e2.z, e2.x + e2.y) * (s.mass / 12.0);
                    rb =
                        rb.additional_mass_properties(MassProperties::new(center, s.mass, inertia));
                }
            }
            let h = world.insert_body(rb);
            for s in &l.segments {
                let shape_mass = match s.mass_model {
                    MassModel::Shapes => s.mass / s.shapes.len().max(1) as f32,
                    MassModel::SolidBox { .. } => 0.0,
                };
                for shape in &s.shapes {
                    let shared = match *shape {
                        Shape::Ball { radius, .. } => SharedShape::ball(radius),
                        Shape::Capsule { a, b, radius } => SharedShape::capsule(a, b, radius),
                    };
                    let position = match *shape {
                        Shape::Ball { center, .. } => Pose::from_translation(center),
                        Shape::Capsule { .. } => Pose::IDENTITY,
                    };
                    let mut c = ColliderBuilder::new(shared)
                        .position(position)
                        .friction(friction)
                        .collision_groups(body_groups);
                    c = if shape_mass > 0.0 { c.mass(shape_mass) } else { c.density(0.0) };
                    world.insert_collider(c, Some(h));
                }
            }
            links.push(h);
        }

        let mut joints = Vec::with_capacity(body.joints.len());
        for j in &body.joints {
            let (Some(&hp), Some(&hc)) = (links.get(j.parent), links.get(j.child)) else {
                return Err(PlantError::Config(format!(
                    "joint {} refers to a missing link",
                    j.name
                )));
            };
            let a1 = j.anchor - body.links[j.parent].origin;
            let a2 = j.anchor - body.links[j.child].origin;
            let data = rapier_joint(&j.kind, a1, a2, j.stiffness, j.damping);
            world.impulse_joints.insert(hp, hc, data, true);
            joints.push(JointRt {
                name: j.name.clone(),
                parent: hp,
                child: hc,
                anchor1: a1,
                anchor2: a2,
            });
        }

        let mut muscles = Vec::with_capacity(body.muscles.len());
        for m in &body.muscles {
            let (o, i) = (m.origin(), m.insertion());
            if o.link >= links.len() || i.link >= links.len() {
                return Err(PlantError::Config(format!(
                    "muscle {} refers to a missing link",
                    m.name
                )));
            }
            muscles.push(MuscleRt {
                origin: o.link,
                origin_point: o.point,
                insertion: i.link,
                insertion_point: i.point,
                hill: HillParams::of(m),
            });
        }
        Ok(Self {
            body: body.clone(),
            config,
            world,
            links,
            joints,
            muscles,
            activation: vec![0.0; body.muscles.len()],
            kinematics: Vec::with_capacity(body.links.len()),
            loads: vec![LinkLoad::ZERO; body.links.len()],
            steps_per_tick: steps_per_tick as u32,
            seq: 0,
            tick: 0,
        })
    }

    /// The body it simulates.
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// The configuration.
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// Ticks simulated so far.
    pub fn ticks(&self) -> u64 {
        self.tick
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.tick as f64 * TICK_S as f64
    }

    /// The sensor frame of the current state (sequence number of the last tick, 0 before the
    /// first).
    pub fn sense(&self) -> SensorFrame {
        // The plant's clock: frame n is sampled at n x 20 ms.
        SensorFrame {
            seq: self.seq,
            time_us: self.seq as u64 * rollover_core::config::TICK_US,
            gravity_head: self.gravity_head(),
        }
    }

    /// Gravity in the head frame (x anterior, y left, z cranial), m/s^2.
    pub fn gravity_head(&self) -> [f32; 3] {
        let q = *self.world.bodies[self.links[link::CHEST]].rotation();
        let g = q.inverse() * Vector::new(0.0, -GRAVITY, 0.0);
        // Chest local axes: +y anterior, +z left, +x cranial.
        [g.y, g.z, g.x]
    }

    /// One 20 ms tick with the commands of `frame`.
    pub fn tick_frame(
        &mut self,
        frame: &CommandFrame<MUSCLE_COUNT>,
    ) -> Result<SensorFrame, PlantError> {
        self.tick(&frame.activation)
    }

    /// One 20 ms tick: holds `command` (each in [0, 1]; values outside are clipped) over the
    /// tick's physics steps, then checks health and senses.
    pub fn tick(&mut self, command: &[f32; MUSCLE_COUNT]) -> Result<SensorFrame, PlantError> {
        let next_tick = self.tick + 1;
        if let Some(muscle) = command.iter().position(|u| !u.is_finite()) {
            return Err(PlantError::BadCommand { tick: next_tick, muscle });
        }
        let dt = self.config.physics_step_s;
        for _ in 0..self.steps_per_tick {
            self.apply_muscles(command, dt);
            self.world.step();
        }
        self.tick = next_tick;
        self.seq = self.seq.wrapping_add(1);
        self.check_health()?;
        Ok(self.sense())
    }

    /// Advances activations by `dt` and applies every muscle's force for the next step.
    ///
    /// The links' poses and velocities are read once, the forces are summed per link in
    /// muscle order and written with one mutable access per link. The arithmetic is rapier's
    /// own (`Pose::transform_point`, `RigidBodyVelocity::velocity_at_point`, and
    /// `add_force_at_point`'s `force += f`, `torque += (p - com) x f` in the same order from
    /// zero), so the bits are those of calling `add_force_at_point` per muscle.
    fn apply_muscles(&mut self, command: &[f32; MUSCLE_COUNT], dt: f32) {
        self.kinematics.clear();
        for &h in &self.links {
            let rb = &self.world.bodies[h];
            self.kinematics.push(LinkKinematics {
                pose: *rb.position(),
                vels: *rb.vels(),
                world_com: rb.center_of_mass(),
            });
        }
        self.loads.fill(LinkLoad::ZERO);
        let kin = &self.kinematics;
        let loads = &mut self.loads;
        for ((m, &u), a) in self.muscles.iter().zip(command).zip(self.activation.iter_mut()) {
            *a = activation_step(*a, u.clamp(0.0, 1.0), dt);
            let (ko, ki) = (&kin[m.origin], &kin[m.insertion]);
            let po = ko.pose.transform_point(m.origin_point);
            let vo = ko.vels.velocity_at_point(po, ko.world_com);
            let pi = ki.pose.transform_point(m.insertion_point);
            let vi = ki.vels.velocity_at_point(pi, ki.world_com);
            let e = pi - po;
            let length = e.length();
            if length <= 1e-6 {
                continue;
            }
            let dir = e / length;
            let velocity = (vi - vo).dot(dir);
            let f = m.hill.force(*a, length, velocity);
            // add_force_at_point ignores a zero force (and so does this).
            let fo = dir * f;
            if fo != Vector::ZERO {
                let l = &mut loads[m.origin];
                l.force += fo;
                l.torque += (po - ko.world_com).cross(fo);
            }
            let fi = -dir * f;
            if fi != Vector::ZERO {
                let l = &mut loads[m.insertion];
                l.force += fi;
                l.torque += (pi - ki.world_com).cross(fi);
            }
        }
        for (&h, load) in self.links.iter().zip(loads.iter()) {
            if let Some(rb) = self.world.bodies.get_mut(h) {
                // add_force_at_point accumulates into both the force and the torque, and
                // reset_forces clears only the force.
                rb.reset_forces(false);
                rb.reset_torques(false);
                rb.add_force(load.force, false);
                rb.add_torque(load.torque, false);
            }
        }
    }

    fn check_health(&self) -> Result<(), PlantError> {
        let tick = self.tick;
        for (li, &h) in self.links.iter().enumerate() {
            let rb = &self.world.bodies[h];
            let name = || self.body.links[li].name.clone();
            let (t, v, w) = (rb.translation(), rb.linvel(), rb.angvel());
            let q = *rb.rotation();
            if !(t.is_finite() && v.is_finite() && w.is_finite() && q.is_finite()) {
                return Err(PlantError::NonFinite { tick, part: name() });
            }
            let speed = v.length();
            if speed > self.config.max_speed_m_s {
                return Err(PlantError::Runaway { tick, part: name(), speed, unit: "m/s" });
            }
            let spin = w.length();
            if spin > self.config.max_spin_rad_s {
                return Err(PlantError::Runaway { tick, part: name(), speed: spin, unit: "rad/s" });
            }
        }
        for j in &self.joints {
            let p1 = self.world.bodies[j.parent].position().transform_point(j.anchor1);
            let p2 = self.world.bodies[j.child].position().transform_point(j.anchor2);
            let sep = (p1 - p2).length();
            if sep > self.config.max_joint_separation_m {
                return Err(PlantError::JointSeparated {
                    tick,
                    part: j.name.clone(),
                    separation_m: sep,
                });
            }
        }
        Ok(())
    }

    /// Largest distance between the two anchors of any joint now, m.
    pub fn max_joint_separation(&self) -> f32 {
        self.joints
            .iter()
            .map(|j| {
                let p1 = self.world.bodies[j.parent].position().transform_point(j.anchor1);
                let p2 = self.world.bodies[j.child].position().transform_point(j.anchor2);
                (p1 - p2).length()
            })
            .fold(0.0, f32::max)
    }

    /// The narrow phase's collider pairs now, as link-index pairs (`None` for the floor), each
    /// with whether it has an active contact. Pairs whose bounding boxes overlap are kept by
    /// rapier even while apart, and each costs a contact computation per physics step.
    pub fn contact_pairs(&self) -> Vec<(Option<usize>, Option<usize>, bool)> {
        let link_of = |c: ColliderHandle| {
            let parent = self.world.colliders.get(c).and_then(|c| c.parent())?;
            self.links.iter().position(|&h| h == parent)
        };
        self.world
            .narrow_phase
            .contact_pairs()
            .map(|p| (link_of(p.collider1), link_of(p.collider2), p.has_any_active_contact()))
            .collect()
    }

    /// Largest link speed now, m/s.
    pub fn max_link_speed(&self) -> f32 {
        self.links.iter().map(|&h| self.world.bodies[h].linvel().length()).fold(0.0, f32::max)
    }

    /// Total mass of the simulated links as rapier computed it, kg.
    pub fn simulated_mass(&self) -> f32 {
        self.links.iter().map(|&h| self.world.bodies[h].mass()).sum()
    }

    /// Pose of every link, in [`link`] order.
    pub fn link_poses(&self) -> Vec<LinkPose> {
        self.links
            .iter()
            .map(|&h| {
                let p = self.world.bodies[h].position();
                let t = p.translation;
                let r = p.rotation;
                LinkPose { translation: [t.x, t.y, t.z], rotation: [r.x, r.y, r.z, r.w] }
            })
            .collect()
    }

    /// [`link_poses`](Self::link_poses) as `[x, y, z, qx, qy, qz, qw]` per link (m, unit
    /// quaternion), the form the result files hold.
    pub fn link_pose_arrays(&self) -> Vec<[f32; 7]> {
        self.link_poses()
            .iter()
            .map(|p| {
                let (t, r) = (p.translation, p.rotation);
                [t[0], t[1], t[2], r[0], r[1], r[2], r[3]]
            })
            .collect()
    }

    /// Velocity of every link, in [`link`] order, world frame: the linear velocity of its
    /// centre of mass (m/s) and its angular velocity (rad/s), as rapier integrates them.
    pub fn link_velocities(&self) -> Vec<([f32; 3], [f32; 3])> {
        self.links
            .iter()
            .map(|&h| {
                let (v, w) = (self.world.bodies[h].linvel(), self.world.bodies[h].angvel());
                ([v.x, v.y, v.z], [w.x, w.y, w.z])
            })
            .collect()
    }

    /// Joint angles relative to the neutral pose, rad, measured as rapier's limits measure
    /// them: for each DOF axis `n`, `2 atan2(q_v . n, q_w)` of the child's rotation relative to
    /// the parent (`q`, taken with `q_w >= 0`). One entry per DOF, in joint-table order.
    pub fn joint_angles(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(22);
        for (j, spec) in self.joints.iter().zip(&self.body.joints) {
            let qp = *self.world.bodies[j.parent].rotation();
            let qc = *self.world.bodies[j.child].rotation();
            let mut rel = qp.inverse() * qc;
            if rel.w < 0.0 {
                rel = -rel;
            }
            let v = Vector::new(rel.x, rel.y, rel.z);
            let angle = |n: Vector| 2.0 * v.dot(n).atan2(rel.w);
            match spec.kind {
                JointKind::Ball { .. } => {
                    out.extend([angle(Vector::X), angle(Vector::Y), angle(Vector::Z)])
                }
                JointKind::Hinge { axis, .. } => out.push(angle(axis)),
            }
        }
        out
    }

    /// Current length (m) and lengthening velocity (m/s) of every muscle path.
    pub fn muscle_lengths(&self) -> Vec<(f32, f32)> {
        self.muscles
            .iter()
            .map(|m| {
                let ro = &self.world.bodies[self.links[m.origin]];
                let ri = &self.world.bodies[self.links[m.insertion]];
                let po = ro.position().transform_point(m.origin_point);
                let pi = ri.position().transform_point(m.insertion_point);
                let e = pi - po;
                let l = e.length();
                let v = (ri.velocity_at_point(pi) - ro.velocity_at_point(po)).dot(e / l.max(1e-9));
                (l, v)
            })
            .collect()
    }

    /// Current muscle activations, [0, 1].
    pub fn activations(&self) -> &[f32] {
        &self.activation
    }

    /// A restorable copy of the whole state.
    pub fn snapshot(&self) -> PlantState {
        PlantState {
            bodies: self.world.bodies.clone(),
            colliders: self.world.colliders.clone(),
            impulse_joints: self.world.impulse_joints.clone(),
            multibody_joints: self.world.multibody_joints.clone(),
            islands: self.world.islands.clone(),
            broad_phase: self.world.broad_phase.clone(),
            narrow_phase: self.world.narrow_phase.clone(),
            ccd_solver: self.world.ccd_solver.clone(),
            activation: self.activation.clone(),
            seq: self.seq,
            tick: self.tick,
        }
    }

    /// Returns to a state taken from this plant (or one built from the same body) with
    /// [`snapshot`](Self::snapshot).
    pub fn restore(&mut self, state: &PlantState) {
        self.world.bodies = state.bodies.clone();
        self.world.colliders = state.colliders.clone();
        self.world.impulse_joints = state.impulse_joints.clone();
        self.world.multibody_joints = state.multibody_joints.clone();
        self.world.islands = state.islands.clone();
        self.world.broad_phase = state.broad_phase.clone();
        self.world.narrow_phase = state.narrow_phase.clone();
        self.world.ccd_solver = state.ccd_solver.clone();
        self.world.physics_pipeline = PhysicsPipeline::new();
        self.activation.clone_from(&state.activation);
        self.seq = state.seq;
        self.tick = state.tick;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::body::BodyParams;

    fn commands(t: u64) -> [f32; MUSCLE_COUNT] {
        core::array::from_fn(|i| ((i as u64 * 7 + t * 13) % 101) as f32 / 100.0)
    }

    fn moving_plant(config: PlantConfig) -> InfantPlant {
        let body = Body::new(BodyParams::at_age(5.0)).unwrap();
        let mut p = InfantPlant::new(&body, config).unwrap();
        for t in 0..100 {
            p.tick(&commands(t)).unwrap();
        }
        p
    }

    /// The summed per-link loads are bit for bit what rapier's `add_force_at_point`, called
    /// once per muscle end as the plant used to, accumulates.
    #[test]
    fn summed_muscle_loads_equal_per_muscle_add_force_at_point() {
        let mut p = moving_plant(PlantConfig::default());
        let u = commands(100);
        let dt = p.config.physics_step_s;
        let a0 = p.activation.clone();
        p.apply_muscles(&u, dt);
        let summed: Vec<_> = p
            .links
            .iter()
            .map(|&h| {
                let rb = &p.world.bodies[h];
                (
                    rb.user_force().to_array().map(f32::to_bits),
                    rb.user_torque().to_array().map(f32::to_bits),
                )
            })
            .collect();
        for &h in &p.links {
            let rb = p.world.bodies.get_mut(h).unwrap();
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
        for (i, m) in p.muscles.iter().enumerate() {
            let a = activation_step(a0[i], u[i].clamp(0.0, 1.0), dt);
            assert_eq!(a.to_bits(), p.activation[i].to_bits(), "activation {i}");
            let (ho, hi) = (p.links[m.origin], p.links[m.insertion]);
            let (po, vo) = {
                let rb = &p.world.bodies[ho];
                let q = rb.position().transform_point(m.origin_point);
                (q, rb.velocity_at_point(q))
            };
            let (pi, vi) = {
                let rb = &p.world.bodies[hi];
                let q = rb.position().transform_point(m.insertion_point);
                (q, rb.velocity_at_point(q))
            };
            let e = pi - po;
            let length = e.length();
            if length <= 1e-6 {
                continue;
            }
            let dir = e / length;
            let f = p.body.muscles[i].force(a, length, (vi - vo).dot(dir));
            p.world.bodies.get_mut(ho).unwrap().add_force_at_point(dir * f, po, false);
            p.world.bodies.get_mut(hi).unwrap().add_force_at_point(-dir * f, pi, false);
        }
        for (li, &h) in p.links.iter().enumerate() {
            let rb = &p.world.bodies[h];
            let reference = (
                rb.user_force().to_array().map(f32::to_bits),
                rb.user_torque().to_array().map(f32::to_bits),
            );
            assert_eq!(summed[li], reference, "link {li}");
        }
    }

    /// With `filter_jointed_pairs`, the collision groups keep jointed links, and the pelvis
    /// and chest, out of the narrow phase, and the floor in it.
    #[test]
    fn filtered_jointed_links_make_no_collider_pairs() {
        let p = moving_plant(PlantConfig { filter_jointed_pairs: true, ..PlantConfig::default() });
        let jointed = |a: usize, b: usize| {
            p.body
                .joints
                .iter()
                .any(|j| (j.parent, j.child) == (a, b) || (j.parent, j.child) == (b, a))
                || (a.min(b), a.max(b)) == (link::PELVIS, link::CHEST)
        };
        let pairs = p.contact_pairs();
        assert!(pairs.iter().any(|&(a, b, touching)| (a.is_none() || b.is_none()) && touching));
        for (a, b, _) in pairs {
            if let (Some(a), Some(b)) = (a, b) {
                assert!(!jointed(a, b), "pair {a}-{b}");
            }
        }
    }
}
