//! `Consolidation`: after exploration (or on request), computes the Fisher weight map and the
//! motor primitive of every transition with enough trials (paper, section 3.4), a bounded
//! slice per call, into a fixed-capacity [`PrimitiveLibrary`].
//!
//! The walk: the states in theta order, for each its transition to the next state and to the
//! previous one ([`Direction::Next`], [`Direction::Prev`]; [`TRANSITIONS`] at most). A
//! transition is consolidated when the memory stores at least
//! [`ConsolidationConfig::min_successes`] successful trials (default 2: the paper takes the
//! transitions with more than one success, section 3.4) and
//! [`ConsolidationConfig::min_failures`] failed ones (default 1: S_B and the discriminant
//! need both classes, and a Fisher map needs three trials in all). The others are reported
//! [`TransitionStatus::TooFewTrials`]. A transition whose map fails (e.g.
//! [`FisherError::NoSeparation`]) is reported with its error and the walk goes on.
//!
//! Per transition: the [`FisherWeightMap`] (in the shared [`FisherWorkspace`]), then the
//! primitive of its representative successful trial with the muscles of eq. 13 at
//! [`ConsolidationConfig::contribution`]. The maps themselves are kept too
//! ([`Consolidation::maps`]: weights and discriminant scores for the figures, and to build
//! primitives at other contributions with [`Primitive::build`]).
//!
//! The states must not be relabelled while it runs (the memory clears its trials then):
//! that is [`ConsolidationError::Relabelled`]. If the stored trials change under a
//! transition's map, that transition ends with [`FisherError::InputsChanged`].
//!
//! Work per call: at most `budget_ops + max_unit_ops::<M>()` plus N ops (see
//! [`crate::fisher`] for the op); the muscle selection (a heap sort) runs in units of
//! [`SELECT_UNIT_OPS`](crate::primitive::SELECT_UNIT_OPS) ops; measured by the tests and
//! BENCHMARKS.md. The primitive's snapshot is moved to its window start one generator step per
//! unit. RAM: the consolidation holds one map and one primitive per transition, and the
//! caller provides the [`FisherWorkspace`]; their sizes at
//! M = 146 are in BENCHMARKS.md.

use crate::command::{DriftParams, RandomWalkDrift};
use crate::config::{TRANSITIONS, TRIAL_BEFORE, TRIAL_LEN};
use crate::fisher::{
    DRAW_OPS, FisherConfig, FisherError, FisherMap, FisherWeightMap, FisherWorkspace, Progress,
};
use crate::memory::{Direction, Outcome, TransitionMemory};
use crate::primitive::{
    MuscleMask, MuscleSelection, Primitive, PrimitiveError, PrimitiveLibrary,
    STATIONARY_MEAN_COMMAND, WeightConvention,
};
use crate::states::StableStates;
use crate::tagged::Tagged;

/// Ticks a primitive plays by default: from t_d - Tm to t_d + 250 ([`TRIAL_BEFORE`] + 250 + 1
/// = 301 ticks, 6 s). Why 250: the rolls of the body take their time, and a primitive that
/// stops before the roll ends leaves its end to chance. Over 5 seeds x 3000 s (5 months,
/// 712 successes) 90 % of the successes had entered their target 249 ticks after departure
/// (the median 52; per seed the 90th percentile was 82-343). The analysis window H of the
/// Fisher map stays the paper's Tm = Tp = 50 ([`TRIAL_LEN`]): the commands after it are
/// mostly after the outcome, and on seed 1 a map over the whole 301 ticks (every third
/// column) realised 13 of 120 starts at 90 % against 23 of 120 with the paper's H.
/// BENCHMARKS.md, "Issue 24", has the figures.
pub const PRIMITIVE_TICKS_COVERING_TRANSIT: u16 = (TRIAL_BEFORE + 250 + 1) as u16;

/// Ticks a primitive plays in the paper: its trial's window H ([`TRIAL_LEN`], 101).
pub const PRIMITIVE_TICKS_PAPER: u16 = TRIAL_LEN as u16;

/// Most ticks a primitive may play (60 s).
pub const MAX_PRIMITIVE_TICKS: u16 = 3000;

/// Which stored success of a transition becomes its primitive.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(u8)]
pub enum Representative {
    /// The paper's choice: the success whose discriminant score is farthest from the failed
    /// trials' mean (section 3.4.1), "the most successful trial".
    #[default]
    FarthestFromFailures = 0,
    /// The success that confirmed its entry into the target soonest after its departure.
    ShortestTransit = 1,
}

impl Representative {
    /// The choice of a byte (trace encoding), `None` when unknown.
    pub const fn from_u8(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::FarthestFromFailures),
            1 => Some(Self::ShortestTransit),
            _ => None,
        }
    }
}

/// What consolidation makes, and from which transitions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConsolidationConfig {
    /// Accumulated contribution C of eq. 13, in (0, 1]. Default 0.9 (the paper's working
    /// level: 90 % realises the movements, 85 % does not).
    pub contribution: f32,
    /// How eq. 13 treats negative weights. Default [`WeightConvention::Magnitude`].
    pub convention: WeightConvention,
    /// Regularisation of the Fisher maps.
    pub fisher: FisherConfig,
    /// Fewest stored successful trials to consolidate a transition (>= 1). Default 2.
    pub min_successes: u8,
    /// Fewest stored failed trials (>= 1). Default 1.
    pub min_failures: u8,
    /// Command of the muscles a primitive does not keep, in [0, 1]. Default
    /// [`STATIONARY_MEAN_COMMAND`] (the paper's 0.18).
    pub rest_command: f32,
    /// Ticks a primitive plays its trial's commands, from its window's first column (t_d -
    /// Tm), in [1, [`MAX_PRIMITIVE_TICKS`]]. Default [`PRIMITIVE_TICKS_COVERING_TRANSIT`];
    /// the paper's is [`PRIMITIVE_TICKS_PAPER`].
    pub primitive_ticks: u16,
    /// Which success becomes the primitive. It is chosen among the successes whose outcome
    /// was confirmed within the primitive's ticks (all of them if none was). Default
    /// [`Representative::FarthestFromFailures`].
    pub representative: Representative,
}

impl ConsolidationConfig {
    /// Every field 0: not a valid configuration, only the placeholder of a parked
    /// controller (all of whose bytes are 0, so that a `static` holding one is in `.bss`).
    pub const ZEROED: Self = Self {
        contribution: 0.0,
        convention: WeightConvention::Magnitude,
        fisher: FisherConfig { shrinkage: 0.0, discriminant_shrinkage: 0.0 },
        min_successes: 0,
        min_failures: 0,
        rest_command: 0.0,
        primitive_ticks: 0,
        representative: Representative::FarthestFromFailures,
    };

    /// The documented defaults of every field, as a constant (what [`Default`] gives).
    pub const DEFAULT: Self = Self {
        contribution: 0.9,
        convention: WeightConvention::Magnitude,
        fisher: FisherConfig::DEFAULT,
        min_successes: 2,
        min_failures: 1,
        rest_command: STATIONARY_MEAN_COMMAND,
        primitive_ticks: PRIMITIVE_TICKS_COVERING_TRANSIT,
        representative: Representative::FarthestFromFailures,
    };
}

impl Default for ConsolidationConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why consolidation could not run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConsolidationError {
    /// The configuration is invalid (contribution, rest command, minimum counts, primitive
    /// ticks).
    Config,
    /// The Fisher regularisation is invalid.
    Fisher(FisherError),
    /// The stable states were relabelled while it ran (the memory's trials are gone).
    Relabelled,
}

impl core::fmt::Display for ConsolidationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config => f.write_str("invalid consolidation configuration"),
            Self::Fisher(e) => write!(f, "invalid Fisher configuration: {e}"),
            Self::Relabelled => {
                f.write_str("the stable states were relabelled during consolidation")
            }
        }
    }
}

impl core::error::Error for ConsolidationError {}

pub(crate) fn check(
    config: &ConsolidationConfig,
    params: &DriftParams,
) -> Result<(), ConsolidationError> {
    config.fisher.validate().map_err(ConsolidationError::Fisher)?;
    let ok = config.contribution > 0.0
        && config.contribution <= 1.0
        && (0.0..=1.0).contains(&config.rest_command)
        && config.min_successes >= 1
        && config.min_failures >= 1
        && (1..=MAX_PRIMITIVE_TICKS).contains(&config.primitive_ticks)
        && params.validate().is_ok();
    if ok { Ok(()) } else { Err(ConsolidationError::Config) }
}

/// How one transition ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransitionStatus {
    /// Its map and primitive were made.
    Built,
    /// Fewer stored trials than the minimum.
    TooFewTrials,
    /// The Fisher map failed.
    Fisher(FisherError),
    /// The map was made but the primitive could not be.
    Primitive(PrimitiveError),
}

/// The report of one transition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransitionSummary {
    /// Start state label.
    pub from: u8,
    /// Target state label.
    pub to: u8,
    /// The side it leaves the start state by.
    pub direction: Direction,
    /// Stored successful trials (those used).
    pub successes: u8,
    /// Stored failed trials.
    pub failures: u8,
    /// Lifetime (since the last relabelling) successes and failures seen by the memory.
    pub lifetime: (u32, u32),
    /// How it ended.
    pub status: TransitionStatus,
    /// lambda of its map (0 unless built).
    pub eigenvalue: f32,
    /// Muscles kept in the Fisher problem.
    pub active_muscles: u16,
    /// Muscles kept by the primitive at the configured contribution.
    pub kept_muscles: u16,
    /// Index of its map in [`Consolidation::maps`].
    pub map: Option<u8>,
    /// Index of its primitive in [`Consolidation::library`].
    pub primitive: Option<u8>,
    /// Generator step of the representative trial's window start (to tell it apart from
    /// other start postures).
    pub representative_step: u64,
}

/// A summary whose bytes are all 0 (placeholder of [`Consolidation::PARKED`]).
const PARKED_SUMMARY: TransitionSummary = TransitionSummary {
    from: 0,
    to: 0,
    direction: Direction::Next,
    successes: 0,
    failures: 0,
    lifetime: (0, 0),
    status: TransitionStatus::Built,
    eigenvalue: 0.0,
    active_muscles: 0,
    kept_muscles: 0,
    map: None,
    primitive: None,
    representative_step: 0,
};

/// Work counters of a consolidation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ConsolidationStats {
    /// Calls of [`Consolidation::work`].
    pub calls: u32,
    /// Most ops spent in one call.
    pub max_call_ops: u32,
    /// Ops spent in all.
    pub total_ops: u64,
}

// One `Stage` exists at a time and there is no heap to box the larger variant into.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Stage<const M: usize> {
    /// The Fisher map in progress.
    Map(FisherWeightMap<M>),
    /// The muscle selection of eq. 13, one heap sift (or a chunk of muscles) per unit, then
    /// moving the representative's generator to its window start, one step per unit.
    Build { generator: RandomWalkDrift<M>, left: u8, selection: MuscleSelection<M> },
}

#[derive(Clone, Debug)]
struct Current<const M: usize> {
    stage: Stage<M>,
    summary: TransitionSummary,
}

/// The consolidation state machine (module docs).
#[derive(Clone, Debug)]
pub struct Consolidation<const M: usize> {
    config: ConsolidationConfig,
    params: DriftParams,
    started: bool,
    done: bool,
    epoch: u32,
    n_states: usize,
    slot: usize,
    /// `Tagged`, like `error`: an `Option` would keep `None` in a non-zero niche, and
    /// [`Self::PARKED`] must be zero in every byte.
    current: Tagged<Current<M>>,
    summaries: [Option<TransitionSummary>; TRANSITIONS],
    n_summaries: usize,
    maps: [FisherMap<M>; TRANSITIONS],
    n_maps: usize,
    library: PrimitiveLibrary<M>,
    stats: ConsolidationStats,
    error: Tagged<ConsolidationError>,
}

impl<const M: usize> Consolidation<M> {
    /// A consolidation of the trials recorded with the exploration parameters `params`; it
    /// starts at the first [`work`](Self::work).
    pub fn new(
        config: ConsolidationConfig,
        params: DriftParams,
    ) -> Result<Self, ConsolidationError> {
        let mut c = Self::PARKED;
        c.configure(config, params)?;
        Ok(c)
    }

    /// A consolidation as a constant (what a `static` controller starts from, no stack),
    /// given its configuration by [`configure`](Self::configure) before use.
    pub(crate) const PARKED: Self = Self {
        config: ConsolidationConfig::ZEROED,
        params: DriftParams::ZEROED,
        started: false,
        done: false,
        epoch: 0,
        n_states: 0,
        slot: 0,
        current: Tagged::None,
        // `Some`: `None` is a non-zero niche value, and every byte of PARKED must be 0.
        summaries: [Some(PARKED_SUMMARY); TRANSITIONS],
        n_summaries: 0,
        maps: [FisherMap::EMPTY; TRANSITIONS],
        n_maps: 0,
        library: PrimitiveLibrary::new(),
        stats: ConsolidationStats { calls: 0, max_call_ops: 0, total_ops: 0 },
        error: Tagged::None,
    };

    /// Replaces the configuration in place (no large value on the stack) and
    /// [`restart`](Self::restart)s.
    pub fn configure(
        &mut self,
        config: ConsolidationConfig,
        params: DriftParams,
    ) -> Result<(), ConsolidationError> {
        check(&config, &params)?;
        self.config = config;
        self.params = params;
        self.restart();
        Ok(())
    }

    /// Forgets every result; the next [`work`](Self::work) starts over.
    pub fn restart(&mut self) {
        self.started = false;
        self.done = false;
        self.slot = 0;
        self.current = Tagged::None;
        self.summaries = [None; TRANSITIONS];
        self.n_summaries = 0;
        self.n_maps = 0;
        self.library.clear();
        self.stats = ConsolidationStats::default();
        self.error = Tagged::None;
    }

    /// Whether every transition has been visited.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The primitives made so far.
    pub fn library(&self) -> &PrimitiveLibrary<M> {
        &self.library
    }

    /// The Fisher maps made so far (see [`TransitionSummary::map`]).
    pub fn maps(&self) -> &[FisherMap<M>] {
        self.maps.get(..self.n_maps).unwrap_or(&[])
    }

    /// The transitions visited so far, in walk order.
    pub fn summaries(&self) -> impl Iterator<Item = &TransitionSummary> {
        self.summaries.iter().take(self.n_summaries).flatten()
    }

    /// Work counters.
    pub fn stats(&self) -> &ConsolidationStats {
        &self.stats
    }

    /// The configuration.
    pub fn config(&self) -> &ConsolidationConfig {
        &self.config
    }

    /// Does whole units of work until `budget_ops` are spent (at least one unit) or every
    /// transition is done. `memory` and `states` must be the controller's, unchanged between
    /// calls (module docs).
    // Out of line: inlined into the controller's tick, its large frame (the copies of a map
    // and of a primitive) would be on every mode's path and raise the stack peak
    // (scripts/m4f-size.sh).
    #[inline(never)]
    pub fn work(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        memory: &TransitionMemory<M>,
        states: &StableStates,
        budget_ops: u32,
    ) -> Result<Progress, ConsolidationError> {
        if let Tagged::Some(e) = self.error {
            return Err(e);
        }
        if self.done {
            return Ok(Progress { spent_ops: 0, done: true });
        }
        if !self.started {
            self.started = true;
            self.epoch = states.epoch();
            self.n_states = if states.len() >= 2 { states.len() } else { 0 };
        } else if states.epoch() != self.epoch {
            self.error = Tagged::Some(ConsolidationError::Relabelled);
            self.current = Tagged::None;
            return Err(ConsolidationError::Relabelled);
        }
        let mut spent = 0u32;
        loop {
            let map_finished = matches!(
                self.current.as_ref().map(|c| &c.stage),
                Some(Stage::Map(map)) if map.result().is_some()
            );
            if map_finished {
                // A call of its own: its copies of the map and the selection's set-up are the
                // largest unit of consolidation.
                spent = spent.saturating_add(self.map_done(memory)).max(budget_ops);
            } else if let Some(cur) = self.current.as_mut() {
                let from = cur.summary.from;
                let dir = cur.summary.direction;
                match &mut cur.stage {
                    Stage::Map(map) => {
                        let s = memory.trials(from, dir, Outcome::Success);
                        let f = memory.trials(from, dir, Outcome::Failure);
                        let left = budget_ops.saturating_sub(spent).max(1);
                        match map.work(ws, s, f, left) {
                            Ok(p) => {
                                spent = spent.saturating_add(p.spent_ops);
                                if p.done {
                                    // map_done starts the next call.
                                    spent = spent.max(budget_ops);
                                }
                            }
                            Err(e) => {
                                let mut summary = cur.summary;
                                summary.status = TransitionStatus::Fisher(e);
                                self.record(summary);
                                self.current = Tagged::None;
                                spent = spent.saturating_add(1);
                            }
                        }
                    }
                    Stage::Build { generator, left, selection } => {
                        let mask = selection.result();
                        if mask.is_none() {
                            spent = spent.saturating_add(selection.step());
                        } else if let Some(Err(e)) = mask {
                            let mut summary = cur.summary;
                            summary.status = TransitionStatus::Primitive(e);
                            self.record(summary);
                            self.current = Tagged::None;
                            spent = spent.saturating_add(1);
                        } else if *left > 0 {
                            generator.step();
                            *left -= 1;
                            spent = spent.saturating_add(M as u32 * DRAW_OPS);
                        } else {
                            let p = Primitive {
                                from: cur.summary.from,
                                to: cur.summary.to,
                                direction: cur.summary.direction,
                                snapshot: generator.snapshot(),
                                params: self.params,
                                length: self.config.primitive_ticks,
                                mask: match mask {
                                    Some(Ok(m)) => m,
                                    _ => MuscleMask::EMPTY,
                                },
                                contribution: self.config.contribution,
                                rest_command: self.config.rest_command,
                            };
                            let mut summary = cur.summary;
                            summary.kept_muscles = p.kept() as u16;
                            let index = self.library.len();
                            if self.library.push(p).is_ok() {
                                summary.primitive = Some(index as u8);
                                summary.status = TransitionStatus::Built;
                            }
                            self.record(summary);
                            self.current = Tagged::None;
                            spent = spent.saturating_add(2 * M as u32);
                        }
                    }
                }
            } else if self.slot < 2 * self.n_states {
                spent = spent.saturating_add(self.visit(memory, states));
                if self.current.is_some() {
                    // A new map was built: its construction ends the call.
                    spent = spent.max(budget_ops);
                }
            } else {
                self.done = true;
                log::info!(
                    "consolidation done: {} primitives, {} ops in {} calls",
                    self.library.len(),
                    self.stats.total_ops + spent as u64,
                    self.stats.calls + 1
                );
                break;
            }
            if spent >= budget_ops {
                break;
            }
        }
        self.stats.calls = self.stats.calls.saturating_add(1);
        self.stats.max_call_ops = self.stats.max_call_ops.max(spent);
        self.stats.total_ops = self.stats.total_ops.saturating_add(spent as u64);
        Ok(Progress { spent_ops: spent, done: self.done })
    }

    /// Looks at the next transition of the walk: starts its map or records why not.
    fn visit(&mut self, memory: &TransitionMemory<M>, states: &StableStates) -> u32 {
        let i = self.slot / 2;
        let direction = if self.slot.is_multiple_of(2) { Direction::Next } else { Direction::Prev };
        self.slot += 1;
        let Some(state) = states.get(i) else { return 1 };
        let j = match direction {
            Direction::Next => states.next(i),
            Direction::Prev => states.prev(i),
        };
        let to = states.get(j).map_or(state.label, |t| t.label);
        let from = state.label;
        let s = memory.trials(from, direction, Outcome::Success);
        let f = memory.trials(from, direction, Outcome::Failure);
        let mut summary = TransitionSummary {
            from,
            to,
            direction,
            successes: s.len() as u8,
            failures: f.len() as u8,
            lifetime: memory.counts(from, direction),
            status: TransitionStatus::TooFewTrials,
            ..PARKED_SUMMARY
        };
        if s.len() < self.config.min_successes as usize
            || f.len() < self.config.min_failures as usize
        {
            self.record(summary);
            return 16;
        }
        match FisherWeightMap::begin(self.params, self.config.fisher, s, f) {
            Ok(map) => self.current = Tagged::Some(Current { stage: Stage::Map(map), summary }),
            Err(e) => {
                summary.status = TransitionStatus::Fisher(e);
                self.record(summary);
            }
        }
        16
    }

    /// The current map is done: keep it, select the muscles (eq. 13) and start moving the
    /// representative's generator to its window start. Returns the ops.
    fn map_done(&mut self, memory: &TransitionMemory<M>) -> u32 {
        let Some(cur) = self.current.take() else { return 1 };
        let mut summary = cur.summary;
        let Stage::Map(map) = cur.stage else { return 1 };
        let Some(map) = map.result() else { return 1 };
        summary.eigenvalue = map.eigenvalue;
        summary.active_muscles = map.active_count() as u16;
        if let Some(slot) = self.maps.get_mut(self.n_maps) {
            *slot = *map;
            summary.map = Some(self.n_maps as u8);
            self.n_maps += 1;
        }
        // The map's copy and the selection's set-up (its heap sort runs in the Build stage's
        // units): charged like a generator step.
        let ops = M as u32 * DRAW_OPS;
        let successes = memory.trials(summary.from, summary.direction, Outcome::Success);
        let chosen = representative(map, successes, &self.config);
        let Some(trial) = successes.get(chosen) else {
            summary.status = TransitionStatus::Fisher(FisherError::InputsChanged);
            self.record(summary);
            return ops;
        };
        if let Some(kept) = summary.map.and_then(|i| self.maps.get_mut(i as usize)) {
            kept.set_representative(chosen);
        }
        summary.representative_step = trial.window_start_step;
        let selection = match MuscleSelection::new(
            &map.weights,
            self.config.contribution,
            self.config.convention,
        ) {
            Ok(s) => s,
            Err(e) => {
                summary.status = TransitionStatus::Primitive(e);
                self.record(summary);
                return ops;
            }
        };
        match RandomWalkDrift::new(self.params, 0) {
            Ok(mut generator) => {
                generator.restore(&trial.snapshot);
                self.current = Tagged::Some(Current {
                    stage: Stage::Build { generator, left: trial.replay_offset, selection },
                    summary,
                });
            }
            Err(e) => {
                summary.status = TransitionStatus::Primitive(PrimitiveError::Params(e));
                self.record(summary);
            }
        }
        ops
    }

    fn record(&mut self, summary: TransitionSummary) {
        if let Some(slot) = self.summaries.get_mut(self.n_summaries) {
            *slot = Some(summary);
            self.n_summaries += 1;
        }
    }
}

/// The index (into `successes`) of the success the primitive is made of: by
/// `config.representative`, among the successes confirmed within `config.primitive_ticks`
/// (all of them when none was), the first on ties. O(successes).
fn representative<const M: usize>(
    map: &FisherMap<M>,
    successes: &[crate::memory::Trial<M>],
    config: &ConsolidationConfig,
) -> usize {
    let covered = |t: &crate::memory::Trial<M>| {
        (t.resolved_after_ticks as usize + TRIAL_BEFORE) < config.primitive_ticks as usize
    };
    let any_covered = successes.iter().any(covered);
    let mut best: Option<(usize, f32)> = None;
    for (k, t) in successes.iter().enumerate() {
        if any_covered && !covered(t) {
            continue;
        }
        // Larger is better.
        let merit = match config.representative {
            Representative::FarthestFromFailures => {
                libm::fabsf(map.scores.get(k).copied().unwrap_or(0.0) - map.failure_mean)
            }
            Representative::ShortestTransit => -(t.resolved_after_ticks as f32),
        };
        if best.is_none_or(|(_, m)| merit > m) {
            best = Some((k, merit));
        }
    }
    best.map_or(map.representative as usize, |(k, _)| k)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::fisher::max_unit_ops;
    use crate::fisher::test_support::{recorded_memory, run};

    #[test]
    fn consolidates_in_bounded_slices() {
        let (mem, st) = recorded_memory::<146>(3, 40);
        let mut ws = Box::new(FisherWorkspace::<146>::new());
        let mut c =
            Consolidation::<146>::new(ConsolidationConfig::default(), DriftParams::PAPER).unwrap();
        let budget = 20_000;
        let mut calls = 0;
        loop {
            let p = c.work(&mut ws, &mem, &st, budget).unwrap();
            calls += 1;
            assert!(
                p.spent_ops <= budget + max_unit_ops::<146>() + 2 * 146 + 64,
                "{}",
                p.spent_ops
            );
            if p.done {
                break;
            }
            assert!(calls < 100_000);
        }
        let stats = *c.stats();
        std::println!(
            "consolidation (recorded, 3 states): {} calls, max {} ops/call (budget {budget}, \
             max unit {}), total {} ops",
            stats.calls,
            stats.max_call_ops,
            max_unit_ops::<146>(),
            stats.total_ops
        );
        let sums: Vec<_> = c.summaries().copied().collect();
        assert_eq!(sums.len(), 6, "3 states, 2 directions");
        let built: Vec<_> = sums.iter().filter(|s| s.status == TransitionStatus::Built).collect();
        assert_eq!(built.len(), 1, "{sums:?}");
        let ab = built[0];
        assert_eq!((ab.from, ab.to, ab.direction), (0, 1, Direction::Next));
        assert_eq!(c.library().len(), 1);
        let p = c.library().find(0, 1).unwrap();
        assert_eq!(p.kept() as u16, ab.kept_muscles);
        assert!(ab.kept_muscles > 0 && ab.kept_muscles <= ab.active_muscles);
        // The primitive built in slices is the one-shot build of the representative.
        let rep =
            mem.trials(0, Direction::Next, Outcome::Success)[c.maps()[0].representative as usize];
        let one = Primitive::build(
            &rep,
            &c.maps()[0].weights,
            0.9,
            WeightConvention::Magnitude,
            DriftParams::PAPER,
            STATIONARY_MEAN_COMMAND,
            PRIMITIVE_TICKS_COVERING_TRANSIT,
        )
        .unwrap();
        assert_eq!(*p, one);
        assert_eq!(ab.representative_step, rep.window_start_step);
        // Same map as a direct computation.
        let s = mem.trials(0, Direction::Next, Outcome::Success);
        let f = mem.trials(0, Direction::Next, Outcome::Failure);
        let (direct, _, _) = run(DriftParams::PAPER, FisherConfig::default(), s, f, u32::MAX);
        assert_eq!(
            c.maps()[0].weights.map(f32::to_bits),
            direct.unwrap().weights.map(f32::to_bits)
        );
        // Done stays done.
        assert_eq!(
            c.work(&mut ws, &mem, &st, budget).unwrap(),
            Progress { spent_ops: 0, done: true }
        );
    }

    #[test]
    fn relabelling_and_bad_config() {
        let d = ConsolidationConfig::default();
        for cfg in [
            ConsolidationConfig { contribution: 1.5, ..d },
            ConsolidationConfig { primitive_ticks: 0, ..d },
            ConsolidationConfig { primitive_ticks: MAX_PRIMITIVE_TICKS + 1, ..d },
        ] {
            assert_eq!(
                Consolidation::<8>::new(cfg, DriftParams::PAPER).err(),
                Some(ConsolidationError::Config),
                "{cfg:?}"
            );
        }
        let (mem, mut st) = recorded_memory::<8>(1, 10);
        let mut ws = Box::new(FisherWorkspace::<8>::new());
        let mut c =
            Consolidation::<8>::new(ConsolidationConfig::default(), DriftParams::PAPER).unwrap();
        c.work(&mut ws, &mem, &st, 100).unwrap();
        // A different set of states: a new epoch.
        st.set_regions(&[crate::states::Region {
            peak_rad: 1.0,
            lower_rad: 0.5,
            upper_rad: 1.5,
            weight: 1.0,
        }])
        .unwrap();
        assert_eq!(c.work(&mut ws, &mem, &st, 100), Err(ConsolidationError::Relabelled));
        // With one state there is nothing to do.
        c.restart();
        assert!(c.work(&mut ws, &mem, &st, 100).unwrap().done);
        assert_eq!(c.summaries().count(), 0);
    }

    /// The representative: among the successes the primitive covers, the farthest from the
    /// failures or the soonest confirmed; every success when none is covered.
    #[test]
    fn the_representative_is_chosen_among_the_covered_successes() {
        use crate::fisher::test_support::random_trial;
        let mut map = FisherMap::<8>::EMPTY;
        map.successes = 4;
        map.failures = 2;
        map.failure_mean = 0.0;
        map.scores[..6].copy_from_slice(&[3.0, -9.0, 1.0, 5.0, 0.0, 0.0]);
        let mut s: Vec<crate::memory::Trial<8>> =
            (0..4).map(|k| random_trial(k, Outcome::Success)).collect();
        for (t, after) in s.iter_mut().zip([40u16, 60, 20, 400]) {
            t.resolved_after_ticks = after;
        }
        let far = ConsolidationConfig::default();
        let soon = ConsolidationConfig { representative: Representative::ShortestTransit, ..far };
        // 301 ticks cover 40, 60 and 20 (+ Tm = 50 < 301), not 400.
        assert_eq!(representative(&map, &s, &far), 1, "|-9| is the farthest covered");
        assert_eq!(representative(&map, &s, &soon), 2);
        // The paper's 101 ticks cover only the 20 and 40 (70 and 90 < 101).
        let paper = ConsolidationConfig { primitive_ticks: PRIMITIVE_TICKS_PAPER, ..far };
        assert_eq!(representative(&map, &s, &paper), 0);
        // None covered: all count.
        let short = ConsolidationConfig { primitive_ticks: 10, ..far };
        assert_eq!(representative(&map, &s, &short), 1);
        let short_soon =
            ConsolidationConfig { representative: Representative::ShortestTransit, ..short };
        assert_eq!(representative(&map, &s, &short_soon), 2);
    }
}
