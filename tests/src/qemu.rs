//! The images of `firmware-api/m4f` and `firmware-api/rv32`, built in their own target
//! directory (`target/m4f`: the outer `cargo test` holds the main one), and QEMU runs of
//! them with semihosting. A missing Rust target or emulator fails the test with one line
//! saying how to install it (docs/DESIGN.md, "Policy for external tools in tests").

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The workspace's root directory.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(Path::to_path_buf).unwrap_or_default()
}

/// Where the images are built: `target/m4f` (README's test command builds them there too).
pub fn images_dir() -> PathBuf {
    workspace_root().join("target").join("m4f")
}

/// Builds `package` in release for each of `triples` into [`images_dir`] (cargo makes a
/// repeated build a no-op); returns each target's release directory, in order.
pub fn build(package: &str, triples: &[&str]) -> Vec<PathBuf> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut command = Command::new(cargo);
    command.current_dir(workspace_root()).args(["build", "--release", "-p", package]);
    for triple in triples {
        command.args(["--target", triple]);
    }
    let status = command
        .env("CARGO_TARGET_DIR", images_dir())
        .status()
        .expect("cannot run cargo to build the images");
    assert!(
        status.success(),
        "building {package} for {triples:?} failed (a missing target: `rustup target add` it, \
         or run README's test command, which installs it)"
    );
    triples.iter().map(|t| images_dir().join(t).join("release")).collect()
}

/// The release directory of the Cortex-M4F images (`rollover-m4f`, `rollover-m4f-replay`,
/// `rollover-m4f-pil`), built once per test binary.
pub fn m4f_images() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| build("rollover-m4f", &["thumbv7em-none-eabihf"]).remove(0))
}

/// A QEMU machine: the emulator, its machine arguments, and the Debian package that has it.
#[derive(Clone, Copy, Debug)]
pub struct Machine {
    /// The emulator and its machine arguments (`qemu-system-arm -cpu cortex-m4 -machine
    /// mps2-an386`).
    pub command: &'static [&'static str],
    /// The Debian package of the emulator, for the error when it is missing.
    pub package: &'static str,
}

/// The Cortex-M4F board of the main images.
pub const MPS2_AN386: Machine = Machine {
    command: &["qemu-system-arm", "-cpu", "cortex-m4", "-machine", "mps2-an386"],
    package: "qemu-system-arm",
};

/// Runs `image` on `machine` in `cwd` (where it reads and writes its files over
/// semihosting), with a semihosting command line of the image's file name and `args` when
/// `args` is not empty; kills it after `timeout`. Returns (exit code, stdout).
pub fn run(
    machine: &Machine,
    image: &Path,
    cwd: &Path,
    args: &[&str],
    timeout: Duration,
) -> (i32, String) {
    let mut config = String::from("enable=on,target=native");
    if !args.is_empty() {
        let program = image.file_name().and_then(|n| n.to_str()).unwrap_or("image");
        config.push_str(",arg=");
        config.push_str(program);
        for a in args {
            assert!(!a.contains([',', ' ']), "semihosting argument {a:?}");
            config.push_str(",arg=");
            config.push_str(a);
        }
    }
    let (program, machine_args) = machine.command.split_first().expect("a QEMU command");
    let mut child = Command::new(program)
        .current_dir(cwd)
        .args(machine_args)
        .args(["-nographic", "-semihosting-config", &config, "-kernel"])
        .arg(image)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| {
            panic!(
                "{program} not found ({e}): run README's test command, which installs it \
                 (Debian: apt-get install {})",
                machine.package
            )
        });
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("waiting for qemu") {
            let mut out = String::new();
            use std::io::Read;
            child.stdout.take().expect("stdout").read_to_string(&mut out).expect("qemu output");
            return (status.code().unwrap_or(-1), out);
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            panic!("{program} did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The report lines of an image's output (its log and trace lines dropped).
pub fn report_lines(text: &str) -> Vec<&str> {
    text.lines().filter(|l| !l.starts_with("log ") && !l.starts_with("trace ")).collect()
}

/// Asserts that an image's report lines are the host's (`host_text`), line for line; `name`
/// names the image in the message.
pub fn assert_same_report(name: &str, stdout: &str, host_text: &str) {
    let got = report_lines(stdout);
    let expected = report_lines(host_text);
    for (i, (t, h)) in got.iter().zip(&expected).enumerate() {
        assert_eq!(t, h, "line {i} differs between {name} and the host");
    }
    assert_eq!(got.len(), expected.len(), "{name} output:\n{stdout}");
}

/// The peaks of the image's stack line (`stack peak T bytes (rollover_init I bytes)`), bytes:
/// (the ticks', rollover_init's).
pub fn stack_peaks(stdout: &str) -> (usize, usize) {
    let line = stdout.lines().find(|l| l.contains("stack peak")).expect("no stack peak line");
    let numbers: Vec<usize> =
        line.split(|c: char| !c.is_ascii_digit()).filter_map(|w| w.parse().ok()).collect();
    let [ticks, init] = numbers[numbers.len().saturating_sub(2)..] else {
        panic!("stack line: {line}")
    };
    (ticks, init)
}
