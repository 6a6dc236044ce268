//! `rollover realize DIR --contribution 0.85,0.9,0.95,1.0 --sequence C,B,C --starts 20`: the
//! motor primitives of an explore run played in the simulated body (paper, section 3.4.2,
//! Fig. 15-16).
//!
//! 1. The run's memory and states are rebuilt and consolidated as `rollover primitives` does
//!    ([`crate::run_memory`]); for each built transition and each contribution C the
//!    primitive of its representative trial keeps the muscles of eq. 13 at C, the others at
//!    the generator's stationary mean.
//! 2. **Start postures**: ticks of the exploration at which the body had been in the start
//!    state for at least [`START_DWELL_TICKS`], spread over the whole run (at least
//!    [`START_SPACING_TICKS`] apart, none in the first [`SETTLE_TICKS`]), never within
//!    [`OWN_TRIAL_MARGIN_TICKS`] of the representative trial's own departure. The exploration
//!    is simulated again from its first tick with the recorded controller configuration;
//!    every tick's theta must equal the recorded one bit for bit (else the body or its build
//!    changed since the run, and the command stops), and the plant's full state is kept at
//!    the chosen ticks.
//! 3. **Realisation**: from each start posture the core's `Executor` plays the primitive
//!    (waits for the start state, plays, ends when the target state is reached or the step
//!    times out), with the body in the loop at 20 ms ticks. The same start postures with every
//!    muscle held at the stationary mean for the same time are the **control**: how often the
//!    body gets there without the primitive.
//! 4. **Chains** (`--sequence`, repeatable; `longest` = the longest chain through distinct
//!    primitives of the library, the analogue of Fig. 16's six): from start postures in the
//!    first state, the executor chains the primitives at `--chain-contribution`.
//!
//! Writes DIR/realize.json (per transition and contribution `starts`, `reached`, and the
//! outcome counts; per chain the steps reached), DIR/realize_success.png (success rate against
//! contribution, with the control) and DIR/chain_<sequence>.png (theta over time while
//! chaining, Fig. 15-16).

use crate::body::{Body, BodyParams};
use crate::engine::CommandKind;
use crate::engine::Explorer;
use crate::engine::SplitMix64;
use crate::experiments::primitives::{consolidate, parse_contribution};
use crate::figures::{self, Band, Series};
use crate::output;
use crate::output::transition_name as tname;
use crate::plant::{InfantPlant, PlantConfig, PlantState};
use crate::results::explore;
use crate::results::realize::{
    ChainOut, Clip, Counts, LevelOut, OwnOut, Poses, StepOut, Summary, TransitionOut,
};
use crate::run_memory::{self, MemorySource, RunMemory};
use anyhow::{Context, Result, anyhow, bail};
use rollover_core::MUSCLES;
use rollover_core::config::{MAX_CHAIN_STEPS, TICKS_PER_SECOND};
use rollover_core::executor::{Executor, Sensed, StepOutcome, StepReport};
use rollover_core::memory::Outcome;
use rollover_core::primitive::{AfterWindow, MuscleMask, Primitive, STATIONARY_MEAN_COMMAND};
use rollover_core::sense::head_direction;
use rollover_core::states::{StableStates, label_char};
use std::path::{Path, PathBuf};

/// Arguments of `rollover realize`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// An explore run directory (with run.trace and summary.json).
    pub dir: PathBuf,
    /// Contributions C of eq. 13 to realise, comma-separated, each in (0, 1].
    #[arg(long, value_delimiter = ',', default_value = "0.85,0.9,0.95,1.0",
          value_parser = parse_contribution)]
    pub contribution: Vec<f32>,
    /// A chain of state labels (e.g. C,B,C), or `longest`; repeat the flag for more chains.
    #[arg(long, default_values_t = ["C,B,C".to_string(), "longest".to_string()],
          value_parser = crate::cli::sequence)]
    pub sequence: Vec<String>,
    /// Start postures per transition and contribution (and per chain), >= 1.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub starts: u32,
    /// Contribution of the primitives the chains play, in (0, 1].
    #[arg(long, default_value_t = 0.9, value_parser = parse_contribution)]
    pub chain_contribution: f32,
    /// Which trials the primitives come from (as for `rollover primitives`).
    #[arg(long, value_enum, default_value_t = MemorySource::BatchStates)]
    pub memory: MemorySource,
    /// Worker threads for the realisations (each has its own copy of the body).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub jobs: u32,
    /// Random masks per transition and contribution level: each keeps as many muscles as the
    /// Fisher mask of that level, drawn uniformly, and is played from the same starts (the
    /// chance level the Fisher masks are compared with).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(0..=100))]
    pub random_masks: u32,
    /// What the kept muscles get after a primitive's window (default: the run's executor
    /// configuration). The control and the own-trial check follow the same policy.
    #[arg(long, value_enum)]
    pub after_window: Option<AfterWindowArg>,
}

/// `--after-window`: the executor's [`AfterWindow`] policies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AfterWindowArg {
    /// Every muscle at the rest command.
    Rest,
    /// The kept muscles hold the last column.
    HoldLast,
    /// The kept muscles' random walk goes on.
    Continue,
}

impl AfterWindowArg {
    /// The core's policy.
    pub fn policy(self) -> AfterWindow {
        match self {
            Self::Rest => AfterWindow::Rest,
            Self::HoldLast => AfterWindow::HoldLast,
            Self::Continue => AfterWindow::Continue,
        }
    }
}

/// Name of a policy in realize.json.
fn after_window_name(a: AfterWindow) -> &'static str {
    match a {
        AfterWindow::Rest => "rest",
        AfterWindow::HoldLast => "hold-last",
        AfterWindow::Continue => "continue",
    }
}

/// A copy of `p` whose mask keeps as many muscles, drawn uniformly without replacement
/// (partial Fisher-Yates with a SplitMix64 stream of `seed`).
fn random_mask_of(p: &Primitive<MUSCLES>, seed: u64) -> Primitive<MUSCLES> {
    let mut idx: Vec<usize> = (0..MUSCLES).collect();
    let mut rng = SplitMix64(seed);
    let n = p.kept() as usize;
    for i in 0..n.min(MUSCLES) {
        let j = i + rng.below((MUSCLES - i) as u64) as usize;
        idx.swap(i, j);
    }
    let mut mask = MuscleMask::EMPTY;
    for &i in &idx[..n.min(MUSCLES)] {
        mask.insert(i);
    }
    Primitive { mask, ..*p }
}

/// A start posture needs this many ticks in the start state before it (0.5 s: the body has
/// settled there, not passing through).
pub const START_DWELL_TICKS: usize = TICKS_PER_SECOND as usize / 2;
/// Start postures of one state are at least this far apart (4 s: twice a trial window, so
/// no two starts share the commands that shaped their posture; the side-lying states of a
/// 3000 s run then still give 20 starts).
pub const START_SPACING_TICKS: usize = 4 * TICKS_PER_SECOND as usize;
/// No start posture in the first ticks of the run (10 s), while the body settles from the
/// pose it was built in.
pub const SETTLE_TICKS: usize = 10 * TICKS_PER_SECOND as usize;
/// No start posture within this many ticks of the representative trial's departure (10 s).
pub const OWN_TRIAL_MARGIN_TICKS: u64 = 10 * TICKS_PER_SECOND as u64;
/// Stack of a worker thread: a plant plus an executor with its chain.
const WORKER_STACK_BYTES: usize = 32 << 20;

impl Counts {
    fn add(&mut self, outcome: StepOutcome) {
        self.starts += 1;
        match outcome {
            StepOutcome::Reached => self.reached += 1,
            StepOutcome::TimedOut => self.timed_out += 1,
            StepOutcome::StartTimedOut => self.start_timed_out += 1,
            StepOutcome::Faulted | StepOutcome::NotRun => self.faulted += 1,
        }
    }
    fn rate(&self) -> f64 {
        if self.starts == 0 { 0.0 } else { self.reached as f64 / self.starts as f64 }
    }
}

fn outcome_name(o: StepOutcome) -> &'static str {
    match o {
        StepOutcome::Reached => "reached",
        StepOutcome::TimedOut => "timed out",
        StepOutcome::StartTimedOut => "start timed out",
        StepOutcome::Faulted => "faulted",
        StepOutcome::NotRun => "not run",
    }
}

/// One realisation to run: a chain of primitives (or none: the control) from a start.
struct Job {
    start: usize,
    chain: Vec<Primitive<MUSCLES>>,
    record_theta: bool,
    /// Keep the body's link poses every [`POSE_EVERY_TICKS`] (for the animation).
    record_poses: bool,
    /// What the result counts for (and, for the control and the own-trial check, how it
    /// runs).
    kind: JobKind,
}

/// What a realisation measures (indices into the built transitions, their levels, the
/// chains).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum JobKind {
    /// The Fisher mask of a level.
    Level { transition: usize, level: usize },
    /// A random mask of the same size as that level's.
    Random { transition: usize, level: usize },
    /// Every muscle at the stationary mean for `ticks`, until the target label `to`.
    Control { transition: usize, to: u8, ticks: u32 },
    /// The representative from its own start: the tick index of the window's plant state, the
    /// target, and ticks to go on after the window (with the executor's after-window policy).
    Own { transition: usize, index: usize, to: u8, ticks: u32 },
    /// A chain.
    Chain { chain: usize },
}

struct JobResult {
    reports: Vec<StepReport>,
    /// Without the executor (the control, the own-trial check): the target was reached.
    reached: bool,
    theta_deg: Vec<f32>,
    /// Own-trial check: window ticks whose theta equals the recorded bits.
    own_equal_ticks: u32,
    /// Link poses ([x, y, z, qx, qy, qz, qw] per link) every [`POSE_EVERY_TICKS`].
    poses: Vec<Vec<[f32; 7]>>,
}

impl JobResult {
    /// The result of a run without the executor.
    fn held(reached: bool) -> Self {
        Self {
            reports: Vec::new(),
            reached,
            theta_deg: Vec::new(),
            own_equal_ticks: 0,
            poses: Vec::new(),
        }
    }
}

/// Consecutive ticks in the target state that count as reaching it (the executor's default
/// `target_dwell_ticks`).
const TARGET_DWELL_TICKS: u32 = 5;

/// Ticks between recorded poses of an animated realisation (0.1 s).
pub const POSE_EVERY_TICKS: usize = 5;

fn poses_of(plant: &InfantPlant) -> Vec<[f32; 7]> {
    plant
        .link_poses()
        .iter()
        .map(|p| {
            let (t, r) = (p.translation, p.rotation);
            [t[0], t[1], t[2], r[0], r[1], r[2], r[3]]
        })
        .collect()
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let wall = std::time::Instant::now();
    let explored: explore::Summary = output::read_json(&args.dir.join("summary.json"))?;
    let (age, strength) = (explored.age_months, explored.strength);
    if explored.commands != CommandKind::RandomWalk {
        bail!("{}: only random-walk runs have primitives", args.dir.display());
    }
    let run = run_memory::load(&args.dir, args.memory)?;
    let (consolidation, _) = consolidate(&run, args.chain_contribution)?;
    let states = run.states().clone();
    if consolidation.library().is_empty() {
        bail!("{}: the run yields no primitive (see rollover primitives)", args.dir.display());
    }

    // Primitives per built transition and contribution.
    struct Built {
        from: u8,
        to: u8,
        entries: Vec<u32>,
        representative_entry: Option<u32>,
        departure_tick: u64,
        /// Index into the thetas of the tick whose plant state precedes the window.
        window_index: Option<usize>,
        per_level: Vec<Primitive<MUSCLES>>,
        full: Primitive<MUSCLES>,
    }
    let config = *consolidation.config();
    let mut built = Vec::new();
    for s in consolidation.summaries() {
        let Some(map) = s.map.and_then(|i| consolidation.maps().get(i as usize)) else {
            continue;
        };
        if s.primitive.is_none() {
            continue;
        }
        let trials = run.memory.trials(s.from, s.direction, Outcome::Success);
        let rep = trials
            .get(map.representative as usize)
            .ok_or_else(|| anyhow!("{}: representative trial missing", tname(s.from, s.to)))?;
        let per_level = args
            .contribution
            .iter()
            .map(|&c| {
                Primitive::build(
                    rep,
                    &map.weights,
                    c,
                    config.convention,
                    run.header.config.drift,
                    config.rest_command,
                )
                .map_err(|e| anyhow!("{} at C = {c}: {e}", tname(s.from, s.to)))
            })
            .collect::<Result<Vec<_>>>()?;
        let full = Primitive::build(
            rep,
            &map.weights,
            1.0,
            config.convention,
            run.header.config.drift,
            config.rest_command,
        )
        .map_err(|e| anyhow!("{}: {e}", tname(s.from, s.to)))?;
        let entries: Vec<u32> =
            trials.iter().filter_map(|t| entry_ticks(&run.thetas, &states, t)).collect();
        built.push(Built {
            from: s.from,
            to: s.to,
            entries,
            representative_entry: entry_ticks(&run.thetas, &states, rep),
            departure_tick: rep.departure.tick,
            window_index: tick_of_step(&run.thetas, rep.window_start_step),
            per_level,
            full,
        });
    }

    // Chains.
    let library = consolidation.library();
    let mut chains: Vec<(String, Vec<Primitive<MUSCLES>>)> = Vec::new();
    let mut unavailable = Vec::new();
    for seq in &args.sequence {
        let labels = if seq == "longest" {
            longest_chain(library.as_slice())
        } else {
            parse_sequence("--sequence", seq, &states)?
        };
        let mut chain = Vec::new();
        for w in labels.windows(2) {
            match library.find(w[0], w[1]) {
                Some(p) => chain.push(*p),
                None => break,
            }
        }
        let name: String = labels.iter().map(|&l| label_char(l).to_string()).collect();
        if labels.len() < 2 || chain.len() + 1 != labels.len() {
            unavailable.push(format!("{seq}: no primitive for every step"));
            continue;
        }
        chains.push((name, chain));
    }

    // Start postures: choose ticks, then simulate the run again and keep the plant there.
    let mut wanted: Vec<(u8, u64)> = Vec::new(); // (label, own departure tick or 0)
    for b in &built {
        wanted.push((b.from, b.departure_tick));
    }
    for (_, chain) in &chains {
        wanted.push((chain[0].from, 0));
    }
    let own_windows: Vec<usize> = built.iter().filter_map(|b| b.window_index).collect();
    let mut start_sets: Vec<Vec<usize>> = Vec::new();
    for &(label, own) in &wanted {
        let ticks = start_ticks(&run.thetas, &states, label, own, args.starts as usize);
        if ticks.is_empty() {
            bail!("no start posture in state {} in this run", label_char(label));
        }
        start_sets.push(ticks);
    }
    let mut all_ticks: Vec<usize> =
        start_sets.iter().flatten().chain(&own_windows).copied().collect();
    all_ticks.sort_unstable();
    all_ticks.dedup();
    let body = Body::new(BodyParams { strength, ..BodyParams::at_age(age) })
        .map_err(|e| anyhow!("{e}"))?;
    let postures = resimulate(&body, &run, &all_ticks)?;
    let posture_of = |tick: usize| all_ticks.binary_search(&tick).unwrap_or(0);

    // Jobs, each tagged with what it measures (the tally reads the tags, not positions).
    let mut exec = run.header.config.executor;
    if let Some(a) = args.after_window {
        exec.after_window = a.policy();
    }
    let control_ticks = exec.start_dwell_ticks + exec.step_timeout_ticks;
    let mut jobs = Vec::new();
    for (bi, b) in built.iter().enumerate() {
        for (k, &t) in start_sets[bi].iter().enumerate() {
            for (li, p) in b.per_level.iter().enumerate() {
                let animate = k == 0 && (p.contribution - args.chain_contribution).abs() < 1e-6;
                jobs.push(Job {
                    start: posture_of(t),
                    chain: vec![*p],
                    record_theta: animate,
                    record_poses: animate,
                    kind: JobKind::Level { transition: bi, level: li },
                });
                for r in 0..args.random_masks {
                    // One mask per (transition, level, r), the same for every start.
                    let seed = ((b.from as u64) << 48)
                        ^ ((b.to as u64) << 40)
                        ^ ((li as u64) << 32)
                        ^ r as u64
                        ^ 0x5241_4E44_4D41_534B;
                    jobs.push(Job {
                        start: posture_of(t),
                        chain: vec![random_mask_of(p, seed)],
                        record_theta: false,
                        record_poses: false,
                        kind: JobKind::Random { transition: bi, level: li },
                    });
                }
            }
            jobs.push(Job {
                start: posture_of(t),
                chain: Vec::new(),
                record_theta: false,
                record_poses: false,
                kind: JobKind::Control { transition: bi, to: b.to, ticks: control_ticks },
            });
        }
    }
    for (bi, b) in built.iter().enumerate() {
        if let Some(w) = b.window_index {
            jobs.push(Job {
                start: posture_of(w),
                chain: vec![b.full],
                record_theta: false,
                record_poses: false,
                kind: JobKind::Own { transition: bi, index: w, to: b.to, ticks: control_ticks },
            });
        }
    }
    for (ci, (_, chain)) in chains.iter().enumerate() {
        for (k, &t) in start_sets[built.len() + ci].iter().enumerate() {
            jobs.push(Job {
                start: posture_of(t),
                chain: chain.clone(),
                record_theta: k < 3,
                record_poses: k == 0,
                kind: JobKind::Chain { chain: ci },
            });
        }
    }
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("realize {bar:40.cyan/blue} {pos}/{len} ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let results =
        run_jobs(&body, &postures, &states, exec, &run.thetas, &jobs, args.jobs as usize, &bar)?;
    bar.finish_and_clear();

    // Tally.
    let mut transitions = Vec::new();
    for (bi, b) in built.iter().enumerate() {
        let mut levels: Vec<Counts> = vec![Counts::default(); b.per_level.len()];
        let mut random: Vec<Counts> = vec![Counts::default(); b.per_level.len()];
        let mut to_target: Vec<Vec<u32>> = vec![Vec::new(); b.per_level.len()];
        let mut control = Counts::default();
        let mut own_replay = None;
        for (job, r) in jobs.iter().zip(&results) {
            let first = r.reports.first();
            let outcome = first.map_or(StepOutcome::NotRun, |s| s.outcome);
            match job.kind {
                JobKind::Level { transition, level } if transition == bi => {
                    levels[level].add(outcome);
                    if let (StepOutcome::Reached, Some(s)) = (outcome, first) {
                        to_target[level].push(s.play_ticks);
                    }
                }
                JobKind::Random { transition, level } if transition == bi => {
                    random[level].add(outcome)
                }
                JobKind::Control { transition, .. } if transition == bi => control
                    .add(if r.reached { StepOutcome::Reached } else { StepOutcome::TimedOut }),
                JobKind::Own { transition, .. } if transition == bi => {
                    own_replay = Some(OwnOut {
                        theta_equal_ticks: r.own_equal_ticks,
                        window_ticks: b.full.length,
                        reached: r.reached,
                    })
                }
                _ => {}
            }
        }
        transitions.push(TransitionOut {
            own_replay,
            success_entry_ticks: b.entries.clone(),
            representative_entry_ticks: b.representative_entry,
            transition: tname(b.from, b.to),
            representative_departure_tick: b.departure_tick,
            start_ticks: start_sets[bi].iter().map(|&t| t as u64).collect(),
            levels: b
                .per_level
                .iter()
                .zip(levels)
                .zip(random)
                .zip(to_target)
                .map(|(((p, counts), random_masks), mut ticks)| LevelOut {
                    contribution: output::decimal(p.contribution),
                    muscles_kept: p.kept(),
                    counts,
                    median_ticks_to_target: median(&mut ticks),
                    random_masks,
                })
                .collect(),
            control,
        });
    }
    let mut chain_out = Vec::new();
    for (ci, (name, chain)) in chains.iter().enumerate() {
        let mut runs = 0;
        let mut steps: Vec<Counts> = vec![Counts::default(); chain.len()];
        let mut complete = 0;
        let mut traces: Vec<Vec<f32>> = Vec::new();
        for (_, r) in
            jobs.iter().zip(&results).filter(|(j, _)| j.kind == JobKind::Chain { chain: ci })
        {
            runs += 1;
            for (i, s) in steps.iter_mut().enumerate() {
                s.add(r.reports.get(i).map_or(StepOutcome::NotRun, |x| x.outcome));
            }
            if r.reports.len() == chain.len()
                && r.reports.iter().all(|s| s.outcome == StepOutcome::Reached)
            {
                complete += 1;
            }
            if !r.theta_deg.is_empty() {
                traces.push(r.theta_deg.clone());
            }
        }
        let figure = format!("chain_{name}.png");
        chain_figure(&args.dir.join(&figure), name, &traces, &states)?;
        chain_out.push(ChainOut {
            sequence: name.clone(),
            contribution: output::decimal(args.chain_contribution),
            runs: runs as u32,
            complete,
            steps: chain
                .iter()
                .zip(steps)
                .enumerate()
                .map(|(i, (p, counts))| StepOut {
                    step: i as u8,
                    transition: tname(p.from, p.to),
                    counts,
                })
                .collect(),
            figure,
        });
    }
    success_figure(&args.dir.join("realize_success.png"), &transitions)?;
    let clips: Vec<Clip> = jobs
        .iter()
        .zip(&results)
        .filter(|(j, r)| j.record_poses && !r.poses.is_empty())
        .map(|(j, r)| {
            let steps: Vec<String> = j.chain.iter().map(|p| tname(p.from, p.to)).collect();
            let outcome: Vec<&str> = r.reports.iter().map(|s| outcome_name(s.outcome)).collect();
            Clip {
                title: format!(
                    "{} at {:.0} % from start tick {} ({})",
                    steps.join(" + "),
                    j.chain.first().map_or(0.0, |p| p.contribution * 100.0),
                    all_ticks.get(j.start).copied().unwrap_or(0) + 1,
                    outcome.join(", ")
                ),
                frames: r.poses.clone(),
                theta_deg: r.theta_deg.iter().step_by(POSE_EVERY_TICKS).copied().collect(),
            }
        })
        .collect();
    output::write_json(
        &args.dir.join("realize_poses.json"),
        &Poses {
            dt_s: POSE_EVERY_TICKS as f32 / TICKS_PER_SECOND as f32,
            links: body.links.iter().map(|l| l.name.clone()).collect(),
            clips,
        },
    )?;

    let summary = Summary {
        run: args.dir.display().to_string(),
        memory: args.memory.name().into(),
        after_window: after_window_name(exec.after_window).into(),
        random_masks_per_level: args.random_masks,
        stable_states: run_memory::describe(&states),
        starts_requested: args.starts,
        transitions,
        chains: chain_out,
        unavailable_chains: unavailable,
        resimulated_ticks: all_ticks.last().map_or(0, |&t| t as u64),
        wall_seconds: wall.elapsed().as_secs_f64(),
    };
    output::write_json(&args.dir.join("realize.json"), &summary)?;
    print_summary(&summary);
    println!("wrote {}", args.dir.join("realize.json").display());
    Ok(())
}

fn print_summary(s: &Summary) {
    println!(
        "after the window: {}; {} random mask(s) per level",
        s.after_window, s.random_masks_per_level
    );
    for t in &s.transitions {
        let levels: Vec<String> = t
            .levels
            .iter()
            .map(|l| {
                format!(
                    "{:.0} %: {}/{} ({} muscles; random {}/{})",
                    l.contribution * 100.0,
                    l.counts.reached,
                    l.counts.starts,
                    l.muscles_kept,
                    l.random_masks.reached,
                    l.random_masks.starts
                )
            })
            .collect();
        let own = t.own_replay.as_ref().map_or("-".to_string(), |o| {
            format!(
                "{}/{} ticks identical, {}",
                o.theta_equal_ticks,
                o.window_ticks,
                if o.reached { "reached" } else { "not reached" }
            )
        });
        println!(
            "  {:5} {}; control {}/{}; own start: {}",
            t.transition,
            levels.join(", "),
            t.control.reached,
            t.control.starts,
            own
        );
    }
    for c in &s.chains {
        let steps: Vec<String> = c
            .steps
            .iter()
            .map(|x| format!("{} {}/{}", x.transition, x.counts.reached, x.counts.starts))
            .collect();
        println!(
            "  chain {} at {:.0} %: {} of {} complete; steps {}",
            c.sequence,
            c.contribution * 100.0,
            c.complete,
            c.runs,
            steps.join(", ")
        );
    }
    for u in &s.unavailable_chains {
        println!("  chain {u}");
    }
}

fn median(v: &mut [u32]) -> Option<u32> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    Some(v[v.len() / 2])
}

/// Labels of `seq` ("C,B,C"), each a state of `states`.
/// The state labels of a chain `seq` given by command-line flag `flag` ("A,B,C"), each a
/// state of `states`.
pub(crate) fn parse_sequence(flag: &str, seq: &str, states: &StableStates) -> Result<Vec<u8>> {
    let mut labels = Vec::new();
    for part in seq.split(',') {
        let part = part.trim();
        let mut chars = part.chars();
        let label = match (chars.next(), chars.next()) {
            (Some(c), None) if c.is_ascii_uppercase() => c as u8 - b'A',
            _ => bail!("{flag} {seq}: '{part}' is not a state label (A, B, ...)"),
        };
        if states.index_of(label).is_none() {
            bail!("{flag} {seq}: this run has no state {part}");
        }
        labels.push(label);
    }
    if labels.len() < 2 || labels.len() > MAX_CHAIN_STEPS + 1 {
        bail!("{flag} {seq}: a chain needs 2 to {} states", MAX_CHAIN_STEPS + 1);
    }
    Ok(labels)
}

/// The longest chain of labels through distinct primitives (depth-first over the few
/// transitions; ties keep the first found in library order).
pub(crate) fn longest_chain(library: &[Primitive<MUSCLES>]) -> Vec<u8> {
    fn dfs(
        at: u8,
        library: &[Primitive<MUSCLES>],
        used: &mut Vec<bool>,
        path: &mut Vec<u8>,
        best: &mut Vec<u8>,
    ) {
        if path.len() > best.len() {
            *best = path.clone();
        }
        if path.len() > MAX_CHAIN_STEPS {
            return;
        }
        for (i, p) in library.iter().enumerate() {
            if !used[i] && p.from == at {
                used[i] = true;
                path.push(p.to);
                dfs(p.to, library, used, path, best);
                path.pop();
                used[i] = false;
            }
        }
    }
    let mut best = Vec::new();
    let mut starts: Vec<u8> = library.iter().map(|p| p.from).collect();
    starts.dedup();
    for s in starts {
        let mut used = vec![false; library.len()];
        let mut path = vec![s];
        dfs(s, library, &mut used, &mut path, &mut best);
    }
    best
}

/// Up to `n` ticks (index into `thetas` = tick - 1) in state `label`, spread over the run.
fn start_ticks(
    thetas: &[f32],
    states: &StableStates,
    label: u8,
    own_departure: u64,
    n: usize,
) -> Vec<usize> {
    let mut candidates = Vec::new();
    let mut dwell = 0usize;
    let mut last: Option<usize> = None;
    for (i, &th) in thetas.iter().enumerate() {
        let inside = th.is_finite() && state_of(states, th) == Some(label);
        dwell = if inside { dwell + 1 } else { 0 };
        let tick = i as u64 + 1;
        let own = own_departure > 0 && tick.abs_diff(own_departure) <= OWN_TRIAL_MARGIN_TICKS;
        if dwell >= START_DWELL_TICKS
            && i >= SETTLE_TICKS
            && !own
            && last.is_none_or(|l| i - l >= START_SPACING_TICKS)
        {
            candidates.push(i);
            last = Some(i);
        }
    }
    if candidates.len() <= n {
        return candidates;
    }
    // Evenly spaced over the candidates, so starts come from the whole run.
    (0..n).map(|k| candidates[k * candidates.len() / n]).collect()
}

/// Simulates the run again from its first tick and returns the plant's state after each of
/// `ticks` (sorted indices into the recorded thetas).
fn resimulate(body: &Body, run: &RunMemory, ticks: &[usize]) -> Result<Vec<PlantState>> {
    let Some(&last) = ticks.last() else { return Ok(Vec::new()) };
    let mut explorer = Explorer::with_controller(body, PlantConfig::default(), run.header.config)?;
    let bar = indicatif::ProgressBar::new(last as u64 + 1);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "start postures {bar:40.cyan/blue} {percent:>3}% ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut out = Vec::with_capacity(ticks.len());
    let mut next = 0;
    for i in 0..=last {
        explorer.step().map_err(|e| anyhow!("re-simulating tick {}: {e}", i + 1))?;
        let theta = explorer.controller().theta().unwrap_or(f32::NAN);
        if theta.to_bits() != run.thetas[i].to_bits() {
            bail!(
                "re-simulating the run diverged at tick {} (theta {} rad, recorded {}): the body \
                 or its build changed since the run was recorded; run explore again",
                i + 1,
                theta,
                run.thetas[i]
            );
        }
        while next < ticks.len() && ticks[next] == i {
            out.push(explorer.plant().snapshot());
            next += 1;
        }
        if i % 1000 == 0 {
            bar.set_position(i as u64);
        }
    }
    bar.finish_and_clear();
    Ok(out)
}

/// Runs every job on `jobs` threads; results in job order.
#[allow(clippy::too_many_arguments)]
fn run_jobs(
    body: &Body,
    postures: &[PlantState],
    states: &StableStates,
    exec: rollover_core::executor::ExecutorConfig,
    recorded: &[f32],
    jobs: &[Job],
    threads: usize,
    bar: &indicatif::ProgressBar,
) -> Result<Vec<JobResult>> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<JobResult>>> =
        std::sync::Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|scope| -> Result<()> {
        let mut handles = Vec::new();
        for _ in 0..threads.max(1) {
            let h = std::thread::Builder::new()
                .stack_size(WORKER_STACK_BYTES)
                .spawn_scoped(scope, || -> Result<()> {
                    let mut plant = InfantPlant::new(body, PlantConfig::default())
                        .map_err(|e| anyhow!("{e}"))?;
                    let mut executor = Box::new(Executor::<MUSCLES>::new(exec));
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(job) = jobs.get(i) else { return Ok(()) };
                        plant.restore(&postures[job.start]);
                        let r = match job.kind {
                            JobKind::Own { index, to, ticks, .. } => own_replay(
                                &mut plant,
                                states,
                                recorded,
                                job,
                                (index, to, ticks),
                                exec.after_window,
                            )?,
                            _ => realise(&mut plant, &mut executor, states, job)?,
                        };
                        if let Ok(mut v) = results.lock() {
                            v[i] = Some(r);
                        }
                        bar.inc(1);
                    }
                })
                .context("cannot start a worker thread")?;
            handles.push(h);
        }
        for h in handles {
            h.join().map_err(|_| anyhow!("a worker thread panicked"))??;
        }
        Ok(())
    })?;
    let v = results.into_inner().map_err(|_| anyhow!("a worker thread panicked"))?;
    v.into_iter().map(|r| r.ok_or_else(|| anyhow!("a realisation did not run"))).collect()
}

/// The own-trial check: the representative's commands from the plant state its window
/// started in, column by column (no waiting), compared with the recorded theta; then the
/// after-window policy's commands until the target is reached or the step would time out.
fn own_replay(
    plant: &mut InfantPlant,
    states: &StableStates,
    recorded: &[f32],
    job: &Job,
    (index, to, rest_ticks): (usize, u8, u32),
    after: AfterWindow,
) -> Result<JobResult> {
    let primitive =
        job.chain.first().ok_or_else(|| anyhow!("own-trial check without a primitive"))?;
    let mut player = primitive.player_with(after).map_err(|e| anyhow!("{e}"))?;
    let mut out = [0.0f32; MUSCLES];
    let mut equal = 0;
    let mut c = 0;
    let mut arrival = Arrival { states, to, dwell: 0 };
    let mut reached = false;
    while player.next(&mut out) {
        plant.tick(&out).map_err(|e| anyhow!("own-trial check: {e}"))?;
        let theta = head_direction(plant.gravity_head()).unwrap_or(f32::NAN);
        // The plant state after `index` + 1 + c ticks is what the controller sees at
        // recorded index `index` + 2 + c.
        if recorded.get(index + 2 + c).map(|r| r.to_bits()) == Some(theta.to_bits()) {
            equal += 1;
        }
        c += 1;
        reached |= arrival.observe(plant);
    }
    // After the window: the policy's commands (`next` keeps writing them).
    for _ in 0..if reached { 0 } else { rest_ticks } {
        player.next(&mut out);
        plant.tick(&out).map_err(|e| anyhow!("own-trial check: {e}"))?;
        if arrival.observe(plant) {
            reached = true;
            break;
        }
    }
    Ok(JobResult { own_equal_ticks: equal, ..JobResult::held(reached) })
}

/// Consecutive ticks of the plant in a target state; it has arrived after
/// [`TARGET_DWELL_TICKS`] of them.
struct Arrival<'a> {
    states: &'a StableStates,
    to: u8,
    dwell: u32,
}

impl Arrival<'_> {
    /// Counts the plant's current state; true once it has arrived.
    fn observe(&mut self, plant: &InfantPlant) -> bool {
        let here = head_direction(plant.gravity_head()).ok().and_then(|t| state_of(self.states, t));
        self.dwell = if here == Some(self.to) { self.dwell + 1 } else { 0 };
        self.dwell >= TARGET_DWELL_TICKS
    }

    /// Every muscle at `command` for up to `ticks`, until the plant has arrived.
    fn hold(&mut self, plant: &mut InfantPlant, command: f32, ticks: u32) -> Result<bool> {
        let held = [command; MUSCLES];
        for _ in 0..ticks {
            plant.tick(&held).map_err(|e| anyhow!("realisation: {e}"))?;
            if self.observe(plant) {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// The label of the stable state whose region holds theta (radians).
fn state_of(states: &StableStates, theta: f32) -> Option<u8> {
    states.classify(theta).and_then(|k| states.get(k)).map(|s| s.label)
}

/// Ticks from a trial's departure to the first tick theta is in its target region.
fn entry_ticks(
    thetas: &[f32],
    states: &StableStates,
    trial: &rollover_core::memory::Trial<MUSCLES>,
) -> Option<u32> {
    let d = trial.departure;
    let first = usize::try_from(d.tick).ok()?.checked_sub(1)?;
    thetas
        .get(first..)?
        .iter()
        .position(|&th| th.is_finite() && state_of(states, th) == Some(d.to))
        .map(|k| k as u32)
}

/// The index into the recorded thetas of the tick before generator step `step` ran (the
/// generator steps once per good exploration tick; rejected frames are NaN).
fn tick_of_step(thetas: &[f32], step: u64) -> Option<usize> {
    let mut good = 0u64;
    for (i, th) in thetas.iter().enumerate() {
        if th.is_finite() {
            if good == step {
                return i.checked_sub(1);
            }
            good += 1;
        }
    }
    None
}

/// One realisation from the plant's current state.
fn realise(
    plant: &mut InfantPlant,
    executor: &mut Executor<MUSCLES>,
    states: &StableStates,
    job: &Job,
) -> Result<JobResult> {
    let theta_deg = |plant: &InfantPlant| {
        head_direction(plant.gravity_head()).map_or(f32::NAN, |t| t.to_degrees())
    };
    let mut thetas = Vec::new();
    if let JobKind::Control { to, ticks, .. } = job.kind {
        let mut arrival = Arrival { states, to, dwell: 0 };
        return Ok(JobResult::held(arrival.hold(plant, STATIONARY_MEAN_COMMAND, ticks)?));
    }
    executor.start(&job.chain).map_err(|e| anyhow!("{e}"))?;
    let mut out = [0.0f32; MUSCLES];
    let mut reports = Vec::new();
    let mut poses = Vec::new();
    // Bounded: every step waits and plays for at most its timeouts.
    while !executor.is_finished() {
        let sensed = Sensed::from_theta(states, head_direction(plant.gravity_head()).ok());
        if let Some(r) = executor.tick(sensed, &mut out) {
            reports.push(r);
        }
        if job.record_theta {
            thetas.push(theta_deg(plant));
        }
        if job.record_poses && thetas.len() % POSE_EVERY_TICKS == 1 {
            poses.push(poses_of(plant));
        }
        plant.tick(&out).map_err(|e| anyhow!("realisation: {e}"))?;
    }
    Ok(JobResult { reports, theta_deg: thetas, poses, ..JobResult::held(false) })
}

/// Fig. 15-16: theta over time while chaining, the stable regions as yellow bands.
fn chain_figure(path: &Path, name: &str, traces: &[Vec<f32>], states: &StableStates) -> Result<()> {
    let mut pieces: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
    let mut t_max = 1.0f64;
    for (k, tr) in traces.iter().enumerate() {
        let mut cur: Vec<(f64, f64)> = Vec::new();
        let mut prev = f32::NAN;
        for (i, &d) in tr.iter().enumerate() {
            let t = i as f64 / TICKS_PER_SECOND as f64;
            t_max = t_max.max(t);
            // Split the line where theta wraps across 0 / 360 degrees.
            if !d.is_finite() || (prev.is_finite() && (d - prev).abs() > 180.0) {
                if cur.len() > 1 {
                    pieces.push((k, std::mem::take(&mut cur)));
                }
                cur.clear();
            }
            if d.is_finite() {
                cur.push((t, d as f64));
            }
            prev = d;
        }
        if cur.len() > 1 {
            pieces.push((k, cur));
        }
    }
    let labels: Vec<String> = (0..traces.len()).map(|k| format!("start {}", k + 1)).collect();
    let mut labelled = vec![false; traces.len()];
    let series: Vec<Series<'_>> = pieces
        .iter()
        .map(|(k, points)| {
            let first = !std::mem::replace(&mut labelled[*k], true);
            Series {
                label: if first { &labels[*k] } else { "" },
                points,
                color: figures::PALETTE[*k % figures::PALETTE.len()],
            }
        })
        .collect();
    let names: Vec<String> =
        states.states().iter().map(|s| label_char(s.label).to_string()).collect();
    let bands: Vec<Band<'_>> = states
        .states()
        .iter()
        .zip(&names)
        .map(|(s, n)| Band {
            x: (s.lower_rad.to_degrees() as f64, s.upper_rad.to_degrees() as f64),
            label: n,
        })
        .collect();
    figures::line_chart_y_bands(
        path,
        &format!("Head direction while chaining {name} (Fig. 15-16)"),
        "time [s]",
        "head direction theta [deg]",
        (0.0, t_max),
        (0.0, 360.0),
        &series,
        &bands,
    )
}

/// Success rate against contribution per transition, the control as its own point at 0.
fn success_figure(path: &Path, transitions: &[TransitionOut]) -> Result<()> {
    let curves: Vec<(String, Vec<(f64, f64)>)> = transitions
        .iter()
        .map(|t| {
            let mut pts = vec![(0.0, t.control.rate() * 100.0)];
            pts.extend(t.levels.iter().map(|l| (l.contribution * 100.0, l.counts.rate() * 100.0)));
            (t.transition.clone(), pts)
        })
        .collect();
    let series = figures::labelled_series(&curves);
    figures::line_chart(
        path,
        "Primitives realised against contribution (0 = control: all muscles at the mean)",
        "accumulated contribution C [%]",
        "starts reaching the target [%]",
        (0.0, 100.0),
        (0.0, 100.0),
        &series,
        &[],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollover_core::learning::LearningConfig;
    use rollover_core::memory::Direction;
    use rollover_core::states::Region;

    fn states() -> StableStates {
        let r = |peak: f32, half: f32| Region {
            peak_rad: peak.to_radians(),
            lower_rad: (peak - half).to_radians(),
            upper_rad: (peak + half).to_radians(),
            weight: 0.25,
        };
        let mut s = StableStates::new(&LearningConfig::default());
        s.set_regions(&[r(80.0, 5.0), r(180.0, 5.0), r(280.0, 10.0)]).unwrap();
        s
    }

    fn primitive(from: u8, to: u8) -> Primitive<MUSCLES> {
        Primitive { from, to, direction: Direction::Next, ..Primitive::EMPTY }
    }

    #[test]
    fn sequences_are_labels_of_this_runs_states() {
        let s = states();
        assert_eq!(parse_sequence("--sequence", "C,B,C", &s).unwrap(), vec![2, 1, 2]);
        assert_eq!(parse_sequence("--sequence", " A , B ", &s).unwrap(), vec![0, 1]);
        for bad in ["C", "C,D", "c,b", "C,,B", "CB,C"] {
            let e = parse_sequence("--sequence", bad, &s).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--sequence {bad}:")), "{bad}: {e}");
        }
    }

    #[test]
    fn a_random_mask_keeps_as_many_muscles_and_depends_only_on_its_seed() {
        let mut p = primitive(0, 1);
        p.mask = MuscleMask::EMPTY;
        for i in (0..MUSCLES).step_by(3) {
            p.mask.insert(i);
        }
        let a = random_mask_of(&p, 7);
        assert_eq!(a.mask.count(), p.mask.count());
        assert_eq!(a.mask, random_mask_of(&p, 7).mask);
        assert_ne!(a.mask, random_mask_of(&p, 8).mask);
        assert_ne!(a.mask, p.mask);
        // Everything but the mask is the primitive's.
        assert_eq!(Primitive { mask: p.mask, ..a }, p);
        // Every muscle is drawn about equally often over many seeds (chance, not a subset).
        let mut hits = [0u32; MUSCLES];
        for seed in 0..2000 {
            let r = random_mask_of(&p, seed);
            for (i, h) in hits.iter_mut().enumerate() {
                *h += r.mask.contains(i) as u32;
            }
        }
        let expect = 2000.0 * p.mask.count() as f64 / MUSCLES as f64;
        for h in hits {
            assert!((h as f64 - expect).abs() < 0.25 * expect, "{h} vs {expect}");
        }
    }

    #[test]
    fn the_longest_chain_uses_each_primitive_once() {
        // A<->B, B<->C, and C->A: the longest path through distinct edges has 5 of them.
        let lib =
            [primitive(0, 1), primitive(1, 0), primitive(1, 2), primitive(2, 1), primitive(2, 0)];
        let chain = longest_chain(&lib);
        assert_eq!(chain.len(), 6, "{chain:?}");
        let mut edges: Vec<(u8, u8)> = chain.windows(2).map(|w| (w[0], w[1])).collect();
        edges.sort_unstable();
        edges.dedup();
        assert_eq!(edges.len(), 5, "{chain:?}");
        assert!(edges.iter().all(|&(a, b)| lib.iter().any(|p| (p.from, p.to) == (a, b))));
        assert!(longest_chain(&[]).is_empty());
    }

    #[test]
    fn start_postures_dwell_spread_out_and_avoid_the_own_trial() {
        // 600 s in B (180 deg) with a 2 s excursion every 100 s.
        let n = 600 * TICKS_PER_SECOND as usize;
        let thetas: Vec<f32> = (0..n)
            .map(|i| if i % 5000 < 100 { 230f32.to_radians() } else { 180f32.to_radians() })
            .collect();
        let s = states();
        let own = 20_000u64;
        let ticks = start_ticks(&thetas, &s, 1, own, 20);
        assert_eq!(ticks.len(), 20);
        for w in ticks.windows(2) {
            assert!(w[1] - w[0] >= START_SPACING_TICKS, "{w:?}");
        }
        for &t in &ticks {
            assert!(t >= SETTLE_TICKS, "{t}");
            assert!((t as u64 + 1).abs_diff(own) > OWN_TRIAL_MARGIN_TICKS, "{t}");
            // A whole second in B before it.
            assert!(t + 1 >= START_DWELL_TICKS);
            assert!(thetas[t + 1 - START_DWELL_TICKS..=t].iter().all(|&x| x == thetas[t]));
        }
        assert!(ticks.last().copied().unwrap_or(0) > n / 2, "starts come from the whole run");
        assert!(start_ticks(&thetas, &s, 0, 0, 20).is_empty(), "never in A");
    }

    #[test]
    fn generator_steps_skip_rejected_frames() {
        let thetas = [0.1, f32::NAN, 0.2, 0.3, f32::NAN, 0.4];
        // Steps run on the good ticks 0, 2, 3, 5.
        assert_eq!(tick_of_step(&thetas, 0), None);
        assert_eq!(tick_of_step(&thetas, 1), Some(1));
        assert_eq!(tick_of_step(&thetas, 2), Some(2));
        assert_eq!(tick_of_step(&thetas, 3), Some(4));
        assert_eq!(tick_of_step(&thetas, 4), None);
    }
    /// The whole path a primitive takes, end to end on a real run: a trial the memory stored,
    /// regenerated from its snapshot, played in a fresh plant restored to the state its window
    /// started in, gives the recorded theta of every tick of the window, bit for bit.
    #[test]
    fn a_stored_trial_replays_its_recorded_theta_from_its_own_start() {
        use crate::engine::CommandKind;
        use crate::experiments::explore;
        let dir = std::env::temp_dir().join(format!("rollover-realize-{}", std::process::id()));
        explore::run(&explore::Args {
            age_months: 5.0,
            seconds: 60.0,
            seed: 1,
            commands: CommandKind::RandomWalk,
            out: dir.clone(),
            strength: 1.0,
            quiet: true,
            explore_seconds: None,
            then_execute: None,
        })
        .unwrap();
        let run = run_memory::load(&dir, MemorySource::BatchStates).unwrap();
        let mut trial = None;
        for from in 0..run.states().len() as u8 {
            for d in [Direction::Next, Direction::Prev] {
                for o in [Outcome::Success, Outcome::Failure] {
                    trial = trial.or(run.memory.trials(from, d, o).first().copied());
                }
            }
        }
        let trial = trial.expect("the 60 s run stores at least one trial");
        let p = Primitive::build(
            &trial,
            &[1.0; MUSCLES],
            1.0,
            run.header.config.consolidation.convention,
            run.header.config.drift,
            STATIONARY_MEAN_COMMAND,
        )
        .unwrap();
        let index = tick_of_step(&run.thetas, trial.window_start_step).unwrap();
        let body = Body::new(BodyParams::at_age(5.0)).unwrap();
        let postures = resimulate(&body, &run, &[index]).unwrap();
        let mut plant = InfantPlant::new(&body, PlantConfig::default()).unwrap();
        plant.restore(&postures[0]);
        let job = Job {
            start: 0,
            chain: vec![p],
            record_theta: false,
            record_poses: false,
            kind: JobKind::Own { transition: 0, index, to: trial.departure.to, ticks: 0 },
        };
        let r = own_replay(
            &mut plant,
            run.states(),
            &run.thetas,
            &job,
            (index, trial.departure.to, 0),
            AfterWindow::HoldLast,
        )
        .unwrap();
        assert_eq!(r.own_equal_ticks, p.length as u32);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
