//! `rollover in-air`: the body floating without floor or gravity ([`PlantConfig::in_air`]),
//! from its build pose at rest, driven by a seed's random-walk commands (exactly the series of
//! `rollover commands --seed S --raw`), its link poses written after every tick.
//!
//! Without contact the only forces are the muscles', the joints' springs, dampers and limits,
//! and self-contact between links that are not jointed: `scripts/mujoco-bench.py --in-air`
//! drives the MuJoCo twin the same way (gravity 0, the floor's contacts off) and compares
//! every joint's rotation, so that a difference between the engines' rolls can be put on
//! the trunk's contact with the floor or on the limbs (issue 25). `--solver-iterations` and
//! `--physics-step-ms` change one setting of rapier, for the spread within one engine.
//! Writes `--out` ([`crate::results::in_air::Summary`]).

use crate::body::{Body, BodyParams, mjcf};
use crate::output;
use crate::plant::{InfantPlant, PlantConfig};
use crate::results::in_air::Summary;
use anyhow::{Result, anyhow};
use rollover_core::config::{MUSCLES, TICK_S, TICKS_PER_SECOND};
use rollover_core::{DriftParams, RandomWalkDrift};
use std::path::PathBuf;

/// Arguments of `rollover in-air`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Simulated seconds, 0-600.
    #[arg(long, default_value_t = 10.0, value_parser = parse_seconds)]
    pub seconds: f64,
    /// Seed of the random walk.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Age of the infant model in months, 0-12.
    #[arg(long, default_value_t = 5.0, value_parser = crate::cli::parse_age)]
    pub age_months: f32,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    /// The rapier plant's settings, where they differ from the default.
    #[command(flatten)]
    pub plant: crate::cli::PlantVariant,
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("not a number: {s}"))?;
    if v > 0.0 && v <= 600.0 { Ok(v) } else { Err("must be in (0, 600] s".into()) }
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    output::prepare_file(&args.out)?;
    let body = Body::new(BodyParams::at_age(args.age_months)).map_err(|e| anyhow!("{e}"))?;
    let config = args.plant.apply(PlantConfig { in_air: true, ..PlantConfig::default() });
    let mut plant = InfantPlant::new(&body, config).map_err(|e| anyhow!("{e}"))?;
    let mut generator = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, args.seed)
        .map_err(|e| anyhow!("random walk: {e}"))?;
    let ticks = (args.seconds * TICKS_PER_SECOND as f64).round().max(1.0) as u64;
    let mut poses = vec![plant.link_pose_arrays()];
    let mut column = [0.0f32; MUSCLES];
    for t in 0..ticks {
        generator.step_into(&mut column);
        plant.tick(&column).map_err(|e| anyhow!("in the air, tick {}: {e}", t + 1))?;
        poses.push(plant.link_pose_arrays());
    }
    let mut parents = vec![None; body.links.len()];
    for j in &body.joints {
        parents[j.child] = Some(j.parent);
    }
    let summary = Summary {
        age_months: args.age_months,
        seed: args.seed,
        ticks,
        tick_s: TICK_S,
        solver_iterations: config.solver_iterations as u32,
        physics_step_s: config.physics_step_s,
        links: body.links.iter().map(|l| mjcf::mj_name(&l.name)).collect(),
        parents,
        poses,
    };
    output::write_json(&args.out, &summary)?;
    println!(
        "{} ticks in the air (no floor, no gravity), seed {}, {} solver iterations, {} s steps; wrote {}",
        ticks,
        args.seed,
        summary.solver_iterations,
        summary.physics_step_s,
        args.out.display()
    );
    Ok(())
}
