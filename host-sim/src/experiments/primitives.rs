//! `rollover primitives DIR --contribution 0.9`: the motor primitives of an explore run
//! (paper, section 3.4).
//!
//! The run's `run.trace` is replayed through a fresh controller, which rebuilds exactly the
//! stable states the run ended with, and the trials are taken from the whole run segmented with
//! those states (or, with `--memory online`, from the controller's own memory as it ended; see
//! [`crate::run_memory`]); the core's [`Consolidation`] then computes every Fisher weight map
//! and primitive, in the same bounded slices a firmware would run, and the results are
//! written:
//! - DIR/primitives.json: per transition `transition`, `successes`, `failures`,
//!   `muscles_total`, `muscles_active`, `muscles_kept` at 0.85 / 0.90 / 0.95 (eq. 13),
//!   `eigenvalue`, `status`; the consolidation's work figures; the library file's name, size
//!   and the contribution it was built at;
//! - DIR/primitives.bin: the primitive library in the core's flash format (versioned, CRC);
//! - DIR/fisher_<transition>.png: each Fisher weight map (Fig. 12-13);
//! - DIR/discriminant.png: every trial's discriminant score, successes and failures (Fig. 11);
//! - DIR/remaining_muscles.png: muscles kept against the contribution (Fig. 14).

use crate::body::muscles::MuscleGroups;
use crate::body::{Body, BodyParams};
use crate::figures;
use crate::output;
use crate::output::transition_name as name;
use crate::results::explore;
use crate::results::primitives::{Kept, SliceTiming, Summary, TransitionOut};
use crate::run_memory::{self, MemorySource, RunMemory};
use anyhow::{Result, anyhow};
use rollover_core::MUSCLES;
use rollover_core::consolidate::{
    Consolidation, ConsolidationConfig, Representative, TransitionStatus,
};
use rollover_core::fisher::FisherWorkspace;
use rollover_core::primitive::select_muscles;
use std::path::{Path, PathBuf};

/// Arguments of `rollover primitives`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// An explore run directory (with run.trace).
    pub dir: PathBuf,
    /// Accumulated contribution C of eq. 13 for the library, in (0, 1].
    #[arg(long, default_value_t = 0.9, value_parser = crate::cli::parse_contribution)]
    pub contribution: f32,
    /// Which trials to consolidate.
    #[arg(long, value_enum, default_value_t = MemorySource::BatchStates)]
    pub memory: MemorySource,
    /// The primitives' length and representative (default: the run's configuration).
    #[command(flatten)]
    pub choice: PrimitiveChoice,
}

/// What a primitive is made of, overriding the run's consolidation configuration (its trace
/// header): how long it plays and which success it plays.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct PrimitiveChoice {
    /// Ticks a primitive plays from its window's first column, 1-3000 (default: the run's;
    /// 301 covers 90 % of the body's rolls, 101 is the paper's window).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=3000))]
    pub primitive_ticks: Option<u16>,
    /// Which stored success becomes the primitive (default: the run's).
    #[arg(long, value_enum)]
    pub representative: Option<RepresentativeArg>,
}

/// `--representative`: the core's [`Representative`] choices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RepresentativeArg {
    /// The paper's: the success farthest from the failures in discriminant space.
    FarthestFromFailures,
    /// The success that entered its target soonest after departing.
    ShortestTransit,
}

impl RepresentativeArg {
    /// The core's choice.
    pub fn choice(self) -> Representative {
        match self {
            Self::FarthestFromFailures => Representative::FarthestFromFailures,
            Self::ShortestTransit => Representative::ShortestTransit,
        }
    }
}

/// The name of a choice in result files.
pub fn representative_name(r: Representative) -> &'static str {
    match r {
        Representative::FarthestFromFailures => "farthest-from-failures",
        Representative::ShortestTransit => "shortest-transit",
    }
}

impl PrimitiveChoice {
    /// `config` with the overrides applied.
    pub fn apply(&self, config: ConsolidationConfig) -> ConsolidationConfig {
        ConsolidationConfig {
            primitive_ticks: self.primitive_ticks.unwrap_or(config.primitive_ticks),
            representative: self.representative.map_or(config.representative, |r| r.choice()),
            ..config
        }
    }
}

/// Contribution levels reported for every transition (the paper's Fig. 14-16 levels).
pub const LEVELS: [f32; 3] = [0.85, 0.90, 0.95];
/// Work per consolidation call (the controller's default slice).
pub const OPS_PER_CALL: u32 = 4_000;
/// Library file name.
pub const LIBRARY_FILE: &str = "primitives.bin";

/// Every Fisher map and primitive of a run's memory at `contribution`, with the run's
/// consolidation configuration as `choice` overrides it, in the controller's slices
/// ([`OPS_PER_CALL`] ops each); returns the consolidation and its timing.
pub fn consolidate(
    run: &RunMemory,
    contribution: f32,
    choice: &PrimitiveChoice,
) -> Result<(Box<Consolidation<MUSCLES>>, SliceTiming)> {
    let header = &run.header;
    let config = choice.apply(ConsolidationConfig { contribution, ..header.config.consolidation });
    let mut consolidation = Box::new(
        Consolidation::<MUSCLES>::new(config, header.config.drift)
            .map_err(|e| anyhow!("the run's consolidation parameters are invalid: {e}"))?,
    );
    let mut workspace = Box::new(FisherWorkspace::<MUSCLES>::new());
    let mut calls_us = Vec::new();
    loop {
        let start = std::time::Instant::now();
        let p = consolidation
            .work(&mut workspace, &run.memory, run.states(), OPS_PER_CALL)
            .map_err(|e| anyhow!("consolidation failed: {e}"))?;
        calls_us.push(start.elapsed().as_secs_f64() * 1e6);
        if p.done {
            break;
        }
    }
    let total_s = calls_us.iter().sum::<f64>() / 1e6;
    calls_us.sort_by(f64::total_cmp);
    let at = |q: f64| calls_us[((calls_us.len() - 1) as f64 * q).round() as usize];
    let timing = SliceTiming {
        total_s,
        median_call_us: at(0.5),
        p99_call_us: at(0.99),
        max_call_us: at(1.0),
    };
    Ok((consolidation, timing))
}

/// Why the explore run in `dir` did not finish, or `None` when it did: the trace has no end
/// marker (the run was killed), summary.json is missing or unreadable, or it says
/// `"complete": false` (stopped by Ctrl-C, SIGTERM or a plant failure).
pub fn incomplete_reason(dir: &Path, trace_complete: bool) -> Option<String> {
    if !trace_complete {
        return Some("run.trace has no end marker (the run was killed)".into());
    }
    match output::read_json::<explore::Summary>(&dir.join("summary.json")) {
        Err(_) => Some("summary.json is missing or unreadable (the run did not finish)".into()),
        Ok(s) if s.complete => None,
        Ok(s) => Some(format!(
            "summary.json says the run is incomplete ({})",
            s.error.as_deref().unwrap_or("no reason given")
        )),
    }
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let run = run_memory::load(&args.dir, args.memory)?;
    let incomplete = incomplete_reason(&args.dir, run.trace_complete);
    if let Some(why) = &incomplete {
        eprintln!(
            "rollover: warning: {} is an interrupted run: {why}; primitives.json records \"complete\": false",
            args.dir.display()
        );
    }
    let (consolidation, timing) = consolidate(&run, args.contribution, &args.choice)?;
    let wall = timing.total_s;
    let config = *consolidation.config();

    let maps = consolidation.maps();
    // The muscle table's names, joints and actions are the same at every age and strength,
    // so the figure's groups need no run (an interrupted run may have no summary.json).
    let body = Body::new(BodyParams::at_age(5.0)).map_err(|e| anyhow!("{e}"))?;
    let parts = MuscleGroups::by_part(&body.muscles, &body.joints);
    let mut transitions = Vec::new();
    let mut discriminant: Vec<(f64, f64)> = Vec::new();
    let mut discriminant_fail: Vec<(f64, f64)> = Vec::new();
    let mut remaining: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for s in consolidation.summaries() {
        let tname = name(s.from, s.to);
        let map = s.map.and_then(|i| maps.get(i as usize));
        let mut kept = Vec::new();
        if let Some(m) = map {
            for c in LEVELS {
                let mask = select_muscles(&m.weights, c, config.convention)
                    .map_err(|e| anyhow!("{tname}: {e}"))?;
                kept.push(Kept { contribution: output::decimal(c), muscles: mask.count() });
            }
            let curve: Vec<(f64, f64)> = (1..=100)
                .filter_map(|k| {
                    let c = k as f32 / 100.0;
                    select_muscles(&m.weights, c, config.convention)
                        .ok()
                        .map(|mask| (c as f64 * 100.0, mask.count() as f64))
                })
                .collect();
            remaining.push((tname.clone(), curve));
            let row = transitions.len() as f64;
            for (i, z) in m.scores.iter().take((m.successes + m.failures) as usize).enumerate() {
                let point = (*z as f64, row + 0.2 * ((i % 5) as f64 / 5.0 - 0.4));
                if i < m.successes as usize {
                    discriminant.push(point);
                } else {
                    discriminant_fail.push(point);
                }
            }
            fisher_figure(&args.dir, &tname, &m.weights, &parts)?;
        }
        transitions.push(TransitionOut {
            transition: tname,
            direction: match s.direction {
                rollover_core::memory::Direction::Next => "next",
                rollover_core::memory::Direction::Prev => "prev",
            }
            .into(),
            status: match s.status {
                TransitionStatus::Built => "built".into(),
                TransitionStatus::TooFewTrials => "too_few_trials".into(),
                TransitionStatus::Fisher(e) => format!("fisher_failed: {e:?}"),
                TransitionStatus::Primitive(e) => format!("primitive_failed: {e:?}"),
            },
            successes: s.successes,
            failures: s.failures,
            lifetime_successes: s.lifetime.0,
            lifetime_failures: s.lifetime.1,
            muscles_total: MUSCLES,
            muscles_active: s.active_muscles,
            muscles_kept: kept,
            eigenvalue: s.eigenvalue,
            in_library: s.primitive.is_some(),
        });
    }

    let library = consolidation.library();
    let mut buf = vec![0u8; library.encoded_len()];
    let n = library.encode(&mut buf).map_err(|e| anyhow!("encoding the library: {e}"))?;
    buf.truncate(n);
    output::write_atomic(&args.dir.join(LIBRARY_FILE), &buf)?;
    discriminant_figure(&args.dir, &discriminant, &discriminant_fail, transitions.len())?;
    remaining_figure(&args.dir, &remaining)?;

    // The controller of the replayed run, if it consolidated by itself: the same memory and
    // the same core code, so the same bytes are expected.
    let own = run.controller.consolidation();
    let same_as_controller_library = (args.memory == MemorySource::Online
        && own.is_done()
        && *own.config()
            == args
                .choice
                .apply(ConsolidationConfig { contribution: args.contribution, ..*own.config() }))
    .then(|| {
        let mut mine = vec![0u8; own.library().encoded_len()];
        let m = own.library().encode(&mut mine).unwrap_or(0);
        mine.get(..m) == buf.get(..)
    });
    if let Some(same) = same_as_controller_library {
        println!(
            "the controller's own library (consolidated in the run): {}",
            if same { "the same bytes" } else { "DIFFERENT bytes" }
        );
    }
    let stats = consolidation.stats();
    let summary = Summary {
        run: args.dir.display().to_string(),
        complete: incomplete.is_none(),
        incomplete_reason: incomplete,
        memory: args.memory.name().into(),
        stable_states: run_memory::describe(run.states()),
        contribution: args.contribution,
        primitives: library.len(),
        library: LIBRARY_FILE.into(),
        library_bytes: n,
        transitions,
        consolidation_calls: stats.calls as u64,
        consolidation_max_call_ops: stats.max_call_ops,
        consolidation_total_ops: stats.total_ops,
        consolidation_wall_seconds: wall,
        consolidation_ops_per_call: OPS_PER_CALL,
        consolidation_timing: timing,
        same_as_controller_library,
    };
    output::write_json(&args.dir.join("primitives.json"), &summary)?;
    println!(
        "{} transitions, {} primitives at C = {} ({} bytes) in {:.3} s ({} calls of {} ops: \
         median {:.1} us, p99 {:.1} us, max {:.1} us); wrote {}",
        summary.transitions.len(),
        summary.primitives,
        args.contribution,
        n,
        wall,
        stats.calls,
        OPS_PER_CALL,
        timing.median_call_us,
        timing.p99_call_us,
        timing.max_call_us,
        args.dir.join("primitives.json").display()
    );
    for t in &summary.transitions {
        let kept: Vec<String> = t.muscles_kept.iter().map(|k| k.muscles.to_string()).collect();
        println!(
            "  {:5} {:4} {:>3} ok {:>3} failed  {:14}  kept at 85/90/95 %: {}",
            t.transition,
            t.direction,
            t.successes,
            t.failures,
            t.status,
            if kept.is_empty() { "-".into() } else { kept.join("/") }
        );
    }
    Ok(())
}

/// Fig. 12-13: the weight of every muscle.
/// Fig. 12-13: a Fisher weight map, |w| per muscle, the muscles grouped by body part (the
/// trunk and each shoulder, elbow, hip and knee, left and right) in table order within each.
fn fisher_figure(
    dir: &std::path::Path,
    name: &str,
    w: &[f32; MUSCLES],
    parts: &MuscleGroups,
) -> Result<()> {
    let mut groups: Vec<(String, Vec<f64>)> =
        parts.names.iter().map(|n| (n.clone(), Vec::new())).collect();
    for (&x, &g) in w.iter().zip(&parts.of_muscle) {
        if let Some((_, v)) = groups.get_mut(g) {
            v.push(x.abs() as f64);
        }
    }
    figures::grouped_bar_chart(
        &dir.join(format!("fisher_{name}.png")),
        &format!("Fisher weight map {name} (|w| per muscle, Fig. 12-13)"),
        "|w|",
        &groups,
    )
}

/// Fig. 11: trials in discriminant space, one row per transition.
fn discriminant_figure(
    dir: &std::path::Path,
    successes: &[(f64, f64)],
    failures: &[(f64, f64)],
    rows: usize,
) -> Result<()> {
    let all = successes.iter().chain(failures);
    let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (lo, hi) = if lo < hi { (lo, hi) } else { (-1.0, 1.0) };
    let pad = (hi - lo) * 0.05;
    figures::scatter_chart(
        &dir.join("discriminant.png"),
        "Trials in discriminant space (one row per transition)",
        "discriminant score",
        "transition",
        (lo - pad, hi + pad),
        (-1.0, rows.max(1) as f64),
        &[
            figures::PointSet { label: "success", points: successes, color: figures::PALETTE[0] },
            figures::PointSet { label: "failure", points: failures, color: figures::PALETTE[1] },
        ],
    )
}

/// Fig. 14: muscles kept against the accumulated contribution.
fn remaining_figure(dir: &std::path::Path, curves: &[(String, Vec<(f64, f64)>)]) -> Result<()> {
    let series = figures::labelled_series(curves);
    figures::line_chart(
        &dir.join("remaining_muscles.png"),
        "Remaining muscles against accumulated contribution (eq. 13)",
        "accumulated contribution [%]",
        "muscles kept",
        (0.0, 100.0),
        (0.0, MUSCLES as f64),
        &series,
        &[],
    )
}
