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

mod common;

#[test]
fn the_mujoco_twin_loads_and_its_muscles_give_the_plants_force() {
    let (body, stdout, stderr) = common::check_exported_twin("--check-twin", &[]);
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
}
