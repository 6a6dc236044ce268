//! Steps 3 and 4 of [`super`], from the top eigenvector to w: u copied out of the
//! eigenvectors (G is dead after it), the projection pass (B's columns regenerated once
//! more, [`super::columns`], y_i += B_ti u_t in increasing t: the order of the sum with B
//! whole), the normalisation and sign (w' S_W,reg w = y' y = 1, sum_t u_t > 0) with lambda,
//! and w = L^-T y.

use super::cholesky::{back_ops, back_row};
use super::columns::Columns;
use super::cost::{max_of, ops};
use super::packed::{vget, vset};
use super::workspace::{FisherWorkspace, matrix};
use super::{FisherError, FisherMap, Problem, T, Trials};
use crate::config::FISHER_MAX_TRIALS;

/// Where the projection is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Projection {
    /// u = column `top` of the eigenvectors copied out, y cleared.
    TopVector { top: usize },
    /// Column b_t being regenerated.
    Column(Columns),
    /// y += b_t u_t.
    Accumulate { t: usize },
    /// |y|, the sign, y normalised; lambda.
    Normalize,
    /// Row `left - 1` of L' w = y next (rows `left..` done).
    Back { left: usize },
}

impl Projection {
    /// The charge of the next unit (n trials; `holds_rows`: the shared storage holds G's
    /// rows).
    pub(super) const fn ops<const M: usize>(&self, n: usize, holds_rows: bool) -> u32 {
        match *self {
            // T strided reads, y cleared.
            Self::TopVector { .. } => ops(200 + 10 * T + 3 * M),
            Self::Column(c) => c.ops::<M>(n, holds_rows),
            // M multiply-adds.
            Self::Accumulate { .. } => ops(150 + 8 * M),
            // |y|^2 (M multiply-adds), the sign (T additions), y scaled.
            Self::Normalize => ops(300 + 6 * T + 11 * M),
            // The last row also sets the map's weights.
            Self::Back { left } => {
                back_ops(M.saturating_sub(left), if left <= 1 { 18 * M } else { 0 })
            }
        }
    }

    /// The largest charge of a unit ([`FISHER_MAX_TRIALS`] trials).
    pub(super) const fn max_ops<const M: usize>() -> u32 {
        let n = FISHER_MAX_TRIALS;
        max_of(&[
            Self::TopVector { top: 0 }.ops::<M>(n, false),
            Self::Accumulate { t: 0 }.ops::<M>(n, false),
            Self::Normalize.ops::<M>(n, false),
            Self::Back { left: 1 }.ops::<M>(n, false),
        ])
    }

    /// One unit; `Ok(true)` when the map's weights and eigenvalue are set.
    pub(super) fn step<const M: usize>(
        &mut self,
        ws: &mut FisherWorkspace<M>,
        p: &Problem,
        trials: Trials<'_, M>,
        result: &mut FisherMap<M>,
    ) -> Result<bool, FisherError> {
        *self = match self {
            Self::TopVector { top } => {
                let (top, u) = (*top, &mut ws.ee);
                matrix(&mut ws.flat, &mut ws.tail).for_rows(0, T, |t, row| {
                    vset(u, t, vget(row, top));
                });
                ws.y = [0.0; M];
                Self::Column(Columns::pass(None))
            }
            Self::Column(c) => {
                if !c.step(ws, p, trials, result.active)? {
                    return Ok(false);
                }
                Self::Accumulate { t: c.t }
            }
            Self::Accumulate { t } => {
                // y_i += B[t][i] u_t: y_i = sum_t B[t][i] u_t summed in t order.
                let ut = vget(&ws.ee, *t);
                for (y, &b) in ws.y.iter_mut().zip(ws.cen.iter()) {
                    *y += b * ut;
                }
                if *t + 1 >= T { Self::Normalize } else { Self::Column(Columns::at(None, *t + 1)) }
            }
            Self::Normalize => {
                result.eigenvalue = normalize(ws, p)?;
                Self::Back { left: M }
            }
            Self::Back { left } => {
                let i = *left - 1;
                back_row(&ws.packed, M, &mut ws.y, i);
                if i == 0 {
                    set_weights(ws, result)?;
                    return Ok(true);
                }
                Self::Back { left: i }
            }
        };
        Ok(false)
    }
}

/// y scaled to |y| = 1 with the sign of sum_t u_t; lambda.
fn normalize<const M: usize>(ws: &mut FisherWorkspace<M>, p: &Problem) -> Result<f32, FisherError> {
    let mut norm2 = 0.0f32;
    for &y in ws.y.iter() {
        norm2 += y * y;
    }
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
    let (ns, nf, nn) = (p.ns as f32, p.nf as f32, p.n() as f32);
    Ok((ns * ns + nf * nf) / (2.0 * nn * nn) * norm2)
}

/// The map's weights: w (in `ws.y`), exact zeros for the dropped muscles.
fn set_weights<const M: usize>(
    ws: &FisherWorkspace<M>,
    result: &mut FisherMap<M>,
) -> Result<(), FisherError> {
    if ws.y.iter().any(|v| !v.is_finite()) {
        return Err(FisherError::NonFinite);
    }
    // All-zero w with a positive norm cannot happen (L is regular).
    let active = result.active;
    for (k, (w, &y)) in result.weights.iter_mut().zip(ws.y.iter()).enumerate() {
        *w = if active.contains(k) { y } else { 0.0 };
    }
    Ok(())
}
