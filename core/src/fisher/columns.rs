//! Step 3 of [`super`]: B's columns regenerated, b_t = L^-1 d_t, one column at a time with
//! the trials in lock-step: d_t from the class means (the dropped muscles' rows zeroed), then
//! the forward substitution. A Gram pass ([`super::gram`]) keeps the columns of its block and
//! dots them; the projection pass ([`super::projection`]) accumulates y = B u.

use super::cholesky::{forward_row, forward_rows_ops};
use super::cost::{max_of, min, ops};
use super::lockstep::{Restore, advance, class_means, step_ops};
use super::packed::vset;
use super::workspace::{FisherWorkspace, column, gram_block};
use super::{FisherError, Problem, Trials};
use crate::config::FISHER_MAX_TRIALS;
use crate::primitive::MuscleMask;

/// Muscles whose class means (one column of D) one unit of the Gram and projection passes
/// computes. 8: a unit at 32 trials is charged 1,307 ops, below the largest unit
/// ([`max_unit_ops`](super::max_unit_ops)).
pub const MEANS_CHUNK: usize = 8;

/// Rows of b_t = L^-1 d_t that one unit of the Gram and projection passes substitutes. 4: the
/// last four rows at M = 146 are charged 581 ops.
pub const FORWARD_CHUNK: usize = 4;

/// Column t of B being regenerated, in a Gram pass for the block of columns from `block`
/// (the columns before it are only stepped over) or, with `block` `None`, in the projection
/// pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Columns {
    pub(super) block: Option<usize>,
    pub(super) t: usize,
    step: Step,
}

/// The unit a column is at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Step {
    /// The generators restored (at the start of a pass).
    Restore(Restore),
    /// Generator `trial` stepped to column t.
    Fetch { trial: usize },
    /// d_t for muscles `muscle..` (a chunk).
    Means { muscle: usize },
    /// The dropped muscles' rows of d_t zeroed.
    Zero,
    /// Rows `row..` (a chunk) of b_t = L^-1 d_t.
    Forward { row: usize },
}

impl Columns {
    /// A pass from its start (`block`: as in [`Columns`]).
    pub(super) const fn pass(block: Option<usize>) -> Self {
        Self { block, t: 0, step: Step::Restore(Restore::START) }
    }

    /// Column t of a pass, the generators at column t - 1.
    pub(super) const fn at(block: Option<usize>, t: usize) -> Self {
        Self { block, t, step: Step::Fetch { trial: 0 } }
    }

    /// The charge of the next unit (n trials; `holds_rows`: the shared storage holds G's
    /// rows).
    pub(super) const fn ops<const M: usize>(&self, n: usize, holds_rows: bool) -> u32 {
        match self.step {
            Step::Restore(r) => r.ops::<M>(holds_rows),
            Step::Fetch { .. } => step_ops(M),
            // One muscle costs at most 24 n instructions and its loop 30, the unit 150.
            Step::Means { muscle } => {
                ops(150 + min(M - min(muscle, M), MEANS_CHUNK) * (30 + 24 * n))
            }
            Step::Zero => ops(150 + 10 * M),
            Step::Forward { row } => forward_rows_ops(row, min(row + FORWARD_CHUNK, M)),
        }
    }

    /// The largest charge of a unit ([`FISHER_MAX_TRIALS`] trials).
    pub(super) const fn max_ops<const M: usize>() -> u32 {
        let n = FISHER_MAX_TRIALS;
        let last_rows = Step::Forward { row: M.saturating_sub(FORWARD_CHUNK) };
        max_of(&[
            Self::at(None, 0).ops::<M>(n, false),
            Self { block: None, t: 0, step: Step::Means { muscle: 0 } }.ops::<M>(n, false),
            Self { block: None, t: 0, step: Step::Zero }.ops::<M>(n, false),
            Self { block: None, t: 0, step: last_rows }.ops::<M>(n, false),
        ])
    }

    /// Column t's slot in the block of B of a Gram pass, if t is in the block.
    pub(super) fn slot<const M: usize>(&self) -> Option<usize> {
        slot::<M>(self.block, self.t)
    }

    /// One unit; `Ok(true)` when b_t is complete (in its slot of the block, or in `ws.cen`).
    pub(super) fn step<const M: usize>(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        p: &Problem,
        trials: Trials<'_, M>,
        active: MuscleMask,
    ) -> Result<bool, FisherError> {
        let n = p.n();
        self.step = match self.step {
            Step::Restore(mut r) => {
                if r.step(&mut ws.tail, trials, p.params, n)? {
                    Step::Fetch { trial: 0 }
                } else {
                    Step::Restore(r)
                }
            }
            Step::Fetch { trial } => {
                advance(&mut ws.tail, trial);
                if trial + 1 < n {
                    Step::Fetch { trial: trial + 1 }
                } else if self.block.is_some_and(|a| self.t < a) {
                    // A Gram pass needs only the columns from its block on.
                    self.t += 1;
                    Step::Fetch { trial: 0 }
                } else {
                    Step::Means { muscle: 0 }
                }
            }
            Step::Means { muscle } => {
                // D[t][i] for a chunk of muscles (as in the scatter pass's means).
                let end = (muscle + MEANS_CHUNK).min(M);
                let col = column(&mut ws.flat, &mut ws.cen, self.slot::<M>());
                let gens = ws.tail.gens();
                for i in muscle..end {
                    let (ms, mf) = class_means(gens, n, p.ns, p.nf, i);
                    vset(col, i, ms - mf);
                }
                if end >= M { Step::Zero } else { Step::Means { muscle: end } }
            }
            Step::Zero => {
                // Dropped muscles: their row of D is 0.
                let col = column(&mut ws.flat, &mut ws.cen, self.slot::<M>());
                for (i, v) in col.iter_mut().enumerate() {
                    if !active.contains(i) {
                        *v = 0.0;
                    }
                }
                Step::Forward { row: 0 }
            }
            Step::Forward { row } => {
                let end = (row + FORWARD_CHUNK).min(M);
                let col = column(&mut ws.flat, &mut ws.cen, self.slot::<M>());
                for i in row..end {
                    forward_row(&ws.packed, col, i);
                }
                if end >= M {
                    return Ok(true);
                }
                Step::Forward { row: end }
            }
        };
        Ok(false)
    }
}

/// Column t's slot in the block of B of the Gram pass for the block from `block`, if t is in
/// the block (`None` in the projection pass, `block` `None`).
pub(super) fn slot<const M: usize>(block: Option<usize>, t: usize) -> Option<usize> {
    let k = t.checked_sub(block?)?;
    (k < gram_block::<M>()).then_some(k)
}
