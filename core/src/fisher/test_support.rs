//! Test helpers shared by the core's tests (fisher's, and those of the modules that run a
//! map: consolidation, primitives, the executor): random trials, a map run to completion,
//! and a transition memory recorded from a constructed theta path.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::{FisherConfig, FisherError, FisherMap, FisherWeightMap, FisherWorkspace};
use crate::command::{DriftParams, GeneratorSnapshot, RandomWalkDrift};
use crate::memory::{Departure, Direction, Outcome, Trial};
use crate::rng::{open_unit_f32, rng_from_seed};

/// A trial whose window starts at a random generator state (random rng state and
/// commands).
pub(crate) fn random_trial<const M: usize>(seed: u64, outcome: Outcome) -> Trial<M> {
    let mut rng = rng_from_seed(seed);
    let mut levels = [0u8; M];
    for k in levels.iter_mut() {
        *k = (open_unit_f32(&mut rng) * 0.6 * 255.0) as u8;
    }
    let mut rng_state = [0u8; 16];
    for (k, b) in rng_state.iter_mut().enumerate() {
        *b = (open_unit_f32(&mut rng) * 255.0) as u8 ^ k as u8;
    }
    Trial {
        snapshot: GeneratorSnapshot { rng_state, levels, phase: 0 },
        replay_offset: (seed % 10) as u8,
        window_start_step: 1000 + seed,
        departure: Departure { tick: seed, from: 0, to: 1, direction: Direction::Next },
        outcome,
        resolved_after_ticks: (seed % 97) as u16,
    }
}

/// Runs a map to completion with a budget per call; returns it and the largest call.
pub(crate) fn run<const M: usize>(
    params: DriftParams,
    config: FisherConfig,
    s: &[Trial<M>],
    f: &[Trial<M>],
    budget: u32,
) -> (Result<FisherMap<M>, FisherError>, u32, u32) {
    let mut ws = Box::new(FisherWorkspace::<M>::new());
    let mut map = match FisherWeightMap::begin(params, config, s, f) {
        Ok(m) => m,
        Err(e) => return (Err(e), 0, 0),
    };
    let mut max = 0;
    let mut calls = 0;
    loop {
        match map.work(&mut ws, s, f, budget) {
            Ok(p) => {
                calls += 1;
                max = max.max(p.spent_ops);
                if p.done {
                    return (Ok(*map.result().unwrap()), max, calls);
                }
            }
            Err(e) => return (Err(e), max, calls),
        }
    }
}

/// A memory fed by a constructed theta path between A (0 deg) and B (80 deg): departures
/// from A towards B that either reach B (success) or come back (failure), with the
/// paper's random walk as the commands.
pub(crate) fn recorded_memory<const M: usize>(
    seed: u64,
    rounds: usize,
) -> (crate::memory::TransitionMemory<M>, crate::states::StableStates) {
    use crate::learning::LearningConfig;
    use crate::states::{Region, StableStates};
    let cfg = LearningConfig::default();
    let mut st = StableStates::new(&cfg);
    let r = |p: f32, l: f32, u: f32| Region {
        peak_rad: p.to_radians(),
        lower_rad: l.to_radians(),
        upper_rad: u.to_radians(),
        weight: 0.4,
    };
    st.set_regions(&[r(0.5, 0.0, 10.0), r(80.0, 70.0, 90.0), r(200.0, 150.0, 250.0)]).unwrap();
    let mut mem = crate::memory::TransitionMemory::<M>::new(&cfg);
    let mut g = RandomWalkDrift::<M>::new(DriftParams::PAPER, seed).unwrap();
    let mut rng = rng_from_seed(seed ^ 0x55);
    let mut tick = 0u64;
    let mut run = |deg: f32, n: usize, mem: &mut crate::memory::TransitionMemory<M>| {
        for _ in 0..n {
            tick += 1;
            mem.observe(tick, deg.to_radians(), &st, &g);
            g.step();
        }
    };
    for _ in 0..rounds {
        run(5.0, 70, &mut mem);
        run(40.0, 8, &mut mem);
        if open_unit_f32(&mut rng) < 0.5 {
            run(80.0, 70, &mut mem);
            run(40.0, 8, &mut mem);
        }
    }
    run(5.0, 70, &mut mem);
    (mem, st)
}
