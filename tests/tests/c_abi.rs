//! The C ABI as a C program sees it: `tests/c/abi_test.c` is compiled against the committed
//! `firmware-api/include/rollover.h`, linked with `librollover_capi.a`, run, and its fold of
//! every command bit is compared with the Rust controller's on the same frames. The usage
//! example in the header's comment is compiled and run the same way, so it cannot rot.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_core::{Controller, ControllerConfig, MUSCLES, SensorFrame};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(Path::to_path_buf).unwrap_or_default()
}

/// The same fold as abi_test.c, computed with the Rust controller.
fn rust_fold() -> u32 {
    let mut c = Box::new(Controller::<MUSCLES>::new(ControllerConfig::default()).unwrap());
    let mut fold = 0u32;
    for seq in 0..1000u32 {
        let gx = if seq == 500 { f32::NAN } else { -9.81 };
        let time_us = seq as u64 * 20_000 + if seq == 700 { 8_000 } else { 0 };
        let frame = SensorFrame { seq, time_us, gravity_head: [gx, 0.0, (seq % 8) as f32 * 1e-3] };
        let out = c.tick(&frame);
        for (i, a) in out.activation.iter().enumerate() {
            fold ^= a.to_bits().wrapping_add((i as u32).wrapping_mul(2654435761)).wrapping_add(seq);
        }
    }
    fold
}

/// Builds `librollover_capi.a` for the host, compiles `source` against the committed header,
/// links and runs it; returns its exit success and stdout.
fn compile_and_run(source: &Path, exe_name: &str) -> (bool, String) {
    let root = root();
    let target_dir = root.join("target").join("capi");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .current_dir(&root)
        .args(["build", "--release", "-p", "rollover-capi"])
        .env("CARGO_TARGET_DIR", &target_dir)
        .status()
        .expect("cargo");
    assert!(status.success(), "building librollover_capi.a failed");
    let lib = target_dir.join("release");
    let exe = target_dir.join(exe_name);
    let cc = Command::new("cc")
        .arg("-std=c11")
        .arg("-Wall")
        .arg("-Werror")
        .arg("-I")
        .arg(root.join("firmware-api").join("include"))
        .arg(source)
        .arg("-o")
        .arg(&exe)
        .arg("-L")
        .arg(&lib)
        .args(["-lrollover_capi", "-lm", "-lpthread", "-ldl"])
        .output()
        .expect("cc not found: run ./scripts/test-all.sh, which installs a C compiler");
    assert!(cc.status.success(), "C build failed:\n{}", String::from_utf8_lossy(&cc.stderr));
    let run = Command::new(&exe).output().expect("running the C program");
    (run.status.success(), String::from_utf8_lossy(&run.stdout).into_owned())
}

#[test]
fn c_program_drives_the_controller_through_the_header() {
    let (ok, stdout) =
        compile_and_run(&root().join("tests").join("c").join("abi_test.c"), "abi_test");
    assert!(ok, "abi_test failed:\n{stdout}");
    let fold = stdout
        .lines()
        .find_map(|l| l.strip_prefix("fold "))
        .and_then(|h| u32::from_str_radix(h.trim(), 16).ok())
        .expect("fold line");
    assert_eq!(fold, rust_fold(), "C and Rust see different commands");
}

#[test]
fn the_header_example_runs() {
    let header =
        std::fs::read_to_string(root().join("firmware-api").join("include").join("rollover.h"))
            .unwrap();
    let start = header.find(" * ```c\n").expect("the header has a C example");
    let body = &header[start + " * ```c\n".len()..];
    let end = body.find(" * ```\n").expect("the example is closed");
    let program: String = body[..end]
        .lines()
        .map(|l| l.strip_prefix(" * ").or_else(|| l.strip_prefix(" *")).unwrap_or(l))
        .map(|l| format!("{l}\n"))
        .collect();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let source = dir.join("header_example.c");
    std::fs::write(&source, program).unwrap();
    let (ok, stdout) = compile_and_run(&source, "header_example");
    assert!(ok, "the header's example failed:\n{stdout}");
    // 500 ticks, still exploring (mode 0), lying on the left side (theta near pi / 2).
    let line = stdout.lines().next().unwrap_or_default();
    assert!(line.starts_with("500 ticks, mode 0, theta 1.5"), "unexpected output: {line}");
    assert!(line.ends_with(" 0 late frames"), "unexpected output: {line}");
}
