//! `sweep.json` of `rollover sweep`: the grid of (age, seed) cells.

use super::nullable;
use serde::{Deserialize, Serialize};

/// sweep.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepRecord {
    /// Ages, months (the grid's outer loop).
    pub ages: Vec<f32>,
    /// Seeds (the inner loop).
    pub seeds: Vec<u64>,
    /// The cells' directory names, in grid order.
    pub cells: Vec<String>,
    /// Flags of each cell's demo after `--out DIR/cell --age-months A --seed S`.
    pub cell_flags: Vec<String>,
    /// Crate version of the binary that wrote it.
    pub version: String,
    /// Its git commit (`None` outside a checkout).
    #[serde(deserialize_with = "nullable")]
    pub git_commit: Option<String>,
}
