//! The on-target checks: a Cortex-M4F image runs under QEMU
//! (`qemu-system-arm -machine mps2-an386 -cpu cortex-m4`, semihosting) and this host runs
//! the same input on x86_64; every output bit must agree.
//!
//! - The fixed scenario (image `rollover-m4f`; a toy plant, every fault kind): CRC-64
//!   digests, a checkpoint every 2500 ticks to locate a divergence, and the trace the image
//!   records.
//! - A recorded rapier body run (`rollover explore --seconds 1000 --explore-seconds 600
//!   --seed 2`: 600 s of exploration, then the consolidation and rest, the body in the loop), fed to
//!   image `rollover-m4f-replay` through semihosting file input: it replays the run, checking
//!   every output bit against the recording, and prints the digests of its outputs and of
//!   what it learned (stable states, transition memory, primitive library), which must be
//!   the host's.
//!
//! Needs the thumbv7em-none-eabihf target and qemu-system-arm; README's test command installs
//! both. These tests fail (they do not skip) when either is missing.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_core::digest::learning_digest;
use rollover_core::replay::replay;
use rollover_core::trace::{HEADER_BYTES, MAX_RECORD_BYTES, Record, Source, TraceReader};
use rollover_core::{Controller, MUSCLES, Mode};
use rollover_firmware_api::scenario::{self, Report};
use rollover_host_sim::experiments::explore;
use rollover_tests::qemu::{self, report_lines};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const QEMU_TIMEOUT: Duration = Duration::from_secs(300);

/// The image of the scenario (`rollover-m4f`) or of the replay (`rollover-m4f-replay`), both
/// built once for both tests.
fn image(name: &str) -> PathBuf {
    qemu::m4f_images().join(name)
}

/// Runs the image under QEMU in `cwd` (where it writes its trace) and returns (exit code,
/// stdout).
fn run_qemu(image: &Path, cwd: &Path) -> (i32, String) {
    run_qemu_with(image, cwd, &[])
}

/// [`run_qemu`] with a semihosting command line: the image's file name, then `args`.
fn run_qemu_with(image: &Path, cwd: &Path, args: &[&str]) -> (i32, String) {
    qemu::run(&qemu::MPS2_AN386, image, cwd, args, QEMU_TIMEOUT)
}

/// Sizes of the named sections of a 32-bit little-endian ELF file (the image), in bytes.
fn elf32_section_sizes(elf: &[u8]) -> Vec<(String, u32)> {
    let u16_at = |o: usize| u16::from_le_bytes([elf[o], elf[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([elf[o], elf[o + 1], elf[o + 2], elf[o + 3]]);
    assert_eq!(&elf[..6], b"\x7fELF\x01\x01", "not a 32-bit little-endian ELF");
    let (shoff, shentsize, shnum, shstrndx) =
        (u32_at(0x20) as usize, u16_at(0x2e), u16_at(0x30), u16_at(0x32));
    let header = |i: usize| shoff + i * shentsize;
    let names = u32_at(header(shstrndx) + 0x10) as usize;
    (0..shnum)
        .map(|i| {
            let start = names + u32_at(header(i)) as usize;
            let end = start + elf[start..].iter().position(|&b| b == 0).unwrap_or(0);
            let name = String::from_utf8_lossy(&elf[start..end]).into_owned();
            (name, u32_at(header(i) + 0x14))
        })
        .collect()
}

/// The controller is never built on the stack and never copied from flash: it is a `.bss`
/// static written in place (`Controller::new_in` writes an all-zero parked value, a memset,
/// then configures each member in place). Pins the stack peaks the image measures by
/// painting and the sections that would grow by the controller's ~325 KB otherwise.
fn check_memory(image: &Path, stdout: &str) {
    let elf = std::fs::read(image).expect("reading the image");
    let sections = elf32_section_sizes(&elf);
    let size = |n: &str| sections.iter().find(|(s, _)| s == n).map_or(0, |&(_, v)| v);
    // The controller is about 281 KB since issue 14 (the Fisher workspace at 103 KB).
    assert!(size(".bss") > 200_000, "the controller is not in .bss: {sections:?}");
    assert!(size(".data") < 1024, "initialised data holds the controller: {sections:?}");
    assert!(size(".rodata") < 64 * 1024, "a controller-sized constant is in flash: {sections:?}");
    let (ticks, init) = qemu::stack_peaks(stdout);
    // main's own frame is about 8.4 KB (a 4 KB semihosting buffer).
    assert!(init < 24 * 1024, "rollover_init used {init} bytes of stack");
    assert!(ticks < 24 * 1024, "the ticks used {ticks} bytes of stack");
}

/// Replays a trace with a fresh host controller; panics on any difference.
fn replay_on_host(bytes: &[u8]) -> u64 {
    let (header, reader) = TraceReader::new(bytes).expect("trace header");
    assert_eq!(header.source, Source::Firmware);
    let mut controller = Box::new(Controller::<MUSCLES>::new(header.config).expect("config"));
    let report = replay(&header, &mut controller, reader).unwrap_or_else(|e| panic!("replay: {e}"));
    assert!(report.complete, "trace has no end marker");
    report.ticks
}

#[test]
fn cortex_m4f_and_host_produce_the_same_bits() {
    let mut host_trace = Vec::new();
    let host: Report = scenario::run_recording(&mut |b| host_trace.extend_from_slice(b));
    assert_eq!(host.error, 0, "scenario failed on the host: {host}");
    assert_eq!(host.ticks, scenario::SCENARIO_TICKS);
    assert!(host.ticks >= 10_000);
    // Every fault kind was injected and counted exactly as injected.
    assert_eq!(host.faults, host.injected, "{host}");
    assert!(host.injected.iter().all(|&n| n > 0), "{host}");
    // The toy plant visited all four wells: the generator really drives it.
    assert!(host.quadrant_ticks.iter().filter(|&&n| n > 300).count() >= 3, "{host}");
    // Exploration, the automatic consolidation and rest all ran on target. (The toy plant's
    // trials are too few for a primitive, so the executor's chain is only attempted here;
    // the executor is checked on the host by its unit tests.)
    assert!(host.mode_ticks[..3].iter().all(|&n| n > 0), "{host}");

    // The host's own recording replays identically on a fresh controller.
    assert_eq!(replay_on_host(&host_trace), host.ticks as u64);

    let image = image("rollover-m4f");
    let cwd = std::env::temp_dir().join(format!("rollover-qemu-{}", std::process::id()));
    std::fs::create_dir_all(&cwd).expect("temp dir");
    let (code, stdout) = run_qemu(&image, &cwd);
    assert_eq!(code, 0, "the image exited with {code}:\n{stdout}");
    check_memory(&image, &stdout);
    qemu::assert_same_report("the Cortex-M4F", &stdout, &host.to_string());
    // The core logged the faults and the mode through the semihosting logger.
    assert!(stdout.contains("log WARN"), "no log records forwarded:\n{stdout}");
    assert!(stdout.contains("trace written"), "{stdout}");
    // The trace recorded on the Cortex-M4F replays identically on the host, and is the same
    // bytes as the host's own recording.
    let target_trace = std::fs::read(cwd.join("m4f-trace.bin")).expect("m4f-trace.bin");
    assert_eq!(replay_on_host(&target_trace), host.ticks as u64);
    assert!(target_trace == host_trace, "the Cortex-M4F trace differs from the host's");
    let _ = std::fs::remove_dir_all(&cwd);
    println!("Cortex-M4F and host digest: {:016x} over {} ticks", host.digest, host.ticks);
}

/// Seconds of the recorded body run, and of its exploration: the controller consolidates
/// after 600 s (30,000 ticks) by itself and then rests, the body still in the loop, until
/// the run ends. Seed 2: in its first 600 s the body rolls between its side and its
/// propped half-side often enough for two primitives (on seed 1 it lay on its side and made
/// none); their consolidation, 32 + 32 trials at most per transition, takes about 16,300
/// ticks at the controller's default 4,000 ops per tick, so the run is 1,000 s.
const BODY_RUN_S: f64 = 1000.0;
const BODY_EXPLORE_S: f64 = 600.0;
const BODY_SEED: u64 = 2;

/// What the image prints for a replay (its report lines), computed on the host with the same
/// core code: replays `bytes` on a fresh host controller. Ok(lines) for a complete identical
/// replay, else Err(the image's error line).
fn host_replay_lines(name: &str, bytes: &[u8]) -> (Result<Vec<String>, String>, [u64; 4]) {
    let (header, reader) = match TraceReader::new(bytes) {
        Ok(x) => x,
        Err(e) => return (Err(format!("error: {name}: {e}")), [0; 4]),
    };
    let mut controller = Box::new(Controller::<MUSCLES>::new(header.config).expect("config"));
    let (mut modes, mut requests) = ([0u64; 4], 0u64);
    let records = reader.inspect(|r| match r {
        Ok(Record::Tick(t)) => modes[t.mode as usize] += 1,
        Ok(Record::Request { .. }) => requests += 1,
        _ => {}
    });
    let report = match replay(&header, &mut controller, records) {
        Ok(r) => r,
        Err(e) => return (Err(format!("error: {name}: {e}")), modes),
    };
    let learned = learning_digest(&controller);
    let lines = vec![
        format!(
            "replay ticks {} modes {}/{}/{}/{} requests {} faults {} output {:016x}",
            report.ticks,
            modes[Mode::Explore as usize],
            modes[Mode::Consolidate as usize],
            modes[Mode::Rest as usize],
            modes[Mode::Execute as usize],
            requests,
            report.fault_ticks,
            report.output_digest
        ),
        learned.to_string(),
    ];
    assert!(report.complete, "the recorded run has no end marker");
    // Not vacuous: the controller learned states, stored trials and built primitives.
    assert!(learned.states >= 2, "{learned}");
    assert!(learned.trials > 0, "{learned}");
    assert!(learned.primitives > 0, "{learned}");
    (Ok(lines), modes)
}

#[test]
fn cortex_m4f_replays_a_recorded_body_run_with_the_hosts_bits() {
    let cwd = std::env::temp_dir().join(format!("rollover-qemu-body-{}", std::process::id()));
    std::fs::create_dir_all(&cwd).expect("temp dir");

    // The recorded run: the rapier infant in the loop with the controller.
    let started = Instant::now();
    explore::run(&explore::Args {
        seconds: BODY_RUN_S,
        seed: BODY_SEED,
        quiet: true,
        explore_seconds: Some(BODY_EXPLORE_S),
        ..explore::Args::defaults(&cwd.join("run")).unwrap()
    })
    .expect("the body run");
    let recorded = started.elapsed();
    let bytes = std::fs::read(cwd.join("run").join("run.trace")).expect("run.trace");
    let (header, _) = TraceReader::new(&bytes).expect("trace header");
    assert_eq!(header.source, Source::HostSim);

    // The host replays it (every output bit checked against the recording).
    let started = Instant::now();
    let (expected, modes) = host_replay_lines("run/run.trace", &bytes);
    let expected = expected.unwrap_or_else(|e| panic!("host replay: {e}"));
    let host_replayed = started.elapsed();
    let ticks = (BODY_RUN_S * 50.0) as u64;
    assert_eq!(modes.iter().sum::<u64>(), ticks);
    // The tick that completes the exploration is recorded in the mode it leads to.
    assert_eq!(modes[Mode::Explore as usize], (BODY_EXPLORE_S * 50.0) as u64 - 1);
    assert!(modes[Mode::Consolidate as usize] > 0 && modes[Mode::Rest as usize] > 0, "{modes:?}");

    // The Cortex-M4F image reads the same file through semihosting and replays it.
    let image = image("rollover-m4f-replay");
    let started = Instant::now();
    let (code, stdout) = run_qemu_with(&image, &cwd, &["run/run.trace"]);
    let on_target = started.elapsed();
    assert_eq!(code, 0, "the image exited with {code}:\n{}", report_lines(&stdout).join("\n"));
    assert_eq!(report_lines(&stdout), expected, "the Cortex-M4F and the host differ");

    // Bad input: a clear error line and exit code, the same error the host reports.
    let bad = |name: &str, data: &[u8], want: i32| {
        std::fs::write(cwd.join(name), data).expect("writing a damaged trace");
        let (host, _) = host_replay_lines(name, data);
        let host = host.expect_err("a damaged trace replayed");
        let (code, stdout) = run_qemu_with(&image, &cwd, &[name]);
        assert_eq!(code, want, "{name}: exit {code}:\n{stdout}");
        assert_eq!(report_lines(&stdout), [host.as_str()], "{name}");
    };
    // Cut inside a record about 3,000 ticks in: damage, not an interrupted run.
    let at = HEADER_BYTES + 3000 * MAX_RECORD_BYTES + 7;
    bad("cut.trace", &bytes[..at], 3);
    // One flipped bit a tenth of the way in: a corrupt record, located by its offset.
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 10] ^= 0x04;
    bad("flipped.trace", &flipped, 3);
    bad("not-a-trace.trace", b"this is not a rollover trace, only some text", 3);
    let (code, stdout) = run_qemu_with(&image, &cwd, &["missing.trace"]);
    assert_eq!((code, report_lines(&stdout)), (2, vec!["error: cannot open missing.trace"]));

    let _ = std::fs::remove_dir_all(&cwd);
    println!(
        "body run of {ticks} ticks ({} B trace): recorded in {:.1} s, host replay {:.2} s, \
         Cortex-M4F replay under QEMU {:.1} s",
        bytes.len(),
        recorded.as_secs_f64(),
        host_replayed.as_secs_f64(),
        on_target.as_secs_f64()
    );
    for line in &expected {
        println!("{line}");
    }
}
