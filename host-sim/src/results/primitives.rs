//! `primitives.json` of `rollover primitives`: every transition's Fisher weight map and
//! primitive (the paper's section 3.4) and the consolidation's work.

use serde::{Deserialize, Serialize};

/// The consolidation of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The run directory.
    pub run: String,
    /// Whether the run finished: its trace has an end marker and its summary.json says
    /// `"complete": true`. False for an interrupted run, whose primitives come from the
    /// ticks it recorded.
    pub complete: bool,
    /// Why the run is not complete. Written only then, so absent means complete.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub incomplete_reason: Option<String>,
    /// Which trials were consolidated ("batch-states", "final-states", "online").
    pub memory: String,
    /// The states the trials were segmented with ("A at 132.9 deg", ...).
    pub stable_states: Vec<String>,
    /// Accumulated contribution C of eq. 13 of the library.
    pub contribution: f32,
    /// Every transition with trials.
    pub transitions: Vec<TransitionOut>,
    /// The library's file name.
    pub library: String,
    /// Its size, bytes.
    pub library_bytes: usize,
    /// Primitives in the library.
    pub primitives: usize,
    /// Consolidation calls.
    pub consolidation_calls: u64,
    /// Most ops of one call.
    pub consolidation_max_call_ops: u32,
    /// Ops of every call.
    pub consolidation_total_ops: u64,
    /// Wall time of every call, s.
    pub consolidation_wall_seconds: f64,
    /// Ops asked for per call.
    pub consolidation_ops_per_call: u32,
    /// Wall time per call.
    pub consolidation_timing: SliceTiming,
    /// With `--memory online` on a run whose controller consolidated by itself
    /// (`explore --explore-seconds`): whether its own library has the same bytes as this one.
    /// Written only then (absent: it did not consolidate, or another contribution was asked
    /// for).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_as_controller_library: Option<bool>,
}

/// One transition's map and primitive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransitionOut {
    /// "AtoB", ...
    pub transition: String,
    /// The side the start state is left by: "next" (increasing theta) or "prev"; with two
    /// states both sides lead to the other one.
    pub direction: String,
    /// "built", "too_few_trials", "fisher_failed: ..." or "primitive_failed: ...".
    pub status: String,
    /// Successful trials consolidated.
    pub successes: u8,
    /// Failed trials consolidated.
    pub failures: u8,
    /// Successes the memory saw over the run.
    pub lifetime_successes: u32,
    /// Failures the memory saw over the run.
    pub lifetime_failures: u32,
    /// Muscles (146).
    pub muscles_total: usize,
    /// Muscles with a non-zero weight.
    pub muscles_active: u16,
    /// Muscles kept at 0.85 / 0.90 / 0.95 (eq. 13; empty without a map).
    pub muscles_kept: Vec<Kept>,
    /// Eigenvalue of the map.
    pub eigenvalue: f32,
    /// Whether its primitive is in the library.
    pub in_library: bool,
}

/// Muscles kept at one contribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Kept {
    /// Accumulated contribution C.
    pub contribution: f64,
    /// Muscles kept.
    pub muscles: u32,
}

/// Wall time of a consolidation in the controller's slices.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SliceTiming {
    /// All calls, s.
    pub total_s: f64,
    /// Median call, us.
    pub median_call_us: f64,
    /// 99th percentile call, us.
    pub p99_call_us: f64,
    /// Slowest call, us (includes the scheduler preempting this process).
    pub max_call_us: f64,
}
