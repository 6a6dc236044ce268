//! The demo report in a real browser, and the sweep.
//!
//! `report_loads_in_chromium` builds a small fabricated demo directory (fixture JSON result
//! files, PNG figures drawn by `figures.rs`, a short theta trace with posture keyframes and a
//! realize_poses.json), writes its report and opens it in headless Chromium: every `<img>`
//! must have loaded (the page's own script counts them into `data-figures-loaded`), both
//! animation clips must be set up, and a screenshot is saved. Without a `chromium` binary the
//! test fails with one line naming it (docs/DESIGN.md, "Policy for external tools in tests":
//! a missing tool never turns a check into a pass; `./scripts/test-all.sh` installs it).
//!
//! `sweep_*` run the `rollover` binary itself on a tiny grid with very short runs.

// Helpers outside #[test] functions are test code too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_host_sim::body::segments::LinkPose;
use rollover_host_sim::body::{Body, BodyParams};
use rollover_host_sim::experiments::sweep;
use rollover_host_sim::figures;
use rollover_host_sim::output::{prepare_dir, write_json};
use rollover_host_sim::report;
use rollover_host_sim::trace_file::{TraceHeader, TraceWriter};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    prepare_dir(&d).unwrap();
    d
}

fn png(path: &Path, title: &str) {
    figures::bar_chart(path, title, "x", "y", 0.0, 1.0, &[1.0, 3.0, 2.0, 4.0]).unwrap();
}

/// Rotation by `phi` about the world x axis (the body's long axis at the build pose).
fn rolled(body: &Body, phi: f32) -> Vec<LinkPose> {
    let (s, c) = (phi / 2.0).sin_cos();
    body.neutral_poses()
        .into_iter()
        .map(|p| {
            let [x, y, z] = p.translation;
            let (sp, cp) = phi.sin_cos();
            LinkPose {
                translation: [x, y * cp - z * sp + 0.1, y * sp + z * cp],
                rotation: [s, 0.0, 0.0, c],
            }
        })
        .collect()
}

/// A demo directory with every file the report reads.
fn fixture(dir: &Path) {
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let (cm, ex, sh) = (dir.join("commands"), dir.join("explore"), dir.join("shuffled"));
    for d in [&cm, &ex, &sh] {
        prepare_dir(d).unwrap();
    }
    write_json(&cm.join("summary.json"), &json!({"mean_command": 0.1835, "zero_fraction": 0.255}))
        .unwrap();
    png(&cm.join("commands.png"), "Fig. 3");
    png(&cm.join("command_distribution.png"), "Fig. 4");
    let peaks = json!([{"center_deg": 80.0}, {"center_deg": 180.0}]);
    write_json(
        &ex.join("summary.json"),
        &json!({"age_months": 5.0, "strength": 1.0, "seconds": 10.0, "real_time_factor": 3.0,
                "commands": "random-walk", "peaks": peaks, "region_transitions": 1}),
    )
    .unwrap();
    write_json(
        &ex.join("analysis.json"),
        &json!({
            "stable_states": [
                {"label": "A", "peak_deg": 80.0, "lower_deg": 60.0, "upper_deg": 100.0, "weight": 0.4},
                {"label": "B", "peak_deg": 180.0, "lower_deg": 160.0, "upper_deg": 200.0, "weight": 0.6}],
            "streaming_states": [{"label": "A", "peak_deg": 80.0}, {"label": "B", "peak_deg": 180.0}],
            "transitions": {"AtoB": {"online": {"success": 1, "failure": 3}, "offline": {"success": 1, "failure": 4}},
                            "BtoA": {"online": {"success": 0, "failure": 2}, "offline": {"success": 0, "failure": 2}}},
            "label_agreement": 0.9}),
    )
    .unwrap();
    // 10 s of theta: A (80 deg) for 2 s, a roll to B (180 deg) over 4 s, B for 4 s.
    let header = TraceHeader {
        links: body.links.len() as u16,
        keyframe_interval: 25,
        tick_s: 0.02,
        age_months: 5.0,
        seed: 1,
        command_kind: 0,
    };
    let mut w = TraceWriter::new(Vec::new(), &header).unwrap();
    for t in 1..=500u32 {
        let u = ((t as f32 - 100.0) / 200.0).clamp(0.0, 1.0);
        w.tick(t, (80.0 + 100.0 * u).to_radians()).unwrap();
        if t % 25 == 0 {
            w.keyframe(t, &rolled(&body, u * std::f32::consts::PI)).unwrap();
        }
    }
    std::fs::write(ex.join("theta_trace.bin"), w.finish().unwrap()).unwrap();
    write_json(
        &ex.join("primitives.json"),
        &json!({"primitives": 1, "transitions": [
            {"transition": "AtoB", "status": "built", "successes": 1, "failures": 4, "muscles_total": 146,
             "muscles_kept": [{"contribution": 0.85, "muscles": 80}, {"contribution": 0.9, "muscles": 95},
                              {"contribution": 0.95, "muscles": 110}]}]}),
    )
    .unwrap();
    let level = |c: f64, r: u32| {
        json!({"contribution": c, "muscles_kept": 90, "starts": 5, "reached": r,
                                         "timed_out": 5 - r, "start_timed_out": 0, "faulted": 0})
    };
    write_json(
        &ex.join("realize.json"),
        &json!({"transitions": [{"transition": "AtoB",
                  "levels": [level(0.85, 1), level(0.9, 4), level(0.95, 4), level(1.0, 5)],
                  "control": {"starts": 5, "reached": 0}}],
                "chains": [{"sequence": "A,B", "contribution": 0.9, "runs": 5, "complete": 3,
                            "steps": [{"step": 0, "transition": "AtoB", "starts": 5, "reached": 3}],
                            "figure": "chain_A,B.png"},
                           {"sequence": "longest", "contribution": 0.9, "runs": 5, "complete": 2,
                            "steps": [], "figure": "chain_longest.png"}],
                "unavailable_chains": ["C,B,C"]}),
    )
    .unwrap();
    let frames: Vec<Vec<[f32; 7]>> = (0..12)
        .map(|k| {
            rolled(&body, k as f32 / 11.0 * std::f32::consts::PI)
                .iter()
                .map(|p| {
                    let [x, y, z] = p.translation;
                    let [a, b, c, d] = p.rotation;
                    [x, y, z, a, b, c, d]
                })
                .collect()
        })
        .collect();
    let names: Vec<&str> = body.links.iter().map(|l| l.name.as_str()).collect();
    write_json(
        &ex.join("realize_poses.json"),
        &json!({"dt_s": 0.1, "links": names,
                "clips": [{"title": "AtoB at 90 %", "frames": frames, "theta_deg": vec![90.0; 12]}]}),
    )
    .unwrap();
    for f in [
        "theta_density.png",
        "postures.png",
        "discriminant.png",
        "fisher_AtoB.png",
        "remaining_muscles.png",
        "realize_success.png",
        "chain_A,B.png",
        "chain_longest.png",
    ] {
        png(&ex.join(f), f);
    }
    write_json(&sh.join("summary.json"), &json!({"peaks": [{"center_deg": 180.0}]})).unwrap();
    write_json(
        &sh.join("analysis.json"),
        &json!({"stable_states": [{"label": "A", "peak_deg": 180.0, "lower_deg": 150.0, "upper_deg": 210.0}]}),
    )
    .unwrap();
    png(&sh.join("theta_density.png"), "Fig. 8");
    write_json(
        &dir.join("demo.json"),
        &json!({"finished": true, "version": "test", "git_commit": null,
                "config": {"age_months": 5.0, "seconds": 10.0, "seed": 1},
                "command_line": "rollover demo --seconds 10",
                "stages": [{"name": "explore (random walk)", "status": "ok", "wall_s": 1.0, "result": "fixture"}],
                "wall_s": 1.0}),
    )
    .unwrap();
}

fn find_chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    for name in ["chromium", "chromium-browser", "google-chrome", "google-chrome-stable"] {
        for d in std::env::split_paths(&path) {
            let p = d.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

/// Runs `cmd` with a time limit; returns (success, stdout).
fn run_limited(mut cmd: Command, limit: Duration) -> (bool, String) {
    let out_path =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("chromium-{}.out", std::process::id()));
    let out = std::fs::File::create(&out_path).unwrap();
    let mut child = cmd.stdout(out).stderr(Stdio::null()).stdin(Stdio::null()).spawn().unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let text = std::fs::read_to_string(&out_path).unwrap_or_default();
    let _ = std::fs::remove_file(&out_path);
    (status.is_some_and(|s| s.success()), text)
}

fn attr(dom: &str, name: &str) -> Option<usize> {
    let key = format!("{name}=\"");
    let i = dom.find(&key)? + key.len();
    dom[i..].split('"').next()?.parse().ok()
}

fn chromium(bin: &Path, profile: &Path) -> Command {
    let mut c = Command::new(bin);
    c.args([
        "--headless",
        "--disable-gpu",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--no-first-run",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .arg("--virtual-time-budget=5000");
    c
}

#[test]
fn report_loads_in_chromium() {
    let dir = tmp("report-fixture");
    fixture(&dir);
    let path = report::write_report(&dir).unwrap();
    let html = std::fs::read_to_string(&path).unwrap();
    // Self-contained: no network resource, figures inline.
    assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
    let imgs = html.matches("<img ").count();
    assert_eq!(imgs, 11, "every fixture figure is embedded");
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), imgs);
    assert!(!html.contains("class=\"missing\""), "no figure is missing");
    for needle in [
        "Fig. 3",
        "Fig. 4",
        "Fig. 5",
        "Fig. 6",
        "Fig. 8",
        "Table 1",
        "Fig. 11",
        "Fig. 12-13",
        "Fig. 14",
        "Fig. 15",
        "Fig. 16",
        "paper",
        "0.1835",
        "AtoB",
        "rollover-clips",
    ] {
        assert!(html.contains(needle), "report lacks {needle}");
    }
    assert!(dir.join(report::ANIMATION_FILE).is_file());

    let Some(bin) = find_chromium() else {
        panic!(
            "chromium not found on PATH: run ./scripts/test-all.sh, which installs it (apt-get install chromium)"
        );
    };
    let profile = dir.join("chromium-profile");
    let url = format!("file://{}", path.canonicalize().unwrap().display());
    let mut c = chromium(&bin, &profile);
    c.arg("--dump-dom").arg(&url);
    let (ok, dom) = run_limited(c, Duration::from_secs(90));
    assert!(ok, "chromium --dump-dom failed");
    assert_eq!(attr(&dom, "data-figures-total"), Some(imgs), "the page's own count of <img>");
    assert_eq!(attr(&dom, "data-figures-loaded"), Some(imgs), "every figure decoded");
    assert_eq!(attr(&dom, "data-animation-clips"), Some(2), "both animation clips");

    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report-screenshot.png");
    let _ = std::fs::remove_file(&shot);
    let mut c = chromium(&bin, &profile);
    c.arg(format!("--screenshot={}", shot.display())).arg("--window-size=1100,1800").arg(&url);
    let (ok, _) = run_limited(c, Duration::from_secs(90));
    assert!(ok, "chromium --screenshot failed");
    let bytes = std::fs::read(&shot).unwrap();
    assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000, "screenshot {}", shot.display());
    eprintln!("screenshot: {}", shot.display());
}

fn rollover(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rollover")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn sweep_runs_then_resumes() {
    let dir = tmp("sweep-tiny");
    let d = dir.to_str().unwrap();
    let args = [
        "sweep",
        "--age-months",
        "3,5",
        "--seeds",
        "1",
        "--seconds",
        "2",
        "--starts",
        "1",
        "--jobs",
        "2",
        "--out",
        d,
    ];
    let (code, out, err) = rollover(&args);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("0 already finished and skipped, 2 to run"), "{out}");
    for c in ["age3_seed1", "age5_seed1"] {
        assert!(dir.join(c).join("demo.json").is_file());
        assert!(dir.join(c).join("report.html").is_file());
    }
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.starts_with(sweep::CSV_HEADER));
    assert!(csv.lines().nth(1).unwrap().starts_with("3,1,true,"), "{csv}");
    assert!(std::fs::read(dir.join("sweep.png")).unwrap().starts_with(b"\x89PNG"));
    // Second run: both cells skipped.
    let (code, out, _) = rollover(&args);
    assert_eq!(code, 0);
    assert!(out.contains("2 already finished and skipped, 0 to run"), "{out}");
    // A corrupt cell is run again.
    let p = dir.join("age5_seed1").join("demo.json");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replace("\"finished\": true", "\"finished\": false ")).unwrap();
    assert_eq!(sweep::pending(&dir, &sweep::grid(&[3.0, 5.0], &[1])).len(), 1);
    // Collect alone.
    let (code, out, _) = rollover(&["sweep", "--collect", d]);
    assert_eq!(code, 0);
    assert!(out.contains("wrote"), "{out}");
}

#[test]
fn sweep_writes_a_slurm_array() {
    let dir = tmp("sweep-slurm");
    let d = dir.to_str().unwrap();
    let (code, out, err) = rollover(&[
        "sweep",
        "--slurm",
        "--age-months",
        "1,3,5,7,9,11",
        "--seeds",
        "1-2",
        "--seconds",
        "20",
        "--out",
        d,
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let script = std::fs::read_to_string(dir.join("sweep.slurm")).unwrap();
    assert!(script.starts_with("#!/bin/bash\n"));
    assert!(script.contains("#SBATCH --array=0-11\n"), "{script}");
    assert!(script.contains("AGES=(1 3 5 7 9 11)\n") && script.contains("SEEDS=(1 2)\n"));
    assert!(script.contains("--skip-controls --resume --seconds 20"), "{script}");
    // Task i runs the cell the sweep itself numbers i.
    let cells = sweep::grid(&[1.0, 3.0, 5.0, 7.0, 9.0, 11.0], &[1, 2]);
    for task in [0usize, 7, 11] {
        let out = Command::new("bash")
            .arg(dir.join("sweep.slurm"))
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("ROLLOVER", "echo")
            .output()
            .unwrap();
        assert!(out.status.success());
        let line = String::from_utf8_lossy(&out.stdout).into_owned();
        let c = &cells[task];
        assert!(line.contains(&format!("/{} ", c.name())), "{task}: {line}");
        assert!(
            line.contains(&format!("--age-months {} --seed {} ", c.age_months, c.seed)),
            "{line}"
        );
    }
    let out = Command::new("bash")
        .arg(dir.join("sweep.slurm"))
        .env("SLURM_ARRAY_TASK_ID", "12")
        .env("ROLLOVER", "echo")
        .output()
        .unwrap();
    assert!(!out.status.success(), "task 12 is outside the grid");
}

#[test]
fn bad_flags_are_one_line_and_exit_2() {
    for args in [
        &["demo", "--seed", "x"][..],
        &["sweep", "--seeds", "5-1"],
        &["demo", "--age-months", "13"],
    ] {
        let (code, out, err) = rollover(args);
        assert_eq!(code, 2, "{args:?}: {out}{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
    }
}
