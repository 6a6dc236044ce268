//! `rollover explore`: the exploration experiment of the paper's section 3.2, host-in-the-loop.
//!
//! The core's `Controller` runs in the loop with the `InfantPlant` ([`Explorer`]): each 20 ms tick the
//! plant's sensor frame goes in, the random walk's 146 commands come out and drive the body.
//! With `--commands shuffled` the body is driven instead by the same seed's random-walk series
//! shuffled in time (one random permutation of the ticks: the same marginal distribution, no
//! time correlation; the paper's control, Fig. 7-8); the controller still runs, for theta.
//!
//! Writes, in DIR:
//! - `theta_trace.bin`: the per-tick theta and posture keyframes ([`crate::trace_file`]);
//! - `theta_histogram.csv`: 3600 bins over [0, 360) degrees, `bin_center_deg,count`;
//! - `theta_density.png`: the density over theta (0 = face down), raw and smoothed, the
//!   detected peaks' regions shaded (like the paper's Fig. 5);
//! - `postures.png`: the body at a moment in each of the most visited regions (Fig. 6);
//! - `summary.json`, written last and atomically: a run without it did not finish. A run
//!   stopped by a plant failure or by Ctrl-C or SIGTERM (at the next tick boundary) writes
//!   `summary.json` with `"complete": false` and the reason, removes the partial trace and
//!   exits non-zero.
//!
//! **One run, the whole scenario.** With `--explore-seconds S` the controller explores for S
//! seconds, then consolidates by itself (Fisher maps and primitives from its own online
//! memory, a bounded slice per tick, during which the body gets the safe command; its length
//! at the default budget is in BENCHMARKS.md) and rests; with
//! `--then-execute CHAIN` the host then asks it to play CHAIN, preceded by the shortest route
//! of its own primitives from the state the body rests in (the request is recorded in
//! `run.trace`, so `rollover replay` checks the whole run). summary.json's `execution` has the
//! consolidation tick, the primitives made, the chain played and each step's outcome.
//! `rollover primitives DIR --memory online` and `rollover realize DIR --memory online`
//! rebuild the same primitives from the trace (the controller's memory does not change after
//! exploring). theta_trace.bin holds every tick, so the figures here and `rollover analyze`
//! also see the consolidation and execution ticks.
//!
//! Peaks here are a plain, documented detector on the 3600-bin histogram (circular Gaussian
//! smoothing of [`SMOOTHING_DEG`], local maxima with prominence at least
//! [`MIN_PROMINENCE_FRACTION`] of their height, at least [`MIN_PEAK_SEPARATION_DEG`] apart);
//! the paper's mixture-of-Gaussians density and MDL live in the core.

use crate::body::{Body, BodyParams};
use crate::chain;
use crate::cli::parse_age;
use crate::engine::{CommandKind, Explorer, Site, StepError};
use crate::figures::{self, Band, Series};
use crate::histogram::{Binning, histogram};
use crate::output;
use crate::pil::{self, PilOptions};
use crate::plant::{LinkPose, PlantConfig};
use crate::progress::{self, Count};
use crate::results::explore::{
    ControllerRun, ControllerSite, ExecutedStep, Execution, FaultSummary, Peak, Summary,
};
use crate::run_trace::{self, RunTraceWriter};
use crate::trace_file::{TraceHeader, TraceWriter};
use anyhow::{Context, Result, anyhow};
use plotters::style::RGBColor;
use rollover_core::config::{HIST_BINS, TICK_S, TICKS_PER_SECOND};
use rollover_core::controller::{Chain, Request};
use rollover_core::executor::{StepOutcome, state_label};
use rollover_core::{Fault, Mode};
use rollover_firmware_api::wire::Learned;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `rollover explore`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Age of the infant model in months, 0-12.
    #[arg(long, default_value_t = 5.0, value_parser = parse_age)]
    pub age_months: f32,
    /// Simulated seconds (> 0).
    #[arg(long, default_value_t = 3000.0, value_parser = crate::cli::parse_seconds, allow_negative_numbers = true)]
    pub seconds: f64,
    /// Seed of the controller's generator (and of the shuffle).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// What drives the body.
    #[arg(long, value_enum, default_value_t = CommandKind::RandomWalk)]
    pub commands: CommandKind,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Factor on every muscle's maximum force (1 = the body's table), in (0, 10].
    #[arg(long, default_value_t = 1.0, value_parser = crate::cli::strength)]
    pub strength: f32,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Seconds of exploration after which the controller consolidates on its own (its Fisher
    /// maps and primitives from its online memory, sliced across ticks), then rests; must be
    /// below --seconds. Random walk only.
    #[arg(long, value_parser = crate::cli::parse_seconds)]
    pub explore_seconds: Option<f64>,
    /// After the consolidation, play this chain of state labels (e.g. C,B,C, or `longest`:
    /// the longest chain through distinct primitives of the library the controller made) in
    /// the same body run, preceded by the shortest route of its own primitives from the state
    /// the body rests in. Needs --explore-seconds.
    #[arg(long, value_parser = crate::cli::sequence)]
    pub then_execute: Option<String>,
    /// Where the controller runs: `host`, the host build of the core in this process, or
    /// `m4f`, the Cortex-M4F image `rollover-m4f-pil` under qemu-system-arm, every tick over
    /// its emulated UART (the same output bits; summary.json's `controller` has the link's
    /// counters, round trips and the image's instructions per tick).
    #[arg(long, value_enum, default_value_t = ControllerSite::Host)]
    pub controller: ControllerSite,
    /// The `rollover-m4f-pil` image for `--controller m4f` [default: the release build beside
    /// this binary, target/thumbv7em-none-eabihf/release/rollover-m4f-pil].
    #[arg(long)]
    pub m4f_image: Option<PathBuf>,
    /// With `--controller m4f`: wall time a tick may take, retries included, before the body
    /// gets the safe command, ms (1-60000).
    #[arg(long, default_value_t = DEFAULT_LINK_TIMEOUT_MS, value_parser = clap::value_parser!(u64).range(1..=60_000))]
    pub link_timeout_ms: u64,
    /// With `--controller m4f`: the emulator to run [default: qemu-system-arm on PATH].
    #[arg(long)]
    pub qemu: Option<PathBuf>,
}

impl Args {
    /// The command line's defaults, writing to `out` (for runs started from code, such as
    /// tests); parsed by clap, so the defaults are the ones above and nowhere else.
    pub fn defaults(out: &Path) -> Result<Self> {
        crate::cli::parse_args([std::ffi::OsStr::new("--out"), out.as_os_str()])
    }
}

/// `--link-timeout-ms` when not given: a tick's round trip is milliseconds (BENCHMARKS.md),
/// so a second is a lost link, not a slow one.
pub const DEFAULT_LINK_TIMEOUT_MS: u64 = 1000;

/// Ticks between posture keyframes in the trace: 25 (0.5 s), so that every stay in a stable
/// state (seconds long) has several, at 28 bytes x 11 links each (0.6 KB/s).
pub const KEYFRAME_INTERVAL: u32 = 25;
/// Width of the circular Gaussian used to smooth the histogram before peak detection, deg.
pub const SMOOTHING_DEG: f64 = 4.0;
/// A peak must rise above the higher of its two flanking minima by this fraction of its height.
pub const MIN_PROMINENCE_FRACTION: f64 = 0.3;
/// Peaks closer than this are one peak (the "at least 30 degrees apart"), deg.
pub const MIN_PEAK_SEPARATION_DEG: f64 = 30.0;
/// A peak's smoothed density must be at least this fraction of the uniform density
/// (1/360 per degree): tiny bumps in never-visited ranges are noise, not stable states.
pub const MIN_PEAK_HEIGHT_FRACTION: f64 = 0.25;
/// Most postures drawn.
pub const MAX_POSTURES: usize = 6;

/// Density per degree from counts, smoothed with a circular Gaussian of `sigma_deg`.
pub fn smoothed_density(hist: &[u64], sigma_deg: f64) -> Vec<f64> {
    let n = hist.len();
    let total: u64 = hist.iter().sum();
    let bin_deg = 360.0 / n as f64;
    let raw: Vec<f64> = hist.iter().map(|&c| c as f64 / total.max(1) as f64 / bin_deg).collect();
    let s = sigma_deg / bin_deg;
    let half = (4.0 * s).ceil() as isize;
    let kernel: Vec<f64> = (-half..=half).map(|k| (-0.5 * (k as f64 / s).powi(2)).exp()).collect();
    let ksum: f64 = kernel.iter().sum();
    let mut out = vec![0.0; n];
    for (i, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for (k, w) in kernel.iter().enumerate() {
            let j = (i as isize + k as isize - half).rem_euclid(n as isize) as usize;
            acc += w * raw[j];
        }
        *o = acc / ksum;
    }
    out
}

/// Peaks of a circular density (per degree, `n` bins over 360 degrees), sorted by position.
pub fn find_peaks(density: &[f64]) -> Vec<Peak> {
    let n = density.len();
    if n < 3 {
        return Vec::new();
    }
    let bin_deg = 360.0 / n as f64;
    let at = |i: isize| density[i.rem_euclid(n as isize) as usize];
    let floor = MIN_PEAK_HEIGHT_FRACTION / 360.0;
    let mut cands: Vec<(usize, f64)> = Vec::new();
    for i in 0..n as isize {
        let v = at(i);
        if !(v > at(i - 1) && v >= at(i + 1)) || v < floor {
            continue;
        }
        // Prominence: walk each way until a higher value (or all the way round).
        let (mut min_l, mut min_r) = (v, v);
        for k in 1..n as isize {
            let w = at(i - k);
            if w > v {
                break;
            }
            min_l = min_l.min(w);
        }
        for k in 1..n as isize {
            let w = at(i + k);
            if w > v {
                break;
            }
            min_r = min_r.min(w);
        }
        let prom = v - min_l.max(min_r);
        if prom >= MIN_PROMINENCE_FRACTION * v {
            cands.push((i as usize, prom));
        }
    }
    // Highest first; drop any within the separation of a kept one.
    cands.sort_by(|a, b| density[b.0].total_cmp(&density[a.0]));
    let mut kept: Vec<(usize, f64)> = Vec::new();
    for c in cands {
        let close = kept.iter().any(|k| {
            let d = (c.0 as f64 - k.0 as f64).abs() * bin_deg;
            d.min(360.0 - d) < MIN_PEAK_SEPARATION_DEG
        });
        if !close {
            kept.push(c);
        }
    }
    kept.sort_by_key(|k| k.0);
    let m = kept.len();
    let mut peaks = Vec::with_capacity(m);
    for (idx, &(i, prom)) in kept.iter().enumerate() {
        let v = density[i];
        let dist_to = |j: usize, forward: bool| -> usize {
            if m < 2 {
                return n / 2;
            }
            let d = if forward { (j + n - i) % n } else { (i + n - j) % n };
            d / 2
        };
        let next = kept[(idx + 1) % m.max(1)].0;
        let prev = kept[(idx + m - 1) % m.max(1)].0;
        let max_up = dist_to(next, true).max(1);
        let max_down = dist_to(prev, false).max(1);
        let mut up = 0usize;
        while up < max_up && at(i as isize + up as isize + 1) >= 0.5 * v {
            up += 1;
        }
        let mut down = 0usize;
        while down < max_down && at(i as isize - down as isize - 1) >= 0.5 * v {
            down += 1;
        }
        let wrap = |b: f64| b.rem_euclid(360.0);
        peaks.push(Peak {
            center_deg: (i as f64 + 0.5) * bin_deg,
            density_per_deg: v,
            prominence_per_deg: prom,
            lo_deg: wrap((i as f64 - down as f64) * bin_deg),
            hi_deg: wrap((i as f64 + up as f64 + 1.0) * bin_deg),
        });
    }
    peaks
}

/// Whether `deg` lies in the region [lo, hi] going up from lo (wrapping).
fn in_region(deg: f64, p: &Peak) -> bool {
    if p.lo_deg <= p.hi_deg {
        (p.lo_deg..=p.hi_deg).contains(&deg)
    } else {
        deg >= p.lo_deg || deg <= p.hi_deg
    }
}

/// The region (index into `peaks`) containing theta (rad), if any.
pub fn region_of(theta: f32, peaks: &[Peak]) -> Option<usize> {
    if !theta.is_finite() {
        return None;
    }
    let deg = (theta as f64).to_degrees().rem_euclid(360.0);
    peaks.iter().position(|p| in_region(deg, p))
}

/// Moves between the peaks' regions: how often theta enters a region other than the last one
/// it was in (time outside every region does not count as a region).
pub fn region_transitions(thetas: &[f32], peaks: &[Peak]) -> u64 {
    let mut last: Option<usize> = None;
    let mut n = 0;
    for &t in thetas {
        if let Some(r) = region_of(t, peaks) {
            if last.is_some_and(|l| l != r) {
                n += 1;
            }
            last = Some(r);
        }
    }
    n
}

/// `total` and one count per [`Fault`] kind, by its name, from the counts indexed by
/// `Fault as usize` ([`Learned::faults`]).
impl From<&[u32; Fault::COUNT]> for FaultSummary {
    fn from(counts: &[u32; Fault::COUNT]) -> Self {
        let count = |k: Fault| counts.get(k as usize).map_or(0, |&c| u64::from(c));
        let mut m: std::collections::BTreeMap<String, u64> =
            Fault::ALL.iter().map(|&k| (k.name().to_string(), count(k))).collect();
        m.insert("total".into(), Fault::ALL.iter().map(|&k| count(k)).sum());
        Self(m)
    }
}

/// run.trace as the run goes: the controller's answers, tick by tick. A tick the target did
/// not answer (its reply lost or late) has nothing to record, and whether the target ran it
/// is unknown; the trace ends before it, so that `rollover replay` checks every tick it holds.
struct Recording {
    writer: RunTraceWriter,
    /// The last tick recorded before the first unanswered one.
    ends_after: Option<u64>,
}

impl Recording {
    fn tick(&mut self, explorer: &Explorer) -> Result<()> {
        if self.ends_after.is_some() {
            return Ok(());
        }
        match explorer.answer() {
            Some(a) => self.writer.tick(explorer.last_sent(), &a.output, a.theta, a.mode),
            None => {
                self.ends_after = Some(self.writer.ticks());
                Ok(())
            }
        }
    }

    fn request(&mut self, request: Request) -> Result<()> {
        if self.ends_after.is_some() { Ok(()) } else { self.writer.request(request) }
    }

    /// Writes the end marker; returns [`ends_after`](Self::ends_after).
    fn finish(self) -> Result<Option<u64>> {
        self.writer.finish()?;
        Ok(self.ends_after)
    }
}

impl Execution {
    /// Called after every tick with the controller's answer: starts the chain once the
    /// consolidation is over, collects the steps once it is played. Asks the controller what
    /// it learned only at those two moments (a query crosses the link on the target).
    fn after_tick(
        &mut self,
        explorer: &mut Explorer,
        recorder: &mut Recording,
        tick: u64,
    ) -> Result<()> {
        let Some(answer) = explorer.answer().copied() else {
            return Ok(());
        };
        if self.consolidated_at_tick.is_none() && answer.mode == Mode::Rest && answer.consolidated {
            self.consolidated_at_tick = Some(tick);
            let learned = explorer.learned().map_err(|e| anyhow!("tick {tick}: {e}"))?;
            self.primitives = learned
                .primitives()
                .iter()
                .map(|p| output::transition_name(p.from, p.to))
                .collect();
            if let Some(seq) = self.requested.clone() {
                match self.start(&seq, explorer, answer.theta, &learned)? {
                    Ok(chain) => {
                        recorder.request(Request::Execute(chain))?;
                        self.started_at_tick = Some(tick);
                    }
                    Err(e) => {
                        println!("tick {tick}: cannot play {seq}: {e}");
                        self.refused = Some(e);
                    }
                }
            }
        } else if self.started_at_tick.is_some()
            && self.steps.is_empty()
            && answer.mode != Mode::Execute
        {
            let learned = explorer.learned().map_err(|e| anyhow!("tick {tick}: {e}"))?;
            self.steps = learned
                .steps()
                .iter()
                .map(|r| ExecutedStep {
                    transition: output::transition_name(r.from, r.to),
                    outcome: outcome_name(r.outcome).into(),
                    wait_ticks: r.wait_ticks,
                    play_ticks: r.play_ticks,
                })
                .collect();
            let reached = outcome_name(StepOutcome::Reached);
            self.reached = self.steps.iter().filter(|s| s.outcome == reached).count();
        }
        Ok(())
    }

    /// Asks the controller to play `seq` after the route from where the body rests (theta,
    /// rad): the chain, the reason it cannot be played, or the link's fault.
    fn start(
        &mut self,
        seq: &str,
        explorer: &mut Explorer,
        theta: Option<f32>,
        learned: &Learned,
    ) -> Result<std::result::Result<Chain, String>> {
        let states = learned.states();
        let here = theta.and_then(|t| state_label(states, t));
        let library: Vec<(u8, u8)> = learned.primitives().iter().map(|p| (p.from, p.to)).collect();
        let labels = match chain::with_route("--then-execute", seq, here, &library, states) {
            Ok(labels) => labels,
            Err(e) => return Ok(Err(e.to_string())),
        };
        self.played = Some(chain::name(&labels));
        let Some(chain) = Chain::new(&labels) else {
            return Ok(Err(format!("a chain of {} states", labels.len())));
        };
        match explorer.request(Request::Execute(chain)) {
            Ok(Ok(())) => Ok(Ok(chain)),
            Ok(Err(refused)) => Ok(Err(refused.to_string())),
            Err(link) => Err(anyhow!("{link}")),
        }
    }
}

/// A step outcome's name in summary.json.
fn outcome_name(o: StepOutcome) -> &'static str {
    match o {
        StepOutcome::Reached => "reached",
        StepOutcome::TimedOut => "timed-out",
        StepOutcome::StartTimedOut => "start-timed-out",
        StepOutcome::Faulted => "faulted",
        StepOutcome::NotRun => "not-run",
    }
}

/// Peak labels, in theta order like the paper's A, B, C, D.
const LABELS: [&str; 12] = ["A", "B", "C", "D", "E", "F", "G", "H", "I", "J", "K", "L"];

/// Most simulated seconds of a shuffled control: its series is held in memory (584 bytes
/// per tick: 2.9 GB at 1e5 s).
pub const MAX_SHUFFLED_SECONDS: f64 = 1e5;

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    check_args(args)?;
    let body =
        Body::new(BodyParams { strength: args.strength, ..BodyParams::at_age(args.age_months) })
            .map_err(|e| anyhow!("{e}"))?;
    let dir = output::prepare_dir(&args.out)?;
    let summary_path = dir.join("summary.json");
    if summary_path.exists() {
        // A stale summary would make this run look complete if it is interrupted.
        std::fs::remove_file(&summary_path)
            .with_context(|| format!("cannot remove the old {}", summary_path.display()))?;
    }
    let ticks = (args.seconds * TICKS_PER_SECOND as f64).round().max(1.0) as u64;
    let config = PlantConfig::default();
    let explore_ticks =
        args.explore_seconds.map_or(0, |s| (s * TICKS_PER_SECOND as f64).round().max(1.0) as u64);
    let mut explorer = Explorer::with_explore_ticks(
        &body,
        config,
        args.seed,
        args.commands,
        ticks,
        explore_ticks,
        site(args)?,
    )?;
    let mut execution = args.explore_seconds.map(|_| Execution {
        explore_ticks,
        requested: args.then_execute.clone(),
        ..Execution::default()
    });
    let trace_path = dir.join("theta_trace.bin");
    output::check_target(&trace_path)?;
    let (partial_trace, file) = output::create_partial(&trace_path, None)?;
    // Whatever stops the run early (a full disk included) leaves no partial trace behind.
    let partial_guard = output::RemoveOnDrop::new(&partial_trace);
    let header = TraceHeader {
        links: body.links.len() as u16,
        keyframe_interval: KEYFRAME_INTERVAL as u16,
        tick_s: TICK_S,
        age_months: args.age_months,
        seed: args.seed,
        command_kind: match args.commands {
            CommandKind::RandomWalk => 0,
            CommandKind::Shuffled => 1,
        },
    };
    let mut trace = TraceWriter::new(BufWriter::new(file), &header).context("writing the trace")?;
    // The controller's inputs and outputs, for `rollover replay` (complete even when the run
    // is interrupted: it ends with an end marker after the last tick that ran).
    let mut recorder = Recording {
        writer: RunTraceWriter::create(&dir.join(run_trace::FILE_NAME), explorer.config())?,
        ends_after: None,
    };

    let Recorded { thetas, keyframes, max_sep, max_speed, mut failure, wall } =
        simulate(args, ticks, &mut explorer, &mut execution, &mut trace, &mut recorder)?;
    let unanswered_ticks = explorer.unanswered();
    let (learned, link) = end_controller(explorer, &mut failure);
    let done = thetas.len() as u64;
    let sim = done as f64 / TICKS_PER_SECOND as f64;
    let hist = histogram(&thetas, Binning::F64);
    let density = smoothed_density(&hist, SMOOTHING_DEG);
    let peaks = find_peaks(&density);
    let transitions = region_transitions(&thetas, &peaks);
    let run_trace_ends_after_tick = recorder.finish()?;
    let summary = Summary {
        complete: failure.is_none(),
        error: failure.clone(),
        age_months: args.age_months,
        seconds: sim,
        seed: args.seed,
        commands: args.commands,
        ticks: done,
        wall_seconds: wall,
        real_time_factor: sim / wall.max(1e-9),
        faults: learned.as_ref().map_or(FaultSummary(Default::default()), |l| (&l.faults).into()),
        mass_kg: body.mass(),
        height_m: body.crown_heel_length(),
        muscles: body.muscles.len(),
        dof: body.dof(),
        physics_step_s: config.physics_step_s,
        solver_iterations: Some(config.solver_iterations as u32),
        strength: args.strength,
        peak_count: peaks.len(),
        peaks: peaks.clone(),
        region_transitions: transitions,
        max_joint_separation_m: max_sep,
        max_link_speed_m_s: max_speed,
        histogram_smoothing_deg: SMOOTHING_DEG,
        execution: execution.clone(),
        controller: ControllerRun {
            site: args.controller,
            learning_digest: learned.as_ref().map(|l| format!("{:016x}", l.digest.value())),
            unanswered_ticks,
            run_trace_ends_after_tick,
            link,
        },
    };
    if let Some(e) = failure {
        // Keep what was simulated, clearly marked incomplete, and fail.
        output::write_json(&summary_path, &summary)?;
        let _ = std::fs::remove_file(&partial_trace);
        return Err(anyhow!("{e}"));
    }
    let writer = trace.finish().context("writing the trace")?;
    let file = writer.into_inner().map_err(|e| anyhow!("writing the trace: {}", e.error()))?;
    file.sync_all().context("syncing the trace")?;
    std::fs::rename(&partial_trace, &trace_path).context("moving the trace into place")?;
    partial_guard.disarm();

    write_histogram_csv(&dir, &hist)?;
    density_figure(&dir, args, &hist, &density, &peaks, done, sim)?;
    postures_figure(&dir, &body, &peaks, &keyframes, &thetas)?;
    output::write_json(&summary_path, &summary).context("writing summary.json")?;
    print_result(&summary, wall, &dir);
    Ok(())
}

/// Where the controller runs, with the image and link settings for the target.
fn site(args: &Args) -> Result<Site> {
    if args.controller == ControllerSite::Host {
        return Ok(Site::Host);
    }
    let image = match &args.m4f_image {
        Some(path) => path.clone(),
        None => default_image()?,
    };
    if !image.is_file() {
        return Err(anyhow!(
            "--controller m4f: no image at {}; build it with `cargo build --release -p rollover-m4f --target thumbv7em-none-eabihf`, or give --m4f-image",
            image.display()
        ));
    }
    let mut options = PilOptions::new(image);
    options.tick_timeout = std::time::Duration::from_millis(args.link_timeout_ms);
    if let Some(qemu) = &args.qemu {
        options.qemu = qemu.clone();
    }
    // Counting costs no measurable wall time: the emulated UART, not the tick, bounds a
    // round trip (BENCHMARKS.md, "Issue 15").
    options.count_instructions = true;
    Ok(Site::M4f(options))
}

/// The image beside this binary: `target/release/rollover` ->
/// `target/thumbv7em-none-eabihf/release/rollover-m4f-pil`.
fn default_image() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find this binary's path")?;
    let target = exe.parent().and_then(Path::parent).unwrap_or(Path::new("target"));
    Ok(target.join("thumbv7em-none-eabihf").join("release").join(pil::IMAGE_NAME))
}

/// Ends the controller's part of the run: what it learned and the target's link report.
/// A link that fails here fails the run (`failure`, unless it already failed).
fn end_controller(
    mut explorer: Explorer,
    failure: &mut Option<String>,
) -> (Option<Learned>, Option<pil::PilReport>) {
    let learned = explorer
        .learned()
        .inspect_err(|e| {
            failure.get_or_insert_with(|| e.to_string());
        })
        .ok();
    let so_far = explorer.link_report();
    let link = match explorer.finish() {
        Ok(report) => report,
        Err(e) => {
            failure.get_or_insert_with(|| e.to_string());
            so_far
        }
    };
    (learned, link)
}

/// The flag combinations clap cannot check: usage errors, before any work.
fn check_args(args: &Args) -> Result<()> {
    let usage = |m: String| -> Result<()> { Err(crate::cli::UsageError(m).into()) };
    if args.controller == ControllerSite::Host {
        let target_only = [
            ("--m4f-image", args.m4f_image.is_some()),
            ("--link-timeout-ms", args.link_timeout_ms != DEFAULT_LINK_TIMEOUT_MS),
            ("--qemu", args.qemu.is_some()),
        ];
        if let Some((flag, _)) = target_only.iter().find(|(_, given)| *given) {
            return usage(format!("{flag} needs --controller m4f"));
        }
    }
    if args.then_execute.is_some() && args.explore_seconds.is_none() {
        return usage("--then-execute needs --explore-seconds (when to consolidate)".into());
    }
    if let Some(s) = args.explore_seconds {
        if s >= args.seconds {
            return usage(format!(
                "--explore-seconds {s} must be below --seconds {} (consolidating and executing take the rest)",
                args.seconds
            ));
        }
        if args.commands != CommandKind::RandomWalk {
            return usage("--explore-seconds needs --commands random-walk".into());
        }
    }
    if args.commands == CommandKind::Shuffled && args.seconds > MAX_SHUFFLED_SECONDS {
        return Err(crate::cli::UsageError(format!(
            "--commands shuffled holds its series in memory: --seconds at most {MAX_SHUFFLED_SECONDS:e}, got {}",
            args.seconds
        ))
        .into());
    }
    Ok(())
}

/// What the simulation loop recorded.
struct Recorded {
    thetas: Vec<f32>,
    keyframes: Vec<(u32, Vec<LinkPose>)>,
    max_sep: f32,
    max_speed: f32,
    /// Why the run stopped early (a plant failure or an interrupt), if it did.
    failure: Option<String>,
    /// Wall time of the loop, s.
    wall: f64,
}

/// Runs up to `ticks` ticks of the body in the loop, recording theta, keyframes and both
/// traces, with a progress bar; stops at the first failure or interrupt.
fn simulate(
    args: &Args,
    ticks: u64,
    explorer: &mut Explorer,
    execution: &mut Option<Execution>,
    trace: &mut TraceWriter<BufWriter<std::fs::File>>,
    recorder: &mut Recording,
) -> Result<Recorded> {
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        progress::bar(ticks, "", Count::Percent)
    };
    let start = Instant::now();
    let mut thetas: Vec<f32> = Vec::new();
    thetas.try_reserve_exact(ticks as usize).map_err(|_| {
        anyhow!("cannot allocate the theta record of {ticks} ticks ({:.1} GB)", ticks as f64 * 4e-9)
    })?;
    let mut keyframes: Vec<(u32, Vec<LinkPose>)> = Vec::new();
    let mut max_sep = 0f32;
    let mut max_speed = 0f32;
    // Ctrl-C stops at the next tick boundary and leaves a run marked incomplete.
    crate::interrupt::install().map_err(|e| anyhow!(e))?;
    let mut failure: Option<String> = None;
    for t in 1..=ticks {
        if crate::interrupt::requested() {
            failure = Some(format!("interrupted after tick {}", t - 1));
            break;
        }
        let theta = match explorer.step() {
            Ok(th) => th,
            Err(e @ StepError::Link(_)) => {
                failure = Some(format!("tick {t}: {e}"));
                break;
            }
            Err(e) => {
                failure = Some(e.to_string());
                break;
            }
        };
        recorder.tick(explorer)?;
        if let Some(ex) = execution.as_mut() {
            ex.after_tick(explorer, recorder, t)?;
        }
        thetas.push(theta);
        let tick = t as u32;
        trace.tick(tick, theta).context("writing the trace")?;
        if tick.is_multiple_of(KEYFRAME_INTERVAL) {
            let poses = explorer.plant().link_poses();
            trace.keyframe(tick, &poses).context("writing the trace")?;
            keyframes.push((tick, poses));
            max_sep = max_sep.max(explorer.plant().max_joint_separation());
            max_speed = max_speed.max(explorer.plant().max_link_speed());
        }
        if t.is_multiple_of(TICKS_PER_SECOND as u64) {
            let wall = start.elapsed().as_secs_f64().max(1e-9);
            let sim = t as f64 / TICKS_PER_SECOND as f64;
            bar.set_position(t);
            bar.set_message(format!(
                "{sim:.0}/{:.0} s simulated, {:.1}x real time ",
                args.seconds,
                sim / wall
            ));
        }
    }
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    Ok(Recorded { thetas, keyframes, max_sep, max_speed, failure, wall })
}

/// theta_histogram.csv: the bin centres (deg) and counts.
fn write_histogram_csv(dir: &Path, hist: &[u64]) -> Result<()> {
    let mut csv = String::from("bin_center_deg,count\n");
    for (i, c) in hist.iter().enumerate() {
        csv.push_str(&format!("{:.2},{}\n", (i as f64 + 0.5) * 360.0 / HIST_BINS as f64, c));
    }
    output::write_atomic(&dir.join("theta_histogram.csv"), csv.as_bytes())?;

    Ok(())
}

/// theta_density.png (Fig. 5/8): the histogram, its smoothed density and the peaks' regions.
fn density_figure(
    dir: &Path,
    args: &Args,
    hist: &[u64],
    density: &[f64],
    peaks: &[Peak],
    done: u64,
    sim: f64,
) -> Result<()> {
    let total = done.max(1) as f64;
    let bin_deg = 360.0 / HIST_BINS as f64;
    let raw: Vec<(f64, f64)> = hist
        .iter()
        .enumerate()
        .map(|(i, &c)| ((i as f64 + 0.5) * bin_deg, c as f64 / total / bin_deg))
        .collect();
    let smooth: Vec<(f64, f64)> =
        density.iter().enumerate().map(|(i, &d)| ((i as f64 + 0.5) * bin_deg, d)).collect();
    let top = raw.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-9);
    let labels: Vec<String> = peaks
        .iter()
        .enumerate()
        .map(|(i, p)| format!("{} {:.0}", LABELS.get(i).copied().unwrap_or("?"), p.center_deg))
        .collect();
    let bands: Vec<Band<'_>> = peaks
        .iter()
        .zip(&labels)
        .map(|(p, l)| Band { x: (p.lo_deg, p.hi_deg), label: l })
        .collect();
    figures::line_chart(
        &dir.join("theta_density.png"),
        &format!(
            "Floor direction from the face, {} months, {} commands, {:.0} s, seed {}",
            args.age_months,
            args.commands.name(),
            sim,
            args.seed
        ),
        "theta [deg] (0 = face down, 90 = left side down, 180 = face up)",
        "probability density [1/deg]",
        (0.0, 360.0),
        (0.0, top * 1.1),
        &[
            Series { label: "3600-bin histogram", points: &raw, color: RGBColor(220, 40, 40) },
            Series {
                label: "smoothed (4 deg Gaussian)",
                points: &smooth,
                color: RGBColor(31, 119, 180),
            },
        ],
        &bands,
    )?;
    Ok(())
}

/// postures.png (Fig. 6): for the most visited regions, the keyframe nearest the peak whose
/// neighbourhood moved least.
fn postures_figure(
    dir: &Path,
    body: &Body,
    peaks: &[Peak],
    keyframes: &[(u32, Vec<LinkPose>)],
    thetas: &[f32],
) -> Result<()> {
    let mut by_height: Vec<(usize, &Peak)> = peaks.iter().enumerate().collect();
    by_height.sort_by(|a, b| b.1.density_per_deg.total_cmp(&a.1.density_per_deg));
    let mut posture_labels = Vec::new();
    let mut posture_solids_list = Vec::new();
    for (i, p) in by_height.into_iter().take(MAX_POSTURES) {
        let best = keyframes
            .iter()
            .filter_map(|(tick, poses)| {
                let th = *thetas.get(*tick as usize - 1)?;
                region_of(th, std::slice::from_ref(p))?;
                let deg = (th as f64).to_degrees();
                let d = (deg - p.center_deg).rem_euclid(360.0);
                let off = d.min(360.0 - d);
                let later = thetas
                    .get(*tick as usize + KEYFRAME_INTERVAL as usize - 1)
                    .copied()
                    .unwrap_or(th);
                let moved = ((later - th) as f64).to_degrees().abs();
                Some((off + moved, tick, poses))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, tick, poses)) = best {
            posture_labels.push(format!(
                "{} ({:.0} deg) t = {:.1} s",
                LABELS.get(i).copied().unwrap_or("?"),
                p.center_deg,
                *tick as f64 / TICKS_PER_SECOND as f64
            ));
            posture_solids_list.push(figures::posture_solids(body, poses));
        }
    }
    let postures: Vec<figures::Posture<'_>> = posture_labels
        .iter()
        .zip(&posture_solids_list)
        .map(|(l, s)| figures::Posture { label: l, solids: s })
        .collect();
    figures::posture_panels(
        &dir.join("postures.png"),
        "Postures at the stable states (most visited head directions)",
        &postures,
    )?;

    Ok(())
}

/// The run's result lines on stdout.
fn print_result(summary: &Summary, wall: f64, dir: &Path) {
    let (sim, peaks, transitions) = (summary.seconds, &summary.peaks, summary.region_transitions);
    println!(
        "{:.0} s simulated in {:.1} s ({:.1}x real time); {} peaks at [{}] deg; {} region transitions; wrote {}",
        sim,
        wall,
        summary.real_time_factor,
        peaks.len(),
        peaks.iter().map(|p| format!("{:.0}", p.center_deg)).collect::<Vec<_>>().join(", "),
        transitions,
        dir.display()
    );
    if let Some(ex) = &summary.execution {
        println!(
            "consolidated at tick {}: {} primitives [{}]; played {}: {} of {} steps reached their target",
            ex.consolidated_at_tick.map_or("-".into(), |t| t.to_string()),
            ex.primitives.len(),
            ex.primitives.join(", "),
            ex.played.as_deref().unwrap_or("nothing"),
            ex.reached,
            ex.steps.len()
        );
    }
    if let Some(report) = &summary.controller.link {
        let (rtt, link) = (&report.tick_round_trip, &report.link);
        let instructions = report.instructions.as_ref().map_or(String::new(), |modes| {
            let counted = modes.iter().filter(|m| m.ticks > 0);
            let each: Vec<String> =
                counted.map(|m| format!("{} {}/{}", m.mode, m.mean, m.max)).collect();
            format!("; instructions per tick, mean/max: {}", each.join(", "))
        });
        println!(
            "controller on the Cortex-M4F image: {} ticks over the link, round trip median {:.1} ms, p99 {:.1} ms; {} unanswered, {} resends, {} corrupt frames{instructions}",
            rtt.count,
            f64::from(rtt.median_us) / 1e3,
            f64::from(rtt.p99_us) / 1e3,
            summary.controller.unanswered_ticks,
            link.resends,
            link.corrupt_frames,
        );
    }
}
