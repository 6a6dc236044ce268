//! Consolidation work at M = 146: the Fisher weight map and the primitive of one transition
//! with 16 + 16 trials (the paper's largest classes, Table 1), whole and in bounded slices,
//! and a [`Consolidation`] walk over a recorded memory. Run:
//! `cargo bench -p rollover-core --bench consolidation`.
//!
//! Criterion gives the medians; the largest slice is measured separately (every call timed
//! with `Instant` over whole computations at the slice budget) and printed as `worst-case ...`
//! lines, with the RAM of the workspace and the state machines. The machine is shared, so a
//! single call can be preempted: the robust figure takes, for each call of the (deterministic)
//! sequence, the fastest of 7 repetitions, then the slowest call.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use rollover_core::command::{DriftParams, RandomWalkDrift};
use rollover_core::config::MUSCLES;
use rollover_core::consolidate::{Consolidation, ConsolidationConfig};
use rollover_core::fisher::{FisherConfig, FisherWeightMap, FisherWorkspace, max_unit_ops};
use rollover_core::learning::LearningConfig;
use rollover_core::memory::{Departure, Direction, Outcome, TransitionMemory, Trial};
use rollover_core::primitive::{Primitive, STATIONARY_MEAN_COMMAND, WeightConvention};
use rollover_core::states::{Region, StableStates};
use std::hint::black_box;
use std::time::{Duration, Instant};

const M: usize = MUSCLES;
/// The slice budget of the per-call measurement (ops, see `rollover_core::fisher`).
const BUDGET: u32 = 20_000;

/// 16 + 16 trials whose windows start at stationary states of the paper's random walk.
fn trials() -> (Vec<Trial<M>>, Vec<Trial<M>>) {
    let mut g = RandomWalkDrift::<M>::new(DriftParams::PAPER, 11).unwrap();
    for _ in 0..2000 {
        g.step();
    }
    let mut all = Vec::new();
    for k in 0..32u64 {
        for _ in 0..150 {
            g.step();
        }
        let outcome = if k % 2 == 0 { Outcome::Success } else { Outcome::Failure };
        all.push(Trial {
            snapshot: g.snapshot(),
            replay_offset: (k % 10) as u8,
            window_start_step: 2000 + 150 * k,
            departure: Departure { tick: k, from: 2, to: 1, direction: Direction::Prev },
            outcome,
            resolved_after_ticks: 40,
        });
    }
    all.into_iter().partition(|t| t.outcome == Outcome::Success)
}

/// One transition: the map, then the primitive of its representative at C = 0.9. Returns
/// the per-call ops and durations.
fn one_transition(
    ws: &mut FisherWorkspace<M>,
    s: &[Trial<M>],
    f: &[Trial<M>],
    budget: u32,
) -> (Primitive<M>, Vec<(u32, Duration)>) {
    let mut calls = Vec::new();
    let mut map =
        FisherWeightMap::begin(DriftParams::PAPER, FisherConfig::default(), s, f).unwrap();
    loop {
        let t0 = Instant::now();
        let p = map.work(ws, s, f, budget).unwrap();
        calls.push((p.spent_ops, t0.elapsed()));
        if p.done {
            break;
        }
    }
    let r = map.result().unwrap();
    let t0 = Instant::now();
    let prim = Primitive::build(
        &s[r.representative as usize],
        &r.weights,
        0.9,
        WeightConvention::Magnitude,
        DriftParams::PAPER,
        STATIONARY_MEAN_COMMAND,
        rollover_core::consolidate::PRIMITIVE_TICKS_COVERING_TRANSIT,
    )
    .unwrap();
    calls.push((0, t0.elapsed()));
    (prim, calls)
}

/// A memory fed by a path between A (0 deg) and B (80 deg), with a third state C.
fn recorded() -> (TransitionMemory<M>, StableStates) {
    let cfg = LearningConfig::default();
    let mut st = StableStates::new(&cfg);
    let r = |p: f32, l: f32, u: f32| Region {
        peak_rad: p.to_radians(),
        lower_rad: l.to_radians(),
        upper_rad: u.to_radians(),
        weight: 0.4,
    };
    st.set_regions(&[r(0.5, 0.0, 10.0), r(80.0, 70.0, 90.0), r(200.0, 150.0, 250.0)]).unwrap();
    let mut mem = TransitionMemory::<M>::new(&cfg);
    let mut g = RandomWalkDrift::<M>::new(DriftParams::PAPER, 3).unwrap();
    let mut tick = 0u64;
    let mut run = |deg: f32, n: usize, mem: &mut TransitionMemory<M>| {
        for _ in 0..n {
            tick += 1;
            mem.observe(tick, deg.to_radians(), &st, &g);
            g.step();
        }
    };
    for k in 0..40 {
        run(5.0, 70, &mut mem);
        run(40.0, 8, &mut mem);
        if (k * 7) % 3 != 0 {
            run(80.0, 70, &mut mem);
            run(40.0, 8, &mut mem);
        }
    }
    run(5.0, 70, &mut mem);
    (mem, st)
}

fn bench(c: &mut Criterion) {
    let (s, f) = trials();
    let mut ws = Box::new(FisherWorkspace::<M>::new());

    // Worst case per call at the slice budget, over 7 whole computations.
    let reps = 7;
    let mut best: Vec<Duration> = Vec::new();
    let mut worst_raw = Duration::ZERO;
    let mut worst_ops = 0u32;
    let mut total = Duration::ZERO;
    for _ in 0..reps {
        let t0 = Instant::now();
        let (_, calls) = one_transition(&mut ws, &s, &f, BUDGET);
        total += t0.elapsed();
        if best.is_empty() {
            best = vec![Duration::MAX; calls.len()];
        }
        for (b, (ops, t)) in best.iter_mut().zip(calls) {
            *b = (*b).min(t);
            worst_raw = worst_raw.max(t);
            worst_ops = worst_ops.max(ops);
        }
    }
    let worst = best.iter().copied().max().unwrap_or_default();
    println!(
        "worst-case slice (16+16 trials, M = {M}, budget {BUDGET} ops): {worst_ops} ops, \
         {:.1} us (fastest of {reps} per call; raw max {:.1} us); {} calls per transition, \
         {:.2} ms per transition in slices (mean of {reps}); max unit {} ops",
        worst.as_secs_f64() * 1e6,
        worst_raw.as_secs_f64() * 1e6,
        best.len(),
        total.as_secs_f64() * 1e3 / reps as f64,
        max_unit_ops::<M>()
    );
    let total_ops: u64 = one_transition(&mut ws, &s, &f, BUDGET).1.iter().map(|c| c.0 as u64).sum();
    println!("ops per transition (16+16 trials, M = {M}): {total_ops}");
    println!(
        "RAM: FisherWorkspace<{M}> {} B, FisherWeightMap<{M}> {} B, Consolidation<{M}> {} B, \
         Primitive<{M}> {} B",
        size_of::<FisherWorkspace<M>>(),
        size_of::<FisherWeightMap<M>>(),
        size_of::<Consolidation<M>>(),
        size_of::<Primitive<M>>()
    );

    let mut g = c.benchmark_group("consolidation");
    g.sample_size(20);
    g.bench_function("one transition 16+16 trials M=146 (one call)", |b| {
        b.iter(|| black_box(one_transition(&mut ws, &s, &f, u32::MAX).0))
    });
    g.bench_function("one transition 16+16 trials M=146 (20k-op slices)", |b| {
        b.iter(|| black_box(one_transition(&mut ws, &s, &f, BUDGET).0))
    });
    let (mem, st) = recorded();
    g.bench_function("Consolidation walk, recorded memory (3 states, AtoB 8+8) M=146", |b| {
        b.iter(|| {
            let mut cons =
                Consolidation::<M>::new(ConsolidationConfig::default(), DriftParams::PAPER)
                    .unwrap();
            while !cons.work(&mut ws, &mem, &st, BUDGET).unwrap().done {}
            black_box(cons.library().len())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
