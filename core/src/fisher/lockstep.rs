//! The lock-step regeneration of the trials ("trials are seeds", docs/DESIGN.md): every pass
//! (scatter, Gram, projection, discriminant) restores all N generators at their windows'
//! first column, then steps them together, one time column at a time, so that the class
//! means of a column are exact without a buffer per trial.

use super::cost::{DRAW_OPS, max_of, ops};
use super::workspace::Tail;
use super::{FisherError, Trials};
use crate::command::{DriftParams, ParamError, RandomWalkDrift, command_of};
use crate::memory::Trial;

/// The generators being restored: trial `trial`'s from its snapshot (`step` 0), then its
/// replay offset's steps (`step` 1..).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Restore {
    trial: usize,
    step: usize,
}

impl Restore {
    /// Trial 0 from its snapshot.
    pub(super) const START: Self = Self { trial: 0, step: 0 };

    /// The charge of the next unit: the shared storage switched to the generators if it holds
    /// G's rows (`holds_rows`), else a generator restored, or a step of one.
    pub(super) const fn ops<const M: usize>(&self, holds_rows: bool) -> u32 {
        if holds_rows {
            gens_switch_ops(M)
        } else if self.step == 0 {
            restore_ops(M)
        } else {
            step_ops(M)
        }
    }

    /// The largest charge of a unit.
    pub(super) const fn max_ops<const M: usize>() -> u32 {
        max_of(&[restore_ops(M), gens_switch_ops(M), step_ops(M)])
    }

    /// One unit; `Ok(true)` when every generator of the n trials is at its first column.
    pub(super) fn step<const M: usize>(
        &mut self,
        tail: &mut Tail<M>,
        trials: Trials<'_, M>,
        params: DriftParams,
        n: usize,
    ) -> Result<bool, FisherError> {
        if tail.holds_rows() {
            // A unit of its own: the shared storage goes from G's rows to the generators.
            tail.gens();
            return Ok(false);
        }
        let Some(trial) = trials.get(self.trial) else { return Ok(false) };
        let slot = tail.gens().get_mut(self.trial);
        if self.step == 0 {
            let g = start_generator(trial, params).map_err(FisherError::Params)?;
            if let Some(s) = slot {
                *s = Some(g);
            }
        } else if let Some(Some(g)) = slot {
            g.step();
        }
        self.step += 1;
        if self.step > trial.replay_offset as usize {
            self.step = 0;
            self.trial += 1;
            return Ok(self.trial >= n);
        }
        Ok(false)
    }
}

/// One generator step of the lock-step regeneration: M normal draws of at most 5 DRAW_OPS
/// instructions each (the ziggurat's tails included; 8,331 measured at most, 6,700 typical).
pub(super) const fn step_ops(m: usize) -> u32 {
    ops(160) + m as u32 * DRAW_OPS
}

/// A generator restored from its trial's snapshot (1,985 instructions in the firmware image;
/// 6,560 in the measuring image of the synthetic maps, which inlined it differently).
const fn restore_ops(m: usize) -> u32 {
    ops(200 + 45 * m)
}

/// The shared storage switched from G's rows to the generators, all `None` (7,500).
const fn gens_switch_ops(m: usize) -> u32 {
    ops(150 + 55 * m)
}

/// Generator `trial` one step on; its new column, as command levels ([`command_of`]).
pub(super) fn advance<const M: usize>(tail: &mut Tail<M>, trial: usize) -> Option<&[u8; M]> {
    match tail.gens().get_mut(trial) {
        Some(Some(g)) => Some(g.step()),
        _ => None,
    }
}

/// The generator of trial j at the window's first column.
pub(super) fn start_generator<const M: usize>(
    trial: &Trial<M>,
    params: DriftParams,
) -> Result<RandomWalkDrift<M>, ParamError> {
    // Mirrors `Trial::replay` (pinned by the test `lockstep_matches_trial_replay`); the
    // generator itself is kept so that its current column stays readable.
    let mut g = RandomWalkDrift::new(params, 0)?;
    g.restore(&trial.snapshot);
    Ok(g)
}

/// Muscle `i`'s command at the generators' current column, averaged over the first `ns`
/// generators (successes) and the next `n - ns` (`nf` failures), summed in trial order.
pub(super) fn class_means<const M: usize>(
    gens: &[Option<RandomWalkDrift<M>>],
    n: usize,
    ns: usize,
    nf: usize,
    i: usize,
) -> (f32, f32) {
    let mut s = 0.0f32;
    let mut f = 0.0f32;
    for (k, g) in gens.iter().take(n).enumerate() {
        let v = g.as_ref().and_then(|g| g.levels().get(i)).map_or(0.0, |&k| command_of(k));
        if k < ns {
            s += v;
        } else {
            f += v;
        }
    }
    (s / ns as f32, f / nf as f32)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::config::TRIAL_LEN;
    use crate::fisher::test_support::random_trial;
    use crate::memory::Outcome;

    #[test]
    fn lockstep_matches_trial_replay() {
        let t: Trial<16> = random_trial(7, Outcome::Success);
        let mut a = t.replay(DriftParams::PAPER).unwrap();
        let mut b = start_generator(&t, DriftParams::PAPER).unwrap();
        for _ in 0..t.replay_offset {
            b.step();
        }
        for _ in 0..TRIAL_LEN {
            b.step();
            assert_eq!(a.next_column().unwrap(), b.commands());
        }
    }
}
