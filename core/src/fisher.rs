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
//!    ("trials are seeds", DESIGN.md), all N at once, one time column at a time. At column t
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
//! 3. **Reduction to T x T** (DESIGN.md, numerics): S_W,reg = L L' (Cholesky), B = L^-1 D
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
//! instructions it executes, measured per phase and size under QEMU (the charge functions in
//! this file; in these loops one f32 multiply-add with its loads takes 4.3 to 5.3
//! instructions, and a normal draw at most [`DRAW_OPS`] ops), so that the ops of a call bound
//! its instructions. Every unit is O(M) or O(T): a generator step (with the dot product of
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

use crate::command::{DriftParams, ParamError, RandomWalkDrift};
use crate::config::{FISHER_MAX_TRIALS, FISHER_TRIALS_PER_CLASS, TRIAL_LEN};
use crate::memory::Trial;
use crate::primitive::MuscleMask;

const T: usize = TRIAL_LEN;

/// Ops charged for one normal draw of the generator (one muscle of one generator step): at
/// most 60 Cortex-M4F instructions (an op is at most 5, module docs). The f32 ziggurat takes
/// about 46 per draw; a 146-muscle step measured 6,700 to 8,330 instructions (10,000 steps
/// under QEMU, the tails' `slow_path` and `expf` included).
pub const DRAW_OPS: u32 = 12;

/// A muscle (or a discriminant component) whose within-class variance is at most this
/// fraction of the mean one is treated as never active and dropped (module docs, step 2).
pub const ACTIVE_VARIANCE_FLOOR: f32 = 1e-6;

/// Smallest accepted shrinkage (gamma or beta): bounds the condition number of the
/// standardised within-class scatter by (M + gamma) / gamma, about 1.5e5 at M = 146.
pub const MIN_SHRINKAGE: f32 = 1e-3;

/// Largest accepted shrinkage.
pub const MAX_SHRINKAGE: f32 = 1e3;

/// Implicit QL iterations allowed per eigenvalue of G (EISPACK's limit is 30; typically 1-3
/// are needed). Exceeding it is [`FisherError::NoConvergence`].
pub const QL_MAX_ITERATIONS: u32 = 30;

/// Columns per unit in the split tred2 loops, and twice the Givens rotations per unit of a QL
/// iteration (2: one rotation or two columns per unit, so that no unit exceeds a generator
/// step; a unit of the accumulation, the largest, is at most 4,300 Cortex-M4F instructions).
pub const EIG_CHUNK: usize = 2;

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

    /// Number of muscles kept in the problem.
    pub fn active_count(&self) -> u32 {
        self.active.count()
    }
}

/// Floats of the workspace's packed buffer: the lower triangle of S_W / L (M (M + 1) / 2 for
/// M up to [`FISHER_MAX_MUSCLES`]), and later, when S_W and L are dead, the lower triangle of
/// S_x (T (T + 1) / 2) followed by x = H' w ([`FISHER_MAX_TRIALS`] rows of T).
pub const PACKED_FLOATS: usize = {
    let sw = FISHER_MAX_MUSCLES * (FISHER_MAX_MUSCLES + 1) / 2;
    let sx = T * (T + 1) / 2 + FISHER_MAX_TRIALS * T;
    if sw > sx { sw } else { sx }
};

/// Most muscles a [`FisherWorkspace`] takes ([`crate::config::MUSCLES`]): its packed buffer is
/// sized for them, because an array length cannot be an expression of the const generic M on
/// stable Rust.
pub const FISHER_MAX_MUSCLES: usize = crate::config::MUSCLES;

/// Start of x = H' w in the packed buffer (after the lower triangle of S_x).
const X_BASE: usize = T * (T + 1) / 2;

/// Index of row i of a packed lower triangle.
const fn tri(i: usize) -> usize {
    i * (i + 1) / 2
}

/// Columns of B held at once by a Gram pass at [`FISHER_MAX_MUSCLES`] muscles (module docs,
/// step 3): G = B'B is built in ceil(T / 26) = 4 passes, each regenerating the trials in
/// lock-step and keeping 26 columns of B (15 KB at M = 146) beside the lower triangle of G.
/// Smaller M fit more columns in the same storage ([`gram_block`]: one pass at M <= 38).
pub const GRAM_BLOCK: usize = 26;

/// Floats of the lower triangle of G (T x T) packed row by row, at the start of the flat
/// storage during the Gram passes.
const GRAM_LOWER: usize = tri(T);

/// Rows of T floats of the workspace's flat storage: the lower triangle of G and
/// [`GRAM_BLOCK`] columns of B of [`FISHER_MAX_MUSCLES`] floats (Gram passes), then the first
/// `FLAT_ROWS` rows of G / its eigenvectors (89 of 101 at M = 146).
const FLAT_ROWS: usize = {
    let rows = (GRAM_LOWER + GRAM_BLOCK * FISHER_MAX_MUSCLES).div_ceil(T);
    if rows < T { rows } else { T }
};

/// Rows of G / its eigenvectors that do not fit the flat storage: they share their storage
/// with the lock-step generators (12 at M = 146), which are dead between the Gram passes and
/// the projection pass.
const TAIL_ROWS: usize = {
    let rows = T - FLAT_ROWS;
    let gens =
        core::mem::size_of::<[Option<RandomWalkDrift<FISHER_MAX_MUSCLES>>; FISHER_MAX_TRIALS]>();
    // The shared rows must not make the shared storage larger than the generators.
    assert!(rows * core::mem::size_of::<[f32; T]>() <= gens);
    rows
};

/// Columns of B a Gram pass holds at M muscles: as many as the flat storage takes beside the
/// lower triangle of G ([`GRAM_BLOCK`] at [`FISHER_MAX_MUSCLES`]), at most T.
pub const fn gram_block<const M: usize>() -> usize {
    let k = (FLAT_ROWS * T - GRAM_LOWER) / M;
    if k < T { k } else { T }
}

/// Gram passes at M muscles: ceil(T / [`gram_block`]).
pub const fn gram_passes<const M: usize>() -> usize {
    T.div_ceil(gram_block::<M>())
}

/// The lock-step generators (every regeneration pass) and the last [`TAIL_ROWS`] rows of G =
/// B'B with its eigenvectors (from the end of the Gram passes to the top eigenvector) are
/// never live at once: they share this storage.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
enum Tail<const M: usize> {
    Gens([Option<RandomWalkDrift<M>>; FISHER_MAX_TRIALS]),
    Rows([[f32; T]; TAIL_ROWS]),
}

/// G (T x T, then its eigenvectors), row by row over its two parts: the first [`FLAT_ROWS`]
/// in the flat storage, the others in the tail.
struct Gram<'a> {
    head: &'a mut [[f32; T]; FLAT_ROWS],
    rest: &'a mut [[f32; T]; TAIL_ROWS],
}

impl Gram<'_> {
    fn row(&self, k: usize) -> Option<&[f32; T]> {
        match k.checked_sub(FLAT_ROWS) {
            None => self.head.get(k),
            Some(r) => self.rest.get(r),
        }
    }

    fn row_mut(&mut self, k: usize) -> Option<&mut [f32; T]> {
        match k.checked_sub(FLAT_ROWS) {
            None => self.head.get_mut(k),
            Some(r) => self.rest.get_mut(r),
        }
    }

    /// Element (i, j), 0 outside.
    fn at(&self, i: usize, j: usize) -> f32 {
        self.row(i).map_or(0.0, |r| vget(r, j))
    }

    fn set(&mut self, i: usize, j: usize, v: f32) {
        if let Some(r) = self.row_mut(i) {
            vset(r, j, v);
        }
    }

    /// `f(k, row k)` for k in `a..b`, in increasing k (one loop per part).
    fn for_rows(&mut self, a: usize, b: usize, mut f: impl FnMut(usize, &mut [f32; T])) {
        let h = FLAT_ROWS;
        if let Some(rows) = self.head.get_mut(a.min(h)..b.min(h)) {
            for (k, row) in (a.min(h)..).zip(rows.iter_mut()) {
                f(k, row);
            }
        }
        if let Some(rows) = self.rest.get_mut(a.max(h) - h..b.max(h) - h) {
            for (k, row) in (a.max(h)..).zip(rows.iter_mut()) {
                f(k, row);
            }
        }
    }
}

/// The large buffers of a Fisher computation (module docs: 103,308 B at M = 146). Keep it
/// in a `static` or a `Box`; [`new`](Self::new) is `const` so that a `static` needs no stack.
#[derive(Clone, Debug)]
pub struct FisherWorkspace<const M: usize> {
    /// S_W, then L (packed lower triangle); later S_x and its Cholesky, and x = H' w.
    packed: [f32; PACKED_FLOATS],
    /// Gram passes: the lower triangle of G (packed, [`GRAM_LOWER`] floats) and a block of
    /// [`gram_block`] columns of B (M floats each) after it; then the first rows of G and of
    /// its eigenvectors.
    flat: [[f32; T]; FLAT_ROWS],
    /// The generators, or the last rows of G and of its eigenvectors.
    tail: Tail<M>,
    mean_s: [f32; M],
    mean_f: [f32; M],
    /// The centred column (scatter pass), or the column of D, then of B, being regenerated
    /// (Gram passes outside the block, projection pass).
    cen: [f32; M],
    /// y (accumulated over the projection pass), then w.
    y: [f32; M],
    ed: [f32; T],
    /// tql2's off-diagonal, then u (the top eigenvector), then the discriminant's solution.
    ee: [f32; T],
    /// xbar_s - xbar_f, then the forward solution, then a.
    dx: [f32; T],
    mxs: [f32; T],
    mxf: [f32; T],
    xactive: [bool; T],
}

impl<const M: usize> FisherWorkspace<M> {
    /// Zeroed buffers.
    pub const fn new() -> Self {
        Self {
            packed: [0.0; PACKED_FLOATS],
            flat: [[0.0; T]; FLAT_ROWS],
            tail: Tail::Gens([const { None }; FISHER_MAX_TRIALS]),
            mean_s: [0.0; M],
            mean_f: [0.0; M],
            cen: [0.0; M],
            y: [0.0; M],
            ed: [0.0; T],
            ee: [0.0; T],
            dx: [0.0; T],
            mxs: [0.0; T],
            mxf: [0.0; T],
            xactive: [false; T],
        }
    }

    /// Row j of x = H' w (T values) in the packed buffer.
    fn x_row(&self, j: usize) -> &[f32] {
        self.packed.get(X_BASE + j * T..X_BASE + (j + 1) * T).unwrap_or(&[])
    }
}

impl<const M: usize> Default for FisherWorkspace<M> {
    fn default() -> Self {
        Self::new()
    }
}

/// The generators (switching the shared storage to them, all `None`, if it held G's rows).
fn gens_of<const M: usize>(
    tail: &mut Tail<M>,
) -> &mut [Option<RandomWalkDrift<M>>; FISHER_MAX_TRIALS] {
    loop {
        match tail {
            Tail::Gens(g) => return g,
            Tail::Rows(_) => *tail = Tail::Gens([const { None }; FISHER_MAX_TRIALS]),
        }
    }
}

/// G's last rows (switching the shared storage to them, zeroed, if it held the generators).
fn tail_rows<const M: usize>(tail: &mut Tail<M>) -> &mut [[f32; T]; TAIL_ROWS] {
    loop {
        match tail {
            Tail::Rows(r) => return r,
            Tail::Gens(_) => *tail = Tail::Rows([[0.0; T]; TAIL_ROWS]),
        }
    }
}

/// G over the flat storage and the tail (switched to rows if it held the generators).
fn gram_of<'a, const M: usize>(
    flat: &'a mut [[f32; T]; FLAT_ROWS],
    tail: &'a mut Tail<M>,
) -> Gram<'a> {
    Gram { head: flat, rest: tail_rows(tail) }
}

/// The column of D, then of B, being regenerated: slot k of the block of B in the flat
/// storage (a Gram pass, t in its block), or `cen`.
fn column<'a, const M: usize>(
    flat: &'a mut [[f32; T]; FLAT_ROWS],
    cen: &'a mut [f32; M],
    slot: Option<usize>,
) -> &'a mut [f32] {
    match slot {
        Some(k) => flat.as_flattened_mut().get_mut(GRAM_LOWER + k * M..GRAM_LOWER + (k + 1) * M),
        None => Some(&mut cen[..]),
    }
    .unwrap_or(&mut [])
}

/// Cortex-M4F instructions that one op stands for, at most: each unit is charged an upper
/// bound of the instructions it executes (measured under QEMU, per phase and size: the
/// functions below, used by `FisherWeightMap::unit_ops`) divided by this, rounded up. One f32
/// multiply-add with its loads and loop overhead takes 4.3 to 5.3 of them in these loops.
const INSNS_PER_OP: u32 = 5;

/// Ops of `insns` Cortex-M4F instructions, rounded up.
const fn ops(insns: usize) -> u32 {
    (insns as u32).div_ceil(INSNS_PER_OP)
}

/// Rotations per unit of a QL iteration.
const QL_ROTATIONS: usize = if EIG_CHUNK / 2 > 0 { EIG_CHUNK / 2 } else { 1 };

// The charges of the units, in Cortex-M4F instructions of one iteration of the loop of
// `work` (the charge itself, the dispatch, the unit), as `ops(..)`. Each is an upper envelope
// (plus 3 to 10 %) of the instruction counts measured per unit under QEMU, in the firmware
// image running the on-target scenario (three maps of 10 trials at M = 146) and in one
// running synthetic maps of 3, 12, 16 and 32 trials, with the unit's size (its row, column
// chunk, block or trial count) as the variable.

/// [`FisherWeightMap::begin`]: the checks and the map's construction (1,990 instructions at
/// M = 146 and 10 trials), charged to the first call of [`FisherWeightMap::work`].
const fn begin_ops(m: usize, n: usize) -> u32 {
    ops(1000 + 7 * m + 10 * n)
}

/// One generator step of the lock-step regeneration: M normal draws of at most 5 DRAW_OPS
/// instructions each (the ziggurat's tails included; 8,331 measured at most, 6,700 typical).
const fn step_ops(m: usize) -> u32 {
    ops(160) + m as u32 * DRAW_OPS
}

/// A generator restored from its trial's snapshot (1,985 instructions in the firmware image;
/// 6,560 in the measuring image of the synthetic maps, which inlined it differently).
const fn restore_ops(m: usize) -> u32 {
    ops(200 + 45 * m)
}

/// The shared storage switched from G's rows to the generators, all `None` (7,500).
const fn gens_switch_ops(m: usize) -> u32 {
    ops(150 + 55 * m)
}

/// The shared storage switched from the generators to G's last rows, cleared (7,600
/// instructions measured for 50 rows; the same rate per float for [`TAIL_ROWS`]).
const fn rows_switch_ops() -> u32 {
    ops(300 + 8 * TAIL_ROWS * T / 5)
}

/// Row i (i + 1 floats) of a packed triangle cleared.
const fn clear_ops(m: usize, i: usize) -> u32 {
    ops(130 + 2 * if i < m { i + 1 } else { m })
}

/// Row i of G's packed lower triangle moved to its row of the T x T matrix (i + 1 floats, a
/// `memmove`); `last`: then the trace and the copy of the last row (tred2's start).
const fn expand_ops(i: usize, last: bool) -> u32 {
    ops(200 + 4 * (i + 1) + if last { 12 * T } else { 0 })
}

/// The class means of one muscle over n trials (strided reads of the generators), or
/// (`x`) of one column of x = H' w.
const fn means_ops(n: usize, x: bool) -> u32 {
    ops(150 + if x { 33 } else { 24 } * n)
}

/// Muscles whose class means (one column of D) one unit of the Gram and projection passes
/// computes. 8: a unit at 32 trials is charged 1,307 ops, below the largest unit
/// ([`max_unit_ops`]).
pub const MEANS_CHUNK: usize = 8;

/// Rows of b_t = L^-1 d_t that one unit of the Gram and projection passes substitutes. 4: the
/// last four rows at M = 146 are charged 581 ops.
pub const FORWARD_CHUNK: usize = 4;

/// The class means of muscles `i..i + c` over n trials into the regenerated column of D (a
/// chunk of [`MEANS_CHUNK`]; one muscle costs at most 24 n instructions and its loop 30, the
/// unit 150, as in [`means_ops`]).
const fn chunk_means_ops(n: usize, c: usize) -> u32 {
    ops(150 + c * (30 + 24 * n))
}

/// Rows `i..end` of a forward substitution (a chunk of [`FORWARD_CHUNK`]): [`forward_ops`]
/// per row, less the 120 instructions of the unit's dispatch (of its 160) that a chunk pays
/// once.
const fn chunk_forward_ops(i: usize, end: usize) -> u32 {
    let mut e = 160;
    let mut r = i;
    while r < end {
        e += 40 + 4 * r + r / 2;
        r += 1;
    }
    ops(e)
}

/// Rows of a trial's centred outer product (S_W, packed) that one unit of the scatter pass
/// adds. 4: the last four rows at M = 146 are charged 696 ops.
pub const OUTER_CHUNK: usize = 4;

/// Rows `i..end` of a centred outer product (a chunk of [`OUTER_CHUNK`]; row r has r + 1
/// multiply-adds): as a unit of one row, row r took at most 160 + 5 r + r / 2 instructions
/// (row 0, which centres the column first, 330 + 6 M); a chunk pays the unit's dispatch
/// (120 of the 160) once.
const fn chunk_outer_ops(m: usize, i: usize, end: usize) -> u32 {
    let mut e = 160 + if i == 0 { 170 + 6 * m } else { 0 };
    let mut r = i;
    while r < end {
        e += 40 + 5 * r + r / 2;
        r += 1;
    }
    ops(e)
}

/// Element (i, j <= i) of a packed Cholesky (j multiply-adds, or i for the diagonal, with a
/// square root); `copy`: the last one of the discriminant's, which also copies T floats.
const fn chol_ops(i: usize, j: usize, copy: bool) -> u32 {
    let e = if i == j { 215 + 3 * i } else { 195 + 4 * j + j / 2 };
    ops(e + if copy { 5 * T } else { 0 })
}

/// Row i of a forward substitution (i multiply-adds).
const fn forward_ops(i: usize) -> u32 {
    ops(160 + 4 * i + i / 2)
}

/// The row with k later rows of a back substitution (k packed-triangle accesses, 28
/// instructions each); `last`: the map's weights are taken from the solution too.
const fn back_ops(m: usize, k: usize, last: bool) -> u32 {
    ops(170 + 29 * k + if last { 18 * m } else { 0 })
}

/// Row i of S_W's scaling and loading (i + 1 elements, two mask tests each), or (`x`) of
/// S_x's.
const fn scale_ops(i: usize, x: bool) -> u32 {
    ops(145 + if x { 18 } else { 25 } * i)
}

/// One element of G (a dot of M, with its store).
const fn gram_ops(m: usize) -> u32 {
    ops(180 + 5 * m)
}

/// tred2's head at step i (the scale, or the zero step with its 3 i accesses of G).
const fn tred_head_ops(i: usize) -> u32 {
    ops(250 + 25 * i)
}

/// tred2's normalisation at step i (O(i)).
const fn tred_norm_ops(i: usize) -> u32 {
    ops(170 + 12 * i)
}

/// A chunk of tred2's similarity transformation at step i from column j (up to i - j rows
/// per column), or of its rank-2 update (`update`).
const fn tred_chunk_ops(i: usize, j: usize, update: bool) -> u32 {
    let k = i.saturating_sub(j);
    let cols = if k < EIG_CHUNK { k } else { EIG_CHUNK };
    ops(200 + cols * (50 + if update { 15 } else { 14 } * k))
}

/// The head (i + 1 divisions) or the tail (i + 1 stores) of tred2's accumulation at step i.
const fn accum_head_ops(i: usize) -> u32 {
    ops(150 + 8 * (i + 1))
}

/// A chunk of tred2's accumulation at step i from column j (two passes over i + 1 rows per
/// column).
const fn accum_chunk_ops(i: usize, j: usize) -> u32 {
    let k = (i + 1).saturating_sub(j);
    let cols = if k < EIG_CHUNK { k } else { EIG_CHUNK };
    ops(200 + cols * (40 + 20 * (i + 1)))
}

/// The search for the end m of the next QL block from l (up to T - l tests), with the
/// eigenvalue's recording (and the search for the largest at the last one).
const fn ql_find_ops(l: usize) -> u32 {
    ops(150 + 9 * (T - l) + if l + 1 >= T { 10 * T } else { 0 })
}

/// The implicit shift of a QL iteration (a `hypotf`, T - l - 2 subtractions).
const fn ql_shift_ops(l: usize) -> u32 {
    ops(650 + 8 * (T - l))
}

/// A unit of QL rotations (each rotates two columns of the T x T eigenvectors, with a
/// `hypotf`), the iteration's end and, at the last eigenvalue, the search for the largest.
const fn ql_rot_ops(l: usize) -> u32 {
    ops(300 + QL_ROTATIONS * (520 + 10 * T) + if l + 1 >= T { 10 * T } else { 0 })
}

/// The charge of the units whose size depends only on M and the trial count n.
const fn fixed_ops(phase: Phase, m: usize, n: usize) -> u32 {
    match phase {
        Phase::Fetch | Phase::RFetch => step_ops(m),
        // With the dot of x = H' w.
        Phase::XFetch => step_ops(m) + ops(5 * m),
        Phase::Means => means_ops(n, false),
        Phase::XMeans => means_ops(n, true),
        Phase::Trace => ops(150 + 11 * m),
        Phase::Active => ops(150 + 23 * m),
        Phase::RZero => ops(150 + 10 * m),
        Phase::GDot => gram_ops(m),
        // y += b_t u_t (M multiply-adds).
        Phase::PAccum => ops(150 + 8 * m),
        Phase::TredFinish | Phase::QlStart => ops(150 + 5 * T),
        // u copied from the eigenvectors' column (T strided reads), y cleared.
        Phase::TopVector => ops(200 + 10 * T + 3 * m),
        // |y|^2 (M multiply-adds), the sign (T additions), y scaled.
        Phase::Normalize => ops(300 + 6 * T + 11 * m),
        Phase::XScatter => ops(150 + 44 * n),
        Phase::XActive => ops(200 + 36 * T),
        Phase::XNormalize => ops(200 + 10 * T),
        Phase::Scores => ops(150 + 5 * T),
        // The means and the choice, then the generators freed.
        Phase::Select => ops(240 + 9 * n),
        _ => 1,
    }
}

/// The phases charged by [`fixed_ops`].
const FIXED_PHASES: [Phase; 17] = [
    Phase::Fetch,
    Phase::XFetch,
    Phase::Means,
    Phase::XMeans,
    Phase::Trace,
    Phase::Active,
    Phase::RZero,
    Phase::GDot,
    Phase::PAccum,
    Phase::TredFinish,
    Phase::TopVector,
    Phase::Normalize,
    Phase::XScatter,
    Phase::XActive,
    Phase::XNormalize,
    Phase::Scores,
    Phase::Select,
];

/// The largest ops one unit of work can cost: the largest charge of any unit of a map of up
/// to [`FISHER_MAX_TRIALS`] trials (so a call of [`FisherWeightMap::work`] costs at most the
/// larger of its budget and N plus this, and the set-up on the first call).
pub const fn max_unit_ops<const M: usize>() -> u32 {
    let sized = [
        restore_ops(M),
        gens_switch_ops(M),
        rows_switch_ops(),
        clear_ops(M, M - 1),
        expand_ops(T - 1, false),
        expand_ops(0, true),
        chunk_outer_ops(M, 0, if M < OUTER_CHUNK { M } else { OUTER_CHUNK }),
        chunk_outer_ops(M, M.saturating_sub(OUTER_CHUNK), M),
        chol_ops(M - 1, M - 1, false),
        chol_ops(M - 1, M.saturating_sub(2), false),
        chol_ops(T - 1, T - 1, true),
        chol_ops(T - 1, T - 2, false),
        forward_ops(M - 1),
        chunk_means_ops(FISHER_MAX_TRIALS, if M < MEANS_CHUNK { M } else { MEANS_CHUNK }),
        chunk_forward_ops(M.saturating_sub(FORWARD_CHUNK), M),
        forward_ops(T - 1),
        back_ops(M, M - 1, true),
        back_ops(M, T - 1, false),
        scale_ops(M - 1, false),
        scale_ops(T - 1, true),
        tred_head_ops(T - 1),
        tred_norm_ops(T - 1),
        tred_chunk_ops(T - 1, 0, false),
        tred_chunk_ops(T - 1, 0, true),
        accum_head_ops(T - 2),
        accum_chunk_ops(T - 2, 0),
        ql_find_ops(0),
        ql_find_ops(T - 1),
        ql_shift_ops(0),
        ql_rot_ops(T - 1),
    ];
    let mut max = 0;
    let mut k = 0;
    while k < sized.len() {
        if sized[k] > max {
            max = sized[k];
        }
        k += 1;
    }
    let mut k = 0;
    while k < FIXED_PHASES.len() {
        let c = fixed_ops(FIXED_PHASES[k], M, FISHER_MAX_TRIALS);
        if c > max {
            max = c;
        }
        k += 1;
    }
    max
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Clear,
    InitGens,
    Fetch,
    Means,
    Outer,
    Trace,
    Active,
    Scale,
    Chol,
    RInit,
    RFetch,
    RMeans,
    RZero,
    RForward,
    GDot,
    Expand,
    Tred,
    TredAccum,
    TredFinish,
    QlStart,
    QlFind,
    QlIter,
    TopVector,
    PAccum,
    Normalize,
    Back,
    XInit,
    XFetch,
    XMeans,
    XScatter,
    XActive,
    XScale,
    XChol,
    XForward,
    XBack,
    XNormalize,
    Scores,
    Select,
    Done,
}

/// One Fisher weight map in progress (small: the buffers are in the [`FisherWorkspace`]).
#[derive(Clone, Copy, Debug)]
pub struct FisherWeightMap<const M: usize> {
    params: DriftParams,
    config: FisherConfig,
    ns: usize,
    nf: usize,
    fingerprint: [u64; FISHER_MAX_TRIALS],
    phase: Phase,
    error: Option<FisherError>,
    /// Cursors (meaning per phase).
    i: usize,
    j: usize,
    t: usize,
    /// The regeneration pass after the Gram passes (B's columns projected on u) rather than a
    /// Gram pass.
    project: bool,
    /// First column of B held by the current Gram pass (a multiple of [`gram_block`]).
    block: usize,
    trace: f32,
    floor: f32,
    // QL state.
    ql_l: usize,
    ql_m: usize,
    ql_iter: u32,
    ql_f: f32,
    ql_tst1: f32,
    top: usize,
    norm2: f32,
    /// Sub-step of a split tred2 / tql2 step, and the scalars it carries.
    sub: u8,
    eig: EigScalars,
    result: FisherMap<M>,
}

/// The scalars a tred2 step or a tql2 iteration carries between its units.
#[derive(Clone, Copy, Debug, Default)]
struct EigScalars {
    h: f32,
    p: f32,
    c: f32,
    c2: f32,
    c3: f32,
    s: f32,
    s2: f32,
    el1: f32,
    dl1: f32,
    rot: usize,
}

/// The generator of trial j at the window's first column.
fn start_generator<const M: usize>(
    trial: &Trial<M>,
    params: DriftParams,
) -> Result<RandomWalkDrift<M>, ParamError> {
    // Mirrors `Trial::replay` (pinned by the test `lockstep_matches_trial_replay`); the
    // generator itself is kept so that its current column stays readable.
    let mut g = RandomWalkDrift::new(params, 0)?;
    g.restore(&trial.snapshot);
    Ok(g)
}

/// Muscle `i`'s command at the generators' current column, averaged over the first `ns`
/// generators (successes) and the next `n - ns` (`nf` failures), summed in trial order.
fn class_means<const M: usize>(
    gens: &[Option<RandomWalkDrift<M>>],
    n: usize,
    ns: usize,
    nf: usize,
    i: usize,
) -> (f32, f32) {
    let mut s = 0.0f32;
    let mut f = 0.0f32;
    for (k, g) in gens.iter().take(n).enumerate() {
        let v = g.as_ref().map_or(0.0, |g| vget(g.commands(), i));
        if k < ns {
            s += v;
        } else {
            f += v;
        }
    }
    (s / ns as f32, f / nf as f32)
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut s = 0.0f32;
    for (x, y) in a.iter().zip(b) {
        s += x * y;
    }
    s
}

fn vget(v: &[f32], i: usize) -> f32 {
    v.get(i).copied().unwrap_or(0.0)
}

fn vset(v: &mut [f32], i: usize, x: f32) {
    if let Some(e) = v.get_mut(i) {
        *e = x;
    }
}

/// Row i (i + 1 values) of the packed lower triangle at `base`.
fn prow(p: &[f32], base: usize, i: usize) -> &[f32] {
    p.get(base + tri(i)..base + tri(i) + i + 1).unwrap_or(&[])
}

/// Row i of the packed lower triangle at `base`, mutable.
fn prow_mut(p: &mut [f32], base: usize, i: usize) -> &mut [f32] {
    p.get_mut(base + tri(i)..base + tri(i) + i + 1).unwrap_or(&mut [])
}

/// Element (i, j), j <= i, of the packed lower triangle at `base`.
fn pget(p: &[f32], base: usize, i: usize, j: usize) -> f32 {
    vget(p, base + tri(i) + j)
}

/// One element (i, j <= i) of an in-place Cholesky-Banachiewicz factorisation of the packed
/// lower triangle at `base` of `a`.
fn chol_unit(a: &mut [f32], base: usize, i: usize, j: usize) -> Result<(), FisherError> {
    if i == j {
        return chol_diag(a, base, i);
    }
    // Rows j < i lie before row i: split there.
    let Some((lo, hi)) = a.split_at_mut_checked(base + tri(i)) else { return Ok(()) };
    let ri = hi.get_mut(..i + 1).unwrap_or(&mut []);
    let rj = lo.get(base + tri(j)..base + tri(j) + j + 1).unwrap_or(&[]);
    let pivot = vget(rj, j);
    let s = vget(ri, j) - dot(ri.get(..j).unwrap_or(&[]), rj.get(..j).unwrap_or(&[]));
    if pivot.is_nan() || pivot <= 0.0 {
        return Err(FisherError::NotPositiveDefinite);
    }
    let v = s / pivot;
    if !v.is_finite() {
        return Err(FisherError::NonFinite);
    }
    vset(ri, j, v);
    Ok(())
}

/// The diagonal element of row i of the packed Cholesky.
fn chol_diag(a: &mut [f32], base: usize, i: usize) -> Result<(), FisherError> {
    let row = prow_mut(a, base, i);
    let Some((diag, head)) = row.split_last_mut() else { return Ok(()) };
    let s = *diag - dot(head, head);
    if !s.is_finite() {
        return Err(FisherError::NonFinite);
    }
    if s <= 0.0 {
        return Err(FisherError::NotPositiveDefinite);
    }
    *diag = libm::sqrtf(s);
    Ok(())
}

/// Row i of the forward substitution L b = b (in place, rows < i done), L packed at `base`.
fn forward_unit(l: &[f32], base: usize, b: &mut [f32], i: usize) {
    let row = prow(l, base, i);
    let Some((head, tail)) = b.split_at_mut_checked(i) else { return };
    if let Some(bi) = tail.first_mut() {
        let s = *bi - dot(row.get(..i).unwrap_or(&[]), head);
        *bi = s / vget(row, i);
    }
}

/// Row i of the back substitution L' w = w (in place, rows > i done) for an n x n L packed
/// at `base`.
fn back_unit(l: &[f32], base: usize, n: usize, w: &mut [f32], i: usize) {
    let mut s = vget(w, i);
    for (k, wk) in w.iter().enumerate().take(n).skip(i + 1) {
        s -= pget(l, base, k, i) * wk;
    }
    vset(w, i, s / pget(l, base, i, i));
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
        let mut fingerprint = [0u64; FISHER_MAX_TRIALS];
        for (f, t) in fingerprint.iter_mut().zip(successes.iter().chain(failures)) {
            *f = t.window_start_step;
        }
        let mut result = FisherMap::EMPTY;
        result.successes = ns as u8;
        result.failures = nf as u8;
        Ok(Self {
            params,
            config,
            ns,
            nf,
            fingerprint,
            phase: Phase::Clear,
            error: None,
            i: 0,
            j: 0,
            t: 0,
            project: false,
            block: 0,
            trace: 0.0,
            floor: 0.0,
            ql_l: 0,
            ql_m: 0,
            ql_iter: 0,
            ql_f: 0.0,
            ql_tst1: 0.0,
            top: 0,
            norm2: 0.0,
            sub: 0,
            eig: EigScalars::default(),
            result,
        })
    }

    /// Whether the map is complete.
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The result, once [`work`](Self::work) reported `done`.
    pub fn result(&self) -> Option<&FisherMap<M>> {
        (self.phase == Phase::Done).then_some(&self.result)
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
        if self.phase == Phase::Done {
            return Ok(Progress { spent_ops: 0, done: true });
        }
        let same = successes.len() == self.ns
            && failures.len() == self.nf
            && successes
                .iter()
                .chain(failures)
                .zip(self.fingerprint.iter())
                .all(|(t, &f)| t.window_start_step == f);
        if !same {
            self.error = Some(FisherError::InputsChanged);
            return Err(FisherError::InputsChanged);
        }
        // At least one unit per call, so that any budget makes progress.
        let mut spent = (self.ns + self.nf) as u32;
        if self.phase == Phase::Clear && self.i == 0 {
            // The first call also pays for `begin` (which a caller runs in the same slice).
            spent = spent.saturating_add(begin_ops(M, self.n()));
        }
        let mut first = true;
        loop {
            let ops = self.unit_ops(ws);
            if !first && spent.saturating_add(ops) > budget_ops {
                // This unit starts the next call; the rest of the slice stays idle.
                spent = spent.max(budget_ops);
                break;
            }
            if let Err(e) = self.unit(ws, successes, failures) {
                self.error = Some(e);
                return Err(e);
            }
            spent = spent.saturating_add(ops);
            first = false;
            if spent >= budget_ops || self.phase == Phase::Done {
                break;
            }
        }
        Ok(Progress { spent_ops: spent, done: self.phase == Phase::Done })
    }

    fn n(&self) -> usize {
        self.ns + self.nf
    }

    /// Column t's slot in the block of B of the current Gram pass, if t is in the block.
    fn slot(&self) -> Option<usize> {
        let k = self.t.checked_sub(self.block)?;
        (!self.project && k < gram_block::<M>()).then_some(k)
    }

    /// The charge of the next unit in ops: an upper bound of the Cortex-M4F instructions it
    /// takes (with its share of the loop of [`work`](Self::work)), known before it runs.
    fn unit_ops(&self, ws: &FisherWorkspace<M>) -> u32 {
        let (i, j) = (self.i, self.j);
        let holds_rows = matches!(ws.tail, Tail::Rows(_));
        match self.phase {
            Phase::Clear => clear_ops(M, i),
            Phase::InitGens | Phase::RInit | Phase::XInit if holds_rows => gens_switch_ops(M),
            Phase::InitGens | Phase::RInit | Phase::XInit if i == 0 => restore_ops(M),
            Phase::InitGens | Phase::RInit | Phase::XInit => step_ops(M),
            Phase::Outer => chunk_outer_ops(M, i, (i + OUTER_CHUNK).min(M)),
            Phase::Scale => scale_ops(i, false),
            Phase::XScale => scale_ops(i, true),
            Phase::Chol => chol_ops(i, j, false),
            Phase::XChol => chol_ops(i, j, i == j && i + 1 >= T),
            Phase::RMeans => chunk_means_ops(self.n(), (M - i.min(M)).min(MEANS_CHUNK)),
            Phase::RForward => chunk_forward_ops(i, (i + FORWARD_CHUNK).min(M)),
            Phase::XForward => forward_ops(i),
            // Row i - 1 (i is decremented first); the last one also sets the weights.
            Phase::Back => back_ops(M, M.saturating_sub(i), i <= 1),
            Phase::XBack => back_ops(M, T.saturating_sub(i), false),
            Phase::Expand if !holds_rows => rows_switch_ops(),
            // Row i - 1 (i is decremented first); the last one also starts tred2.
            Phase::Expand => expand_ops(i.saturating_sub(1), i <= 1),
            Phase::Tred => match self.sub {
                0 => tred_head_ops(i),
                1 => tred_chunk_ops(i, j, false),
                2 => tred_norm_ops(i),
                _ => tred_chunk_ops(i, j, true),
            },
            Phase::TredAccum if self.sub == 1 => accum_chunk_ops(i, j),
            Phase::TredAccum => accum_head_ops(i),
            Phase::QlFind => ql_find_ops(self.ql_l),
            Phase::QlIter if self.sub == 0 => ql_shift_ops(self.ql_l),
            Phase::QlIter => ql_rot_ops(self.ql_l),
            Phase::Done => 1,
            phase => fixed_ops(phase, M, self.n()),
        }
    }

    /// One unit of work (its charge is [`unit_ops`](Self::unit_ops), taken before).
    fn unit(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        successes: &[Trial<M>],
        failures: &[Trial<M>],
    ) -> Result<(), FisherError> {
        let n = self.n();
        let ns = self.ns;
        match self.phase {
            Phase::Clear => {
                // Row i of S_W (packed).
                prow_mut(&mut ws.packed, 0, self.i).fill(0.0);
                self.i += 1;
                if self.i >= M {
                    self.i = 0;
                    self.j = 0;
                    self.phase = Phase::InitGens;
                }
                Ok(())
            }
            Phase::InitGens | Phase::RInit | Phase::XInit if matches!(ws.tail, Tail::Rows(_)) => {
                // A unit of its own: the shared storage goes from G's rows to the generators.
                gens_of(&mut ws.tail);
                Ok(())
            }
            Phase::InitGens | Phase::RInit | Phase::XInit => {
                // Trial j: restore (i = 0), then its replay offset steps (i = 1..).
                let trial = successes.iter().chain(failures).nth(self.j);
                let Some(trial) = trial else { return Ok(()) };
                let slot = gens_of(&mut ws.tail).get_mut(self.j);
                if self.i == 0 {
                    let g = start_generator(trial, self.params).map_err(FisherError::Params)?;
                    if let Some(s) = slot {
                        *s = Some(g);
                    }
                } else if let Some(Some(g)) = slot {
                    g.step();
                }
                self.i += 1;
                if self.i > trial.replay_offset as usize {
                    self.i = 0;
                    self.j += 1;
                    if self.j >= n {
                        self.j = 0;
                        self.t = 0;
                        self.phase = match self.phase {
                            Phase::InitGens => Phase::Fetch,
                            Phase::RInit => Phase::RFetch,
                            _ => Phase::XFetch,
                        };
                    }
                }
                Ok(())
            }
            Phase::Fetch => {
                if let Some(Some(g)) = gens_of(&mut ws.tail).get_mut(self.j) {
                    g.step();
                }
                self.j += 1;
                if self.j >= n {
                    self.j = 0;
                    self.i = 0;
                    self.phase = Phase::Means;
                }
                Ok(())
            }
            Phase::Means => {
                // Muscle i's class means at column t, and D[t][i].
                let i = self.i;
                let (ms, mf) = class_means(gens_of(&mut ws.tail), n, ns, self.nf, i);
                vset(&mut ws.mean_s, i, ms);
                vset(&mut ws.mean_f, i, mf);
                self.i += 1;
                if self.i >= M {
                    self.i = 0;
                    self.j = 0;
                    self.phase = Phase::Outer;
                }
                Ok(())
            }
            Phase::Outer => {
                // Rows i.. (a chunk) of trial j's centred outer product at column t.
                let (i, j) = (self.i, self.j);
                if i == 0 {
                    let mean = if j < ns { &ws.mean_s } else { &ws.mean_f };
                    if let Some(Some(g)) = gens_of(&mut ws.tail).get(j) {
                        for ((c, &h), &mu) in ws.cen.iter_mut().zip(g.commands()).zip(mean) {
                            *c = h - mu;
                        }
                    }
                }
                let end = (i + OUTER_CHUNK).min(M);
                for r in i..end {
                    let cr = vget(&ws.cen, r);
                    for (s, &c) in prow_mut(&mut ws.packed, 0, r).iter_mut().zip(ws.cen.iter()) {
                        *s += cr * c;
                    }
                }
                self.i = end;
                if self.i >= M {
                    self.i = 0;
                    self.j += 1;
                    if self.j >= n {
                        self.j = 0;
                        self.t += 1;
                        self.phase = if self.t >= T { Phase::Trace } else { Phase::Fetch };
                    }
                }
                Ok(())
            }
            Phase::Trace => {
                let mut tr = 0.0f32;
                for i in 0..M {
                    tr += pget(&ws.packed, 0, i, i) / n as f32;
                }
                if !tr.is_finite() {
                    return Err(FisherError::NonFinite);
                }
                if tr <= 0.0 {
                    return Err(FisherError::NoActiveMuscles);
                }
                self.trace = tr;
                self.floor = ACTIVE_VARIANCE_FLOOR * tr / M as f32;
                self.phase = Phase::Active;
                Ok(())
            }
            Phase::Active => {
                let mut active = MuscleMask::EMPTY;
                for i in 0..M {
                    if pget(&ws.packed, 0, i, i) / n as f32 > self.floor {
                        active.insert(i);
                    }
                }
                if active.count() == 0 {
                    return Err(FisherError::NoActiveMuscles);
                }
                self.result.active = active;
                self.i = 0;
                self.phase = Phase::Scale;
                Ok(())
            }
            Phase::Scale => {
                // Row i: 1/N, drop inactive, diagonal loading.
                let i = self.i;
                let active = self.result.active;
                let ai = active.contains(i);
                let gamma = self.config.shrinkage;
                {
                    let row = prow_mut(&mut ws.packed, 0, i);
                    for (k, v) in row.iter_mut().enumerate() {
                        *v = if k == i {
                            if ai { *v / n as f32 * (1.0 + gamma) } else { 1.0 }
                        } else if ai && active.contains(k) {
                            *v / n as f32
                        } else {
                            0.0
                        };
                    }
                }
                self.i += 1;
                if self.i >= M {
                    self.i = 0;
                    self.j = 0;
                    self.phase = Phase::Chol;
                }
                Ok(())
            }
            Phase::Chol => {
                chol_unit(&mut ws.packed, 0, self.i, self.j)?;
                self.j += 1;
                if self.j > self.i {
                    self.j = 0;
                    self.i += 1;
                    if self.i >= M {
                        // The first Gram pass.
                        self.i = 0;
                        self.block = 0;
                        self.project = false;
                        self.phase = Phase::RInit;
                    }
                }
                Ok(())
            }
            Phase::RFetch => {
                if let Some(Some(g)) = gens_of(&mut ws.tail).get_mut(self.j) {
                    g.step();
                }
                self.j += 1;
                if self.j >= n {
                    self.j = 0;
                    if !self.project && self.t < self.block {
                        // A Gram pass needs only the columns from its block on.
                        self.t += 1;
                    } else {
                        self.i = 0;
                        self.phase = Phase::RMeans;
                    }
                }
                Ok(())
            }
            Phase::RMeans => {
                // D[t][i] for a chunk of muscles (as in the scatter pass's means).
                let end = (self.i + MEANS_CHUNK).min(M);
                let slot = self.slot();
                let col = column(&mut ws.flat, &mut ws.cen, slot);
                let gens = gens_of(&mut ws.tail);
                for i in self.i..end {
                    let (ms, mf) = class_means(gens, n, ns, self.nf, i);
                    vset(col, i, ms - mf);
                }
                self.i = end;
                if self.i >= M {
                    self.phase = Phase::RZero;
                }
                Ok(())
            }
            Phase::RZero => {
                // Dropped muscles: their row of D is 0.
                let active = self.result.active;
                let slot = self.slot();
                for (i, v) in column(&mut ws.flat, &mut ws.cen, slot).iter_mut().enumerate() {
                    if !active.contains(i) {
                        *v = 0.0;
                    }
                }
                self.i = 0;
                self.phase = Phase::RForward;
                Ok(())
            }
            Phase::RForward => {
                // b_t = L^-1 d_t, a chunk of rows.
                let end = (self.i + FORWARD_CHUNK).min(M);
                let slot = self.slot();
                let col = column(&mut ws.flat, &mut ws.cen, slot);
                for i in self.i..end {
                    forward_unit(&ws.packed, 0, col, i);
                }
                self.i = end;
                if self.i >= M {
                    self.i = 0;
                    self.j = if self.project { 0 } else { self.block };
                    self.phase = if self.project { Phase::PAccum } else { Phase::GDot };
                }
                Ok(())
            }
            Phase::GDot => {
                // G[t][j] = b_t . b_j for the block's columns j <= t (b_j in the block).
                let (t, j, a) = (self.t, self.j, self.block);
                let end = (a + gram_block::<M>()).min(t + 1).min(T);
                let flat = ws.flat.as_flattened_mut();
                let col = |k: usize| GRAM_LOWER + (k - a) * M..GRAM_LOWER + (k - a + 1) * M;
                let v = {
                    let bj = flat.get(col(j)).unwrap_or(&[]);
                    let bt = match self.slot() {
                        Some(_) => flat.get(col(t)).unwrap_or(&[]),
                        None => &ws.cen[..],
                    };
                    dot(bt, bj)
                };
                if !v.is_finite() {
                    return Err(FisherError::NonFinite);
                }
                vset(flat, tri(t) + j, v);
                self.j += 1;
                if self.j >= end {
                    self.j = 0;
                    self.t += 1;
                    if self.t >= T {
                        self.t = 0;
                        self.block += gram_block::<M>();
                        if self.block >= T {
                            // G's lower triangle is complete.
                            self.i = T;
                            self.phase = Phase::Expand;
                        } else {
                            self.i = 0;
                            self.phase = Phase::RInit;
                        }
                    } else {
                        self.phase = Phase::RFetch;
                    }
                }
                Ok(())
            }
            Phase::Expand if matches!(ws.tail, Tail::Gens(_)) => {
                // A unit of its own: the shared storage goes from the generators to G's rows.
                tail_rows(&mut ws.tail);
                Ok(())
            }
            Phase::Expand => {
                // Row i of the packed lower triangle to row i of the T x T matrix (i from T - 1
                // down: each row moves up, over rows already moved or free). Only the lower
                // triangle is filled: tred2 reads no element above the diagonal before it
                // writes it (module docs).
                self.i -= 1;
                let i = self.i;
                let src = tri(i)..tri(i) + i + 1;
                match i.checked_sub(FLAT_ROWS) {
                    None => {
                        // Up to higher indices: row i (from tri(i) + i + 1 <= i T for i >= 1)
                        // lies below its destination; row 0 is in place.
                        let (lo, hi) = ws.flat.as_flattened_mut().split_at_mut(i * T);
                        if let (Some(s), Some(d)) = (lo.get(src), hi.get_mut(..i + 1)) {
                            for (d, &v) in d.iter_mut().zip(s) {
                                *d = v;
                            }
                        }
                    }
                    Some(r) => {
                        let (rows, flat) = (tail_rows(&mut ws.tail), ws.flat.as_flattened());
                        if let (Some(dst), Some(s)) = (rows.get_mut(r), flat.get(src)) {
                            for (d, &v) in dst.iter_mut().zip(s) {
                                *d = v;
                            }
                        }
                    }
                }
                if i == 0 {
                    let g = gram_of(&mut ws.flat, &mut ws.tail);
                    let mut tr = 0.0f32;
                    for k in 0..T {
                        tr += g.at(k, k);
                    }
                    if tr.is_nan() || tr <= 0.0 {
                        return Err(FisherError::NoSeparation);
                    }
                    // tred2 starts with d = the last row.
                    if let Some(last) = g.row(T - 1) {
                        ws.ed = *last;
                    }
                    self.i = T - 1;
                    self.phase = Phase::Tred;
                }
                Ok(())
            }
            Phase::Tred => {
                self.tred_unit(ws);
                Ok(())
            }
            Phase::TredAccum => {
                self.accum_unit(ws);
                Ok(())
            }
            Phase::TredFinish => {
                if let Some(last) = gram_of(&mut ws.flat, &mut ws.tail).row_mut(T - 1) {
                    ws.ed = *last;
                    *last = [0.0; T];
                    vset(last, T - 1, 1.0);
                }
                vset(&mut ws.ee, 0, 0.0);
                self.phase = Phase::QlStart;
                Ok(())
            }
            Phase::QlStart => {
                for k in 1..T {
                    let v = vget(&ws.ee, k);
                    vset(&mut ws.ee, k - 1, v);
                }
                vset(&mut ws.ee, T - 1, 0.0);
                self.ql_f = 0.0;
                self.ql_tst1 = 0.0;
                self.ql_l = 0;
                self.phase = Phase::QlFind;
                Ok(())
            }
            Phase::QlFind => {
                let l = self.ql_l;
                self.ql_tst1 = libm::fmaxf(
                    self.ql_tst1,
                    libm::fabsf(vget(&ws.ed, l)) + libm::fabsf(vget(&ws.ee, l)),
                );
                let mut m = l;
                while m < T {
                    if libm::fabsf(vget(&ws.ee, m)) <= f32::EPSILON * self.ql_tst1 {
                        break;
                    }
                    m += 1;
                }
                if m > l && m < T {
                    self.ql_m = m;
                    self.ql_iter = 0;
                    self.sub = 0;
                    self.phase = Phase::QlIter;
                } else {
                    self.ql_finish_eigenvalue(ws);
                }
                Ok(())
            }
            Phase::QlIter => self.ql_unit(ws),
            Phase::TopVector => {
                // u = column `top` of the eigenvectors; G is dead after this, and B is
                // regenerated (the projection pass) to give y = B u.
                let top = self.top;
                let u = &mut ws.ee;
                gram_of(&mut ws.flat, &mut ws.tail).for_rows(0, T, |t, row| {
                    vset(u, t, vget(row, top));
                });
                ws.y = [0.0; M];
                self.i = 0;
                self.j = 0;
                self.project = true;
                self.phase = Phase::RInit;
                Ok(())
            }
            Phase::PAccum => {
                // y_i += B[t][i] u_t: y_i = sum_t B[t][i] u_t summed in t order.
                let ut = vget(&ws.ee, self.t);
                for (y, &b) in ws.y.iter_mut().zip(ws.cen.iter()) {
                    *y += b * ut;
                }
                self.t += 1;
                self.j = 0;
                self.phase = if self.t >= T { Phase::Normalize } else { Phase::RFetch };
                Ok(())
            }
            Phase::Normalize => {
                let mut norm2 = 0.0f32;
                for &y in ws.y.iter() {
                    norm2 += y * y;
                }
                self.norm2 = norm2;
                if !norm2.is_finite() {
                    return Err(FisherError::NonFinite);
                }
                if norm2.is_nan() || norm2 <= 0.0 {
                    return Err(FisherError::NoSeparation);
                }
                // Sign: sum_t u_t > 0 (the successful mean projects above the failed one).
                let mut su = 0.0f32;
                for &u in ws.ee.iter() {
                    su += u;
                }
                let scale = if su < 0.0 { -1.0 } else { 1.0 } / libm::sqrtf(norm2);
                for v in ws.y.iter_mut() {
                    *v *= scale;
                }
                let (ns, nf, nn) = (self.ns as f32, self.nf as f32, n as f32);
                self.result.eigenvalue = (ns * ns + nf * nf) / (2.0 * nn * nn) * norm2;
                self.i = M;
                self.phase = Phase::Back;
                Ok(())
            }
            Phase::Back => {
                self.i -= 1;
                back_unit(&ws.packed, 0, M, &mut ws.y, self.i);
                if self.i == 0 {
                    if ws.y.iter().any(|v| !v.is_finite()) {
                        return Err(FisherError::NonFinite);
                    }
                    // All-zero w with a positive norm cannot happen (L is regular); keep
                    // exact zeros for the dropped muscles.
                    let active = self.result.active;
                    for (k, (w, &y)) in self.result.weights.iter_mut().zip(ws.y.iter()).enumerate()
                    {
                        *w = if active.contains(k) { y } else { 0.0 };
                    }
                    self.i = 0;
                    self.j = 0;
                    self.phase = Phase::XInit;
                }
                Ok(())
            }
            Phase::XFetch => {
                let j = self.j;
                if let Some(Some(g)) = gens_of(&mut ws.tail).get_mut(j) {
                    let h = g.step();
                    let v = dot(h, &self.result.weights);
                    vset(&mut ws.packed, X_BASE + j * T + self.t, v);
                }
                self.j += 1;
                if self.j >= n {
                    self.j = 0;
                    self.t += 1;
                    if self.t >= T {
                        self.t = 0;
                        self.phase = Phase::XMeans;
                    }
                }
                Ok(())
            }
            Phase::XMeans => {
                let t = self.t;
                let (mut s, mut f) = (0.0f32, 0.0f32);
                for k in 0..n {
                    let row = ws.x_row(k);
                    if k < ns {
                        s += vget(row, t);
                    } else {
                        f += vget(row, t);
                    }
                }
                let (ms, mf) = (s / ns as f32, f / self.nf as f32);
                vset(&mut ws.mxs, t, ms);
                vset(&mut ws.mxf, t, mf);
                vset(&mut ws.dx, t, ms - mf);
                self.t += 1;
                if self.t >= T {
                    self.i = 0;
                    self.j = 0;
                    self.phase = Phase::XScatter;
                }
                Ok(())
            }
            Phase::XScatter => {
                let (i, j) = (self.i, self.j);
                let mut s = 0.0f32;
                for k in 0..n {
                    let row = ws.x_row(k);
                    let mean = if k < ns { &ws.mxs } else { &ws.mxf };
                    s += (vget(row, i) - vget(mean, i)) * (vget(row, j) - vget(mean, j));
                }
                // S_x, lower triangle, packed at the start of the buffer (S_W and L are dead).
                vset(&mut ws.packed, tri(i) + j, s / n as f32);
                self.j += 1;
                if self.j > self.i {
                    self.j = 0;
                    self.i += 1;
                    if self.i >= T {
                        self.phase = Phase::XActive;
                    }
                }
                Ok(())
            }
            Phase::XActive => {
                let mut tr = 0.0f32;
                for k in 0..T {
                    tr += pget(&ws.packed, 0, k, k);
                }
                if !tr.is_finite() {
                    return Err(FisherError::NonFinite);
                }
                if tr.is_nan() || tr <= 0.0 {
                    return Err(FisherError::NoSeparation);
                }
                let floor = ACTIVE_VARIANCE_FLOOR * tr / T as f32;
                for (k, a) in ws.xactive.iter_mut().enumerate() {
                    *a = pget(&ws.packed, 0, k, k) > floor;
                    if !*a {
                        vset(&mut ws.dx, k, 0.0);
                    }
                }
                self.i = 0;
                self.phase = Phase::XScale;
                Ok(())
            }
            Phase::XScale => {
                let i = self.i;
                let ai = ws.xactive.get(i).copied().unwrap_or(false);
                let beta = self.config.discriminant_shrinkage;
                {
                    let row = prow_mut(&mut ws.packed, 0, i);
                    for (k, v) in row.iter_mut().enumerate() {
                        let ak = ws.xactive.get(k).copied().unwrap_or(false);
                        *v = if k == i {
                            if ai { *v * (1.0 + beta) } else { 1.0 }
                        } else if ai && ak {
                            *v
                        } else {
                            0.0
                        };
                    }
                }
                self.i += 1;
                if self.i >= T {
                    self.i = 0;
                    self.j = 0;
                    self.phase = Phase::XChol;
                }
                Ok(())
            }
            Phase::XChol => {
                chol_unit(&mut ws.packed, 0, self.i, self.j)?;
                self.j += 1;
                if self.j > self.i {
                    self.j = 0;
                    self.i += 1;
                    if self.i >= T {
                        // Forward and back substitution in ee (a copy of dx).
                        ws.ee = ws.dx;
                        self.i = 0;
                        self.phase = Phase::XForward;
                    }
                }
                Ok(())
            }
            Phase::XForward => {
                forward_unit(&ws.packed, 0, &mut ws.ee, self.i);
                self.i += 1;
                if self.i >= T {
                    self.i = T;
                    self.phase = Phase::XBack;
                }
                Ok(())
            }
            Phase::XBack => {
                self.i -= 1;
                back_unit(&ws.packed, 0, T, &mut ws.ee, self.i);
                if self.i == 0 {
                    self.phase = Phase::XNormalize;
                }
                Ok(())
            }
            Phase::XNormalize => {
                let q = dot(&ws.ee, &ws.dx);
                if !q.is_finite() {
                    return Err(FisherError::NonFinite);
                }
                if q.is_nan() || q <= 0.0 {
                    return Err(FisherError::NoSeparation);
                }
                let s = 1.0 / libm::sqrtf(q);
                for v in ws.ee.iter_mut() {
                    *v *= s;
                }
                self.j = 0;
                self.phase = Phase::Scores;
                Ok(())
            }
            Phase::Scores => {
                let z = dot(ws.x_row(self.j), &ws.ee);
                if !z.is_finite() {
                    return Err(FisherError::NonFinite);
                }
                vset(&mut self.result.scores, self.j, z);
                self.j += 1;
                if self.j >= n {
                    self.phase = Phase::Select;
                }
                Ok(())
            }
            Phase::Select => {
                let scores = &self.result.scores;
                let zs = scores.iter().take(ns).sum::<f32>() / ns as f32;
                let zf = scores.iter().skip(ns).take(self.nf).sum::<f32>() / self.nf as f32;
                let mut best = 0usize;
                let mut best_d = -1.0f32;
                for (k, &z) in scores.iter().take(ns).enumerate() {
                    let dist = libm::fabsf(z - zf);
                    if dist > best_d {
                        best = k;
                        best_d = dist;
                    }
                }
                self.result.success_mean = zs;
                self.result.failure_mean = zf;
                self.result.representative = best as u8;
                self.result.representative_distance = best_d;
                // Free the generators (they are large and belong to this map only).
                for g in gens_of(&mut ws.tail).iter_mut() {
                    *g = None;
                }
                self.phase = Phase::Done;
                Ok(())
            }
            Phase::Done => Ok(()),
        }
    }

    /// d[l] is an eigenvalue: record it, go to the next l (or pick the largest when done).
    fn ql_finish_eigenvalue(&mut self, ws: &mut FisherWorkspace<M>) {
        let l = self.ql_l;
        let v = vget(&ws.ed, l) + self.ql_f;
        vset(&mut ws.ed, l, v);
        vset(&mut ws.ee, l, 0.0);
        self.ql_l += 1;
        if self.ql_l >= T {
            // The largest eigenvalue (first index on ties).
            let mut top = 0usize;
            let mut best = f32::NEG_INFINITY;
            for (k, &d) in ws.ed.iter().enumerate() {
                if d > best {
                    best = d;
                    top = k;
                }
            }
            self.top = top;
            self.phase = Phase::TopVector;
        } else {
            self.phase = Phase::QlFind;
        }
    }

    /// One unit of tred2's Householder reduction, step i (T - 1 down to 1), split into a
    /// head (O(i)), the similarity transformation in chunks of [`EIG_CHUNK`] columns, a
    /// normalisation (O(i)) and the rank-2 update in chunks (JAMA's tred2, loop by loop).
    fn tred_unit(&mut self, ws: &mut FisherWorkspace<M>) {
        let i = self.i;
        let (mut v, d, e) = (gram_of(&mut ws.flat, &mut ws.tail), &mut ws.ed, &mut ws.ee);
        let mut step_done = false;
        match self.sub {
            0 => {
                let mut scale = 0.0f32;
                for dk in d.iter().take(i) {
                    scale += libm::fabsf(*dk);
                }
                if scale == 0.0 {
                    vset(e, i, vget(d, i - 1));
                    for j in 0..i {
                        vset(d, j, v.at(i - 1, j));
                        v.set(i, j, 0.0);
                        v.set(j, i, 0.0);
                    }
                    vset(d, i, 0.0);
                    step_done = true;
                } else {
                    let mut h = 0.0f32;
                    for dk in d.iter_mut().take(i) {
                        *dk /= scale;
                        h += *dk * *dk;
                    }
                    let f = vget(d, i - 1);
                    let mut g = libm::sqrtf(h);
                    if f > 0.0 {
                        g = -g;
                    }
                    vset(e, i, scale * g);
                    h -= f * g;
                    vset(d, i - 1, f - g);
                    for ej in e.iter_mut().take(i) {
                        *ej = 0.0;
                    }
                    self.eig.h = h;
                    self.j = 0;
                    self.sub = 1;
                }
            }
            1 => {
                let end = (self.j + EIG_CHUNK).min(i);
                for j in self.j..end {
                    let f = vget(d, j);
                    v.set(j, i, f);
                    let mut g = vget(e, j) + v.at(j, j) * f;
                    v.for_rows(j + 1, i, |k, row| {
                        let vkj = vget(row, j);
                        g += vkj * vget(d, k);
                        let ek = vget(e, k);
                        vset(e, k, ek + vkj * f);
                    });
                    vset(e, j, g);
                }
                self.j = end;
                if self.j >= i {
                    self.sub = 2;
                }
            }
            2 => {
                let h = self.eig.h;
                let mut f = 0.0f32;
                for (ej, dj) in e.iter_mut().zip(d.iter()).take(i) {
                    *ej /= h;
                    f += *ej * dj;
                }
                let hh = f / (h + h);
                for (ej, dj) in e.iter_mut().zip(d.iter()).take(i) {
                    *ej -= hh * dj;
                }
                self.j = 0;
                self.sub = 3;
            }
            _ => {
                let end = (self.j + EIG_CHUNK).min(i);
                for j in self.j..end {
                    let f = vget(d, j);
                    let g = vget(e, j);
                    v.for_rows(j, i, |k, row| {
                        let x = vget(row, j) - (f * vget(e, k) + g * vget(d, k));
                        vset(row, j, x);
                    });
                    vset(d, j, v.at(i - 1, j));
                    v.set(i, j, 0.0);
                }
                self.j = end;
                if self.j >= i {
                    vset(d, i, self.eig.h);
                    step_done = true;
                }
            }
        }
        if step_done {
            self.sub = 0;
            if self.i <= 1 {
                self.i = 0;
                self.phase = Phase::TredAccum;
            } else {
                self.i -= 1;
            }
        }
    }

    /// One unit of tred2's accumulation of the transformations, step i (0 to T - 2): head,
    /// columns in chunks of [`EIG_CHUNK`], tail.
    fn accum_unit(&mut self, ws: &mut FisherWorkspace<M>) {
        let i = self.i;
        let (mut v, d) = (gram_of(&mut ws.flat, &mut ws.tail), &mut ws.ed);
        match self.sub {
            0 => {
                let vii = v.at(i, i);
                v.set(T - 1, i, vii);
                v.set(i, i, 1.0);
                let h = vget(d, i + 1);
                if h != 0.0 {
                    v.for_rows(0, i + 1, |k, row| vset(d, k, vget(row, i + 1) / h));
                    self.j = 0;
                    self.sub = 1;
                } else {
                    self.sub = 2;
                }
            }
            1 => {
                let end = (self.j + EIG_CHUNK).min(i + 1);
                for j in self.j..end {
                    let mut g = 0.0f32;
                    v.for_rows(0, i + 1, |_, row| g += vget(row, i + 1) * vget(row, j));
                    v.for_rows(0, i + 1, |k, row| {
                        let x = vget(row, j) - g * vget(d, k);
                        vset(row, j, x);
                    });
                }
                self.j = end;
                if self.j > i {
                    self.sub = 2;
                }
            }
            _ => {
                v.for_rows(0, i + 1, |_, row| vset(row, i + 1, 0.0));
                self.sub = 0;
                self.i += 1;
                if self.i >= T - 1 {
                    self.phase = Phase::TredFinish;
                }
            }
        }
    }

    /// One unit of an implicit QL iteration of tql2 on rows l..=m: the shift (O(T)), or up to
    /// [`EIG_CHUNK`] / 2 Givens rotations (each rotating two eigenvector columns), the last
    /// of which closes the iteration and tests convergence.
    fn ql_unit(&mut self, ws: &mut FisherWorkspace<M>) -> Result<(), FisherError> {
        let (l, m) = (self.ql_l, self.ql_m);
        let (mut v, d, e) = (gram_of(&mut ws.flat, &mut ws.tail), &mut ws.ed, &mut ws.ee);
        if self.sub == 0 {
            self.ql_iter += 1;
            if self.ql_iter > QL_MAX_ITERATIONS {
                return Err(FisherError::NoConvergence);
            }
            // Implicit shift.
            let g = vget(d, l);
            let el = vget(e, l);
            let p = (vget(d, l + 1) - g) / (2.0 * el);
            let mut r = libm::hypotf(p, 1.0);
            if p < 0.0 {
                r = -r;
            }
            vset(d, l, el / (p + r));
            vset(d, l + 1, el * (p + r));
            let h = g - vget(d, l);
            for di in d.iter_mut().skip(l + 2) {
                *di -= h;
            }
            self.ql_f += h;
            self.eig = EigScalars {
                h: 0.0,
                p: vget(d, m),
                c: 1.0,
                c2: 1.0,
                c3: 1.0,
                s: 0.0,
                s2: 0.0,
                el1: vget(e, l + 1),
                dl1: vget(d, l + 1),
                rot: m,
            };
            self.sub = 1;
            return Ok(());
        }
        let q = &mut self.eig;
        let mut n_rot = 0usize;
        while q.rot > l && n_rot < QL_ROTATIONS {
            q.rot -= 1;
            n_rot += 1;
            let i = q.rot;
            q.c3 = q.c2;
            q.c2 = q.c;
            q.s2 = q.s;
            let ei = vget(e, i);
            let g = q.c * ei;
            let h = q.c * q.p;
            let r = libm::hypotf(q.p, ei);
            vset(e, i + 1, q.s * r);
            q.s = ei / r;
            q.c = q.p / r;
            let di = vget(d, i);
            q.p = q.c * di - q.s * g;
            vset(d, i + 1, h + q.s * (q.c * g + q.s * di));
            let (s, c) = (q.s, q.c);
            v.for_rows(0, T, |_, row| {
                if let (Some(&a), Some(&b)) = (row.get(i), row.get(i + 1)) {
                    vset(row, i + 1, s * a + c * b);
                    vset(row, i, c * a - s * b);
                }
            });
        }
        if q.rot == l {
            let p = -q.s * q.s2 * q.c3 * q.el1 * vget(e, l) / q.dl1;
            vset(e, l, q.s * p);
            vset(d, l, q.c * p);
            if !(p.is_finite() && self.ql_f.is_finite() && vget(d, l).is_finite()) {
                return Err(FisherError::NonFinite);
            }
            self.sub = 0;
            if libm::fabsf(vget(&ws.ee, l)) <= f32::EPSILON * self.ql_tst1 {
                self.ql_finish_eigenvalue(ws);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
pub(crate) mod tests {
    use super::*;
    use crate::command::GeneratorSnapshot;
    use crate::memory::{Departure, Direction, Outcome};
    use crate::rng::{open_unit_f32, rng_from_seed};

    /// A trial whose window starts at a random generator state (random rng state and
    /// commands).
    pub(crate) fn random_trial<const M: usize>(seed: u64, outcome: Outcome) -> Trial<M> {
        let mut rng = rng_from_seed(seed);
        let mut commands = [0.0f32; M];
        for c in commands.iter_mut() {
            *c = open_unit_f32(&mut rng) * 0.6;
        }
        let mut rng_state = [0u8; 16];
        for (k, b) in rng_state.iter_mut().enumerate() {
            *b = (open_unit_f32(&mut rng) * 255.0) as u8 ^ k as u8;
        }
        Trial {
            snapshot: GeneratorSnapshot { rng_state, commands, phase: 0 },
            replay_offset: (seed % 10) as u8,
            window_start_step: 1000 + seed,
            departure: Departure { tick: seed, from: 0, to: 1, direction: Direction::Next },
            outcome,
        }
    }

    /// Runs a map to completion with a budget per call; returns it and the largest call.
    pub(crate) fn run<const M: usize>(
        params: DriftParams,
        config: FisherConfig,
        s: &[Trial<M>],
        f: &[Trial<M>],
        budget: u32,
    ) -> (Result<FisherMap<M>, FisherError>, u32, u32) {
        let mut ws = Box::new(FisherWorkspace::<M>::new());
        let mut map = match FisherWeightMap::begin(params, config, s, f) {
            Ok(m) => m,
            Err(e) => return (Err(e), 0, 0),
        };
        let mut max = 0;
        let mut calls = 0;
        loop {
            match map.work(&mut ws, s, f, budget) {
                Ok(p) => {
                    calls += 1;
                    max = max.max(p.spent_ops);
                    if p.done {
                        return (Ok(*map.result().unwrap()), max, calls);
                    }
                }
                Err(e) => return (Err(e), max, calls),
            }
        }
    }

    #[test]
    fn lockstep_matches_trial_replay() {
        let t: Trial<16> = random_trial(7, Outcome::Success);
        let mut a = t.replay(DriftParams::PAPER).unwrap();
        let mut b = start_generator(&t, DriftParams::PAPER).unwrap();
        for _ in 0..t.replay_offset {
            b.step();
        }
        for _ in 0..TRIAL_LEN {
            assert_eq!(a.next_column().unwrap(), b.step());
        }
    }

    #[test]
    fn rejects_bad_inputs() {
        let p = DriftParams::PAPER;
        let s: Vec<Trial<8>> = (0..2).map(|k| random_trial(k, Outcome::Success)).collect();
        let f: Vec<Trial<8>> = (10..12).map(|k| random_trial(k, Outcome::Failure)).collect();
        let c = FisherConfig::default();
        assert_eq!(
            FisherWeightMap::begin(p, c, &s[..1], &f[..1]).err(),
            Some(FisherError::TooFewTrials)
        );
        assert_eq!(FisherWeightMap::begin(p, c, &s, &[]).err(), Some(FisherError::TooFewTrials));
        let bad = FisherConfig { shrinkage: 0.0, ..c };
        assert_eq!(FisherWeightMap::begin(p, bad, &s, &f).err(), Some(FisherError::BadConfig));
        let many: Vec<Trial<8>> = (0..FISHER_TRIALS_PER_CLASS as u64 + 1)
            .map(|k| random_trial(k, Outcome::Success))
            .collect();
        assert_eq!(FisherWeightMap::begin(p, c, &many, &f).err(), Some(FisherError::TooManyTrials));
        // Changed inputs between calls.
        let mut ws = Box::new(FisherWorkspace::<8>::new());
        let mut m = FisherWeightMap::begin(p, c, &s, &f).unwrap();
        m.work(&mut ws, &s, &f, 100).unwrap();
        assert_eq!(m.work(&mut ws, &f, &s, 100), Err(FisherError::InputsChanged));
        assert_eq!(m.work(&mut ws, &s, &f, 100), Err(FisherError::InputsChanged));
    }

    #[test]
    fn identical_classes_have_no_separation() {
        let p = DriftParams::PAPER;
        let s: Vec<Trial<8>> = (0..3).map(|k| random_trial(k, Outcome::Success)).collect();
        let (r, _, _) = run(p, FisherConfig::default(), &s, &s, 50_000);
        assert_eq!(r.err(), Some(FisherError::NoSeparation));
    }

    #[test]
    fn never_active_muscles_are_dropped() {
        // drift 1 clips everything at 0 within a step or two; muscles that start at 0 stay
        // there (only the rng differs), so the trials' commands are all 0: no active muscle.
        let p = DriftParams { drift: 1.0, sigma: 0.01, ..DriftParams::PAPER };
        let mut s: Vec<Trial<8>> = (0..3).map(|k| random_trial(k, Outcome::Success)).collect();
        let mut f: Vec<Trial<8>> = (10..13).map(|k| random_trial(k, Outcome::Failure)).collect();
        for t in s.iter_mut().chain(f.iter_mut()) {
            t.snapshot.commands = [0.0; 8];
        }
        let (r, _, _) = run(p, FisherConfig::default(), &s, &f, 50_000);
        assert_eq!(r.err(), Some(FisherError::NoActiveMuscles));
    }

    #[test]
    fn slices_are_bounded() {
        let p = DriftParams::PAPER;
        let s: Vec<Trial<24>> = (0..5).map(|k| random_trial(k, Outcome::Success)).collect();
        let f: Vec<Trial<24>> = (10..15).map(|k| random_trial(k, Outcome::Failure)).collect();
        let budget = 5_000;
        let (r, max, calls) = run(p, FisherConfig::default(), &s, &f, budget);
        let r = r.unwrap();
        // The first call pays for `begin` too; a unit runs after the first only if it fits.
        let setup = 10 + begin_ops(24, 10);
        assert!(max <= budget.max(setup + max_unit_ops::<24>()), "{max}");
        assert!(calls > 10);
        // One unit per call: no charge exceeds max_unit_ops.
        let (r_one, max_one, _) = run(p, FisherConfig::default(), &s, &f, 1);
        assert!(max_one <= setup + max_unit_ops::<24>(), "{max_one}");
        assert_eq!(r_one.unwrap().weights.map(f32::to_bits), r.weights.map(f32::to_bits));
        // The same map in one call.
        let (r1, _, _) = run(p, FisherConfig::default(), &s, &f, u32::MAX);
        assert_eq!(r1.unwrap().weights.map(f32::to_bits), r.weights.map(f32::to_bits));
        assert!(r.success_mean > r.failure_mean);
        assert!(r.eigenvalue > 0.0);
    }

    /// A memory fed by a constructed theta path between A (0 deg) and B (80 deg): departures
    /// from A towards B that either reach B (success) or come back (failure), with the
    /// paper's random walk as the commands.
    pub(crate) fn recorded_memory<const M: usize>(
        seed: u64,
        rounds: usize,
    ) -> (crate::memory::TransitionMemory<M>, crate::states::StableStates) {
        use crate::density::LearningConfig;
        use crate::states::{Region, StableStates};
        let cfg = LearningConfig::default();
        let mut st = StableStates::new(&cfg);
        let r = |p: f32, l: f32, u: f32| Region {
            peak_rad: p.to_radians(),
            lower_rad: l.to_radians(),
            upper_rad: u.to_radians(),
            weight: 0.4,
        };
        st.set_regions(&[r(0.5, 0.0, 10.0), r(80.0, 70.0, 90.0), r(200.0, 150.0, 250.0)]).unwrap();
        let mut mem = crate::memory::TransitionMemory::<M>::new(&cfg);
        let mut g = RandomWalkDrift::<M>::new(DriftParams::PAPER, seed).unwrap();
        let mut rng = rng_from_seed(seed ^ 0x55);
        let mut tick = 0u64;
        let mut run = |deg: f32, n: usize, mem: &mut crate::memory::TransitionMemory<M>| {
            for _ in 0..n {
                tick += 1;
                mem.observe(tick, deg.to_radians(), &st, &g);
                g.step();
            }
        };
        for _ in 0..rounds {
            run(5.0, 70, &mut mem);
            run(40.0, 8, &mut mem);
            if open_unit_f32(&mut rng) < 0.5 {
                run(80.0, 70, &mut mem);
                run(40.0, 8, &mut mem);
            }
        }
        run(5.0, 70, &mut mem);
        (mem, st)
    }

    /// Eq. 10-12 solved densely in f64 with nalgebra, straight from the H matrices (eq. 11 as
    /// written, with the mean of all trials), with the regularisation of the module docs.
    /// Returns (w, lambda).
    fn dense_reference<const M: usize>(
        params: DriftParams,
        config: FisherConfig,
        s: &[Trial<M>],
        f: &[Trial<M>],
    ) -> (Vec<f64>, f64) {
        use nalgebra::{DMatrix, DVector, SymmetricEigen};
        let h = |t: &Trial<M>| {
            let mut r = t.replay(params).unwrap();
            let mut m = DMatrix::<f64>::zeros(M, T);
            for c in 0..T {
                let col = r.next_column().unwrap();
                for i in 0..M {
                    m[(i, c)] = col[i] as f64;
                }
            }
            m
        };
        let hs: Vec<_> = s.iter().map(h).collect();
        let hf: Vec<_> = f.iter().map(h).collect();
        let (ns, nf) = (hs.len() as f64, hf.len() as f64);
        let n = ns + nf;
        let mean =
            |v: &[DMatrix<f64>]| v.iter().fold(DMatrix::zeros(M, T), |a, b| a + b) / v.len() as f64;
        let (ms, mf) = (mean(&hs), mean(&hf));
        let mall = (&ms * ns + &mf * nf) / n;
        let mut sw = DMatrix::<f64>::zeros(M, M);
        for x in &hs {
            let c = x - &ms;
            sw += &c * c.transpose();
        }
        for x in &hf {
            let c = x - &mf;
            sw += &c * c.transpose();
        }
        sw /= n;
        let (a, b) = (&ms - &mall, &mf - &mall);
        let sb = (&a * a.transpose() + &b * b.transpose()) * 0.5;
        let tr = sw.trace();
        let act: Vec<usize> =
            (0..M).filter(|&i| sw[(i, i)] > ACTIVE_VARIANCE_FLOOR as f64 * tr / M as f64).collect();
        let k = act.len();
        let mut swa = DMatrix::<f64>::from_fn(k, k, |i, j| sw[(act[i], act[j])]);
        for i in 0..k {
            swa[(i, i)] *= 1.0 + config.shrinkage as f64;
        }
        let sba = DMatrix::<f64>::from_fn(k, k, |i, j| sb[(act[i], act[j])]);
        let l = swa.clone().cholesky().unwrap();
        let linv = l.l().try_inverse().unwrap();
        let c = &linv * &sba * linv.transpose();
        let c = (&c + c.transpose()) * 0.5;
        let eig = SymmetricEigen::new(c);
        let top = eig.eigenvalues.imax();
        let y: DVector<f64> = eig.eigenvectors.column(top).into_owned();
        let mut wa = linv.transpose() * y;
        let q = (wa.transpose() * &swa * &wa)[(0, 0)];
        wa /= q.sqrt();
        let mut w = vec![0.0f64; M];
        for (i, &ai) in act.iter().enumerate() {
            w[ai] = wa[i];
        }
        // Sign: sum_t (D' w)_t > 0.
        let d = &ms - &mf;
        let wv = DVector::from_vec(w.clone());
        if (d.transpose() * wv).sum() < 0.0 {
            w.iter_mut().for_each(|x| *x = -*x);
        }
        (w, eig.eigenvalues[top])
    }

    fn compare<const M: usize>(
        name: &str,
        params: DriftParams,
        config: FisherConfig,
        s: &[Trial<M>],
        f: &[Trial<M>],
    ) -> (f64, f64) {
        let (r, _, _) = run(params, config, s, f, 200_000);
        let r = r.unwrap();
        let (w, lambda) = dense_reference(params, config, s, f);
        let num: f64 = r.weights.iter().zip(&w).map(|(&a, &b)| (a as f64 - b).powi(2)).sum();
        let den: f64 = w.iter().map(|b| b * b).sum();
        let rel_w = (num / den).sqrt();
        let rel_l = (r.eigenvalue as f64 - lambda).abs() / lambda;
        std::println!(
            "{name}: |w - w_ref| / |w_ref| = {rel_w:.2e}, lambda {lambda:.4e} rel {rel_l:.2e}"
        );
        assert!(rel_w < 1e-3, "{name}: w relative error {rel_w}");
        assert!(rel_l < 1e-3, "{name}: lambda relative error {rel_l}");
        (rel_w, rel_l)
    }

    /// The issue's check: w against an independent dense solver, to 1e-3 relative.
    #[test]
    fn matches_dense_solver_on_random_well_conditioned_data() {
        // Few muscles, many columns: S_W is well conditioned even with the least shrinkage.
        let p = DriftParams { drift: 0.0, sigma: 0.3, ..DriftParams::PAPER };
        let c = FisherConfig { shrinkage: MIN_SHRINKAGE, ..FisherConfig::default() };
        let s: Vec<Trial<12>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
        let f: Vec<Trial<12>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
        compare("M=12, 16+16 random", p, c, &s, &f);
        // The full size, random starts, default regularisation.
        let s: Vec<Trial<146>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
        let f: Vec<Trial<146>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
        compare("M=146, 16+16 random", DriftParams::PAPER, FisherConfig::default(), &s, &f);
        // Unequal classes.
        compare(
            "M=146, 5+11 random",
            DriftParams::PAPER,
            FisherConfig::default(),
            &s[..5],
            &f[..11],
        );
    }

    #[test]
    fn matches_dense_solver_on_recorded_trials() {
        let (mem, _) = recorded_memory::<146>(3, 40);
        let s = mem.trials(0, Direction::Next, Outcome::Success);
        let f = mem.trials(0, Direction::Next, Outcome::Failure);
        assert!(s.len() >= 4 && f.len() >= 4, "{} {}", s.len(), f.len());
        compare("M=146, recorded AtoB", DriftParams::PAPER, FisherConfig::default(), s, f);
    }

    /// FNV-1a over every bit of a map (weights, lambda, mask, counts, scores, means,
    /// representative and its distance).
    fn map_digest<const M: usize>(h: &mut u64, r: &FisherMap<M>) {
        let mut eat = |x: u32| {
            for b in x.to_le_bytes() {
                *h = (*h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        r.weights.iter().for_each(|w| eat(w.to_bits()));
        eat(r.eigenvalue.to_bits());
        (0..M).for_each(|i| eat(r.active.contains(i) as u32));
        eat(r.successes as u32 | (r.failures as u32) << 8 | (r.representative as u32) << 16);
        r.scores.iter().for_each(|z| eat(z.to_bits()));
        eat(r.failure_mean.to_bits());
        eat(r.success_mean.to_bits());
        eat(r.representative_distance.to_bits());
    }

    fn map_bits<const M: usize>(r: &FisherMap<M>) -> u64 {
        let mut h = 0;
        map_digest(&mut h, r);
        h
    }

    /// Issue 14 (the Fisher workspace's RAM): the maps are those of the workspace before it
    /// (every buffer its own, B kept whole), bit for bit: a digest of the maps of the dense
    /// solver tests, of unequal and tiny classes and of the recorded trials, at several
    /// budgets per call, pinned from the code before the change.
    #[test]
    fn maps_are_bit_identical_to_the_full_workspace() {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let p = DriftParams { drift: 0.0, sigma: 0.3, ..DriftParams::PAPER };
        let c = FisherConfig { shrinkage: MIN_SHRINKAGE, ..FisherConfig::default() };
        let s: Vec<Trial<12>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
        let f: Vec<Trial<12>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
        for budget in [1, 3_000, u32::MAX] {
            map_digest(&mut h, &run(p, c, &s, &f, budget).0.unwrap());
        }
        map_digest(&mut h, &run(p, c, &s[..1], &f[..2], 7_000).0.unwrap());
        let d = FisherConfig::default();
        let s: Vec<Trial<146>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
        let f: Vec<Trial<146>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
        map_digest(&mut h, &run(DriftParams::PAPER, d, &s, &f, 20_000).0.unwrap());
        map_digest(&mut h, &run(DriftParams::PAPER, d, &s[..5], &f[..11], 2_000).0.unwrap());
        map_digest(&mut h, &run(DriftParams::PAPER, d, &s[..2], &f[..1], u32::MAX).0.unwrap());
        let (mem, _) = recorded_memory::<146>(3, 40);
        let s = mem.trials(0, Direction::Next, Outcome::Success);
        let f = mem.trials(0, Direction::Next, Outcome::Failure);
        map_digest(&mut h, &run(DriftParams::PAPER, d, s, f, 4_000).0.unwrap());
        std::println!("Fisher maps digest: {h:016x}");
        // The same map in a workspace whose shared storage holds NaN everywhere (no element
        // is read before it is written, in particular none of G above its diagonal).
        let mut ws = Box::new(FisherWorkspace::<146>::new());
        ws.packed.fill(f32::NAN);
        ws.flat.as_flattened_mut().fill(f32::NAN);
        ws.tail = Tail::Rows([[f32::NAN; T]; TAIL_ROWS]);
        ws.cen.fill(f32::NAN);
        ws.ee.fill(f32::NAN);
        let mut map = FisherWeightMap::begin(DriftParams::PAPER, d, s, f).unwrap();
        while !map.work(&mut ws, s, f, 4_000).unwrap().done {}
        let direct = run(DriftParams::PAPER, d, s, f, u32::MAX).0.unwrap();
        assert_eq!(map_bits(map.result().unwrap()), map_bits(&direct));
        assert_eq!(h, 0x42d6_3046_3330_c1ee);
    }

    #[test]
    fn workspace_size_at_146_muscles() {
        let size = core::mem::size_of::<FisherWorkspace<146>>();
        std::println!(
            "FisherWorkspace<146>: {size} bytes, FisherWeightMap<146>: {} bytes",
            core::mem::size_of::<FisherWeightMap<146>>()
        );
        assert_eq!(size, 103_308);
        std::println!(
            "flat rows {FLAT_ROWS}, G rows shared with the generators {TAIL_ROWS}, B columns \
             per Gram pass {} ({} passes); max_unit_ops::<146>() = {}",
            gram_block::<146>(),
            gram_passes::<146>(),
            max_unit_ops::<146>()
        );
    }
}
