//! Every fixed size and timing constant of the controller, with the reason for its value.
//!
//! Buffers are sized by these constants or by the const generic `M` (number of muscles), so the
//! controller's memory is known at compile time and nothing grows at run time.

/// Number of muscles of the paper's infant model (198 minus the neck and trunk muscles that
/// were removed to hold the head still, section 3.1). The controller is generic over `M`;
/// this is the value the host simulation, the firmware API and the benchmarks use.
pub const MUSCLES: usize = 146;

/// Control period Delta t in milliseconds (paper, section 3.2): one [`crate::Controller::tick`]
/// per 20 ms of the plant's time.
pub const TICK_MS: u32 = 20;

/// Control period Delta t in seconds.
pub const TICK_S: f32 = 0.02;

/// Control period Delta t in microseconds (the spacing of [`crate::SensorFrame::time_us`]).
pub const TICK_US: u64 = TICK_MS as u64 * 1000;

/// Ticks per second of plant time (1 / Delta t).
pub const TICKS_PER_SECOND: u32 = 1000 / TICK_MS;

// ---- Learning while exploring (density, stable states, transition memory) ----

/// Bins of the theta histogram over [0, 2 pi): the paper's 3600 (0.1 degree each, section
/// 2 / Fig. 5). The host's batch reference (`rollover analyze`) fits on these bins; the
/// controller's streaming density keeps the coarse [`EM_BINS`] only (the 3600 `u32` counts
/// would cost 14,400 B of its RAM).
pub const HIST_BINS: usize = 3600;

/// Bins of the coarse histogram the EM refits run on: 360 (1 degree each), the 3600-bin
/// histogram summed in groups of [`EM_BIN_GROUP`]. A refit pass costs one mixture evaluation
/// per occupied coarse bin, ten times fewer than on the paper's bins; the binning error is
/// small next to the narrowest component (sigma >= 3 degrees = 3 coarse bins: the bin-centre
/// rule shifts no mean, and Sheppard's correction h^2 / 12 removes the variance it adds, see
/// `density`). 1.4 KB of `u32` counts plus a 48-byte occupancy bitmap.
pub const EM_BINS: usize = 360;

/// Paper bins per coarse EM bin (3600 / 360).
pub const EM_BIN_GROUP: usize = HIST_BINS / EM_BINS;

const _: () = assert!(EM_BINS * EM_BIN_GROUP == HIST_BINS);

/// K_max: the most mixture components the model-order search tries. The paper finds four
/// stable states (Fig. 5); six leaves room for two shoulder components without letting the
/// search (whose cost grows with K^2) run long.
pub const MAX_COMPONENTS: usize = 6;

/// Most stable states kept. A 1-D Gaussian mixture of K components has at most K modes
/// (Carreira-Perpinan & Williams 2003), so K_max states suffice; a wrapped mixture that shows
/// more keeps the highest peaks and counts the rest as dropped.
pub const MAX_STATES: usize = MAX_COMPONENTS;

/// Transitions the memory distinguishes: from each state to its next (increasing theta) and
/// to its previous neighbour.
pub const TRANSITIONS: usize = 2 * MAX_STATES;

/// Tm: ticks of the trial window before the departure t_d (paper, Fig. 10: 50 ticks, 1 s).
pub const TRIAL_BEFORE: usize = 50;

/// Tp: ticks of the trial window after the departure (paper, Fig. 10: 50 ticks, 1 s).
pub const TRIAL_AFTER: usize = 50;

/// T = Tm + Tp + 1: columns of a trial's data matrix H (101).
pub const TRIAL_LEN: usize = TRIAL_BEFORE + TRIAL_AFTER + 1;

/// Stored trials per transition and outcome (success, failure): 32. The paper's Table 1 has
/// at most 17 trials of a kind in 3000 s, the body here up to 50 successes and 120 failures
/// of a transition (BENCHMARKS.md, "Issue 13"), and a Fisher map in 146 dimensions is mostly
/// noise on 8 + 8. A trial is a generator snapshot of about M bytes (the commands are
/// levels, [`crate::command::COMMAND_LEVELS`]), so a bank of 64 is 13 KB at M = 146. When
/// full, the oldest trial of that kind is overwritten (newer trials were segmented with a
/// more refined density) and the overwrite is counted.
pub const TRIALS_PER_OUTCOME: usize = 32;

/// Transitions that hold stored trials at once (banks of [`TRIALS_PER_OUTCOME`] successes and
/// as many failures, given to a transition when its first trial is stored). 8 is every
/// transition of the paper's four states (Table 1); [`TRANSITIONS`] = 12 would reserve room
/// for six states, at 13 KB per bank at M = 146, that the body shows only for a while (on
/// seeds 1-5 x 3000 s, 1 trial was evicted in all, on seed 4 while it had 5 states;
/// BENCHMARKS.md "Issue 14"). When a ninth transition stores a trial, the bank stored into
/// least recently is given to it and its trials are counted as evicted.
pub const TRIAL_BANKS: usize = 8;

/// Ticks between the generator snapshots of the memory's ring. A trial is stored as the last
/// ring snapshot at or before its window start plus a replay offset (< this), so the ring costs
/// [`SNAPSHOT_RING`] snapshots instead of one per tick; 10 trades 6 KB of ring against at most
/// 9 discarded steps when a trial is regenerated.
pub const SNAPSHOT_STRIDE: u64 = 10;

/// Snapshots in the ring: enough to reach Tm + one stride back from the current tick.
pub const SNAPSHOT_RING: usize = TRIAL_BEFORE / SNAPSHOT_STRIDE as usize + 2;

/// Trials in flight (departed, window or outcome not complete yet). Only one can be
/// unresolved at a time (theta is between states); the others wait for their Tp ticks after
/// a quick failure. Re-entries must dwell a few ticks to count, so fewer than
/// Tp / (dwell + 1) + 1 = 9 overlap at the default dwell of 5 ticks; beyond that the oldest is
/// dropped and counted.
pub const TRIALS_IN_FLIGHT: usize = 10;

/// Ticks per batch of the batch-means estimate of the correlation time of theta (the
/// effective sample size of MDL): 1500 ticks = 30 s, an order of magnitude above the dwell
/// time of a state in a rolling body (a few seconds).
pub const TAU_BATCH_TICKS: u32 = 1500;

const _: () = assert!(MAX_STATES >= 1 && MAX_STATES <= 26, "states are labelled A..Z");
const _: () =
    assert!(SNAPSHOT_RING as u64 * SNAPSHOT_STRIDE > TRIAL_BEFORE as u64 + SNAPSHOT_STRIDE);
const _: () = assert!(SNAPSHOT_STRIDE >= 1 && SNAPSHOT_STRIDE <= 255);
const _: () = assert!(TRIAL_BANKS >= 1 && TRIAL_BANKS <= TRANSITIONS && TRANSITIONS < 255);

// ---- Motor primitives (Fisher weight maps, primitives, executor, consolidation) ----

/// Most trials of one class (success or failure) a Fisher weight map takes. At least
/// [`TRIALS_PER_OUTCOME`] (all a transition stores) and at least 16, so that host tools and
/// the consolidation benchmark can run the paper's 16-17 trials of a kind (Table 1). Each
/// trial costs its lock-step generator (16 + M + 20 bytes) and a row of x = H' w (4 T
/// bytes) in the [`crate::fisher::FisherWorkspace`].
pub const FISHER_TRIALS_PER_CLASS: usize =
    if TRIALS_PER_OUTCOME > 16 { TRIALS_PER_OUTCOME } else { 16 };

/// Most trials a Fisher weight map takes in all (both classes).
pub const FISHER_MAX_TRIALS: usize = 2 * FISHER_TRIALS_PER_CLASS;

/// Words of a [`crate::primitive::MuscleMask`] bitset: 32 muscles each, enough for
/// [`MUSCLES`] (5 words = 160 muscles at M = 146).
pub const MASK_WORDS: usize = MUSCLES.div_ceil(32);

/// Most muscles a [`crate::primitive::MuscleMask`] holds.
pub const MASK_CAPACITY: usize = 32 * MASK_WORDS;

/// Primitives in a library: one per transition.
pub const MAX_PRIMITIVES: usize = TRANSITIONS;

/// Most steps of an executor chain. The paper chains two (CtoB, BtoC: Fig. 15) and six (all
/// primitives, Fig. 16); 8 leaves room for a round trip over four states. Each step holds a
/// copy of its primitive (about M + 80 bytes).
pub const MAX_CHAIN_STEPS: usize = 8;

const _: () = assert!(FISHER_TRIALS_PER_CLASS >= TRIALS_PER_OUTCOME);
const _: () = assert!(FISHER_MAX_TRIALS <= 255, "trial indices are u8");
const _: () = assert!(MAX_PRIMITIVES <= 255);
