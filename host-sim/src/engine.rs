//! The engine of every body run: the core's [`Controller`] and the [`InfantPlant`] in the loop
//! behind the 20 ms tick ([`Explorer`]), and what drives the body ([`CommandKind`]: the
//! controller's random walk, or its series shuffled in time, [`ShuffledSeries`]). The
//! controller runs on the host or on the Cortex-M4F image under QEMU ([`Site`]); either way
//! a tick gives the same [`Answer`] and a query the same [`Learned`], so a command cannot
//! tell them apart except by the link's report. The commands (`explore`, `realize`, `bench`,
//! the body tests) build on it; it knows nothing of files or figures.

use crate::body::Body;
use crate::pil::{LinkFault, PilController, PilOptions, PilReport};
use crate::plant::{InfantPlant, PlantConfig, PlantError};
use anyhow::{Context, Result, anyhow};
use rollover_core::config::MUSCLES;
use rollover_core::controller::{Request, RequestError};
use rollover_core::rng::splitmix64;
use rollover_core::sense::head_direction;
use rollover_core::{
    CommandFrame, Controller, ControllerConfig, DriftParams, Mode, RandomWalkDrift, SensorFrame,
};
use rollover_firmware_api::wire::{Learned, LinkStats};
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
/// permutation (and for realize's random masks and authority's search).
pub(crate) struct SplitMix64(pub(crate) u64);

impl SplitMix64 {
    pub(crate) fn next(&mut self) -> u64 {
        splitmix64(&mut self.0)
    }
    /// Uniform in [0, n) (Lemire's multiply-shift; the bias is below 2^-32 for n < 2^32).
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        ((self.next() >> 32) * n) >> 32
    }
    /// Uniform in [0, 1) (the top 53 bits).
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box-Muller; host tools only, the core has its own f32 ziggurat).
    pub(crate) fn normal(&mut self) -> f64 {
        let u = 1.0 - self.uniform();
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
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
        let mut column = [0.0f32; MUSCLES];
        for _ in 0..n {
            g.step_into(&mut column);
            frames.push(column);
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

/// Where the controller of a run executes.
#[derive(Clone, Debug)]
pub enum Site {
    /// The host build of the core, in this process.
    Host,
    /// The Cortex-M4F image under QEMU, every tick over its emulated UART ([`crate::pil`]).
    M4f(PilOptions),
}

/// The controller in the loop, wherever it runs. Boxed: the host's controller with its
/// learning state is about 400 KB, too big to move around on a 2 MB test-thread stack.
enum InTheLoop {
    Host(Box<Controller<MUSCLES>>),
    M4f(Box<PilController>),
}

/// What the controller answered on a tick: the same fields from either site.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Answer {
    /// The commands (the safe command when the frame was rejected, `output.fault` says why).
    pub output: CommandFrame<MUSCLES>,
    /// theta after the tick, rad in [0, 2 pi), `None` when the frame was rejected.
    pub theta: Option<f32>,
    /// The mode after the tick.
    pub mode: Mode,
    /// Whether the last consolidation is done.
    pub consolidated: bool,
}

/// Why a step could not run. A late or lost reply of the target is no error: the body gets
/// the safe command and the step has no [`Answer`].
#[derive(Debug)]
pub enum StepError {
    /// The body failed.
    Plant(PlantError),
    /// The link to the target failed for good (the emulator died, a protocol error).
    Link(LinkFault),
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::Plant(e) => e.fmt(f),
            StepError::Link(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for StepError {}

/// The controller and the plant in the loop.
pub struct Explorer {
    plant: InfantPlant,
    controller: InTheLoop,
    config: ControllerConfig,
    shuffled: Option<ShuffledSeries>,
    frame: SensorFrame,
    /// The frame the controller answered on the last step (what `run.trace` records).
    sent: SensorFrame,
    /// Its answer (`None`: the target's reply was lost or late).
    answer: Option<Answer>,
    /// Steps without an answer.
    unanswered: u64,
}

impl Explorer {
    /// A new run on a fresh plant, the controller on the host. `ticks` sizes the shuffled
    /// series (ignored for the random walk).
    pub fn new(
        body: &Body,
        config: PlantConfig,
        seed: u64,
        kind: CommandKind,
        ticks: u64,
    ) -> Result<Self> {
        Self::with_explore_ticks(body, config, seed, kind, ticks, 0, Site::Host)
    }

    /// [`new`](Self::new) with the controller consolidating after `explore_ticks` ticks of
    /// exploration (0: never, [`ControllerConfig::explore_ticks`]), running at `site`.
    pub fn with_explore_ticks(
        body: &Body,
        config: PlantConfig,
        seed: u64,
        kind: CommandKind,
        ticks: u64,
        explore_ticks: u64,
        site: Site,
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
        Self::build(body, config, controller, shuffled, site)
    }

    /// A random-walk run with a given controller configuration (a recorded run's, to simulate
    /// it again), the controller on the host.
    pub fn with_controller(
        body: &Body,
        config: PlantConfig,
        controller: ControllerConfig,
    ) -> Result<Self> {
        Self::build(body, config, controller, None, Site::Host)
    }

    fn build(
        body: &Body,
        config: PlantConfig,
        controller_config: ControllerConfig,
        shuffled: Option<ShuffledSeries>,
        site: Site,
    ) -> Result<Self> {
        let plant = InfantPlant::new(body, config).map_err(|e| anyhow!("{e}"))?;
        let controller = match site {
            Site::Host => InTheLoop::Host(Box::new(
                Controller::new(controller_config).map_err(|e| anyhow!("controller: {e}"))?,
            )),
            Site::M4f(options) => InTheLoop::M4f(Box::new(
                PilController::start(&controller_config, options).map_err(|e| anyhow!("{e}"))?,
            )),
        };
        let frame = plant.sense();
        Ok(Self {
            plant,
            controller,
            config: controller_config,
            shuffled,
            frame,
            sent: frame,
            answer: None,
            unanswered: 0,
        })
    }

    /// One tick: the controller answers the last frame, the body moves. Returns theta of the
    /// new frame in rad (NaN when undefined). Without an answer (the target's reply lost or
    /// late, [`LinkFault::Timeout`]) the body gets the safe command, as for a rejected frame.
    pub fn step(&mut self) -> Result<f32, StepError> {
        let t = self.plant.ticks();
        self.sent = self.frame;
        self.answer = match &mut self.controller {
            InTheLoop::Host(c) => {
                let output = *c.tick(&self.frame);
                Some(Answer {
                    output,
                    theta: c.theta(),
                    mode: c.mode(),
                    consolidated: c.consolidation().is_done(),
                })
            }
            InTheLoop::M4f(link) => match link.tick(&self.frame) {
                Ok(r) => Some(Answer {
                    output: r.output,
                    theta: r.theta,
                    mode: r.mode,
                    consolidated: r.consolidated,
                }),
                Err(LinkFault::Timeout { .. }) => None,
                Err(e) => return Err(StepError::Link(e)),
            },
        };
        const SAFE: CommandFrame<MUSCLES> = CommandFrame::safe(0, None);
        self.unanswered += u64::from(self.answer.is_none());
        let command = match (&self.shuffled, &self.answer) {
            (Some(series), _) => series.get(t),
            (None, Some(answer)) => &answer.output.activation,
            (None, None) => &SAFE.activation,
        };
        self.frame = self.plant.tick(command).map_err(StepError::Plant)?;
        Ok(head_direction(self.frame.gravity_head).unwrap_or(f32::NAN))
    }

    /// The controller's answer on the last [`step`](Self::step) (`None` before the first,
    /// or when the target's reply was lost or late).
    pub fn answer(&self) -> Option<&Answer> {
        self.answer.as_ref()
    }

    /// Steps the controller did not answer (the body got the safe command).
    pub fn unanswered(&self) -> u64 {
        self.unanswered
    }

    /// The configuration the controller was built from.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// Passes a request to the controller (it applies from the next step): its own answer,
    /// or the link's fault.
    pub fn request(&mut self, request: Request) -> Result<Result<(), RequestError>, LinkFault> {
        match &mut self.controller {
            InTheLoop::Host(c) => Ok(c.request(request)),
            InTheLoop::M4f(link) => link.request(request),
        }
    }

    /// What the controller has learned and done so far (its states, library, step reports,
    /// fault counters and learning digest), from either site.
    pub fn learned(&mut self) -> Result<Learned, LinkFault> {
        match &mut self.controller {
            InTheLoop::Host(c) => Ok(Learned::of(c, LinkStats::default())),
            InTheLoop::M4f(link) => link.learned(),
        }
    }

    /// Ends the run: the target's link report (counters, round trips, instructions per
    /// tick), or `None` for the host.
    pub fn finish(self) -> Result<Option<PilReport>, LinkFault> {
        match self.controller {
            InTheLoop::Host(_) => Ok(None),
            InTheLoop::M4f(link) => link.finish().map(Some),
        }
    }

    /// The target's link report so far (`None` for the host): for a run that stops on a
    /// fault, when [`finish`](Self::finish) cannot say bye.
    pub fn link_report(&self) -> Option<PilReport> {
        match &self.controller {
            InTheLoop::Host(_) => None,
            InTheLoop::M4f(link) => Some(link.report()),
        }
    }

    /// The frame the controller answered on the last [`step`](Self::step).
    pub fn last_sent(&self) -> &SensorFrame {
        &self.sent
    }

    /// The plant.
    pub fn plant(&self) -> &InfantPlant {
        &self.plant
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
