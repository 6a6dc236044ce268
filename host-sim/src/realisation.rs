//! One realisation in the body, from a start posture (a plant state of a recorded run): a
//! primitive or a chain played by the core's [`Executor`] with the body in the loop at 20 ms
//! ticks; or, without the executor, every muscle held at the stationary mean (the control),
//! or a primitive's commands column by column from the plant state its window started in
//! (the own-trial check). `rollover realize` runs many on a [`crate::pool::Pool`], each
//! worker a [`Player`] with its own plant.

use crate::body::Body;
use crate::plant::{InfantPlant, PlantConfig, PlantState};
use anyhow::{Result, anyhow};
use rollover_core::MUSCLES;
use rollover_core::executor::{Executor, ExecutorConfig, Sensed, StepReport, state_label};
use rollover_core::primitive::{Primitive, STATIONARY_MEAN_COMMAND};
use rollover_core::sense::head_direction;
use rollover_core::states::{StableState, StableStates};
use std::sync::Arc;

/// Ticks between recorded poses of an animated realisation (0.1 s).
pub const POSE_EVERY_TICKS: usize = 5;

/// How a realisation plays.
#[derive(Clone, Debug)]
pub enum Play {
    /// The executor plays these primitives: one, or a chain.
    Execute(Vec<Primitive<MUSCLES>>),
    /// Every muscle at the stationary mean for up to `ticks`, until the body has arrived in
    /// state `to` (label).
    Hold {
        /// Target state label.
        to: u8,
        /// Most ticks held.
        ticks: u32,
    },
    /// The own-trial check (boxed: it holds a whole primitive).
    Replay(Box<OwnTrial>),
    /// An open-loop command sequence, column by column from the start posture with no
    /// waiting, its last column held after it, for up to `ticks` in all, until the body has
    /// arrived in state `to` (`rollover authority`: what the body permits).
    Sequence {
        /// The commands, one column (M activations in [0, 1]) per tick; shared by the many
        /// starts it is played from.
        columns: Arc<Vec<[f32; MUSCLES]>>,
        /// Target state label.
        to: u8,
        /// Most ticks played (columns, then the last one held).
        ticks: u32,
    },
}

/// The own-trial check: a primitive's commands column by column (no waiting) from the plant
/// state its window started in, each tick's theta compared with the recorded one; then the
/// executor's after-window policy until the target is reached or the step would time out.
#[derive(Clone, Copy, Debug)]
pub struct OwnTrial {
    /// The representative's primitive at full contribution.
    pub primitive: Primitive<MUSCLES>,
    /// Index into the recorded thetas of the tick whose plant state precedes the window.
    pub index: usize,
    /// Target state label.
    pub to: u8,
    /// Most ticks after the window.
    pub ticks: u32,
}

/// One realisation to run.
#[derive(Clone, Debug)]
pub struct Realisation {
    /// Index into the start postures of the [`Scene`].
    pub posture: usize,
    /// What plays.
    pub play: Play,
    /// Keep theta of every executor tick (for the chain figures and the animation).
    pub record_theta: bool,
    /// Keep the body's link poses every [`POSE_EVERY_TICKS`] executor ticks (the animation).
    pub record_poses: bool,
}

/// What a realisation gave.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The executor's report of every step that ended.
    Executed {
        /// Step reports, in order.
        reports: Vec<StepReport>,
        /// Theta per tick, deg (NaN when undefined); empty unless recorded.
        theta_deg: Vec<f32>,
        /// Link poses ([x, y, z, qx, qy, qz, qw] per link), every [`POSE_EVERY_TICKS`].
        poses: Vec<Vec<[f32; 7]>>,
    },
    /// Held at the stationary mean: whether the target was reached.
    Held {
        /// The body arrived in the target state.
        reached: bool,
    },
    /// The own-trial check.
    Replayed {
        /// Window ticks whose theta equals the recorded bits.
        equal_ticks: u32,
        /// The body arrived in the target state.
        reached: bool,
    },
    /// An open-loop sequence.
    Sequenced {
        /// Ticks from the first column to the arrival (the target dwell's last tick), `None`
        /// when the body did not arrive.
        arrived_after: Option<u32>,
        /// Closest angular distance of theta to the target region over the play, rad (0
        /// once inside it; the shaping term of the command-authority search).
        closest_rad: f32,
    },
}

/// What every realisation of a run shares.
#[derive(Clone, Copy)]
pub struct Scene<'a> {
    /// The start postures.
    pub postures: &'a [PlantState],
    /// The run's stable states.
    pub states: &'a StableStates,
    /// The run's theta per tick, rad (NaN when undefined).
    pub recorded: &'a [f32],
    /// The executor's configuration (its target dwell and after-window policy also serve the
    /// realisations without it).
    pub exec: ExecutorConfig,
}

/// A worker's body and executor.
pub struct Player {
    plant: InfantPlant,
    /// Boxed: the executor holds a whole chain of primitives.
    executor: Box<Executor<MUSCLES>>,
}

impl Player {
    /// A fresh plant of `body` and an executor.
    pub fn new(body: &Body, exec: ExecutorConfig) -> Result<Self> {
        let plant = InfantPlant::new(body, PlantConfig::default()).map_err(|e| anyhow!("{e}"))?;
        Ok(Self { plant, executor: Box::new(Executor::new(exec)) })
    }

    /// Plays `r` from its start posture.
    pub fn play(&mut self, r: &Realisation, scene: &Scene<'_>) -> Result<Outcome> {
        let posture = scene
            .postures
            .get(r.posture)
            .ok_or_else(|| anyhow!("no start posture {}", r.posture))?;
        self.plant.restore(posture);
        match &r.play {
            Play::Execute(chain) => self.execute(chain, r, scene.states),
            Play::Hold { to, ticks } => {
                let mut arrival = Arrival::new(scene, *to);
                let reached = arrival.hold(&mut self.plant, STATIONARY_MEAN_COMMAND, *ticks)?;
                Ok(Outcome::Held { reached })
            }
            Play::Replay(own) => own.replay(&mut self.plant, scene),
            Play::Sequence { columns, to, ticks } => {
                let mut arrival = Arrival::new(scene, *to);
                let target = scene.states.states().iter().find(|s| s.label == *to).copied();
                let mut closest = f32::INFINITY;
                let mut arrived_after = None;
                let rest = [STATIONARY_MEAN_COMMAND; MUSCLES];
                for t in 0..*ticks {
                    let column = columns.get(t as usize).or(columns.last()).unwrap_or(&rest);
                    self.plant.tick(column).map_err(|e| anyhow!("sequence: {e}"))?;
                    if let (Some(s), Ok(theta)) =
                        (target, head_direction(self.plant.gravity_head()))
                    {
                        closest = closest.min(distance_to_region(&s, theta));
                    }
                    if arrival.observe(&self.plant) {
                        arrived_after = Some(t + 1);
                        break;
                    }
                }
                Ok(Outcome::Sequenced { arrived_after, closest_rad: closest })
            }
        }
    }

    /// The executor plays `chain` until it has finished.
    fn execute(
        &mut self,
        chain: &[Primitive<MUSCLES>],
        r: &Realisation,
        states: &StableStates,
    ) -> Result<Outcome> {
        let (plant, executor) = (&mut self.plant, &mut self.executor);
        executor.start(chain).map_err(|e| anyhow!("{e}"))?;
        let mut out = [0.0f32; MUSCLES];
        let (mut reports, mut theta_deg, mut poses) = (Vec::new(), Vec::new(), Vec::new());
        // Bounded: every step waits and plays for at most its timeouts.
        while !executor.is_finished() {
            let theta = head_direction(plant.gravity_head()).ok();
            if let Some(report) = executor.tick(Sensed::from_theta(states, theta), &mut out) {
                reports.push(report);
            }
            if r.record_theta {
                theta_deg.push(theta.map_or(f32::NAN, f32::to_degrees));
            }
            if r.record_poses && theta_deg.len() % POSE_EVERY_TICKS == 1 {
                poses.push(plant.link_pose_arrays());
            }
            plant.tick(&out).map_err(|e| anyhow!("realisation: {e}"))?;
        }
        Ok(Outcome::Executed { reports, theta_deg, poses })
    }
}

impl OwnTrial {
    fn replay(&self, plant: &mut InfantPlant, scene: &Scene<'_>) -> Result<Outcome> {
        let mut player =
            self.primitive.player_with(scene.exec.after_window).map_err(|e| anyhow!("{e}"))?;
        let mut out = [0.0f32; MUSCLES];
        let mut equal = 0;
        let mut c = 0;
        let mut arrival = Arrival::new(scene, self.to);
        let mut reached = false;
        while player.next(&mut out) {
            plant.tick(&out).map_err(|e| anyhow!("own-trial check: {e}"))?;
            let theta = head_direction(plant.gravity_head()).unwrap_or(f32::NAN);
            // The plant state after `index` + 1 + c ticks is what the controller sees at
            // recorded index `index` + 2 + c.
            let recorded = scene.recorded.get(self.index + 2 + c);
            if recorded.map(|r| r.to_bits()) == Some(theta.to_bits()) {
                equal += 1;
            }
            c += 1;
            reached |= arrival.observe(plant);
        }
        // After the window: the policy's commands (`next` keeps writing them).
        for _ in 0..if reached { 0 } else { self.ticks } {
            player.next(&mut out);
            plant.tick(&out).map_err(|e| anyhow!("own-trial check: {e}"))?;
            if arrival.observe(plant) {
                reached = true;
                break;
            }
        }
        Ok(Outcome::Replayed { equal_ticks: equal, reached })
    }
}

/// Consecutive ticks of the plant in a target state; it has arrived after the executor's
/// target dwell of them, as the executor counts it.
struct Arrival<'a> {
    states: &'a StableStates,
    to: u8,
    dwell: u32,
    needed: u32,
}

impl<'a> Arrival<'a> {
    fn new(scene: &Scene<'a>, to: u8) -> Self {
        Self { states: scene.states, to, dwell: 0, needed: scene.exec.target_dwell_ticks.max(1) }
    }

    /// Counts the plant's current state; true once it has arrived.
    fn observe(&mut self, plant: &InfantPlant) -> bool {
        let here = head_direction(plant.gravity_head())
            .ok()
            .and_then(|t| state_label(self.states.states(), t));
        self.dwell = if here == Some(self.to) { self.dwell + 1 } else { 0 };
        self.dwell >= self.needed
    }

    /// Every muscle at `command` for up to `ticks`, until the plant has arrived.
    fn hold(&mut self, plant: &mut InfantPlant, command: f32, ticks: u32) -> Result<bool> {
        let held = [command; MUSCLES];
        for _ in 0..ticks {
            plant.tick(&held).map_err(|e| anyhow!("realisation: {e}"))?;
            if self.observe(plant) {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// Angular distance of theta (rad) to the region of `s`, rad: 0 inside it, else the shorter
/// way to its nearer bound.
pub fn distance_to_region(s: &StableState, theta: f32) -> f32 {
    if s.contains(theta) {
        return 0.0;
    }
    let ccw = |from: f32, to: f32| (to - from).rem_euclid(core::f32::consts::TAU);
    ccw(theta, s.lower_rad).min(ccw(s.upper_rad, theta))
}
