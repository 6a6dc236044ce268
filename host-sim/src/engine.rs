//! The engine of every body run: the core's [`Controller`] and the [`InfantPlant`] in the loop
//! behind the 20 ms tick ([`Explorer`]), and what drives the body ([`CommandKind`]: the
//! controller's random walk, or its series shuffled in time, [`ShuffledSeries`]). The
//! commands (`explore`, `realize`, `bench`, the body tests) build on it; it knows nothing of
//! files or figures.

use crate::body::Body;
use crate::plant::{InfantPlant, PlantConfig, PlantError};
use anyhow::{Context, Result, anyhow};
use rollover_core::config::MUSCLES;
use rollover_core::controller::{Request, RequestError};
use rollover_core::rng::splitmix64;
use rollover_core::sense::head_direction;
use rollover_core::{
    Controller, ControllerConfig, DriftParams, FaultCounters, RandomWalkDrift, SensorFrame,
};
use serde::{Deserialize, Serialize};

/// What drives the body.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CommandKind {
    /// The controller's random walk with a drift (eq. 1-3).
    RandomWalk,
    /// The same seed's random-walk series, shuffled in time.
    Shuffled,
}

impl CommandKind {
    /// The name used on the command line and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            CommandKind::RandomWalk => "random-walk",
            CommandKind::Shuffled => "shuffled",
        }
    }
}

/// The command series of the shuffled control: the random walk of `seed` for `ticks` ticks,
/// its ticks permuted (Fisher-Yates with a SplitMix64 stream of the seed).
pub struct ShuffledSeries {
    frames: Vec<[f32; MUSCLES]>,
}

/// A stream of the core's [`splitmix64`] from its state: small and well mixed, for the
/// permutation (and for realize's random masks).
pub(crate) struct SplitMix64(pub(crate) u64);

impl SplitMix64 {
    pub(crate) fn next(&mut self) -> u64 {
        splitmix64(&mut self.0)
    }
    /// Uniform in [0, n) (Lemire's multiply-shift; the bias is below 2^-32 for n < 2^32).
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        ((self.next() >> 32) * n) >> 32
    }
}

impl ShuffledSeries {
    /// Generates and shuffles. Memory: 584 bytes per tick (88 MB for 3000 s).
    pub fn new(seed: u64, ticks: u64) -> Result<Self> {
        let mut g = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, seed)
            .map_err(|e| anyhow!("random walk: {e}"))?;
        let n = usize::try_from(ticks).context("too many ticks")?;
        let mut frames = Vec::new();
        frames.try_reserve_exact(n).map_err(|_| {
            anyhow!("cannot allocate the shuffled series ({:.1} GB)", n as f64 * 584.0 / 1e9)
        })?;
        for _ in 0..n {
            frames.push(*g.step());
        }
        let mut rng = SplitMix64(seed ^ 0x5348_5546_464C_4544);
        for i in (1..n).rev() {
            let j = rng.below(i as u64 + 1) as usize;
            frames.swap(i, j);
        }
        Ok(Self { frames })
    }

    /// The commands of tick `t` (0-based); the last frame repeats past the end.
    pub fn get(&self, t: u64) -> &[f32; MUSCLES] {
        let i = (t as usize).min(self.frames.len().saturating_sub(1));
        &self.frames[i]
    }
}

/// The controller and the plant in the loop.
pub struct Explorer {
    plant: InfantPlant,
    /// Boxed: the controller with its learning state is about 400 KB, too big to move
    /// around on a 2 MB test-thread stack.
    controller: Box<Controller<MUSCLES>>,
    shuffled: Option<ShuffledSeries>,
    frame: SensorFrame,
    /// The frame the controller answered on the last step (what `run.trace` records).
    sent: SensorFrame,
}

impl Explorer {
    /// A new run on a fresh plant. `ticks` sizes the shuffled series (ignored for the random
    /// walk).
    pub fn new(
        body: &Body,
        config: PlantConfig,
        seed: u64,
        kind: CommandKind,
        ticks: u64,
    ) -> Result<Self> {
        Self::with_explore_ticks(body, config, seed, kind, ticks, 0)
    }

    /// [`new`](Self::new) with the controller consolidating after `explore_ticks` ticks of
    /// exploration (0: never, [`ControllerConfig::explore_ticks`]).
    pub fn with_explore_ticks(
        body: &Body,
        config: PlantConfig,
        seed: u64,
        kind: CommandKind,
        ticks: u64,
        explore_ticks: u64,
    ) -> Result<Self> {
        let controller = ControllerConfig {
            seed,
            drift: DriftParams::PAPER,
            explore_ticks,
            ..ControllerConfig::default()
        };
        let shuffled = match kind {
            CommandKind::RandomWalk => None,
            CommandKind::Shuffled => Some(ShuffledSeries::new(seed, ticks)?),
        };
        Self::build(body, config, controller, shuffled)
    }

    /// A random-walk run with a given controller configuration (a recorded run's, to simulate
    /// it again).
    pub fn with_controller(
        body: &Body,
        config: PlantConfig,
        controller: ControllerConfig,
    ) -> Result<Self> {
        Self::build(body, config, controller, None)
    }

    fn build(
        body: &Body,
        config: PlantConfig,
        controller: ControllerConfig,
        shuffled: Option<ShuffledSeries>,
    ) -> Result<Self> {
        let plant = InfantPlant::new(body, config).map_err(|e| anyhow!("{e}"))?;
        let controller =
            Box::new(Controller::new(controller).map_err(|e| anyhow!("controller: {e}"))?);
        let frame = plant.sense();
        Ok(Self { plant, controller, shuffled, frame, sent: frame })
    }

    /// One tick: the controller answers the last frame, the body moves. Returns theta of the
    /// new frame in rad (NaN when undefined).
    pub fn step(&mut self) -> Result<f32, PlantError> {
        let t = self.plant.ticks();
        self.sent = self.frame;
        let out = self.controller.tick(&self.frame);
        let command = match &self.shuffled {
            Some(series) => series.get(t),
            None => &out.activation,
        };
        self.frame = self.plant.tick(command)?;
        Ok(head_direction(self.frame.gravity_head).unwrap_or(f32::NAN))
    }

    /// The controller in the loop.
    pub fn controller(&self) -> &Controller<MUSCLES> {
        &self.controller
    }

    /// Passes a request to the controller (it applies from the next step).
    pub fn request(&mut self, request: Request) -> Result<(), RequestError> {
        self.controller.request(request)
    }

    /// The frame the controller answered on the last [`step`](Self::step).
    pub fn last_sent(&self) -> &SensorFrame {
        &self.sent
    }

    /// The plant.
    pub fn plant(&self) -> &InfantPlant {
        &self.plant
    }

    /// The controller's fault counters.
    pub fn faults(&self) -> FaultCounters {
        *self.controller.faults()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The core's SplitMix64 is the one the host had: the reference outputs of Steele, Lea &
    /// Flood's generator (state 0, and a seed of the shuffle), and the formula itself.
    #[test]
    fn splitmix64_is_the_reference_generator() {
        let mut r = SplitMix64(0);
        assert_eq!(
            [r.next(), r.next(), r.next()],
            [0xe220_a839_7b1d_cdaf, 0x6e78_9e6a_a1b9_65f4, 0x06c4_5d18_8009_454f]
        );
        let reference = |x: &mut u64| {
            *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = *x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        for seed in [1u64, 7, 1 ^ 0x5348_5546_464C_4544, u64::MAX] {
            let (mut r, mut x) = (SplitMix64(seed), seed);
            for _ in 0..1000 {
                assert_eq!(r.next(), reference(&mut x));
            }
        }
    }
}
