//! `rollover bench`: simulation speed of the host-in-the-loop exploration on one thread.
//!
//! Runs the controller and the infant plant (2 ms physics unless `--physics-step-ms`, 20 ms
//! tick, 146 Hill muscles, rapier with enhanced determinism) for `--seconds` of simulated
//! time and prints simulated seconds per wall-clock second. rapier is built without its
//! `parallel` feature, so this is one thread. The other flags select the plant's
//! bit-changing speed options (BENCHMARKS.md, "Simulation speed").

use crate::body::{Body, BodyParams};
use crate::cli::parse_age;
use crate::engine::{CommandKind, Explorer};
use crate::plant::PlantConfig;
use anyhow::{Result, anyhow};
use rollover_core::config::{TICK_S, TICKS_PER_SECOND};
use std::time::Instant;

/// Arguments of `rollover bench`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Age of the infant model in months, 0-12.
    #[arg(long, default_value_t = 5.0, value_parser = parse_age)]
    pub age_months: f32,
    /// Simulated seconds, in (0, 3600].
    #[arg(long, default_value_t = 120.0, value_parser = parse_bench_seconds, allow_negative_numbers = true)]
    pub seconds: f64,
    /// Seed of the controller.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Solver iterations per physics step, 1-50.
    #[arg(long, default_value_t = PlantConfig::default().solver_iterations, value_parser = crate::cli::solver_iterations)]
    pub solver_iterations: usize,
    /// Physics step in ms, 0.5-20; must divide the 20 ms tick (explore uses the default, 2 ms).
    #[arg(long, default_value_t = PlantConfig::default().physics_step_s * 1e3, value_parser = crate::cli::physics_step_ms, allow_negative_numbers = true)]
    pub physics_step_ms: f32,
    /// Keep jointed links out of the broad phase (`PlantConfig::filter_jointed_pairs`).
    #[arg(long)]
    pub filter_jointed_pairs: bool,
    /// Stabilization passes per solver iteration (`PlantConfig::stabilization_iterations`),
    /// 0-50.
    #[arg(long, default_value_t = PlantConfig::default().stabilization_iterations, value_parser = crate::cli::stabilization_iterations)]
    pub stabilization_iterations: usize,
    /// After the timed run, run the same ticks again and print the collider pairs the
    /// narrow phase keeps (sampled every 10th tick), by link pair.
    #[arg(long)]
    pub contacts: bool,
}

/// Most simulated seconds of one bench run (an hour: about 2 minutes of wall time).
pub const MAX_BENCH_SECONDS: f64 = 3600.0;

/// Simulated seconds of a bench run, in (0, [`MAX_BENCH_SECONDS`]].
pub fn parse_bench_seconds(s: &str) -> Result<f64, String> {
    let v = crate::cli::parse_seconds(s)?;
    if v > MAX_BENCH_SECONDS {
        return Err(format!("bench runs at most {MAX_BENCH_SECONDS} simulated seconds, got {s}"));
    }
    Ok(v)
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let body = Body::new(BodyParams::at_age(args.age_months)).map_err(|e| anyhow!("{e}"))?;
    let config = PlantConfig {
        solver_iterations: args.solver_iterations,
        physics_step_s: args.physics_step_ms * 1e-3,
        filter_jointed_pairs: args.filter_jointed_pairs,
        stabilization_iterations: args.stabilization_iterations,
        ..PlantConfig::default()
    };
    let ticks = (args.seconds * TICKS_PER_SECOND as f64).round().max(1.0) as u64;
    let mut explorer = Explorer::new(&body, config, args.seed, CommandKind::RandomWalk, ticks)?;
    let start = Instant::now();
    let mut max_sep = 0f32;
    for _ in 0..ticks {
        explorer.step().map_err(|e| anyhow!("{e}"))?;
        max_sep = max_sep.max(explorer.plant().max_joint_separation());
    }
    let wall = start.elapsed().as_secs_f64();
    let sim = ticks as f64 / TICKS_PER_SECOND as f64;
    let steps = ticks as f64 * (TICK_S / config.physics_step_s) as f64;
    println!(
        "bench: {sim:.1} s simulated in {wall:.2} s wall on one thread: {:.1}x real time ({:.1} us per {} ms physics step, {} muscles, {} solver iterations, max joint separation {:.2} mm)",
        sim / wall.max(1e-9),
        wall * 1e6 / steps,
        config.physics_step_s * 1e3,
        body.muscles.len(),
        config.solver_iterations,
        max_sep * 1e3
    );
    if args.contacts {
        print_contact_pairs(&body, config, args.seed, ticks)?;
    }
    Ok(())
}

/// Mean number of narrow-phase collider pairs (and of those touching) per link pair.
fn print_contact_pairs(body: &Body, config: PlantConfig, seed: u64, ticks: u64) -> Result<()> {
    let mut explorer = Explorer::new(body, config, seed, CommandKind::RandomWalk, ticks)?;
    let mut stats: std::collections::BTreeMap<(String, String), (u64, u64)> = Default::default();
    let mut samples = 0u64;
    let name =
        |l: Option<usize>| l.map_or_else(|| "floor".to_string(), |l| body.links[l].name.clone());
    for t in 0..ticks {
        explorer.step().map_err(|e| anyhow!("{e}"))?;
        if t % 10 == 0 {
            samples += 1;
            for (a, b, touching) in explorer.plant().contact_pairs() {
                let e = stats.entry((name(a), name(b))).or_default();
                e.0 += 1;
                e.1 += u64::from(touching);
            }
        }
    }
    let per = |n: u64| n as f64 / samples.max(1) as f64;
    let (mut all, mut touching) = (0, 0);
    for ((a, b), &(n, t)) in &stats {
        println!("  {a} - {b}: {:.2} collider pairs, {:.2} touching", per(n), per(t));
        all += n;
        touching += t;
    }
    println!("contact pairs: {:.1} per step, {:.1} touching", per(all), per(touching));
    Ok(())
}
