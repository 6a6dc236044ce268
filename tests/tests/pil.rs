//! Processor in the loop: the Cortex-M4F image `rollover-m4f-pil` under QEMU, driven over its
//! emulated UART by `rollover_host_sim::pil::PilController`, next to the host build of the
//! core fed the same frames. Every output bit of every tick must agree:
//! - on the toy plant of the on-target scenario (exploration, the automatic consolidation,
//!   rest, requests refused and accepted, sensor faults), with the instructions per tick
//!   counted by QEMU's plugin;
//! - on the rapier body for 60 s of simulated time, the target's commands driving the body;
//! - on a line that drops, changes and inserts bytes: the link recovers (resends) and counts
//!   what it saw;
//! - late replies and a dead emulator are faults with a clear message, never a hang.
//!
//! Needs the thumbv7em-none-eabihf target, qemu-system-arm and a C compiler (README's test
//! command installs them); these tests fail (they do not skip) when one is missing.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_core::controller::{Chain, Request};
use rollover_core::{Controller, ControllerConfig, MUSCLES, SensorFrame};
use rollover_firmware_api::scenario::ToyPlant;
use rollover_firmware_api::wire::{Learned, LinkStats, TickReply};
use rollover_host_sim::body::{Body, BodyParams};
use rollover_host_sim::pil::{IMAGE_NAME, LineFaults, LinkFault, PilController, PilOptions};
use rollover_host_sim::plant::{InfantPlant, PlantConfig};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(Path::to_path_buf).unwrap_or_default()
}

/// The image, built once (in its own target directory, as tests/tests/on_target.rs does).
fn image() -> PathBuf {
    static IMAGE: OnceLock<PathBuf> = OnceLock::new();
    IMAGE
        .get_or_init(|| {
            let root = workspace_root();
            let target_dir = root.join("target").join("m4f");
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let status = Command::new(cargo)
                .current_dir(&root)
                .args([
                    "build",
                    "--release",
                    "-p",
                    "rollover-m4f",
                    "--target",
                    "thumbv7em-none-eabihf",
                ])
                .env("CARGO_TARGET_DIR", &target_dir)
                .status()
                .expect("cannot run cargo to build the Cortex-M4F image");
            assert!(status.success(), "building the Cortex-M4F images failed");
            target_dir.join("thumbv7em-none-eabihf").join("release").join(IMAGE_NAME)
        })
        .clone()
}

/// The toy plant's frame as the core's type.
fn sensor(plant: &ToyPlant) -> SensorFrame {
    let f = plant.frame();
    SensorFrame { seq: f.seq, time_us: f.time_us, gravity_head: f.gravity_head }
}

/// Asserts that the target's tick gave the host's outputs, bit for bit.
fn assert_same_tick(tick: u64, host: &Controller<MUSCLES>, target: &TickReply) {
    let out = host.output();
    assert_eq!(target.output.seq, out.seq, "tick {tick}: seq");
    assert_eq!(target.output.fault, out.fault, "tick {tick}: fault");
    let bits = |a: &[f32; MUSCLES]| a.map(f32::to_bits);
    assert_eq!(bits(&target.output.activation), bits(&out.activation), "tick {tick}: commands");
    assert_eq!(
        target.theta.map(f32::to_bits),
        host.theta().map(f32::to_bits),
        "tick {tick}: theta"
    );
    assert_eq!(target.mode, host.mode(), "tick {tick}: mode");
    assert_eq!(target.consolidated, host.consolidation().is_done(), "tick {tick}: consolidation");
}

/// What the target learned must be the host's (the link counters aside).
fn assert_same_learning(host: &Controller<MUSCLES>, target: &Learned) {
    let mut target = *target;
    target.link = LinkStats::default();
    assert_eq!(target, Learned::of(host, LinkStats::default()));
}

/// Runs `ticks` toy-plant ticks on both controllers (the host's commands drive the plant;
/// the target's must be the same bits) with a sensor fault every 499 ticks, asserting every
/// tick; `on_tick` may make requests after a tick.
fn toy_run(
    ticks: u64,
    host: &mut Controller<MUSCLES>,
    pil: &mut PilController,
    plant: &mut ToyPlant,
    mut on_tick: impl FnMut(u64, &mut Controller<MUSCLES>, &mut PilController),
) {
    for t in 1..=ticks {
        let mut frame = sensor(plant);
        if t % 499 == 0 {
            frame.gravity_head[0] = f32::NAN;
        }
        host.tick(&frame);
        let reply = pil.tick(&frame).unwrap_or_else(|e| panic!("tick {t}: {e}"));
        assert_same_tick(t, host, &reply);
        plant.tick(&host.output().activation);
        on_tick(t, host, pil);
    }
}

#[test]
fn the_pil_image_ticks_like_the_host_on_the_toy_plant() {
    let config = ControllerConfig { seed: 1, explore_ticks: 4_000, ..ControllerConfig::default() };
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut options = PilOptions::new(image());
    options.count_instructions = true;
    let mut pil = PilController::start(&config, options).unwrap();
    let mut plant = ToyPlant::new();
    let start = Instant::now();
    let mut refused = None;
    toy_run(6_000, &mut host, &mut pil, &mut plant, |t, host, pil| {
        // After the automatic consolidation: a chain (refused or played, the same on both),
        // then exploring again.
        if t == 5_000 {
            let chain = Request::Execute(Chain::new(&[0, 1]).unwrap());
            let (h, p) = (host.request(chain), pil.request(chain).unwrap());
            assert_eq!(p, h, "tick {t}: execute");
            refused = h.err();
        }
        if t == 5_500 {
            assert_eq!(pil.request(Request::Explore).unwrap(), host.request(Request::Explore));
        }
    });
    let wall = start.elapsed();
    let learned = pil.learned().unwrap();
    assert_same_learning(&host, &learned);
    assert!(learned.faults.iter().sum::<u32>() >= 12, "{:?}", learned.faults);
    assert!(learned.states().len() >= 2, "{learned:?}");
    let report = pil.finish().unwrap();
    let modes = report.instructions.clone().expect("instruction counts");
    println!("toy plant, 6000 ticks in {wall:?}: {report:#?} (refused: {refused:?})");
    // Every mode that ran was counted; the tick's budget of issue 8 (explore mean 9,000,
    // any tick 15,000 instructions) holds on the link's image too.
    let [explore, consolidate, rest, _] = modes.as_slice() else { panic!("{modes:?}") };
    assert!(explore.ticks > 4_000 && consolidate.ticks > 0 && rest.ticks > 0, "{modes:?}");
    assert!(explore.mean < 9_000 && modes.iter().all(|m| m.max < 15_000), "{modes:?}");
    assert_eq!(
        report.link.timeouts + report.link.corrupt_frames + report.link.nacks,
        0,
        "{report:?}"
    );
}

#[test]
fn the_pil_image_drives_the_rapier_body_like_the_host_for_60_s() {
    const TICKS: u64 = 60 * 50;
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let mut plant = InfantPlant::new(&body, PlantConfig::default()).unwrap();
    let config = ControllerConfig { seed: 1, ..ControllerConfig::default() };
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut pil = PilController::start(&config, PilOptions::new(image())).unwrap();
    let mut frame = plant.sense();
    let start = Instant::now();
    for t in 1..=TICKS {
        host.tick(&frame);
        let reply = pil.tick(&frame).unwrap_or_else(|e| panic!("tick {t}: {e}"));
        assert_same_tick(t, &host, &reply);
        // The target's commands drive the body.
        frame = plant.tick(&reply.output.activation).unwrap();
    }
    let wall = start.elapsed();
    assert_same_learning(&host, &pil.learned().unwrap());
    let report = pil.finish().unwrap();
    println!(
        "rapier body, {TICKS} ticks (60 s) in {wall:?}: {:.1}x real time; {report:#?}",
        60.0 / wall.as_secs_f64()
    );
    assert_eq!(report.link.timeouts, 0);
}

#[test]
fn a_noisy_line_is_recovered_and_counted() {
    let config = ControllerConfig { seed: 5, ..ControllerConfig::default() };
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut options = PilOptions::new(image());
    // About one reply in 13 and one sensor frame in 60 loses a byte or has one changed.
    let faults = LineFaults {
        seed: 15,
        drop_rate: 6e-5,
        flip_rate: 6e-5,
        garbage_rate: 0.02,
        delay_every: 0,
    };
    options.line_faults = Some(faults);
    options.resend_after = Duration::from_millis(50);
    let mut pil = PilController::start(&config, options).unwrap();
    let mut plant = ToyPlant::new();
    toy_run(3_000, &mut host, &mut pil, &mut plant, |_, _, _| {});
    assert_same_learning(&host, &pil.learned().unwrap());
    let report = pil.finish().unwrap();
    let injected = report.injected.unwrap();
    println!("noisy line: {report:#?}");
    let link = report.link;
    for n in [
        injected.to_target.dropped + injected.to_target.flipped,
        injected.to_host.dropped,
        injected.to_host.flipped,
    ] {
        assert!(n > 0, "{injected:?}");
    }
    assert!(injected.to_target.garbage_bytes > 0 && injected.to_host.garbage_bytes > 0);
    // Every tick got its reply (the outputs above are all the host's), after resends.
    assert_eq!(link.timeouts, 0, "{link:?}");
    assert!(link.resends > 0 && link.nacks > 0, "{link:?}");
    // Every damaged reply and garbage burst was seen on this side, every damaged frame and
    // burst on the target's; all of the garbage was discarded.
    let hits_to_host = injected.to_host.dropped + injected.to_host.flipped;
    assert!(
        link.corrupt_frames >= 1
            && link.corrupt_frames <= hits_to_host * 2 + injected.to_host.garbage_bytes
    );
    assert!(link.discarded_bytes >= injected.to_host.garbage_bytes, "{link:?} {injected:?}");
    assert!(u64::from(link.target.discarded_bytes) >= injected.to_target.garbage_bytes);
    assert!(link.target.bad_frames >= 1 && u64::from(link.target.resent) >= 1, "{link:?}");
}

#[test]
fn garbage_alone_is_counted_byte_for_byte() {
    let config = ControllerConfig::default();
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut options = PilOptions::new(image());
    let faults =
        LineFaults { seed: 3, drop_rate: 0.0, flip_rate: 0.0, garbage_rate: 0.1, delay_every: 0 };
    options.line_faults = Some(faults);
    let mut pil = PilController::start(&config, options).unwrap();
    let mut plant = ToyPlant::new();
    toy_run(500, &mut host, &mut pil, &mut plant, |_, _, _| {});
    let report = pil.finish().unwrap();
    let injected = report.injected.unwrap();
    // Garbage sits between frames: it costs no frame, and each side discards exactly it.
    assert!(injected.to_host.garbage_bytes > 0 && injected.to_target.garbage_bytes > 0);
    assert_eq!(report.link.discarded_bytes, injected.to_host.garbage_bytes, "{report:?}");
    assert_eq!(u64::from(report.link.target.discarded_bytes), injected.to_target.garbage_bytes);
    assert_eq!(report.link.timeouts, 0);
}

#[test]
fn late_replies_and_a_dead_emulator_are_faults_not_hangs() {
    let config = ControllerConfig::default();
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut options = PilOptions::new(image());
    options.tick_timeout = Duration::from_millis(500);
    options.line_faults = Some(LineFaults {
        seed: 1,
        drop_rate: 0.0,
        flip_rate: 0.0,
        garbage_rate: 0.0,
        delay_every: 40,
    });
    let mut pil = PilController::start(&config, options).unwrap();
    let mut plant = ToyPlant::new();
    let mut late = 0;
    for t in 1..=400u64 {
        let frame = sensor(&plant);
        host.tick(&frame);
        match pil.tick(&frame) {
            Ok(reply) => {
                assert_same_tick(t, &host, &reply);
                plant.tick(&reply.output.activation);
            }
            Err(LinkFault::Timeout { .. }) => {
                // The body gets the safe command; the target did tick this frame (its reply
                // was only late), so both controllers stay in step.
                late += 1;
                plant.tick(&[0.0; MUSCLES]);
            }
            Err(e) => panic!("tick {t}: {e}"),
        }
    }
    let counters = pil.counters();
    assert_eq!(late, 10, "{counters:?}");
    assert_eq!(counters.timeouts, 10);
    // Each late reply turned up during the next exchange and was dropped.
    assert_eq!(counters.late_replies, 10, "{counters:?}");

    // QEMU killed: the next call reports it at once, and so does every later one.
    let pid = pil.emulator_pid().to_string();
    assert!(Command::new("kill").args(["-9", &pid]).status().unwrap().success());
    let frame = sensor(&plant);
    let t0 = Instant::now();
    let err = pil.tick(&frame).unwrap_err();
    assert!(matches!(err, LinkFault::EmulatorDied { .. }), "{err}");
    assert!(err.to_string().contains("emulator died"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    assert_eq!(pil.tick(&frame).unwrap_err(), err);
    assert!(pil.counters().emulator_died);
}

/// The loop's cost, for BENCHMARKS.md: the rapier body for `PIL_BENCH_SECONDS` (default 600)
/// of simulated time driven by the target (checked against the host build every tick), then
/// the same run with the host build alone; wall times, real-time factors and the link's
/// round trips. `PIL_BENCH_COUNT=1` also counts the target's instructions per tick (slower).
/// Run: `cargo test --release -p rollover-tests --test pil -- --ignored --nocapture`.
#[test]
#[ignore = "a benchmark of several minutes; run by hand"]
fn benchmark_the_rapier_body_with_the_target_and_with_the_host() {
    let seconds: u64 =
        std::env::var("PIL_BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(600);
    let ticks = seconds * 50;
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let config = ControllerConfig { seed: 1, ..ControllerConfig::default() };

    let mut plant = InfantPlant::new(&body, PlantConfig::default()).unwrap();
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut options = PilOptions::new(image());
    options.count_instructions = std::env::var_os("PIL_BENCH_COUNT").is_some();
    let mut pil = PilController::start(&config, options).unwrap();
    let mut frame = plant.sense();
    let start = Instant::now();
    for t in 1..=ticks {
        host.tick(&frame);
        let reply = pil.tick(&frame).unwrap_or_else(|e| panic!("tick {t}: {e}"));
        assert_same_tick(t, &host, &reply);
        frame = plant.tick(&reply.output.activation).unwrap();
    }
    let pil_wall = start.elapsed().as_secs_f64();
    assert_same_learning(&host, &pil.learned().unwrap());
    let report = pil.finish().unwrap();

    let mut plant = InfantPlant::new(&body, PlantConfig::default()).unwrap();
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut frame = plant.sense();
    let start = Instant::now();
    for _ in 1..=ticks {
        frame = plant.tick(&host.tick(&frame).activation).unwrap();
    }
    let host_wall = start.elapsed().as_secs_f64();
    let s = seconds as f64;
    println!(
        "{seconds} s ({ticks} ticks): target in the loop {pil_wall:.1} s wall ({:.2}x real time, \
         {:.0} ticks/s), host build {host_wall:.1} s ({:.1}x real time); {report:#?}",
        s / pil_wall,
        ticks as f64 / pil_wall,
        s / host_wall
    );
}

#[test]
fn a_missing_emulator_or_another_image_is_a_clear_error() {
    let config = ControllerConfig::default();
    let mut options = PilOptions::new(image());
    options.qemu = PathBuf::from("/nonexistent/qemu-system-arm");
    let Err(err) = PilController::start(&config, options) else { panic!("started") };
    assert!(
        matches!(err, LinkFault::Start(_)) && err.to_string().contains("/nonexistent"),
        "{err}"
    );
    // The scenario image never answers on its UART: it runs its scenario and exits, which is
    // reported as such, long before the start timeout.
    let scenario = image().with_file_name("rollover-m4f");
    let t0 = Instant::now();
    let Err(err) = PilController::start(&config, PilOptions::new(scenario)) else {
        panic!("the scenario image answered the hello")
    };
    assert!(matches!(err, LinkFault::EmulatorDied { .. }), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", t0.elapsed());
}
