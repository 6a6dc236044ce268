//! `rollover successes DIR`: recorded successes of an explore run, each with the plant state
//! it started from and the commands the run sent, for playing them again in another engine
//! (issue 25, item 3: deliberate rolls in both engines; `scripts/mujoco-bench.py
//! --deliberate DIR` plays them in the MuJoCo twin).
//!
//! A success's commands run from its trial window's first column to the recorded arrival in
//! its target (the target dwell's last tick) and on for `--extra-seconds`, regenerated from
//! the trial's generator snapshot exactly as the run sent them ([`starts::recorded_columns`]).
//! Its start is the plant state after the tick before that first column, reached by
//! simulating the run again ([`starts::resimulate`]). Played from that start in rapier, the
//! commands give the run's own theta, bit for bit: each success is checked, and the count of
//! equal ticks is written.
//!
//! The successes are `--count` of the stored ones, evenly spread over the run (so they come
//! from every part of it and, in proportion, from every transition). Writes DIR/successes.json
//! ([`crate::results::successes::Summary`]) or `--out`, and with `--mjcf FILE` the run's own
//! body as the MuJoCo twin.

use crate::body::mjcf;
use crate::output::{self, transition_name as tname};
use crate::plant::{InfantPlant, PlantConfig};
use crate::results::successes::{PlantStart, State, Success, Summary};
use crate::run_memory::MemorySource;
use crate::starts::{self, entry_ticks, recorded_columns, resimulate, tick_of_step};
use anyhow::{Result, anyhow, bail};
use rollover_core::MUSCLES;
use rollover_core::config::{TICK_S, TICKS_PER_SECOND, TRIAL_BEFORE};
use rollover_core::executor::state_label;
use rollover_core::memory::{Direction, Outcome as TrialOutcome, Trial};
use rollover_core::sense::head_direction;
use std::path::PathBuf;

/// Arguments of `rollover successes`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// An explore run directory (with run.trace and summary.json).
    pub dir: PathBuf,
    /// Successes to write, spread evenly over the stored ones, >= 1.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub count: u32,
    /// Seconds of the run's commands played after the recorded arrival, 0-60.
    #[arg(long, default_value_t = 2.0, value_parser = parse_extra)]
    pub extra_seconds: f32,
    /// Which trials are the successes (as for `rollover primitives`).
    #[arg(long, value_enum, default_value_t = MemorySource::BatchStates)]
    pub memory: MemorySource,
    /// Output file (default DIR/successes.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the run's body as the MuJoCo twin (plant-law muscles) to this file.
    #[arg(long)]
    pub mjcf: Option<PathBuf>,
    /// Replay in a rapier that differs from the run's (8 solver iterations, 2 ms steps) in
    /// one setting. The start states are still the run's own; theta then departs from the
    /// recorded bits, which measures how much a roll owes to the solver.
    #[command(flatten)]
    pub plant: crate::cli::PlantVariant,
}

fn parse_extra(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("not a number: {s}"))?;
    if (0.0..=60.0).contains(&v) { Ok(v) } else { Err("must be in [0, 60] s".into()) }
}

/// A success chosen, before it is played.
struct Chosen {
    trial: Trial<MUSCLES>,
    /// Index into the recorded thetas of the tick whose plant state precedes the window.
    index: usize,
    /// Ticks to the recorded arrival.
    arrival: u32,
    /// Columns played (to the arrival, then the extra ticks).
    len: u32,
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let starts::Recorded { explored, run, body } =
        starts::open_recorded(&args.dir, args.memory, "stored successes")?;
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("successes.json"));
    output::prepare_file(&out)?;
    let states = run.states().clone();
    let exec = run.header.config.executor;
    let dwell = exec.target_dwell_ticks.max(1);
    let extra = (args.extra_seconds * TICKS_PER_SECOND as f32).round() as u32;

    let mut stored: Vec<Trial<MUSCLES>> = Vec::new();
    for from in 0..states.len() as u8 {
        for d in [Direction::Next, Direction::Prev] {
            stored.extend_from_slice(run.memory.trials(from, d, TrialOutcome::Success));
        }
    }
    stored.sort_by_key(|t| t.departure.tick);
    let mut usable = Vec::new();
    for t in &stored {
        let (Some(index), Some(entry)) =
            (tick_of_step(&run.thetas, t.window_start_step), entry_ticks(&run.thetas, &states, t))
        else {
            continue;
        };
        // The departure is the window's column TRIAL_BEFORE (0-based), the entry `entry` ticks
        // later, the arrival the dwell's last tick.
        let arrival = TRIAL_BEFORE as u32 + entry + dwell - 1;
        let len = arrival + extra;
        // Every tick of the play must have been an exploring tick with a defined theta, so
        // that the generator stepped on each and the recorded theta is there to compare.
        let played = run.thetas.get(index + 1..index + 2 + len as usize);
        if played.is_some_and(|p| p.iter().all(|th| th.is_finite())) {
            usable.push(Chosen { trial: *t, index, arrival, len });
        }
    }
    let skipped = (stored.len() - usable.len()) as u32;
    let picks: Vec<usize> =
        starts::spread(&(0..usable.len()).collect::<Vec<_>>(), args.count as usize);
    if picks.is_empty() {
        bail!("{}: no stored success to write (see rollover primitives)", args.dir.display());
    }
    let chosen: Vec<&Chosen> = picks.iter().map(|&i| &usable[i]).collect();
    let mut ticks: Vec<usize> = chosen.iter().map(|c| c.index).collect();
    ticks.sort_unstable();
    ticks.dedup();
    let postures = resimulate(&body, &run, &ticks)?;
    let config = args.plant.apply(PlantConfig::default());
    // The run's states are restored into this plant; its own step and solver stay.
    let mut plant = InfantPlant::new(&body, config).map_err(|e| anyhow!("{e}"))?;

    let mut successes = Vec::with_capacity(chosen.len());
    for c in chosen {
        let posture = ticks.binary_search(&c.index).map_err(|_| anyhow!("posture missing"))?;
        plant.restore(&postures[posture]);
        let velocities = plant.link_velocities();
        let start = PlantStart {
            poses: plant.link_pose_arrays(),
            linvel: velocities.iter().map(|v| v.0).collect(),
            angvel: velocities.iter().map(|v| v.1).collect(),
            activations: plant.activations().to_vec(),
        };
        let columns = recorded_columns(&c.trial, &run, c.len)?;
        let (from, to) = (c.trial.departure.from, c.trial.departure.to);
        let (mut equal, mut in_target, mut arrived) = (0u32, 0u32, None);
        let mut theta_rad = Vec::with_capacity(columns.len());
        for (k, column) in columns.iter().enumerate() {
            plant.tick(column).map_err(|e| anyhow!("success at tick {}: {e}", c.index + 1))?;
            let theta = head_direction(plant.gravity_head()).unwrap_or(f32::NAN);
            // As the own-trial check: the plant state after `index` + 1 + k ticks is what the
            // controller saw at recorded index `index` + 2 + k.
            if run.thetas.get(c.index + 2 + k).map(|r| r.to_bits()) == Some(theta.to_bits()) {
                equal += 1;
            }
            let here = theta.is_finite().then(|| state_label(states.states(), theta)).flatten();
            in_target = if here == Some(to) { in_target + 1 } else { 0 };
            if in_target >= dwell && arrived.is_none() {
                arrived = Some(k as u32 + 1);
            }
            theta_rad.push(theta);
        }
        successes.push(Success {
            transition: tname(from, to),
            from,
            to,
            start_tick: c.index as u64 + 1,
            recorded_arrival_ticks: c.arrival,
            start,
            commands: columns.iter().map(|col| col.to_vec()).collect(),
            rapier_equal_ticks: equal,
            rapier_arrived_after: arrived,
            rapier_theta_rad: theta_rad,
        });
    }

    let summary = Summary {
        run: args.dir.display().to_string(),
        memory: args.memory.name().into(),
        age_months: explored.age_months,
        strength: explored.strength,
        tick_s: TICK_S,
        target_dwell_ticks: dwell,
        extra_ticks: extra,
        rapier_solver_iterations: config.solver_iterations as u32,
        rapier_physics_step_s: config.physics_step_s,
        states: states
            .states()
            .iter()
            .map(|s| State {
                label: s.label,
                peak_rad: s.peak_rad,
                lower_rad: s.lower_rad,
                upper_rad: s.upper_rad,
            })
            .collect(),
        links: body.links.iter().map(|l| mjcf::mj_name(&l.name)).collect(),
        stored_successes: stored.len() as u32,
        skipped,
        successes,
    };
    output::write_json(&out, &summary)?;
    if let Some(path) = &args.mjcf {
        crate::experiments::body::write_mjcf(&body, path, mjcf::MuscleLaw::Plant)?;
    }
    println!(
        "{} of {} stored successes ({} skipped: an undefined theta inside the play, or past the recording):",
        summary.successes.len(),
        stored.len(),
        skipped
    );
    for s in &summary.successes {
        println!(
            "  {} from tick {:>6}: {:>3} ticks, rapier equal to the run on {:>3}, arrived after {}",
            s.transition,
            s.start_tick,
            s.commands.len(),
            s.rapier_equal_ticks,
            s.rapier_arrived_after.map_or_else(|| "-".into(), |t| t.to_string())
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}
