//! `rollover authority DIR`: what the body permits. Per transition of an explore run, how
//! often an open-loop command sequence played from a start posture in its start state
//! brings the body into its target state (issue 24, item 1: command authority).
//!
//! A primitive is an open-loop sequence. If no open-loop sequence rolls the body from most
//! postures of a state, no choice of muscles or trials can make a primitive that does, and
//! the body is the bottleneck; if one exists, the primitives can be judged against it.
//!
//! 1. **Starts.** Held-out starts ([`crate::starts`]: dwelling in the start state, spread
//!    over the run, never within 10 s of a stored success's departure) and, disjoint from
//!    them and at least [`crate::starts::START_SPACING_TICKS`] from each, training starts
//!    for the search. The run is simulated again to reach them.
//! 2. **Stored successes** (a): every stored success of the transition, its recorded
//!    commands from its window's first column to its confirmed arrival (the generator
//!    regenerated from the trial's snapshot and run on past the window), played from every
//!    held-out start with its last column held, for up to `--play-ticks`. The same
//!    sequences from the training starts choose one of them (the most arrivals), as a
//!    controller that practised could, and its held-out arrivals are reported.
//! 3. **Search** (b): the cross-entropy method (Rubinstein 1999; de Boer et al. 2005) over
//!    open-loop sequences of `--sequence-ticks` with one command per muscle group (side,
//!    joint and action: [`MuscleGroups::by_action`]) and `--segments` piecewise-constant
//!    levels in [0, 1] per group, its last column held after it. Each iteration samples
//!    `--population` candidates from independent normals (clipped to [0, 1]), scores each on
//!    `--batch` training starts drawn anew (the same for every candidate of the iteration),
//!    and moves the normals to the best quarter. The score of a play is 1 + the share of the
//!    play left when the body arrived, or, when it did not, half the share of the start's
//!    distance to the target region that it closed at its closest. At the end the mean and
//!    the iteration's best candidates are scored on every training start, and the best of
//!    them alone is played from the held-out starts.
//! 4. **Control**: every muscle at the stationary mean from the held-out starts.
//!
//! Writes DIR/authority.json ([`crate::results::authority::Summary`]) and prints the table.

use crate::body::Body;
use crate::body::muscles::MuscleGroups;
use crate::engine::SplitMix64;
use crate::output;
use crate::output::transition_name as tname;
use crate::pool::Pool;
use crate::progress::{self, Count};
use crate::realisation::{Outcome, Play, Player, Realisation, Scene, distance_to_region};
use crate::results::authority::{
    RobustChoice, SearchIteration, SearchOut, SearchSettings, StoredSuccess, Summary,
    TransitionAuthority,
};
use crate::run_memory::{self, MemorySource, RunMemory};
use crate::starts::{self, START_SPACING_TICKS, entry_ticks, recorded_columns, resimulate};
use anyhow::{Result, anyhow, bail};
use rollover_core::MUSCLES;
use rollover_core::config::TRIAL_BEFORE;
use rollover_core::memory::{Direction, Outcome as TrialOutcome, Trial};
use rollover_core::primitive::STATIONARY_MEAN_COMMAND;
use rollover_core::states::StableStates;
use std::path::PathBuf;
use std::sync::Arc;

/// Arguments of `rollover authority`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// An explore run directory (with run.trace and summary.json).
    pub dir: PathBuf,
    /// Held-out start postures per transition, >= 1.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub starts: u32,
    /// Training start postures of the search per transition, >= 1.
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub train_starts: u32,
    /// Iterations of the search (0: only the stored successes and the control).
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(0..=1000))]
    pub iterations: u32,
    /// Candidates per iteration, >= 4.
    #[arg(long, default_value_t = 24, value_parser = clap::value_parser!(u32).range(4..=10000))]
    pub population: u32,
    /// Training starts each candidate is scored on per iteration, >= 1.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub batch: u32,
    /// Piecewise-constant levels per muscle group over the sequence, >= 1.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub segments: u32,
    /// Ticks of a searched sequence (its last column is then held), >= 1.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..=5000))]
    pub sequence_ticks: u32,
    /// Most ticks a sequence plays before it counts as not arrived (default: the run's
    /// executor step timeout).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=50000))]
    pub play_ticks: Option<u32>,
    /// Seed of the search.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Only these transitions (e.g. CtoB), comma-separated; default every one with a stored
    /// success.
    #[arg(long, value_delimiter = ',')]
    pub transitions: Vec<String>,
    /// Which trials are the stored successes (as for `rollover primitives`).
    #[arg(long, value_enum, default_value_t = MemorySource::BatchStates)]
    pub memory: MemorySource,
    /// Worker threads, each with its own copy of the body (default: every core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub jobs: Option<u32>,
}

/// Stack of a worker thread: a plant plus an executor.
const WORKER_STACK_BYTES: usize = 32 << 20;

/// Share of the population whose mean and spread the next iteration samples.
const ELITE_SHARE: f64 = 0.25;
/// Step of the normals towards the elite's (1 = jump): 0.7 keeps some of the past spread.
const SMOOTHING: f64 = 0.7;
/// Smallest spread of a level, so the search never freezes a group early.
const MIN_SPREAD: f64 = 0.05;
/// Spread of the first iteration's levels around the stationary mean.
const FIRST_SPREAD: f64 = 0.35;
/// Candidates of the last iteration scored on every training start besides the mean.
const FINALISTS: usize = 3;

/// One transition to measure.
struct Measured {
    from: u8,
    to: u8,
    successes: Vec<Trial<MUSCLES>>,
    held_out: Vec<usize>,
    training: Vec<usize>,
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let wall = std::time::Instant::now();
    let starts::Recorded { run, body, .. } =
        starts::open_recorded(&args.dir, args.memory, "stored successes")?;
    let states = run.states().clone();
    let groups = MuscleGroups::by_action(&body.muscles, &body.joints);
    let exec = run.header.config.executor;
    let play_ticks = args.play_ticks.unwrap_or(exec.step_timeout_ticks);
    let jobs = args.jobs.map_or_else(crate::pool::default_workers, |j| j as usize);

    let measured = choose(args, &run, &states)?;
    if measured.is_empty() {
        bail!(
            "{}: no transition with a stored success (see rollover primitives)",
            args.dir.display()
        );
    }
    let mut ticks: Vec<usize> =
        measured.iter().flat_map(|m| m.held_out.iter().chain(&m.training)).copied().collect();
    ticks.sort_unstable();
    ticks.dedup();
    let postures = resimulate(&body, &run, &ticks)?;
    let posture = |tick: usize| ticks.binary_search(&tick).unwrap_or(0);
    let scene = Scene { postures: &postures, states: &states, recorded: &run.thetas, exec };
    let ctx = Context { body: &body, scene: &scene, jobs, play_ticks };

    let mut out = Vec::new();
    for m in &measured {
        let name = tname(m.from, m.to);
        let held: Vec<usize> = m.held_out.iter().map(|&t| posture(t)).collect();
        let train: Vec<usize> = m.training.iter().map(|&t| posture(t)).collect();
        // Control and stored successes, all from the held-out starts.
        let control = Arc::new(vec![[STATIONARY_MEAN_COMMAND; MUSCLES]]);
        let mut sequences = vec![control];
        for s in &m.successes {
            let len = TRIAL_BEFORE as u32
                + entry_ticks(&run.thetas, &states, s).unwrap_or(0)
                + exec.target_dwell_ticks;
            sequences.push(Arc::new(recorded_columns(s, &run, len)?));
        }
        let arrivals = ctx.play_all(&sequences, &held, m.to, &format!("{name} stored"))?;
        let control_reached = count(&arrivals[0]);
        let stored: Vec<StoredSuccess> = m
            .successes
            .iter()
            .zip(&arrivals[1..])
            .zip(&sequences[1..])
            .map(|((s, a), seq)| StoredSuccess {
                departure_tick: s.departure.tick,
                entry_ticks: entry_ticks(&run.thetas, &states, s),
                sequence_ticks: seq.len() as u32,
                reached: count(a),
                starts: held.len() as u32,
            })
            .collect();
        let mut reached: Vec<u32> = stored.iter().map(|s| s.reached).collect();
        reached.sort_unstable();
        // The same recorded sequences from the training starts: the choice a practising
        // controller could make, judged on the held-out starts it never saw.
        let robust_choice = if train.is_empty() || m.successes.is_empty() {
            None
        } else {
            let on_train =
                ctx.play_all(&sequences[1..], &train, m.to, &format!("{name} stored, training"))?;
            on_train
                .iter()
                .zip(&stored)
                .enumerate()
                .max_by_key(|(i, (a, s))| {
                    (
                        count(a),
                        std::cmp::Reverse(s.entry_ticks.unwrap_or(u32::MAX)),
                        std::cmp::Reverse(*i),
                    )
                })
                .map(|(i, (a, s))| RobustChoice {
                    index: i as u32,
                    training_reached: count(a),
                    training_starts: train.len() as u32,
                    held_out_reached: s.reached,
                })
        };
        let search = if args.iterations > 0 && !train.is_empty() {
            Some(search(args, &ctx, &groups, m, &train, &held, &run.thetas)?)
        } else {
            None
        };
        let t = TransitionAuthority {
            transition: name,
            held_out_ticks: m.held_out.iter().map(|&t| t as u64).collect(),
            training_ticks: m.training.iter().map(|&t| t as u64).collect(),
            control_reached,
            stored,
            stored_best: reached.last().copied(),
            stored_median: reached.get(reached.len() / 2).copied(),
            stored_worst: reached.first().copied(),
            robust_choice,
            search,
        };
        print_transition(&t);
        out.push(t);
    }
    let summary = Summary {
        run: args.dir.display().to_string(),
        memory: args.memory.name().into(),
        stable_states: run_memory::describe(&states),
        starts_requested: args.starts,
        play_ticks,
        search: SearchSettings {
            iterations: args.iterations,
            population: args.population,
            elite: elite_count(args.population),
            batch: args.batch,
            segments: args.segments,
            sequence_ticks: args.sequence_ticks,
            groups: groups.names.len() as u32,
            seed: args.seed,
        },
        transitions: out,
        wall_seconds: wall.elapsed().as_secs_f64(),
    };
    let path = args.dir.join("authority.json");
    output::write_json(&path, &summary)?;
    println!("wrote {}", path.display());
    Ok(())
}

/// The transitions to measure, their stored successes and their starts.
fn choose(args: &Args, run: &RunMemory, states: &StableStates) -> Result<Vec<Measured>> {
    let mut out = Vec::new();
    for from in 0..states.len() as u8 {
        for direction in [Direction::Next, Direction::Prev] {
            let successes = run.memory.trials(from, direction, TrialOutcome::Success).to_vec();
            let Some(first) = successes.first() else { continue };
            let to = first.departure.to;
            let name = tname(from, to);
            if !args.transitions.is_empty() && !args.transitions.contains(&name) {
                continue;
            }
            let exclude: Vec<u64> = successes.iter().map(|s| s.departure.tick).collect();
            let all = starts::candidates(&run.thetas, states, from, &exclude);
            let held_out = starts::spread(&all, args.starts as usize);
            // Training starts: the other candidates, spaced from every held-out start.
            let rest: Vec<usize> = all
                .iter()
                .copied()
                .filter(|&c| held_out.iter().all(|&h| c.abs_diff(h) >= START_SPACING_TICKS))
                .collect();
            let training = starts::spread(&rest, args.train_starts as usize);
            if held_out.is_empty() {
                println!("  {name}: no start posture in its start state; skipped");
                continue;
            }
            out.push(Measured { from, to, successes, held_out, training });
        }
    }
    Ok(out)
}

/// What every play shares.
struct Context<'a> {
    body: &'a Body,
    scene: &'a Scene<'a>,
    jobs: usize,
    play_ticks: u32,
}

/// How one play ended: ticks to arrival, and the closest approach.
#[derive(Clone, Copy, Debug)]
struct Arrival {
    after: Option<u32>,
    closest_rad: f32,
}

impl Context<'_> {
    /// Plays every sequence from every posture; per sequence, per posture, how it ended.
    fn play_all(
        &self,
        sequences: &[Arc<Vec<[f32; MUSCLES]>>],
        postures: &[usize],
        to: u8,
        label: &str,
    ) -> Result<Vec<Vec<Arrival>>> {
        let jobs: Vec<Realisation> = sequences
            .iter()
            .flat_map(|s| {
                postures.iter().map(move |&posture| Realisation {
                    posture,
                    play: Play::Sequence { columns: s.clone(), to, ticks: self.play_ticks },
                    record_theta: false,
                    record_poses: false,
                })
            })
            .collect();
        let bar = progress::bar(jobs.len() as u64, label, Count::Steps);
        let pool = Pool { workers: self.jobs, stack_bytes: Some(WORKER_STACK_BYTES) };
        let outcomes = pool.run(
            &jobs,
            || Player::new(self.body, self.scene.exec),
            |player, job| {
                let o = player.play(job, self.scene)?;
                bar.inc(1);
                match o {
                    Outcome::Sequenced { arrived_after, closest_rad } => {
                        Ok(Arrival { after: arrived_after, closest_rad })
                    }
                    other => Err(anyhow!("a sequence gave {other:?}")),
                }
            },
        )?;
        bar.finish_and_clear();
        Ok(outcomes.chunks(postures.len().max(1)).map(<[Arrival]>::to_vec).collect())
    }
}

fn count(a: &[Arrival]) -> u32 {
    a.iter().filter(|x| x.after.is_some()).count() as u32
}

fn elite_count(population: u32) -> u32 {
    ((population as f64 * ELITE_SHARE).ceil() as u32).max(2)
}

/// The columns of a candidate: group `g`'s level of segment `s` drives its muscles.
fn columns_of(
    levels: &[f64],
    groups: &MuscleGroups,
    segments: usize,
    ticks: usize,
) -> Vec<[f32; MUSCLES]> {
    (0..ticks)
        .map(|t| {
            let s = (t * segments / ticks).min(segments - 1);
            let mut c = [0.0f32; MUSCLES];
            for (ci, &g) in c.iter_mut().zip(&groups.of_muscle) {
                *ci = levels[g * segments + s] as f32;
            }
            c
        })
        .collect()
}

/// The score of a play from a start at `start_distance` rad from the target region.
fn score(a: &Arrival, play_ticks: u32, start_distance: f32) -> f64 {
    match a.after {
        Some(t) => 1.0 + (1.0 - t as f64 / play_ticks as f64),
        None if start_distance > 0.0 => {
            0.5 * (1.0 - (a.closest_rad / start_distance) as f64).max(0.0)
        }
        None => 0.0,
    }
}

/// The cross-entropy search of one transition.
fn search(
    args: &Args,
    ctx: &Context<'_>,
    groups: &MuscleGroups,
    m: &Measured,
    train: &[usize],
    held: &[usize],
    thetas: &[f32],
) -> Result<SearchOut> {
    let segments = args.segments as usize;
    let ticks = args.sequence_ticks as usize;
    let dim = groups.names.len() * segments;
    let target = ctx
        .scene
        .states
        .states()
        .iter()
        .find(|s| s.label == m.to)
        .copied()
        .ok_or_else(|| anyhow!("no state {}", m.to))?;
    // Distance of each training posture's theta to the target region.
    let distance: Vec<f32> = m
        .training
        .iter()
        .map(|&t| thetas.get(t).map_or(0.0, |&th| distance_to_region(&target, th)))
        .collect();
    let mut rng = SplitMix64(args.seed ^ ((m.from as u64) << 40) ^ ((m.to as u64) << 32));
    let mut mean = vec![STATIONARY_MEAN_COMMAND as f64; dim];
    let mut spread = vec![FIRST_SPREAD; dim];
    let elite = elite_count(args.population) as usize;
    let mut curve = Vec::new();
    let mut last: Vec<(f64, Vec<f64>)> = Vec::new();
    let name = tname(m.from, m.to);
    for it in 0..args.iterations {
        // This iteration's batch of training starts, the same for every candidate.
        let mut order: Vec<usize> = (0..train.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i as u64 + 1) as usize);
        }
        order.truncate(args.batch as usize);
        let batch: Vec<usize> = order.iter().map(|&i| train[i]).collect();
        let candidates: Vec<Vec<f64>> = (0..args.population)
            .map(|_| {
                mean.iter()
                    .zip(&spread)
                    .map(|(&mu, &sd)| (mu + sd * rng.normal()).clamp(0.0, 1.0))
                    .collect()
            })
            .collect();
        let sequences: Vec<_> =
            candidates.iter().map(|c| Arc::new(columns_of(c, groups, segments, ticks))).collect();
        let label = format!("{name} search {}/{}", it + 1, args.iterations);
        let arrivals = ctx.play_all(&sequences, &batch, m.to, &label)?;
        let mut scored: Vec<(f64, Vec<f64>)> = arrivals
            .iter()
            .zip(candidates)
            .map(|(a, c)| {
                let s = a
                    .iter()
                    .zip(&order)
                    .map(|(x, &i)| score(x, ctx.play_ticks, distance[i]))
                    .sum::<f64>()
                    / a.len().max(1) as f64;
                (s, c)
            })
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        let plays = arrivals.iter().map(Vec::len).sum::<usize>().max(1);
        let arrived = arrivals.iter().map(|a| count(a) as usize).sum::<usize>();
        curve.push(SearchIteration {
            arrived_share: arrived as f64 / plays as f64,
            mean_score: scored.iter().map(|s| s.0).sum::<f64>() / scored.len().max(1) as f64,
            best_score: scored.first().map_or(0.0, |s| s.0),
        });
        for k in 0..dim {
            let e: Vec<f64> = scored.iter().take(elite).map(|s| s.1[k]).collect();
            let mu = e.iter().sum::<f64>() / e.len() as f64;
            let var = e.iter().map(|x| (x - mu) * (x - mu)).sum::<f64>() / e.len() as f64;
            mean[k] = (1.0 - SMOOTHING) * mean[k] + SMOOTHING * mu;
            spread[k] = ((1.0 - SMOOTHING) * spread[k] + SMOOTHING * var.sqrt()).max(MIN_SPREAD);
        }
        last = scored;
    }
    // The finalists on every training start; the best alone on the held-out starts.
    let mut finalists = vec![mean.clone()];
    finalists.extend(last.into_iter().take(FINALISTS).map(|s| s.1));
    let sequences: Vec<_> =
        finalists.iter().map(|c| Arc::new(columns_of(c, groups, segments, ticks))).collect();
    let on_train = ctx.play_all(&sequences, train, m.to, &format!("{name} finalists"))?;
    let best = on_train
        .iter()
        .enumerate()
        .max_by_key(|(i, a)| (count(a), std::cmp::Reverse(*i)))
        .map_or(0, |(i, _)| i);
    let chosen = sequences[best].clone();
    let on_held = ctx.play_all(&[chosen], held, m.to, &format!("{name} held out"))?;
    let held_arrivals = on_held.first().cloned().unwrap_or_default();
    let mut t: Vec<u32> = held_arrivals.iter().filter_map(|a| a.after).collect();
    t.sort_unstable();
    let levels =
        finalists[best].chunks(segments).map(|c| c.iter().map(|&x| x as f32).collect()).collect();
    Ok(SearchOut {
        curve,
        training_reached: count(&on_train[best]),
        training_starts: train.len() as u32,
        held_out_reached: count(&held_arrivals),
        held_out_starts: held.len() as u32,
        held_out_median_ticks: t.get(t.len() / 2).copied(),
        levels,
        group_names: groups.names.clone(),
    })
}

fn print_transition(t: &TransitionAuthority) {
    let n = t.held_out_ticks.len();
    let stored = match (t.stored_best, t.stored_median, t.stored_worst) {
        (Some(b), Some(m), Some(w)) => {
            format!("{} stored: best {b}, median {m}, worst {w} of {n}", t.stored.len())
        }
        _ => "no stored success".into(),
    };
    let robust = t.robust_choice.map_or(String::new(), |r| {
        format!(
            "; chosen on training starts ({}/{}): {}/{n} held out",
            r.training_reached, r.training_starts, r.held_out_reached
        )
    });
    let search = t.search.as_ref().map_or("no search".to_string(), |s| {
        format!(
            "search: {}/{} training, {}/{} held out",
            s.training_reached, s.training_starts, s.held_out_reached, s.held_out_starts
        )
    });
    println!("  {:5} control {}/{n}; {stored}{robust}; {search}", t.transition, t.control_reached);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyParams;

    fn groups() -> MuscleGroups {
        let body = Body::new(BodyParams::at_age(5.0)).unwrap();
        MuscleGroups::by_action(&body.muscles, &body.joints)
    }

    #[test]
    fn a_candidate_drives_each_group_by_its_segment_levels() {
        let g = groups();
        let segments = 4;
        let levels: Vec<f64> =
            (0..g.names.len() * segments).map(|k| (k % 97) as f64 / 96.0).collect();
        let cols = columns_of(&levels, &g, segments, 10);
        assert_eq!(cols.len(), 10);
        for (t, c) in cols.iter().enumerate() {
            let s = t * segments / 10;
            for (i, &gi) in g.of_muscle.iter().enumerate() {
                assert_eq!(c[i], levels[gi * segments + s] as f32, "tick {t} muscle {i}");
            }
        }
        // Fewer ticks than segments: the early segments only.
        assert_eq!(columns_of(&levels, &g, segments, 2).len(), 2);
    }

    #[test]
    fn arriving_scores_above_any_approach_and_sooner_scores_higher() {
        let arrive = |t| Arrival { after: Some(t), closest_rad: 0.0 };
        let near = |d| Arrival { after: None, closest_rad: d };
        assert!(score(&arrive(10), 250, 1.0) > score(&arrive(200), 250, 1.0));
        assert!(score(&arrive(250), 250, 1.0) >= 1.0);
        assert!(score(&near(0.0), 250, 1.0) <= 0.5);
        assert!(score(&near(0.1), 250, 1.0) > score(&near(0.5), 250, 1.0));
        // Moving away scores 0, never below.
        assert_eq!(score(&near(2.0), 250, 1.0), 0.0);
        assert_eq!(score(&near(0.3), 250, 0.0), 0.0);
    }

    #[test]
    fn the_elite_is_a_quarter_of_the_population_and_at_least_two() {
        assert_eq!(elite_count(24), 6);
        assert_eq!(elite_count(4), 2);
        assert_eq!(elite_count(25), 7);
    }

    /// The whole command on a short run (90 s, seed 3: transitions with stored
    /// successes): every stored success is played from every held-out start, the starts are
    /// in their state, apart from each other and from the stored departures, the counts add
    /// up, the file reads back, and a second run gives the same file (the search is seeded,
    /// the plays deterministic).
    #[test]
    fn a_short_run_measures_every_stored_success_from_its_starts_and_repeats() {
        use crate::experiments::explore;
        use crate::output;
        use crate::starts::{OWN_TRIAL_MARGIN_TICKS, START_SPACING_TICKS};
        use rollover_core::executor::state_label;
        let dir = std::env::temp_dir().join(format!("rollover-authority-{}", std::process::id()));
        explore::run(&explore::Args {
            seconds: 90.0,
            seed: 3,
            quiet: true,
            ..explore::Args::defaults(&dir).unwrap()
        })
        .unwrap();
        let args = Args {
            dir: dir.clone(),
            starts: 2,
            train_starts: 1,
            iterations: 1,
            population: 4,
            batch: 1,
            segments: 2,
            sequence_ticks: 20,
            play_ticks: Some(150),
            seed: 3,
            transitions: Vec::new(),
            memory: MemorySource::BatchStates,
            jobs: Some(2),
        };
        run(&args).unwrap();
        let path = dir.join("authority.json");
        let a: Summary = output::read_json(&path).unwrap();
        let first = std::fs::read(&path).unwrap();
        assert!(!a.transitions.is_empty(), "the run has stored successes");
        let memory = run_memory::load(&dir, MemorySource::BatchStates).unwrap();
        for t in &a.transitions {
            let n = t.held_out_ticks.len() as u32;
            assert!((1..=2).contains(&n), "{}", t.transition);
            assert!(t.control_reached <= n);
            for s in &t.stored {
                assert_eq!(s.starts, n, "{}", t.transition);
                assert!(s.reached <= n);
            }
            let mut r: Vec<u32> = t.stored.iter().map(|s| s.reached).collect();
            r.sort_unstable();
            assert_eq!(t.stored_best, r.last().copied());
            assert_eq!(t.stored_worst, r.first().copied());
            let from = t.transition.as_bytes()[0] - b'A';
            for &tick in t.held_out_ticks.iter().chain(&t.training_ticks) {
                let theta = memory.thetas[tick as usize];
                assert_eq!(state_label(memory.states().states(), theta), Some(from), "{tick}");
                for s in &t.stored {
                    assert!((tick + 1).abs_diff(s.departure_tick) > OWN_TRIAL_MARGIN_TICKS);
                }
            }
            for &h in &t.held_out_ticks {
                for &tr in &t.training_ticks {
                    assert!(h.abs_diff(tr) >= START_SPACING_TICKS as u64, "{h} {tr}");
                }
            }
            if let Some(search) = &t.search {
                assert_eq!(search.curve.len(), 1);
                assert_eq!(search.held_out_starts, n);
                assert_eq!(search.levels.len(), search.group_names.len());
                assert!(search.levels.iter().all(|l| l.len() == 2));
                assert!(search.levels.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
            }
        }
        run(&args).unwrap();
        let again = std::fs::read(&path).unwrap();
        // Everything but the wall time (and the checksum over it) is the same.
        let strip = |b: &[u8]| {
            let mut v: serde_json::Value = serde_json::from_slice(b).unwrap();
            v.as_object_mut().unwrap().remove("wall_seconds");
            v.as_object_mut().unwrap().remove("checksum");
            v
        };
        assert_eq!(strip(&first), strip(&again));
        // No run there: one line naming the file.
        let missing = Args { dir: dir.join("nothing"), ..args };
        let e = run(&missing).unwrap_err().to_string();
        assert!(e.contains("summary.json") && !e.contains('\n'), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
