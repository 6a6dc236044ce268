//! `rollover commands`: the random walk with a drift alone, for 146 muscles (paper, Fig. 3-4).
//!
//! Writes DIR/summary.json (`muscles`, `ticks`, `seed`, `seconds`, `mean_command`,
//! `zero_fraction`, `one_fraction`, the parameters), DIR/commands.png (four muscles' commands
//! over the first 20 s, like Fig. 3) and DIR/command_distribution.png (the distribution of all
//! commands, like Fig. 4).
//!
//! With `--raw` it also writes DIR/commands.f32, every tick's commands for driving another
//! simulator with exactly this series (`scripts/mujoco-bench.py` does): a 32-byte header, then
//! `ticks` rows of `muscles` little-endian `f32`, row t being the commands the controller sends
//! on tick t (a controller exploring with the same seed sends this same series:
//! `Controller` steps one `RandomWalkDrift` of `DriftParams::PAPER` and its seed per explore
//! tick; with `--shuffled`, the series `rollover explore --commands shuffled` drives the
//! body with). Header, all little-endian: the magic `RLVRCMD1` (8 bytes), `muscles` (u32),
//! the tick in microseconds (u32, 20000), `ticks` (u64), `seed` (u64). See [`RAW_MAGIC`].

use crate::engine::ShuffledSeries;
use crate::figures::{self, Series};
use crate::output;
use crate::results::commands::Summary;
use anyhow::{Context, Result};
use rollover_core::config::{MUSCLES, TICK_S, TICKS_PER_SECOND};
use rollover_core::{DriftParams, RandomWalkDrift};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `rollover commands`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Simulated seconds to generate (> 0).
    #[arg(long, default_value_t = 60.0, value_parser = crate::cli::parse_seconds, allow_negative_numbers = true)]
    pub seconds: f64,
    /// Seed of the generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Drift B per 20 ms step (>= 0).
    #[arg(long, default_value_t = DriftParams::PAPER.drift, value_parser = crate::cli::non_negative_f32)]
    pub drift: f32,
    /// Step deviation sigma (> 0).
    #[arg(long, default_value_t = DriftParams::PAPER.sigma, value_parser = crate::cli::positive_f32)]
    pub sigma: f32,
    /// Also write DIR/commands.f32, the raw series (header + ticks x muscles f32 LE), streamed
    /// to disk; with --seconds at most 1e5 (2.9 GB).
    #[arg(long)]
    pub raw: bool,
    /// The series shuffled in time, exactly as `rollover explore --commands shuffled` drives
    /// the body ([`crate::engine::ShuffledSeries`]: the paper's walk, so with the default
    /// --drift and --sigma only).
    #[arg(long)]
    pub shuffled: bool,
}

/// Magic of the raw command file (first 8 bytes of DIR/commands.f32).
pub const RAW_MAGIC: [u8; 8] = *b"RLVRCMD1";
/// Length of the raw command file's header, bytes.
pub const RAW_HEADER_LEN: usize = 32;
/// Most simulated seconds `--raw` writes: 5,000,000 ticks x 146 x 4 bytes = 2.9 GB.
pub const MAX_RAW_SECONDS: f64 = 1e5;

/// The raw file's header for `ticks` rows of `MUSCLES` commands generated from `seed`.
pub fn raw_header(ticks: u64, seed: u64) -> [u8; RAW_HEADER_LEN] {
    let mut h = [0u8; RAW_HEADER_LEN];
    h[..8].copy_from_slice(&RAW_MAGIC);
    h[8..12].copy_from_slice(&(MUSCLES as u32).to_le_bytes());
    h[12..16].copy_from_slice(&(rollover_core::config::TICK_US as u32).to_le_bytes());
    h[16..24].copy_from_slice(&ticks.to_le_bytes());
    h[24..32].copy_from_slice(&seed.to_le_bytes());
    h
}

/// Number of bins of the command distribution (Fig. 4): 0.01 wide over [0, 1], with the
/// clipped values at exactly 0 and 1 falling in the first and last bins.
const DISTRIBUTION_BINS: usize = 100;
/// Seconds of Fig. 3's time series.
const FIG3_SECONDS: f64 = 20.0;
/// Muscles drawn in Fig. 3.
const FIG3_MUSCLES: [usize; 4] = [0, 1, 2, 3];

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    if args.raw && args.seconds > MAX_RAW_SECONDS {
        return Err(crate::cli::UsageError(format!(
            "--raw writes at most --seconds {MAX_RAW_SECONDS:e} ({:.1} GB), got {}",
            MAX_RAW_SECONDS * TICKS_PER_SECOND as f64 * (MUSCLES * 4) as f64 / 1e9,
            args.seconds
        ))
        .into());
    }
    let params = DriftParams { drift: args.drift, sigma: args.sigma, ..DriftParams::PAPER };
    let most = crate::experiments::explore::MAX_SHUFFLED_SECONDS;
    if args.shuffled && args.seconds > most {
        return Err(crate::cli::UsageError(format!(
            "--shuffled holds its series in memory: --seconds at most {most:e}, got {}",
            args.seconds
        ))
        .into());
    }
    if args.shuffled && params != DriftParams::PAPER {
        return Err(crate::cli::UsageError(
            "--shuffled shuffles the paper's walk: no --drift or --sigma with it".into(),
        )
        .into());
    }
    let mut generator = RandomWalkDrift::<MUSCLES>::new(params, args.seed)
        .map_err(|e| crate::cli::UsageError(format!("invalid random walk: {e}")))?;
    let dir = output::prepare_dir(&args.out)?;
    let ticks = (args.seconds * TICKS_PER_SECOND as f64).round().max(1.0) as u64;
    let fig3_ticks = ((FIG3_SECONDS * TICKS_PER_SECOND as f64) as u64).min(ticks);
    let shuffled = if args.shuffled { Some(ShuffledSeries::new(args.seed, ticks)?) } else { None };

    let mut sum = 0f64;
    let mut zeros = 0u64;
    let mut ones = 0u64;
    let mut bins = [0u64; DISTRIBUTION_BINS];
    let mut traces: Vec<Vec<(f64, f64)>> = vec![Vec::new(); FIG3_MUSCLES.len()];
    // The raw series is streamed into a temporary file and moved into place at the end.
    let raw_path = dir.join("commands.f32");
    let mut raw = if args.raw {
        output::check_target(&raw_path)?;
        let (tmp, file) = output::create_partial(&raw_path, None)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        w.write_all(&raw_header(ticks, args.seed))
            .with_context(|| format!("cannot write {}", raw_path.display()))?;
        Some((tmp, w))
    } else {
        None
    };
    let mut row = [0u8; MUSCLES * 4];
    let mut m = [0.0f32; MUSCLES];
    for t in 0..ticks {
        match &shuffled {
            Some(series) => m = *series.get(t),
            None => generator.step_into(&mut m),
        }
        if let Some((tmp, w)) = raw.as_mut() {
            for (b, &a) in row.chunks_exact_mut(4).zip(m.iter()) {
                b.copy_from_slice(&a.to_le_bytes());
            }
            if let Err(e) = w.write_all(&row) {
                let _ = std::fs::remove_file(&*tmp);
                return Err(
                    anyhow::Error::new(e).context(format!("cannot write {}", raw_path.display()))
                );
            }
        }
        for &a in m.iter() {
            sum += a as f64;
            zeros += (a == 0.0) as u64;
            ones += (a == 1.0) as u64;
            let b = ((a as f64 * DISTRIBUTION_BINS as f64) as usize).min(DISTRIBUTION_BINS - 1);
            bins[b] += 1;
        }
        if t < fig3_ticks {
            for (trace, &i) in traces.iter_mut().zip(&FIG3_MUSCLES) {
                trace.push((t as f64 * TICK_S as f64, m[i] as f64));
            }
        }
    }
    let total = (ticks * MUSCLES as u64) as f64;
    let summary = Summary {
        muscles: MUSCLES,
        ticks,
        seconds: ticks as f64 / TICKS_PER_SECOND as f64,
        seed: args.seed,
        interval_s: params.interval_s,
        drift: params.drift,
        sigma: params.sigma,
        mean_command: sum / total,
        zero_fraction: zeros as f64 / total,
        one_fraction: ones as f64 / total,
    };

    let labels: Vec<String> = FIG3_MUSCLES.iter().map(|i| format!("muscle {i}")).collect();
    let series: Vec<Series<'_>> = traces
        .iter()
        .zip(&labels)
        .zip(figures::PALETTE)
        .map(|((points, label), color)| Series { label, points, color })
        .collect();
    figures::line_chart(
        &dir.join("commands.png"),
        &format!(
            "Random walk with a drift{} (dt = 20 ms, B = {}, sigma = {})",
            if args.shuffled { ", shuffled in time" } else { "" },
            params.drift,
            params.sigma
        ),
        "time [s]",
        "motor command",
        (0.0, fig3_ticks as f64 * TICK_S as f64),
        (0.0, 1.0),
        &series,
        &[],
    )?;
    let width = 1.0 / DISTRIBUTION_BINS as f64;
    let density: Vec<f64> = bins.iter().map(|&c| c as f64 / total / width).collect();
    figures::bar_chart(
        &dir.join("command_distribution.png"),
        &format!("Distribution of motor commands (mean {:.3})", summary.mean_command),
        "motor command",
        "probability density",
        0.0,
        width,
        &density,
    )?;
    if let Some((tmp, w)) = raw {
        let moved = w
            .into_inner()
            .map_err(|e| anyhow::Error::new(e.into_error()))
            .and_then(|f| f.sync_all().map_err(anyhow::Error::new))
            .and_then(|()| std::fs::rename(&tmp, &raw_path).map_err(anyhow::Error::new));
        if let Err(e) = moved {
            let _ = std::fs::remove_file(&tmp);
            return Err(e.context(format!("cannot write {}", raw_path.display())));
        }
    }
    output::write_json(&dir.join("summary.json"), &summary).context("writing summary.json")?;
    println!(
        "{} ticks x {} muscles: mean command {:.4}, {:.1} % at 0; wrote {}",
        ticks,
        MUSCLES,
        summary.mean_command,
        100.0 * summary.zero_fraction,
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use rollover_core::config::TICK_US;
    use rollover_core::{Controller, ControllerConfig, SensorFrame};

    /// The raw series is what an exploring controller of the same seed sends, tick for tick.
    #[test]
    fn raw_series_is_the_exploring_controllers() {
        let seed = 7;
        let mut g = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, seed).unwrap();
        let mut c = Box::new(
            Controller::<MUSCLES>::new(ControllerConfig {
                seed,
                drift: DriftParams::PAPER,
                ..ControllerConfig::default()
            })
            .unwrap(),
        );
        for t in 0..200u32 {
            // A slowly turning, never frozen gravity vector.
            let a = 0.01 * t as f32;
            let frame = SensorFrame {
                seq: t,
                time_us: t as u64 * TICK_US,
                gravity_head: [-9.81 * a.cos(), 9.81 * a.sin(), 0.5],
            };
            let out = c.tick(&frame).activation;
            let mut want = [0.0f32; MUSCLES];
            g.step_into(&mut want);
            assert_eq!(out, want, "tick {t}");
        }
        let h = raw_header(3, seed);
        assert_eq!(&h[..8], b"RLVRCMD1");
        assert_eq!(u32::from_le_bytes(h[8..12].try_into().unwrap()), 146);
        assert_eq!(u32::from_le_bytes(h[12..16].try_into().unwrap()), 20_000);
        assert_eq!(u64::from_le_bytes(h[16..24].try_into().unwrap()), 3);
        assert_eq!(u64::from_le_bytes(h[24..32].try_into().unwrap()), seed);
    }
}
