//! `TransitionMemory`: departures from stable states as trials, their outcome (success or
//! failure, paper Fig. 10), and their motor commands stored as generator snapshots.
//!
//! ## Segmentation ([`Segmenter`])
//! t_d is the tick theta leaves the region of the state it was in, widened by
//! [`LearningConfig::departure_margin_rad`] on both sides (hysteresis: theta must go that far
//! out for a departure; 0 is the paper's literal rule). The trial is of the
//! transition to the neighbour on the side it left by (past the upper bound: the next state
//! in theta order; past the lower bound: the previous one; neighbours wrap, the last state's
//! next is the first). **Success**: theta enters the neighbour's region before it re-enters
//! the start region. **Failure**: it re-enters the start region first. An entry counts once
//! theta has stayed in the region [`LearningConfig::entry_dwell_ticks`] consecutive ticks (1 is
//! the paper's literal rule; the default 5 keeps chatter across a boundary from splitting one
//! movement into many trials: while a trial is unresolved, brief re-entries and new exits
//! belong to it). A trial is dropped (and counted) when a fault frame arrives before its window
//! is complete or before it is resolved, when its start region moves by more than
//! [`LearningConfig::region_move_tolerance_rad`] or loses its label under it, when theta
//! enters a state that is neither the start nor the target, or when its window would start
//! before the first tick. With fewer than two states there are no transitions.
//!
//! ## Storage ("trials are seeds", docs/DESIGN.md)
//! The window is H = the commands of ticks t_d - Tm ..= t_d + Tp (Tm = Tp = 50, 101
//! columns). Its start lies in the past when the departure is seen, so the memory keeps a ring
//! of [`SNAPSHOT_RING`] generator snapshots, one every [`SNAPSHOT_STRIDE`] generator steps, and
//! stores a trial as the last ring snapshot at or before its window start plus a replay offset
//! (< [`SNAPSHOT_STRIDE`] steps). [`Trial::replay`] regenerates the window column by column,
//! bit for bit. Steps are counted in generator steps (fault ticks do not step the generator),
//! and a window containing a fault is never stored, so regenerated columns equal the commands
//! the controller sent.
//!
//! Capacity: [`TRIALS_PER_OUTCOME`] successes and as many failures per transition, in one of
//! [`TRIAL_BANKS`] banks given to a transition when it stores its first trial (a ninth
//! transition takes the bank stored into least recently, counted as
//! [`MemoryCounters::evicted`]); when a bank is full, the oldest of that kind is overwritten
//! and counted ([`MemoryCounters::overwritten`]). Lifetime success/failure counts are kept
//! apart from the stored trials.
//!
//! ## Relabelling
//! When the states are relabelled (their set changed, see [`StableStates::epoch`]), labels
//! change meaning but the trials do not: the memory keeps the states of the epoch it last saw
//! and maps each transition to the new labels when its start and its target are still states
//! (each old peak in a new region and that region's peak in the old region) and still
//! neighbours on the same side. Its bank, counts and resolved trials in flight follow the new
//! label (a rewrite of labels, no trial is copied); a transition with no counterpart (a state
//! vanished, or a new one now lies between them) loses its trials. Each relabelling's kept and
//! lost trials are reported ([`TransitionMemory::last_relabel`], and summed in
//! [`MemoryCounters::kept_on_relabel`] and [`MemoryCounters::lost_on_relabel`]).
//!
//! RAM at M = 146: a [`Trial`] is 632 bytes (its snapshot 604), the store 8 x 16 trials =
//! 81 KB, the ring 7 snapshots and the in-flight slots [`TRIALS_IN_FLIGHT`] trials (about
//! 11 KB together); `size_of::<TransitionMemory<146>>()` is pinned by a test.
//!
//! Work per tick: O(1) plus one M-word snapshot copy every [`SNAPSHOT_STRIDE`] ticks, one
//! when a departure is recorded and one when a trial is stored; at a relabelling, at most
//! 12 x 6 region tests and 128 label rewrites.

use crate::bounded::Bounded;
use crate::command::{DriftParams, GeneratorSnapshot, ParamError, RandomWalkDrift};
use crate::config::{
    MAX_STATES, SNAPSHOT_RING, SNAPSHOT_STRIDE, TRANSITIONS, TRIAL_BANKS, TRIAL_BEFORE, TRIAL_LEN,
    TRIALS_IN_FLIGHT, TRIALS_PER_OUTCOME,
};
use crate::density::wrapped_residual;
use crate::learning::LearningConfig;
use crate::states::{StableState, StableStates};

/// The result of a trial (paper, Fig. 10).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Outcome {
    /// theta reached the neighbouring state.
    Success = 0,
    /// theta came back to the start state first.
    Failure = 1,
}

/// The side a departure left its state by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Direction {
    /// Past the upper bound, towards the next state (increasing theta).
    Next = 0,
    /// Past the lower bound, towards the previous state.
    Prev = 1,
}

/// Why a trial was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DropReason {
    /// A fault frame arrived inside its window or before its outcome.
    Fault,
    /// Its start region moved (or lost its label) under it.
    RegionMoved,
    /// The states were relabelled.
    Relabel,
    /// theta entered a state that is neither the start nor the target.
    Skipped,
    /// The window would start before the first tick.
    TooEarly,
    /// [`TRIALS_IN_FLIGHT`] were already in flight (the oldest is dropped).
    InFlightFull,
}

/// A departure: the start of a trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Departure {
    /// Controller tick of t_d (the first tick outside the start region).
    pub tick: u64,
    /// Label of the start state (0 = A).
    pub from: u8,
    /// Label of the target neighbour.
    pub to: u8,
    /// The side it left by.
    pub direction: Direction,
}

/// What one tick of a [`Segmenter`] produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentEvent {
    /// A trial started.
    Departed(Departure),
    /// A trial ended with this outcome (at the tick the entry was confirmed).
    Resolved(Departure, Outcome),
    /// A trial was abandoned.
    Dropped(Departure, DropReason),
}

/// The trial segmentation of a theta path against a set of stable states (the rule of the
/// module docs). Shared by the online memory and the offline reference, so both segment
/// alike.
#[derive(Clone, Debug)]
pub struct Segmenter {
    dwell: u32,
    move_tolerance_rad: f32,
    margin_rad: f32,
    confirmed: Option<u8>,
    candidate: Option<u8>,
    candidate_ticks: u32,
    prev_near: bool,
    pending: Option<(Departure, f32, f32)>,
    epoch: u32,
    generation: u32,
}

/// A departure whose bytes are all 0 (placeholder).
const PARKED_DEPARTURE: Departure =
    Departure { tick: 0, from: 0, to: 0, direction: Direction::Next };

impl Segmenter {
    /// All bytes 0, for [`TransitionMemory::PARKED`] (`pending` is `Some` because `None` is
    /// a non-zero niche value); replaced by [`new`](Self::new) on reset.
    const PARKED: Self = Self {
        dwell: 0,
        move_tolerance_rad: 0.0,
        margin_rad: 0.0,
        confirmed: None,
        candidate: None,
        candidate_ticks: 0,
        prev_near: false,
        pending: Some((PARKED_DEPARTURE, 0.0, 0.0)),
        epoch: 0,
        generation: 0,
    };

    /// A segmenter with the dwell and move tolerance of `config`.
    pub const fn new(config: &LearningConfig) -> Self {
        Self {
            dwell: if config.entry_dwell_ticks > 1 { config.entry_dwell_ticks } else { 1 },
            move_tolerance_rad: config.region_move_tolerance_rad,
            margin_rad: config.departure_margin_rad,
            pending: None,
            ..Self::PARKED
        }
    }

    /// The unresolved trial, if any.
    pub fn pending(&self) -> Option<Departure> {
        self.pending.map(|(d, _, _)| d)
    }

    /// The label of the last state theta settled in.
    pub fn current_state(&self) -> Option<u8> {
        self.confirmed
    }

    /// One tick: `theta` in radians, or `None` for a fault frame. At most two events (a drop
    /// caused by new states, then a departure or an outcome; or a departure and, with a dwell
    /// of 1 tick, its immediate success).
    pub fn step(
        &mut self,
        tick: u64,
        theta: Option<f32>,
        states: &StableStates,
    ) -> [Option<SegmentEvent>; 2] {
        let mut out = [None; 2];
        let mut n = 0usize;
        let mut emit = |e: SegmentEvent, out: &mut [Option<SegmentEvent>; 2]| {
            if let Some(slot) = out.get_mut(n) {
                *slot = Some(e);
                n += 1;
            }
        };
        if states.epoch() != self.epoch {
            self.epoch = states.epoch();
            self.generation = states.generation();
            self.confirmed = None;
            self.candidate = None;
            self.candidate_ticks = 0;
            self.prev_near = false;
            if let Some((d, _, _)) = self.pending.take() {
                emit(SegmentEvent::Dropped(d, DropReason::Relabel), &mut out);
            }
        } else if states.generation() != self.generation {
            self.generation = states.generation();
            if let Some((d, lo, hi)) = self.pending {
                let moved = match states.index_of(d.from).and_then(|i| states.get(i)) {
                    Some(s) => {
                        libm::fabsf(wrapped_residual(s.lower_rad, lo)) > self.move_tolerance_rad
                            || libm::fabsf(wrapped_residual(s.upper_rad, hi))
                                > self.move_tolerance_rad
                    }
                    None => true,
                };
                if moved {
                    self.pending = None;
                    emit(SegmentEvent::Dropped(d, DropReason::RegionMoved), &mut out);
                }
            }
        }
        let Some(theta) = theta else {
            self.candidate = None;
            self.candidate_ticks = 0;
            self.prev_near = false;
            if let Some((d, _, _)) = self.pending.take() {
                emit(SegmentEvent::Dropped(d, DropReason::Fault), &mut out);
            }
            return out;
        };
        let index = states.classify(theta);
        let cur = index.and_then(|i| states.get(i)).map(|s| s.label);
        // Departure: last tick theta was near the confirmed state (inside its region, or
        // outside it by at most the margin without being in another state) and now it is
        // not. The margin is hysteresis: a wobble across the band's edge is not a trial.
        let mut near = false;
        if let Some(from) = self.confirmed
            && let Some(i) = states.index_of(from)
            && let Some(s) = states.get(i)
        {
            let past_upper = arc(s.upper_rad, theta);
            let before_lower = arc(theta, s.lower_rad);
            near = cur == Some(from)
                || (cur.is_none() && past_upper.min(before_lower) <= self.margin_rad);
            if self.pending.is_none() && self.prev_near && !near && states.len() >= 2 {
                let (direction, j) = if past_upper <= before_lower {
                    (Direction::Next, states.next(i))
                } else {
                    (Direction::Prev, states.prev(i))
                };
                let to = states.get(j).map_or(from, |t| t.label);
                let d = Departure { tick, from, to, direction };
                self.pending = Some((d, s.lower_rad, s.upper_rad));
                emit(SegmentEvent::Departed(d), &mut out);
            }
        }
        // Entries count after the dwell.
        match cur {
            Some(l) if self.candidate == Some(l) => {
                self.candidate_ticks = self.candidate_ticks.saturating_add(1)
            }
            Some(l) => {
                self.candidate = Some(l);
                self.candidate_ticks = 1;
            }
            None => {
                self.candidate = None;
                self.candidate_ticks = 0;
            }
        }
        if let Some(l) = cur
            && self.candidate_ticks == self.dwell
        {
            if let Some((d, _, _)) = self.pending.take() {
                let e = if l == d.from {
                    SegmentEvent::Resolved(d, Outcome::Failure)
                } else if l == d.to {
                    SegmentEvent::Resolved(d, Outcome::Success)
                } else {
                    SegmentEvent::Dropped(d, DropReason::Skipped)
                };
                emit(e, &mut out);
            }
            self.confirmed = Some(l);
        }
        self.prev_near = near;
        out
    }
}

/// Counter-clockwise angle from `from` to `to`, in [0, 2 pi).
fn arc(from: f32, to: f32) -> f32 {
    let d = to - from;
    if d < 0.0 { d + core::f32::consts::TAU } else { d }
}

/// One stored trial: the seed of its 101 command columns and what happened.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trial<const M: usize> {
    /// Generator state `replay_offset` steps before the window's first column.
    pub snapshot: GeneratorSnapshot<M>,
    /// Steps to discard after restoring `snapshot`, in [0, [`SNAPSHOT_STRIDE`]).
    pub replay_offset: u8,
    /// Generator step index of the window's first column (t_d - Tm).
    pub window_start_step: u64,
    /// The departure.
    pub departure: Departure,
    /// The outcome.
    pub outcome: Outcome,
    /// Generator steps (exploration ticks) from the departure to the tick the outcome was
    /// confirmed (the entry into the target, or back into the start, plus the entry dwell),
    /// saturated at `u16::MAX`.
    pub resolved_after_ticks: u16,
}

impl<const M: usize> Trial<M> {
    /// The placeholder of an empty slot (all bytes 0).
    const EMPTY: Self = Self {
        snapshot: GeneratorSnapshot { rng_state: [0; 16], levels: [0; M], phase: 0 },
        replay_offset: 0,
        window_start_step: 0,
        departure: PARKED_DEPARTURE,
        outcome: Outcome::Success,
        resolved_after_ticks: 0,
    };

    /// Starts regenerating the window with the exploration parameters `params` (those of the
    /// controller that recorded it).
    pub fn replay(&self, params: DriftParams) -> Result<TrialReplay<M>, ParamError> {
        let mut generator = RandomWalkDrift::new(params, 0)?;
        generator.restore(&self.snapshot);
        for _ in 0..self.replay_offset {
            generator.step();
        }
        Ok(TrialReplay { generator, remaining: TRIAL_LEN })
    }
}

/// Regenerates a trial's window one column (one tick's M commands) at a time.
#[derive(Clone, Debug)]
pub struct TrialReplay<const M: usize> {
    generator: RandomWalkDrift<M>,
    remaining: usize,
}

impl<const M: usize> TrialReplay<M> {
    /// The next column's commands (t_d - Tm first), or `None` after [`TRIAL_LEN`] columns.
    /// O(M).
    pub fn next_column(&mut self) -> Option<[f32; M]> {
        if self.remaining == 0 {
            return None;
        }
        self.remaining -= 1;
        self.generator.step();
        Some(self.generator.commands())
    }
}

/// Counts of what the memory dropped or overwrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryCounters {
    /// Trials dropped by a fault in their window or before their outcome.
    pub dropped_fault: u32,
    /// Trials dropped because their start region moved.
    pub dropped_region_moved: u32,
    /// Trials in flight dropped by a relabelling.
    pub dropped_relabel: u32,
    /// Trials dropped because theta entered a non-neighbouring state.
    pub dropped_skipped: u32,
    /// Trials whose window would start before the first tick.
    pub dropped_too_early: u32,
    /// Trials dropped because [`TRIALS_IN_FLIGHT`] were in flight.
    pub dropped_in_flight_full: u32,
    /// Stored trials overwritten by newer ones (capacity reached).
    pub overwritten: u32,
    /// Stored trials re-assigned to their transition's new labels at a relabelling.
    pub kept_on_relabel: u32,
    /// Stored trials lost at a relabelling: their start or target state vanished, or the two
    /// are no longer neighbours.
    pub lost_on_relabel: u32,
    /// Stored trials lost because their transition's bank was given to another transition
    /// (more than [`TRIAL_BANKS`] transitions seen).
    pub evicted: u32,
}

impl MemoryCounters {
    /// All counters at 0.
    pub const ZERO: Self = Self {
        dropped_fault: 0,
        dropped_region_moved: 0,
        dropped_relabel: 0,
        dropped_skipped: 0,
        dropped_too_early: 0,
        dropped_in_flight_full: 0,
        overwritten: 0,
        kept_on_relabel: 0,
        lost_on_relabel: 0,
        evicted: 0,
    };
}

/// The stored trials of one transition and outcome: a ring, not a
/// [`Bounded`](crate::bounded::Bounded) list, since once full each trial overwrites the oldest
/// (a `Bounded` with the ring's index beside it would add its padding to each of the 16
/// banks, RAM the Cortex-M4F budget does not have).
#[derive(Clone, Copy, Debug)]
struct Bank<const M: usize> {
    trials: [Trial<M>; TRIALS_PER_OUTCOME],
    len: usize,
    next: usize,
}

impl<const M: usize> Bank<M> {
    const EMPTY: Self = Self { trials: [Trial::EMPTY; TRIALS_PER_OUTCOME], len: 0, next: 0 };

    /// Stores a trial; returns whether an older one was overwritten.
    fn push(&mut self, t: &Trial<M>) -> bool {
        let overwrote = self.len >= TRIALS_PER_OUTCOME;
        if let Some(slot) = self.trials.get_mut(self.next) {
            *slot = *t;
        }
        self.next = (self.next + 1) % TRIALS_PER_OUTCOME;
        self.len = (self.len + 1).min(TRIALS_PER_OUTCOME);
        overwrote
    }

    /// Forgets its trials; returns how many it held.
    fn empty(&mut self) -> u32 {
        let n = self.len as u32;
        self.len = 0;
        self.next = 0;
        n
    }

    /// The stored trials, in storage order.
    fn trials(&self) -> &[Trial<M>] {
        self.trials.get(..self.len).unwrap_or(&[])
    }

    /// The stored trials, mutable.
    fn trials_mut(&mut self) -> &mut [Trial<M>] {
        self.trials.get_mut(..self.len).unwrap_or(&mut [])
    }
}

/// The store: [`TRIAL_BANKS`] banks (a success and a failure [`Bank`] each), each held by
/// one transition slot from its first stored trial until it is evicted or the transition
/// vanishes at a relabelling.
#[derive(Clone, Copy, Debug)]
struct TrialBanks<const M: usize> {
    banks: [[Bank<M>; 2]; TRIAL_BANKS],
    /// Per bank: the transition slot it holds + 1 (0 = free; all-zero parked bytes).
    owner: [u8; TRIAL_BANKS],
    /// Per bank: generator step of its last store (the eviction order).
    used: [u64; TRIAL_BANKS],
}

impl<const M: usize> TrialBanks<M> {
    const EMPTY: Self = Self {
        banks: [[Bank::EMPTY; 2]; TRIAL_BANKS],
        owner: [0; TRIAL_BANKS],
        used: [0; TRIAL_BANKS],
    };

    /// The bank of transition slot `s`, if it has one.
    fn find(&self, s: usize) -> Option<usize> {
        self.owner.iter().position(|&x| x as usize == s + 1)
    }

    /// Empties bank `b` (only the lengths: stale trials are never read before being
    /// written); returns the trials it held.
    fn empty(&mut self, b: usize) -> u32 {
        let mut n = 0u32;
        for k in self.banks.get_mut(b).into_iter().flatten() {
            n = n.saturating_add(k.empty());
        }
        n
    }

    /// Stores `t` for slot `s` at generator step `step`: into its bank, else a free one,
    /// else the least recently stored into (the first of equals), emptied. Returns the
    /// trials evicted and whether an older trial of the kind was overwritten.
    fn store(&mut self, s: usize, t: &Trial<M>, step: u64) -> (u32, bool) {
        let mut evicted = 0;
        let b = match self.find(s) {
            Some(b) => b,
            None => {
                let b = self.owner.iter().position(|&x| x == 0).unwrap_or_else(|| {
                    self.used.iter().enumerate().min_by_key(|&(_, u)| *u).map_or(0, |(j, _)| j)
                });
                evicted = self.empty(b);
                if let Some(x) = self.owner.get_mut(b) {
                    *x = s as u8 + 1;
                }
                b
            }
        };
        if let Some(u) = self.used.get_mut(b) {
            *u = step;
        }
        let overwrote = self
            .banks
            .get_mut(b)
            .and_then(|k| k.get_mut(t.outcome as usize))
            .is_some_and(|bank| bank.push(t));
        (evicted, overwrote)
    }

    /// The stored trials of slot `s` and `outcome`.
    fn trials(&self, s: usize, outcome: Outcome) -> &[Trial<M>] {
        self.find(s)
            .and_then(|b| self.banks.get(b))
            .and_then(|b| b.get(outcome as usize))
            .map_or(&[], |b| b.trials())
    }
}

#[derive(Clone, Copy, Debug)]
struct InFlight<const M: usize> {
    trial: Trial<M>,
    resolved: bool,
    active: bool,
}

#[derive(Clone, Copy, Debug)]
struct RingSlot<const M: usize> {
    step: u64,
    valid: bool,
    snapshot: GeneratorSnapshot<M>,
}

/// What the last relabelling did to the stored trials (all 0 before the first).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RelabelReport {
    /// Relabellings seen so far, the first labelling (from no states) included (0: none
    /// yet, the other fields are 0).
    pub count: u32,
    /// Controller tick of the last relabelling.
    pub tick: u64,
    /// [`StableStates::epoch`] after it.
    pub epoch: u32,
    /// States before and after it.
    pub states_before: u8,
    /// States after it.
    pub states_after: u8,
    /// Stored trials (and resolved trials in flight) re-assigned to the new labels.
    pub kept: u32,
    /// Stored trials (and resolved trials in flight) lost: their transition has no
    /// counterpart among the new states.
    pub lost: u32,
}

impl RelabelReport {
    const ZERO: Self =
        Self { count: 0, tick: 0, epoch: 0, states_before: 0, states_after: 0, kept: 0, lost: 0 };
}

/// The online transition memory for `M` muscles.
#[derive(Clone, Debug)]
pub struct TransitionMemory<const M: usize> {
    segmenter: Segmenter,
    ring: [RingSlot<M>; SNAPSHOT_RING],
    in_flight: [InFlight<M>; TRIALS_IN_FLIGHT],
    /// Success and failure banks, given to transitions as they store trials.
    store: TrialBanks<M>,
    counts: [[u32; 2]; TRANSITIONS],
    counters: MemoryCounters,
    steps: u64,
    last_fault_step: Option<u64>,
    epoch: u32,
    /// The states of the current epoch as last seen (their peaks map trials at a relabelling).
    known: Bounded<StableState, MAX_STATES>,
    known_generation: u32,
    last_relabel: RelabelReport,
}

/// The store slot of a transition: start label x 2 + direction.
fn slot(from: u8, direction: Direction) -> usize {
    from as usize * 2 + direction as usize
}

/// A state whose bytes are all 0 (placeholder of [`TransitionMemory::known`]).
const KNOWN_ZERO: StableState =
    StableState { label: 0, peak_rad: 0.0, lower_rad: 0.0, upper_rad: 0.0, weight: 0.0 };

/// For each transition slot of the `old` states (sorted by peak, as [`StableStates`] keeps
/// them), its slot among the `new` states + 1, or 0 when it has none. An old state is a new
/// one when each one's peak lies in the other's region (mutual: a wide new region swallowing
/// two old peaks is neither; measured on seeds 1-5 it keeps fewer trials than containment of
/// the old peak alone, and more of them agree with the offline segmentation, BENCHMARKS.md
/// "Issue 14"); a transition maps when its start and its target are two new states that are
/// neighbours on the same side.
fn relabel_map(old: &[StableState], new: &StableStates) -> [u8; TRANSITIONS] {
    let mut out = [0u8; TRANSITIONS];
    let n = old.len();
    if n < 2 || new.len() < 2 {
        return out;
    }
    // The same state: each peak inside the other's region.
    let find = |o: &StableState| -> Option<usize> {
        new.states().iter().position(|s| s.contains(o.peak_rad) && o.contains(s.peak_rad))
    };
    for (i, s) in old.iter().enumerate() {
        for direction in [Direction::Next, Direction::Prev] {
            let t = match direction {
                Direction::Next => (i + 1) % n,
                Direction::Prev => (i + n - 1) % n,
            };
            let (Some(j), Some(target)) = (find(s), old.get(t).and_then(find)) else {
                continue;
            };
            let neighbour = match direction {
                Direction::Next => new.next(j),
                Direction::Prev => new.prev(j),
            };
            if j == target || neighbour != target {
                continue;
            }
            if let (Some(o), Some(label)) =
                (out.get_mut(slot(s.label, direction)), new.get(j).map(|x| x.label))
            {
                *o = slot(label, direction) as u8 + 1;
            }
        }
    }
    out
}

impl<const M: usize> TransitionMemory<M> {
    /// An empty memory segmenting with `config`'s dwell and tolerances.
    pub fn new(config: &LearningConfig) -> Self {
        let mut m = Self::PARKED;
        m.reset(config);
        m
    }

    /// An empty memory as a constant (what a `static` controller starts from, no stack);
    /// [`reset`](Self::reset) sets its segmentation parameters.
    pub(crate) const PARKED: Self = Self {
        segmenter: Segmenter::PARKED,
        ring: [RingSlot { step: 0, valid: false, snapshot: Trial::EMPTY.snapshot }; SNAPSHOT_RING],
        in_flight: [InFlight { trial: Trial::EMPTY, resolved: false, active: false };
            TRIALS_IN_FLIGHT],
        store: TrialBanks::EMPTY,
        counts: [[0; 2]; TRANSITIONS],
        counters: MemoryCounters::ZERO,
        steps: 0,
        last_fault_step: None,
        epoch: 0,
        known: Bounded::new(KNOWN_ZERO),
        known_generation: 0,
        last_relabel: RelabelReport::ZERO,
    };

    /// Forgets every trial and counter in place and segments with `config` from now on.
    /// Only the bookkeeping is cleared (lengths, flags, counters; about 100 words): the
    /// 80 KB of stored snapshots are never read before they are written again, and
    /// clearing them would cost ~70,000 instructions.
    pub fn reset(&mut self, config: &LearningConfig) {
        self.segmenter = Segmenter::new(config);
        for r in self.ring.iter_mut() {
            r.step = 0;
            r.valid = false;
        }
        for f in self.in_flight.iter_mut() {
            f.resolved = false;
            f.active = false;
        }
        for b in 0..TRIAL_BANKS {
            self.store.empty(b);
        }
        self.store.owner = [0; TRIAL_BANKS];
        self.store.used = [0; TRIAL_BANKS];
        self.counts = [[0; 2]; TRANSITIONS];
        self.counters = MemoryCounters::ZERO;
        self.steps = 0;
        self.last_fault_step = None;
        self.epoch = 0;
        self.known.clear();
        self.known_generation = 0;
        self.last_relabel = RelabelReport::ZERO;
    }

    /// A good tick, called **before** the generator steps for it: theta of the tick, the
    /// current states, and the generator whose next step makes this tick's commands.
    pub fn observe(
        &mut self,
        tick: u64,
        theta: f32,
        states: &StableStates,
        generator: &RandomWalkDrift<M>,
    ) {
        let step = self.steps;
        if step.is_multiple_of(SNAPSHOT_STRIDE) {
            let i = ((step / SNAPSHOT_STRIDE) % SNAPSHOT_RING as u64) as usize;
            if let Some(s) = self.ring.get_mut(i) {
                *s = RingSlot { step, valid: true, snapshot: generator.snapshot() };
            }
        }
        self.check_epoch(tick, states);
        let events = self.segmenter.step(tick, Some(theta), states);
        for e in events.into_iter().flatten() {
            self.apply(e, step);
        }
        self.commit(step);
        self.steps = step + 1;
    }

    /// A fault tick (the generator does not step): drops what is in flight.
    pub fn fault(&mut self, tick: u64, states: &StableStates) {
        self.check_epoch(tick, states);
        let events = self.segmenter.step(tick, None, states);
        for e in events.into_iter().flatten() {
            self.apply(e, self.steps);
        }
        for f in self.in_flight.iter_mut().filter(|f| f.active) {
            f.active = false;
            self.counters.dropped_fault = self.counters.dropped_fault.saturating_add(1);
        }
        self.last_fault_step = Some(self.steps);
    }

    /// Keeps the known states current; at a relabelling re-assigns every stored trial (and
    /// every resolved trial in flight) to its transition's new slot, or loses it. O(states^2
    /// + stored trials): at most 12 x 6 map lookups and 128 label rewrites, in one tick.
    fn check_epoch(&mut self, tick: u64, states: &StableStates) {
        if states.epoch() == self.epoch {
            if states.generation() != self.known_generation {
                self.remember(states);
            }
            return;
        }
        self.epoch = states.epoch();
        let map = relabel_map(&self.known, states);
        let new_slot = |s: usize| map.get(s).copied().unwrap_or(0).checked_sub(1);
        let (mut kept, mut lost) = (0u32, 0u32);
        let mut taken = [false; TRANSITIONS];
        for b in 0..TRIAL_BANKS {
            let Some(s) = self.store.owner.get(b).and_then(|o| o.checked_sub(1)) else { continue };
            let target =
                new_slot(s as usize).filter(|&t| !taken.get(t as usize).copied().unwrap_or(true));
            let (Some(t), Some(banks)) = (target, self.store.banks.get_mut(b)) else {
                lost = lost.saturating_add(self.store.empty(b));
                if let Some(o) = self.store.owner.get_mut(b) {
                    *o = 0;
                }
                continue;
            };
            if let Some(x) = taken.get_mut(t as usize) {
                *x = true;
            }
            let (from, to) = slot_labels(t as usize, states);
            for k in banks.iter_mut() {
                let trials = k.trials_mut();
                kept = kept.saturating_add(trials.len() as u32);
                for trial in trials {
                    trial.departure.from = from;
                    trial.departure.to = to;
                }
            }
            if let Some(o) = self.store.owner.get_mut(b) {
                *o = t + 1;
            }
        }
        let mut counts = [[0u32; 2]; TRANSITIONS];
        for (s, c) in self.counts.iter().enumerate() {
            if let Some(t) = new_slot(s)
                && let Some(d) = counts.get_mut(t as usize)
            {
                *d = *c;
            }
        }
        self.counts = counts;
        for f in self.in_flight.iter_mut().filter(|f| f.active && f.resolved) {
            let d = &mut f.trial.departure;
            match new_slot(slot(d.from, d.direction)) {
                Some(t) => {
                    (d.from, d.to) = slot_labels(t as usize, states);
                    kept = kept.saturating_add(1);
                }
                None => {
                    f.active = false;
                    self.counters.dropped_relabel = self.counters.dropped_relabel.saturating_add(1);
                    lost = lost.saturating_add(1);
                }
            }
        }
        self.counters.kept_on_relabel = self.counters.kept_on_relabel.saturating_add(kept);
        self.counters.lost_on_relabel = self.counters.lost_on_relabel.saturating_add(lost);
        self.last_relabel = RelabelReport {
            count: self.last_relabel.count.saturating_add(1),
            tick,
            epoch: self.epoch,
            states_before: self.known.len() as u8,
            states_after: states.len() as u8,
            kept,
            lost,
        };
        self.remember(states);
    }

    fn remember(&mut self, states: &StableStates) {
        self.known_generation = states.generation();
        self.known.clear();
        // At most MAX_STATES states, the capacity.
        let _ = self.known.extend_from_slice(states.states());
    }

    fn apply(&mut self, e: SegmentEvent, step: u64) {
        let c = &mut self.counters;
        match e {
            SegmentEvent::Departed(d) => {
                let Some(start) = step.checked_sub(TRIAL_BEFORE as u64) else {
                    c.dropped_too_early = c.dropped_too_early.saturating_add(1);
                    return;
                };
                if self.last_fault_step.is_some_and(|f| f > start) {
                    c.dropped_fault = c.dropped_fault.saturating_add(1);
                    return;
                }
                let base = start - start % SNAPSHOT_STRIDE;
                let i = ((base / SNAPSHOT_STRIDE) % SNAPSHOT_RING as u64) as usize;
                let Some(ring) = self.ring.get(i).filter(|r| r.valid && r.step == base) else {
                    // Unreachable: the ring reaches Tm + a stride back. Counted as too early.
                    c.dropped_too_early = c.dropped_too_early.saturating_add(1);
                    return;
                };
                let slot = match self.in_flight.iter().position(|f| !f.active) {
                    Some(s) => s,
                    None => {
                        // Drop the oldest.
                        c.dropped_in_flight_full = c.dropped_in_flight_full.saturating_add(1);
                        let mut oldest = 0;
                        for (j, f) in self.in_flight.iter().enumerate() {
                            if let Some(o) = self.in_flight.get(oldest)
                                && f.trial.window_start_step < o.trial.window_start_step
                            {
                                oldest = j;
                            }
                        }
                        oldest
                    }
                };
                // Field by field: the snapshot is copied once, straight into the slot.
                if let Some(f) = self.in_flight.get_mut(slot) {
                    f.trial.snapshot = ring.snapshot;
                    f.trial.replay_offset = (start - base) as u8;
                    f.trial.window_start_step = start;
                    f.trial.departure = d;
                    f.trial.outcome = Outcome::Failure;
                    f.trial.resolved_after_ticks = 0;
                    f.resolved = false;
                    f.active = true;
                }
            }
            SegmentEvent::Resolved(d, outcome) => {
                if let Some(f) = self
                    .in_flight
                    .iter_mut()
                    .find(|f| f.active && !f.resolved && f.trial.departure == d)
                {
                    f.resolved = true;
                    f.trial.outcome = outcome;
                    let after =
                        step.saturating_sub(f.trial.window_start_step + TRIAL_BEFORE as u64);
                    f.trial.resolved_after_ticks = u16::try_from(after).unwrap_or(u16::MAX);
                }
            }
            SegmentEvent::Dropped(d, reason) => {
                let counter = match reason {
                    DropReason::Fault => &mut c.dropped_fault,
                    DropReason::RegionMoved => &mut c.dropped_region_moved,
                    DropReason::Relabel => &mut c.dropped_relabel,
                    DropReason::Skipped => &mut c.dropped_skipped,
                    DropReason::TooEarly => &mut c.dropped_too_early,
                    DropReason::InFlightFull => &mut c.dropped_in_flight_full,
                };
                if let Some(f) =
                    self.in_flight.iter_mut().find(|f| f.active && f.trial.departure == d)
                {
                    f.active = false;
                    *counter = counter.saturating_add(1);
                }
            }
        }
    }

    /// Stores resolved trials whose window is complete (this tick's step is its last column).
    fn commit(&mut self, step: u64) {
        for f in self.in_flight.iter_mut() {
            if !(f.active && f.resolved) {
                continue;
            }
            if step < f.trial.window_start_step + (TRIAL_LEN as u64 - 1) {
                continue;
            }
            f.active = false;
            // By reference: one copy of the 632-byte trial, into its bank.
            let t = &f.trial;
            let s = slot(t.departure.from, t.departure.direction);
            let o = t.outcome as usize;
            if let Some(n) = self.counts.get_mut(s).and_then(|c| c.get_mut(o)) {
                *n = n.saturating_add(1);
            }
            let (evicted, overwrote) = self.store.store(s, t, step);
            let c = &mut self.counters;
            c.evicted = c.evicted.saturating_add(evicted);
            c.overwritten = c.overwritten.saturating_add(u32::from(overwrote));
        }
    }

    /// Trials stored for the transition leaving state `from` (label) by `direction`, of one
    /// outcome, in storage order (a ring: not necessarily oldest first).
    pub fn trials(&self, from: u8, direction: Direction, outcome: Outcome) -> &[Trial<M>] {
        self.store.trials(slot(from, direction), outcome)
    }

    /// Lifetime (success, failure) counts of the transition leaving `from` by `direction`
    /// (carried over relabellings with its trials; reset when the transition vanishes).
    pub fn counts(&self, from: u8, direction: Direction) -> (u32, u32) {
        self.counts
            .get(slot(from, direction))
            .map_or((0, 0), |c| (c.first().copied().unwrap_or(0), c.get(1).copied().unwrap_or(0)))
    }

    /// Drops and overwrites so far.
    pub fn counters(&self) -> &MemoryCounters {
        &self.counters
    }

    /// What the last relabelling kept and lost ([`RelabelReport::count`] = 0 before the
    /// first). A host that polls it every tick sees every relabelling.
    pub fn last_relabel(&self) -> &RelabelReport {
        &self.last_relabel
    }

    /// The segmentation state (the unresolved trial, the current state).
    pub fn segmenter(&self) -> &Segmenter {
        &self.segmenter
    }

    /// Generator steps observed.
    pub fn steps(&self) -> u64 {
        self.steps
    }
}

/// The (from, to) labels of a transition slot among `states`.
fn slot_labels(s: usize, states: &StableStates) -> (u8, u8) {
    let from = (s / 2) as u8;
    let direction = if s.is_multiple_of(2) { Direction::Next } else { Direction::Prev };
    let to = states
        .index_of(from)
        .map(|i| match direction {
            Direction::Next => states.next(i),
            Direction::Prev => states.prev(i),
        })
        .and_then(|j| states.get(j))
        .map_or(from, |t| t.label);
    (from, to)
}

const _: () = assert!(MAX_STATES * 2 == TRANSITIONS);

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::states::{Region, label_char};
    use crate::test_support::deg;

    fn states(regions: &[(f32, f32, f32)]) -> StableStates {
        let mut s = StableStates::new(&LearningConfig::default());
        let r: Vec<Region> = regions
            .iter()
            .map(|&(p, l, u)| Region {
                peak_rad: deg(p),
                lower_rad: deg(l),
                upper_rad: deg(u),
                weight: 0.25,
            })
            .collect();
        s.set_regions(&r).unwrap();
        s
    }

    /// Four states like the paper's Fig. 5: A near 0 (wrapping), B, C, D.
    fn four() -> StableStates {
        states(&[
            (0.0, 350.0, 10.0),
            (80.0, 70.0, 90.0),
            (180.0, 165.0, 195.0),
            (280.0, 270.0, 290.0),
        ])
    }

    fn name(d: &Departure) -> std::string::String {
        format!("{}to{}", label_char(d.from), label_char(d.to))
    }

    /// Runs a path (degrees; NaN = fault) through a segmenter with the paper's literal
    /// departure rule (no margin), returning the outcomes.
    fn run(path: &[f32], dwell: u32, st: &StableStates) -> Vec<std::string::String> {
        run_with_margin(path, dwell, 0.0, st)
    }

    /// [`run`] with a departure margin (degrees); departures are listed as "AtoB @tick".
    fn run_with_margin(
        path: &[f32],
        dwell: u32,
        margin_deg: f32,
        st: &StableStates,
    ) -> Vec<std::string::String> {
        let cfg = LearningConfig {
            entry_dwell_ticks: dwell,
            departure_margin_rad: deg(margin_deg),
            ..LearningConfig::default()
        };
        let mut seg = Segmenter::new(&cfg);
        let mut out = Vec::new();
        for (t, &p) in path.iter().enumerate() {
            let theta = if p.is_nan() { None } else { Some(crate::sense::wrap_angle(deg(p))) };
            for e in seg.step(t as u64, theta, st).into_iter().flatten() {
                match e {
                    SegmentEvent::Departed(d) if margin_deg > 0.0 => {
                        out.push(format!("{} @{}", name(&d), d.tick))
                    }
                    SegmentEvent::Departed(_) => {}
                    SegmentEvent::Resolved(d, Outcome::Success) => out.push(name(&d) + " ok"),
                    SegmentEvent::Resolved(d, Outcome::Failure) => out.push(name(&d) + " fail"),
                    SegmentEvent::Dropped(d, r) => out.push(format!("{} {r:?}", name(&d))),
                }
            }
        }
        out
    }

    /// A path that holds each angle for `hold` ticks.
    fn path(points: &[f32], hold: usize) -> Vec<f32> {
        points.iter().flat_map(|&p| std::iter::repeat_n(p, hold)).collect()
    }

    #[test]
    fn success_failure_and_wrap_around() {
        let st = four();
        // A -> B, back to A (failure of BtoC first: leaves B upwards, returns)...
        let p = path(
            &[0.0, 40.0, 80.0, 120.0, 85.0, 180.0, 230.0, 280.0, 320.0, 5.0, 300.0, 280.0],
            10,
        );
        assert_eq!(
            run(&p, 5, &st),
            ["AtoB ok", "BtoC fail", "BtoC ok", "CtoD ok", "DtoA ok", "AtoD ok"]
        );
        // Going down from A wraps to D; from D up wraps to A.
        let p = path(&[2.0, 340.0, 3.0], 10);
        assert_eq!(run(&p, 5, &st), ["AtoD fail"]);
    }

    #[test]
    fn fault_in_the_middle_of_a_trial_drops_it() {
        let st = four();
        let mut p = path(&[0.0, 40.0], 10);
        p.push(f32::NAN);
        p.extend(path(&[80.0, 120.0, 180.0], 10));
        assert_eq!(run(&p, 5, &st), ["AtoB Fault", "BtoC ok"]);
    }

    #[test]
    fn chatter_at_a_boundary_is_one_trial() {
        let st = four();
        let mut p = path(&[0.0], 10);
        // In and out of A's upper bound (10 degrees) every tick, then settle back in A.
        for _ in 0..20 {
            p.extend([11.0, 9.0]);
        }
        p.extend(path(&[5.0], 10));
        assert_eq!(run(&p, 5, &st), ["AtoB fail"]);
        // The paper's literal rule (dwell 1) counts every bounce.
        assert_eq!(run(&p, 1, &st).len(), 20);
        // Chatter, then on to B: one success.
        let mut q = path(&[0.0], 10);
        for _ in 0..20 {
            q.extend([11.0, 9.0]);
        }
        q.extend(path(&[40.0, 80.0], 10));
        assert_eq!(run(&q, 5, &st), ["AtoB ok"]);
    }

    #[test]
    fn wobbles_inside_the_departure_margin_are_not_trials() {
        let st = four();
        // A's upper bound is 10 degrees; with a 10-degree margin, excursions to 19 degrees
        // and back are wobbles, at any dwell.
        let mut p = path(&[0.0], 10);
        for _ in 0..20 {
            p.extend([12.0, 19.0, 15.0, 9.0]);
        }
        p.extend(path(&[5.0], 10));
        for dwell in [1, 5] {
            assert!(run_with_margin(&p, dwell, 10.0, &st).is_empty());
        }
        // Without the margin every excursion is a failed trial (dwell 1).
        assert_eq!(run(&p, 1, &st).len(), 20);
        // Going past the margin is a departure, at the first tick beyond it (tick 12: theta
        // 21 degrees), then a failure when theta comes back...
        let mut q = path(&[0.0], 10);
        q.extend([15.0, 19.0, 21.0, 25.0]);
        q.extend(path(&[5.0], 10));
        assert_eq!(run_with_margin(&q, 5, 10.0, &st), ["AtoB @12", "AtoB fail"]);
        // ... or a success when it goes on to B; downwards from A (lower bound 350) the
        // departure is to D.
        let mut r = path(&[0.0], 10);
        r.extend(path(&[30.0, 80.0, 80.0, 345.0, 5.0, 338.0, 280.0], 10));
        assert_eq!(
            run_with_margin(&r, 5, 10.0, &st),
            ["AtoB @10", "AtoB ok", "BtoA @40", "BtoA ok", "AtoD @60", "AtoD ok"]
        );
    }

    #[test]
    fn region_moves_and_relabels_drop_the_pending_trial() {
        let cfg = LearningConfig::default();
        let mut st = four();
        let mut seg = Segmenter::new(&cfg);
        let mut t = 0u64;
        let mut step = |seg: &mut Segmenter, st: &StableStates, deg_: f32| {
            t += 1;
            seg.step(t, Some(deg(deg_)), st)
        };
        for _ in 0..10 {
            step(&mut seg, &st, 0.0);
        }
        assert!(matches!(step(&mut seg, &st, 40.0)[0], Some(SegmentEvent::Departed(_))));
        // A small refinement keeps it.
        st.set_regions(&[
            Region { peak_rad: deg(0.5), lower_rad: deg(350.5), upper_rad: deg(10.5), weight: 0.2 },
            Region { peak_rad: deg(80.0), lower_rad: deg(70.0), upper_rad: deg(90.0), weight: 0.2 },
            Region {
                peak_rad: deg(180.0),
                lower_rad: deg(165.0),
                upper_rad: deg(195.0),
                weight: 0.2,
            },
            Region {
                peak_rad: deg(280.0),
                lower_rad: deg(270.0),
                upper_rad: deg(290.0),
                weight: 0.2,
            },
        ])
        .unwrap();
        assert_eq!(step(&mut seg, &st, 40.0), [None, None]);
        // A bigger move of A drops it.
        st.set_regions(&[
            Region { peak_rad: deg(2.0), lower_rad: deg(350.5), upper_rad: deg(20.0), weight: 0.2 },
            Region { peak_rad: deg(80.0), lower_rad: deg(70.0), upper_rad: deg(90.0), weight: 0.2 },
            Region {
                peak_rad: deg(180.0),
                lower_rad: deg(165.0),
                upper_rad: deg(195.0),
                weight: 0.2,
            },
            Region {
                peak_rad: deg(280.0),
                lower_rad: deg(270.0),
                upper_rad: deg(290.0),
                weight: 0.2,
            },
        ])
        .unwrap();
        assert!(matches!(
            step(&mut seg, &st, 40.0)[0],
            Some(SegmentEvent::Dropped(_, DropReason::RegionMoved))
        ));
    }

    proptest::proptest! {
        /// Every departure is resolved or dropped exactly once, and outcomes only name
        /// neighbours, on random walks around the circle.
        #[test]
        fn every_trial_ends_once(seed in 0u64..1000, dwell in 1u32..6) {
            let st = four();
            let cfg = LearningConfig { entry_dwell_ticks: dwell, ..LearningConfig::default() };
            let mut seg = Segmenter::new(&cfg);
            let mut rng = crate::rng::rng_from_seed(seed);
            let mut theta = 0.0f32;
            let mut open: Option<Departure> = None;
            for t in 0..3000u64 {
                theta = crate::sense::wrap_angle(theta + 0.08 * crate::rng::standard_normal(&mut rng));
                let fault = crate::rng::open_unit_f32(&mut rng) < 0.002;
                for e in seg.step(t, if fault { None } else { Some(theta) }, &st).into_iter().flatten() {
                    match e {
                        SegmentEvent::Departed(d) => {
                            proptest::prop_assert!(open.is_none());
                            let i = st.index_of(d.from).unwrap();
                            let j = st.index_of(d.to).unwrap();
                            proptest::prop_assert!(j == st.next(i) || j == st.prev(i));
                            open = Some(d);
                        }
                        SegmentEvent::Resolved(d, _) | SegmentEvent::Dropped(d, _) => {
                            proptest::prop_assert_eq!(open.take(), Some(d));
                        }
                    }
                }
            }
        }
    }

    /// Feeds a theta path (degrees) to a memory and its generator from tick `t0`; returns the
    /// next tick.
    fn feed(
        mem: &mut TransitionMemory<4>,
        generator: &mut RandomWalkDrift<4>,
        st: &StableStates,
        path: &[f32],
        t0: u64,
    ) -> u64 {
        let mut t = t0;
        for &p in path {
            mem.observe(t, crate::sense::wrap_angle(deg(p)), st, generator);
            generator.step();
            t += 1;
        }
        t
    }

    fn columns(trial: &Trial<4>) -> Vec<[u32; 4]> {
        let mut r = trial.replay(DriftParams::PAPER).unwrap();
        let mut out = Vec::new();
        while let Some(c) = r.next_column() {
            out.push(c.map(f32::to_bits));
        }
        out
    }

    #[test]
    fn relabelling_keeps_the_trials_of_transitions_that_persist() {
        let cfg = LearningConfig::default();
        let mut st = four();
        let mut mem = TransitionMemory::<4>::new(&cfg);
        let mut generator = RandomWalkDrift::<4>::new(DriftParams::PAPER, 7).unwrap();
        // AtoB, BtoA, AtoD (down across 0), DtoC: one success each, windows complete.
        let p = path(&[0.0, 40.0, 80.0, 40.0, 0.0, 320.0, 280.0, 230.0, 180.0], 120);
        let t = feed(&mut mem, &mut generator, &st, &p, 0);
        let before =
            |m: &TransitionMemory<4>, from, d| m.trials(from, d, Outcome::Success).to_vec();
        let (ab, ba, ad, dc) = (
            before(&mem, 0, Direction::Next),
            before(&mem, 1, Direction::Prev),
            before(&mem, 0, Direction::Prev),
            before(&mem, 3, Direction::Prev),
        );
        assert_eq!([ab.len(), ba.len(), ad.len(), dc.len()], [1, 1, 1, 1]);
        // The first labelling counts as one (from no states).
        assert_eq!((mem.last_relabel().count, mem.last_relabel().states_before), (1, 0));
        // A fifth state appears at 230 deg: labels restart in theta order (A 2, B 80, C 180,
        // D 230, E 280). A, B, C keep their labels, the old D becomes E; DtoC has no
        // counterpart (C and E are no longer neighbours).
        let r = |p: f32, l: f32, u: f32| Region {
            peak_rad: deg(p),
            lower_rad: deg(l),
            upper_rad: deg(u),
            weight: 0.2,
        };
        st.set_regions(&[
            r(2.0, 352.0, 12.0),
            r(80.0, 70.0, 90.0),
            r(180.0, 165.0, 195.0),
            r(230.0, 220.0, 240.0),
            r(280.0, 270.0, 290.0),
        ])
        .unwrap();
        feed(&mut mem, &mut generator, &st, &[180.0], t);
        let rep = *mem.last_relabel();
        assert_eq!((rep.count, rep.states_before, rep.states_after), (2, 4, 5));
        assert_eq!((rep.kept, rep.lost), (3, 1));
        assert_eq!(mem.counters().kept_on_relabel, 3);
        assert_eq!(mem.counters().lost_on_relabel, 1);
        let s = |from, d| mem.trials(from, d, Outcome::Success);
        assert_eq!(columns(&s(0, Direction::Next)[0]), columns(&ab[0]));
        assert_eq!(columns(&s(1, Direction::Prev)[0]), columns(&ba[0]));
        // AtoD is now AtoE: the same trial, relabelled.
        let ae = s(0, Direction::Prev);
        assert_eq!(columns(&ae[0]), columns(&ad[0]));
        assert_eq!((ae[0].departure.from, ae[0].departure.to), (0, 4));
        assert!(s(3, Direction::Prev).is_empty() && s(4, Direction::Prev).is_empty());
        assert_eq!(mem.counts(0, Direction::Prev), (1, 0));
        assert_eq!(mem.counts(4, Direction::Prev), (0, 0));
    }

    #[test]
    fn a_transition_beyond_the_banks_takes_the_least_recently_used() {
        let cfg = LearningConfig::default();
        let six: Vec<(f32, f32, f32)> = (0..6)
            .map(|i| (i as f32 * 60.0 + 30.0, i as f32 * 60.0 + 20.0, i as f32 * 60.0 + 40.0))
            .collect();
        let st = states(&six);
        let mut mem = TransitionMemory::<4>::new(&cfg);
        let mut generator = RandomWalkDrift::<4>::new(DriftParams::PAPER, 3).unwrap();
        // Up around the circle (6 Next transitions), then down (6 Prev): 12 transitions.
        let mut pts: Vec<f32> = (0..=6).map(|i| i as f32 * 60.0 + 30.0).collect();
        pts.extend((0..6).rev().map(|i| i as f32 * 60.0 + 30.0));
        feed(&mut mem, &mut generator, &st, &path(&pts, 120), 0);
        let stored: Vec<usize> = (0..6u8)
            .flat_map(|f| [(f, Direction::Next), (f, Direction::Prev)])
            .map(|(f, d)| mem.trials(f, d, Outcome::Success).len())
            .collect();
        assert_eq!(stored.iter().sum::<usize>(), TRIAL_BANKS);
        assert_eq!(mem.counters().evicted as usize, 12 - TRIAL_BANKS);
        // The first four (AtoB .. DtoE) were stored into least recently.
        for f in 0..4u8 {
            assert!(mem.trials(f, Direction::Next, Outcome::Success).is_empty(), "{f}");
        }
        assert_eq!(mem.counts(0, Direction::Next), (1, 0), "counts survive the eviction");
    }

    #[test]
    fn memory_size_at_146_muscles() {
        let size = core::mem::size_of::<TransitionMemory<{ crate::config::MUSCLES }>>();
        let trial = core::mem::size_of::<Trial<{ crate::config::MUSCLES }>>();
        std::println!("TransitionMemory<146>: {size} bytes, Trial<146>: {trial} bytes");
        // 32 + 32 trials in each of 8 banks: 512 x 200 bytes, plus the ring and the trials in
        // flight.
        assert!(trial <= 200, "{trial}");
        assert!(size < 110_000, "{size}");
    }
}
