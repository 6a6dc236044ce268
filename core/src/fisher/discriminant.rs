//! Steps 5 and 6 of [`super`]: the discriminant and the representative. A last lock-step
//! pass computes x = H' w (T values per trial, into the packed buffer, where L is dead); its
//! within-class scatter S_x (T x T, packed) is regularised like S_W (S_x + beta diag(S_x),
//! components with no within-class variance dropped) and factored; a = S_x,reg^-1 (xbar_s -
//! xbar_f), scaled so that a' S_x,reg a = 1, gives each trial its score z = a' x; the
//! representative is the successful trial farthest from the failed trials' mean score.

use super::cholesky::{Cholesky, back_ops, back_row, forward_ops, forward_row};
use super::cost::{max_of, ops};
use super::lockstep::{Restore, advance, step_ops};
use super::packed::{dot, dot_levels, pget, prow_mut, tri, vget, vset};
use super::workspace::{FisherWorkspace, X_BASE};
use super::{ACTIVE_VARIANCE_FLOOR, FisherError, FisherMap, Problem, T, Trials};
use crate::config::FISHER_MAX_TRIALS;

/// Where the discriminant is (t: the time column, a component of x).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Discriminant {
    /// The generators restored.
    Restore(Restore),
    /// x_t = h_t . w of trial `trial`, its generator stepped to column t.
    Project { t: usize, trial: usize },
    /// The class means of x_t (and their difference).
    Means { t: usize },
    /// Element (i, j <= i) of S_x.
    Scatter { i: usize, j: usize },
    /// The active components of x.
    Active,
    /// Row `row` of S_x loaded.
    Scale { row: usize },
    /// S_x,reg = L L'.
    Factor(Cholesky),
    /// Row `row` of the forward substitution.
    Forward { row: usize },
    /// Row `left - 1` of the back substitution next (rows `left..` done).
    Back { left: usize },
    /// a scaled to a' S_x,reg a = 1.
    Normalize,
    /// The score of trial `trial`.
    Scores { trial: usize },
    /// The class means of the scores and the representative.
    Select,
}

impl Discriminant {
    /// The start of the pass.
    pub(super) const START: Self = Self::Restore(Restore::START);

    /// The charge of the next unit (n trials; `holds_rows`: the shared storage holds G's
    /// rows).
    pub(super) const fn ops<const M: usize>(&self, n: usize, holds_rows: bool) -> u32 {
        match *self {
            Self::Restore(r) => r.ops::<M>(holds_rows),
            // With the dot of x = H' w.
            Self::Project { .. } => step_ops(M) + ops(5 * M),
            Self::Means { .. } => ops(150 + 33 * n),
            Self::Scatter { .. } => ops(150 + 44 * n),
            Self::Active => ops(200 + 36 * T),
            // Row + 1 elements, two mask tests each.
            Self::Scale { row } => ops(145 + 18 * row),
            // The last element also copies xbar_s - xbar_f (T floats).
            Self::Factor(c) => c.ops(T, 5 * T),
            Self::Forward { row } => forward_ops(row),
            Self::Back { left } => back_ops(T.saturating_sub(left), 0),
            Self::Normalize => ops(200 + 10 * T),
            Self::Scores { .. } => ops(150 + 5 * T),
            // The means and the choice, then the generators freed.
            Self::Select => ops(240 + 9 * n),
        }
    }

    /// The largest charge of a unit ([`FISHER_MAX_TRIALS`] trials).
    pub(super) const fn max_ops<const M: usize>() -> u32 {
        let n = FISHER_MAX_TRIALS;
        max_of(&[
            Self::Project { t: 0, trial: 0 }.ops::<M>(n, false),
            Self::Means { t: 0 }.ops::<M>(n, false),
            Self::Scatter { i: 0, j: 0 }.ops::<M>(n, false),
            Self::Active.ops::<M>(n, false),
            Self::Scale { row: T - 1 }.ops::<M>(n, false),
            Cholesky::max_ops(T, 5 * T),
            Self::Forward { row: T - 1 }.ops::<M>(n, false),
            Self::Back { left: 1 }.ops::<M>(n, false),
            Self::Normalize.ops::<M>(n, false),
            Self::Scores { trial: 0 }.ops::<M>(n, false),
            Self::Select.ops::<M>(n, false),
        ])
    }

    /// One unit; `Ok(true)` when the scores and the representative are in `result` (and the
    /// generators freed).
    pub(super) fn step<const M: usize>(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        p: &Problem,
        trials: Trials<'_, M>,
        result: &mut FisherMap<M>,
    ) -> Result<bool, FisherError> {
        let n = p.n();
        *self = match *self {
            Self::Restore(mut r) => {
                if r.step(&mut ws.tail, trials, p.params, n)? {
                    Self::Project { t: 0, trial: 0 }
                } else {
                    Self::Restore(r)
                }
            }
            Self::Project { t, trial: j } => {
                project(ws, &result.weights, t, j);
                if j + 1 < n {
                    Self::Project { t, trial: j + 1 }
                } else if t + 1 < T {
                    Self::Project { t: t + 1, trial: 0 }
                } else {
                    Self::Means { t: 0 }
                }
            }
            Self::Means { t } => {
                means(ws, p, t);
                if t + 1 >= T { Self::Scatter { i: 0, j: 0 } } else { Self::Means { t: t + 1 } }
            }
            Self::Scatter { i, j } => {
                scatter(ws, p, i, j);
                if j < i {
                    Self::Scatter { i, j: j + 1 }
                } else if i + 1 < T {
                    Self::Scatter { i: i + 1, j: 0 }
                } else {
                    Self::Active
                }
            }
            Self::Active => {
                active_components(ws)?;
                Self::Scale { row: 0 }
            }
            Self::Scale { row } => {
                scale(ws, row, p.config.discriminant_shrinkage);
                if row + 1 >= T {
                    Self::Factor(Cholesky::START)
                } else {
                    Self::Scale { row: row + 1 }
                }
            }
            Self::Factor(mut c) => {
                if c.step(&mut ws.packed, T)? {
                    // Forward and back substitution in ee (a copy of dx).
                    ws.ee = ws.dx;
                    Self::Forward { row: 0 }
                } else {
                    Self::Factor(c)
                }
            }
            Self::Forward { row } => {
                forward_row(&ws.packed, &mut ws.ee, row);
                if row + 1 >= T { Self::Back { left: T } } else { Self::Forward { row: row + 1 } }
            }
            Self::Back { left } => {
                back_row(&ws.packed, T, &mut ws.ee, left - 1);
                if left - 1 == 0 { Self::Normalize } else { Self::Back { left: left - 1 } }
            }
            Self::Normalize => {
                normalize(ws)?;
                Self::Scores { trial: 0 }
            }
            Self::Scores { trial } => {
                let z = dot(ws.x_row(trial), &ws.ee);
                if !z.is_finite() {
                    return Err(FisherError::NonFinite);
                }
                vset(&mut result.scores, trial, z);
                if trial + 1 >= n { Self::Select } else { Self::Scores { trial: trial + 1 } }
            }
            Self::Select => {
                select(p, result);
                // Free the generators (they are large and belong to this map only).
                for g in ws.tail.gens().iter_mut() {
                    *g = None;
                }
                return Ok(true);
            }
        };
        Ok(false)
    }
}

/// x_jt = h_t . w: trial j's generator stepped to column t.
fn project<const M: usize>(ws: &mut FisherWorkspace<M>, w: &[f32; M], t: usize, j: usize) {
    if let Some(h) = advance(&mut ws.tail, j) {
        let v = dot_levels(h, w);
        vset(&mut ws.packed, X_BASE + j * T + t, v);
    }
}

/// The class means of x_t, and xbar_s - xbar_f.
fn means<const M: usize>(ws: &mut FisherWorkspace<M>, p: &Problem, t: usize) {
    let (mut s, mut f) = (0.0f32, 0.0f32);
    for k in 0..p.n() {
        let row = ws.x_row(k);
        if k < p.ns {
            s += vget(row, t);
        } else {
            f += vget(row, t);
        }
    }
    let (ms, mf) = (s / p.ns as f32, f / p.nf as f32);
    vset(&mut ws.mxs, t, ms);
    vset(&mut ws.mxf, t, mf);
    vset(&mut ws.dx, t, ms - mf);
}

/// Element (i, j) of S_x: lower triangle, packed at the start of the buffer (S_W and L are
/// dead).
fn scatter<const M: usize>(ws: &mut FisherWorkspace<M>, p: &Problem, i: usize, j: usize) {
    let n = p.n();
    let mut s = 0.0f32;
    for k in 0..n {
        let row = ws.x_row(k);
        let mean = if k < p.ns { &ws.mxs } else { &ws.mxf };
        s += (vget(row, i) - vget(mean, i)) * (vget(row, j) - vget(mean, j));
    }
    vset(&mut ws.packed, tri(i) + j, s / n as f32);
}

/// The components of x with within-class variance above [`ACTIVE_VARIANCE_FLOOR`] times the
/// mean one; the others' xbar_s - xbar_f zeroed.
fn active_components<const M: usize>(ws: &mut FisherWorkspace<M>) -> Result<(), FisherError> {
    let mut tr = 0.0f32;
    for k in 0..T {
        tr += pget(&ws.packed, k, k);
    }
    if !tr.is_finite() {
        return Err(FisherError::NonFinite);
    }
    if tr.is_nan() || tr <= 0.0 {
        return Err(FisherError::NoSeparation);
    }
    let floor = ACTIVE_VARIANCE_FLOOR * tr / T as f32;
    for (k, a) in ws.xactive.iter_mut().enumerate() {
        *a = pget(&ws.packed, k, k) > floor;
        if !*a {
            vset(&mut ws.dx, k, 0.0);
        }
    }
    Ok(())
}

/// Row i of S_x: the inactive components' those of an identity, the diagonal loaded by
/// 1 + beta.
fn scale<const M: usize>(ws: &mut FisherWorkspace<M>, i: usize, beta: f32) {
    let ai = ws.xactive.get(i).copied().unwrap_or(false);
    let row = prow_mut(&mut ws.packed, i);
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

/// a (in `ws.ee`) scaled to a' S_x,reg a = a' (xbar_s - xbar_f) = 1.
fn normalize<const M: usize>(ws: &mut FisherWorkspace<M>) -> Result<(), FisherError> {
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
    Ok(())
}

/// The class means of the scores, and the representative: the successful trial farthest
/// from the failed trials' mean score (the first on ties).
fn select<const M: usize>(p: &Problem, result: &mut FisherMap<M>) {
    let (ns, nf) = (p.ns, p.nf);
    let scores = &result.scores;
    let zs = scores.iter().take(ns).sum::<f32>() / ns as f32;
    let zf = scores.iter().skip(ns).take(nf).sum::<f32>() / nf as f32;
    let mut best = 0usize;
    let mut best_d = -1.0f32;
    for (k, &z) in scores.iter().take(ns).enumerate() {
        let dist = libm::fabsf(z - zf);
        if dist > best_d {
            best = k;
            best_d = dist;
        }
    }
    result.success_mean = zs;
    result.failure_mean = zf;
    result.representative = best as u8;
    result.representative_distance = best_d;
}
