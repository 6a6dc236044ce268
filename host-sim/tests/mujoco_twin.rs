//! The MuJoCo twin of the body (`rollover body --mjcf`): it loads in MuJoCo, and its muscles
//! are the plant's. With the default plant law every actuator is a tension on its tendon that
//! `scripts/mujoco-bench.py` computes each step with the plant's formulas from the Hill
//! constants the actuator carries; this test exports the twin, has the script load it in MuJoCo (its pinned version,
//! in the venv `scripts/test-all.sh` prepares), check that a tension written to an actuator
//! is that pull on its tendon (and the tendons' moment arms times it on the joints), and
//! print the script's tension at three operating points of three muscles, which must be the
//! plant's own `Muscle::force` there.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_host_sim::body::mjcf::{MjcfOptions, to_mjcf};
use rollover_host_sim::body::{Body, BodyParams};
use std::path::Path;
use std::process::Command;

#[test]
fn the_mujoco_twin_loads_and_its_muscles_give_the_plants_force() {
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let dir = std::env::temp_dir().join(format!("rollover-twin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let xml = dir.join("infant.xml");
    std::fs::write(&xml, to_mjcf(&body, &MjcfOptions::default())).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/mujoco-bench.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg("--check-twin")
        .arg(&xml)
        .output()
        .unwrap_or_else(|e| {
            panic!("python3 is needed for the MuJoCo twin ({e}); scripts/test-all.sh installs it")
        });
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "mujoco-bench.py --check-twin failed (MuJoCo from PyPI: python3 scripts/mujoco-bench.py \
         --install-only):\n{stdout}\n{stderr}"
    );
    let mut points = 0;
    for line in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let k = v["muscle"].as_u64().unwrap() as usize;
        let (a, len, vel, f) = (
            v["activation"].as_f64().unwrap() as f32,
            v["length_m"].as_f64().unwrap() as f32,
            v["velocity_m_s"].as_f64().unwrap() as f32,
            v["force_n"].as_f64().unwrap(),
        );
        let plant = body.muscles[k].force(a, len, vel) as f64;
        // The script computes in f64 from the plant's f32 constants, the plant in f32.
        assert!(
            (f - plant).abs() <= 2e-6 * plant.max(1.0),
            "{}: a {a}, length {len} m, velocity {vel} m/s: twin {f} N, plant {plant} N",
            body.muscles[k].name
        );
        assert!(plant > 0.0);
        points += 1;
    }
    assert_eq!(points, 9, "three operating points of three muscles:\n{stdout}\n{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
