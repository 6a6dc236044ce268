//! Start postures of a recorded run: which ticks to start a realisation from, and the plant
//! states at those ticks, reached by simulating the run again bit for bit.
//!
//! A start is a tick at which the body had been in a stable state for
//! [`START_DWELL_TICKS`], after the first [`SETTLE_TICKS`], at least [`START_SPACING_TICKS`]
//! after the previous start of that state, and never within [`OWN_TRIAL_MARGIN_TICKS`] of an
//! excluded departure (the trial whose commands are played, or every stored trial whose
//! commands are played from these starts). `rollover realize` and `rollover authority` both
//! choose their starts here, so "another start" means the same thing in both.

use crate::body::{Body, BodyParams};
use crate::engine::{CommandKind, Explorer};
use crate::output;
use crate::plant::{PlantConfig, PlantState};
use crate::progress::{self, Count};
use crate::results::explore;
use crate::run_memory::{self, MemorySource, RunMemory};
use anyhow::{Result, anyhow, bail};
use rollover_core::MUSCLES;
use rollover_core::command::RandomWalkDrift;
use rollover_core::config::TICKS_PER_SECOND;
use rollover_core::executor::state_label;
use rollover_core::memory::Trial;
use rollover_core::states::StableStates;
use std::path::Path;

/// A start posture needs this many ticks in the start state before it (0.5 s: the body has
/// settled there, not passing through).
pub const START_DWELL_TICKS: usize = TICKS_PER_SECOND as usize / 2;
/// Start postures of one state are at least this far apart (4 s: twice a trial window, so
/// no two starts share the commands that shaped their posture; the side-lying states of a
/// 3000 s run then still give 20 starts).
pub const START_SPACING_TICKS: usize = 4 * TICKS_PER_SECOND as usize;
/// No start posture in the first ticks of the run (10 s), while the body settles from the
/// pose it was built in.
pub const SETTLE_TICKS: usize = 10 * TICKS_PER_SECOND as usize;
/// No start posture within this many ticks of an excluded departure (10 s).
pub const OWN_TRIAL_MARGIN_TICKS: u64 = 10 * TICKS_PER_SECOND as u64;

/// Every possible start in state `label` (indices into `thetas` = tick - 1), in run order:
/// dwelling, settled, spaced, away from every tick of `exclude` (departure ticks).
pub fn candidates(thetas: &[f32], states: &StableStates, label: u8, exclude: &[u64]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut dwell = 0usize;
    let mut last: Option<usize> = None;
    for (i, &th) in thetas.iter().enumerate() {
        let inside = th.is_finite() && state_label(states.states(), th) == Some(label);
        dwell = if inside { dwell + 1 } else { 0 };
        let tick = i as u64 + 1;
        let near = exclude.iter().any(|&d| d > 0 && tick.abs_diff(d) <= OWN_TRIAL_MARGIN_TICKS);
        if dwell >= START_DWELL_TICKS
            && i >= SETTLE_TICKS
            && !near
            && last.is_none_or(|l| i - l >= START_SPACING_TICKS)
        {
            out.push(i);
            last = Some(i);
        }
    }
    out
}

/// Up to `n` of `candidates`, evenly spaced over them, so that starts come from the whole run.
pub fn spread(candidates: &[usize], n: usize) -> Vec<usize> {
    if candidates.len() <= n {
        return candidates.to_vec();
    }
    (0..n).map(|k| candidates[k * candidates.len() / n]).collect()
}

/// Up to `n` starts in state `label`, spread over the run, away from the departures `exclude`.
pub fn start_ticks(
    thetas: &[f32],
    states: &StableStates,
    label: u8,
    exclude: &[u64],
    n: usize,
) -> Vec<usize> {
    spread(&candidates(thetas, states, label, exclude), n)
}

/// A recorded random-walk run opened to be played again in its body: what `rollover
/// realize`, `authority` and `successes` start from.
pub struct Recorded {
    /// The run's summary.json.
    pub explored: explore::Summary,
    /// Its controller, states, memory and thetas.
    pub run: RunMemory,
    /// The body it was recorded with (its age and strength).
    pub body: Body,
}

/// Opens run `dir` with trials from `memory`. Refuses, before any work, a run that is not
/// the random walk (`needed`: what the caller needs of it, "primitives", "stored successes")
/// and one recorded with another plant than this build's, as far as its summary says
/// (physics step, solver iterations; runs recorded before the summary held the iterations
/// had 3): a clear error up front instead of a divergence after minutes of re-simulation.
pub fn open_recorded(dir: &Path, memory: MemorySource, needed: &str) -> Result<Recorded> {
    let explored: explore::Summary = output::read_json(&dir.join("summary.json"))?;
    let plant = PlantConfig::default();
    let iterations = explored.solver_iterations.unwrap_or(3);
    if iterations as usize != plant.solver_iterations
        || explored.physics_step_s.to_bits() != plant.physics_step_s.to_bits()
    {
        bail!(
            "{}: recorded with {} solver iterations and a {} s step, this build's plant has {} and {} s (issue 25): run explore again",
            dir.display(),
            iterations,
            explored.physics_step_s,
            plant.solver_iterations,
            plant.physics_step_s
        );
    }
    if explored.commands != CommandKind::RandomWalk {
        bail!("{}: only random-walk runs have {needed}", dir.display());
    }
    let run = run_memory::load(dir, memory)?;
    let body = Body::new(BodyParams {
        strength: explored.strength,
        ..BodyParams::at_age(explored.age_months)
    })
    .map_err(|e| anyhow!("{e}"))?;
    Ok(Recorded { explored, run, body })
}

/// Simulates the run again from its first tick and returns the plant's state after each of
/// `ticks` (sorted indices into the recorded thetas). Every tick's theta must equal the
/// recorded bits, else the body or its build changed since the run and this is an error.
pub fn resimulate(body: &Body, run: &RunMemory, ticks: &[usize]) -> Result<Vec<PlantState>> {
    let Some(&last) = ticks.last() else { return Ok(Vec::new()) };
    let mut explorer = Explorer::with_controller(body, PlantConfig::default(), run.header.config)?;
    let bar = progress::bar(last as u64 + 1, "start postures", Count::Percent);
    let mut out = Vec::with_capacity(ticks.len());
    let mut next = 0;
    for i in 0..=last {
        explorer.step().map_err(|e| anyhow!("re-simulating tick {}: {e}", i + 1))?;
        let theta = explorer.answer().and_then(|a| a.theta).unwrap_or(f32::NAN);
        let recorded = run.thetas.get(i).copied().unwrap_or(f32::NAN);
        if theta.to_bits() != recorded.to_bits() {
            bail!(
                "re-simulating the run diverged at tick {} (theta {} rad, recorded {}): the body \
                 or its build changed since the run was recorded; run explore again",
                i + 1,
                theta,
                recorded
            );
        }
        while next < ticks.len() && ticks[next] == i {
            out.push(explorer.plant().snapshot());
            next += 1;
        }
        if i % 1000 == 0 {
            bar.set_position(i as u64);
        }
    }
    bar.finish_and_clear();
    Ok(out)
}

/// Ticks from a trial's departure to the first tick theta is in its target region.
pub fn entry_ticks(thetas: &[f32], states: &StableStates, trial: &Trial<MUSCLES>) -> Option<u32> {
    let d = trial.departure;
    let first = usize::try_from(d.tick).ok()?.checked_sub(1)?;
    thetas
        .get(first..)?
        .iter()
        .position(|&th| th.is_finite() && state_label(states.states(), th) == Some(d.to))
        .map(|k| k as u32)
}

/// The index into the recorded thetas of the tick before generator step `step` ran (the
/// generator steps once per good exploration tick; rejected frames are NaN).
pub fn tick_of_step(thetas: &[f32], step: u64) -> Option<usize> {
    let mut good = 0u64;
    for (i, th) in thetas.iter().enumerate() {
        if th.is_finite() {
            if good == step {
                return i.checked_sub(1);
            }
            good += 1;
        }
    }
    None
}

/// A stored trial's recorded commands from its window's first column, `len` columns (the
/// generator runs on past the window exactly as it did in the run, which explored
/// throughout).
pub fn recorded_columns(
    t: &Trial<MUSCLES>,
    run: &RunMemory,
    len: u32,
) -> Result<Vec<[f32; MUSCLES]>> {
    let mut g = RandomWalkDrift::<MUSCLES>::new(run.header.config.drift, 0)
        .map_err(|e| anyhow!("generator: {e}"))?;
    g.restore(&t.snapshot);
    for _ in 0..t.replay_offset {
        g.step();
    }
    let mut column = [0.0f32; MUSCLES];
    Ok((0..len)
        .map(|_| {
            g.step_into(&mut column);
            column
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::states;

    #[test]
    fn start_postures_dwell_spread_out_and_avoid_the_excluded_departures() {
        // 600 s in B (180 deg) with a 2 s excursion every 100 s.
        let n = 600 * TICKS_PER_SECOND as usize;
        let thetas: Vec<f32> = (0..n)
            .map(|i| if i % 5000 < 100 { 230f32.to_radians() } else { 180f32.to_radians() })
            .collect();
        let s = states();
        let excluded = [20_000u64, 21_000];
        let ticks = start_ticks(&thetas, &s, 1, &excluded, 20);
        assert_eq!(ticks.len(), 20);
        for w in ticks.windows(2) {
            assert!(w[1] - w[0] >= START_SPACING_TICKS, "{w:?}");
        }
        for &t in &ticks {
            assert!(t >= SETTLE_TICKS, "{t}");
            for d in excluded {
                assert!((t as u64 + 1).abs_diff(d) > OWN_TRIAL_MARGIN_TICKS, "{t}");
            }
            // Half a second in B before it.
            assert!(t + 1 >= START_DWELL_TICKS);
            assert!(thetas[t + 1 - START_DWELL_TICKS..=t].iter().all(|&x| x == thetas[t]));
        }
        assert!(ticks.last().copied().unwrap_or(0) > n / 2, "starts come from the whole run");
        assert!(start_ticks(&thetas, &s, 0, &[], 20).is_empty(), "never in A");
        // spread keeps the first and takes evenly from the rest.
        let all = candidates(&thetas, &s, 1, &[]);
        assert!(all.len() > 20);
        assert_eq!(spread(&all, 20).first(), all.first());
        assert_eq!(spread(&all[..5], 20), all[..5].to_vec());
    }

    #[test]
    fn generator_steps_skip_rejected_frames() {
        let thetas = [0.1, f32::NAN, 0.2, 0.3, f32::NAN, 0.4];
        // Steps run on the good ticks 0, 2, 3, 5.
        assert_eq!(tick_of_step(&thetas, 0), None);
        assert_eq!(tick_of_step(&thetas, 1), Some(1));
        assert_eq!(tick_of_step(&thetas, 2), Some(2));
        assert_eq!(tick_of_step(&thetas, 3), Some(4));
        assert_eq!(tick_of_step(&thetas, 4), None);
    }
}
