//! Issue 16: the thirteen ways bad input, damaged files and signals got through, each run
//! against the real `rollover` binary (plus the "also mend" list). Runs are seconds long
//! (`explore --seconds 2`).
//!
//! README's promise checked here: bad arguments give one line on stderr and exit status 2
//! before any work; a failed run exits 1 with one line; an incomplete trace exits 3.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_core::trace::{HEADER_BYTES, MAX_WRITE_BYTES, Record, Source, TickRecord};
use rollover_core::trace::{TraceEncoder, TraceHeader};
use rollover_core::{Controller, ControllerConfig, MUSCLES, SensorFrame};
use rollover_host_sim::results::explore;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_rollover");

static CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("hardening").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rollover(dir: &Path, args: &[&str]) -> Output {
    Command::new(EXE).args(args).current_dir(dir).env_remove("RUST_LOG").output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit status `code` with exactly one line on stderr; returns that line.
fn fails_with(o: &Output, code: i32, what: &str) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "{what}: {err}");
    assert_eq!(err.lines().count(), 1, "{what}: not one line: {err:?}");
    err
}

/// A short explore run in `dir/run`.
fn explore(dir: &Path) -> PathBuf {
    let o = rollover(dir, &["explore", "--seconds", "2", "--seed", "7", "--out", "run", "--quiet"]);
    assert!(o.status.success(), "explore: {}", stderr(&o));
    dir.join("run")
}

/// Re-seals the CRC of the trace record at `at` (tag, len, payload).
fn reseal(bytes: &mut [u8], at: usize) {
    let len = bytes[at + 1] as usize;
    let crc = CRC32.checksum(&bytes[at..at + 2 + len]);
    bytes[at + 2 + len..at + 6 + len].copy_from_slice(&crc.to_le_bytes());
}

/// Byte offset of the end marker (the last record, 26 bytes).
fn end_marker(bytes: &[u8]) -> usize {
    let at = bytes.len() - (2 + 20 + 4);
    assert_eq!(bytes[at], b'E');
    at
}

#[test]
fn f01_non_regular_output_targets_are_refused_and_left_alone() {
    let dir = tmp("f01");
    let fifo = dir.join("f.xml");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let o = rollover(&dir, &["body", "--mjcf", "f.xml"]);
    let e = fails_with(&o, 1, "mjcf into a FIFO");
    assert!(e.contains("not a regular file"), "{e}");
    assert!(!std::fs::symlink_metadata(&fifo).unwrap().file_type().is_file(), "FIFO replaced");

    let target = dir.join("elsewhere.xml");
    std::fs::write(&target, b"keep").unwrap();
    std::os::unix::fs::symlink(&target, dir.join("link.xml")).unwrap();
    let o = rollover(&dir, &["body", "--mjcf", "link.xml"]);
    let e = fails_with(&o, 1, "mjcf onto a symlink");
    assert!(e.contains("symbolic link"), "{e}");
    assert!(std::fs::symlink_metadata(dir.join("link.xml")).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read(&target).unwrap(), b"keep");

    // A character device (as root: a copy of /dev/null, never the real one).
    let dev = dir.join("dev");
    let made = Command::new("mknod").arg(&dev).args(["c", "1", "3"]).stderr(Stdio::null()).status();
    if made.is_ok_and(|s| s.success()) {
        let o = rollover(&dir, &["body", "--mjcf", "dev"]);
        fails_with(&o, 1, "mjcf onto a device node");
        assert!(!std::fs::symlink_metadata(&dev).unwrap().file_type().is_file(), "device replaced");
    } else {
        eprintln!("f01: not root, device node case skipped");
    }
}

#[test]
fn f02_a_huge_raw_series_is_refused_up_front_and_a_small_one_streamed() {
    let dir = tmp("f02");
    let start = Instant::now();
    let o = rollover(&dir, &["commands", "--seconds", "1e7", "--raw", "--out", "c6"]);
    let e = fails_with(&o, 2, "commands --seconds 1e7 --raw");
    assert!(e.contains("--raw"), "{e}");
    assert!(start.elapsed() < Duration::from_secs(10));
    assert!(!dir.join("c6").exists(), "work was done before the refusal");

    // The same for the shuffled control, whose series is held in memory.
    for args in [
        &["explore", "--commands", "shuffled", "--seconds", "1e7", "--out", "x6"][..],
        &["demo", "--shuffled-seconds", "1e7", "--out", "x7"],
    ] {
        let start = Instant::now();
        fails_with(&rollover(&dir, args), 2, &args.join(" "));
        assert!(start.elapsed() < Duration::from_secs(10));
    }
    assert!(!dir.join("x6").exists() && !dir.join("x7").exists());

    let o = rollover(&dir, &["commands", "--seconds", "1", "--raw", "--out", "c1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let raw = std::fs::read(dir.join("c1/commands.f32")).unwrap();
    assert_eq!(raw.len(), 32 + 50 * MUSCLES * 4);
    assert_eq!(&raw[..8], b"RLVRCMD1");
    assert!(!dir.join("c1/.commands.f32.partial").exists());

    // The shuffled control's series (what `explore --commands shuffled` sends): the same
    // rows in another order.
    let o = rollover(&dir, &["commands", "--seconds", "1", "--raw", "--shuffled", "--out", "c2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let shuffled = std::fs::read(dir.join("c2/commands.f32")).unwrap();
    assert_eq!(shuffled[..32], raw[..32]);
    let rows = |b: &[u8]| {
        let mut r: Vec<Vec<u8>> = b[32..].chunks(MUSCLES * 4).map(<[u8]>::to_vec).collect();
        let order = r.clone();
        r.sort();
        (order, r)
    };
    let ((order, sorted), (order_s, sorted_s)) = (rows(&raw), rows(&shuffled));
    assert_eq!(sorted, sorted_s, "a permutation of the walk's rows");
    assert_ne!(order, order_s, "in another order");
    let o = rollover(&dir, &["commands", "--shuffled", "--sigma", "0.25", "--out", "c3"]);
    let e = fails_with(&o, 2, "commands --shuffled --sigma");
    assert!(e.contains("--shuffled"), "{e}");
}

#[test]
fn f03_slurm_values_are_validated_and_shell_quoted() {
    let dir = tmp("f03");
    let o =
        rollover(&dir, &["sweep", "--slurm", "--slurm-time", "1:00:00\nrm -rf x", "--out", "s5"]);
    let e = fails_with(&o, 2, "a newline in --slurm-time");
    assert!(e.contains("Slurm time"), "{e}");
    assert!(!dir.join("s5").exists());
    let o = rollover(&dir, &["sweep", "--slurm", "--out", "s$(touch pwned)"]);
    fails_with(&o, 2, "$(...) in --out");
    assert!(!dir.join("pwned").exists());

    let o = rollover(
        &dir,
        &["sweep", "--slurm", "--slurm-time", "1-12:00", "--age-months", "5", "--seeds", "1-2"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let script = dir.join("runs/sweep/sweep.slurm");
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(text.contains("#SBATCH --time=1-12:00\n"), "{text}");
    assert!(text.contains("SEEDS=(1 2)\n"), "{text}");
    assert!(text.contains("DIR=/"), "{text}");
    assert!(Command::new("bash").arg("-n").arg(&script).status().unwrap().success());
    // Task 1 runs (here: echoes) the demo of age 5, seed 2 into the quoted directory.
    let o = Command::new("bash")
        .arg(&script)
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("ROLLOVER", "echo")
        .current_dir(&dir)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        out.contains("demo --out ") && out.contains("/age5_seed2 --age-months 5 --seed 2"),
        "{out}"
    );
}

#[test]
fn f04_bytes_after_the_end_record_are_an_error_naming_the_offset() {
    let dir = tmp("f04");
    let run = explore(&dir);
    let t = std::fs::read(run.join("run.trace")).unwrap();
    let mut twice = t.clone();
    twice.extend_from_slice(&t);
    std::fs::write(dir.join("d.trace"), &twice).unwrap();
    let e = fails_with(&rollover(&dir, &["replay", "d.trace"]), 1, "replay of T T");
    assert!(e.contains(&format!("byte {}", t.len())), "{e}");

    // theta_trace.bin in analyze.
    let theta = std::fs::read(run.join("theta_trace.bin")).unwrap();
    let mut longer = theta.clone();
    longer.extend_from_slice(b"junk");
    std::fs::write(run.join("theta_trace.bin"), &longer).unwrap();
    let e = fails_with(&rollover(&dir, &["analyze", "run"]), 1, "analyze with extra bytes");
    assert!(e.contains(&format!("byte {}", theta.len())), "{e}");
}

#[test]
fn f05_an_incomplete_trace_exits_3_and_a_cut_record_is_corruption() {
    let dir = tmp("f05");
    let run = explore(&dir);
    let t = std::fs::read(run.join("run.trace")).unwrap();
    // The complete trace: 0.
    assert!(rollover(&dir, &["replay", "run/run.trace"]).status.success());
    // Without its end marker (a killed run): 3, and says so.
    std::fs::write(dir.join("k.trace"), &t[..end_marker(&t)]).unwrap();
    let e = fails_with(&rollover(&dir, &["replay", "k.trace"]), 3, "no end marker");
    assert!(e.contains("incomplete"), "{e}");
    // The header alone: 3.
    std::fs::write(dir.join("h.trace"), &t[..HEADER_BYTES]).unwrap();
    let e = fails_with(&rollover(&dir, &["replay", "h.trace"]), 3, "header only");
    assert!(e.contains("incomplete") && e.contains(" 0 ticks"), "{e}");
    // Cut inside a record (the 1125 bytes: inside the first sync marker), or inside
    // the end marker: damage, 1.
    for cut in [1125, t.len() - 10] {
        std::fs::write(dir.join("t.trace"), &t[..cut]).unwrap();
        let e = fails_with(&rollover(&dir, &["replay", "t.trace"]), 1, "cut in a record");
        assert!(e.contains("cut short"), "{e}");
    }
}

#[test]
fn f06_records_with_a_valid_crc_are_cross_checked() {
    let dir = tmp("f06");
    let run = explore(&dir);
    let t = std::fs::read(run.join("run.trace")).unwrap();
    let sync = 2 + 12 + 4;
    assert_eq!(t[HEADER_BYTES], b'S');
    let check = |name: &str, bytes: &[u8], what: &str| {
        std::fs::write(dir.join(name), bytes).unwrap();
        let e = fails_with(&rollover(&dir, &["replay", name]), 1, name);
        assert!(e.contains("inconsistent") && e.contains(what), "{name}: {e}");
    };
    // The sync marker deleted, or duplicated.
    let mut deleted = t.clone();
    deleted.drain(HEADER_BYTES..HEADER_BYTES + sync);
    check("deleted-sync.trace", &deleted, "missing");
    let mut duplicated = t.clone();
    duplicated.splice(HEADER_BYTES..HEADER_BYTES, t[HEADER_BYTES..HEADER_BYTES + sync].to_vec());
    check("duplicated-sync.trace", &duplicated, "none is due");
    // The end marker's record count off by one, resealed.
    let mut recount = t.clone();
    let end = end_marker(&t);
    let records = u32::from_le_bytes(recount[end + 10..end + 14].try_into().unwrap());
    recount[end + 10..end + 14].copy_from_slice(&(records + 1).to_le_bytes());
    reseal(&mut recount, end);
    check("end-count.trace", &recount, "record count");
    // A mode record inserted (a change to the mode the run is already in), resealed.
    let mut inserted = t.clone();
    let mut mode = vec![b'M', 9];
    mode.extend_from_slice(&1u64.to_le_bytes());
    mode.push(0); // explore
    mode.extend_from_slice(&CRC32.checksum(&mode).to_le_bytes());
    inserted.splice(HEADER_BYTES + sync..HEADER_BYTES + sync, mode);
    std::fs::write(dir.join("mode.trace"), &inserted).unwrap();
    let e = fails_with(&rollover(&dir, &["replay", "mode.trace"]), 1, "mode record");
    assert!(e.contains("inconsistent"), "{e}");
}

#[test]
fn f08_report_on_an_empty_or_non_demo_directory_fails() {
    let dir = tmp("f08");
    std::fs::create_dir_all(dir.join("e")).unwrap();
    let e = fails_with(&rollover(&dir, &["report", "e"]), 1, "report of an empty directory");
    assert!(e.contains("not a demo directory"), "{e}");
    assert!(!dir.join("e/report.html").exists());
    std::fs::write(dir.join("e/notes.txt"), b"x").unwrap();
    fails_with(&rollover(&dir, &["report", "e"]), 1, "report of a non-demo directory");
}

#[test]
fn f09_values_checked_after_parsing_exit_2_before_any_work() {
    let dir = tmp("f09");
    let cases: &[&[&str]] = &[
        &["explore", "--strength", "0", "--seconds", "2", "--out", "x1"],
        &["explore", "--strength", "nan", "--seconds", "2", "--out", "x2"],
        &["commands", "--sigma", "0", "--seconds", "1", "--out", "x3"],
        &["commands", "--drift", "nan", "--seconds", "1", "--out", "x4"],
        &["realize", "x5", "--sequence", "C,X,C"],
        &["bench", "--physics-step-ms", "0", "--seconds", "0.02"],
        &["bench", "--solver-iterations", "0", "--seconds", "0.02"],
    ];
    for args in cases {
        let start = Instant::now();
        let o = rollover(&dir, args);
        let e = fails_with(&o, 2, &args.join(" "));
        assert!(e.contains("see rollover --help"), "{e}");
        assert!(start.elapsed() < Duration::from_secs(5), "{args:?} did work first");
    }
    let made: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert!(made.is_empty(), "output was written: {made:?}");
}

#[test]
fn f10_bench_work_is_bounded_by_documented_ranges() {
    let dir = tmp("f10");
    for args in [
        ["bench", "--solver-iterations", "1000000", "--seconds", "0.02"],
        ["bench", "--physics-step-ms", "1e-6", "--seconds", "0.02"],
        ["bench", "--physics-step-ms", "3", "--seconds", "0.02"],
        ["bench", "--stabilization-iterations", "1000000", "--seconds", "1"],
        ["bench", "--seconds", "1e7", "--solver-iterations", "4"],
    ] {
        let start = Instant::now();
        let e = fails_with(&rollover(&dir, &args), 2, &args.join(" "));
        assert!(e.contains("must") || e.contains("at most"), "{e}");
        assert!(start.elapsed() < Duration::from_secs(5));
    }
    // Inside the ranges it runs.
    let o = rollover(&dir, &["bench", "--seconds", "0.1", "--solver-iterations", "50"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Starts `explore --seconds 600` and waits until it has simulated for a while.
fn long_explore(dir: &Path, out: &str) -> std::process::Child {
    let child = Command::new(EXE)
        .args(["explore", "--seconds", "600", "--seed", "3", "--out", out, "--quiet"])
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let trace = dir.join(out).join("run.trace");
    let start = Instant::now();
    // The trace is written in 64 KB chunks: the first one is about 30 s of the run.
    while std::fs::metadata(&trace).map_or(0, |m| m.len()) == 0 {
        assert!(start.elapsed() < Duration::from_secs(60), "explore did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

fn signal(child: &std::process::Child, sig: &str) {
    let pid = child.id().to_string();
    assert!(Command::new("kill").args([sig, &pid]).status().unwrap().success());
}

#[test]
fn f11_sigterm_stops_like_sigint_and_f13_primitives_record_the_interruption() {
    let dir = tmp("f11");
    let child = long_explore(&dir, "k");
    signal(&child, "-TERM");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("interrupted"), "{}", stderr(&o));
    let k = dir.join("k");
    let summary: explore::Summary =
        rollover_host_sim::output::read_json(&k.join("summary.json")).unwrap();
    assert!(!summary.complete);
    let partial: Vec<_> = std::fs::read_dir(&k)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("partial"))
        .collect();
    assert!(partial.is_empty(), "left {partial:?}");
    // The run's trace is complete (it ends after the last tick that ran).
    assert!(rollover(&dir, &["replay", "k/run.trace"]).status.success());

    // Finding 13: primitives of the interrupted run warn and say so in primitives.json.
    let o = rollover(&dir, &["primitives", "k"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("interrupted run"), "{}", stderr(&o));
    let p = std::fs::read_to_string(k.join("primitives.json")).unwrap();
    assert!(p.contains("\"complete\": false"), "{p}");
}

#[test]
fn f12_a_full_disk_leaves_no_truncated_figure_and_one_readable_line() {
    let dir = tmp("f12");
    let mnt = dir.join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=200k", "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status();
    if !mounted.is_ok_and(|s| s.success()) {
        eprintln!("f12: cannot mount a small tmpfs (not root?), skipped");
        return;
    }
    let o = rollover(
        &dir,
        &["explore", "--seconds", "2", "--seed", "7", "--out", "mnt/run", "--quiet"],
    );
    let listing: Vec<(String, Vec<u8>)> = std::fs::read_dir(mnt.join("run"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect();
    let _ = Command::new("umount").arg(&mnt).status();
    let e = fails_with(&o, 1, "explore onto a full disk");
    assert!(e.contains("No space left on device"), "{e}");
    assert!(!e.contains("Custom {") && !e.contains("Error("), "debug text: {e}");
    for (name, bytes) in &listing {
        assert!(!name.contains("partial"), "left {name}");
        if name.ends_with(".png") {
            assert!(bytes.ends_with(&[0xae, 0x42, 0x60, 0x82]), "{name} is truncated");
        }
    }
}

#[test]
fn f13_primitives_of_a_killed_run_warn_and_record_it() {
    let dir = tmp("f13");
    let run = explore(&dir);
    let o = rollover(&dir, &["primitives", "run"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    let p = std::fs::read_to_string(run.join("primitives.json")).unwrap();
    assert!(p.contains("\"complete\": true"), "{p}");
    // SIGKILL: no end marker, no summary.json.
    let t = std::fs::read(run.join("run.trace")).unwrap();
    std::fs::write(run.join("run.trace"), &t[..end_marker(&t)]).unwrap();
    std::fs::remove_file(run.join("summary.json")).unwrap();
    let o = rollover(&dir, &["primitives", "run"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("no end marker"), "{}", stderr(&o));
    let p = std::fs::read_to_string(run.join("primitives.json")).unwrap();
    assert!(p.contains("\"complete\": false"), "{p}");
}

#[test]
fn also_a_missing_required_argument_is_named() {
    let dir = tmp("missing");
    let e = fails_with(&rollover(&dir, &["commands"]), 2, "commands without --out");
    assert!(e.contains("--out"), "{e}");
    let e = fails_with(&rollover(&dir, &["replay"]), 2, "replay without FILE");
    assert!(e.contains("FILE"), "{e}");
    // A value outside a list names the list.
    let o = rollover(&dir, &["explore", "--commands", "foo", "--out", "x"]);
    let e = fails_with(&o, 2, "explore --commands foo");
    assert!(e.contains("random-walk, shuffled"), "{e}");
}

#[test]
fn also_a_bad_header_field_is_named_not_a_checksum_mismatch() {
    let dir = tmp("header");
    let run = explore(&dir);
    let mut t = std::fs::read(run.join("run.trace")).unwrap();
    t[12] = 9; // the source byte
    let crc = CRC32.checksum(&t[..HEADER_BYTES - 4]);
    t[HEADER_BYTES - 4..HEADER_BYTES].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(dir.join("s.trace"), &t).unwrap();
    let e = fails_with(&rollover(&dir, &["replay", "s.trace"]), 1, "bad source byte");
    assert!(e.contains("source") && !e.contains("checksum"), "{e}");
}

#[test]
fn also_a_corrupt_theta_trace_header_is_not_truncated() {
    let dir = tmp("theta");
    let run = explore(&dir);
    let mut b = std::fs::read(run.join("theta_trace.bin")).unwrap();
    b[6] ^= 0x40; // the header length
    std::fs::write(run.join("theta_trace.bin"), &b).unwrap();
    let e = fails_with(&rollover(&dir, &["analyze", "run"]), 1, "corrupt theta header");
    assert!(e.contains("corrupt") && !e.contains("truncated"), "{e}");
}

#[test]
fn also_replay_summarises_rejected_frames_in_one_line() {
    let dir = tmp("warn");
    // 300 ticks with every third frame NaN: 100 rejected frames.
    let config = ControllerConfig { seed: 5, ..ControllerConfig::default() };
    let header = TraceHeader { muscles: MUSCLES as u16, source: Source::Other, config };
    let mut c = Box::new(Controller::<MUSCLES>::new(config).unwrap());
    let mut enc = TraceEncoder::new();
    let mut bytes = vec![0u8; HEADER_BYTES];
    enc.header(&header, &mut bytes).unwrap();
    let mut buf = [0u8; MAX_WRITE_BYTES];
    let mut digest = rollover_core::trace::FrameDigest::new();
    for i in 0..300u32 {
        let a = i as f32 * 0.01;
        let mut g = [-9.81 * libm_cos(a), 9.81 * libm_sin(a), 0.3];
        if i % 3 == 2 {
            g[1] = f32::NAN;
        }
        let frame = SensorFrame { seq: i, time_us: i as u64 * 20_000, gravity_head: g };
        c.tick(&frame);
        digest.absorb(c.output(), c.theta());
        let r = Record::Tick(TickRecord::new(&frame, c.output(), c.theta(), c.mode()));
        let k = enc.record(&r, &mut buf).unwrap();
        bytes.extend_from_slice(&buf[..k]);
    }
    let end = Record::End { ticks: 300, records: enc.records(), output_digest: digest.value() };
    let k = enc.record(&end, &mut buf).unwrap();
    bytes.extend_from_slice(&buf[..k]);
    std::fs::write(dir.join("nan.trace"), &bytes).unwrap();
    let o = rollover(&dir, &["replay", "nan.trace"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "per-frame warnings: {}", stderr(&o).lines().count());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("100 rejected frames: 100 non_finite"), "{out}");
}

fn libm_cos(x: f32) -> f32 {
    f64::from(x).cos() as f32
}

fn libm_sin(x: f32) -> f32 {
    f64::from(x).sin() as f32
}

#[test]
fn also_a_long_sequence_is_not_echoed_in_full() {
    let dir = tmp("sequence");
    let long = vec!["A"; 10_000].join(",");
    let e = fails_with(&rollover(&dir, &["realize", "x", "--sequence", &long]), 2, "long sequence");
    assert!(e.len() < 400, "{} bytes echoed", e.len());
}

#[test]
fn f20_a_run_recorded_with_another_plant_is_refused_before_any_resimulation() {
    let dir = tmp("f20");
    let run = explore(&dir);
    let path = run.join("summary.json");
    let mut summary: explore::Summary = rollover_host_sim::output::read_json(&path).unwrap();
    assert_eq!(summary.solver_iterations, Some(8), "explore writes its plant's iterations");
    // As a run recorded before the summary held them (3 iterations).
    summary.solver_iterations = None;
    rollover_host_sim::output::write_json(&path, &summary).unwrap();
    for cmd in ["successes", "realize", "authority"] {
        let start = Instant::now();
        let o = rollover(&dir, &[cmd, "run"]);
        let e = fails_with(&o, 1, cmd);
        assert!(e.contains("3 solver iterations") && e.contains("run explore again"), "{e}");
        assert!(start.elapsed() < Duration::from_secs(10), "{cmd} worked before refusing");
    }
}
