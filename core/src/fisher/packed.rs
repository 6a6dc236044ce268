//! Element access that cannot panic (a miss reads 0 and writes nothing: there are no
//! panics on the tick path), and packed lower triangles: row i holds its i + 1 elements
//! (i, 0..=i), from index [`tri`]`(i)`.

use crate::command::command_of;

/// Index of row i of a packed lower triangle.
pub(super) const fn tri(i: usize) -> usize {
    i * (i + 1) / 2
}

/// a . b, summed in index order.
pub(super) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut s = 0.0f32;
    for (x, y) in a.iter().zip(b) {
        s += x * y;
    }
    s
}

/// The column of command levels `h` ([`command_of`]) dotted with `w`, summed in index order.
pub(super) fn dot_levels(h: &[u8], w: &[f32]) -> f32 {
    let mut s = 0.0f32;
    for (&k, y) in h.iter().zip(w) {
        s += command_of(k) * y;
    }
    s
}

/// Element i of v, 0 outside.
pub(super) fn vget(v: &[f32], i: usize) -> f32 {
    v.get(i).copied().unwrap_or(0.0)
}

/// Sets element i of v to x (nothing outside).
pub(super) fn vset(v: &mut [f32], i: usize, x: f32) {
    if let Some(e) = v.get_mut(i) {
        *e = x;
    }
}

/// Row i (i + 1 values) of the packed lower triangle `p`.
pub(super) fn prow(p: &[f32], i: usize) -> &[f32] {
    p.get(tri(i)..tri(i) + i + 1).unwrap_or(&[])
}

/// Row i of the packed lower triangle `p`, mutable.
pub(super) fn prow_mut(p: &mut [f32], i: usize) -> &mut [f32] {
    p.get_mut(tri(i)..tri(i) + i + 1).unwrap_or(&mut [])
}

/// Element (i, j), j <= i, of the packed lower triangle `p`.
pub(super) fn pget(p: &[f32], i: usize, j: usize) -> f32 {
    vget(p, tri(i) + j)
}
