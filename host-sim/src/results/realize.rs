//! `realize.json` and `realize_poses.json` of `rollover realize`: the primitives played in the
//! body (the paper's section 3.4.2, Fig. 15-16).

use super::{f32s_with_nan, nullable};
use serde::{Deserialize, Serialize};

/// realize.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The run directory.
    pub run: String,
    /// Which trials the primitives come from.
    pub memory: String,
    /// The executor's policy after a primitive's window ("rest", "hold-last", "continue").
    pub after_window: String,
    /// Random masks per transition and level.
    pub random_masks_per_level: u32,
    /// The states ("A at 132.9 deg", ...).
    pub stable_states: Vec<String>,
    /// Start postures asked for per transition and level.
    pub starts_requested: u32,
    /// Every built transition.
    pub transitions: Vec<TransitionOut>,
    /// Every chain played.
    pub chains: Vec<ChainOut>,
    /// Requested chains the library could not play, with why.
    pub unavailable_chains: Vec<String>,
    /// Ticks of the exploration simulated again for the start postures.
    pub resimulated_ticks: u64,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// How realisations from a set of starts ended.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Realisations.
    pub starts: u32,
    /// Reached the target.
    pub reached: u32,
    /// Timed out while playing.
    pub timed_out: u32,
    /// Timed out waiting for the start state.
    pub start_timed_out: u32,
    /// Faulted (or did not run).
    pub faulted: u32,
}

/// One transition at one contribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelOut {
    /// Accumulated contribution C.
    pub contribution: f64,
    /// Muscles its mask keeps.
    pub muscles_kept: u32,
    /// The Fisher mask from every start.
    #[serde(flatten)]
    pub counts: Counts,
    /// Median ticks from the start of playing to the target, over the reached starts.
    #[serde(deserialize_with = "nullable")]
    pub median_ticks_to_target: Option<u32>,
    /// Random masks of the same size from the same starts (`--random-masks` per level).
    pub random_masks: Counts,
}

/// One built transition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransitionOut {
    /// "AtoB", ...
    pub transition: String,
    /// Departure tick of the trial whose commands the primitive plays.
    pub representative_departure_tick: u64,
    /// Ticks of the start postures.
    pub start_ticks: Vec<u64>,
    /// Per contribution.
    pub levels: Vec<LevelOut>,
    /// Every muscle at the stationary mean from the same starts, for as long as a step may
    /// play.
    pub control: Counts,
    /// The representative replayed from its own start (the determinism check; `None`: its
    /// window's start tick is not in the trace).
    #[serde(deserialize_with = "nullable")]
    pub own_replay: Option<OwnOut>,
    /// For each stored success: ticks from its departure to its entry into the target
    /// region in the recorded run (the window covers
    /// [`TRIAL_AFTER`](rollover_core::config::TRIAL_AFTER) of them).
    pub success_entry_ticks: Vec<u32>,
    /// The representative's entry, ticks after its departure.
    #[serde(deserialize_with = "nullable")]
    pub representative_entry_ticks: Option<u32>,
}

/// The representative replayed from its own start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct OwnOut {
    /// Window ticks whose theta equals the recorded bits (all of them when the body and the
    /// primitive reproduce the run).
    pub theta_equal_ticks: u32,
    /// Ticks of the window.
    pub window_ticks: u16,
    /// Target reached with the rest command after the window.
    pub reached: bool,
}

/// One step of a chain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepOut {
    /// Index in the chain.
    pub step: u8,
    /// "AtoB", ...
    pub transition: String,
    /// This step from every run of the chain.
    #[serde(flatten)]
    pub counts: Counts,
}

/// One chain (Fig. 15-16).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChainOut {
    /// The states, "C,B,C" or "longest".
    pub sequence: String,
    /// Contribution of its primitives.
    pub contribution: f64,
    /// Runs.
    pub runs: u32,
    /// Runs that reached every step.
    pub complete: u32,
    /// Per step.
    pub steps: Vec<StepOut>,
    /// Its figure's file name.
    pub figure: String,
}

/// realize_poses.json: the body's poses during a few realisations, for the animation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Poses {
    /// Seconds between frames.
    pub dt_s: f32,
    /// Link names, in the order of a frame's poses.
    pub links: Vec<String>,
    /// The realisations.
    pub clips: Vec<Clip>,
}

/// One realisation's poses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Clip {
    /// What was played, from where, and how it ended.
    pub title: String,
    /// Per frame, per link: `[x, y, z, qx, qy, qz, qw]`.
    pub frames: Vec<Vec<[f32; 7]>>,
    /// Head direction per frame, degrees (NaN: undefined, `null` in the file).
    #[serde(deserialize_with = "f32s_with_nan")]
    pub theta_deg: Vec<f32>,
}
