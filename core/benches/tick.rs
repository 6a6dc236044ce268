//! One exploration tick at M = 146: frame check, theta, 146 normal draws; and every tick of
//! a whole run through the controller's modes (`modes_m146`, printed as `mode ...` lines).
//! Run: `cargo bench -p rollover-core --bench tick` (or `scripts/bench-controller.sh`).

// Benchmarks are not shipped code: unwrap on a constant configuration is fine here.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use rollover_core::{Controller, ControllerConfig, MUSCLES, SensorFrame};
use std::hint::black_box;
use std::time::Instant;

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

criterion_group!(benches, modes, explore_tick, generator_step, head_direction);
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

/// The on-target scenario's toy plant (firmware-api `scenario::ToyPlant`, which this crate
/// cannot depend on): one rotational degree of freedom with four wells at 0, 90, 180 and 270
/// degrees, pushed by a fixed weighted sum of the commands, 10 substeps of 2 ms per tick.
struct ToyPlant {
    theta: f32,
    omega: f32,
    weights: [f32; MUSCLES],
    seq: u32,
}

impl ToyPlant {
    fn new() -> Self {
        let weights = core::array::from_fn(|i| ((i * 37 % 19) as f32 - 9.0) / 9.0);
        Self { theta: core::f32::consts::PI, omega: 0.0, weights, seq: 0 }
    }

    fn frame(&self) -> SensorFrame {
        let noise = (self.seq.wrapping_mul(2_654_435_761) >> 22) as f32 * 1e-6;
        let (s, c) = (libm::sinf(self.theta), libm::cosf(self.theta));
        SensorFrame {
            seq: self.seq,
            time_us: self.seq as u64 * rollover_core::config::TICK_US,
            gravity_head: [9.81 * c, 9.81 * s, 0.3 + noise],
        }
    }

    fn tick(&mut self, activation: &[f32; MUSCLES]) -> SensorFrame {
        let drive: f32 = self.weights.iter().zip(activation).map(|(w, a)| w * (a - 0.18)).sum();
        for _ in 0..10 {
            let alpha = 2.2 * drive - 3.0 * self.omega - 6.0 * libm::sinf(4.0 * self.theta);
            self.omega += 0.002 * alpha;
            self.theta = rollover_core::sense::wrap_angle(self.theta + 0.002 * self.omega);
        }
        self.seq = self.seq.wrapping_add(1);
        self.frame()
    }
}

/// Nanoseconds of every tick of a run like the on-target scenario's (60,000 ticks exploring
/// with learning, the automatic consolidation at the scenario's 2,000 ops per tick, 100 ticks
/// of rest, one chain played), per mode: median, p99 and max. Each tick is timed once with
/// `Instant` (the max is dominated by preemption on a shared machine; the instruction counts
/// of scripts/m4f-insns.sh are the deterministic worst case).
fn modes(c: &mut Criterion) {
    use rollover_core::controller::{Chain, Mode, Request};
    let config = ControllerConfig {
        seed: 2007,
        explore_ticks: 60_000,
        consolidation_ops_per_tick: 2_000,
        ..ControllerConfig::default()
    };
    let mut controller = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut plant = ToyPlant::new();
    let mut frame = plant.frame();
    let mut times: [Vec<u64>; 4] = Default::default();
    let mut rested = 0;
    let mut executed = false;
    for _ in 0..400_000 {
        let mode = controller.mode();
        let t0 = Instant::now();
        let out = controller.tick(black_box(&frame));
        let dt = t0.elapsed().as_nanos() as u64;
        let activation = out.activation;
        times[mode as usize].push(dt);
        if controller.mode() == Mode::Rest {
            rested += 1;
            if !executed && rested >= 100 {
                executed = true;
                let chain = (0..6u8)
                    .flat_map(|a| (0..6u8).map(move |b| [a, b]))
                    .filter(|[a, b]| a != b)
                    .find_map(|l| {
                        let chain = Chain::new(&l)?;
                        controller.request(Request::Execute(chain)).ok().map(|_| chain)
                    });
                println!("mode run: chain {:?}", chain.map(|c| c.labels().to_vec()));
            } else if executed && rested >= 200 {
                break;
            }
        }
        frame = plant.tick(&activation);
    }
    for (mode, t) in Mode::ALL.iter().zip(times.iter_mut()) {
        if t.is_empty() {
            println!("mode {:<12} ticks 0", mode.name());
            continue;
        }
        t.sort_unstable();
        let at = |q: f64| t[((t.len() - 1) as f64 * q) as usize];
        println!(
            "mode {:<12} ticks {:>7}  median {:>8} ns  p99 {:>8} ns  p99.9 {:>8} ns  max {:>9} ns",
            mode.name(),
            t.len(),
            at(0.5),
            at(0.99),
            at(0.999),
            t[t.len() - 1]
        );
    }
    // Criterion needs one measured function per entry; the run above is the figure.
    c.bench_function("modes_m146_run_printed_above", |b| b.iter(|| black_box(1)));
}
