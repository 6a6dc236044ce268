//! One exploration tick at M = 146: frame check, theta, 146 normal draws.
//! Run: `cargo bench -p rollover-core --bench tick`.

// Benchmarks are not shipped code: unwrap on a constant configuration is fine here.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use rollover_core::{Controller, ControllerConfig, MUSCLES, SensorFrame};
use std::hint::black_box;

fn explore_tick(c: &mut Criterion) {
    let mut controller = Controller::<MUSCLES>::new(ControllerConfig::default()).unwrap();
    let mut seq = 0u32;
    // A slowly turning head, so theta changes every tick like on a rolling body.
    c.bench_function("explore_tick_m146", |b| {
        b.iter(|| {
            let angle = seq as f32 * 1e-3;
            let frame = SensorFrame {
                seq,
                time_us: seq as u64 * rollover_core::config::TICK_US,
                gravity_head: [libm::cosf(angle) * 9.81, libm::sinf(angle) * 9.81, 0.5],
            };
            seq = seq.wrapping_add(1);
            black_box(controller.tick(black_box(&frame)).activation[0])
        })
    });
}

criterion_group!(benches, explore_tick, generator_step, head_direction);
criterion_main!(benches);

fn generator_step(c: &mut Criterion) {
    let mut g = rollover_core::RandomWalkDrift::<MUSCLES>::new(Default::default(), 1).unwrap();
    c.bench_function("random_walk_step_m146", |b| b.iter(|| black_box(g.step()[0])));
}

fn head_direction(c: &mut Criterion) {
    let mut a = 0.0f32;
    c.bench_function("head_direction", |b| {
        b.iter(|| {
            a += 1e-3;
            black_box(rollover_core::sense::head_direction(black_box([a.cos(), a.sin(), 0.5])))
        })
    });
}
