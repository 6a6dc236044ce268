//! Learning work per tick at M = 146 and K_max = 6: the density refit slice, the stable-state
//! scan slice, the transition memory's per-tick observe, and the whole exploration tick with
//! learning. Run: `cargo bench -p rollover-core --bench learning`.
//!
//! Criterion gives the median; the worst case is measured separately (every call timed with
//! `Instant` over 20,000 calls, while the refit is fitting K = K_max) and printed as
//! `worst-case ...` lines.

// Benchmarks are not shipped code: unwrap on a constant configuration is fine here.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use rollover_core::config::{MAX_COMPONENTS, MUSCLES};
use rollover_core::density::{Component, DensityLearner, Mixture, Phase};
use rollover_core::learning::LearningConfig;
use rollover_core::memory::TransitionMemory;
use rollover_core::rng::{open_unit_f32, rng_from_seed, standard_normal};
use rollover_core::states::StableStates;
use rollover_core::{Controller, ControllerConfig, RandomWalkDrift, SensorFrame};
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Six peaks, so the model-order search runs all the way to K_max.
const PEAKS: [(f32, f32, f32); 6] = [
    (0.25, 10.0, 6.0),
    (0.2, 70.0, 8.0),
    (0.15, 130.0, 7.0),
    (0.15, 190.0, 9.0),
    (0.15, 250.0, 6.0),
    (0.1, 310.0, 8.0),
];

fn sample(rng: &mut rollover_core::rng::CoreRng) -> f32 {
    let u = open_unit_f32(rng);
    let mut acc = 0.0;
    let mut pick = PEAKS[5];
    for p in PEAKS {
        acc += p.0;
        if u < acc {
            pick = p;
            break;
        }
    }
    rollover_core::sense::wrap_angle((pick.1 + pick.2 * standard_normal(rng)).to_radians())
}

fn learner() -> DensityLearner {
    let mut d = DensityLearner::new(LearningConfig::default()).unwrap();
    let mut rng = rng_from_seed(1);
    for _ in 0..150_000 {
        d.observe(sample(&mut rng));
    }
    d
}

/// Advances (untimed) until the refit is fitting K = K_max.
fn to_kmax(d: &mut DensityLearner, budget: u32) {
    while d.phase() != (Phase::Fitting { k: MAX_COMPONENTS }) {
        d.work(budget);
    }
}

fn six() -> Mixture {
    let c: Vec<Component> = PEAKS
        .iter()
        .map(|&(w, m, s)| Component {
            weight: w,
            mean_rad: m.to_radians(),
            sigma_rad: s.to_radians(),
        })
        .collect();
    Mixture::new(&c).unwrap()
}

fn report(name: &str, mut times: Vec<Duration>) {
    times.sort();
    let n = times.len();
    println!(
        "worst-case {name}: median {:?}, p99 {:?}, max {:?} over {n} calls",
        times[n / 2],
        times[n * 99 / 100],
        times[n - 1]
    );
}

fn density_work(c: &mut Criterion) {
    let budget = LearningConfig::default().evals_per_tick;
    let mut d = learner();
    c.bench_function("density_work_slice_kmax", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                to_kmax(&mut d, budget);
                let t = Instant::now();
                black_box(d.work(black_box(budget)));
                total += t.elapsed();
            }
            total
        })
    });
    let mut times = Vec::with_capacity(20_000);
    for _ in 0..20_000 {
        to_kmax(&mut d, budget);
        let t = Instant::now();
        black_box(d.work(black_box(budget)));
        times.push(t.elapsed());
    }
    report("density_work_slice_kmax", times);
    let mut rng = rng_from_seed(2);
    c.bench_function("density_observe", |b| b.iter(|| d.observe(black_box(sample(&mut rng)))));
}

fn states_scan(c: &mut Criterion) {
    let budget = LearningConfig::default().evals_per_tick;
    let m = six();
    let mut s = StableStates::new(&LearningConfig::default());
    c.bench_function("states_scan_slice_kmax", |b| {
        b.iter(|| {
            if !s.scanning() {
                s.begin(&m);
            }
            black_box(s.work(black_box(budget)))
        })
    });
    let mut times = Vec::with_capacity(20_000);
    for _ in 0..20_000 {
        if !s.scanning() {
            s.begin(&m);
        }
        let t = Instant::now();
        black_box(s.work(black_box(budget)));
        times.push(t.elapsed());
    }
    report("states_scan_slice_kmax", times);
}

fn memory_observe(c: &mut Criterion) {
    let cfg = LearningConfig::default();
    let mut s = StableStates::new(&cfg);
    s.rescan(&six());
    let mut mem = Box::new(TransitionMemory::<MUSCLES>::new(&cfg));
    let mut g = RandomWalkDrift::<MUSCLES>::new(Default::default(), 1).unwrap();
    let mut rng = rng_from_seed(3);
    let mut theta = 0.0f32;
    let mut tick = 0u64;
    let mut step = |mem: &mut TransitionMemory<MUSCLES>| {
        tick += 1;
        theta = rollover_core::sense::wrap_angle(theta + 0.05 * standard_normal(&mut rng));
        mem.observe(tick, theta, &s, &g);
        g.step();
    };
    c.bench_function("memory_observe_m146", |b| b.iter(|| step(&mut mem)));
    let mut times = Vec::with_capacity(20_000);
    for _ in 0..20_000 {
        let t = Instant::now();
        step(&mut mem);
        times.push(t.elapsed());
    }
    report("memory_observe_m146 (incl. one generator step)", times);
}

fn learning_tick(c: &mut Criterion) {
    let mut controller = Box::new(Controller::<MUSCLES>::new(ControllerConfig::default()).unwrap());
    let mut rng = rng_from_seed(4);
    let mut seq = 0u32;
    let mut frame = || {
        let t = sample(&mut rng);
        seq = seq.wrapping_add(1);
        SensorFrame {
            seq,
            time_us: seq as u64 * rollover_core::config::TICK_US,
            gravity_head: [t.cos(), t.sin(), 0.1],
        }
    };
    // Warm up past the first refits so states and trials exist.
    for _ in 0..60_000 {
        let f = frame();
        controller.tick(&f);
    }
    c.bench_function("explore_tick_with_learning_m146", |b| {
        b.iter(|| {
            let f = frame();
            black_box(controller.tick(black_box(&f)).activation[0])
        })
    });
    let mut times = Vec::with_capacity(50_000);
    for _ in 0..50_000 {
        let f = frame();
        let t = Instant::now();
        black_box(controller.tick(black_box(&f)).activation[0]);
        times.push(t.elapsed());
    }
    report("explore_tick_with_learning_m146", times);
    println!(
        "sizes: Controller<146> {} B, DensityLearner {} B, StableStates {} B, TransitionMemory<146> {} B",
        std::mem::size_of::<Controller<MUSCLES>>(),
        std::mem::size_of::<DensityLearner>(),
        std::mem::size_of::<StableStates>(),
        std::mem::size_of::<TransitionMemory<MUSCLES>>()
    );
}

criterion_group!(benches, density_work, states_scan, memory_observe, learning_tick);
criterion_main!(benches);
