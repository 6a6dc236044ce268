//! [`FisherWorkspace`]: the large buffers of a Fisher computation, and the storage that
//! buffers never live at once share (module docs of [`super`], "Work and memory").

use super::T;
use super::packed::{tri, vget, vset};
use crate::command::RandomWalkDrift;
use crate::config::FISHER_MAX_TRIALS;

/// Most muscles a [`FisherWorkspace`] takes ([`crate::config::MUSCLES`]): its packed buffer is
/// sized for them, because an array length cannot be an expression of the const generic M on
/// stable Rust.
pub const FISHER_MAX_MUSCLES: usize = crate::config::MUSCLES;

/// Floats of the workspace's packed buffer: the lower triangle of S_W / L (M (M + 1) / 2 for
/// M up to [`FISHER_MAX_MUSCLES`]), and later, when S_W and L are dead, the lower triangle of
/// S_x (T (T + 1) / 2) followed by x = H' w ([`FISHER_MAX_TRIALS`] rows of T).
pub const PACKED_FLOATS: usize = {
    let sw = FISHER_MAX_MUSCLES * (FISHER_MAX_MUSCLES + 1) / 2;
    let sx = T * (T + 1) / 2 + FISHER_MAX_TRIALS * T;
    if sw > sx { sw } else { sx }
};

/// Start of x = H' w in the packed buffer (after the lower triangle of S_x).
pub(super) const X_BASE: usize = T * (T + 1) / 2;

/// Columns of B held at once by a Gram pass at [`FISHER_MAX_MUSCLES`] muscles (module docs,
/// step 3): G = B'B is built in ceil(T / 26) = 4 passes, each regenerating the trials in
/// lock-step and keeping 26 columns of B (15 KB at M = 146) beside the lower triangle of G.
/// Smaller M fit more columns in the same storage ([`gram_block`]: one pass at M <= 38).
pub const GRAM_BLOCK: usize = 26;

/// Floats of the lower triangle of G (T x T) packed row by row, at the start of the flat
/// storage during the Gram passes.
pub(super) const GRAM_LOWER: usize = tri(T);

/// Rows of T floats of the workspace's flat storage: the lower triangle of G and
/// [`GRAM_BLOCK`] columns of B of [`FISHER_MAX_MUSCLES`] floats (Gram passes), then the first
/// `FLAT_ROWS` rows of G / its eigenvectors (89 of 101 at M = 146).
pub(super) const FLAT_ROWS: usize = {
    let rows = (GRAM_LOWER + GRAM_BLOCK * FISHER_MAX_MUSCLES).div_ceil(T);
    if rows < T { rows } else { T }
};

/// Rows of G / its eigenvectors that do not fit the flat storage: they share their storage
/// with the lock-step generators (12 at M = 146), which are dead between the Gram passes and
/// the projection pass.
pub(super) const TAIL_ROWS: usize = {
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
pub(super) enum Tail<const M: usize> {
    Gens([Option<RandomWalkDrift<M>>; FISHER_MAX_TRIALS]),
    Rows([[f32; T]; TAIL_ROWS]),
}

impl<const M: usize> Tail<M> {
    /// Whether it holds G's rows (switching to the generators is then a unit of its own).
    pub(super) fn holds_rows(&self) -> bool {
        matches!(self, Self::Rows(_))
    }

    /// The generators (switching the storage to them, all `None`, if it held G's rows).
    pub(super) fn gens(&mut self) -> &mut [Option<RandomWalkDrift<M>>; FISHER_MAX_TRIALS] {
        loop {
            match self {
                Self::Gens(g) => return g,
                Self::Rows(_) => *self = Self::Gens([const { None }; FISHER_MAX_TRIALS]),
            }
        }
    }

    /// G's last rows (switching the storage to them, zeroed, if it held the generators).
    pub(super) fn rows(&mut self) -> &mut [[f32; T]; TAIL_ROWS] {
        loop {
            match self {
                Self::Rows(r) => return r,
                Self::Gens(_) => *self = Self::Rows([[0.0; T]; TAIL_ROWS]),
            }
        }
    }
}

/// The T x T matrix (G, then tred2's transformations, then the eigenvectors), row by row
/// over its two parts: the first [`FLAT_ROWS`] in the flat storage, the others in the tail.
pub(super) struct Matrix<'a> {
    head: &'a mut [[f32; T]; FLAT_ROWS],
    rest: &'a mut [[f32; T]; TAIL_ROWS],
}

impl Matrix<'_> {
    pub(super) fn row(&self, k: usize) -> Option<&[f32; T]> {
        match k.checked_sub(FLAT_ROWS) {
            None => self.head.get(k),
            Some(r) => self.rest.get(r),
        }
    }

    pub(super) fn row_mut(&mut self, k: usize) -> Option<&mut [f32; T]> {
        match k.checked_sub(FLAT_ROWS) {
            None => self.head.get_mut(k),
            Some(r) => self.rest.get_mut(r),
        }
    }

    /// Element (i, j), 0 outside.
    pub(super) fn at(&self, i: usize, j: usize) -> f32 {
        self.row(i).map_or(0.0, |r| vget(r, j))
    }

    pub(super) fn set(&mut self, i: usize, j: usize, v: f32) {
        if let Some(r) = self.row_mut(i) {
            vset(r, j, v);
        }
    }

    /// `f(k, row k)` for k in `a..b`, in increasing k (one loop per part).
    pub(super) fn for_rows(&mut self, a: usize, b: usize, mut f: impl FnMut(usize, &mut [f32; T])) {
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

/// The T x T matrix over the flat storage and the tail (switched to rows if it held the
/// generators).
pub(super) fn matrix<'a, const M: usize>(
    flat: &'a mut [[f32; T]; FLAT_ROWS],
    tail: &'a mut Tail<M>,
) -> Matrix<'a> {
    Matrix { head: flat, rest: tail.rows() }
}

/// The column of D, then of B, being regenerated: slot k of the block of B in the flat
/// storage (a Gram pass, t in its block), or `cen`.
pub(super) fn column<'a, const M: usize>(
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

/// The large buffers of a Fisher computation (module docs: 103,308 B at M = 146). Keep it
/// in a `static` or a `Box`; [`new`](Self::new) is `const` so that a `static` needs no stack.
#[derive(Clone, Debug)]
pub struct FisherWorkspace<const M: usize> {
    /// S_W, then L (packed lower triangle); later S_x and its Cholesky, and x = H' w.
    pub(super) packed: [f32; PACKED_FLOATS],
    /// Gram passes: the lower triangle of G (packed, [`GRAM_LOWER`] floats) and a block of
    /// [`gram_block`] columns of B (M floats each) after it; then the first rows of G and of
    /// its eigenvectors.
    pub(super) flat: [[f32; T]; FLAT_ROWS],
    /// The generators, or the last rows of G and of its eigenvectors.
    pub(super) tail: Tail<M>,
    pub(super) mean_s: [f32; M],
    pub(super) mean_f: [f32; M],
    /// The centred column (scatter pass), or the column of D, then of B, being regenerated
    /// (Gram passes outside the block, projection pass).
    pub(super) cen: [f32; M],
    /// y (accumulated over the projection pass), then w.
    pub(super) y: [f32; M],
    /// tred2's and tql2's diagonal d (then the eigenvalues).
    pub(super) ed: [f32; T],
    /// tql2's off-diagonal, then u (the top eigenvector), then the discriminant's solution.
    pub(super) ee: [f32; T],
    /// xbar_s - xbar_f, then the forward solution, then a.
    pub(super) dx: [f32; T],
    pub(super) mxs: [f32; T],
    pub(super) mxf: [f32; T],
    pub(super) xactive: [bool; T],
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
    pub(super) fn x_row(&self, j: usize) -> &[f32] {
        self.packed.get(X_BASE + j * T..X_BASE + (j + 1) * T).unwrap_or(&[])
    }
}

impl<const M: usize> Default for FisherWorkspace<M> {
    fn default() -> Self {
        Self::new()
    }
}
