//! The cost model of the sliced computation: what an op is, and the largest unit.
//!
//! [`FisherWeightMap::work`](super::FisherWeightMap::work) spends a budget of *ops*, one unit
//! at a time. An op stands for at most [`INSNS_PER_OP`] Cortex-M4F instructions: each unit is
//! charged, before it runs, an upper bound of the instructions it executes (with its share of
//! the loop of `work`: the charge itself and the dispatch), so that the ops of a call bound
//! its instructions. The charge of a unit sits next to its work, in the room that does it
//! (each cursor's `ops`, for the unit it is about to do). Each is an upper envelope (plus 3 to
//! 10 %) of the instruction counts measured per unit under QEMU, in the firmware image
//! running the on-target scenario (three maps of 10 trials at M = 146) and in one running
//! synthetic maps of 3, 12, 16 and 32 trials, with the unit's size (its row, column chunk,
//! block or trial count) as the variable; in these loops one f32 multiply-add with its loads
//! and loop overhead takes 4.3 to 5.3 instructions.

use super::cholesky::Cholesky;
use super::columns::Columns;
use super::discriminant::Discriminant;
use super::eigen::Eigen;
use super::gram::Gram;
use super::lockstep::Restore;
use super::projection::Projection;
use super::scatter::Scatter;

/// Cortex-M4F instructions that one op stands for, at most.
pub(super) const INSNS_PER_OP: u32 = 5;

/// Ops of `insns` Cortex-M4F instructions, rounded up.
pub(super) const fn ops(insns: usize) -> u32 {
    (insns as u32).div_ceil(INSNS_PER_OP)
}

/// Ops charged for one normal draw of the generator (one muscle of one generator step): at
/// most 60 Cortex-M4F instructions (an op is at most 5). The f32 ziggurat takes about 46 per
/// draw; a 146-muscle step measured 6,700 to 8,330 instructions (10,000 steps under QEMU, the
/// tails' `slow_path` and `expf` included).
pub const DRAW_OPS: u32 = 12;

/// The smaller of a and b (`Ord::min` is not `const`).
pub(super) const fn min(a: usize, b: usize) -> usize {
    if a < b { a } else { b }
}

/// The largest of `charges` (0 if none).
pub(super) const fn max_of(charges: &[u32]) -> u32 {
    let mut max = 0;
    let mut k = 0;
    while k < charges.len() {
        if charges[k] > max {
            max = charges[k];
        }
        k += 1;
    }
    max
}

/// The largest ops one unit of work can cost: the largest charge of any unit of a map of up
/// to [`FISHER_MAX_TRIALS`](crate::config::FISHER_MAX_TRIALS) trials, the largest of every
/// room's (so a call of [`FisherWeightMap::work`](super::FisherWeightMap::work) costs at most
/// the larger of its budget and N plus this, and the set-up on the first call).
pub const fn max_unit_ops<const M: usize>() -> u32 {
    max_of(&[
        Restore::max_ops::<M>(),
        Scatter::max_ops::<M>(),
        // S_W,reg = L L'.
        Cholesky::max_ops(M, 0),
        Columns::max_ops::<M>(),
        Gram::max_ops::<M>(),
        Eigen::max_ops(),
        Projection::max_ops::<M>(),
        Discriminant::max_ops::<M>(),
    ])
}
