//! `authority.json` of `rollover authority`: what open-loop command sequences can do in the
//! body, per transition (issue 24, item 1).

use super::nullable;
use serde::{Deserialize, Serialize};

/// authority.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The run directory.
    pub run: String,
    /// Which trials the stored successes come from.
    pub memory: String,
    /// The states ("A at 132.9 deg", ...).
    pub stable_states: Vec<String>,
    /// Held-out start postures asked for per transition.
    pub starts_requested: u32,
    /// Ticks a sequence may play (its columns, then the last one held) before it counts as
    /// not arrived.
    pub play_ticks: u32,
    /// The search's settings.
    pub search: SearchSettings,
    /// Every transition with a stored success.
    pub transitions: Vec<TransitionAuthority>,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// The cross-entropy search's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchSettings {
    /// Iterations (0: no search).
    pub iterations: u32,
    /// Candidates per iteration.
    pub population: u32,
    /// Elite candidates per iteration (whose mean and spread the next iteration samples).
    pub elite: u32,
    /// Training starts each candidate is scored on per iteration.
    pub batch: u32,
    /// Piecewise-constant segments of the sequence, per muscle group.
    pub segments: u32,
    /// Ticks of the sequence (then its last column is held).
    pub sequence_ticks: u32,
    /// Muscle groups (one command per side, joint and action).
    pub groups: u32,
    /// The search's random seed.
    pub seed: u64,
}

/// One transition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransitionAuthority {
    /// "AtoB", ...
    pub transition: String,
    /// Ticks of the held-out starts (indices into the run's ticks, 0-based).
    pub held_out_ticks: Vec<u64>,
    /// Ticks of the training starts of the search (disjoint from the held-out ones).
    pub training_ticks: Vec<u64>,
    /// Every muscle at the stationary mean from the held-out starts, for as long as a
    /// sequence plays: how often the body gets there by itself.
    pub control_reached: u32,
    /// Every stored success's recorded commands, from its window's first column to its
    /// confirmed arrival, played from the held-out starts.
    pub stored: Vec<StoredSuccess>,
    /// Of `stored`: the most, the median and the fewest held-out starts reached.
    #[serde(deserialize_with = "nullable")]
    pub stored_best: Option<u32>,
    /// See `stored_best`.
    #[serde(deserialize_with = "nullable")]
    pub stored_median: Option<u32>,
    /// See `stored_best`.
    #[serde(deserialize_with = "nullable")]
    pub stored_worst: Option<u32>,
    /// The stored success chosen by its arrivals from the training starts (the most; ties:
    /// the shortest transit), as a representative could be chosen by practice: its index in
    /// `stored` and its held-out arrivals, judged on starts its choice never saw.
    #[serde(deserialize_with = "nullable")]
    pub robust_choice: Option<RobustChoice>,
    /// The search (`None` when it did not run).
    #[serde(deserialize_with = "nullable")]
    pub search: Option<SearchOut>,
}

/// The stored success chosen on the training starts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustChoice {
    /// Index into `stored`.
    pub index: u32,
    /// Training starts it reached.
    pub training_reached: u32,
    /// Training starts played.
    pub training_starts: u32,
    /// Held-out starts it reached.
    pub held_out_reached: u32,
}

/// One stored success played from the held-out starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredSuccess {
    /// Its departure tick in the run.
    pub departure_tick: u64,
    /// Ticks from its departure to its entry into the target in the run.
    #[serde(deserialize_with = "nullable")]
    pub entry_ticks: Option<u32>,
    /// Columns played (window start to arrival).
    pub sequence_ticks: u32,
    /// Held-out starts reached.
    pub reached: u32,
    /// Held-out starts played.
    pub starts: u32,
}

/// What the search found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchOut {
    /// Per iteration: the share of (candidate, start) plays that arrived, and the mean and
    /// best candidate score.
    pub curve: Vec<SearchIteration>,
    /// The chosen sequence's arrivals from all training starts.
    pub training_reached: u32,
    /// Training starts.
    pub training_starts: u32,
    /// The chosen sequence's arrivals from the held-out starts.
    pub held_out_reached: u32,
    /// Held-out starts.
    pub held_out_starts: u32,
    /// Median ticks to arrival from the held-out starts that arrived.
    #[serde(deserialize_with = "nullable")]
    pub held_out_median_ticks: Option<u32>,
    /// The chosen sequence: per group (in `group_names` order), its level per segment, in
    /// [0, 1].
    pub levels: Vec<Vec<f32>>,
    /// The groups' names ("left hip flexion", ...).
    pub group_names: Vec<String>,
}

/// One iteration of the search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchIteration {
    /// Plays that arrived, over all candidates and batch starts.
    pub arrived_share: f64,
    /// Mean candidate score.
    pub mean_score: f64,
    /// Best candidate score.
    pub best_score: f64,
}
