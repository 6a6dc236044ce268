//! The on-target scenario on the targets beside the Cortex-M4F (`on_target.rs`): the same
//! report, line for line, as the host's (so the same digests as the Cortex-M4F's, which
//! `on_target.rs` checks against the same host run):
//!
//! - Cortex-M33 with FPU: image `rollover-m4f` built for thumbv8m.main-none-eabihf, under
//!   `qemu-system-arm -machine mps2-an505 -cpu cortex-m33`; its trace bytes too;
//! - ARMv6-M without FPU (Cortex-M0/M0+, RP2040): `rollover-m4f` built for thumbv6m-none-eabi,
//!   under `-machine mps2-an385 -cpu cortex-m3`. QEMU models no Cortex-M0+ board with the RAM
//!   the controller needs, and ARMv6-M code is a subset of ARMv7-M, so this checks the
//!   thumbv6m code (soft float, no compare-and-swap) on a Cortex-M3 core, not an M0+ part;
//!   its trace bytes too;
//! - RISC-V RV32IMAC without FPU (ESP32-C3, GD32VF103): image `rollover-rv32`, under
//!   `qemu-system-riscv32 -machine virt -bios none`, semihosting.
//!
//! Building the images is also their link-time proof that no panic path remains
//! (`firmware-api/m4f/src/semihosting.rs`), for both Arm images of `rollover-m4f`.
//! Needs the three Rust targets, qemu-system-arm and qemu-system-riscv32 (Debian's
//! qemu-system-misc); README's test command installs them. These tests fail (they do not
//! skip) when one is missing.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_firmware_api::scenario;
use rollover_tests::qemu;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The v6m run is the slowest (soft float under emulation); three run at once on two cores.
const QEMU_TIMEOUT: Duration = Duration::from_secs(900);

/// An image and the QEMU machine it runs on.
struct Target {
    name: &'static str,
    triple: &'static str,
    package: &'static str,
    machine: qemu::Machine,
    /// Whether the image writes `m4f-trace.bin` (the Arm images do; the RISC-V one does not).
    writes_trace: bool,
}

const M33: Target = Target {
    name: "Cortex-M33 (thumbv8m.main-none-eabihf, mps2-an505)",
    triple: "thumbv8m.main-none-eabihf",
    package: "rollover-m4f",
    machine: qemu::Machine {
        command: &["qemu-system-arm", "-cpu", "cortex-m33", "-machine", "mps2-an505"],
        package: "qemu-system-arm",
    },
    writes_trace: true,
};

const V6M: Target = Target {
    name: "thumbv6m-none-eabi code on a Cortex-M3 (mps2-an385)",
    triple: "thumbv6m-none-eabi",
    package: "rollover-m4f",
    machine: qemu::Machine {
        command: &["qemu-system-arm", "-cpu", "cortex-m3", "-machine", "mps2-an385"],
        package: "qemu-system-arm",
    },
    writes_trace: true,
};

const RV32: Target = Target {
    name: "RISC-V (riscv32imac-unknown-none-elf, virt)",
    triple: "riscv32imac-unknown-none-elf",
    package: "rollover-rv32",
    machine: qemu::Machine {
        command: &["qemu-system-riscv32", "-machine", "virt", "-bios", "none"],
        package: "qemu-system-misc",
    },
    writes_trace: false,
};

/// Builds every image of these tests once: `rollover-m4f` (every image, so all are
/// link-checked) for the two Arm targets in one cargo call, `rollover-rv32` in another.
fn build_images() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        qemu::build("rollover-m4f", &[M33.triple, V6M.triple]);
        qemu::build("rollover-rv32", &[RV32.triple]);
    });
}

/// The host's run of the scenario: its report text and its trace bytes.
fn host() -> &'static (String, Vec<u8>) {
    static HOST: OnceLock<(String, Vec<u8>)> = OnceLock::new();
    HOST.get_or_init(|| {
        let mut trace = Vec::new();
        let report = scenario::run_recording(&mut |b| trace.extend_from_slice(b));
        assert_eq!(report.error, 0, "scenario failed on the host: {report}");
        assert_eq!(report.ticks, scenario::SCENARIO_TICKS);
        (report.to_string(), trace)
    })
}

/// Runs the scenario image of `target` under QEMU and compares it with the host's run.
fn same_bits_as_the_host(target: &Target) {
    build_images();
    let (host_text, host_trace) = host();
    let image = qemu::images_dir().join(target.triple).join("release").join(target.package);
    let cwd = std::env::temp_dir().join(format!(
        "rollover-qemu-{}-{}",
        target.triple,
        std::process::id()
    ));
    std::fs::create_dir_all(&cwd).expect("temp dir");
    let started = Instant::now();
    let (code, stdout) = qemu::run(&target.machine, &image, &cwd, &[], QEMU_TIMEOUT);
    let wall = started.elapsed();
    assert_eq!(code, 0, "{}: the image exited with {code}:\n{stdout}", target.name);
    qemu::assert_same_report(target.name, &stdout, host_text);
    // The image's stack line: it ran through every mode within a firmware's stack.
    let (peak, init) = qemu::stack_peaks(&stdout);
    assert!(peak < 24 * 1024, "{}: the ticks used {peak} bytes of stack", target.name);
    if target.writes_trace {
        assert!(stdout.contains("trace written"), "{stdout}");
        let trace = std::fs::read(cwd.join("m4f-trace.bin")).expect("m4f-trace.bin");
        assert!(&trace == host_trace, "{}: the trace differs from the host's", target.name);
    }
    let _ = std::fs::remove_dir_all(&cwd);
    let digest = stdout.lines().find(|l| l.starts_with("digest ")).expect("digest line");
    println!(
        "{}: {digest} (the host's), stack peak {peak} bytes (rollover_init {init} bytes), \
         {:.1} s under QEMU",
        target.name,
        wall.as_secs_f64()
    );
}

#[test]
fn cortex_m33_and_host_produce_the_same_bits() {
    same_bits_as_the_host(&M33);
}

#[test]
fn thumbv6m_code_on_a_cortex_m3_and_host_produce_the_same_bits() {
    same_bits_as_the_host(&V6M);
}

#[test]
fn riscv32imac_and_host_produce_the_same_bits() {
    same_bits_as_the_host(&RV32);
}
