//! `summary.json` of `rollover commands`: the random walk with a drift alone.

use serde::{Deserialize, Serialize};

/// The command series' statistics (Fig. 4) and its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Muscles (146).
    pub muscles: usize,
    /// Ticks generated.
    pub ticks: u64,
    /// Simulated seconds.
    pub seconds: f64,
    /// Seed of the generator.
    pub seed: u64,
    /// Tick, s.
    pub interval_s: f32,
    /// Drift B per tick.
    pub drift: f32,
    /// Step deviation sigma.
    pub sigma: f32,
    /// Mean over every muscle and tick (paper: 0.18, the stationary mean).
    pub mean_command: f64,
    /// Fraction of commands at exactly 0.
    pub zero_fraction: f64,
    /// Fraction of commands at exactly 1.
    pub one_fraction: f64,
}
