//! Step 3 of [`super`], the Gram passes: G = B'B built block by block without B whole. Pass p
//! regenerates B's columns ([`super::columns`]), keeps b_t for t in its block [a_p, a_p + K)
//! and stores G_tj = b_t . b_j for every t >= j in the block (K = [`gram_block`]); then G's
//! lower triangle is moved, row by row, into the rows of the T x T matrix that tred2 works
//! on.

use super::columns::{Columns, slot};
use super::cost::{max_of, ops};
use super::packed::{dot, tri, vset};
use super::workspace::{FLAT_ROWS, FisherWorkspace, GRAM_LOWER, TAIL_ROWS, gram_block, matrix};
use super::{FisherError, Problem, T, Trials};
use crate::config::FISHER_MAX_TRIALS;
use crate::primitive::MuscleMask;

/// Where the Gram passes are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Gram {
    /// Column b_t of the pass for the block from `block` being regenerated.
    Column(Columns),
    /// G_tj = b_t . b_j, j in the block from `block` (j <= t).
    Dot { block: usize, t: usize, j: usize },
    /// Rows `left - 1` down to 0 of G's packed lower triangle still to move into their rows.
    Expand { left: usize },
}

impl Gram {
    /// The first pass.
    pub(super) const START: Self = Self::Column(Columns::pass(Some(0)));

    /// The charge of the next unit (n trials; `holds_rows`: the shared storage holds G's
    /// rows).
    pub(super) const fn ops<const M: usize>(&self, n: usize, holds_rows: bool) -> u32 {
        match *self {
            Self::Column(c) => c.ops::<M>(n, holds_rows),
            // A dot of M, with its store.
            Self::Dot { .. } => ops(180 + 5 * M),
            // The shared storage switched from the generators to G's last rows, cleared
            // (7,600 instructions measured for 50 rows; the same rate per float for
            // TAIL_ROWS).
            Self::Expand { .. } if !holds_rows => ops(300 + 8 * TAIL_ROWS * T / 5),
            // Row left - 1 (left floats, a `memmove`); the last, row 0, then the trace and
            // the copy of the last row (tred2's start).
            Self::Expand { left } => ops(200 + 4 * left + if left <= 1 { 12 * T } else { 0 }),
        }
    }

    /// The largest charge of a unit ([`FISHER_MAX_TRIALS`] trials).
    pub(super) const fn max_ops<const M: usize>() -> u32 {
        let n = FISHER_MAX_TRIALS;
        max_of(&[
            Self::Dot { block: 0, t: 0, j: 0 }.ops::<M>(n, true),
            Self::Expand { left: T }.ops::<M>(n, false),
            Self::Expand { left: T }.ops::<M>(n, true),
            Self::Expand { left: 1 }.ops::<M>(n, true),
        ])
    }

    /// One unit; `Ok(true)` when G is complete in the rows of the T x T matrix (its lower
    /// triangle: tred2 reads no element above the diagonal before it writes it).
    pub(super) fn step<const M: usize>(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        p: &Problem,
        trials: Trials<'_, M>,
        active: MuscleMask,
    ) -> Result<bool, FisherError> {
        *self = match self {
            Self::Column(c) => {
                if !c.step(ws, p, trials, active)? {
                    return Ok(false);
                }
                let block = c.block.unwrap_or(0);
                Self::Dot { block, t: c.t, j: block }
            }
            Self::Dot { block, t, j } => dot_unit::<M>(ws, *block, *t, *j)?,
            Self::Expand { left } => {
                if !ws.tail.holds_rows() {
                    // A unit of its own: the shared storage goes from the generators to G's
                    // rows.
                    ws.tail.rows();
                    return Ok(false);
                }
                let i = *left - 1;
                expand_row(ws, i);
                if i == 0 {
                    return trace_is_positive(ws);
                }
                Self::Expand { left: i }
            }
        };
        Ok(false)
    }
}

/// G_tj = b_t . b_j for the block's columns j <= t (b_j in the block); the next unit.
fn dot_unit<const M: usize>(
    ws: &mut FisherWorkspace<M>,
    a: usize,
    t: usize,
    j: usize,
) -> Result<Gram, FisherError> {
    let end = (a + gram_block::<M>()).min(t + 1).min(T);
    let flat = ws.flat.as_flattened_mut();
    let col = |k: usize| GRAM_LOWER + (k - a) * M..GRAM_LOWER + (k - a + 1) * M;
    let v = {
        let bj = flat.get(col(j)).unwrap_or(&[]);
        let bt = match slot::<M>(Some(a), t) {
            Some(_) => flat.get(col(t)).unwrap_or(&[]),
            None => &ws.cen[..],
        };
        dot(bt, bj)
    };
    if !v.is_finite() {
        return Err(FisherError::NonFinite);
    }
    vset(flat, tri(t) + j, v);
    Ok(if j + 1 < end {
        Gram::Dot { block: a, t, j: j + 1 }
    } else if t + 1 < T {
        Gram::Column(Columns::at(Some(a), t + 1))
    } else if a + gram_block::<M>() < T {
        Gram::Column(Columns::pass(Some(a + gram_block::<M>())))
    } else {
        // G's lower triangle is complete.
        Gram::Expand { left: T }
    })
}

/// Row i of the packed lower triangle to row i of the T x T matrix (i from T - 1 down: each
/// row moves up, over rows already moved or free). Only the lower triangle is filled.
fn expand_row<const M: usize>(ws: &mut FisherWorkspace<M>, i: usize) {
    let src = tri(i)..tri(i) + i + 1;
    match i.checked_sub(FLAT_ROWS) {
        None => {
            // Up to higher indices: row i (from tri(i) + i + 1 <= i T for i >= 1) lies below
            // its destination; row 0 is in place.
            let (lo, hi) = ws.flat.as_flattened_mut().split_at_mut(i * T);
            if let (Some(s), Some(d)) = (lo.get(src), hi.get_mut(..i + 1)) {
                for (d, &v) in d.iter_mut().zip(s) {
                    *d = v;
                }
            }
        }
        Some(r) => {
            let (rows, flat) = (ws.tail.rows(), ws.flat.as_flattened());
            if let (Some(dst), Some(s)) = (rows.get_mut(r), flat.get(src)) {
                for (d, &v) in dst.iter_mut().zip(s) {
                    *d = v;
                }
            }
        }
    }
}

/// `Ok(true)` if tr G > 0 (else the classes do not separate).
fn trace_is_positive<const M: usize>(ws: &mut FisherWorkspace<M>) -> Result<bool, FisherError> {
    let g = matrix(&mut ws.flat, &mut ws.tail);
    let mut tr = 0.0f32;
    for k in 0..T {
        tr += g.at(k, k);
    }
    if tr.is_nan() || tr <= 0.0 {
        return Err(FisherError::NoSeparation);
    }
    Ok(true)
}
