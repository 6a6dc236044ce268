//! `summary.json` of `rollover explore`: one body run, written last (a run without it did not
//! finish; an interrupted one has `"complete": false`).

use super::nullable;
use crate::engine::CommandKind;
use crate::pil::PilReport;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Whether the run went to its last tick.
    pub complete: bool,
    /// Why it stopped early (`None` when complete).
    #[serde(deserialize_with = "nullable")]
    pub error: Option<String>,
    /// Age of the body, months.
    pub age_months: f32,
    /// Simulated seconds (of the ticks that ran).
    pub seconds: f64,
    /// Seed of the controller's generator (and of the shuffle).
    pub seed: u64,
    /// What drove the body.
    pub commands: CommandKind,
    /// Ticks that ran.
    pub ticks: u64,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// The controller's fault counters.
    pub faults: FaultSummary,
    /// Body mass, kg.
    pub mass_kg: f32,
    /// Crown-heel length, m.
    pub height_m: f32,
    /// Muscles.
    pub muscles: usize,
    /// Degrees of freedom.
    pub dof: usize,
    /// Physics step, s.
    pub physics_step_s: f32,
    /// Solver iterations per physics step. Absent (`None`) in runs recorded before it was
    /// written, whose plant had 3 (issue 25 made it 8), so it may really be missing.
    #[serde(default)]
    pub solver_iterations: Option<u32>,
    /// Factor on every muscle's maximum force.
    pub strength: f32,
    /// Peaks of the smoothed theta histogram.
    pub peak_count: usize,
    /// The peaks, by position.
    pub peaks: Vec<Peak>,
    /// Moves between the peaks' regions.
    pub region_transitions: u64,
    /// Largest joint separation seen at a keyframe, m.
    pub max_joint_separation_m: f32,
    /// Largest link speed seen at a keyframe, m/s.
    pub max_link_speed_m_s: f32,
    /// Width of the histogram's Gaussian smoothing, deg.
    pub histogram_smoothing_deg: f64,
    /// The controller's own consolidation and execution (`None` without `--explore-seconds`).
    #[serde(deserialize_with = "nullable")]
    pub execution: Option<Execution>,
    /// Where the controller ran and what the link did. Runs written before the processor in
    /// the loop existed have no such field, and ran on the host: that is its default.
    #[serde(default)]
    pub controller: ControllerRun,
}

/// `controller` of summary.json: where the controller ran (`--controller`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerRun {
    /// `host` (the host build of the core) or `m4f` (the Cortex-M4F image under QEMU).
    pub site: ControllerSite,
    /// [`rollover_core::digest::LearningDigest::value`] of what the controller learned by the
    /// end of the run (states, transition memory, library), hex: equal on both sites for the
    /// same seed and settings. `None` when the run stopped on a link fault.
    #[serde(deserialize_with = "nullable")]
    pub learning_digest: Option<String>,
    /// Ticks the target did not answer in time (the body got the safe command).
    pub unanswered_ticks: u64,
    /// run.trace holds the controller's answers up to this tick only: the next was not
    /// answered, and whether the target ran it is unknown (`None`: the trace is whole).
    #[serde(deserialize_with = "nullable")]
    pub run_trace_ends_after_tick: Option<u64>,
    /// The link's counters, round trips and instructions per tick (`m4f` only).
    #[serde(deserialize_with = "nullable")]
    pub link: Option<PilReport>,
}

/// Where the controller runs: `--controller` of `rollover explore`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerSite {
    /// The host build of the core, in the same process.
    #[default]
    Host,
    /// The Cortex-M4F image `rollover-m4f-pil` under QEMU, every tick over its UART.
    M4f,
}

/// `faults` of summary.json: `total` and one count per [`rollover_core::Fault`] kind, by its
/// name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultSummary(pub BTreeMap<String, u64>);

/// A detected peak of the theta density.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// Position, deg in [0, 360).
    pub center_deg: f64,
    /// Smoothed density at the peak, per degree.
    pub density_per_deg: f64,
    /// Prominence over the higher flanking minimum, per degree.
    pub prominence_per_deg: f64,
    /// Region: from `lo_deg` to `hi_deg` (going up, wrapping at 360): where the smoothed
    /// density stays above half the peak, at most halfway to the neighbouring peaks.
    pub lo_deg: f64,
    /// Upper end of the region, deg.
    pub hi_deg: f64,
}

/// What the controller did after exploring, in the same body run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Execution {
    /// Ticks of exploration before the controller consolidated.
    pub explore_ticks: u64,
    /// Tick its consolidation finished (`None`: it did not within the run).
    #[serde(deserialize_with = "nullable")]
    pub consolidated_at_tick: Option<u64>,
    /// The primitives it made ("AtoB", ...).
    pub primitives: Vec<String>,
    /// The chain asked for (`--then-execute`), or `None`.
    #[serde(deserialize_with = "nullable")]
    pub requested: Option<String>,
    /// The chain played: the route from the resting state, then the requested chain.
    #[serde(deserialize_with = "nullable")]
    pub played: Option<String>,
    /// Tick the chain started.
    #[serde(deserialize_with = "nullable")]
    pub started_at_tick: Option<u64>,
    /// Why the chain could not be played.
    #[serde(deserialize_with = "nullable")]
    pub refused: Option<String>,
    /// Every step: transition, outcome, ticks waiting and playing.
    pub steps: Vec<ExecutedStep>,
    /// Steps that reached their target.
    pub reached: usize,
}

/// One step the executor played.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExecutedStep {
    /// "AtoB", ...
    pub transition: String,
    /// "reached", "timed-out", "start-timed-out", "faulted" or "not-run".
    pub outcome: String,
    /// Ticks waiting for the start state.
    pub wait_ticks: u32,
    /// Ticks playing.
    pub play_ticks: u32,
}
