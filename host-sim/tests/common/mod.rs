//! What the MuJoCo twin's tests share: the 5-month twin exported to a temporary file and one
//! check of `scripts/mujoco-bench.py` run on it (MuJoCo from PyPI, in the venv
//! `scripts/test-all.sh` prepares).

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_host_sim::body::mjcf::{MjcfOptions, to_mjcf};
use rollover_host_sim::body::{Body, BodyParams};
use std::path::Path;
use std::process::Command;

/// Exports the 5-month body's twin and runs `mujoco-bench.py CHECK XML EXTRA...` on it; the
/// body, and the script's stdout and stderr. A missing python3 or a failed check fails the
/// test with the script's output.
pub fn check_exported_twin(check: &str, extra: &[String]) -> (Body, String, String) {
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let tag = check.trim_start_matches('-');
    let dir = std::env::temp_dir().join(format!("rollover-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let xml = dir.join("infant.xml");
    std::fs::write(&xml, to_mjcf(&body, &MjcfOptions::default())).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/mujoco-bench.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(check)
        .arg(&xml)
        .args(extra)
        .output()
        .unwrap_or_else(|e| {
            panic!("python3 is needed for the MuJoCo twin ({e}); scripts/test-all.sh installs it")
        });
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        out.status.success(),
        "mujoco-bench.py {check} failed (MuJoCo from PyPI: python3 scripts/mujoco-bench.py \
         --install-only):\n{stdout}\n{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    (body, stdout, stderr)
}
