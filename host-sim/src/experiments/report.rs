//! `rollover report DIR`: one self-contained HTML page of a demo directory (see
//! [`crate::experiments::demo`]): every figure the scenario regenerates, embedded as base64
//! `data:` URIs, Table 1 as an HTML table, the run next to the paper, the configuration, crate
//! version and git commit to reproduce it, and an offline animation of the body (inline
//! JavaScript on a `<canvas>`) during one extracted rolling movement and during a realised
//! primitive.
//!
//! Layout of a demo directory DIR (every file optional; what is missing is reported as "not
//! available", never an error; a file that does not verify or does not match its type in
//! [`crate::results`] counts as missing, with a warning naming the file and the field):
//! - `DIR/demo.json`: the demo's configuration, stages and their wall times;
//! - `DIR/commands/`: `rollover commands` (summary.json, commands.png, command_distribution.png);
//! - `DIR/explore/`: the random-walk run and everything derived from it (`explore`, `analyze`,
//!   `primitives`, `realize`: summary.json, theta_trace.bin, analysis.json, primitives.json,
//!   realize.json, realize_poses.json and their figures);
//! - `DIR/shuffled/`: the shuffled control (`explore --commands shuffled`, `analyze`).
//!
//! Writes DIR/report.html and DIR/rollover.html (the animation alone). In the page, a small
//! script marks `document.body.dataset.figuresLoaded` (images with a natural width > 0),
//! `figuresTotal` (all `<img>`) and `animationClips` once the page has loaded: the headless
//! browser test (`host-sim/tests/report.rs`) reads them back with `chromium --dump-dom`.

use crate::body::segments::{LinkPose, Shape};
use crate::body::{Body, BodyParams};
use crate::output;
use crate::results::analysis::{Analysis, StateOut};
use crate::results::demo::{
    AuthorityFacts, ChainFacts, DemoRecord, LevelFacts, PrimitiveFacts, RunFacts, TrialCounts,
};
use crate::results::{authority, commands, explore, primitives, realize};
use crate::trace_file::read_trace;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `rollover report`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A demo directory (written by `rollover demo`).
    pub dir: PathBuf,
}

/// Sub-directory of the commands run.
pub const COMMANDS_DIR: &str = "commands";
/// Sub-directory of the random-walk run (and its analysis, primitives, realisation).
pub const EXPLORE_DIR: &str = "explore";
/// Sub-directory of the shuffled control.
pub const SHUFFLED_DIR: &str = "shuffled";
/// The demo's record.
pub const DEMO_FILE: &str = "demo.json";
/// The report.
pub const REPORT_FILE: &str = "report.html";
/// The animation page.
pub const ANIMATION_FILE: &str = "rollover.html";

/// The paper's Table 1 (successful transitional movements).
pub const PAPER_TABLE1: [(&str, u32); 8] = [
    ("AtoB", 8),
    ("BtoC", 17),
    ("CtoD", 5),
    ("DtoA", 1),
    ("BtoA", 10),
    ("CtoB", 17),
    ("DtoC", 6),
    ("AtoD", 1),
];

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    if !args.dir.is_dir() {
        bail!("{} is not a demo directory", args.dir.display());
    }
    let results = [
        args.dir.join(DEMO_FILE),
        args.dir.join(COMMANDS_DIR).join("summary.json"),
        args.dir.join(EXPLORE_DIR).join("summary.json"),
        args.dir.join(SHUFFLED_DIR).join("summary.json"),
    ];
    if !results.iter().any(|p| p.is_file()) {
        bail!(
            "{} is not a demo directory: it has none of demo.json, commands/, explore/ or shuffled/summary.json",
            args.dir.display()
        );
    }
    let path = write_report(&args.dir)?;
    println!("wrote {} and {}", path.display(), args.dir.join(ANIMATION_FILE).display());
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Facts of a run, read from its result files.

impl RunFacts {
    /// Number of batch stable states of the random walk.
    pub fn stable_state_count(&self) -> Option<usize> {
        self.stable_states.as_ref().map(Vec::len)
    }
    /// Mean success at contribution `c` (over transitions), if realised.
    pub fn success_at(&self, c: f64) -> Option<f64> {
        self.realize_levels
            .as_ref()?
            .iter()
            .find(|l| (l.contribution - c).abs() < 1e-3)
            .and_then(|l| l.mean_success)
    }
}

/// Reads a result file written by [`output::write_json`] into `T`; `None` when it is missing
/// or does not verify or match `T` (a warning names the file in those cases).
pub fn read_optional<T: DeserializeOwned>(path: &Path) -> Option<T> {
    if !path.exists() {
        return None;
    }
    match output::read_json(path) {
        Ok(v) => Some(v),
        Err(e) => {
            log::warn!("{e:#}");
            None
        }
    }
}

/// (label, peak deg) of every state.
fn states_of(states: &[StateOut]) -> Vec<(String, f64)> {
    states.iter().map(|s| (s.label.clone(), s.peak_deg)).collect()
}

fn peaks_of(s: &explore::Summary) -> Vec<f64> {
    s.peaks.iter().map(|p| p.center_deg).collect()
}

/// Reads every result file of the demo directory `dir`.
pub fn facts(dir: &Path) -> RunFacts {
    let mut r = RunFacts::default();
    if let Some(c) =
        read_optional::<commands::Summary>(&dir.join(COMMANDS_DIR).join("summary.json"))
    {
        r.mean_command = Some(c.mean_command);
        r.zero_fraction = Some(c.zero_fraction);
    }
    let ex = dir.join(EXPLORE_DIR);
    if let Some(s) = read_optional::<explore::Summary>(&ex.join("summary.json")) {
        r.explore_seconds = Some(s.seconds);
        r.real_time_factor = Some(s.real_time_factor);
        r.peaks_deg = Some(peaks_of(&s));
        r.region_transitions = Some(s.region_transitions);
    }
    if let Some(a) = read_optional::<Analysis>(&ex.join("analysis.json")) {
        r.stable_states = Some(states_of(&a.stable_states));
        r.streaming_states = Some(states_of(&a.streaming_states));
        r.label_agreement = a.label_agreement;
        for (name, c) in &a.transitions {
            r.transitions.insert(
                name.clone(),
                TrialCounts {
                    online_success: c.online.success.into(),
                    online_failure: c.online.failure.into(),
                    offline_success: c.offline.success.into(),
                    offline_failure: c.offline.failure.into(),
                },
            );
        }
    }
    let sh = dir.join(SHUFFLED_DIR);
    if let Some(s) = read_optional::<explore::Summary>(&sh.join("summary.json")) {
        r.shuffled_peaks_deg = Some(peaks_of(&s));
    }
    if let Some(a) = read_optional::<Analysis>(&sh.join("analysis.json")) {
        r.shuffled_stable_states = Some(states_of(&a.stable_states));
    }
    if let Some(p) = read_optional::<primitives::Summary>(&ex.join("primitives.json")) {
        r.primitives = Some(p.primitives as u64);
        let mut fractions = Vec::new();
        for t in &p.transitions {
            let kept: Vec<(f64, u64)> =
                t.muscles_kept.iter().map(|k| (k.contribution, k.muscles.into())).collect();
            let total = t.muscles_total.max(1) as f64;
            if let Some(&(_, m)) = kept.iter().find(|(c, _)| (c - 0.9).abs() < 1e-3) {
                fractions.push(m as f64 / total);
            }
            r.primitive_transitions.push(PrimitiveFacts {
                transition: t.transition.clone(),
                status: t.status.clone(),
                successes: t.successes.into(),
                failures: t.failures.into(),
                kept,
            });
        }
        if !fractions.is_empty() {
            r.kept_fraction_90 = Some(fractions.iter().sum::<f64>() / fractions.len() as f64);
        }
    }
    if let Some(z) = read_optional::<realize::Summary>(&ex.join("realize.json")) {
        let mut levels: Vec<(LevelFacts, Vec<f64>)> = Vec::new();
        let (mut cs, mut cr) = (0, 0);
        for t in &z.transitions {
            for l in &t.levels {
                let c = l.contribution;
                let (starts, reached) = (u64::from(l.counts.starts), u64::from(l.counts.reached));
                r.realize_rows.push((t.transition.clone(), c, reached, starts));
                let i = match levels.iter().position(|(x, _)| (x.contribution - c).abs() < 1e-4) {
                    Some(i) => i,
                    None => {
                        levels.push((LevelFacts { contribution: c, ..Default::default() }, vec![]));
                        levels.len() - 1
                    }
                };
                levels[i].0.starts += starts;
                levels[i].0.reached += reached;
                if starts > 0 {
                    levels[i].1.push(reached as f64 / starts as f64);
                }
            }
            cs += u64::from(t.control.starts);
            cr += u64::from(t.control.reached);
        }
        r.realize_levels = Some(
            levels
                .into_iter()
                .map(|(mut l, rates)| {
                    if !rates.is_empty() {
                        l.mean_success = Some(rates.iter().sum::<f64>() / rates.len() as f64);
                    }
                    l
                })
                .collect(),
        );
        r.realize_control = Some((cr, cs));
        for c in &z.chains {
            r.chains.push(ChainFacts {
                sequence: c.sequence.clone(),
                contribution: c.contribution,
                runs: c.runs.into(),
                complete: c.complete.into(),
                steps: c
                    .steps
                    .iter()
                    .map(|s| {
                        (s.transition.clone(), s.counts.reached.into(), s.counts.starts.into())
                    })
                    .collect(),
            });
        }
        r.unavailable_chains = z.unavailable_chains;
    }
    if let Some(a) = read_optional::<authority::Summary>(&ex.join("authority.json")) {
        let mut f = AuthorityFacts::default();
        let mut search = (0u64, 0u64, false);
        let n = |v: Option<u32>| v.map_or(-1, i64::from);
        for t in &a.transitions {
            let starts = t.held_out_ticks.len() as u64;
            f.starts += starts;
            f.control += u64::from(t.control_reached);
            f.stored_best += u64::from(t.stored_best.unwrap_or(0));
            if let Some(s) = &t.search {
                search.0 += u64::from(s.held_out_reached);
                search.1 += u64::from(s.held_out_starts);
                search.2 = true;
            }
            f.rows.push((
                t.transition.clone(),
                starts,
                u64::from(t.control_reached),
                n(t.stored_best),
                n(t.stored_median),
                n(t.stored_worst),
                n(t.search.as_ref().map(|s| s.held_out_reached)),
            ));
        }
        f.search = search.2.then_some((search.0, search.1));
        r.authority = Some(f);
    }
    r
}

// ---------------------------------------------------------------------------------------------
// Provenance.

/// The git commit of the source tree this binary was built from, `"<hash>"` or
/// `"<hash>+dirty"` (build-time `ROLLOVER_GIT_COMMIT` if it was set, else `git rev-parse` in
/// the crate's source directory at run time); `None` without git or outside a checkout.
pub fn git_commit() -> Option<String> {
    if let Some(c) = option_env!("ROLLOVER_GIT_COMMIT") {
        return Some(c.to_string());
    }
    let src = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new("git")
        .args(["-C", src, "rev-parse", "--short=12", "HEAD"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let hash = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if hash.is_empty() {
        return None;
    }
    let dirty = std::process::Command::new("git")
        .args(["-C", src, "status", "--porcelain", "--untracked-files=no"])
        .stderr(std::process::Stdio::null())
        .output()
        .map(|o| o.status.success() && !o.stdout.is_empty())
        .unwrap_or(false);
    Some(if dirty { format!("{hash}+dirty") } else { hash })
}

/// Crate version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

// ---------------------------------------------------------------------------------------------
// HTML helpers.

/// Standard base64 (RFC 4648, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], c.get(1).copied().unwrap_or(0), c.get(2).copied().unwrap_or(0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                s.push(T[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn opt<T>(v: Option<T>, f: impl FnOnce(T) -> String) -> String {
    v.map(f).unwrap_or_else(|| "not available".into())
}

fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

fn states_text(s: &[(String, f64)]) -> String {
    let list: Vec<String> = s.iter().map(|(l, d)| format!("{l} {d:.0}°")).collect();
    format!("{} ({})", s.len(), list.join(", "))
}

/// A figure of the report.
struct Figure {
    /// Label, e.g. "Fig. 5".
    label: String,
    /// Path relative to the demo directory.
    path: String,
    caption: String,
}

fn figures(dir: &Path) -> Vec<Figure> {
    let fig = |label: &str, path: String, caption: &str| Figure {
        label: label.into(),
        path,
        caption: caption.into(),
    };
    let mut v = vec![
        fig(
            "Fig. 3",
            format!("{COMMANDS_DIR}/commands.png"),
            "Motor commands of four muscles generated by the random walk with a drift \
             (Δt = 20 ms, B = 0.02, σ = 0.1), first 20 s.",
        ),
        fig(
            "Fig. 4",
            format!("{COMMANDS_DIR}/command_distribution.png"),
            "Distribution of every muscle's command: the stationary distribution of the random \
             walk with a drift (paper: mean 0.18).",
        ),
        fig(
            "Fig. 5",
            format!("{EXPLORE_DIR}/theta_density.png"),
            "Density of the floor direction seen from the face (0 = face down) while the body \
             is driven by the random walk; mixture of Gaussians (EM + MDL) and the stable \
             regions in yellow.",
        ),
        fig(
            "Fig. 6",
            format!("{EXPLORE_DIR}/postures.png"),
            "Postures of the body in the most visited head directions (stable states), from \
             above and from the feet.",
        ),
        fig(
            "Fig. 8",
            format!("{SHUFFLED_DIR}/theta_density.png"),
            "The same density when the body is driven by the time-shuffled commands (same \
             distribution, no time correlation): the paper finds one stable region.",
        ),
        fig(
            "Fig. 11",
            format!("{EXPLORE_DIR}/discriminant.png"),
            "Trials in the discriminant space of each transition's Fisher weight map: \
             successes and failures.",
        ),
    ];
    let ex = dir.join(EXPLORE_DIR);
    let mut fishers: Vec<String> = std::fs::read_dir(&ex)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("fisher_") && n.ends_with(".png"))
        .collect();
    fishers.sort();
    if fishers.is_empty() {
        v.push(fig(
            "Fig. 12-13",
            format!("{EXPLORE_DIR}/fisher_CtoB.png"),
            "Fisher weight maps: each muscle's weight for discriminating successful from failed \
             trials.",
        ));
    }
    for n in fishers {
        let t = n.trim_start_matches("fisher_").trim_end_matches(".png").to_string();
        v.push(fig(
            "Fig. 12-13",
            format!("{EXPLORE_DIR}/{n}"),
            &format!(
                "Fisher weight map of {t}: the muscles with high weights matter for the \
                 movement, the others can be dropped."
            ),
        ));
    }
    v.push(fig(
        "Fig. 14",
        format!("{EXPLORE_DIR}/remaining_muscles.png"),
        "Muscles kept against the accumulated contribution of eq. 13 (paper: 90 % keeps about \
         65 % of the muscles).",
    ));
    v.push(fig(
        "Sec. 3.4.2",
        format!("{EXPLORE_DIR}/realize_success.png"),
        "Primitives played in the body from many start postures: how often the target state is \
         reached, against the contribution, with the control (every muscle at the stationary \
         mean).",
    ));
    // The chains' figure names come from realize.json; fall back to the files present.
    let named: Vec<(String, String)> = read_optional::<realize::Summary>(&ex.join("realize.json"))
        .into_iter()
        .flat_map(|z| z.chains)
        .map(|c| (c.sequence, c.figure))
        .collect();
    let chains: Vec<(String, String)> = if !named.is_empty() {
        named
    } else {
        let mut files: Vec<String> = std::fs::read_dir(&ex)
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.starts_with("chain_") && n.ends_with(".png"))
            .collect();
        files.sort();
        files
            .into_iter()
            .map(|n| (n.trim_start_matches("chain_").trim_end_matches(".png").to_string(), n))
            .collect()
    };
    if chains.is_empty() {
        v.push(fig(
            "Fig. 15",
            format!("{EXPLORE_DIR}/chain_C,B,C.png"),
            "Head direction while two primitives are chained (C to B, B to C).",
        ));
        v.push(fig(
            "Fig. 16",
            format!("{EXPLORE_DIR}/chain_longest.png"),
            "Head direction while the longest chain of distinct primitives is played.",
        ));
    }
    for (i, (seq, file)) in chains.into_iter().enumerate() {
        let label = if i == 0 { "Fig. 15" } else { "Fig. 16" };
        let file = if file.is_empty() { format!("chain_{seq}.png") } else { file };
        v.push(fig(
            label,
            format!("{EXPLORE_DIR}/{file}"),
            &format!(
                "Head direction over time while the primitives of the chain {seq} are played \
                 one after the other (stable regions shaded)."
            ),
        ));
    }
    v
}

fn figure_html(dir: &Path, f: &Figure) -> String {
    let path = dir.join(&f.path);
    match std::fs::read(&path) {
        Ok(bytes) if bytes.starts_with(b"\x89PNG") => format!(
            "<figure><img alt=\"{alt}\" src=\"data:image/png;base64,{b64}\">\
             <figcaption><b>{label}</b> {cap} <span class=\"file\">{file}</span></figcaption></figure>\n",
            alt = esc(&format!("{} ({})", f.label, f.path)),
            b64 = base64(&bytes),
            label = esc(&f.label),
            cap = esc(&f.caption),
            file = esc(&f.path),
        ),
        _ => format!(
            "<figure class=\"missing\"><div class=\"na\">not available: {file} was not \
             produced by this run</div><figcaption><b>{label}</b> {cap}</figcaption></figure>\n",
            file = esc(&f.path),
            label = esc(&f.label),
            cap = esc(&f.caption),
        ),
    }
}

// ---------------------------------------------------------------------------------------------
// The animation.

/// A stable region, degrees (lower > upper wraps through 0).
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// Label.
    pub label: String,
    /// Lower edge, deg.
    pub lower_deg: f64,
    /// Upper edge, deg.
    pub upper_deg: f64,
}

impl Region {
    fn contains(&self, deg: f64) -> bool {
        let d = deg.rem_euclid(360.0);
        if self.lower_deg <= self.upper_deg {
            (self.lower_deg..=self.upper_deg).contains(&d)
        } else {
            d >= self.lower_deg || d <= self.upper_deg
        }
    }
}

/// A successful transitional movement found in a theta series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Movement {
    /// Index (0-based, into the series) of the last sample in the start state.
    pub depart: usize,
    /// Index of the first sample in the target state.
    pub arrive: usize,
    /// Start region.
    pub from: usize,
    /// Target region.
    pub to: usize,
}

/// Every successful movement of `thetas` (rad): leaving a stable region and entering another
/// before coming back (the paper's Fig. 10 rule on the regions of `regions`).
pub fn successful_movements(thetas: &[f32], regions: &[Region]) -> Vec<Movement> {
    let mut out = Vec::new();
    let mut last: Option<(usize, usize)> = None; // (region, index of the last sample in it)
    for (i, th) in thetas.iter().enumerate() {
        if !th.is_finite() {
            continue;
        }
        let deg = f64::from(*th).to_degrees();
        if let Some(r) = regions.iter().position(|r| r.contains(deg)) {
            if let Some((from, depart)) = last
                && from != r
            {
                out.push(Movement { depart, arrive: i, from, to: r });
            }
            last = Some((r, i));
        }
    }
    out
}

/// Picks the movement to show: the first lasting 1-20 s at `ticks_per_s`, else the shortest.
pub fn pick_movement(moves: &[Movement], ticks_per_s: f64) -> Option<Movement> {
    let len = |m: &Movement| (m.arrive - m.depart) as f64 / ticks_per_s;
    moves
        .iter()
        .find(|m| (1.0..=20.0).contains(&len(m)))
        .or_else(|| moves.iter().min_by(|a, b| len(a).total_cmp(&len(b))))
        .copied()
}

/// One animation clip: frames of placed shapes.
#[derive(Serialize, Debug, Clone)]
pub struct Clip {
    /// Title shown above the canvas.
    pub title: String,
    /// Seconds between frames.
    pub dt_s: f64,
    /// Per frame, per shape: `[kind, ax, ay, az, bx, by, bz, radius, colour]`, kind 0 ball
    /// (a = centre), 1 capsule; colour 0 trunk, 1 head, 2 left limbs, 3 right limbs; metres,
    /// world frame (y up, floor at y = 0).
    pub frames: Vec<Vec<[f32; 9]>>,
    /// Head direction per frame, degrees.
    pub theta_deg: Vec<f32>,
}

fn round4(x: f32) -> f32 {
    (x * 1e4).round() / 1e4
}

/// The shapes of `body` at `poses`, for a clip frame.
pub fn frame_shapes(body: &Body, poses: &[LinkPose]) -> Vec<[f32; 9]> {
    body.placed_shapes(poses)
        .into_iter()
        .map(|p| {
            let colour = if p.segment == "head" {
                1.0
            } else if p.segment.starts_with("left") {
                2.0
            } else if p.segment.starts_with("right") {
                3.0
            } else {
                0.0
            };
            let (kind, a, b, r) = match p.shape {
                Shape::Ball { center, radius } => (0.0, center, center, radius),
                Shape::Capsule { a, b, radius } => (1.0, a, b, radius),
            };
            [kind, a.x, a.y, a.z, b.x, b.y, b.z, r, colour].map(round4)
        })
        .collect()
}

/// Seconds of context shown before the departure and after the arrival.
const CLIP_PAD_S: f64 = 1.0;
/// Longest clip, s.
const CLIP_MAX_S: f64 = 40.0;

fn body_of(dir: &Path) -> Option<Body> {
    // Without the run's summary, the body of the demo's defaults.
    let s = read_optional::<explore::Summary>(&dir.join(EXPLORE_DIR).join("summary.json"));
    let age = s.as_ref().map_or(5.0, |s| s.age_months);
    let strength = s.as_ref().map_or(1.0, |s| s.strength);
    Body::new(BodyParams { strength, ..BodyParams::at_age(age) }).ok()
}

/// The extracted rolling movement of the random-walk run: keyframes of theta_trace.bin from
/// a departure to the entry into another stable state (analysis.json's batch regions).
pub fn exploration_clip(dir: &Path, body: &Body) -> Result<Clip> {
    let ex = dir.join(EXPLORE_DIR);
    let analysis = read_optional::<Analysis>(&ex.join("analysis.json"))
        .context("analysis.json is missing (rollover analyze has not run)")?;
    let mut regions: Vec<Region> = analysis
        .stable_states
        .into_iter()
        .map(|s| Region { label: s.label, lower_deg: s.lower_deg, upper_deg: s.upper_deg })
        .collect();
    let mut source = "stable states";
    if regions.len() < 2 {
        // Fewer than two MDL states: use the explore run's histogram peak regions instead.
        let peaks: Vec<Region> = read_optional::<explore::Summary>(&ex.join("summary.json"))
            .into_iter()
            .flat_map(|s| s.peaks)
            .map(|p| Region {
                label: format!("peak {:.0}°", p.center_deg),
                lower_deg: p.lo_deg,
                upper_deg: p.hi_deg,
            })
            .collect();
        if peaks.len() < 2 {
            bail!("the run has {} stable state(s): no movement between two", regions.len());
        }
        regions = peaks;
        source = "histogram peak regions (MDL found fewer than two stable states)";
    }
    let path = ex.join("theta_trace.bin");
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let trace = read_trace(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let thetas: Vec<f32> = trace.ticks.iter().map(|&(_, t)| t).collect();
    let tick_s = f64::from(trace.header.tick_s).max(1e-6);
    let moves = successful_movements(&thetas, &regions);
    let m = pick_movement(&moves, 1.0 / tick_s)
        .context("no successful movement between two stable states in the trace")?;
    let pad = (CLIP_PAD_S / tick_s) as usize;
    let lo = m.depart.saturating_sub(pad) as u32 + 1; // tick indices are 1-based
    let hi = ((m.arrive + pad) as u32 + 1).min(lo + (CLIP_MAX_S / tick_s) as u32);
    let mut frames = Vec::new();
    let mut theta_deg = Vec::new();
    for k in trace.keyframes.iter().filter(|k| (lo..=hi).contains(&k.tick)) {
        if k.poses.len() != body.links.len() {
            bail!("keyframes have {} links, the body {}", k.poses.len(), body.links.len());
        }
        frames.push(frame_shapes(body, &k.poses));
        let th = thetas.get(k.tick as usize - 1).copied().unwrap_or(f32::NAN);
        theta_deg.push(round4(th.to_degrees()));
    }
    if frames.len() < 2 {
        bail!("fewer than two posture keyframes during the movement");
    }
    let dt = f64::from(trace.header.keyframe_interval) * tick_s;
    Ok(Clip {
        title: format!(
            "Extracted movement {} to {} of the exploration: t = {:.1} s to {:.1} s (departure \
             at {:.1} s, arrival at {:.1} s; {} successful movements between the {source} of \
             the run)",
            regions[m.from].label,
            regions[m.to].label,
            f64::from(lo) * tick_s,
            f64::from(hi) * tick_s,
            (m.depart + 1) as f64 * tick_s,
            (m.arrive + 1) as f64 * tick_s,
            moves.len()
        ),
        dt_s: dt,
        frames,
        theta_deg,
    })
}

/// The realised primitives of realize_poses.json, as clips.
pub fn realized_clips(dir: &Path, body: &Body) -> Result<Vec<Clip>> {
    let path = dir.join(EXPLORE_DIR).join("realize_poses.json");
    if !path.exists() {
        bail!("realize_poses.json is missing (rollover realize did not record poses)");
    }
    // Verified when it carries a checksum (output::write_json); plain JSON is accepted too.
    let poses_file: realize::Poses = output::read_json_or_plain(&path)?;
    let dt = f64::from(poses_file.dt_s);
    let mut out = Vec::new();
    for c in poses_file.clips {
        let mut frames = Vec::new();
        for fr in &c.frames {
            let poses: Vec<LinkPose> = fr
                .iter()
                .map(|&[x, y, z, qx, qy, qz, qw]| LinkPose {
                    translation: [x, y, z],
                    rotation: [qx, qy, qz, qw],
                })
                .collect();
            if poses.len() != body.links.len() {
                bail!(
                    "{}: a frame has {} links, the body {}",
                    path.display(),
                    poses.len(),
                    body.links.len()
                );
            }
            frames.push(frame_shapes(body, &poses));
        }
        if frames.len() >= 2 {
            out.push(Clip {
                title: format!("Realised primitive: {}", c.title),
                dt_s: dt,
                frames,
                theta_deg: c.theta_deg,
            });
        }
    }
    Ok(out)
}

const ANIMATION_JS: &str = r#"
(function () {
  var el = document.getElementById('rollover-clips');
  if (!el) return;
  var clips = JSON.parse(el.textContent);
  document.body.dataset.animationClips = String(clips.length);
  var fills = ['#aaaaaa', '#f0c8a0', '#5a82dc', '#dc645a'];
  var edges = ['#666666', '#a07850', '#2a4a9c', '#9c3428'];
  clips.forEach(function (clip, ci) {
    var canvas = document.getElementById('clip-' + ci);
    var label = document.getElementById('clip-label-' + ci);
    var button = document.getElementById('clip-play-' + ci);
    if (!canvas || !canvas.getContext) return;
    var ctx = canvas.getContext('2d');
    var W = canvas.width, H = canvas.height;
    var cx = 0, cz = 0, n = 0;
    clip.frames.forEach(function (f) { f.forEach(function (s) { cx += s[1]; cz += s[3]; n++; }); });
    cx /= Math.max(n, 1); cz /= Math.max(n, 1);
    var el_ = 0.6, D = 1.6, focal = 1.1 * Math.min(W, H);
    var playing = true, t = 0, last = null, yaw = 0.6;
    button.onclick = function () { playing = !playing; button.textContent = playing ? 'pause' : 'play'; };
    function proj(x, y, z) {
      x -= cx; z -= cz; y -= 0.1;
      var c = Math.cos(yaw), s = Math.sin(yaw);
      var xr = x * c - z * s, zr = x * s + z * c;
      var depth = -y * Math.sin(el_) + zr * Math.cos(el_);
      var up = y * Math.cos(el_) + zr * Math.sin(el_);
      var k = focal / (D + depth);
      return [W / 2 + xr * k, H / 2 - up * k, depth, k];
    }
    function lerp(a, b, u) { return a + (b - a) * u; }
    function draw() {
      var nf = clip.frames.length, fi = t / clip.dt_s;
      var i0 = Math.min(Math.floor(fi), nf - 1), i1 = Math.min(i0 + 1, nf - 1), u = Math.min(fi - i0, 1);
      var A = clip.frames[i0], B = clip.frames[i1];
      ctx.fillStyle = '#fbfbf6'; ctx.fillRect(0, 0, W, H);
      ctx.strokeStyle = '#d8d8cc'; ctx.lineWidth = 1;
      for (var g = -8; g <= 8; g++) {
        var p = proj(cx + g * 0.1, 0, cz - 0.8), q = proj(cx + g * 0.1, 0, cz + 0.8);
        ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
        p = proj(cx - 0.8, 0, cz + g * 0.1); q = proj(cx + 0.8, 0, cz + g * 0.1);
        ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
      }
      var items = [];
      for (var k = 0; k < A.length; k++) {
        var a = A[k], b = (B[k] || a), s = [];
        for (var j = 0; j < 9; j++) s.push(j === 0 || j === 8 ? a[j] : lerp(a[j], b[j], u));
        var pa = proj(s[1], s[2], s[3]), pb = proj(s[4], s[5], s[6]);
        items.push({ pa: pa, pb: pb, r: s[7], kind: s[0], col: s[8], depth: (pa[2] + pb[2]) / 2 });
      }
      items.sort(function (x, y) { return y.depth - x.depth; });
      items.forEach(function (it) {
        var k = (it.pa[3] + it.pb[3]) / 2, r = Math.max(it.r * k, 1);
        ctx.lineCap = 'round';
        if (it.kind === 0) {
          ctx.beginPath(); ctx.arc(it.pa[0], it.pa[1], r, 0, 2 * Math.PI);
          ctx.fillStyle = fills[it.col]; ctx.fill(); ctx.strokeStyle = edges[it.col]; ctx.lineWidth = 1.5; ctx.stroke();
        } else {
          ctx.strokeStyle = edges[it.col]; ctx.lineWidth = 2 * r + 3;
          ctx.beginPath(); ctx.moveTo(it.pa[0], it.pa[1]); ctx.lineTo(it.pb[0], it.pb[1]); ctx.stroke();
          ctx.strokeStyle = fills[it.col]; ctx.lineWidth = 2 * r;
          ctx.beginPath(); ctx.moveTo(it.pa[0], it.pa[1]); ctx.lineTo(it.pb[0], it.pb[1]); ctx.stroke();
        }
      });
      var th = clip.theta_deg[i0];
      label.textContent = 't = ' + t.toFixed(1) + ' s of ' + ((nf - 1) * clip.dt_s).toFixed(1) +
        ' s, frame ' + (i0 + 1) + '/' + nf + (th === undefined || th === null ? '' : ', theta = ' + Number(th).toFixed(0) + ' deg');
    }
    function step(now) {
      if (last === null) last = now;
      var dt = Math.min((now - last) / 1000, 0.1); last = now;
      if (playing) {
        t += dt; yaw += 0.15 * dt;
        if (t > (clip.frames.length - 1) * clip.dt_s + 1.0) t = 0;
      }
      draw();
      window.requestAnimationFrame(step);
    }
    draw();
    window.requestAnimationFrame(step);
  });
})();
"#;

const LOADED_JS: &str = r#"
window.addEventListener('load', function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++;
  document.body.dataset.figuresTotal = String(imgs.length);
  document.body.dataset.figuresLoaded = String(ok);
  document.body.dataset.figuresOk = ok === imgs.length ? 'yes' : 'no';
});
"#;

const CSS: &str = r#"
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1000px;
       color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; } td, th { border: 1px solid #bbb; padding: 0.25em 0.6em; }
th { background: #f0f0e8; text-align: left; } td.n { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.92em; color: #333; } .file { color: #888; font-family: monospace; font-size: 0.9em; }
.na { background: #fff3f0; border: 1px dashed #d99; padding: 1em; color: #933; }
code, pre { background: #f4f4f0; font-size: 0.9em; } pre { padding: 0.6em; overflow-x: auto; }
.clip { margin: 1.5em 0; } canvas { border: 1px solid #ccc; background: #fbfbf6; }
.muted { color: #777; }
"#;

fn clips_html(clips: &[Clip], notes: &[String]) -> String {
    let mut h = String::new();
    for n in notes {
        let _ = writeln!(h, "<p class=\"na\">not available: {}</p>", esc(n));
    }
    for (i, c) in clips.iter().enumerate() {
        let _ = writeln!(
            h,
            "<div class=\"clip\"><p><b>{}</b></p><canvas id=\"clip-{i}\" width=\"720\" \
             height=\"420\"></canvas><br><button id=\"clip-play-{i}\">pause</button> \
             <span id=\"clip-label-{i}\" class=\"muted\"></span></div>",
            esc(&c.title)
        );
    }
    let json = serde_json::to_string(clips).unwrap_or_else(|_| "[]".into()).replace("</", "<\\/");
    let _ = writeln!(h, "<script type=\"application/json\" id=\"rollover-clips\">{json}</script>");
    let _ = writeln!(h, "<script>{ANIMATION_JS}</script>");
    h
}

fn animation(dir: &Path) -> (Vec<Clip>, Vec<String>) {
    let mut clips = Vec::new();
    let mut notes = Vec::new();
    let Some(body) = body_of(dir) else {
        return (clips, vec!["the body could not be built".into()]);
    };
    match exploration_clip(dir, &body) {
        Ok(c) => clips.push(c),
        Err(e) => notes.push(format!("extracted movement: {e:#}")),
    }
    match realized_clips(dir, &body) {
        Ok(c) if c.is_empty() => {
            notes.push("realised primitive: realize_poses.json has no clip".into())
        }
        Ok(c) => clips.extend(c),
        Err(e) => notes.push(format!("realised primitive: {e:#}")),
    }
    (clips, notes)
}

// ---------------------------------------------------------------------------------------------
// The page.

/// Why a stage gave no result, from demo.json: `"not available (<stage> failed: <why>)"`.
fn stage_note(dir: &Path, stage: &str) -> String {
    let why = read_optional::<DemoRecord>(&dir.join(DEMO_FILE)).and_then(|d| {
        d.stages.into_iter().find_map(|s| {
            (s.name.starts_with(stage) && s.status != "ok")
                .then(|| format!("{stage} {}: {}", s.status, s.result))
        })
    });
    match why {
        Some(w) => format!("not available ({w})"),
        None => "not available".into(),
    }
}

fn paper_table(dir: &Path, r: &RunFacts) -> String {
    let na_realize = stage_note(dir, "realize");
    let na_primitives = stage_note(dir, "primitives");
    let mut rows: Vec<(String, String, String)> = Vec::new();
    rows.push((
        "stationary mean command (Fig. 4)".into(),
        "0.18".into(),
        opt(r.mean_command, |m| format!("{m:.4} ({} of commands at 0)", opt(r.zero_fraction, pct))),
    ));
    rows.push((
        "stable states, random walk (Fig. 5)".into(),
        "4 (A, B, C, D)".into(),
        format!(
            "{}; histogram peaks: {}; streaming: {}",
            opt(r.stable_states.as_deref(), states_text),
            opt(r.peaks_deg.as_ref(), |p| p.len().to_string()),
            opt(r.streaming_states.as_ref(), |s| s.len().to_string()),
        ),
    ));
    rows.push((
        "stable states, shuffled commands (Fig. 8)".into(),
        "1".into(),
        format!(
            "{}; histogram peaks: {}",
            opt(r.shuffled_stable_states.as_deref(), states_text),
            opt(r.shuffled_peaks_deg.as_ref(), |p| p.len().to_string())
        ),
    ));
    let ours: Vec<String> =
        r.transitions.iter().map(|(k, c)| format!("{k} {}", c.offline_success)).collect();
    rows.push((
        "successful transitions (Table 1)".into(),
        PAPER_TABLE1.iter().map(|(k, n)| format!("{k} {n}")).collect::<Vec<_>>().join(", "),
        if r.stable_states.is_none() {
            stage_note(dir, "analyze (random walk)")
        } else if r.transitions.is_empty() {
            "none (fewer than two stable states)".into()
        } else {
            ours.join(", ")
        },
    ));
    rows.push((
        "primitives".into(),
        "8 transitions, primitives realised for CtoB, BtoC and six chained".into(),
        r.primitives
            .map(|p| format!("{p} in the library of {} transitions", r.primitive_transitions.len()))
            .unwrap_or_else(|| na_primitives.clone()),
    ));
    rows.push((
        "muscles kept at 90 % contribution (Fig. 14)".into(),
        "about 65 %".into(),
        match (r.kept_fraction_90, r.primitives) {
            (Some(k), _) => format!("{} (mean over built transitions)", pct(k)),
            (None, Some(_)) => "no Fisher map was built (too few trials)".into(),
            (None, None) => na_primitives.clone(),
        },
    ));
    let level = |c: f64| -> String {
        match r.realize_levels.as_ref() {
            None => na_realize.clone(),
            Some(ls) => match ls.iter().find(|l| (l.contribution - c).abs() < 1e-3) {
                None => "not realised".into(),
                Some(l) => format!(
                    "{} of {} starts reached ({} mean over transitions)",
                    l.reached,
                    l.starts,
                    opt(l.mean_success, pct)
                ),
            },
        }
    };
    rows.push(("realisation at 85 %".into(), "not realised".into(), level(0.85)));
    rows.push(("realisation at 90 %".into(), "realises the movements".into(), level(0.90)));
    rows.push((
        "realisation at 95 % / 100 %".into(),
        "95 %: some of the six chained movements not realised; 100 %: all".into(),
        format!("95 %: {}; 100 %: {}", level(0.95), level(1.0)),
    ));
    rows.push((
        "control (every muscle at the mean 0.18)".into(),
        "".into(),
        r.realize_control
            .map(|(a, b)| format!("{a} of {b} starts reached"))
            .unwrap_or_else(|| na_realize.clone()),
    ));
    let chains = if r.realize_levels.is_none() {
        na_realize.clone()
    } else if r.chains.is_empty() {
        "no chain could be played".to_string()
    } else {
        r.chains
            .iter()
            .map(|c| {
                format!(
                    "{} at {}: {} of {} runs complete",
                    c.sequence,
                    pct(c.contribution),
                    c.complete,
                    c.runs
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let chains = if r.unavailable_chains.is_empty() {
        chains
    } else {
        format!("{chains} (unavailable: {})", r.unavailable_chains.join(", "))
    };
    rows.push((
        "chains (Fig. 15-16)".into(),
        "C,B,C realised at 90 %; six primitives realised at 100 %".into(),
        chains,
    ));
    let mut h = String::from("<table><tr><th></th><th>paper</th><th>this run</th></tr>\n");
    for (a, b, c) in rows {
        let _ =
            writeln!(h, "<tr><td>{}</td><td>{}</td><td>{}</td></tr>", esc(&a), esc(&b), esc(&c));
    }
    h.push_str("</table>\n");
    h
}

fn table1(r: &RunFacts) -> String {
    let mut names: Vec<String> = PAPER_TABLE1.iter().map(|(k, _)| k.to_string()).collect();
    for k in r.transitions.keys() {
        if !names.contains(k) {
            names.push(k.clone());
        }
    }
    let mut h = String::from(
        "<table><tr><th>transition</th><th>paper</th><th>this run, offline<br>success / failure</th>\
         <th>this run, online<br>success / failure</th></tr>\n",
    );
    for n in names {
        let paper = PAPER_TABLE1
            .iter()
            .find(|(k, _)| *k == n)
            .map(|(_, v)| v.to_string())
            .unwrap_or_else(|| "-".into());
        let (off, on) = match r.transitions.get(&n) {
            Some(c) => (
                format!("{} / {}", c.offline_success, c.offline_failure),
                format!("{} / {}", c.online_success, c.online_failure),
            ),
            None => ("-".into(), "-".into()),
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"n\">{paper}</td><td class=\"n\">{off}</td><td class=\"n\">{on}</td></tr>",
            esc(&n)
        );
    }
    h.push_str("</table>\n");
    h
}

fn realize_table(r: &RunFacts) -> String {
    if r.realize_rows.is_empty() {
        return String::new();
    }
    let mut h = String::from(
        "<table><tr><th>transition</th><th>contribution</th><th>reached / starts</th></tr>\n",
    );
    for (t, c, a, b) in &r.realize_rows {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{a} / {b}</td></tr>",
            esc(t),
            pct(*c)
        );
    }
    h.push_str("</table>\n");
    h
}

fn config_html(dir: &Path) -> String {
    let demo = read_optional::<DemoRecord>(&dir.join(DEMO_FILE));
    let mut h = String::new();
    let commit = git_commit().unwrap_or_else(|| "unknown (no git checkout)".into());
    let _ = writeln!(
        h,
        "<table><tr><th>report written by</th><td>rollover {VERSION}, git {}</td></tr>",
        esc(&commit)
    );
    match demo {
        Some(d) => {
            let _ = writeln!(
                h,
                "<tr><th>run made by</th><td>rollover {}, git {}</td></tr>",
                esc(&d.version),
                esc(d.git_commit.as_deref().unwrap_or("unknown"))
            );
            // Every field of the configuration, as demo.json has it.
            if let Ok(serde_json::Value::Object(c)) = serde_json::to_value(&d.config) {
                for (k, v) in c {
                    let _ = writeln!(
                        h,
                        "<tr><th>{}</th><td>{}</td></tr>",
                        esc(&k),
                        esc(&v.to_string())
                    );
                }
            }
            let wall = serde_json::Value::from(d.wall_s).to_string();
            let _ = writeln!(h, "<tr><th>total wall time</th><td>{} s</td></tr>", esc(&wall));
            h.push_str("</table>\n");
            let _ = writeln!(h, "<p>Reproduce with:</p><pre>{}</pre>", esc(&d.command_line));
            h.push_str("<p>which runs, in one process, the same as:</p><pre>");
            for l in &d.equivalent_commands {
                let _ = writeln!(h, "{}", esc(l));
            }
            h.push_str("</pre>\n");
            h.push_str(
                "<table><tr><th>stage</th><th>status</th><th>wall time</th><th>result</th></tr>\n",
            );
            for s in &d.stages {
                let _ = writeln!(
                    h,
                    "<tr><td>{}</td><td>{}</td><td class=\"n\">{:.1} s</td><td>{}</td></tr>",
                    esc(&s.name),
                    esc(&s.status),
                    s.wall_s,
                    esc(&s.result)
                );
            }
            h.push_str("</table>\n");
        }
        None => {
            h.push_str(
                "<tr><th>configuration</th><td>not available (no demo.json)</td></tr></table>\n",
            );
        }
    }
    h
}

/// authority.json as a table: per transition the control, the stored successes' recorded
/// commands and the searched open-loop sequence, each from the same held-out starts.
fn authority_table(dir: &Path, r: &RunFacts) -> String {
    let Some(a) = &r.authority else { return stage_note(dir, "authority") };
    let cell = |v: i64| if v < 0 { "-".to_string() } else { v.to_string() };
    let mut h = String::from(
        "<table><tr><th>transition</th><th>held-out starts</th><th>control</th>\
         <th>stored successes: best / median / worst</th><th>searched sequence</th></tr>\n",
    );
    for (t, n, control, best, median, worst, search) in &a.rows {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"n\">{n}</td><td class=\"n\">{control}</td>\
             <td class=\"n\">{} / {} / {}</td><td class=\"n\">{}</td></tr>",
            esc(t),
            cell(*best),
            cell(*median),
            cell(*worst),
            cell(*search)
        );
    }
    h.push_str("</table>\n");
    h.push_str(
        "<p class=\"muted\">Each stored success's recorded commands, from its window's first \
         column to its arrival, and a sequence found by the cross-entropy method over one \
         command per muscle group (side, joint and action) from training starts, played \
         open-loop from held-out start postures of the start state (never within 10 s of a \
         stored success); the control holds every muscle at the stationary mean \
         (<code>rollover authority</code>, authority.json).</p>\n",
    );
    h
}

fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>{t}</title><style>{CSS}</style></head>\n<body>\n{body}\n<script>{LOADED_JS}</script>\n</body></html>\n",
        t = esc(title)
    )
}

/// Writes DIR/report.html and DIR/rollover.html from the demo directory `dir`; returns the
/// report's path.
pub fn write_report(dir: &Path) -> Result<PathBuf> {
    let r = facts(dir);
    let figs = figures(dir);
    let (clips, notes) = animation(dir);
    let mut b = String::new();
    let _ = writeln!(
        b,
        "<h1>rollover: transitional motor primitives of a simulated infant</h1>\
         <p class=\"muted\">A rebuild of H. Mori and Y. Kuniyoshi, “A cognitive developmental \
         scenario of transitional motor primitives acquisition”, EpiRob 2007. Demo directory \
         <code>{}</code>.</p>",
        esc(&dir.display().to_string())
    );
    b.push_str("<h2>The paper and this run</h2>\n");
    b.push_str(&paper_table(dir, &r));
    b.push_str(
        "<p class=\"muted\">State labels are given in order of theta (0 = face down), as in the \
         paper, so a label here need not be the paper's posture.</p>\n",
    );
    b.push_str("<h2>Motor commands (section 2)</h2>\n");
    for f in figs.iter().filter(|f| f.path.starts_with(COMMANDS_DIR)) {
        b.push_str(&figure_html(dir, f));
    }
    b.push_str("<h2>Exploration and stable states (section 3.2-3.3)</h2>\n");
    for f in figs.iter().filter(|f| ["Fig. 5", "Fig. 6", "Fig. 8"].contains(&f.label.as_str())) {
        b.push_str(&figure_html(dir, f));
    }
    b.push_str("<h3>Table 1: numbers of transitional movements</h3>\n");
    b.push_str(&table1(&r));
    b.push_str(&format!(
        "<p class=\"muted\">Offline: the whole trace segmented against the batch (EM + MDL) \
         states; online: the controller's own streaming states, last labelling epoch. Label \
         agreement {}.</p>\n",
        opt(r.label_agreement, |a| format!("{a:.3}"))
    ));
    b.push_str("<h2>Fisher weight maps and motor primitives (section 3.4)</h2>\n");
    for f in
        figs.iter().filter(|f| ["Fig. 11", "Fig. 12-13", "Fig. 14"].contains(&f.label.as_str()))
    {
        b.push_str(&figure_html(dir, f));
    }
    b.push_str("<h2>Realising and chaining the primitives (section 3.4.2)</h2>\n");
    for f in
        figs.iter().filter(|f| ["Sec. 3.4.2", "Fig. 15", "Fig. 16"].contains(&f.label.as_str()))
    {
        b.push_str(&figure_html(dir, f));
    }
    b.push_str(&realize_table(&r));
    b.push_str(
        "<p class=\"muted\">The paper: at 90 % accumulated contribution the primitives CtoB and \
         BtoC, combined, generate the movements like the original commands, at 85 % they do not \
         (Fig. 15); all six movements are realised by the original commands (100 %), some not \
         at 95 % (Fig. 16).</p>\n",
    );
    b.push_str("<h3>What open-loop commands can do in this body (command authority)</h3>\n");
    b.push_str(&authority_table(dir, &r));
    b.push_str(
        "<h2>The body in motion</h2>\n<p>Recorded link poses drawn as capsules and balls \
                (the body's own segment dimensions), simple perspective, slowly orbiting camera; \
                trunk grey, head skin, left limbs blue, right limbs red.</p>\n",
    );
    let anim = clips_html(&clips, &notes);
    b.push_str(&anim);
    b.push_str("<h2>Configuration and reproduction</h2>\n");
    b.push_str(&config_html(dir));
    let path = dir.join(REPORT_FILE);
    output::write_atomic(&path, page("rollover report", &b).as_bytes())?;
    let anim_page = format!(
        "<h1>rollover: the body in motion</h1><p class=\"muted\">Demo directory <code>{}</code>; \
         the full report is <a href=\"{REPORT_FILE}\">{REPORT_FILE}</a>.</p>\n{anim}",
        esc(&dir.display().to_string())
    );
    output::write_atomic(
        &dir.join(ANIMATION_FILE),
        page("rollover animation", &anim_page).as_bytes(),
    )?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn movements_between_regions() {
        let regions = vec![
            Region { label: "A".into(), lower_deg: 350.0, upper_deg: 10.0 },
            Region { label: "B".into(), lower_deg: 170.0, upper_deg: 190.0 },
        ];
        let d = |x: f32| x.to_radians();
        // A, out, back to A (failure), out, B (success), out, A (success).
        let th = [d(0.0), d(20.0), d(5.0), d(90.0), d(180.0), d(270.0), d(355.0)];
        let m = successful_movements(&th, &regions);
        assert_eq!(
            m,
            vec![
                Movement { depart: 2, arrive: 4, from: 0, to: 1 },
                Movement { depart: 4, arrive: 6, from: 1, to: 0 }
            ]
        );
        assert_eq!(pick_movement(&m, 1.0), Some(m[0]));
    }
}
