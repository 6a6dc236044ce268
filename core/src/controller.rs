//! `Controller`: the 20 ms tick, its modes and its fault counters.
//!
//! One call of [`Controller::tick`] per sensor frame, every 20 ms of the plant's time. The
//! controller owns decisions, the plant owns physics and time: there is no clock in here.
//!
//! A tick, in order:
//! 1. the frame passes the [`FrameGate`] (sequence number, schedule, gravity vector, frozen
//!    sensor); a bad frame is counted, answered with the safe command (every muscle at 0,
//!    relaxed) and changes nothing else: the generator does not advance, so exploration
//!    resumes where it stopped;
//! 2. the gate's theta, the head direction, is the tick's sense;
//! 3. the transition memory sees theta against the current stable states (departures,
//!    outcomes) and, every [`SNAPSHOT_STRIDE`](crate::config::SNAPSHOT_STRIDE) ticks, keeps a
//!    snapshot of the generator before it steps ([`crate::memory`]);
//! 4. step the random walk with a drift and send its commands;
//! 5. learning: theta enters the density's histogram ([`crate::density`]), then one bounded
//!    slice of work: the stable-state scan if one is in progress ([`crate::states`]),
//!    otherwise the density refit; a refit that completes starts a scan of the new mixture.
//!
//! A fault frame reaches only the memory (which drops the trials it spans); the density and the
//! states are not touched.
//!
//! Work per tick: O(M) (one normal draw per muscle, a snapshot copy every 10 ticks) plus at
//! most [`LearningConfig::evals_per_tick`] component evaluations (see BENCHMARKS.md for the
//! measured cost).

use crate::bounded::Bounded;
use crate::command::{DriftParams, GeneratorSnapshot, ParamError, RandomWalkDrift};
use crate::config::MAX_CHAIN_STEPS;
use crate::consolidate::{Consolidation, ConsolidationConfig, ConsolidationError};
use crate::density::DensityLearner;
use crate::executor::{ExecError, Executor, ExecutorConfig, Sensed};
use crate::fisher::FisherWorkspace;
use crate::learning::{LearningConfig, LearningError};
use crate::memory::TransitionMemory;
use crate::sense::{Fault, FaultCounters, FrameGate, SensorFrame};
use crate::states::StableStates;

/// Everything a controller is built from. Checked once by [`Controller::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerConfig {
    /// Seed of the exploration generator; the same seed and frames give the same output bits.
    pub seed: u64,
    /// The random walk with a drift (paper, eq. 1-3).
    pub drift: DriftParams,
    /// Density, stable-state and trial-segmentation parameters (defaults: see
    /// [`LearningConfig::default`]).
    pub learning: LearningConfig,
    /// A sensor whose gravity vector stays bit-for-bit identical for this many frames in a row
    /// is stuck ([`Fault::Frozen`]). Default 25 (0.5 s): a real accelerometer's noise changes
    /// its last bits every sample. 0 disables the check (for synthetic, noise-free frames);
    /// 1 would reject every frame and is an error.
    pub frozen_after_ticks: u32,
    /// Valid exploration ticks after which the controller consolidates by itself; 0 (the
    /// default) explores until a [`Request::Consolidate`].
    pub explore_ticks: u64,
    /// Fisher-map and primitive parameters (contribution C, regularisation, minimum trials).
    pub consolidation: ConsolidationConfig,
    /// Work budget of one consolidation slice per tick, in the Fisher map's operation units
    /// (multiply-adds; module `fisher`). Default 4,000: a slice of at most 7,300 operations
    /// (the budget plus one indivisible unit). Must be > 0.
    pub consolidation_ops_per_tick: u32,
    /// Dwell and timeouts of the executor.
    pub executor: ExecutorConfig,
}

impl ControllerConfig {
    /// Every field 0: not a valid configuration, only the placeholder of a parked
    /// controller (all of whose bytes are 0, so that a `static` holding one is in `.bss`).
    pub const ZEROED: Self = Self {
        seed: 0,
        drift: DriftParams::ZEROED,
        learning: LearningConfig::ZEROED,
        frozen_after_ticks: 0,
        explore_ticks: 0,
        consolidation: ConsolidationConfig::ZEROED,
        consolidation_ops_per_tick: 0,
        executor: ExecutorConfig::ZEROED,
    };

    /// The documented defaults of every field, as a constant (what [`Default`] gives).
    pub const DEFAULT: Self = Self {
        seed: 1,
        drift: DriftParams::PAPER,
        learning: LearningConfig::DEFAULT,
        frozen_after_ticks: 25,
        explore_ticks: 0,
        consolidation: ConsolidationConfig::DEFAULT,
        consolidation_ops_per_tick: 4_000,
        executor: ExecutorConfig::DEFAULT,
    };
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why a [`ControllerConfig`] was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// The random-walk parameters are invalid.
    Drift(ParamError),
    /// The learning parameters are invalid.
    Learning(LearningError),
    /// `frozen_after_ticks` is 1 (every frame would be "frozen").
    FrozenAfterTicks,
    /// `consolidation_ops_per_tick` is 0.
    ConsolidationBudget,
    /// The consolidation parameters are invalid.
    Consolidation(ConsolidationError),
    /// The executor's step timeout is shorter than a primitive: every step would time out
    /// before its primitive had played.
    StepTimeout,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Drift(e) => write!(f, "invalid random walk: {e}"),
            Self::Learning(e) => write!(f, "invalid learning parameters: {e}"),
            Self::FrozenAfterTicks => write!(f, "frozen_after_ticks must be 0 (off) or >= 2"),
            Self::ConsolidationBudget => write!(f, "consolidation_ops_per_tick must be > 0"),
            Self::Consolidation(e) => write!(f, "invalid consolidation parameters: {e}"),
            Self::StepTimeout => write!(
                f,
                "the executor's step_timeout_ticks must be at least the primitives' primitive_ticks"
            ),
        }
    }
}

impl core::error::Error for ConfigError {}

impl From<ParamError> for ConfigError {
    fn from(e: ParamError) -> Self {
        Self::Drift(e)
    }
}

impl From<LearningError> for ConfigError {
    fn from(e: LearningError) -> Self {
        Self::Learning(e)
    }
}

/// What the controller is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Mode {
    /// Random-walk exploration (paper, section 3.2): the generator drives the muscles, the
    /// density, the states and the memory learn.
    Explore = 0,
    /// Fisher maps and primitives are computed from the memory (paper, section 3.4.1), a
    /// bounded slice per tick; the muscles get the safe command and nothing learns.
    Consolidate = 1,
    /// Resting: the safe command, nothing learns; primitives (if any) are ready to play.
    Rest = 2,
    /// The executor plays a chain of primitives (paper, section 3.4.2, Fig. 15-16).
    Execute = 3,
}

impl Mode {
    /// Every mode, in code order.
    pub const ALL: [Mode; 4] = [Mode::Explore, Mode::Consolidate, Mode::Rest, Mode::Execute];

    /// The mode with this code (`mode as u8`), for decoders of traces and the C ABI.
    pub const fn from_code(code: u8) -> Option<Mode> {
        match code {
            0 => Some(Mode::Explore),
            1 => Some(Mode::Consolidate),
            2 => Some(Mode::Rest),
            3 => Some(Mode::Execute),
            _ => None,
        }
    }

    /// A stable lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Mode::Explore => "explore",
            Mode::Consolidate => "consolidate",
            Mode::Rest => "rest",
            Mode::Execute => "execute",
        }
    }
}

/// A chain of stable states to visit with primitives: labels (0 = A), e.g. C, B, C plays CtoB
/// then BtoC. 2 to [`MAX_CHAIN_STEPS`] + 1 labels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Chain {
    labels: Bounded<u8, { MAX_CHAIN_STEPS + 1 }>,
}

impl Chain {
    /// The chain visiting `labels` in order, or `None` for fewer than 2 or more than
    /// [`MAX_CHAIN_STEPS`] + 1 labels.
    pub fn new(labels: &[u8]) -> Option<Self> {
        if labels.len() < 2 {
            return None;
        }
        Some(Self { labels: Bounded::from_slice(0, labels)? })
    }

    /// The labels.
    pub fn labels(&self) -> &[u8] {
        self.labels.as_slice()
    }
}

/// What the caller (a supervisor, a host tool, a firmware's command line) asks the
/// controller to do. Requests take effect before the next tick and are recorded in traces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Request {
    /// Go back to exploring (learning resumes where it stopped).
    Explore,
    /// Compute the Fisher maps and primitives of every transition with enough trials.
    Consolidate,
    /// Rest (safe command).
    Rest,
    /// Play the chain with the primitives made by the last consolidation.
    Execute(Chain),
}

/// Why a [`Request`] was refused (the mode is unchanged).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RequestError {
    /// Execution was asked for before any consolidation finished.
    NotConsolidated,
    /// The chain cannot be played (a missing primitive, a bad length).
    Chain(ExecError),
    /// Consolidation cannot start (its configuration is invalid).
    Consolidation(ConsolidationError),
}

impl core::fmt::Display for RequestError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotConsolidated => write!(f, "no primitives yet: consolidate first"),
            Self::Chain(e) => write!(f, "cannot play the chain: {e}"),
            Self::Consolidation(e) => write!(f, "cannot consolidate: {e}"),
        }
    }
}

impl core::error::Error for RequestError {}

/// The commands for one tick, answering one [`SensorFrame`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandFrame<const M: usize> {
    /// The sequence number of the sensor frame this answers.
    pub seq: u32,
    /// Normalised neural command of each muscle in [0, 1] (the paper's m_i), held for the
    /// whole 20 ms.
    pub activation: [f32; M],
    /// `Some` when the frame was rejected and `activation` is the safe command.
    pub fault: Option<Fault>,
}

impl<const M: usize> CommandFrame<M> {
    /// The safe command: every muscle relaxed (0), answering frame `seq` that had `fault`.
    pub const fn safe(seq: u32, fault: Option<Fault>) -> Self {
        Self { seq, activation: [0.0; M], fault }
    }
}

/// Where a tick's M commands go: [`Controller::tick`] writes them into the controller's own
/// [`CommandFrame`], [`Controller::tick_into`] into the caller's buffer (no copy either way).
enum CommandOut<'a, const M: usize> {
    /// The controller's output frame. The tick's methods borrow the whole controller, so the
    /// frame cannot be borrowed in here: [`target`](Self::target) is given it.
    Frame,
    /// The caller's buffer.
    Caller(&'a mut [f32; M]),
}

impl<const M: usize> CommandOut<'_, M> {
    /// The buffer to write this tick's commands into; `frame` is the controller's output.
    fn target<'s>(&'s mut self, frame: &'s mut [f32; M]) -> &'s mut [f32; M] {
        match self {
            Self::Frame => frame,
            Self::Caller(out) => out,
        }
    }

    /// Writes the safe command: every muscle relaxed (0).
    fn relax(&mut self, frame: &mut [f32; M]) {
        *self.target(frame) = [0.0; M];
    }
}

/// The rollover controller for `M` muscles.
///
/// A few hundred kilobytes at M = 146 (BENCHMARKS.md has the figure): the transition memory
/// ([`crate::memory`]) and the Fisher workspace ([`crate::fisher`]) dominate. A firmware keeps
/// it in a `static` (built there by [`Controller::new_in`]), a host in a `Box`, never on a
/// small stack.
#[derive(Clone, Debug)]
pub struct Controller<const M: usize> {
    config: ControllerConfig,
    generator: RandomWalkDrift<M>,
    density: DensityLearner,
    states: StableStates,
    memory: TransitionMemory<M>,
    consolidation: Consolidation<M>,
    workspace: FisherWorkspace<M>,
    executor: Executor<M>,
    /// Whether a consolidation finished since the last exploration (primitives can play).
    consolidated: bool,
    /// Ticks spent exploring (valid frames), for [`ControllerConfig::explore_ticks`].
    explored: u64,
    output: CommandFrame<M>,
    /// The frame checks, their state and the fault counters.
    gate: FrameGate,
    theta: Option<f32>,
    ticks: u64,
    mode: Mode,
}

impl<const M: usize> Controller<M> {
    /// [`new`](Self::new), built directly in `slot` (a firmware's `static`): the slot is
    /// overwritten with a constant and every member is then configured in place, so no
    /// temporary copy of the controller (a few hundred kilobytes) is made on the stack.
    /// Returns the controller in the slot. On an error the slot is left as it was.
    pub fn new_in(
        slot: &mut core::mem::MaybeUninit<Self>,
        config: ControllerConfig,
    ) -> Result<&mut Self, ConfigError> {
        Self::check(&config)?;
        let c = slot.write(Self::PARKED);
        c.configure_checked(config);
        Ok(c)
    }

    /// A controller in [`Mode::Explore`], all commands at 0, no frame seen yet.
    pub fn new(config: ControllerConfig) -> Result<Self, ConfigError> {
        Self::check(&config)?;
        let mut c = Self::PARKED;
        c.configure_checked(config);
        Ok(c)
    }

    /// Every check of `config`, so that configuring is infallible.
    fn check(config: &ControllerConfig) -> Result<(), ConfigError> {
        config.drift.validate()?;
        config.learning.validate()?;
        if config.frozen_after_ticks == 1 {
            return Err(ConfigError::FrozenAfterTicks);
        }
        if config.consolidation_ops_per_tick == 0 {
            return Err(ConfigError::ConsolidationBudget);
        }
        crate::consolidate::check(&config.consolidation, &config.drift)
            .map_err(ConfigError::Consolidation)?;
        if config.executor.step_timeout_ticks < u32::from(config.consolidation.primitive_ticks) {
            return Err(ConfigError::StepTimeout);
        }
        Ok(())
    }

    /// The value [`new_in`](Self::new_in) writes before configuring. Every byte of it is 0
    /// (placeholders are chosen so: zeroed configurations, `Some` where `None` would be a
    /// non-zero niche), so writing it compiles to a memset, not a controller-sized constant in flash
    /// or a value on the stack; `tests/tests/on_target.rs` pins that. Never ticked:
    /// [`configure_checked`](Self::configure_checked) sets every field.
    const PARKED: Self = Self {
        config: ControllerConfig::ZEROED,
        generator: RandomWalkDrift::PARKED,
        density: DensityLearner::PARKED,
        states: StableStates::new(&LearningConfig::ZEROED),
        memory: TransitionMemory::PARKED,
        consolidation: Consolidation::PARKED,
        workspace: FisherWorkspace::new(),
        executor: Executor::PARKED,
        consolidated: false,
        explored: 0,
        // `Some`: `None` is a non-zero niche value.
        output: CommandFrame::safe(0, Some(Fault::NonFinite)),
        gate: FrameGate::PARKED,
        theta: None,
        ticks: 0,
        mode: Mode::Explore,
    };

    /// Puts every member in its initial state for a checked `config`, in place: the large
    /// members (memory, density, consolidation) are cleared field by field; the Fisher
    /// workspace is scratch that every computation initialises before reading.
    fn configure_checked(&mut self, config: ControllerConfig) {
        self.config = config;
        // Both checked by `check`, so neither can fail (an error would change nothing).
        let _ = self.generator.reseed(config.drift, config.seed);
        let _ = self.consolidation.configure(config.consolidation, config.drift);
        self.density.reset(config.learning);
        self.states = StableStates::new(&config.learning);
        self.memory.reset(&config.learning);
        self.executor.reset(config.executor);
        self.consolidated = false;
        self.explored = 0;
        self.output = CommandFrame::safe(0, None);
        self.gate = FrameGate::new(config.frozen_after_ticks);
        self.theta = None;
        self.ticks = 0;
        self.mode = Mode::Explore;
        log::info!("controller: {} muscles, seed {}, mode explore", M, config.seed);
    }

    /// One 20 ms control step: takes the frame, returns the commands to hold until the next.
    ///
    /// Never panics and never fails: a bad frame yields the safe command with
    /// [`CommandFrame::fault`] set, and is counted in [`faults`](Self::faults).
    pub fn tick(&mut self, frame: &SensorFrame) -> &CommandFrame<M> {
        self.run(frame, CommandOut::Frame);
        &self.output
    }

    /// [`tick`](Self::tick), the commands written straight into `activation` (the same bits
    /// `tick` returns in [`CommandFrame::activation`], without a copy of the frame): returns
    /// the frame's fault. [`output`](Self::output) then has this tick's `seq` and `fault`,
    /// but not its activation.
    pub fn tick_into(&mut self, frame: &SensorFrame, activation: &mut [f32; M]) -> Option<Fault> {
        self.run(frame, CommandOut::Caller(activation));
        self.output.fault
    }

    /// The tick; the commands go where `out` says.
    fn run(&mut self, frame: &SensorFrame, mut out: CommandOut<'_, M>) {
        self.ticks = self.ticks.wrapping_add(1);
        match self.gate.check(frame) {
            Ok(theta) => {
                self.theta = Some(theta);
                self.output.fault = None;
                match self.mode {
                    Mode::Explore => self.explore(theta, &mut out),
                    Mode::Consolidate => self.consolidate(&mut out),
                    Mode::Rest => out.relax(&mut self.output.activation),
                    Mode::Execute => self.execute(Some(theta), &mut out),
                }
            }
            Err(fault) => {
                if self.mode == Mode::Explore {
                    self.memory.fault(self.ticks, &self.states);
                }
                log::warn!("tick {}: frame {} rejected: {}", self.ticks, frame.seq, fault);
                self.theta = None;
                if self.mode == Mode::Execute {
                    // A fault aborts the chain (reported as such); then rest.
                    self.execute(None, &mut out);
                }
                out.relax(&mut self.output.activation);
                self.output.fault = Some(fault);
            }
        }
        self.output.seq = frame.seq;
    }

    /// Takes a request; it applies from the next tick. Refused requests change nothing.
    pub fn request(&mut self, request: Request) -> Result<(), RequestError> {
        match request {
            Request::Explore => {
                self.consolidated = false;
                self.executor.stop();
                self.set_mode(Mode::Explore);
            }
            Request::Consolidate => self.begin_consolidation(),
            Request::Rest => {
                self.executor.stop();
                self.set_mode(Mode::Rest);
            }
            Request::Execute(chain) => {
                if !self.consolidated {
                    return Err(RequestError::NotConsolidated);
                }
                self.executor
                    .start_sequence(self.consolidation.library(), chain.labels())
                    .map_err(RequestError::Chain)?;
                self.set_mode(Mode::Execute);
            }
        }
        Ok(())
    }

    fn set_mode(&mut self, mode: Mode) {
        if mode != self.mode {
            log::info!("tick {}: mode {} -> {}", self.ticks, self.mode.name(), mode.name());
            self.mode = mode;
        }
    }

    fn begin_consolidation(&mut self) {
        self.consolidation.restart();
        self.consolidated = false;
        self.executor.stop();
        self.set_mode(Mode::Consolidate);
    }

    /// Explore mode: memory, generator, learning; consolidation when the exploration time of
    /// the configuration is over.
    fn explore(&mut self, theta: f32, out: &mut CommandOut<'_, M>) {
        self.memory.observe(self.ticks, theta, &self.states, &self.generator);
        // The generator writes straight into the frame (no copy of the M commands).
        self.generator.step_into(out.target(&mut self.output.activation));
        self.learn(theta);
        self.explored += 1;
        if self.config.explore_ticks > 0 && self.explored >= self.config.explore_ticks {
            self.begin_consolidation();
        }
    }

    /// Consolidate mode: one bounded slice; Rest when every transition is done (or on error).
    fn consolidate(&mut self, out: &mut CommandOut<'_, M>) {
        out.relax(&mut self.output.activation);
        let budget = self.config.consolidation_ops_per_tick;
        match self.consolidation.work(&mut self.workspace, &self.memory, &self.states, budget) {
            Ok(p) if p.done => {
                self.consolidated = true;
                log::info!(
                    "tick {}: consolidation done: {} primitives",
                    self.ticks,
                    self.consolidation.library().len()
                );
                self.set_mode(Mode::Rest);
            }
            Ok(_) => {}
            Err(e) => {
                log::warn!("tick {}: consolidation failed: {}", self.ticks, e);
                self.set_mode(Mode::Rest);
            }
        }
    }

    /// Execute mode: the executor's commands; Rest when the chain is over.
    fn execute(&mut self, theta: Option<f32>, out: &mut CommandOut<'_, M>) {
        let sensed = Sensed::from_theta(&self.states, theta);
        if let Some(r) = self.executor.tick(sensed, out.target(&mut self.output.activation)) {
            log::info!("tick {}: step {} {:?}", self.ticks, r.step, r.outcome);
        }
        if self.executor.is_finished() {
            self.set_mode(Mode::Rest);
        }
    }

    /// The density sees theta; then one bounded slice: the scan, or else the refit.
    fn learn(&mut self, theta: f32) {
        self.density.observe(theta);
        let budget = self.config.learning.evals_per_tick;
        if self.states.scanning() {
            if self.states.work(budget) {
                let s = self.states.states();
                log::info!(
                    "tick {}: {} stable states (epoch {})",
                    self.ticks,
                    s.len(),
                    self.states.epoch()
                );
            }
        } else if self.density.work(budget)
            && let Some(m) = self.density.mixture()
        {
            self.states.begin(m);
        }
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// theta of the last tick in radians, [0, 2 pi); `None` if that frame was rejected.
    pub fn theta(&self) -> Option<f32> {
        self.theta
    }

    /// The commands of the last tick.
    pub fn output(&self) -> &CommandFrame<M> {
        &self.output
    }

    /// Rejected frames per kind since construction.
    pub fn faults(&self) -> &FaultCounters {
        self.gate.faults()
    }

    /// Ticks since construction, rejected frames included.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The exploration generator's state now: restoring it reproduces the commands of every
    /// following exploration tick.
    pub fn generator_snapshot(&self) -> GeneratorSnapshot<M> {
        self.generator.snapshot()
    }

    /// The streaming density of theta (histogram, published mixture, MDL per K).
    pub fn density(&self) -> &DensityLearner {
        &self.density
    }

    /// The stable states learned so far (sorted by peak, labelled, with regions).
    pub fn states(&self) -> &StableStates {
        &self.states
    }

    /// The transition memory: stored trials, success/failure counts, drop counters.
    pub fn memory(&self) -> &TransitionMemory<M> {
        &self.memory
    }

    /// The last (or running) consolidation: Fisher maps, summaries, the primitive library.
    pub fn consolidation(&self) -> &Consolidation<M> {
        &self.consolidation
    }

    /// The executor: the chain's phase and its per-step reports.
    pub fn executor(&self) -> &Executor<M> {
        &self.executor
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::config::TICK_US;

    const FACE_UP: [f32; 3] = [-9.81, 0.0, 0.0];

    /// Issue 16, also mend: errors read as text, not as Rust type names.
    #[test]
    fn errors_are_human_text() {
        use crate::fisher::FisherError;
        use std::string::ToString;
        let texts = [
            ConfigError::Consolidation(ConsolidationError::Config).to_string(),
            ConfigError::Consolidation(ConsolidationError::Fisher(FisherError::BadConfig))
                .to_string(),
            RequestError::Consolidation(ConsolidationError::Relabelled).to_string(),
        ];
        for t in &texts {
            // A Debug-printed variant shows as `Config` or `Fisher(BadConfig)`.
            assert!(!t.contains('(') && !t.ends_with("Config"), "{t}");
        }
        assert!(texts[1].contains("shrinkage"), "{}", texts[1]);
    }

    /// Frame `seq` on its 20 ms slot, with sensor-like noise in the axial component (theta
    /// is unaffected) so that consecutive frames are never bit-identical.
    fn frame(seq: u32, g: [f32; 3]) -> SensorFrame {
        // (A zero vector stays zero: it is the dead-sensor case.)
        let noise = if g == [0.0; 3] { 0.0 } else { (seq % 16) as f32 * 1e-3 };
        SensorFrame { seq, time_us: seq as u64 * TICK_US, gravity_head: [g[0], g[1], g[2] + noise] }
    }

    fn controller() -> Controller<16> {
        Controller::new(ControllerConfig::default()).unwrap()
    }

    #[test]
    fn explores_with_the_generator() {
        let mut c = controller();
        let mut g = RandomWalkDrift::<16>::new(DriftParams::PAPER, 1).unwrap();
        for seq in 0..100 {
            let out = *c.tick(&frame(seq, FACE_UP));
            assert_eq!(out.fault, None);
            assert_eq!(out.seq, seq);
            assert_eq!(out.activation, g.step().map(crate::command::command_of));
            assert_eq!(c.theta(), Some(core::f32::consts::PI));
        }
        assert_eq!(c.faults().total(), 0);
        assert_eq!(c.mode(), Mode::Explore);
    }

    #[test]
    fn bad_frames_are_counted_answered_safely_and_change_nothing() {
        let mut clean = controller();
        let mut faulty = controller();
        let bad = [
            (frame(5, [f32::NAN, 0.0, 0.0]), Fault::NonFinite),
            (frame(6, [1.0, f32::INFINITY, 0.0]), Fault::NonFinite),
            (frame(7, [0.0, 0.0, 0.0]), Fault::ZeroGravity),
            (frame(8, [0.0, 0.0, 9.81]), Fault::AxisAligned),
            (frame(8, FACE_UP), Fault::SequenceRepeat),
            (SensorFrame { time_us: 9 * TICK_US + 5_001, ..frame(9, FACE_UP) }, Fault::Overrun),
            (frame(20, FACE_UP), Fault::SequenceGap),
        ];
        for seq in 0..5 {
            clean.tick(&frame(seq, FACE_UP));
            faulty.tick(&frame(seq, FACE_UP));
        }
        for (f, kind) in bad {
            let out = faulty.tick(&f);
            assert_eq!(out.fault, Some(kind));
            assert_eq!(out.activation, [0.0; 16]);
            assert_eq!(faulty.theta(), None);
        }
        for kind in Fault::ALL {
            let want = match kind {
                Fault::NonFinite => 2,
                Fault::Frozen => 0,
                _ => 1,
            };
            assert_eq!(faulty.faults().get(kind), want, "{kind:?}");
        }
        // After the faults, exploration continues exactly where the clean run is.
        for i in 0..50 {
            let a = *clean.tick(&frame(5 + i, FACE_UP));
            let b = *faulty.tick(&frame(21 + i, FACE_UP));
            assert_eq!(a.activation, b.activation, "tick {i}");
            assert_eq!(b.fault, None);
        }
        assert_eq!(clean.generator_snapshot(), faulty.generator_snapshot());
    }

    #[test]
    fn sequence_numbers_wrap() {
        let mut c = controller();
        let at =
            |seq: u32, slot: u64| SensorFrame { time_us: slot * TICK_US, ..frame(seq, FACE_UP) };
        assert_eq!(c.tick(&at(u32::MAX, 7)).fault, None);
        assert_eq!(c.tick(&at(0, 8)).fault, None);
        assert_eq!(c.tick(&at(0, 9)).fault, Some(Fault::SequenceRepeat));
        assert_eq!(c.tick(&at(1, 9)).fault, None);
    }

    #[test]
    fn late_frames_are_overruns_and_the_schedule_resynchronises() {
        let mut c = controller();
        for seq in 0..10 {
            assert_eq!(c.tick(&frame(seq, FACE_UP)).fault, None);
        }
        // 4.9 ms late is jitter; 5.1 ms late is an overrun; the next frame is judged from it.
        let late = |seq: u32, by: u64| SensorFrame {
            time_us: seq as u64 * TICK_US + by,
            ..frame(seq, FACE_UP)
        };
        assert_eq!(c.tick(&late(10, 4_900)).fault, None);
        assert_eq!(c.tick(&late(11, 9_000)).fault, None); // 4.1 ms after its slot from frame 10
        assert_eq!(c.tick(&late(12, 15_000)).fault, Some(Fault::Overrun));
        assert_eq!(c.tick(&late(13, 15_000)).fault, None);
        // A clock jump backwards is off its slot too.
        assert_eq!(c.tick(&late(14, 0)).fault, Some(Fault::Overrun));
        assert_eq!(c.tick(&late(15, 15_000)).fault, None); // still on the schedule of frame 13
        // One late tick between punctual ones costs one tick only.
        assert_eq!(c.tick(&late(16, 15_000 + 8_000)).fault, Some(Fault::Overrun));
        assert_eq!(c.tick(&late(17, 15_000)).fault, None);
        assert_eq!(c.faults().get(Fault::Overrun), 3);
    }

    #[test]
    fn a_stuck_sensor_is_frozen_after_the_configured_frames() {
        let mut c = controller();
        let stuck =
            |seq: u32| SensorFrame { seq, time_us: seq as u64 * TICK_US, gravity_head: FACE_UP };
        for seq in 0..24 {
            assert_eq!(c.tick(&stuck(seq)).fault, None, "frame {seq}");
        }
        for seq in 24..40 {
            assert_eq!(c.tick(&stuck(seq)).fault, Some(Fault::Frozen), "frame {seq}");
        }
        assert_eq!(c.tick(&frame(40, FACE_UP)).fault, None); // the sensor moves again
        assert_eq!(c.faults().get(Fault::Frozen), 16);
        // 0 disables the check; 1 is refused.
        let off = ControllerConfig { frozen_after_ticks: 0, ..ControllerConfig::default() };
        let mut c = Controller::<16>::new(off).unwrap();
        assert!((0..100).all(|seq| c.tick(&stuck(seq)).fault.is_none()));
        let one = ControllerConfig { frozen_after_ticks: 1, ..ControllerConfig::default() };
        assert_eq!(Controller::<16>::new(one).err(), Some(ConfigError::FrozenAfterTicks));
    }

    #[test]
    fn bad_config_is_an_error() {
        let config = ControllerConfig {
            drift: DriftParams { sigma: 0.0, ..DriftParams::PAPER },
            ..ControllerConfig::default()
        };
        assert_eq!(
            Controller::<4>::new(config).err(),
            Some(ConfigError::Drift(ParamError::SigmaNotPositive))
        );
    }

    /// The whole learning path in the tick: a correlated three-state theta stream with a few
    /// fault frames. The controller learns three states, records trials, and every stored
    /// trial regenerates the commands it sent in its window, bit for bit.
    #[test]
    fn stored_trials_regenerate_the_sent_commands_bit_for_bit() {
        use crate::config::{TRIAL_BEFORE, TRIAL_LEN};
        use crate::memory::{Direction, Outcome};
        let mut c = controller();
        let thetas = crate::test_support::correlated_stream(5, 40_000);
        let mut sent: Vec<[u32; 16]> = Vec::with_capacity(thetas.len());
        for (i, &t) in thetas.iter().enumerate() {
            let g = if i % 7919 == 7000 {
                [f32::NAN, 0.0, 0.0]
            } else {
                [libm::cosf(t), libm::sinf(t), 0.0]
            };
            let out = c.tick(&frame(i as u32, g));
            sent.push(out.activation.map(f32::to_bits));
        }
        assert_eq!(c.states().len(), 3, "{:?}", c.states().states());
        assert!(c.faults().total() >= 4);
        let mut checked = 0;
        for from in 0..3u8 {
            for dir in [Direction::Next, Direction::Prev] {
                for outcome in [Outcome::Success, Outcome::Failure] {
                    for trial in c.memory().trials(from, dir, outcome) {
                        let mut replay = trial.replay(DriftParams::PAPER).unwrap();
                        // Tick t (1-based) was logged at index t - 1.
                        let first = trial.departure.tick as usize - 1 - TRIAL_BEFORE;
                        for col in 0..TRIAL_LEN {
                            let got = replay.next_column().unwrap().map(f32::to_bits);
                            assert_eq!(got, sent[first + col], "trial {trial:?} column {col}");
                        }
                        assert!(replay.next_column().is_none());
                        checked += 1;
                    }
                }
            }
        }
        let counters = c.memory().counters();
        std::println!("checked {checked} trials; {counters:?}");
        assert!(checked >= 10, "only {checked} trials");
    }

    /// Bad input never corrupts learning: fault frames between good ones leave the density,
    /// the states and the stored trials exactly as without them.
    #[test]
    fn faults_do_not_touch_the_density() {
        let thetas = crate::test_support::correlated_stream(8, 6_000);
        let mut clean = controller();
        let mut faulty = controller();
        let mut seq = 0u32;
        for (i, &t) in thetas.iter().enumerate() {
            let g = [libm::cosf(t), libm::sinf(t), 0.0];
            clean.tick(&frame(i as u32, g));
            if i % 500 == 250 {
                faulty.tick(&frame(seq, [0.0, 0.0, 0.0]));
                seq += 1;
            }
            faulty.tick(&frame(seq, g));
            seq += 1;
        }
        assert_eq!(faulty.faults().get(Fault::ZeroGravity), 12);
        assert_eq!(clean.density().histogram(), faulty.density().histogram());
        assert_eq!(clean.density().mixture(), faulty.density().mixture());
        assert_eq!(clean.states().states(), faulty.states().states());
        assert!(faulty.memory().counters().dropped_fault > 0 || faulty.memory().steps() > 0);
    }

    /// Explore, then consolidate in bounded slices (nothing learns meanwhile), rest, and play
    /// a primitive until its target state is reached; every mode change is explicit.
    #[test]
    fn tick_into_is_tick_in_every_mode() {
        let mut a = Box::new(controller());
        let mut b = Box::new(controller());
        let thetas = crate::test_support::correlated_stream(5, 40_000);
        let mut seq = 0u32;
        let mut both = |a: &mut Controller<16>, b: &mut Controller<16>, theta: f32| {
            let mut g = [libm::cosf(theta), libm::sinf(theta), 0.0];
            if seq % 997 == 500 {
                g = [f32::NAN; 3];
            }
            let f = frame(seq, g);
            seq += 1;
            let out = *a.tick(&f);
            let mut buf = [f32::NAN; 16];
            let fault = b.tick_into(&f, &mut buf);
            assert_eq!(out.activation.map(f32::to_bits), buf.map(f32::to_bits), "tick {seq}");
            assert_eq!((out.fault, out.seq), (fault, b.output().seq));
            assert_eq!(a.mode(), b.mode());
        };
        for &t in &thetas {
            both(&mut a, &mut b, t);
        }
        a.request(Request::Consolidate).unwrap();
        b.request(Request::Consolidate).unwrap();
        let mut i = 0;
        while a.mode() == Mode::Consolidate && i < 200_000 {
            both(&mut a, &mut b, thetas[i % thetas.len()]);
            i += 1;
        }
        assert_eq!(a.mode(), Mode::Rest);
        both(&mut a, &mut b, thetas[0]);
        let p = a.consolidation().library().as_slice()[0];
        let chain = Chain::new(&[p.from, p.to]).unwrap();
        a.request(Request::Execute(chain)).unwrap();
        b.request(Request::Execute(chain)).unwrap();
        let peak = |c: &Controller<16>, label: u8| {
            let i = c.states().index_of(label).unwrap();
            c.states().get(i).unwrap().peak_rad
        };
        let (start, target) = (peak(&a, p.from), peak(&a, p.to));
        for k in 0..40 {
            both(&mut a, &mut b, if k < 20 { start } else { target });
        }
    }

    /// `new_in` on a slot that held a used controller (states learnt, trials stored, half a
    /// consolidation) gives exactly a fresh `new` controller: every member is reset in place.
    /// A rejected configuration leaves the slot's controller as it was.
    #[test]
    fn reinitialising_in_place_is_a_fresh_controller() {
        use crate::memory::{Direction, Outcome};
        let mut slot = Box::new(core::mem::MaybeUninit::<Controller<16>>::uninit());
        let used = ControllerConfig { seed: 7, ..ControllerConfig::default() };
        let c = Controller::new_in(&mut slot, used).unwrap();
        let thetas = crate::test_support::correlated_stream(5, 40_000);
        let gravity = |t: f32| [libm::cosf(t), libm::sinf(t), 0.0];
        for (i, &t) in thetas.iter().enumerate() {
            c.tick(&frame(i as u32, gravity(t)));
        }
        assert_eq!(c.states().len(), 3);
        c.request(Request::Consolidate).unwrap();
        for i in 0..500 {
            c.tick(&frame(40_000 + i, FACE_UP));
        }
        assert_eq!(c.mode(), Mode::Consolidate);
        let bad = ControllerConfig { consolidation_ops_per_tick: 0, ..ControllerConfig::default() };
        assert_eq!(
            Controller::new_in(&mut slot, bad).err(),
            Some(ConfigError::ConsolidationBudget)
        );
        let d = ControllerConfig::default();
        let short = ExecutorConfig { step_timeout_ticks: 300, ..d.executor };
        let bad = ControllerConfig { executor: short, ..d };
        assert_eq!(Controller::new_in(&mut slot, bad).err(), Some(ConfigError::StepTimeout));

        let again = Controller::new_in(&mut slot, ControllerConfig::default()).unwrap();
        let mut fresh = Box::new(controller());
        let stream = crate::test_support::correlated_stream(3, 30_000);
        for (i, &t) in stream.iter().enumerate() {
            let f = frame(i as u32, gravity(t));
            let a = again.tick(&f).activation.map(f32::to_bits);
            let b = fresh.tick(&f).activation.map(f32::to_bits);
            assert_eq!(a, b, "tick {i}");
        }
        assert_eq!(again.density().histogram(), fresh.density().histogram());
        assert_eq!(again.states().states(), fresh.states().states());
        assert_eq!(again.memory().counters(), fresh.memory().counters());
        // The second stream learnt something, so the comparison covers states and trials.
        assert!(fresh.states().len() >= 2, "{:?}", fresh.states().states());
        let stored: usize = (0..fresh.states().len() as u8)
            .flat_map(|from| [(from, Direction::Next), (from, Direction::Prev)])
            .map(|(from, d)| {
                let (s, f) = (Outcome::Success, Outcome::Failure);
                let same = again.memory().trials(from, d, s) == fresh.memory().trials(from, d, s)
                    && again.memory().trials(from, d, f) == fresh.memory().trials(from, d, f);
                assert!(same, "stored trials of {from} {d:?} differ");
                fresh.memory().trials(from, d, s).len() + fresh.memory().trials(from, d, f).len()
            })
            .sum();
        assert!(stored > 0);
        assert_eq!(again.mode(), Mode::Explore);
    }

    #[test]
    fn modes_explore_consolidate_rest_execute() {
        use crate::executor::StepOutcome;
        let mut c = Box::new(controller());
        let thetas = crate::test_support::correlated_stream(5, 40_000);
        let mut seq = 0u32;
        let mut feed = |c: &mut Controller<16>, theta: f32| {
            let out = *c.tick(&frame(seq, [libm::cosf(theta), libm::sinf(theta), 0.0]));
            seq += 1;
            out
        };
        for &t in &thetas {
            feed(&mut c, t);
        }
        assert_eq!(c.states().len(), 3);
        let chain = Chain::new(&[0, 1]).unwrap();
        assert_eq!(c.request(Request::Execute(chain)), Err(RequestError::NotConsolidated));

        let histogram = *c.density().histogram();
        c.request(Request::Consolidate).unwrap();
        assert_eq!(c.mode(), Mode::Consolidate);
        let mut ticks = 0;
        while c.mode() == Mode::Consolidate {
            let out = feed(&mut c, thetas[ticks % thetas.len()]);
            assert_eq!(out.activation, [0.0; 16]);
            ticks += 1;
            assert!(ticks < 200_000, "consolidation does not end");
        }
        assert_eq!(c.mode(), Mode::Rest);
        assert_eq!(c.density().histogram(), &histogram, "nothing learns while consolidating");
        assert!(c.consolidation().stats().max_call_ops <= 4_000 + 4_000);
        let library = c.consolidation().library();
        assert!(!library.is_empty(), "{:?}", c.consolidation().summaries().collect::<Vec<_>>());
        let p = library.as_slice()[0];
        std::println!("consolidated in {ticks} ticks: {} primitives", library.len());

        let peak = |label: u8| {
            let i = c.states().index_of(label).unwrap();
            c.states().get(i).unwrap().peak_rad
        };
        let (start, target) = (peak(p.from), peak(p.to));
        c.request(Request::Execute(Chain::new(&[p.from, p.to]).unwrap())).unwrap();
        assert_eq!(c.mode(), Mode::Execute);
        // In the start state long enough to start, then "the body rolls" into the target.
        let mut played = 0;
        for _ in 0..20 {
            let out = feed(&mut c, start);
            played += out.activation.iter().any(|&a| a != crate::primitive::STATIONARY_MEAN_COMMAND)
                as u32;
        }
        assert!(played > 0, "the primitive did not play");
        for _ in 0..20 {
            feed(&mut c, target);
        }
        assert_eq!(c.mode(), Mode::Rest);
        assert_eq!(c.executor().reports()[0].outcome, StepOutcome::Reached);
        c.request(Request::Explore).unwrap();
        assert_eq!(c.mode(), Mode::Explore);
        assert_ne!(feed(&mut c, start).activation, [0.0; 16]);
    }
}
