//! Step 3 of [`super`]: the largest eigenpair of G, resumable. EISPACK's tred2 (Householder
//! tridiagonalisation, with the accumulation of the transformations) and tql2 (implicit QL
//! with Givens rotations, at most [`QL_MAX_ITERATIONS`] iterations per eigenvalue), as in
//! JAMA, loop by loop: every loop over the T x T matrix is split into chunks of
//! [`EIG_CHUNK`] columns (or rotations), so that no unit is O(T^2).

use super::FisherError;
use super::T;
use super::cost::{max_of, min, ops};
use super::packed::{vget, vset};
use super::workspace::{FisherWorkspace, Matrix, matrix};

/// Implicit QL iterations allowed per eigenvalue of G (EISPACK's limit is 30; typically 1-3
/// are needed). Exceeding it is [`FisherError::NoConvergence`].
pub const QL_MAX_ITERATIONS: u32 = 30;

/// Columns per unit in the split tred2 loops, and twice the Givens rotations per unit of a QL
/// iteration (2: one rotation or two columns per unit, so that no unit exceeds a generator
/// step; a unit of the accumulation, the largest, is at most 4,300 Cortex-M4F instructions).
pub const EIG_CHUNK: usize = 2;

/// Rotations per unit of a QL iteration.
const QL_ROTATIONS: usize = if EIG_CHUNK / 2 > 0 { EIG_CHUNK / 2 } else { 1 };

/// Where the eigen-solver is. It works on the T x T matrix of the workspace (G, then the
/// transformations, then the eigenvectors), d (`ws.ed`) and e (`ws.ee`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Eigen {
    /// tred2's Householder reduction, step i (T - 1 down to 1).
    Reduce { i: usize, part: Householder },
    /// tred2's accumulation of the transformations, step i (0 to T - 2).
    Accumulate { i: usize, part: Accumulation },
    /// tred2's end: d and the last row of the transformations.
    Finish,
    /// tql2's start: e shifted down by one.
    QlStart,
    /// The search for the end m of the next QL block from l.
    QlFind(Ql),
    /// The implicit shift of QL iteration `iter` (from 0) on rows l..=m.
    QlShift { ql: Ql, m: usize, iter: u32 },
    /// The Givens rotations of QL iteration `iter` (from 1) on rows l..=m.
    QlRotate { ql: Ql, m: usize, iter: u32, rot: Rotation },
}

/// The parts of a Householder step i of tred2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Householder {
    /// The scale (or the zero step), O(i).
    Head,
    /// The similarity transformation from column j, in chunks; h = |u|^2 / 2.
    Similarity { j: usize, h: f32 },
    /// The normalisation, O(i).
    Normalize { h: f32 },
    /// The rank-2 update from column j, in chunks.
    Update { j: usize, h: f32 },
}

/// The parts of an accumulation step of tred2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Accumulation {
    /// The diagonal and the scaled column, O(i).
    Head,
    /// Columns from j, in chunks.
    Columns { j: usize },
    /// The column cleared, O(i).
    Tail,
}

/// tql2's state over the eigenvalues: the next one, l; the accumulated shift f; tst1, the
/// largest |d_k| + |e_k| seen (the convergence test's scale).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Ql {
    l: usize,
    f: f32,
    tst1: f32,
}

/// The scalars a QL iteration carries between its rotations; `i`: the next rotation's row
/// plus one (m down to l + 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Rotation {
    p: f32,
    c: f32,
    c2: f32,
    c3: f32,
    s: f32,
    s2: f32,
    el1: f32,
    dl1: f32,
    i: usize,
}

impl Eigen {
    /// tred2's start, d the last row of G (in the workspace's T x T matrix).
    pub(super) fn begin<const M: usize>(ws: &mut FisherWorkspace<M>) -> Self {
        if let Some(last) = matrix(&mut ws.flat, &mut ws.tail).row(T - 1) {
            ws.ed = *last;
        }
        Self::Reduce { i: T - 1, part: Householder::Head }
    }

    /// The charge of the next unit.
    pub(super) const fn ops(&self) -> u32 {
        match *self {
            // The scale, or the zero step with its 3 i accesses of G.
            Self::Reduce { i, part: Householder::Head } => ops(250 + 25 * i),
            Self::Reduce { i, part: Householder::Similarity { j, .. } } => chunk_ops(i, j, 14),
            Self::Reduce { i, part: Householder::Normalize { .. } } => ops(170 + 12 * i),
            Self::Reduce { i, part: Householder::Update { j, .. } } => chunk_ops(i, j, 15),
            // Two passes over i + 1 rows per column.
            Self::Accumulate { i, part: Accumulation::Columns { j } } => {
                let cols = min((i + 1).saturating_sub(j), EIG_CHUNK);
                ops(200 + cols * (40 + 20 * (i + 1)))
            }
            // i + 1 divisions, or i + 1 stores.
            Self::Accumulate { i, .. } => ops(150 + 8 * (i + 1)),
            Self::Finish | Self::QlStart => ops(150 + 5 * T),
            // Up to T - l tests, the eigenvalue's recording (and the search for the largest
            // at the last one).
            Self::QlFind(ql) => ops(150 + 9 * (T - ql.l) + last_ops(ql.l)),
            // A `hypotf`, T - l - 2 subtractions.
            Self::QlShift { ql, .. } => ops(650 + 8 * (T - ql.l)),
            // Each rotates two columns of the T x T eigenvectors, with a `hypotf`; then the
            // iteration's end and, at the last eigenvalue, the search for the largest.
            Self::QlRotate { ql, .. } => ops(300 + QL_ROTATIONS * (520 + 10 * T) + last_ops(ql.l)),
        }
    }

    /// The largest charge of a unit.
    pub(super) const fn max_ops() -> u32 {
        let (h, ql0, ql1) =
            (0.0, Ql { l: 0, f: 0.0, tst1: 0.0 }, Ql { l: T - 1, f: 0.0, tst1: 0.0 });
        let rot = Rotation {
            p: 0.0,
            c: 0.0,
            c2: 0.0,
            c3: 0.0,
            s: 0.0,
            s2: 0.0,
            el1: 0.0,
            dl1: 0.0,
            i: 0,
        };
        max_of(&[
            Self::Reduce { i: T - 1, part: Householder::Head }.ops(),
            Self::Reduce { i: T - 1, part: Householder::Similarity { j: 0, h } }.ops(),
            Self::Reduce { i: T - 1, part: Householder::Normalize { h } }.ops(),
            Self::Reduce { i: T - 1, part: Householder::Update { j: 0, h } }.ops(),
            Self::Accumulate { i: T - 2, part: Accumulation::Head }.ops(),
            Self::Accumulate { i: T - 2, part: Accumulation::Columns { j: 0 } }.ops(),
            Self::Finish.ops(),
            Self::QlFind(ql0).ops(),
            Self::QlFind(ql1).ops(),
            Self::QlShift { ql: ql0, m: 0, iter: 0 }.ops(),
            Self::QlRotate { ql: ql1, m: 0, iter: 0, rot }.ops(),
        ])
    }

    /// One unit; `Ok(Some(top))` when every eigenvalue is in d (`ws.ed`) and the
    /// eigenvectors in the T x T matrix, `top` the column of the largest (the first on ties).
    pub(super) fn step<const M: usize>(
        &mut self,
        ws: &mut FisherWorkspace<M>,
    ) -> Result<Option<usize>, FisherError> {
        let (d, e) = (&mut ws.ed, &mut ws.ee);
        let next = match *self {
            Self::Reduce { i, part } => {
                reduce(i, part, &mut matrix(&mut ws.flat, &mut ws.tail), d, e)
            }
            Self::Accumulate { i, part } => {
                accumulate(i, part, &mut matrix(&mut ws.flat, &mut ws.tail), d)
            }
            Self::Finish => {
                if let Some(last) = matrix(&mut ws.flat, &mut ws.tail).row_mut(T - 1) {
                    *d = *last;
                    *last = [0.0; T];
                    vset(last, T - 1, 1.0);
                }
                vset(e, 0, 0.0);
                Next::Unit(Self::QlStart)
            }
            Self::QlStart => {
                for k in 1..T {
                    let v = vget(e, k);
                    vset(e, k - 1, v);
                }
                vset(e, T - 1, 0.0);
                Next::Unit(Self::QlFind(Ql { l: 0, f: 0.0, tst1: 0.0 }))
            }
            Self::QlFind(ql) => find(ql, d, e),
            Self::QlShift { ql, m, iter } => shift(ql, m, iter, d, e)?,
            Self::QlRotate { ql, m, iter, rot } => {
                rotate(ql, m, iter, rot, &mut matrix(&mut ws.flat, &mut ws.tail), d, e)?
            }
        };
        match next {
            Next::Unit(eigen) => {
                *self = eigen;
                Ok(None)
            }
            Next::Top(top) => Ok(Some(top)),
        }
    }
}

/// What follows a unit.
enum Next {
    Unit(Eigen),
    /// The solver is done: the column of the largest eigenvalue.
    Top(usize),
}

/// A chunk of tred2's similarity transformation (`per` 14 instructions per row) or of its
/// rank-2 update (15) at step i from column j (up to i - j rows per column).
const fn chunk_ops(i: usize, j: usize, per: usize) -> u32 {
    let k = i.saturating_sub(j);
    ops(200 + min(k, EIG_CHUNK) * (50 + per * k))
}

/// At the last eigenvalue: the search for the largest.
const fn last_ops(l: usize) -> usize {
    if l + 1 >= T { 10 * T } else { 0 }
}

/// One unit of tred2's Householder reduction, step i (JAMA's tred2, loop by loop): a head
/// (O(i)), the similarity transformation in chunks of [`EIG_CHUNK`] columns, a normalisation
/// (O(i)) and the rank-2 update in chunks.
fn reduce(
    i: usize,
    part: Householder,
    v: &mut Matrix<'_>,
    d: &mut [f32; T],
    e: &mut [f32; T],
) -> Next {
    let part = match part {
        Householder::Head => match householder_head(i, v, d, e) {
            Some(h) => Householder::Similarity { j: 0, h },
            None => return after_reduction(i),
        },
        Householder::Similarity { j: from, h } => {
            let end = (from + EIG_CHUNK).min(i);
            for j in from..end {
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
            if end >= i {
                Householder::Normalize { h }
            } else {
                Householder::Similarity { j: end, h }
            }
        }
        Householder::Normalize { h } => {
            let mut f = 0.0f32;
            for (ej, dj) in e.iter_mut().zip(d.iter()).take(i) {
                *ej /= h;
                f += *ej * dj;
            }
            let hh = f / (h + h);
            for (ej, dj) in e.iter_mut().zip(d.iter()).take(i) {
                *ej -= hh * dj;
            }
            Householder::Update { j: 0, h }
        }
        Householder::Update { j: from, h } => {
            let end = (from + EIG_CHUNK).min(i);
            for j in from..end {
                let f = vget(d, j);
                let g = vget(e, j);
                v.for_rows(j, i, |k, row| {
                    let x = vget(row, j) - (f * vget(e, k) + g * vget(d, k));
                    vset(row, j, x);
                });
                vset(d, j, v.at(i - 1, j));
                v.set(i, j, 0.0);
            }
            if end < i {
                Householder::Update { j: end, h }
            } else {
                vset(d, i, h);
                return after_reduction(i);
            }
        }
    };
    Next::Unit(Eigen::Reduce { i, part })
}

/// tred2's head of Householder step i: the scale of d; the zero step (d and the matrix's row
/// i moved, `None`), or the Householder vector in d, `Some(h)` with h = |u|^2 / 2.
fn householder_head(
    i: usize,
    v: &mut Matrix<'_>,
    d: &mut [f32; T],
    e: &mut [f32; T],
) -> Option<f32> {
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
        return None;
    }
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
    Some(h)
}

/// The step after Householder step i: step i - 1, or the accumulation after step 1.
fn after_reduction(i: usize) -> Next {
    Next::Unit(if i <= 1 {
        Eigen::Accumulate { i: 0, part: Accumulation::Head }
    } else {
        Eigen::Reduce { i: i - 1, part: Householder::Head }
    })
}

/// One unit of tred2's accumulation of the transformations, step i (0 to T - 2): head,
/// columns in chunks of [`EIG_CHUNK`], tail.
fn accumulate(i: usize, part: Accumulation, v: &mut Matrix<'_>, d: &mut [f32; T]) -> Next {
    let part = match part {
        Accumulation::Head => {
            let vii = v.at(i, i);
            v.set(T - 1, i, vii);
            v.set(i, i, 1.0);
            let h = vget(d, i + 1);
            if h != 0.0 {
                v.for_rows(0, i + 1, |k, row| vset(d, k, vget(row, i + 1) / h));
                Accumulation::Columns { j: 0 }
            } else {
                Accumulation::Tail
            }
        }
        Accumulation::Columns { j: from } => {
            let end = (from + EIG_CHUNK).min(i + 1);
            for j in from..end {
                let mut g = 0.0f32;
                v.for_rows(0, i + 1, |_, row| g += vget(row, i + 1) * vget(row, j));
                v.for_rows(0, i + 1, |k, row| {
                    let x = vget(row, j) - g * vget(d, k);
                    vset(row, j, x);
                });
            }
            if end > i { Accumulation::Tail } else { Accumulation::Columns { j: end } }
        }
        Accumulation::Tail => {
            v.for_rows(0, i + 1, |_, row| vset(row, i + 1, 0.0));
            return Next::Unit(if i + 1 >= T - 1 {
                Eigen::Finish
            } else {
                Eigen::Accumulate { i: i + 1, part: Accumulation::Head }
            });
        }
    };
    Next::Unit(Eigen::Accumulate { i, part })
}

/// The search for the end m of the QL block from l: an iteration on l..=m, or d_l is an
/// eigenvalue.
fn find(mut ql: Ql, d: &mut [f32; T], e: &mut [f32; T]) -> Next {
    let l = ql.l;
    ql.tst1 = libm::fmaxf(ql.tst1, libm::fabsf(vget(d, l)) + libm::fabsf(vget(e, l)));
    let mut m = l;
    while m < T {
        if libm::fabsf(vget(e, m)) <= f32::EPSILON * ql.tst1 {
            break;
        }
        m += 1;
    }
    if m > l && m < T {
        Next::Unit(Eigen::QlShift { ql, m, iter: 0 })
    } else {
        eigenvalue(ql, d, e)
    }
}

/// d_l is an eigenvalue: record it, go to the next l (or pick the largest when done).
fn eigenvalue(ql: Ql, d: &mut [f32; T], e: &mut [f32; T]) -> Next {
    let l = ql.l;
    let v = vget(d, l) + ql.f;
    vset(d, l, v);
    vset(e, l, 0.0);
    if l + 1 < T {
        return Next::Unit(Eigen::QlFind(Ql { l: l + 1, ..ql }));
    }
    // The largest eigenvalue (first index on ties).
    let mut top = 0usize;
    let mut best = f32::NEG_INFINITY;
    for (k, &dk) in d.iter().enumerate() {
        if dk > best {
            best = dk;
            top = k;
        }
    }
    Next::Top(top)
}

/// The implicit shift of an iteration of tql2 on rows l..=m (O(T)).
fn shift(
    mut ql: Ql,
    m: usize,
    iter: u32,
    d: &mut [f32; T],
    e: &[f32; T],
) -> Result<Next, FisherError> {
    let iter = iter + 1;
    if iter > QL_MAX_ITERATIONS {
        return Err(FisherError::NoConvergence);
    }
    let l = ql.l;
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
    ql.f += h;
    let rot = Rotation {
        p: vget(d, m),
        c: 1.0,
        c2: 1.0,
        c3: 1.0,
        s: 0.0,
        s2: 0.0,
        el1: vget(e, l + 1),
        dl1: vget(d, l + 1),
        i: m,
    };
    Ok(Next::Unit(Eigen::QlRotate { ql, m, iter, rot }))
}

/// Up to [`EIG_CHUNK`] / 2 Givens rotations of an iteration of tql2 on rows l..=m (each
/// rotating two eigenvector columns); the last closes the iteration and tests convergence.
fn rotate(
    ql: Ql,
    m: usize,
    iter: u32,
    mut q: Rotation,
    v: &mut Matrix<'_>,
    d: &mut [f32; T],
    e: &mut [f32; T],
) -> Result<Next, FisherError> {
    let l = ql.l;
    let mut n_rot = 0usize;
    while q.i > l && n_rot < QL_ROTATIONS {
        q.i -= 1;
        n_rot += 1;
        let i = q.i;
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
    if q.i > l {
        return Ok(Next::Unit(Eigen::QlRotate { ql, m, iter, rot: q }));
    }
    let p = -q.s * q.s2 * q.c3 * q.el1 * vget(e, l) / q.dl1;
    vset(e, l, q.s * p);
    vset(d, l, q.c * p);
    if !(p.is_finite() && ql.f.is_finite() && vget(d, l).is_finite()) {
        return Err(FisherError::NonFinite);
    }
    Ok(if libm::fabsf(vget(e, l)) <= f32::EPSILON * ql.tst1 {
        eigenvalue(ql, d, e)
    } else {
        Next::Unit(Eigen::QlShift { ql, m, iter })
    })
}
