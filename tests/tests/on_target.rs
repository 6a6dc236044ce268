//! The on-target check: the Cortex-M4F image runs the fixed scenario under QEMU
//! (`qemu-system-arm -machine mps2-an386 -cpu cortex-m4`, semihosting), and this host runs the
//! same scenario on x86_64; every output bit of every tick must agree (CRC-64 digests, and a
//! checkpoint every 2500 ticks to locate a divergence).
//!
//! Needs the thumbv7em-none-eabihf target and qemu-system-arm; README's test command installs
//! both. This test fails (it does not skip) when either is missing.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_core::replay::replay;
use rollover_core::trace::{Source, TraceReader};
use rollover_core::{Controller, MUSCLES};
use rollover_firmware_api::scenario::{self, Report};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const QEMU_TIMEOUT: Duration = Duration::from_secs(300);

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(Path::to_path_buf).unwrap_or_default()
}

/// Builds the image in its own target directory (the outer `cargo test` holds the main one).
fn build_image() -> PathBuf {
    let root = workspace_root();
    let target_dir = root.join("target").join("m4f");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .current_dir(&root)
        .args(["build", "--release", "-p", "rollover-m4f", "--target", "thumbv7em-none-eabihf"])
        .env("CARGO_TARGET_DIR", &target_dir)
        .status()
        .expect("cannot run cargo to build the Cortex-M4F image");
    assert!(status.success(), "building the Cortex-M4F image failed");
    target_dir.join("thumbv7em-none-eabihf").join("release").join("rollover-m4f")
}

/// Runs the image under QEMU in `cwd` (where it writes its trace) and returns (exit code,
/// stdout).
pub fn run_qemu(image: &Path, cwd: &Path) -> (i32, String) {
    let mut child = Command::new("qemu-system-arm")
        .current_dir(cwd)
        .args(["-cpu", "cortex-m4", "-machine", "mps2-an386", "-nographic"])
        .args(["-semihosting-config", "enable=on,target=native", "-kernel"])
        .arg(image)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("qemu-system-arm not found: run README's test command, which installs it");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("waiting for qemu") {
            let mut out = String::new();
            use std::io::Read;
            child.stdout.take().expect("stdout").read_to_string(&mut out).expect("qemu output");
            return (status.code().unwrap_or(-1), out);
        }
        if start.elapsed() > QEMU_TIMEOUT {
            let _ = child.kill();
            panic!("qemu did not finish within {QEMU_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The report lines of an output (log lines dropped).
fn report_lines(text: &str) -> Vec<&str> {
    text.lines().filter(|l| !l.starts_with("log ") && !l.starts_with("trace ")).collect()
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
    let line = stdout.lines().find(|l| l.contains("stack peak")).expect("no stack peak line");
    let numbers: Vec<usize> =
        line.split(|c: char| !c.is_ascii_digit()).filter_map(|w| w.parse().ok()).collect();
    let [ticks, init] = numbers[numbers.len() - 2..] else { panic!("stack line: {line}") };
    // main's own frame is about 8.4 KB (a 4 KB semihosting buffer).
    assert!(init < 24 * 1024, "rollover_init used {init} bytes of stack: {line}");
    assert!(ticks < 24 * 1024, "the ticks used {ticks} bytes of stack: {line}");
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

    let image = build_image();
    let cwd = std::env::temp_dir().join(format!("rollover-qemu-{}", std::process::id()));
    std::fs::create_dir_all(&cwd).expect("temp dir");
    let (code, stdout) = run_qemu(&image, &cwd);
    assert_eq!(code, 0, "the image exited with {code}:\n{stdout}");
    check_memory(&image, &stdout);
    let host_text = host.to_string();
    let target = report_lines(&stdout);
    let expected = report_lines(&host_text);
    for (i, (t, h)) in target.iter().zip(&expected).enumerate() {
        assert_eq!(t, h, "line {i} differs between the Cortex-M4F and the host");
    }
    assert_eq!(target.len(), expected.len(), "target output:\n{stdout}");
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
