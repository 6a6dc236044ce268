//! The resumable Cholesky factorisation of a packed lower triangle (S_W,reg, then S_x,reg:
//! module docs of [`super`], steps 2, 3 and 5), one element per unit, and the rows of the
//! forward and back substitutions with its factor L.

use super::FisherError;
use super::cost::{max_of, ops};
use super::packed::{dot, pget, prow, prow_mut, tri, vget, vset};

/// An in-place Cholesky-Banachiewicz factorisation of an n x n packed lower triangle in
/// progress: element (i, j <= i) is the next, row by row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Cholesky {
    i: usize,
    j: usize,
}

impl Cholesky {
    /// Element (0, 0) next.
    pub(super) const START: Self = Self { i: 0, j: 0 };

    /// The charge of the next element of an n x n factor (j multiply-adds, or i for the
    /// diagonal, with a square root); `then`: instructions the caller runs after the last
    /// element, in its unit.
    pub(super) const fn ops(&self, n: usize, then: usize) -> u32 {
        let (i, j) = (self.i, self.j);
        let e = if i == j { 215 + 3 * i } else { 195 + 4 * j + j / 2 };
        ops(e + if i == j && i + 1 >= n { then } else { 0 })
    }

    /// The largest charge of an element of an n x n factor (its last diagonal or last
    /// off-diagonal element).
    pub(super) const fn max_ops(n: usize, then: usize) -> u32 {
        let diagonal = Self { i: n - 1, j: n - 1 };
        let off = Self { i: n - 1, j: n.saturating_sub(2) };
        max_of(&[diagonal.ops(n, then), off.ops(n, then)])
    }

    /// Factors the next element of the n x n triangle `a`; `Ok(true)` when L is complete.
    pub(super) fn step(&mut self, a: &mut [f32], n: usize) -> Result<bool, FisherError> {
        element(a, self.i, self.j)?;
        self.j += 1;
        if self.j > self.i {
            self.j = 0;
            self.i += 1;
        }
        Ok(self.i >= n)
    }
}

/// Element (i, j <= i) of the factorisation.
fn element(a: &mut [f32], i: usize, j: usize) -> Result<(), FisherError> {
    if i == j {
        return diagonal(a, i);
    }
    // Rows j < i lie before row i: split there.
    let Some((lo, hi)) = a.split_at_mut_checked(tri(i)) else { return Ok(()) };
    let ri = hi.get_mut(..i + 1).unwrap_or(&mut []);
    let rj = lo.get(tri(j)..tri(j) + j + 1).unwrap_or(&[]);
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

/// The diagonal element of row i.
fn diagonal(a: &mut [f32], i: usize) -> Result<(), FisherError> {
    let row = prow_mut(a, i);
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

/// Row i of the forward substitution L b = b (in place, rows < i done), L packed.
pub(super) fn forward_row(l: &[f32], b: &mut [f32], i: usize) {
    let row = prow(l, i);
    let Some((head, tail)) = b.split_at_mut_checked(i) else { return };
    if let Some(bi) = tail.first_mut() {
        let s = *bi - dot(row.get(..i).unwrap_or(&[]), head);
        *bi = s / vget(row, i);
    }
}

/// The charge of row i of a forward substitution (i multiply-adds).
pub(super) const fn forward_ops(i: usize) -> u32 {
    ops(160 + 4 * i + i / 2)
}

/// The charge of rows `i..end` of a forward substitution in one unit: [`forward_ops`] per
/// row, less the 120 instructions of the unit's dispatch (of its 160) that it pays once.
pub(super) const fn forward_rows_ops(i: usize, end: usize) -> u32 {
    let mut e = 160;
    let mut r = i;
    while r < end {
        e += 40 + 4 * r + r / 2;
        r += 1;
    }
    ops(e)
}

/// Row i of the back substitution L' w = w (in place, rows > i done) for an n x n L packed.
pub(super) fn back_row(l: &[f32], n: usize, w: &mut [f32], i: usize) {
    let mut s = vget(w, i);
    for (k, wk) in w.iter().enumerate().take(n).skip(i + 1) {
        s -= pget(l, k, i) * wk;
    }
    vset(w, i, s / pget(l, i, i));
}

/// The charge of the row with k later rows of a back substitution (k packed-triangle
/// accesses, 28 instructions each); `then`: instructions the caller runs after it, in its
/// unit.
pub(super) const fn back_ops(k: usize, then: usize) -> u32 {
    ops(170 + 29 * k + then)
}
