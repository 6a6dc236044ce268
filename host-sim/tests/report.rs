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
use rollover_host_sim::engine::CommandKind;
use rollover_host_sim::experiments::report;
use rollover_host_sim::experiments::sweep;
use rollover_host_sim::figures;
use rollover_host_sim::output::{prepare_dir, write_json};
use rollover_host_sim::results::analysis::{self, Agreement, Analysis, MixtureOut, StateOut};
use rollover_host_sim::results::authority;
use rollover_host_sim::results::commands;
use rollover_host_sim::results::demo::{Config, DemoRecord, RunFacts, StageRecord};
use rollover_host_sim::results::explore::{self, FaultSummary, Peak};
use rollover_host_sim::results::primitives::{self, Kept, SliceTiming};
use rollover_host_sim::results::realize::{self, ChainOut, Clip, LevelOut, Poses, StepOut};
use rollover_host_sim::trace_file::{TraceHeader, TraceWriter};
use std::collections::BTreeMap;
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

fn peak(center_deg: f64) -> Peak {
    Peak {
        center_deg,
        density_per_deg: 0.01,
        prominence_per_deg: 0.01,
        lo_deg: center_deg - 10.0,
        hi_deg: center_deg + 10.0,
    }
}

fn explore_summary(commands: CommandKind, peaks: Vec<Peak>) -> explore::Summary {
    explore::Summary {
        complete: true,
        error: None,
        age_months: 5.0,
        seconds: 10.0,
        seed: 1,
        commands,
        ticks: 500,
        wall_seconds: 3.3,
        real_time_factor: 3.0,
        faults: FaultSummary(BTreeMap::from([("total".to_string(), 0)])),
        mass_kg: 7.0,
        height_m: 0.62,
        muscles: 146,
        dof: 22,
        physics_step_s: 0.005,
        solver_iterations: Some(8),
        strength: 1.0,
        peak_count: peaks.len(),
        region_transitions: peaks.len().saturating_sub(1) as u64,
        peaks,
        max_joint_separation_m: 0.0,
        max_link_speed_m_s: 1.0,
        histogram_smoothing_deg: 4.0,
        execution: None,
        controller: Default::default(),
    }
}

fn state(label: &str, peak_deg: f64, lower_deg: f64, upper_deg: f64, weight: f64) -> StateOut {
    StateOut { label: label.into(), peak_deg, lower_deg, upper_deg, weight }
}

fn transition(online: (u32, u32), offline: (u32, u32)) -> analysis::TransitionOut {
    analysis::TransitionOut {
        online: analysis::Counts { success: online.0, failure: online.1 },
        offline: analysis::Counts { success: offline.0, failure: offline.1 },
        offline_success_transit_ticks: vec![200; offline.0 as usize],
    }
}

fn analysis_of(states: Vec<StateOut>, transitions: &[(&str, analysis::TransitionOut)]) -> Analysis {
    let mixture = MixtureOut { k: states.len(), components: Vec::new(), mdl_by_k: vec![Some(1.0)] };
    Analysis {
        ticks: 500,
        undefined_ticks: 0,
        tau_ticks: 10.0,
        n_eff: 50.0,
        streaming_states: states.clone(),
        stable_states: states,
        mixture: mixture.clone(),
        streaming_mixture: mixture,
        transitions: transitions.iter().map(|(k, t)| (k.to_string(), t.clone())).collect(),
        online_trials: 6,
        offline_trials: 7,
        label_agreement: Some(0.9),
        agreement_breakdown: Agreement::default(),
        peak_differences_deg: None,
        stored_trials: 0,
        stored_agreement: Agreement::default(),
        relabelings: Vec::new(),
        memory_counters: BTreeMap::new(),
    }
}

fn counts(starts: u32, reached: u32) -> realize::Counts {
    realize::Counts { starts, reached, timed_out: starts - reached, ..Default::default() }
}

/// A demo directory with every file the report reads, written with the result types.
fn fixture(dir: &Path) {
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let (cm, ex, sh) = (dir.join("commands"), dir.join("explore"), dir.join("shuffled"));
    for d in [&cm, &ex, &sh] {
        prepare_dir(d).unwrap();
    }
    let commands = commands::Summary {
        muscles: 146,
        ticks: 500,
        seconds: 10.0,
        seed: 1,
        interval_s: 0.02,
        drift: 0.02,
        sigma: 0.1,
        mean_command: 0.1835,
        zero_fraction: 0.255,
        one_fraction: 0.004,
    };
    write_json(&cm.join("summary.json"), &commands).unwrap();
    png(&cm.join("commands.png"), "Fig. 3");
    png(&cm.join("command_distribution.png"), "Fig. 4");
    let summary = explore_summary(CommandKind::RandomWalk, vec![peak(80.0), peak(180.0)]);
    write_json(&ex.join("summary.json"), &summary).unwrap();
    let states = vec![state("A", 80.0, 60.0, 100.0, 0.4), state("B", 180.0, 160.0, 200.0, 0.6)];
    let analysis = analysis_of(
        states,
        &[("AtoB", transition((1, 3), (1, 4))), ("BtoA", transition((0, 2), (0, 2)))],
    );
    write_json(&ex.join("analysis.json"), &analysis).unwrap();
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
    let kept = |contribution: f64, muscles: u32| Kept { contribution, muscles };
    let stable_states = vec!["A at 80.0 deg".to_string(), "B at 180.0 deg".to_string()];
    let primitives = primitives::Summary {
        run: ex.display().to_string(),
        complete: true,
        incomplete_reason: None,
        memory: "batch-states".into(),
        stable_states: stable_states.clone(),
        contribution: 0.9,
        transitions: vec![primitives::TransitionOut {
            transition: "AtoB".into(),
            direction: "next".into(),
            status: "built".into(),
            successes: 1,
            failures: 4,
            lifetime_successes: 1,
            lifetime_failures: 4,
            muscles_total: 146,
            muscles_active: 146,
            muscles_kept: vec![kept(0.85, 80), kept(0.9, 95), kept(0.95, 110)],
            eigenvalue: 1.0,
            in_library: true,
        }],
        library: "primitives.bin".into(),
        library_bytes: 100,
        primitives: 1,
        consolidation_calls: 1,
        consolidation_max_call_ops: 4000,
        consolidation_total_ops: 4000,
        consolidation_wall_seconds: 0.001,
        consolidation_ops_per_call: 4000,
        consolidation_timing: SliceTiming {
            total_s: 0.001,
            median_call_us: 1.0,
            p99_call_us: 1.0,
            max_call_us: 1.0,
        },
        same_as_controller_library: None,
    };
    write_json(&ex.join("primitives.json"), &primitives).unwrap();
    let level = |contribution: f64, reached: u32| LevelOut {
        contribution,
        muscles_kept: 90,
        counts: counts(5, reached),
        median_ticks_to_target: (reached > 0).then_some(150),
        random_masks: realize::Counts::default(),
    };
    let chain = |sequence: &str, complete: u32, steps: Vec<StepOut>| ChainOut {
        sequence: sequence.into(),
        contribution: 0.9,
        runs: 5,
        complete,
        steps,
        figure: format!("chain_{sequence}.png"),
    };
    let step = StepOut { step: 0, transition: "AtoB".into(), counts: counts(5, 3) };
    let realize = realize::Summary {
        run: ex.display().to_string(),
        memory: "batch-states".into(),
        after_window: "hold-last".into(),
        random_masks_per_level: 0,
        stable_states,
        starts_requested: 5,
        transitions: vec![realize::TransitionOut {
            transition: "AtoB".into(),
            representative_departure_tick: 100,
            start_ticks: vec![50, 450],
            levels: vec![level(0.85, 1), level(0.9, 4), level(0.95, 4), level(1.0, 5)],
            control: counts(5, 0),
            own_replay: None,
            success_entry_ticks: vec![200],
            representative_entry_ticks: Some(200),
        }],
        chains: vec![chain("A,B", 3, vec![step]), chain("longest", 2, Vec::new())],
        unavailable_chains: vec!["C,B,C".into()],
        resimulated_ticks: 500,
        wall_seconds: 1.0,
    };
    write_json(&ex.join("realize.json"), &realize).unwrap();
    let stored = |tick, reached| authority::StoredSuccess {
        departure_tick: tick,
        entry_ticks: Some(30),
        sequence_ticks: 85,
        reached,
        starts: 2,
    };
    let auth = authority::Summary {
        run: ex.display().to_string(),
        memory: "batch-states".into(),
        stable_states: vec!["A at 90.0 deg".into(), "B at 180.0 deg".into()],
        starts_requested: 2,
        play_ticks: 450,
        search: authority::SearchSettings {
            iterations: 0,
            population: 20,
            elite: 5,
            batch: 5,
            segments: 5,
            sequence_ticks: 100,
            groups: 52,
            seed: 1,
        },
        transitions: vec![authority::TransitionAuthority {
            transition: "AtoB".into(),
            held_out_ticks: vec![50, 450],
            training_ticks: vec![],
            control_reached: 0,
            stored: vec![stored(200, 2), stored(300, 1)],
            stored_best: Some(2),
            stored_median: Some(2),
            stored_worst: Some(1),
            robust_choice: None,
            search: None,
        }],
        wall_seconds: 1.0,
    };
    write_json(&ex.join("authority.json"), &auth).unwrap();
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
    let poses = Poses {
        dt_s: 0.1,
        links: body.links.iter().map(|l| l.name.clone()).collect(),
        clips: vec![Clip { title: "AtoB at 90 %".into(), frames, theta_deg: vec![90.0; 12] }],
    };
    write_json(&ex.join("realize_poses.json"), &poses).unwrap();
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
    write_json(
        &sh.join("summary.json"),
        &explore_summary(CommandKind::Shuffled, vec![peak(180.0)]),
    )
    .unwrap();
    let shuffled = analysis_of(vec![state("A", 180.0, 150.0, 210.0, 1.0)], &[]);
    write_json(&sh.join("analysis.json"), &shuffled).unwrap();
    png(&sh.join("theta_density.png"), "Fig. 8");
    let demo = DemoRecord {
        finished: true,
        version: "test".into(),
        git_commit: None,
        config: Config {
            age_months: 5.0,
            seconds: 10.0,
            shuffled_seconds: Some(10.0),
            commands_seconds: Some(10.0),
            seed: 1,
            quick: true,
            starts: 5,
            contributions: "0.85,0.9,0.95,1.0".into(),
            sequences: vec!["A,B".into(), "longest".into()],
            realize_jobs: 1,
            authority_iterations: 0,
        },
        command_line: "rollover demo --seconds 10".into(),
        equivalent_commands: vec!["rollover explore --seconds 10".into()],
        stages: vec![StageRecord {
            name: "explore (random walk)".into(),
            status: "ok".into(),
            wall_s: 1.0,
            result: "fixture".into(),
            command: "rollover explore --seconds 10".into(),
        }],
        wall_s: 1.0,
        facts: RunFacts::default(),
    };
    write_json(&dir.join("demo.json"), &demo).unwrap();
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
    // Every result file is read (none "not available").
    let f = report::facts(&dir);
    assert_eq!(
        (f.mean_command, f.explore_seconds, f.peaks_deg.as_ref().map(Vec::len)),
        (Some(0.1835), Some(10.0), Some(2))
    );
    assert_eq!(f.stable_state_count(), Some(2));
    assert_eq!(f.transitions["AtoB"].offline_failure, 4);
    assert_eq!(f.shuffled_stable_states.as_ref().map(Vec::len), Some(1));
    assert_eq!((f.primitives, f.kept_fraction_90), (Some(1), Some(95.0 / 146.0)));
    assert_eq!((f.success_at(0.9), f.realize_control), (Some(0.8), Some((0, 5))));
    assert_eq!((f.chains.len(), f.unavailable_chains.len()), (2, 1));
    let a = f.authority.as_ref().expect("authority.json is read");
    assert_eq!((a.starts, a.control, a.stored_best, a.search), (2, 0, 2, None));
    let path = report::write_report(&dir).unwrap();
    let html = std::fs::read_to_string(&path).unwrap();
    assert!(html.contains("<pre>rollover demo --seconds 10</pre>"), "demo.json's configuration");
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
        "command authority",
        "2 / 2 / 1",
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
