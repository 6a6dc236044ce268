//! `demo.json` of `rollover demo`: the configuration, every stage, the provenance and the
//! facts of the run; `"finished": true` once the demo is over.

use super::nullable;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// demo.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DemoRecord {
    /// Whether every stage ran and no simulation stage failed.
    pub finished: bool,
    /// Crate version of the binary that ran it.
    pub version: String,
    /// Its git commit (`None` outside a checkout).
    #[serde(deserialize_with = "nullable")]
    pub git_commit: Option<String>,
    /// The configuration actually run.
    pub config: Config,
    /// The `rollover demo` command line that reproduces it.
    pub command_line: String,
    /// The same stages as separate commands.
    pub equivalent_commands: Vec<String>,
    /// Every stage, in order.
    pub stages: Vec<StageRecord>,
    /// Wall time, s.
    pub wall_s: f64,
    /// What the result files say (as when the record was written).
    pub facts: RunFacts,
}

/// The configuration actually run (defaults and --quick resolved).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// Age, months.
    pub age_months: f32,
    /// Random walk, simulated s.
    pub seconds: f64,
    /// Shuffled control, simulated s (`None` with --skip-controls).
    #[serde(deserialize_with = "nullable")]
    pub shuffled_seconds: Option<f64>,
    /// Commands-only run, s (`None` with --skip-controls).
    #[serde(deserialize_with = "nullable")]
    pub commands_seconds: Option<f64>,
    /// Seed.
    pub seed: u64,
    /// --quick.
    pub quick: bool,
    /// Realize starts.
    pub starts: u32,
    /// Realize contributions.
    pub contributions: String,
    /// Chains.
    pub sequences: Vec<String>,
    /// Realize threads.
    pub realize_jobs: u32,
    /// Iterations of the command-authority search (0: stored successes and control only).
    /// Absent from demo.json files written before the authority stage, which read as 0.
    #[serde(default)]
    pub authority_iterations: u32,
}

/// One stage's record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// Stage name.
    pub name: String,
    /// "ok", "failed" or "skipped".
    pub status: String,
    /// Wall time, s.
    pub wall_s: f64,
    /// Key figure (or the error / why it was skipped).
    pub result: String,
    /// The equivalent command line.
    pub command: String,
}

/// What the report and the sweep know about a demo directory, from its result files
/// ([`crate::experiments::report::facts`]). A field is `None` (or empty) when its file is missing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunFacts {
    /// Stationary mean command of `rollover commands` (paper 0.18).
    #[serde(deserialize_with = "nullable")]
    pub mean_command: Option<f64>,
    /// Fraction of commands at 0.
    #[serde(deserialize_with = "nullable")]
    pub zero_fraction: Option<f64>,
    /// Random walk: simulated seconds.
    #[serde(deserialize_with = "nullable")]
    pub explore_seconds: Option<f64>,
    /// Random walk: simulation speed.
    #[serde(deserialize_with = "nullable")]
    pub real_time_factor: Option<f64>,
    /// Random walk: peaks of the smoothed histogram (explore's detector), degrees.
    #[serde(deserialize_with = "nullable")]
    pub peaks_deg: Option<Vec<f64>>,
    /// Random walk: moves between peak regions.
    #[serde(deserialize_with = "nullable")]
    pub region_transitions: Option<u64>,
    /// Random walk: batch (EM + MDL) stable states, (label, peak deg).
    #[serde(deserialize_with = "nullable")]
    pub stable_states: Option<Vec<(String, f64)>>,
    /// Random walk: streaming stable states at the end of the run.
    #[serde(deserialize_with = "nullable")]
    pub streaming_states: Option<Vec<(String, f64)>>,
    /// Shuffled: peaks of the smoothed histogram.
    #[serde(deserialize_with = "nullable")]
    pub shuffled_peaks_deg: Option<Vec<f64>>,
    /// Shuffled: batch stable states.
    #[serde(deserialize_with = "nullable")]
    pub shuffled_stable_states: Option<Vec<(String, f64)>>,
    /// Table 1 of this run.
    pub transitions: BTreeMap<String, TrialCounts>,
    /// Online/offline label agreement.
    #[serde(deserialize_with = "nullable")]
    pub label_agreement: Option<f64>,
    /// Primitives in the library (`None`: primitives did not run).
    #[serde(deserialize_with = "nullable")]
    pub primitives: Option<u64>,
    /// Per transition of primitives.json.
    pub primitive_transitions: Vec<PrimitiveFacts>,
    /// Mean over the built transitions of the fraction of muscles kept at 90 %.
    #[serde(deserialize_with = "nullable")]
    pub kept_fraction_90: Option<f64>,
    /// Realisation per contribution (`None`: realize did not run).
    #[serde(deserialize_with = "nullable")]
    pub realize_levels: Option<Vec<LevelFacts>>,
    /// The control (every muscle at the stationary mean), reached / starts.
    #[serde(deserialize_with = "nullable")]
    pub realize_control: Option<(u64, u64)>,
    /// Per transition and contribution: (transition, contribution, reached, starts).
    pub realize_rows: Vec<(String, f64, u64, u64)>,
    /// Chains.
    pub chains: Vec<ChainFacts>,
    /// Requested chains the library could not play.
    pub unavailable_chains: Vec<String>,
    /// What open-loop commands can do in the body (`None`: authority did not run). Absent
    /// from records written before the authority stage, which read as `None`.
    #[serde(default)]
    pub authority: Option<AuthorityFacts>,
}

/// authority.json, pooled over the transitions and per transition.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AuthorityFacts {
    /// Held-out starts, summed over the transitions.
    pub starts: u64,
    /// The control from the held-out starts, reached (summed).
    pub control: u64,
    /// The best stored success of each transition, reached (summed).
    pub stored_best: u64,
    /// The searched sequence from the held-out starts: (reached, starts) summed, `None`
    /// when the search did not run.
    #[serde(deserialize_with = "nullable")]
    pub search: Option<(u64, u64)>,
    /// Per transition: (transition, held-out starts, control, stored best, median, worst,
    /// search reached or -1).
    pub rows: Vec<(String, u64, u64, i64, i64, i64, i64)>,
}

/// Success and failure counts of one transition (Table 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrialCounts {
    /// Online (the controller's streaming states) successes.
    pub online_success: u64,
    /// Online failures.
    pub online_failure: u64,
    /// Offline (batch states) successes.
    pub offline_success: u64,
    /// Offline failures.
    pub offline_failure: u64,
}

/// Reached / started at one contribution, summed over the transitions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LevelFacts {
    /// Accumulated contribution C.
    pub contribution: f64,
    /// Starts over every transition.
    pub starts: u64,
    /// Reached the target.
    pub reached: u64,
    /// Mean over transitions of reached / starts.
    #[serde(deserialize_with = "nullable")]
    pub mean_success: Option<f64>,
}

/// One transition of primitives.json.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PrimitiveFacts {
    /// "AtoB", ...
    pub transition: String,
    /// "built", "too_few_trials", ...
    pub status: String,
    /// Successful trials consolidated.
    pub successes: u64,
    /// Failed trials consolidated.
    pub failures: u64,
    /// (contribution, muscles kept) at 0.85 / 0.9 / 0.95.
    pub kept: Vec<(f64, u64)>,
}

/// One chain's outcome.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChainFacts {
    /// The sequence of states.
    pub sequence: String,
    /// Contribution of its primitives.
    pub contribution: f64,
    /// Runs.
    pub runs: u64,
    /// Runs reaching every step.
    pub complete: u64,
    /// Steps reached / started, per step.
    pub steps: Vec<(String, u64, u64)>,
}
