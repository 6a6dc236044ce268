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
//!    [`OWN_TRIAL_MARGIN_TICKS`] of the representative trial's own departure ([`crate::starts`]). The exploration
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
//!
//! It runs in stages ([`run`]): the primitives and chains are built, the start postures
//! chosen and reached by simulating the run again; every realisation becomes a job tagged
//! with what it measures (a level's primitive, a random mask, the control, the own-trial
//! check or a chain, and from which start); the jobs run on a [`crate::pool::Pool`], one
//! [`crate::realisation::Player`] per worker; each outcome is counted where its tag says;
//! then the files are written.

use crate::body::Body;
use crate::chain;
use crate::cli::parse_contribution;
use crate::engine::SplitMix64;
use crate::experiments::primitives::{PrimitiveChoice, consolidate};
use crate::figures::{self, Band, Series};
use crate::output;
use crate::output::transition_name as tname;
use crate::pool::Pool;
use crate::progress::{self, Count};
use crate::realisation::{Outcome, OwnTrial, POSE_EVERY_TICKS, Play, Player, Realisation, Scene};
use crate::results::realize::{
    ChainOut, Clip, Counts, LevelOut, OwnOut, Poses, StepOut, Summary, TransitionOut,
};
use crate::run_memory::{self, MemorySource, RunMemory};
use crate::starts::{self, entry_ticks, resimulate, tick_of_step};
use anyhow::{Result, anyhow, bail};
use rollover_core::MUSCLES;
use rollover_core::config::TICKS_PER_SECOND;
use rollover_core::consolidate::Consolidation;
use rollover_core::executor::{ExecutorConfig, StepOutcome, StepReport};
use rollover_core::memory::Outcome as TrialOutcome;
use rollover_core::primitive::{AfterWindow, MuscleMask, Primitive};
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
    /// Worker threads for the realisations, each with its own copy of the body (default:
    /// every core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub jobs: Option<u32>,
    /// Random masks per transition and contribution level: each keeps as many muscles as the
    /// Fisher mask of that level, drawn uniformly, and is played from the same starts (the
    /// chance level the Fisher masks are compared with).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(0..=100))]
    pub random_masks: u32,
    /// What the kept muscles get after a primitive's window (default: the run's executor
    /// configuration). The control and the own-trial check follow the same policy.
    #[arg(long, value_enum)]
    pub after_window: Option<AfterWindowArg>,
    /// The primitives' length and representative (default: the run's configuration).
    #[command(flatten)]
    pub choice: PrimitiveChoice,
    /// Ticks a step may play before it times out (default: the run's executor
    /// configuration).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub step_timeout_ticks: Option<u32>,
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

/// A built transition: its representative trial's primitive at each contribution level, and
/// what realize.json reports of it from the recorded run.
struct Built {
    from: u8,
    to: u8,
    /// Every stored success's entry into the target region, ticks after its departure.
    entries: Vec<u32>,
    representative_entry: Option<u32>,
    departure_tick: u64,
    /// Index into the thetas of the tick whose plant state precedes the window.
    window_index: Option<usize>,
    per_level: Vec<Primitive<MUSCLES>>,
    /// At full contribution (the own-trial check).
    full: Primitive<MUSCLES>,
}

/// A chain to play: its name (its labels, `CBC`) and its primitives.
struct ChainToPlay {
    name: String,
    steps: Vec<Primitive<MUSCLES>>,
}

/// The start postures: the ticks chosen per built transition and per chain (indices into the
/// recorded thetas), and every tick whose plant state is kept (sorted, with the own trials'
/// window starts).
struct Starts {
    transitions: Vec<Vec<usize>>,
    chains: Vec<Vec<usize>>,
    ticks: Vec<usize>,
}

impl Starts {
    /// The index of `tick`'s plant state among the kept ones.
    fn posture(&self, tick: usize) -> usize {
        self.ticks.binary_search(&tick).unwrap_or(0)
    }
}

/// What a realisation measures: its outcome is gathered by this identity. `transition`
/// indexes the built transitions, `level` their contribution levels, `chain` the chains,
/// `start` the start postures of the transition or chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum JobId {
    /// The primitive of a level (its Fisher mask).
    Level { transition: usize, level: usize, start: usize },
    /// Random mask `mask` of the size of a level's.
    Random { transition: usize, level: usize, mask: u32, start: usize },
    /// Every muscle at the stationary mean, for as long as a step may play.
    Control { transition: usize, start: usize },
    /// The representative from its own start.
    OwnTrial { transition: usize },
    /// A chain.
    Chain { chain: usize, start: usize },
}

/// A realisation and what it measures.
struct Job {
    id: JobId,
    realisation: Realisation,
}

/// The outcomes of one built transition.
struct TransitionTally {
    levels: Vec<Counts>,
    random: Vec<Counts>,
    /// Per level, ticks from the start of playing to the target of the reached starts.
    to_target: Vec<Vec<u32>>,
    control: Counts,
    own: Option<OwnOut>,
}

/// The outcomes of one chain.
struct ChainTally {
    runs: u32,
    steps: Vec<Counts>,
    complete: u32,
    /// (start, theta per tick in deg) of the starts that recorded theta.
    traces: Vec<(usize, Vec<f32>)>,
}

/// Everything the result files report, gathered by identity.
struct Gathered {
    transitions: Vec<TransitionOut>,
    chains: Vec<ChainOut>,
    /// Per chain, the recorded theta traces (deg per tick) in start order.
    traces: Vec<Vec<Vec<f32>>>,
    clips: Vec<Clip>,
}

/// How a realisation by the executor ended: its first step's outcome.
fn first_outcome(reports: &[StepReport]) -> StepOutcome {
    reports.first().map_or(StepOutcome::NotRun, |s| s.outcome)
}

/// Runs the command: builds the primitives and the chains, chooses the start postures and
/// simulates the run again to reach them, builds the jobs, runs them, gathers their outcomes
/// by what they measure, writes.
pub fn run(args: &Args) -> Result<()> {
    let wall = std::time::Instant::now();
    let starts::Recorded { run, body, .. } =
        starts::open_recorded(&args.dir, args.memory, "primitives")?;
    let (consolidation, _) = consolidate(&run, args.chain_contribution, &args.choice)?;
    let states = run.states().clone();
    if consolidation.library().is_empty() {
        bail!("{}: the run yields no primitive (see rollover primitives)", args.dir.display());
    }

    let built = build_transitions(args, &run, &consolidation, &states)?;
    let (chains, unavailable) = chains_to_play(args, &consolidation, &states)?;
    let starts = choose_starts(args, &run.thetas, &states, &built, &chains)?;
    let postures = resimulate(&body, &run, &starts.ticks)?;
    let mut exec = run.header.config.executor;
    if let Some(a) = args.after_window {
        exec.after_window = a.policy();
    }
    if let Some(t) = args.step_timeout_ticks {
        exec.step_timeout_ticks = t;
    }
    let jobs = build_jobs(args, &built, &chains, &starts, exec);
    let scene = Scene { postures: &postures, states: &states, recorded: &run.thetas, exec };
    let workers = args.jobs.map_or_else(crate::pool::default_workers, |j| j as usize);
    let outcomes = run_jobs(&body, &scene, &jobs, workers)?;
    let gathered = gather(args, &built, &chains, &starts, outcomes)?;

    for (c, traces) in chains.iter().zip(&gathered.traces) {
        let path = args.dir.join(format!("chain_{}.png", c.name));
        chain_figure(&path, &c.name, traces, &states)?;
    }
    success_figure(&args.dir.join("realize_success.png"), &gathered.transitions)?;
    output::write_json(
        &args.dir.join("realize_poses.json"),
        &Poses {
            dt_s: POSE_EVERY_TICKS as f32 / TICKS_PER_SECOND as f32,
            links: body.links.iter().map(|l| l.name.clone()).collect(),
            clips: gathered.clips,
        },
    )?;
    let summary = Summary {
        run: args.dir.display().to_string(),
        memory: args.memory.name().into(),
        after_window: after_window_name(exec.after_window).into(),
        random_masks_per_level: args.random_masks,
        stable_states: run_memory::describe(&states),
        starts_requested: args.starts,
        transitions: gathered.transitions,
        chains: gathered.chains,
        unavailable_chains: unavailable,
        resimulated_ticks: starts.ticks.last().map_or(0, |&t| t as u64),
        wall_seconds: wall.elapsed().as_secs_f64(),
    };
    output::write_json(&args.dir.join("realize.json"), &summary)?;
    print_summary(&summary);
    println!("wrote {}", args.dir.join("realize.json").display());
    Ok(())
}

/// The primitive of every built transition's representative at each contribution level.
fn build_transitions(
    args: &Args,
    run: &RunMemory,
    consolidation: &Consolidation<MUSCLES>,
    states: &StableStates,
) -> Result<Vec<Built>> {
    let config = *consolidation.config();
    let mut built = Vec::new();
    for s in consolidation.summaries() {
        let Some(map) = s.map.and_then(|i| consolidation.maps().get(i as usize)) else {
            continue;
        };
        if s.primitive.is_none() {
            continue;
        }
        let trials = run.memory.trials(s.from, s.direction, TrialOutcome::Success);
        let rep = trials
            .get(map.representative as usize)
            .ok_or_else(|| anyhow!("{}: representative trial missing", tname(s.from, s.to)))?;
        let at = |c: f32| {
            Primitive::build(
                rep,
                &map.weights,
                c,
                config.convention,
                run.header.config.drift,
                config.rest_command,
                config.primitive_ticks,
            )
        };
        let per_level = args
            .contribution
            .iter()
            .map(|&c| at(c).map_err(|e| anyhow!("{} at C = {c}: {e}", tname(s.from, s.to))))
            .collect::<Result<Vec<_>>>()?;
        let full = at(1.0).map_err(|e| anyhow!("{}: {e}", tname(s.from, s.to)))?;
        let entries: Vec<u32> =
            trials.iter().filter_map(|t| entry_ticks(&run.thetas, states, t)).collect();
        built.push(Built {
            from: s.from,
            to: s.to,
            entries,
            representative_entry: entry_ticks(&run.thetas, states, rep),
            departure_tick: rep.departure.tick,
            window_index: tick_of_step(&run.thetas, rep.window_start_step),
            per_level,
            full,
        });
    }
    Ok(built)
}

/// The chains of `--sequence` the library has a primitive for at every step, and a line for
/// each one it has not.
fn chains_to_play(
    args: &Args,
    consolidation: &Consolidation<MUSCLES>,
    states: &StableStates,
) -> Result<(Vec<ChainToPlay>, Vec<String>)> {
    let library = consolidation.library();
    let mut chains = Vec::new();
    let mut unavailable = Vec::new();
    for seq in &args.sequence {
        let labels = chain::labels(
            "--sequence",
            seq,
            &chain::transitions(library.as_slice()),
            states.states(),
        )?;
        let mut steps = Vec::new();
        for w in labels.windows(2) {
            match library.find(w[0], w[1]) {
                Some(p) => steps.push(*p),
                None => break,
            }
        }
        let name: String = labels.iter().map(|&l| label_char(l).to_string()).collect();
        if labels.len() < 2 || steps.len() + 1 != labels.len() {
            unavailable.push(format!("{seq}: no primitive for every step"));
            continue;
        }
        chains.push(ChainToPlay { name, steps });
    }
    Ok((chains, unavailable))
}

/// The start postures of every built transition (in its start state, away from its own
/// trial) and of every chain (in its first state).
fn choose_starts(
    args: &Args,
    thetas: &[f32],
    states: &StableStates,
    built: &[Built],
    chains: &[ChainToPlay],
) -> Result<Starts> {
    // (label, own departure tick or 0)
    let wanted = built
        .iter()
        .map(|b| (b.from, b.departure_tick))
        .chain(chains.iter().map(|c| (c.steps[0].from, 0)));
    let mut sets: Vec<Vec<usize>> = Vec::new();
    for (label, own) in wanted {
        let ticks = starts::start_ticks(thetas, states, label, &[own], args.starts as usize);
        if ticks.is_empty() {
            bail!("no start posture in state {} in this run", label_char(label));
        }
        sets.push(ticks);
    }
    let own_windows = built.iter().filter_map(|b| b.window_index);
    let mut ticks: Vec<usize> = sets.iter().flatten().copied().chain(own_windows).collect();
    ticks.sort_unstable();
    ticks.dedup();
    let chain_sets = sets.split_off(built.len());
    Ok(Starts { transitions: sets, chains: chain_sets, ticks })
}

/// Every realisation, each tagged with what it measures: per transition and start each
/// level's primitive, its random masks and the control; each own-trial check; each chain
/// from each of its starts.
fn build_jobs(
    args: &Args,
    built: &[Built],
    chains: &[ChainToPlay],
    starts: &Starts,
    exec: ExecutorConfig,
) -> Vec<Job> {
    let control_ticks = exec.start_dwell_ticks + exec.step_timeout_ticks;
    let mut jobs = Vec::new();
    let mut push = |id, posture, play, record_theta, record_poses| {
        let realisation = Realisation { posture, play, record_theta, record_poses };
        jobs.push(Job { id, realisation });
    };
    for (transition, b) in built.iter().enumerate() {
        for (start, &tick) in starts.transitions[transition].iter().enumerate() {
            let posture = starts.posture(tick);
            for (level, p) in b.per_level.iter().enumerate() {
                let animate = start == 0 && (p.contribution - args.chain_contribution).abs() < 1e-6;
                let id = JobId::Level { transition, level, start };
                push(id, posture, Play::Execute(vec![*p]), animate, animate);
                for mask in 0..args.random_masks {
                    let id = JobId::Random { transition, level, mask, start };
                    let random = random_mask_of(p, random_mask_seed(b, level, mask));
                    push(id, posture, Play::Execute(vec![random]), false, false);
                }
            }
            let hold = Play::Hold { to: b.to, ticks: control_ticks };
            push(JobId::Control { transition, start }, posture, hold, false, false);
        }
    }
    for (transition, b) in built.iter().enumerate() {
        if let Some(index) = b.window_index {
            let own = OwnTrial { primitive: b.full, index, to: b.to, ticks: control_ticks };
            let posture = starts.posture(index);
            push(
                JobId::OwnTrial { transition },
                posture,
                Play::Replay(Box::new(own)),
                false,
                false,
            );
        }
    }
    for (chain, c) in chains.iter().enumerate() {
        for (start, &tick) in starts.chains[chain].iter().enumerate() {
            let (id, play) = (JobId::Chain { chain, start }, Play::Execute(c.steps.clone()));
            push(id, starts.posture(tick), play, start < 3, start == 0);
        }
    }
    jobs
}

/// The seed of random mask `mask` of a level: one mask per (transition, level, mask), the
/// same for every start.
fn random_mask_seed(b: &Built, level: usize, mask: u32) -> u64 {
    ((b.from as u64) << 48)
        ^ ((b.to as u64) << 40)
        ^ ((level as u64) << 32)
        ^ mask as u64
        ^ 0x5241_4E44_4D41_534B
}

/// Runs every job on `workers` threads, each with its own copy of the body; returns each
/// job's identity with its outcome.
fn run_jobs(
    body: &Body,
    scene: &Scene<'_>,
    jobs: &[Job],
    workers: usize,
) -> Result<Vec<(JobId, Outcome)>> {
    let bar = progress::bar(jobs.len() as u64, "realize", Count::Steps);
    let pool = Pool { workers, stack_bytes: Some(WORKER_STACK_BYTES) };
    let outcomes = pool.run(
        jobs,
        || Player::new(body, scene.exec),
        |player, job| {
            let outcome = player.play(&job.realisation, scene)?;
            bar.inc(1);
            Ok((job.id, outcome))
        },
    )?;
    bar.finish_and_clear();
    Ok(outcomes)
}

/// Each outcome counted where its identity says, then the result records.
fn gather(
    args: &Args,
    built: &[Built],
    chains: &[ChainToPlay],
    starts: &Starts,
    outcomes: Vec<(JobId, Outcome)>,
) -> Result<Gathered> {
    let mut transitions: Vec<TransitionTally> =
        built.iter().map(|b| TransitionTally::new(b.per_level.len())).collect();
    let mut chain_tallies: Vec<ChainTally> =
        chains.iter().map(|c| ChainTally::new(c.steps.len())).collect();
    let mut clips: Vec<(JobId, Clip)> = Vec::new();
    for (id, outcome) in outcomes {
        match (id, outcome) {
            (
                JobId::Level { transition, level, start },
                Outcome::Executed { reports, theta_deg, poses },
            ) => {
                transitions[transition].level(level, &reports);
                if !poses.is_empty() {
                    let played = &built[transition].per_level[level..=level];
                    let tick = starts.transitions[transition][start];
                    clips.push((id, clip(played, tick, &reports, poses, &theta_deg)));
                }
            }
            (JobId::Random { transition, level, .. }, Outcome::Executed { reports, .. }) => {
                transitions[transition].random[level].add(first_outcome(&reports));
            }
            (JobId::Control { transition, .. }, Outcome::Held { reached }) => {
                let outcome = if reached { StepOutcome::Reached } else { StepOutcome::TimedOut };
                transitions[transition].control.add(outcome);
            }
            (JobId::OwnTrial { transition }, Outcome::Replayed { equal_ticks, reached }) => {
                let window_ticks = built[transition].full.length;
                transitions[transition].own =
                    Some(OwnOut { theta_equal_ticks: equal_ticks, window_ticks, reached });
            }
            (JobId::Chain { chain, start }, Outcome::Executed { reports, theta_deg, poses }) => {
                let played = &chains[chain].steps;
                if !poses.is_empty() {
                    let tick = starts.chains[chain][start];
                    clips.push((id, clip(played, tick, &reports, poses, &theta_deg)));
                }
                chain_tallies[chain].add(start, played.len(), &reports, theta_deg);
            }
            (id, _) => bail!("realisation {id:?} gave the outcome of another kind"),
        }
    }
    // The animation's clips: the transitions' in order, then the chains'.
    clips.sort_by_key(|(id, _)| *id);
    let mut traces = Vec::new();
    let mut chain_out = Vec::new();
    for (c, mut tally) in chains.iter().zip(chain_tallies) {
        tally.traces.sort_by_key(|(start, _)| *start);
        traces.push(std::mem::take(&mut tally.traces).into_iter().map(|(_, t)| t).collect());
        chain_out.push(tally.record(c, args.chain_contribution));
    }
    Ok(Gathered {
        transitions: built
            .iter()
            .zip(transitions)
            .zip(&starts.transitions)
            .map(|((b, tally), ticks)| tally.record(b, ticks))
            .collect(),
        chains: chain_out,
        traces,
        clips: clips.into_iter().map(|(_, c)| c).collect(),
    })
}

impl TransitionTally {
    fn new(levels: usize) -> Self {
        Self {
            levels: vec![Counts::default(); levels],
            random: vec![Counts::default(); levels],
            to_target: vec![Vec::new(); levels],
            control: Counts::default(),
            own: None,
        }
    }

    /// Counts a level's realisation.
    fn level(&mut self, level: usize, reports: &[StepReport]) {
        let outcome = first_outcome(reports);
        self.levels[level].add(outcome);
        if let (StepOutcome::Reached, Some(s)) = (outcome, reports.first()) {
            self.to_target[level].push(s.play_ticks);
        }
    }

    /// realize.json's record of transition `b` with start postures `ticks`.
    fn record(self, b: &Built, ticks: &[usize]) -> TransitionOut {
        let levels = b
            .per_level
            .iter()
            .zip(self.levels)
            .zip(self.random)
            .zip(self.to_target)
            .map(|(((p, counts), random_masks), mut ticks)| LevelOut {
                contribution: output::decimal(p.contribution),
                muscles_kept: p.kept(),
                counts,
                median_ticks_to_target: median(&mut ticks),
                random_masks,
            })
            .collect();
        TransitionOut {
            transition: tname(b.from, b.to),
            representative_departure_tick: b.departure_tick,
            start_ticks: ticks.iter().map(|&t| t as u64).collect(),
            levels,
            control: self.control,
            own_replay: self.own,
            success_entry_ticks: b.entries.clone(),
            representative_entry_ticks: b.representative_entry,
        }
    }
}

impl ChainTally {
    fn new(steps: usize) -> Self {
        Self { runs: 0, steps: vec![Counts::default(); steps], complete: 0, traces: Vec::new() }
    }

    /// Counts a run of a chain of `len` steps from start `start`.
    fn add(&mut self, start: usize, len: usize, reports: &[StepReport], theta_deg: Vec<f32>) {
        self.runs += 1;
        for (i, s) in self.steps.iter_mut().enumerate() {
            s.add(reports.get(i).map_or(StepOutcome::NotRun, |x| x.outcome));
        }
        if reports.len() == len && reports.iter().all(|s| s.outcome == StepOutcome::Reached) {
            self.complete += 1;
        }
        if !theta_deg.is_empty() {
            self.traces.push((start, theta_deg));
        }
    }

    /// realize.json's record of chain `c`, played at `contribution`.
    fn record(self, c: &ChainToPlay, contribution: f32) -> ChainOut {
        ChainOut {
            sequence: c.name.clone(),
            contribution: output::decimal(contribution),
            runs: self.runs,
            complete: self.complete,
            steps: c
                .steps
                .iter()
                .zip(self.steps)
                .enumerate()
                .map(|(i, (p, counts))| StepOut {
                    step: i as u8,
                    transition: tname(p.from, p.to),
                    counts,
                })
                .collect(),
            figure: format!("chain_{}.png", c.name),
        }
    }
}

/// The animation clip of a realisation of `played` from start tick `tick`.
fn clip(
    played: &[Primitive<MUSCLES>],
    tick: usize,
    reports: &[StepReport],
    frames: Vec<Vec<[f32; 7]>>,
    theta_deg: &[f32],
) -> Clip {
    let steps: Vec<String> = played.iter().map(|p| tname(p.from, p.to)).collect();
    let outcome: Vec<&str> = reports.iter().map(|s| outcome_name(s.outcome)).collect();
    Clip {
        title: format!(
            "{} at {:.0} % from start tick {} ({})",
            steps.join(" + "),
            played.first().map_or(0.0, |p| p.contribution * 100.0),
            tick + 1,
            outcome.join(", ")
        ),
        frames,
        theta_deg: theta_deg.iter().step_by(POSE_EVERY_TICKS).copied().collect(),
    }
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
    use crate::body::BodyParams;
    use crate::test_support::primitive;
    use rollover_core::memory::Direction;
    use rollover_core::primitive::STATIONARY_MEAN_COMMAND;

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

    /// The whole path a primitive takes, end to end on a real run: a trial the memory stored,
    /// regenerated from its snapshot, played in a fresh plant restored to the state its window
    /// started in, gives the recorded theta of every tick of the window, bit for bit.
    #[test]
    fn a_stored_trial_replays_its_recorded_theta_from_its_own_start() {
        use crate::experiments::explore;
        let dir = std::env::temp_dir().join(format!("rollover-realize-{}", std::process::id()));
        // Seed 3's first 60 s store trials of both outcomes.
        explore::run(&explore::Args {
            seconds: 60.0,
            seed: 3,
            quiet: true,
            ..explore::Args::defaults(&dir).unwrap()
        })
        .unwrap();
        let run = run_memory::load(&dir, MemorySource::BatchStates).unwrap();
        let mut trial = None;
        for from in 0..run.states().len() as u8 {
            for d in [Direction::Next, Direction::Prev] {
                for o in [TrialOutcome::Success, TrialOutcome::Failure] {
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
            rollover_core::config::TRIAL_LEN as u16,
        )
        .unwrap();
        let index = tick_of_step(&run.thetas, trial.window_start_step).unwrap();
        let body = Body::new(BodyParams::at_age(5.0)).unwrap();
        let postures = resimulate(&body, &run, &[index]).unwrap();
        let exec =
            ExecutorConfig { after_window: AfterWindow::HoldLast, ..run.header.config.executor };
        let scene =
            Scene { postures: &postures, states: run.states(), recorded: &run.thetas, exec };
        let own = OwnTrial { primitive: p, index, to: trial.departure.to, ticks: 0 };
        let realisation = Realisation {
            posture: 0,
            play: Play::Replay(Box::new(own)),
            record_theta: false,
            record_poses: false,
        };
        let r = Player::new(&body, exec).unwrap().play(&realisation, &scene).unwrap();
        assert!(
            matches!(r, Outcome::Replayed { equal_ticks, .. } if equal_ticks == p.length as u32),
            "{r:?}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
