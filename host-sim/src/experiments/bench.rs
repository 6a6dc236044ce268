//! `rollover bench`: simulation speed of the host-in-the-loop exploration on one thread.
//!
//! Runs the controller and the infant plant (2 ms physics, 20 ms tick, 146 Hill muscles,
//! rapier with enhanced determinism) for `--seconds` of simulated time and prints simulated
//! seconds per wall-clock second. rapier is built without its `parallel` feature, so this is
//! one thread.

use crate::body::{Body, BodyParams};
use crate::experiments::explore::{CommandKind, Explorer, parse_age};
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
    /// Simulated seconds (> 0).
    #[arg(long, default_value_t = 120.0, value_parser = super::commands::parse_seconds, allow_negative_numbers = true)]
    pub seconds: f64,
    /// Seed of the controller.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Solver iterations per physics step.
    #[arg(long, default_value_t = PlantConfig::default().solver_iterations)]
    pub solver_iterations: usize,
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let body = Body::new(BodyParams::at_age(args.age_months)).map_err(|e| anyhow!("{e}"))?;
    let config =
        PlantConfig { solver_iterations: args.solver_iterations, ..PlantConfig::default() };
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
    Ok(())
}
