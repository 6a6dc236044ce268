//! Steps 1 and 2 of [`super`]: the scatter pass (S_W accumulated from centred columns, the
//! trials regenerated in lock-step), the muscles that are active, and S_W's regularisation
//! (1/N, the dropped muscles' rows and columns those of an identity, the diagonal loading).

use super::cost::{max_of, min, ops};
use super::lockstep::{Restore, advance, class_means, step_ops};
use super::packed::{pget, prow_mut, vget, vset};
use super::workspace::FisherWorkspace;
use super::{ACTIVE_VARIANCE_FLOOR, FisherError, Problem, T, Trials};
use crate::command::command_of;
use crate::config::FISHER_MAX_TRIALS;
use crate::primitive::MuscleMask;

/// Rows of a trial's centred outer product (S_W, packed) that one unit of the scatter pass
/// adds. 4: the last four rows at M = 146 are charged 696 ops.
pub const OUTER_CHUNK: usize = 4;

/// Where the scatter pass and the regularisation are (t: the time column).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Scatter {
    /// Row `row` of S_W (packed) cleared.
    Clear { row: usize },
    /// The generators restored.
    Restore(Restore),
    /// Generator `trial` stepped to column t.
    Fetch { t: usize, trial: usize },
    /// Muscle `muscle`'s class means at column t.
    Means { t: usize, muscle: usize },
    /// Rows `row..` (a chunk) of trial `trial`'s centred outer product at column t.
    Outer { t: usize, trial: usize, row: usize },
    /// tr S_W.
    Trace,
    /// The active muscles: within-class variance above `floor`.
    Active { floor: f32 },
    /// Row `row` of S_W scaled and loaded.
    Scale { row: usize },
}

impl Scatter {
    /// The first unit of a map.
    pub(super) const START: Self = Self::Clear { row: 0 };

    /// The charge of the next unit (n trials; `holds_rows`: the shared storage holds G's
    /// rows).
    pub(super) const fn ops<const M: usize>(&self, n: usize, holds_rows: bool) -> u32 {
        match *self {
            // Row `row` (row + 1 floats) cleared.
            Self::Clear { row } => ops(130 + 2 * if row < M { row + 1 } else { M }),
            Self::Restore(r) => r.ops::<M>(holds_rows),
            Self::Fetch { .. } => step_ops(M),
            // Strided reads of the n generators.
            Self::Means { .. } => ops(150 + 24 * n),
            Self::Outer { row, .. } => outer_ops(M, row, min(row + OUTER_CHUNK, M)),
            Self::Trace => ops(150 + 11 * M),
            Self::Active { .. } => ops(150 + 23 * M),
            // Row + 1 elements, two mask tests each.
            Self::Scale { row } => ops(145 + 25 * row),
        }
    }

    /// The largest charge of a unit ([`FISHER_MAX_TRIALS`] trials).
    pub(super) const fn max_ops<const M: usize>() -> u32 {
        let n = FISHER_MAX_TRIALS;
        max_of(&[
            Self::Clear { row: M - 1 }.ops::<M>(n, false),
            Self::Fetch { t: 0, trial: 0 }.ops::<M>(n, false),
            Self::Means { t: 0, muscle: 0 }.ops::<M>(n, false),
            Self::Outer { t: 0, trial: 0, row: 0 }.ops::<M>(n, false),
            Self::Outer { t: 0, trial: 0, row: M.saturating_sub(OUTER_CHUNK) }.ops::<M>(n, false),
            Self::Trace.ops::<M>(n, false),
            Self::Active { floor: 0.0 }.ops::<M>(n, false),
            Self::Scale { row: M - 1 }.ops::<M>(n, false),
        ])
    }

    /// Whether no unit has run yet.
    pub(super) fn is_start(&self) -> bool {
        *self == Self::START
    }

    /// One unit; `Ok(true)` when S_W,reg is complete (in `ws.packed`) and `active` holds the
    /// active muscles.
    pub(super) fn step<const M: usize>(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        p: &Problem,
        trials: Trials<'_, M>,
        active: &mut MuscleMask,
    ) -> Result<bool, FisherError> {
        let n = p.n();
        *self = match *self {
            Self::Clear { row } => {
                prow_mut(&mut ws.packed, row).fill(0.0);
                if row + 1 >= M {
                    Self::Restore(Restore::START)
                } else {
                    Self::Clear { row: row + 1 }
                }
            }
            Self::Restore(mut r) => {
                if r.step(&mut ws.tail, trials, p.params, n)? {
                    Self::Fetch { t: 0, trial: 0 }
                } else {
                    Self::Restore(r)
                }
            }
            Self::Fetch { t, trial } => {
                advance(&mut ws.tail, trial);
                if trial + 1 >= n {
                    Self::Means { t, muscle: 0 }
                } else {
                    Self::Fetch { t, trial: trial + 1 }
                }
            }
            Self::Means { t, muscle: i } => {
                let (ms, mf) = class_means(ws.tail.gens(), n, p.ns, p.nf, i);
                vset(&mut ws.mean_s, i, ms);
                vset(&mut ws.mean_f, i, mf);
                if i + 1 >= M {
                    Self::Outer { t, trial: 0, row: 0 }
                } else {
                    Self::Means { t, muscle: i + 1 }
                }
            }
            Self::Outer { t, trial, row } => outer(ws, p.ns, t, trial, row, n),
            Self::Trace => Self::Active { floor: trace(ws, n)? },
            Self::Active { floor } => {
                *active = active_muscles(ws, n, floor)?;
                Self::Scale { row: 0 }
            }
            Self::Scale { row } => {
                scale(ws, row, n, *active, p.config.shrinkage);
                if row + 1 >= M {
                    return Ok(true);
                }
                Self::Scale { row: row + 1 }
            }
        };
        Ok(false)
    }
}

/// Rows `i..end` of a centred outer product (a chunk of [`OUTER_CHUNK`]; row r has r + 1
/// multiply-adds): as a unit of one row, row r took at most 160 + 5 r + r / 2 instructions
/// (row 0, which centres the column first, 330 + 6 M); a chunk pays the unit's dispatch
/// (120 of the 160) once.
const fn outer_ops(m: usize, i: usize, end: usize) -> u32 {
    let mut e = 160 + if i == 0 { 170 + 6 * m } else { 0 };
    let mut r = i;
    while r < end {
        e += 40 + 5 * r + r / 2;
        r += 1;
    }
    ops(e)
}

/// Rows `row..` (a chunk) of trial j's centred outer product at column t added to S_W; the
/// next unit.
fn outer<const M: usize>(
    ws: &mut FisherWorkspace<M>,
    ns: usize,
    t: usize,
    j: usize,
    row: usize,
    n: usize,
) -> Scatter {
    if row == 0 {
        let mean = if j < ns { &ws.mean_s } else { &ws.mean_f };
        if let Some(Some(g)) = ws.tail.gens().get(j) {
            for ((c, &k), &mu) in ws.cen.iter_mut().zip(g.levels()).zip(mean) {
                *c = command_of(k) - mu;
            }
        }
    }
    let end = (row + OUTER_CHUNK).min(M);
    for r in row..end {
        let cr = vget(&ws.cen, r);
        for (s, &c) in prow_mut(&mut ws.packed, r).iter_mut().zip(ws.cen.iter()) {
            *s += cr * c;
        }
    }
    if end < M {
        Scatter::Outer { t, trial: j, row: end }
    } else if j + 1 < n {
        Scatter::Outer { t, trial: j + 1, row: 0 }
    } else if t + 1 < T {
        Scatter::Fetch { t: t + 1, trial: 0 }
    } else {
        Scatter::Trace
    }
}

/// The activity floor: [`ACTIVE_VARIANCE_FLOOR`] times the mean muscle's within-class
/// variance tr S_W / (N M).
fn trace<const M: usize>(ws: &FisherWorkspace<M>, n: usize) -> Result<f32, FisherError> {
    let mut tr = 0.0f32;
    for i in 0..M {
        tr += pget(&ws.packed, i, i) / n as f32;
    }
    if !tr.is_finite() {
        return Err(FisherError::NonFinite);
    }
    if tr <= 0.0 {
        return Err(FisherError::NoActiveMuscles);
    }
    Ok(ACTIVE_VARIANCE_FLOOR * tr / M as f32)
}

/// The muscles whose within-class variance is above `floor`.
fn active_muscles<const M: usize>(
    ws: &FisherWorkspace<M>,
    n: usize,
    floor: f32,
) -> Result<MuscleMask, FisherError> {
    let mut active = MuscleMask::EMPTY;
    for i in 0..M {
        if pget(&ws.packed, i, i) / n as f32 > floor {
            active.insert(i);
        }
    }
    if active.count() == 0 {
        return Err(FisherError::NoActiveMuscles);
    }
    Ok(active)
}

/// Row i of S_W: 1/N, the inactive muscles' those of an identity, the diagonal loaded by
/// 1 + gamma.
fn scale<const M: usize>(
    ws: &mut FisherWorkspace<M>,
    i: usize,
    n: usize,
    active: MuscleMask,
    gamma: f32,
) {
    let ai = active.contains(i);
    for (k, v) in prow_mut(&mut ws.packed, i).iter_mut().enumerate() {
        *v = if k == i {
            if ai { *v / n as f32 * (1.0 + gamma) } else { 1.0 }
        } else if ai && active.contains(k) {
            *v / n as f32
        } else {
            0.0
        };
    }
}
