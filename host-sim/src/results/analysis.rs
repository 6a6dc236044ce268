//! `analysis.json` of `rollover analyze`: the stable states, online and offline, and the
//! trials between them (the paper's section 3.3, Table 1).

use super::nullable;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The analysis of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Analysis {
    /// Ticks of the trace.
    pub ticks: usize,
    /// Ticks without a defined theta.
    pub undefined_ticks: usize,
    /// Correlation time of theta, ticks.
    pub tau_ticks: f64,
    /// Effective samples of the MDL.
    pub n_eff: f64,
    /// The batch reference's states.
    pub stable_states: Vec<StateOut>,
    /// The core's online states at the end of the run.
    pub streaming_states: Vec<StateOut>,
    /// The batch fit.
    pub mixture: MixtureOut,
    /// The online fit at the end of the run.
    pub streaming_mixture: MixtureOut,
    /// Per transition name ("AtoB", ...), online and offline trials.
    pub transitions: BTreeMap<String, TransitionOut>,
    /// Online trials (the final labelling epoch).
    pub online_trials: usize,
    /// Offline trials (the whole trace against the batch states).
    pub offline_trials: usize,
    /// Fraction of online trials the offline segmentation labels the same (`None` without
    /// online trials).
    #[serde(deserialize_with = "nullable")]
    pub label_agreement: Option<f64>,
    /// How the online trials compare with the offline ones.
    pub agreement_breakdown: Agreement,
    /// Per batch state, the distance to the nearest online peak, deg (`None` when the two
    /// have different numbers of states).
    #[serde(deserialize_with = "nullable")]
    pub peak_differences_deg: Option<Vec<f64>>,
    /// The trials the online memory holds at the end, against the offline segmentation.
    pub stored_trials: usize,
    /// How the stored trials compare with the offline ones.
    pub stored_agreement: Agreement,
    /// Every relabelling and what the memory kept and lost.
    pub relabelings: Vec<RelabelOut>,
    /// The online memory's drop, overwrite, relabel and eviction counters, by name.
    pub memory_counters: BTreeMap<String, u32>,
}

/// A stable state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateOut {
    /// "A", "B", ...
    pub label: String,
    /// Peak, degrees.
    pub peak_deg: f64,
    /// Lower bound, degrees.
    pub lower_deg: f64,
    /// Upper bound, degrees.
    pub upper_deg: f64,
    /// Probability mass of the region.
    pub weight: f64,
}

/// Successful and failed trials.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Reached the target.
    pub success: u32,
    /// Came back to the start.
    pub failure: u32,
}

/// The trials of one transition.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransitionOut {
    /// The controller's streaming states, last labelling epoch.
    pub online: Counts,
    /// The whole trace against the batch states.
    pub offline: Counts,
    /// Offline successes: ticks from departure to the first tick in the target region.
    pub offline_success_transit_ticks: Vec<u64>,
}

/// One wrapped-normal component, degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComponentOut {
    /// Mixing weight.
    pub weight: f64,
    /// Mean direction, deg.
    pub mean_deg: f64,
    /// sigma, deg.
    pub sigma_deg: f64,
}

/// A mixture of Gaussians over theta and its MDL search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MixtureOut {
    /// Components of the chosen fit.
    pub k: usize,
    /// Its components.
    pub components: Vec<ComponentOut>,
    /// MDL, nats, per K = 1, 2, ... (`None`: no finite fit at that K).
    pub mdl_by_k: Vec<Option<f64>>,
}

/// How the online trials compare with the offline segmentation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// Online trials labelled the same offline.
    pub same: usize,
    /// Online trials with no offline trial departing within 25 ticks.
    pub no_offline_trial: usize,
    /// No offline trial within 25 ticks agrees; the nearest has another start or target.
    pub different_transition: usize,
    /// No offline trial within 25 ticks agrees; the nearest has the same transition and the
    /// other outcome.
    pub different_outcome: usize,
    /// same / online trials (`None` without online trials).
    #[serde(deserialize_with = "nullable")]
    pub fraction: Option<f64>,
}

/// One relabelling of the online states (`TransitionMemory::last_relabel`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelabelOut {
    /// Tick of the relabelling.
    pub tick: u64,
    /// States before.
    pub states_before: u8,
    /// States after.
    pub states_after: u8,
    /// Stored trials re-assigned to the new labels.
    pub kept: u32,
    /// Stored trials lost.
    pub lost: u32,
}
