//! Processor in the loop: the Cortex-M4F image `rollover-m4f-pil` under QEMU, driven over its
//! emulated UART by `rollover_host_sim::pil::PilController`, next to the host build of the
//! core fed the same frames. Every output bit of every tick must agree:
//! - on the toy plant of the on-target scenario (exploration, the automatic consolidation,
//!   rest, requests refused and accepted, sensor faults), with the instructions per tick
//!   counted by QEMU's plugin;
//! - `rollover explore --controller m4f` against `--controller host`: 60 s of the rapier
//!   body, the target's commands driving it, the same output files byte for byte;
//! - late replies in the engine: the body gets the safe command, the run goes on;
//! - an emulator that dies during `explore`: the run is marked incomplete, its run.trace
//!   replays;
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
use rollover_host_sim::engine::{CommandKind, Explorer, Site};
use rollover_host_sim::experiments::explore;
use rollover_host_sim::pil::{IMAGE_NAME, LineFaults, LinkFault, PilController, PilOptions};
use rollover_host_sim::plant::{InfantPlant, PlantConfig};
use rollover_host_sim::results::explore::{ControllerSite, Summary};
use rollover_tests::qemu;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The image, built once (in the images' own target directory, as the on-target tests do).
fn image() -> PathBuf {
    qemu::m4f_images().join(IMAGE_NAME)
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

/// `rollover explore --controller m4f` and `--controller host`, 60 s of the rapier body with
/// the same seed: the same bytes in run.trace (every frame in, every command out), in
/// theta_trace.bin (the body's path, keyframes included) and in the histogram, and the same
/// learning digest; the m4f summary has the link's report, with no fault and the
/// instructions of every tick counted.
#[test]
fn explore_on_the_m4f_writes_the_hosts_bits_for_60_s() {
    let root = std::env::temp_dir().join(format!("rollover-pil-explore-{}", std::process::id()));
    let run = |controller: ControllerSite| {
        let out = root.join(format!("{controller:?}"));
        let args = explore::Args {
            seconds: 60.0,
            seed: 2,
            quiet: true,
            controller,
            m4f_image: (controller == ControllerSite::M4f).then(image),
            ..explore::Args::defaults(&out).unwrap()
        };
        let start = Instant::now();
        explore::run(&args).unwrap_or_else(|e| panic!("{controller:?}: {e}"));
        (out, start.elapsed())
    };
    let (host, host_wall) = run(ControllerSite::Host);
    let (m4f, m4f_wall) = run(ControllerSite::M4f);
    for file in ["run.trace", "theta_trace.bin", "theta_histogram.csv"] {
        let (h, m) =
            (std::fs::read(host.join(file)).unwrap(), std::fs::read(m4f.join(file)).unwrap());
        assert!(h.len() > 1000, "{file}: {} bytes", h.len());
        assert!(h == m, "{file} differs between --controller host and m4f");
    }
    let summary = |dir: &Path| -> Summary {
        rollover_host_sim::output::read_json(&dir.join("summary.json")).unwrap()
    };
    let (h, m) = (summary(&host), summary(&m4f));
    assert!(h.complete && m.complete);
    assert_eq!((h.ticks, &h.peaks, &h.faults), (m.ticks, &m.peaks, &m.faults));
    assert!(h.controller.learning_digest.is_some());
    assert_eq!(h.controller.learning_digest, m.controller.learning_digest);
    assert_eq!((h.controller.site, m.controller.site), (ControllerSite::Host, ControllerSite::M4f));
    assert!(h.controller.link.is_none());
    let link = m.controller.link.expect("the m4f run's link report");
    println!("60 s: host {host_wall:?}, m4f {m4f_wall:?}; {link:#?}");
    assert_eq!((m.controller.unanswered_ticks, m.controller.run_trace_ends_after_tick), (0, None));
    assert_eq!((link.link.timeouts, link.link.corrupt_frames, link.link.nacks), (0, 0, 0));
    assert_eq!(link.tick_round_trip.count, 3000);
    let modes = link.instructions.expect("instructions per tick");
    assert_eq!(modes.iter().map(|m| m.ticks).sum::<u64>(), 3000, "{modes:?}");
    assert!(modes[0].mean > 1000, "{modes:?}");
    let _ = std::fs::remove_dir_all(&root);
}

/// An emulator that dies in the middle of `rollover explore --controller m4f` (here QEMU
/// killed by `timeout` after a few seconds, through `--qemu`): the run stops at once with the
/// emulator's death as its error, summary.json says `"complete": false` with that reason and
/// the ticks that ran, and run.trace is whole up to the last answered tick (end marker), so
/// `rollover replay` checks it.
#[test]
fn an_emulator_that_dies_mid_run_leaves_a_run_marked_incomplete() {
    let dir = std::env::temp_dir().join(format!("rollover-pil-dies-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let wrapper = dir.join("dying-qemu.sh");
    std::fs::write(&wrapper, "#!/bin/sh\nexec timeout -s KILL 4 qemu-system-arm \"$@\"\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    let out = dir.join("run");
    let args = explore::Args {
        seconds: 600.0,
        quiet: true,
        controller: ControllerSite::M4f,
        m4f_image: Some(image()),
        qemu: Some(wrapper),
        ..explore::Args::defaults(&out).unwrap()
    };
    let start = Instant::now();
    let err = explore::run(&args).unwrap_err().to_string();
    assert!(start.elapsed() < Duration::from_secs(60), "{:?}", start.elapsed());
    assert!(err.contains("emulator died"), "{err}");
    let summary: Summary = rollover_host_sim::output::read_json(&out.join("summary.json")).unwrap();
    assert!(!summary.complete);
    assert!(summary.error.as_deref().is_some_and(|e| e.contains("emulator died")), "{summary:?}");
    assert!(summary.ticks > 0 && summary.ticks < 30_000, "{}", summary.ticks);
    assert!(summary.controller.link.expect("the link report").link.emulator_died);
    assert_eq!(summary.controller.learning_digest, None);
    // run.trace holds every tick that ran, and ends with its end marker.
    let bytes = std::fs::read(out.join("run.trace")).unwrap();
    let (header, reader) = rollover_core::trace::TraceReader::new(&bytes).unwrap();
    let mut fresh = Box::new(Controller::<MUSCLES>::new(header.config).unwrap());
    let outcome = rollover_core::replay::replay(&header, &mut fresh, reader).unwrap();
    assert_eq!(outcome.ticks, summary.ticks);
    assert!(outcome.complete, "{outcome:?}");
    assert!(!out.join("theta_trace.bin").exists(), "a partial trace was left");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The engine with the target in the loop, every 40th reply held past its deadline: those
/// ticks have no answer and the body gets the safe command (all muscles relaxed), exactly
/// what a host loop that gives it zeros on those ticks computes; the target, which did run
/// those ticks, stays in step with the host controller.
#[test]
fn a_late_reply_gives_the_body_the_safe_command_and_the_run_goes_on() {
    const TICKS: u64 = 400;
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let mut options = PilOptions::new(image());
    options.tick_timeout = Duration::from_millis(300);
    options.line_faults = Some(LineFaults { seed: 4, delay_every: 40, ..LineFaults::default() });
    let mut explorer = Explorer::with_explore_ticks(
        &body,
        PlantConfig::default(),
        3,
        CommandKind::RandomWalk,
        TICKS,
        0,
        Site::M4f(options),
    )
    .unwrap();
    let config = *explorer.config();
    let mut plant = InfantPlant::new(&body, PlantConfig::default()).unwrap();
    let mut host = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut frame = plant.sense();
    let mut unanswered = Vec::new();
    for t in 1..=TICKS {
        let theta = explorer.step().unwrap_or_else(|e| panic!("tick {t}: {e}"));
        let out = *host.tick(&frame);
        let command = match explorer.answer() {
            Some(answer) => {
                assert_eq!(
                    answer.output.activation.map(f32::to_bits),
                    out.activation.map(f32::to_bits),
                    "tick {t}"
                );
                out.activation
            }
            None => {
                unanswered.push(t);
                [0.0; MUSCLES]
            }
        };
        frame = plant.tick(&command).unwrap();
        let expected = rollover_core::sense::head_direction(frame.gravity_head).unwrap_or(f32::NAN);
        assert_eq!(theta.to_bits(), expected.to_bits(), "tick {t}: the body's theta");
    }
    // Exchange 1 is the hello: ticks 39, 79, ... are the 40th, 80th, ... exchanges.
    assert_eq!(unanswered, (0..10).map(|k| 39 + 40 * k).collect::<Vec<u64>>());
    assert_eq!(explorer.unanswered(), 10);
    let mut learned = explorer.learned().unwrap();
    learned.link = LinkStats::default();
    assert_eq!(learned, Learned::of(&host, LinkStats::default()));
    let report = explorer.finish().unwrap().expect("a link report");
    assert_eq!((report.link.timeouts, report.link.late_replies), (10, 10), "{report:?}");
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
    let faults = LineFaults { seed: 3, garbage_rate: 0.1, ..LineFaults::default() };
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
    options.line_faults = Some(LineFaults { seed: 1, delay_every: 40, ..LineFaults::default() });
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
    // No hang (the bound is not a speed: it holds on a loaded CI machine too).
    assert!(t0.elapsed() < Duration::from_secs(10), "{:?}", t0.elapsed());
    assert_eq!(pil.tick(&frame).unwrap_err(), err);
    assert!(pil.counters().emulator_died);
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
    // The replay image never answers on its UART: without a trace file it says so and
    // exits, which is reported as such, long before the start timeout. (The scenario image
    // would do too, but only after its whole scenario, which can outlast the timeout.)
    let replay = image().with_file_name("rollover-m4f-replay");
    let t0 = Instant::now();
    let Err(err) = PilController::start(&config, PilOptions::new(replay)) else {
        panic!("the replay image answered the hello")
    };
    assert!(matches!(err, LinkFault::EmulatorDied { .. }), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", t0.elapsed());
}
