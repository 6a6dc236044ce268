//! `FisherWeightMap`: the muscles that discriminate successful from failed trials of one
//! transition (paper, section 3.4.1, eq. 6-12, after Shinohara & Otsu 2004), the 2-class
//! discriminant on x = H' w, and the representative successful trial, computed as a
//! resumable state machine that does a bounded slice of work per call.
//!
//! ## The problem
//! Each trial is a data matrix H (M x T: M muscles, T = [`TRIAL_LEN`] = 101 columns, eq. 7).
//! With N_s successes, N_f failures and N = N_s + N_f:
//! - S_W = (1/N) { sum_s (H - Hbar_s)(H - Hbar_s)' + sum_f (H - Hbar_f)(H - Hbar_f)' } (eq. 10);
//! - S_B = ((N_s^2 + N_f^2) / (2 N^2)) D D', D = Hbar_s - Hbar_f (M x T) (eq. 11 expanded);
//! - w maximises w' S_B w / w' S_W w: S_B w = lambda S_W w with the largest lambda (eq. 8, 12).
//!
//! ## How it is computed
//! 1. **Scatter, in lock-step.** The trials are regenerated from their generator snapshots
//!    ("trials are seeds", docs/DESIGN.md), all N at once, one time column at a time. At column t
//!    the class means of that column are exact (all N columns are at hand), so S_W is
//!    accumulated from centred columns (no M x T buffer per trial, no cancellation of raw
//!    moments). D is not stored: its columns are regenerated where they are needed (step 3).
//! 2. **Regularisation** (S_W is ill-conditioned: the columns of a trial are strongly
//!    correlated in time, so ~30 trials carry only ~100 independent samples for M = 146):
//!    - a muscle whose within-class variance S_W,ii is at most [`ACTIVE_VARIANCE_FLOOR`]
//!      times the mean muscle's (tr S_W / M) is *never active* (e.g. clipped at 0 in every
//!      trial). It is dropped: its row and column of S_W and its row of D become those of an
//!      identity (so it cannot move w), and w_i = 0. Its Fisher ratio would otherwise be 0/0
//!      or unbounded. [`FisherMap::active`] lists the kept muscles;
//!    - the kept ones are **standardised and shrunk**: S_W,reg = S_W + gamma diag(S_W), gamma =
//!      [`FisherConfig::shrinkage`]. This is exactly the ridge R + gamma I on the correlation
//!      matrix R of the standardised muscles, mapped back to command units (so w stays in
//!      command units and eq. 13 compares muscles directly; the paper notes that every
//!      muscle's commands share one distribution). The condition number of the standardised
//!      problem is at most (M + gamma) / gamma, which keeps the f32 Cholesky accurate
//!      (gamma >= [`MIN_SHRINKAGE`]).
//! 3. **Reduction to T x T** (docs/DESIGN.md, "The science"): S_W,reg = L L' (Cholesky), B = L^-1 D
//!    (M x T), G = B' B (T x T). The largest eigenpair (mu, u) of G (Householder
//!    tridiagonalisation and implicit QL, EISPACK tred2/tql2 as in JAMA, at most
//!    [`QL_MAX_ITERATIONS`] iterations per eigenvalue) gives y = B u / |B u|, w = L^-T y and
//!    lambda = ((N_s^2 + N_f^2) / (2 N^2)) |B u|^2. B is never held whole (59 KB at M =
//!    146):
//!    - **Gram passes.** G is built block by block: pass p regenerates the trials in
//!      lock-step again, and from column a_p = p K on computes d_t (the class means, the
//!      dropped muscles' rows zeroed) and b_t = L^-1 d_t; it keeps b_t for t in its block
//!      [a_p, a_p + K) and stores G_tj = b_t . b_j for every t >= j in the block. K =
//!      [`gram_block`] columns fit beside G's lower triangle (26 at M = 146: 4 passes; one
//!      pass at M <= 38). Every element of the lower triangle is the same dot product of the
//!      same b_t and b_j as with B whole, so G is bit-identical.
//!    - G's lower triangle is then moved, row by row, into the rows of the T x T matrix
//!      that tred2 works on. Nothing above the diagonal is filled: tred2 reads an element
//!      above the diagonal only after it wrote it (its Householder vectors, JAMA's loops),
//!      and so does everything after it (a test runs a map in a workspace full of NaN).
//!    - **Projection pass.** With u (column `top` of the eigenvectors) copied out, G is
//!      dead; one more lock-step regeneration recomputes b_t and accumulates y_i += B_ti
//!      u_t in increasing t, the order of the sum with B whole, so y too is bit-identical.
//! 4. **Normalisation and sign.** w' S_W,reg w = y' y = 1 (the constraint eq. 9, with the
//!    regularised S_W that was actually solved). The sign makes the successful mean project
//!    above the failed one on average over the window: sum_t (D' w)_t > 0 (D' w is
//!    proportional to u, so the sign of sum_t u_t decides).
//! 5. **Discriminant** (eq. 6): a second lock-step pass computes x = H' w (T values per
//!    trial). Their within-class scatter S_x (T x T) has rank <= N - 2 < T, so it is
//!    regularised the same way (S_x + beta diag(S_x), beta =
//!    [`FisherConfig::discriminant_shrinkage`]; components with no within-class variance
//!    dropped). The discriminant axis a = S_x,reg^-1 (xbar_s - xbar_f), scaled so that
//!    a' S_x,reg a = 1, gives one score z = a' x per trial (the 2-class discriminant space
//!    is one axis; z is in units of its pooled within-class deviation).
//! 6. **Representative**: the successful trial farthest from the failed trials' mean score,
//!    |z_i - zbar_f| (ties: the first stored).
//!
//! ## Work and memory
//! [`FisherWeightMap::work`] does whole units until its budget of *ops* is spent. An op stands
//! for at most 5 Cortex-M4F instructions: each unit is charged an upper bound of the
//! instructions it executes, measured per phase and size under QEMU (each cursor's `ops`,
//! next to the unit it prices; the method in `cost.rs`: in these loops one f32 multiply-add
//! with its loads takes 4.3 to 5.3 instructions, and a normal draw at most [`DRAW_OPS`] ops),
//! so that the ops of a call bound its instructions. Every unit is O(M) or O(T): a generator step (with the dot product of
//! x = H' w in the second pass), the class means of [`MEANS_CHUNK`] muscles, an element of a
//! Cholesky factor or of G, a substitution row (or [`FORWARD_CHUNK`] rows of b_t = L^-1 d_t),
//! [`OUTER_CHUNK`] outer-product rows, the move of one row of G, y += b_t u_t, a chunk of
//! [`EIG_CHUNK`] columns of tred2 / rotations of tql2 (the EISPACK loops are split so that
//! no unit is O(T^2)), or the switch of the shared storage between the generators and G's
//! last rows. After its first unit a call runs a unit only if its charge
//! fits in what is left of the budget, so a call costs at most its budget, or N for the input
//! check plus one unit ([`max_unit_ops`], 1,930 ops at M = 146: a generator step with the dot
//! of x = H' w) if that is more (the first call also pays for the set-up done by
//! [`FisherWeightMap::begin`]). The total at M = 146 and 16 + 16 trials is 115.8 M ops,
//! mostly the S_W accumulation (N T M (M + 1) / 2 multiply-adds), the seven lock-step
//! regenerations (scatter, 4 Gram passes, projection, discriminant: 7 N T M draws) and the
//! forward substitutions of 349 regenerated columns (248 in the Gram passes, each from its
//! block on, 101 in the projection pass; 101 in all with B whole). It was 80.8 M ops with B
//! whole and the outer products one row per unit (BENCHMARKS.md, "Issue 14: Fisher
//! workspace RAM").
//!
//! The large matrices live in one [`FisherWorkspace`] that the caller provides (a `static`
//! on a microcontroller, a `Box` on a host) and that is shared by all transitions, one at a
//! time. Buffers that are never live at once share storage:
//! - a packed buffer of [`PACKED_FLOATS`] holds the lower triangle of S_W and then L
//!   (M (M + 1) / 2 floats, 42,924 B at M = 146), and in the discriminant stage, when L is
//!   dead, the lower triangle of S_x and x = H' w;
//! - a flat storage of `FLAT_ROWS` = ceil((T (T + 1) / 2 + [`GRAM_BLOCK`] M_max) / T) = 89
//!   rows of T floats (35,956 B) holds, in the Gram passes, G's lower triangle (5,151 floats)
//!   and the pass's block of B (26 columns of 146 floats), then the first 89 rows of G and of
//!   its eigenvectors;
//! - the lock-step generators (19,968 B for 32 trials at M = 146; every pass) share their
//!   storage with the other `TAIL_ROWS` = 12 rows of G / the eigenvectors (4,848 B), which
//!   are live only from the end of the Gram passes to the copy of u. Switching it costs one
//!   unit (32 `None`, or 12 cleared rows);
//! - vectors of M or T floats (4.5 KB): the class means, the regenerated column, y, tred2's
//!   and tql2's d and e (e holds u for the projection pass), the discriminant's.
//!
//! The peak is the Gram passes: L, G's lower triangle, a block of B and the generators
//! (their sum is the size of the workspace). `size_of::<FisherWorkspace<146>>()` = 103,308
//! bytes (pinned by a test; 147,176 with B whole, 222,408 with every buffer apart). M is at
//! most [`FISHER_MAX_MUSCLES`].
//!
//! Errors are explicit ([`FisherError`]): no pivot is ever divided by zero silently, and a
//! non-finite value anywhere ends the computation with [`FisherError::NonFinite`].
//!
//! ## Rooms
//! This module holds the map ([`FisherWeightMap`]: the inputs, the result, and the order of
//! the stages); each stage is a room with its own cursor (an enum whose variants carry their
//! loop indices), its own `step` (one unit) and its own `ops` (the charge of the unit it is
//! about to do):
//! - `scatter`: steps 1-2, S_W, the active muscles, S_W,reg; `lockstep`: the trials'
//!   generators, restored and stepped together, for every pass;
//! - `cholesky`: the sliced Cholesky (one element per unit) and the substitution rows;
//! - `columns`: B's columns regenerated (b_t = L^-1 d_t), for `gram` (the Gram passes, G moved
//!   into rows) and `projection` (u, y = B u, w = L^-T y);
//! - `eigen`: the sliced tred2/tql2;
//! - `discriminant`: steps 5-6;
//! - `workspace`: [`FisherWorkspace`] and its shared storage; `packed`: packed triangles and
//!   element access that cannot panic; `cost`: the op and [`max_unit_ops`].
//!
//! The two solvers are written here rather than taken from nalgebra (which the tests use as
//! the dense reference): nalgebra's Cholesky and symmetric eigen-decomposition run to the end
//! in one call and cannot pause mid-factorisation, while a tick must do bounded work (a slice
//! of a fixed op budget). So each keeps its loop indices in its cursor and does one element,
//! or one chunk of a loop, per unit.

mod cholesky;
mod columns;
mod cost;
mod discriminant;
mod eigen;
mod gram;
mod lockstep;
mod packed;
mod projection;
mod scatter;
#[cfg(test)]
pub(crate) mod test_support;
#[cfg(test)]
mod tests;
mod workspace;

pub use columns::{FORWARD_CHUNK, MEANS_CHUNK};
pub use cost::{DRAW_OPS, max_unit_ops};
pub use eigen::{EIG_CHUNK, QL_MAX_ITERATIONS};
pub use scatter::OUTER_CHUNK;
pub use workspace::{
    FISHER_MAX_MUSCLES, FisherWorkspace, GRAM_BLOCK, PACKED_FLOATS, gram_block, gram_passes,
};

use crate::command::{DriftParams, ParamError};
use crate::config::{FISHER_MAX_TRIALS, FISHER_TRIALS_PER_CLASS, TRIAL_LEN};
use crate::memory::Trial;
use crate::primitive::MuscleMask;
use cholesky::Cholesky;
use discriminant::Discriminant;
use eigen::Eigen;
use gram::Gram;
use projection::Projection;
use scatter::Scatter;

const T: usize = TRIAL_LEN;

/// A muscle (or a discriminant component) whose within-class variance is at most this
/// fraction of the mean one is treated as never active and dropped (module docs, step 2).
pub const ACTIVE_VARIANCE_FLOOR: f32 = 1e-6;

/// Smallest accepted shrinkage (gamma or beta): bounds the condition number of the
/// standardised within-class scatter by (M + gamma) / gamma, about 1.5e5 at M = 146.
pub const MIN_SHRINKAGE: f32 = 1e-3;

/// Largest accepted shrinkage.
pub const MAX_SHRINKAGE: f32 = 1e3;

/// Regularisation of the Fisher weight map and of the discriminant (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FisherConfig {
    /// gamma: S_W,reg = S_W + gamma diag(S_W), in [[`MIN_SHRINKAGE`], [`MAX_SHRINKAGE`]].
    /// Default 0.1 (a shrinkage intensity gamma / (1 + gamma) = 9 % towards the diagonal, a
    /// mild value for ~100 effective samples in 146 dimensions).
    pub shrinkage: f32,
    /// beta: S_x,reg = S_x + beta diag(S_x), same range. Default 0.5: S_x has rank <= N - 2
    /// (about 30) in T = 101 dimensions, so it needs strong shrinkage (33 % intensity).
    pub discriminant_shrinkage: f32,
}

impl Default for FisherConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl FisherConfig {
    /// The documented defaults (gamma 0.1, beta 0.5), as a constant (what [`Default`] gives).
    pub const DEFAULT: Self = Self { shrinkage: 0.1, discriminant_shrinkage: 0.5 };

    /// Checks both shrinkages are finite and in range.
    pub fn validate(&self) -> Result<(), FisherError> {
        let ok = |v: f32| v.is_finite() && (MIN_SHRINKAGE..=MAX_SHRINKAGE).contains(&v);
        if ok(self.shrinkage) && ok(self.discriminant_shrinkage) {
            Ok(())
        } else {
            Err(FisherError::BadConfig)
        }
    }
}

/// Why a Fisher weight map could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FisherError {
    /// A shrinkage is out of range ([`FisherConfig::validate`]).
    BadConfig,
    /// The random-walk parameters to regenerate the trials are invalid.
    Params(ParamError),
    /// Fewer than one trial of a class, or fewer than three in all (S_W would be 0).
    TooFewTrials,
    /// More than [`FISHER_TRIALS_PER_CLASS`] trials of a class.
    TooManyTrials,
    /// The trial slices given to [`FisherWeightMap::work`] are not those given to
    /// [`FisherWeightMap::begin`] (the memory changed in between).
    InputsChanged,
    /// No muscle varies within the classes (every command constant in every trial).
    NoActiveMuscles,
    /// A Cholesky pivot was not positive (cannot happen with the diagonal loading unless the
    /// data are extreme; reported rather than divided by).
    NotPositiveDefinite,
    /// The class means are equal (D = 0, or x's means equal): nothing to discriminate.
    NoSeparation,
    /// The eigenvalue iteration did not converge within [`QL_MAX_ITERATIONS`].
    NoConvergence,
    /// A NaN or infinity appeared.
    NonFinite,
}

impl core::fmt::Display for FisherError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadConfig => f.write_str("a Fisher shrinkage is out of range"),
            Self::Params(e) => write!(f, "cannot regenerate the trials: {e}"),
            Self::TooFewTrials => {
                f.write_str("a Fisher map needs >= 1 trial per class, >= 3 in all")
            }
            Self::TooManyTrials => {
                f.write_str("more trials of a class than FISHER_TRIALS_PER_CLASS")
            }
            Self::InputsChanged => f.write_str("the trials changed during the Fisher computation"),
            Self::NoActiveMuscles => f.write_str("no muscle varies within the classes"),
            Self::NotPositiveDefinite => {
                f.write_str("a regularised scatter matrix is not positive definite")
            }
            Self::NoSeparation => f.write_str("successful and failed trials have equal means"),
            Self::NoConvergence => f.write_str("the eigenvalue iteration did not converge"),
            Self::NonFinite => f.write_str("a NaN or infinity appeared in the Fisher computation"),
        }
    }
}

impl core::error::Error for FisherError {}

/// What a bounded call did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Ops charged to this call: N for the input check plus its units' charges, or its whole
    /// budget if it stopped before a unit that did not fit (at most the larger of the budget
    /// and N plus one unit, [`max_unit_ops`]).
    pub spent_ops: u32,
    /// Whether the computation is complete.
    pub done: bool,
}

/// The result for one transition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FisherMap<const M: usize> {
    /// w, the Fisher weight map (command units^-1), w' S_W,reg w = 1, sign as in the module
    /// docs; 0 for dropped muscles.
    pub weights: [f32; M],
    /// lambda, the largest generalised eigenvalue (the Fisher ratio of w).
    pub eigenvalue: f32,
    /// The muscles kept in the problem (nonzero within-class variance).
    pub active: MuscleMask,
    /// Successful trials used.
    pub successes: u8,
    /// Failed trials used.
    pub failures: u8,
    /// Discriminant score z of each trial: successes first (in the order given), then
    /// failures; unused entries are 0.
    pub scores: [f32; FISHER_MAX_TRIALS],
    /// Mean score of the failed trials.
    pub failure_mean: f32,
    /// Mean score of the successful trials (> `failure_mean`).
    pub success_mean: f32,
    /// Index (into the successes given) of the representative successful trial.
    pub representative: u8,
    /// |z - failure_mean| of the representative.
    pub representative_distance: f32,
}

impl<const M: usize> FisherMap<M> {
    /// A placeholder (all zeros) for fixed-capacity storage.
    pub const EMPTY: Self = Self {
        weights: [0.0; M],
        eigenvalue: 0.0,
        active: MuscleMask::EMPTY,
        successes: 0,
        failures: 0,
        scores: [0.0; FISHER_MAX_TRIALS],
        failure_mean: 0.0,
        success_mean: 0.0,
        representative: 0,
        representative_distance: 0.0,
    };

    /// Makes success `k` (index into the successes given) the representative, with its
    /// distance from the failures' mean score (consolidation's choice,
    /// [`crate::consolidate::Representative`]); nothing for an index past the successes.
    pub fn set_representative(&mut self, k: usize) {
        if k < self.successes as usize {
            self.representative = k as u8;
            self.representative_distance =
                libm::fabsf(self.scores.get(k).copied().unwrap_or(0.0) - self.failure_mean);
        }
    }

    /// Number of muscles kept in the problem.
    pub fn active_count(&self) -> u32 {
        self.active.count()
    }
}

/// The problem of one map: how to regenerate the trials, the regularisation, and the
/// class sizes (trial j of a pass is success j for j < ns, then failure j - ns).
#[derive(Clone, Copy, Debug)]
struct Problem {
    params: DriftParams,
    config: FisherConfig,
    ns: usize,
    nf: usize,
}

impl Problem {
    /// N, the trials in all.
    fn n(&self) -> usize {
        self.ns + self.nf
    }
}

/// The trials of one call: the successes, then the failures.
#[derive(Clone, Copy)]
struct Trials<'a, const M: usize> {
    successes: &'a [Trial<M>],
    failures: &'a [Trial<M>],
}

impl<const M: usize> Trials<'_, M> {
    /// Trial j of a pass.
    fn get(&self, j: usize) -> Option<&Trial<M>> {
        self.successes.iter().chain(self.failures).nth(j)
    }
}

/// Where a map is: the stages of the module docs in order, each with its own cursor.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Stage {
    /// Steps 1-2: S_W, the active muscles, S_W,reg.
    Scatter(Scatter),
    /// Step 2: S_W,reg = L L'.
    Factor(Cholesky),
    /// Step 3: G = B'B, moved into the rows of the T x T matrix.
    Gram(Gram),
    /// Step 3: the eigenpairs of G.
    Eigen(Eigen),
    /// Steps 3-4: y = B u, w, lambda.
    Projection(Projection),
    /// Steps 5-6: the scores and the representative.
    Discriminant(Discriminant),
    /// The map is complete.
    Done,
}

impl Stage {
    /// The charge of the next unit (n trials; `holds_rows`: the shared storage holds G's
    /// rows).
    fn ops<const M: usize>(&self, n: usize, holds_rows: bool) -> u32 {
        match self {
            Self::Scatter(s) => s.ops::<M>(n, holds_rows),
            Self::Factor(c) => c.ops(M, 0),
            Self::Gram(g) => g.ops::<M>(n, holds_rows),
            Self::Eigen(e) => e.ops(),
            Self::Projection(p) => p.ops::<M>(n, holds_rows),
            Self::Discriminant(d) => d.ops::<M>(n, holds_rows),
            Self::Done => 1,
        }
    }
}

/// [`FisherWeightMap::begin`]: the checks and the map's construction (1,990 instructions at
/// M = 146 and 10 trials), charged to the first call of [`FisherWeightMap::work`].
const fn begin_ops(m: usize, n: usize) -> u32 {
    cost::ops(1000 + 7 * m + 10 * n)
}

/// The trials' window start steps in order, folded into one word (FNV-1a over their bytes):
/// two different lists of trials of a transition give different words unless their steps
/// collide in all 64 bits.
fn fingerprint<const M: usize>(successes: &[Trial<M>], failures: &[Trial<M>]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for t in successes.iter().chain(failures) {
        for b in t.window_start_step.to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// One Fisher weight map in progress (small: the buffers are in the [`FisherWorkspace`]).
#[derive(Clone, Copy, Debug)]
pub struct FisherWeightMap<const M: usize> {
    problem: Problem,
    /// A digest of the trials' window start steps, in order, to detect changed inputs (8
    /// bytes instead of one step per trial: the map is moved whole between the
    /// consolidation's stages, and every byte of it costs instructions on those ticks).
    fingerprint: u64,
    stage: Stage,
    error: Option<FisherError>,
    result: FisherMap<M>,
}

impl<const M: usize> FisherWeightMap<M> {
    /// Starts a map for these trials (each class in storage order), regenerated with the
    /// exploration parameters `params`. Checks the counts; no work is done yet.
    pub fn begin(
        params: DriftParams,
        config: FisherConfig,
        successes: &[Trial<M>],
        failures: &[Trial<M>],
    ) -> Result<Self, FisherError> {
        const { assert!(M >= 1 && M <= crate::config::MASK_CAPACITY && M <= FISHER_MAX_MUSCLES) };
        config.validate()?;
        params.validate().map_err(FisherError::Params)?;
        let (ns, nf) = (successes.len(), failures.len());
        if ns > FISHER_TRIALS_PER_CLASS || nf > FISHER_TRIALS_PER_CLASS {
            return Err(FisherError::TooManyTrials);
        }
        if ns < 1 || nf < 1 || ns + nf < 3 {
            return Err(FisherError::TooFewTrials);
        }
        let fingerprint = fingerprint(successes, failures);
        let mut result = FisherMap::EMPTY;
        result.successes = ns as u8;
        result.failures = nf as u8;
        Ok(Self {
            problem: Problem { params, config, ns, nf },
            fingerprint,
            stage: Stage::Scatter(Scatter::START),
            error: None,
            result,
        })
    }

    /// Whether the map is complete.
    pub fn is_done(&self) -> bool {
        matches!(self.stage, Stage::Done)
    }

    /// The result, once [`work`](Self::work) reported `done`.
    pub fn result(&self) -> Option<&FisherMap<M>> {
        self.is_done().then_some(&self.result)
    }

    /// Does whole units of work until `budget_ops` are spent or the map is complete: N ops for
    /// the input check (and the set-up of [`begin`](Self::begin) on the first call), then at
    /// least one unit, and after the first only units whose charge (an upper bound of their
    /// Cortex-M4F instructions, module docs) fits in what is left. A call that stops before a
    /// unit that does not fit reports its whole budget as spent (the rest of its slice stays
    /// idle; the unit starts the next call). So `spent_ops` is at most the larger of
    /// `budget_ops` and N plus one unit ([`max_unit_ops::<M>()`](max_unit_ops); plus the
    /// set-up on the first call).
    /// `successes` and `failures` must be the slices given to [`begin`](Self::begin)
    /// (checked: [`FisherError::InputsChanged`]). After an error, every call returns it again.
    pub fn work(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        successes: &[Trial<M>],
        failures: &[Trial<M>],
        budget_ops: u32,
    ) -> Result<Progress, FisherError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        if self.is_done() {
            return Ok(Progress { spent_ops: 0, done: true });
        }
        let same = successes.len() == self.problem.ns
            && failures.len() == self.problem.nf
            && fingerprint(successes, failures) == self.fingerprint;
        if !same {
            self.error = Some(FisherError::InputsChanged);
            return Err(FisherError::InputsChanged);
        }
        let trials = Trials { successes, failures };
        let n = self.problem.n();
        // At least one unit per call, so that any budget makes progress.
        let mut spent = n as u32;
        if matches!(self.stage, Stage::Scatter(s) if s.is_start()) {
            // The first call also pays for `begin` (which a caller runs in the same slice).
            spent = spent.saturating_add(begin_ops(M, n));
        }
        let mut first = true;
        loop {
            let ops = self.stage.ops::<M>(n, ws.tail.holds_rows());
            if !first && spent.saturating_add(ops) > budget_ops {
                // This unit starts the next call; the rest of the slice stays idle.
                spent = spent.max(budget_ops);
                break;
            }
            if let Err(e) = self.step(ws, trials) {
                self.error = Some(e);
                return Err(e);
            }
            spent = spent.saturating_add(ops);
            first = false;
            if spent >= budget_ops || self.is_done() {
                break;
            }
        }
        Ok(Progress { spent_ops: spent, done: self.is_done() })
    }

    /// One unit of the current stage (its charge is [`Stage::ops`], taken before); a stage
    /// that completes hands over to the next in the same unit.
    fn step(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        trials: Trials<'_, M>,
    ) -> Result<(), FisherError> {
        let (p, result) = (&self.problem, &mut self.result);
        match &mut self.stage {
            Stage::Scatter(s) => {
                if s.step(ws, p, trials, &mut result.active)? {
                    self.stage = Stage::Factor(Cholesky::START);
                }
            }
            Stage::Factor(c) => {
                if c.step(&mut ws.packed, M)? {
                    self.stage = Stage::Gram(Gram::START);
                }
            }
            Stage::Gram(g) => {
                if g.step(ws, p, trials, result.active)? {
                    self.stage = Stage::Eigen(Eigen::begin(ws));
                }
            }
            Stage::Eigen(e) => {
                if let Some(top) = e.step(ws)? {
                    self.stage = Stage::Projection(Projection::TopVector { top });
                }
            }
            Stage::Projection(pr) => {
                if pr.step(ws, p, trials, result)? {
                    self.stage = Stage::Discriminant(Discriminant::START);
                }
            }
            Stage::Discriminant(d) => {
                if d.step(ws, p, trials, result)? {
                    self.stage = Stage::Done;
                }
            }
            Stage::Done => {}
        }
        Ok(())
    }
}
