//! `Executor`: plays motor primitives tick by tick and chains them (paper, Fig. 15: CtoB then
//! BtoC; Fig. 16: all six).
//!
//! A chain is up to [`MAX_CHAIN_STEPS`] primitives (copied in, so the executor owns
//! everything it plays). Each step:
//! 1. **waits** until the detector has reported the step's start state for
//!    [`ExecutorConfig::start_dwell_ticks`] consecutive ticks, every muscle at the step's
//!    rest command meanwhile; after [`ExecutorConfig::start_timeout_ticks`] of waiting the
//!    step ends [`StepOutcome::StartTimedOut`];
//! 2. **plays** the primitive from the tick the start is confirmed: the kept muscles get the
//!    regenerated commands, the others the rest command; after its last column the kept
//!    muscles follow [`ExecutorConfig::after_window`] and the others stay at rest;
//! 3. **ends** [`StepOutcome::Reached`] once the target state has been reported for
//!    [`ExecutorConfig::target_dwell_ticks`] consecutive ticks (the commands stop at once), or
//!    [`StepOutcome::TimedOut`] after [`ExecutorConfig::step_timeout_ticks`] ticks of playing.
//!
//! The next step then begins waiting. A fault frame (the caller passes [`Sensed::Fault`])
//! aborts the step in progress ([`StepOutcome::Faulted`]) and the rest of the chain
//! ([`StepOutcome::NotRun`]): a primitive is an open-loop command sequence, and a gap in
//! sensing means the body may be anywhere.
//!
//! Work per tick: O(M) (one generator step of all M muscles while playing, so that the kept
//! muscles regenerate bit for bit, and one pass over the output).

use crate::bounded::Bounded;
use crate::command::ParamError;
use crate::config::MAX_CHAIN_STEPS;
use crate::primitive::{
    AfterWindow, Primitive, PrimitiveLibrary, PrimitivePlayer, STATIONARY_MEAN_COMMAND,
};

/// Timing of an executor (ticks of 20 ms).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExecutorConfig {
    /// Consecutive ticks in the start state before a step starts playing. Default 5 (100 ms),
    /// the transition memory's entry dwell.
    pub start_dwell_ticks: u32,
    /// Consecutive ticks in the target state that count as reaching it. Default 5.
    pub target_dwell_ticks: u32,
    /// Ticks a step may wait for its start state. Default 500 (10 s).
    pub start_timeout_ticks: u32,
    /// Ticks a step may play (its primitive, then its after-window policy) before it times
    /// out. Default 450 (9 s: the 6 s of a primitive that covers the roll,
    /// [`crate::consolidate::PRIMITIVE_TICKS_COVERING_TRANSIT`], then 3 s to settle).
    pub step_timeout_ticks: u32,
    /// What the kept muscles get after the primitive's window until the step ends. Default
    /// [`AfterWindow::HoldLast`] (BENCHMARKS.md, "After the window", has the measurement
    /// that chose it).
    pub after_window: AfterWindow,
}

impl ExecutorConfig {
    /// Every field 0: not a valid configuration, only the placeholder of a parked
    /// controller (all of whose bytes are 0, so that a `static` holding one is in `.bss`).
    pub const ZEROED: Self = Self {
        start_dwell_ticks: 0,
        target_dwell_ticks: 0,
        start_timeout_ticks: 0,
        step_timeout_ticks: 0,
        after_window: AfterWindow::Rest,
    };

    /// The documented defaults of every field, as a constant (what [`Default`] gives).
    pub const DEFAULT: Self = Self {
        start_dwell_ticks: 5,
        target_dwell_ticks: 5,
        start_timeout_ticks: 500,
        step_timeout_ticks: 450,
        after_window: AfterWindow::HoldLast,
    };
}

impl Default for ExecutorConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What the detector says this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sensed {
    /// A good frame; the label of the stable state theta is in (`None` between states).
    State(Option<u8>),
    /// A fault frame.
    Fault,
}

impl Sensed {
    /// What the detector says about theta (radians; `None` for a fault frame): the label of
    /// the stable state whose region holds it.
    pub fn from_theta(states: &crate::states::StableStates, theta: Option<f32>) -> Self {
        match theta {
            Some(t) => Self::State(state_label(states.states(), t)),
            None => Self::Fault,
        }
    }
}

/// The label of the stable state of `states` (the detector's, [`StableStates::states`], or a
/// copy of them) whose region holds `theta` (radians), `None` between states: what the
/// detector reports for a good frame ([`Sensed::from_theta`]).
///
/// [`StableStates::states`]: crate::states::StableStates::states
pub fn state_label(states: &[crate::states::StableState], theta: f32) -> Option<u8> {
    states.iter().find(|s| s.contains(theta)).map(|s| s.label)
}

/// How a step ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepOutcome {
    /// The target state was reached.
    Reached,
    /// Played, but the target was not reached within the step timeout.
    TimedOut,
    /// The start state was not seen within the start timeout; nothing was played.
    StartTimedOut,
    /// A fault frame aborted it.
    Faulted,
    /// Not run: an earlier step was aborted by a fault, or the chain was stopped.
    NotRun,
}

/// The report of one step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepReport {
    /// Index of the step in the chain.
    pub step: u8,
    /// Start state label of its primitive.
    pub from: u8,
    /// Target state label.
    pub to: u8,
    /// How it ended.
    pub outcome: StepOutcome,
    /// Ticks spent waiting for the start state.
    pub wait_ticks: u32,
    /// Ticks spent playing (until reached or timed out).
    pub play_ticks: u32,
}

impl StepReport {
    /// A step that has not run: the placeholder of an empty report slot, and the start of
    /// every step's report.
    pub const NOT_RUN: StepReport = StepReport {
        step: 0,
        from: 0,
        to: 0,
        outcome: StepOutcome::NotRun,
        wait_ticks: 0,
        play_ticks: 0,
    };
}

/// Why a chain could not be started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExecError {
    /// No step, or more than [`MAX_CHAIN_STEPS`].
    ChainLength,
    /// No primitive in the library from `from` to `to` (labels).
    MissingPrimitive {
        /// Start state label.
        from: u8,
        /// Target state label.
        to: u8,
    },
    /// A primitive's parameters are invalid.
    Params(ParamError),
}

impl core::fmt::Display for ExecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::ChainLength => write!(f, "a chain needs 1 to {MAX_CHAIN_STEPS} steps"),
            Self::MissingPrimitive { from, to } => write!(
                f,
                "no primitive from {} to {}",
                crate::states::label_char(*from),
                crate::states::label_char(*to)
            ),
            Self::Params(e) => write!(f, "invalid primitive: {e}"),
        }
    }
}

impl core::error::Error for ExecError {}

/// Where the executor is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExecPhase {
    /// No chain.
    Idle,
    /// Waiting for step `.0`'s start state.
    Waiting(u8),
    /// Playing step `.0`.
    Playing(u8),
    /// The chain is over (see [`Executor::reports`]).
    Finished,
}

/// Plays and chains primitives (module docs). About `MAX_CHAIN_STEPS` x (M + 80) bytes.
#[derive(Clone, Debug)]
pub struct Executor<const M: usize> {
    config: ExecutorConfig,
    /// The chain's primitives: step k's in slot k, for k below the chain's length.
    steps: [Primitive<M>; MAX_CHAIN_STEPS],
    /// A report per step: its length is the chain's.
    reports: Bounded<StepReport, MAX_CHAIN_STEPS>,
    phase: ExecPhase,
    player: Option<PrimitivePlayer<M>>,
    dwell: u32,
}

impl<const M: usize> Executor<M> {
    /// All bytes 0 (placeholder of a parked controller); [`reset`](Self::reset) before use.
    pub(crate) const PARKED: Self = Self {
        config: ExecutorConfig::ZEROED,
        steps: [Primitive::EMPTY; MAX_CHAIN_STEPS],
        // `Reached`: the code of `NotRun` is not 0.
        reports: Bounded::new(StepReport { outcome: StepOutcome::Reached, ..StepReport::NOT_RUN }),
        phase: ExecPhase::Idle,
        player: None,
        dwell: 0,
    };

    /// An idle executor.
    pub const fn new(config: ExecutorConfig) -> Self {
        Self { config, ..Self::PARKED }
    }

    /// Back to idle with `config`, in place (the stored chain is not cleared: it is never
    /// read before a [`start`](Self::start) writes it).
    pub fn reset(&mut self, config: ExecutorConfig) {
        self.config = config;
        self.reports.clear();
        self.phase = ExecPhase::Idle;
        self.player = None;
        self.dwell = 0;
    }

    /// Starts a chain of these primitives (copied), abandoning any chain in progress.
    pub fn start(&mut self, chain: &[Primitive<M>]) -> Result<(), ExecError> {
        if chain.is_empty() || chain.len() > MAX_CHAIN_STEPS {
            return Err(ExecError::ChainLength);
        }
        for p in chain {
            p.params.validate().map_err(ExecError::Params)?;
        }
        for (slot, p) in self.steps.iter_mut().zip(chain) {
            *slot = *p;
        }
        self.begin(chain.len());
        Ok(())
    }

    /// Starts the chain that visits these states in order (labels; e.g. C, B, C plays CtoB
    /// then BtoC), taking each primitive from `library` (copied in place: no chain on the
    /// stack).
    pub fn start_sequence(
        &mut self,
        library: &PrimitiveLibrary<M>,
        states: &[u8],
    ) -> Result<(), ExecError> {
        let n = states.len().saturating_sub(1);
        if n == 0 || n > MAX_CHAIN_STEPS {
            return Err(ExecError::ChainLength);
        }
        for pair in states.windows(2) {
            let (Some(&from), Some(&to)) = (pair.first(), pair.get(1)) else { continue };
            let p = library.find(from, to).ok_or(ExecError::MissingPrimitive { from, to })?;
            p.params.validate().map_err(ExecError::Params)?;
        }
        for (slot, pair) in self.steps.iter_mut().zip(states.windows(2)) {
            if let (Some(&from), Some(&to)) = (pair.first(), pair.get(1))
                && let Some(p) = library.find(from, to)
            {
                *slot = *p;
            }
        }
        self.begin(n);
        Ok(())
    }

    /// A chain of the first `n` steps, none run yet; waiting for the first.
    fn begin(&mut self, n: usize) {
        self.reports.clear();
        for (k, p) in self.steps.iter().enumerate().take(n) {
            let _ = self.reports.push(StepReport {
                step: k as u8,
                from: p.from,
                to: p.to,
                ..StepReport::NOT_RUN
            });
        }
        self.phase = ExecPhase::Waiting(0);
        self.player = None;
        self.dwell = 0;
    }

    /// Stops the chain: the step in progress and the rest are reported [`StepOutcome::NotRun`]
    /// (their tick counts kept).
    pub fn stop(&mut self) {
        if matches!(self.phase, ExecPhase::Waiting(_) | ExecPhase::Playing(_)) {
            self.phase = ExecPhase::Finished;
            self.player = None;
        }
    }

    /// Where it is.
    pub fn phase(&self) -> ExecPhase {
        self.phase
    }

    /// Whether a chain ran and is over.
    pub fn is_finished(&self) -> bool {
        self.phase == ExecPhase::Finished
    }

    /// The reports of the chain's steps (complete once finished).
    pub fn reports(&self) -> &[StepReport] {
        self.reports.as_slice()
    }

    /// One tick: what the detector says, and the commands to send (written to `out`).
    /// Returns the report of a step that ended this tick. O(M).
    pub fn tick(&mut self, sensed: Sensed, out: &mut [f32; M]) -> Option<StepReport> {
        let (k, playing) = match self.phase {
            ExecPhase::Waiting(k) => (k as usize, false),
            ExecPhase::Playing(k) => (k as usize, true),
            ExecPhase::Idle | ExecPhase::Finished => {
                *out = [STATIONARY_MEAN_COMMAND; M];
                return None;
            }
        };
        let (from, to, rest) = match self.steps.get(k) {
            Some(p) => (p.from, p.to, p.rest_command),
            None => (0, 0, STATIONARY_MEAN_COMMAND),
        };
        *out = [rest; M];
        let label = match sensed {
            Sensed::Fault => {
                self.phase = ExecPhase::Finished;
                self.player = None;
                return self.end(k, StepOutcome::Faulted);
            }
            Sensed::State(l) => l,
        };
        if !playing {
            if let Some(r) = self.reports.get_mut(k) {
                r.wait_ticks = r.wait_ticks.saturating_add(1);
            }
            self.dwell = if label == Some(from) { self.dwell + 1 } else { 0 };
            if self.dwell >= self.config.start_dwell_ticks.max(1) {
                self.dwell = 0;
                // Parameters were validated by `start`.
                self.player =
                    self.steps.get(k).and_then(|p| p.player_with(self.config.after_window).ok());
                self.phase = ExecPhase::Playing(k as u8);
                return self.play(k, out);
            }
            let waited = self.reports.get(k).map_or(0, |r| r.wait_ticks);
            if waited >= self.config.start_timeout_ticks {
                return self.next(k, StepOutcome::StartTimedOut);
            }
            return None;
        }
        self.dwell = if label == Some(to) { self.dwell + 1 } else { 0 };
        if self.dwell >= self.config.target_dwell_ticks.max(1) {
            return self.next(k, StepOutcome::Reached);
        }
        self.play(k, out)
    }

    fn play(&mut self, k: usize, out: &mut [f32; M]) -> Option<StepReport> {
        if let Some(p) = self.player.as_mut() {
            p.next(out);
        }
        let played = match self.reports.get_mut(k) {
            Some(r) => {
                r.play_ticks = r.play_ticks.saturating_add(1);
                r.play_ticks
            }
            None => u32::MAX,
        };
        if played >= self.config.step_timeout_ticks {
            return self.next(k, StepOutcome::TimedOut);
        }
        None
    }

    /// Ends step k with `outcome` and moves to the next step (or finishes).
    fn next(&mut self, k: usize, outcome: StepOutcome) -> Option<StepReport> {
        self.player = None;
        self.dwell = 0;
        self.phase = if k + 1 < self.reports.len() {
            ExecPhase::Waiting(k as u8 + 1)
        } else {
            ExecPhase::Finished
        };
        self.end(k, outcome)
    }

    fn end(&mut self, k: usize, outcome: StepOutcome) -> Option<StepReport> {
        let r = self.reports.get_mut(k)?;
        r.outcome = outcome;
        Some(*r)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::command::DriftParams;
    use crate::fisher::test_support::random_trial;
    use crate::memory::Outcome;
    use crate::primitive::WeightConvention;

    fn prim(from: u8, to: u8) -> Primitive<8> {
        let t = random_trial::<8>(from as u64 * 7 + to as u64, Outcome::Success);
        let w = [1.0, 0.0, 2.0, 0.0, 0.0, 3.0, 0.0, 0.0];
        let mut p = Primitive::build(
            &t,
            &w,
            1.0,
            WeightConvention::Magnitude,
            DriftParams::PAPER,
            0.2,
            101,
        )
        .unwrap();
        p.from = from;
        p.to = to;
        p
    }

    const A: u8 = 0;
    const B: u8 = 1;
    const C: u8 = 2;

    /// Feeds a stream of detector outputs; returns the step reports and the ticks played.
    fn drive(ex: &mut Executor<8>, stream: &[(Sensed, usize)]) -> (Vec<StepReport>, usize) {
        let mut out = [0.0f32; 8];
        let mut reports = Vec::new();
        let mut playing = 0;
        for &(s, n) in stream {
            for _ in 0..n {
                if let Some(r) = ex.tick(s, &mut out) {
                    reports.push(r);
                }
                if matches!(ex.phase(), ExecPhase::Playing(_)) {
                    playing += 1;
                    // Masked-out muscles sit at the rest command.
                    assert_eq!(out[1], 0.2);
                    assert_eq!(out[7], 0.2);
                }
            }
        }
        (reports, playing)
    }

    #[test]
    fn chain_reached_then_timed_out() {
        let cfg = ExecutorConfig { step_timeout_ticks: 150, ..ExecutorConfig::default() };
        let mut ex = Executor::new(cfg);
        let mut lib = PrimitiveLibrary::new();
        for (f, t) in [(C, B), (B, C), (B, A)] {
            lib.push(prim(f, t)).unwrap();
        }
        // C, B, C: CtoB then BtoC.
        ex.start_sequence(&lib, &[C, B, C]).unwrap();
        let s = |l: Option<u8>| Sensed::State(l);
        let (reports, _) = drive(
            &mut ex,
            &[
                (s(None), 10),   // not yet in C: waits
                (s(Some(C)), 8), // start confirmed after 5
                (s(None), 30),   // on the way
                (s(Some(B)), 5), // reached B
                (s(Some(B)), 5), // next step starts in B
                (s(None), 400),  // never gets to C
            ],
        );
        assert_eq!(reports.len(), 2);
        assert_eq!(reports[0].outcome, StepOutcome::Reached);
        assert_eq!((reports[0].from, reports[0].to), (C, B));
        assert_eq!(reports[0].wait_ticks, 15);
        assert_eq!(reports[0].play_ticks, 4 + 30 + 4);
        assert_eq!(reports[1].outcome, StepOutcome::TimedOut);
        assert_eq!(reports[1].play_ticks, 150);
        assert!(ex.is_finished());
        assert_eq!(ex.reports(), &reports[..]);
    }

    #[test]
    fn start_timeout_and_fault_abort() {
        let cfg = ExecutorConfig { start_timeout_ticks: 20, ..ExecutorConfig::default() };
        let mut ex = Executor::new(cfg);
        ex.start(&[prim(A, B), prim(B, C), prim(C, B)]).unwrap();
        let s = |l: Option<u8>| Sensed::State(l);
        let (reports, _) = drive(
            &mut ex,
            &[(s(Some(C)), 25), (s(Some(B)), 7), (s(None), 3), (Sensed::Fault, 1), (s(None), 50)],
        );
        assert_eq!(
            reports.iter().map(|r| r.outcome).collect::<Vec<_>>(),
            [StepOutcome::StartTimedOut, StepOutcome::Faulted]
        );
        assert_eq!(ex.reports()[2].outcome, StepOutcome::NotRun);
        assert!(ex.is_finished());
        // Idle/finished output is the rest command.
        let mut out = [0.0f32; 8];
        assert_eq!(ex.tick(Sensed::State(Some(A)), &mut out), None);
        assert_eq!(out, [STATIONARY_MEAN_COMMAND; 8]);
    }

    #[test]
    fn plays_the_primitive_bit_for_bit() {
        let p = prim(A, B);
        let mut ex = Executor::new(ExecutorConfig::default());
        ex.start(&[p]).unwrap();
        let mut player = p.player().unwrap();
        let mut out = [0.0f32; 8];
        let mut want = [0.0f32; 8];
        for _ in 0..4 {
            ex.tick(Sensed::State(Some(A)), &mut out);
        }
        for col in 0..101 {
            // The fifth tick in A confirms the start and plays the first column.
            ex.tick(Sensed::State(if col == 0 { Some(A) } else { None }), &mut out);
            assert!(player.next(&mut want));
            assert_eq!(out.map(f32::to_bits), want.map(f32::to_bits));
        }
        // After the window the default policy holds the kept muscles' last column.
        let last = want;
        ex.tick(Sensed::State(None), &mut out);
        assert_eq!(out.map(f32::to_bits), last.map(f32::to_bits));
        // With the Rest policy every muscle is at the rest command.
        let cfg = ExecutorConfig { after_window: AfterWindow::Rest, ..ExecutorConfig::default() };
        let mut ex = Executor::new(cfg);
        ex.start(&[p]).unwrap();
        for t in 0..110 {
            ex.tick(Sensed::State(if t < 5 { Some(A) } else { None }), &mut out);
        }
        assert_eq!(out, [0.2; 8]);
    }

    /// A constructed theta stream through three states: CtoB reached, BtoC timed out, then a
    /// fault aborts a third step (CtoB) while it waits.
    #[test]
    fn chain_on_a_theta_stream() {
        use crate::learning::LearningConfig;
        use crate::states::{Region, StableStates};
        let mut st = StableStates::new(&LearningConfig::default());
        let r = |p: f32, l: f32, u: f32| Region {
            peak_rad: p.to_radians(),
            lower_rad: l.to_radians(),
            upper_rad: u.to_radians(),
            weight: 0.3,
        };
        st.set_regions(&[r(5.0, 0.0, 10.0), r(80.0, 70.0, 90.0), r(180.0, 165.0, 195.0)]).unwrap();
        let cfg = ExecutorConfig { step_timeout_ticks: 120, ..ExecutorConfig::default() };
        let mut ex = Executor::new(cfg);
        ex.start(&[prim(C, B), prim(B, C), prim(C, B)]).unwrap();
        let mut theta: Vec<Option<f32>> = Vec::new();
        let mut go =
            |deg: f32, n: usize| theta.extend(std::iter::repeat_n(Some(deg.to_radians()), n));
        go(180.0, 20); // in C: CtoB starts
        for k in 0..50 {
            go(180.0 - 2.0 * k as f32, 1); // rolls towards B
        }
        go(80.0, 30); // settles in B: reached; BtoC starts
        go(120.0, 200); // stuck between B and C: BtoC times out; CtoB waits
        theta.push(None); // a fault
        theta.extend(std::iter::repeat_n(Some(3.0f32), 10));
        let mut out = [0.0f32; 8];
        let mut reports = Vec::new();
        for t in theta {
            if let Some(r) = ex.tick(Sensed::from_theta(&st, t), &mut out) {
                reports.push(r);
            }
        }
        let outcomes: Vec<_> = reports.iter().map(|r| r.outcome).collect();
        assert_eq!(outcomes, [StepOutcome::Reached, StepOutcome::TimedOut, StepOutcome::Faulted]);
        assert_eq!(reports[0].wait_ticks, 5);
        assert_eq!(reports[1].play_ticks, 120);
        assert_eq!(reports[2].play_ticks, 0);
        assert!(ex.is_finished());
    }

    #[test]
    fn chain_errors() {
        let mut ex = Executor::<8>::new(ExecutorConfig::default());
        assert_eq!(ex.start(&[]), Err(ExecError::ChainLength));
        assert_eq!(ex.start(&[prim(A, B); MAX_CHAIN_STEPS + 1]), Err(ExecError::ChainLength));
        let lib = PrimitiveLibrary::new();
        assert_eq!(
            ex.start_sequence(&lib, &[A, B]),
            Err(ExecError::MissingPrimitive { from: A, to: B })
        );
    }
}
