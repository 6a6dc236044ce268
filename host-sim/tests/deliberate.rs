//! Deliberate rolls in both engines (issue 25, item 3): `rollover successes` writes a run's
//! recorded successes with their rapier start states, and `scripts/mujoco-bench.py
//! --deliberate` puts the MuJoCo twin in each of those states and plays the run's commands.
//!
//! What a user relies on: played from its start in rapier, a success is the run itself (every
//! tick's theta equals the recorded bits, and it arrives when the run did); and the twin's
//! start is rapier's (every link where rapier had it, theta one tick later within a few
//! degrees of rapier's), so that whatever differs afterwards is the engines, not the mapping.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_host_sim::experiments::{explore, successes};
use rollover_host_sim::output;
use rollover_host_sim::results::successes::Summary;
use std::path::Path;
use std::process::Command;

#[test]
fn recorded_successes_replay_in_rapier_and_start_the_twin_where_rapier_was() {
    let dir = std::env::temp_dir().join(format!("rollover-deliberate-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = dir.join("run");
    // Seed 3's first 60 s store four successes.
    explore::run(&explore::Args {
        seconds: 60.0,
        seed: 3,
        quiet: true,
        ..explore::Args::defaults(&run).unwrap()
    })
    .unwrap();
    let file = dir.join("play").join("successes.json");
    let xml = dir.join("play").join("twin.xml");
    successes::run(&successes::Args {
        dir: run.clone(),
        count: 2,
        extra_seconds: 1.0,
        memory: rollover_host_sim::run_memory::MemorySource::BatchStates,
        out: Some(file.clone()),
        mjcf: Some(xml.clone()),
        plant: Default::default(),
    })
    .unwrap();
    let s: Summary = output::read_json(&file).unwrap();
    assert_eq!(s.successes.len(), 2, "{} stored", s.stored_successes);
    assert_eq!(s.extra_ticks, 50);
    for x in &s.successes {
        let n = x.commands.len() as u32;
        assert_eq!(n, x.recorded_arrival_ticks + s.extra_ticks);
        assert_eq!(x.rapier_equal_ticks, n, "{}: rapier replays the run bit for bit", x.transition);
        assert_eq!(x.rapier_arrived_after, Some(x.recorded_arrival_ticks), "{}", x.transition);
        assert!(
            x.commands.iter().all(|c| c.len() == 146 && c.iter().all(|u| (0.0..=1.0).contains(u)))
        );
        assert_eq!(x.start.poses.len(), s.links.len());
        assert_eq!(x.start.activations.len(), 146);
        // A recorded success is a roll: theta leaves the start state and enters the target.
        let last = *x.rapier_theta_rad.last().unwrap();
        let target = s.states.iter().find(|t| t.label == x.to).unwrap();
        let inside = |th: f32| {
            let arc = |a: f32, b: f32| (b - a).rem_euclid(std::f32::consts::TAU);
            arc(target.lower_rad, th) <= arc(target.lower_rad, target.upper_rad)
        };
        assert!(inside(x.rapier_theta_rad[x.recorded_arrival_ticks as usize - 1]));
        assert!(last.is_finite());
    }

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/mujoco-bench.py");
    let out_dir = dir.join("mujoco");
    let out = Command::new("python3")
        .arg(&script)
        .arg("--deliberate")
        .arg(&file)
        .arg("--out")
        .arg(&out_dir)
        .arg("--no-build")
        .output()
        .unwrap_or_else(|e| panic!("python3 is needed for the MuJoCo twin ({e})"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "mujoco-bench.py --deliberate failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("rapier arrives in 2 of 2"), "{stdout}");
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("deliberate.json")).unwrap())
            .unwrap();
    let rows = result["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for r in rows {
        let fit = &r["start_fit"];
        // rapier's joints are soft (their anchors part by up to a few mm), MuJoCo's exact.
        assert!(fit["position_error_m"].as_f64().unwrap() < 5e-3, "{r:#}");
        assert!(fit["orientation_error_rad"].as_f64().unwrap() < 0.01, "{r:#}");
        let (rt, mt) = (
            r["rapier_theta_deg"][0].as_f64().unwrap(),
            r["mujoco_theta_deg"][0].as_f64().unwrap(),
        );
        let gap = ((rt - mt + 180.0).rem_euclid(360.0) - 180.0).abs();
        assert!(gap < 3.0, "one tick after the start: rapier {rt} deg, MuJoCo {mt} deg");
    }
    assert!(std::fs::read_to_string(out_dir.join("deliberate.svg")).unwrap().contains("<polyline"));
    let _ = std::fs::remove_dir_all(&dir);
}
