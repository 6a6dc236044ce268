//! `LearningConfig`: the parameters of what the controller learns while it explores, in one
//! place because they are validated together, configured together
//! ([`ControllerConfig::learning`](crate::ControllerConfig::learning)) and recorded together
//! in a trace's header ([`crate::trace`]). Who reads which:
//! - the streaming density ([`crate::density`]): `evals_per_tick` (also the budget of the
//!   stable-state scan), `min_samples`, `em_max_passes`, `em_tolerance_nats`,
//!   `default_tau_ticks`, `max_tau_ticks`;
//! - the stable states ([`crate::states`]): `label_tolerance_rad`;
//! - the trial segmentation ([`crate::memory`]): `entry_dwell_ticks`,
//!   `region_move_tolerance_rad`, `departure_margin_rad`.

use crate::config::TRIAL_LEN;
use core::f32::consts::PI;

/// The learning parameters (module docs for who reads which). Every field has a documented
/// default ([`LearningConfig::default`]) and range, checked by [`LearningConfig::validate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearningConfig {
    /// Work budget per tick, in units ([`crate::density`] docs, "Streaming": K + 2 per
    /// occupied coarse bin, 1 per 32 empty ones). Default 12 (about 660 Cortex-M4F
    /// instructions: one bin at K_max = 6, six at K = 1); a refit cycle then takes 550 to
    /// 16,100 ticks on a body run (mean 4,900). Range 8..=1_000_000.
    pub evals_per_tick: u32,
    /// Samples in the histogram before the first refit starts. Default 1000 (20 s).
    /// Range >= 1.
    pub min_samples: u32,
    /// Largest number of EM passes per K in a refit. Default 150. Range 1..=10_000.
    pub em_max_passes: u32,
    /// EM stops for a K when a pass improves the mean log-likelihood per sample by less than
    /// this, in nats. Default 2e-6 (a few f32 ulps of the mean, about -8 nats): tight enough
    /// that a sharp peak's sigma converges like the batch reference's (a looser test scaled by
    /// n_eff stopped 0.6 degrees short on a body run). Must be finite and > 0.
    pub em_tolerance_nats: f32,
    /// Prior correlation time of theta in ticks, used until two batches of
    /// [`TAU_BATCH_TICKS`](crate::config::TAU_BATCH_TICKS) exist. Default 50 (1 s). Must be
    /// finite and >= 1.
    pub default_tau_ticks: f32,
    /// Largest correlation time used for n_eff, in ticks ([`crate::density`] docs, "MDL and
    /// correlated samples"). Default 101 (one trial window, 2.02 s). Must be finite and >= 1.
    pub max_tau_ticks: f32,
    /// Consecutive ticks theta must stay in a state's region for the entry to count (the
    /// trial outcome and the start of a new trial); 1 is the paper's literal rule. Default 5
    /// (100 ms), which keeps chatter across a boundary from splitting one movement into many
    /// trials. Range 1..=1000.
    pub entry_dwell_ticks: u32,
    /// A refined peak keeps its label when it moved less than this, in radians. Default 20
    /// degrees. Must be finite and in (0, pi).
    pub label_tolerance_rad: f32,
    /// An in-flight trial is dropped when a refit moves a bound of its start region by more
    /// than this, in radians. Default 2 degrees. Must be finite and >= 0.
    pub region_move_tolerance_rad: f32,
    /// A departure counts once theta is this far outside its state's region, in radians
    /// (hysteresis: t_d is the first tick outside the region widened by this on both sides;
    /// the outcome still needs an entry into a region proper). 0 is the paper's literal rule,
    /// under which every wobble across a band's edge is a trial. Default
    /// [`DEPARTURE_MARGIN_RAD`]. Must be finite and in [0, pi/2).
    pub departure_margin_rad: f32,
}

/// Default [`LearningConfig::departure_margin_rad`]: 10 degrees. Why this value: the supine
/// band of a body run is about 6 degrees wide and theta wobbles a few degrees across its
/// edges with the random walk's tremor; a real roll leaves by tens of degrees. BENCHMARKS.md
/// ("Departures") has the measured effect on the trial counts.
pub const DEPARTURE_MARGIN_RAD: f32 = 10.0 * PI / 180.0;

impl LearningConfig {
    /// Every field 0: not a valid configuration, only the placeholder of a parked
    /// controller (all of whose bytes are 0, so that a `static` holding one is in `.bss`).
    pub const ZEROED: Self = Self {
        evals_per_tick: 0,
        min_samples: 0,
        em_max_passes: 0,
        em_tolerance_nats: 0.0,
        default_tau_ticks: 0.0,
        max_tau_ticks: 0.0,
        entry_dwell_ticks: 0,
        label_tolerance_rad: 0.0,
        region_move_tolerance_rad: 0.0,
        departure_margin_rad: 0.0,
    };

    /// The documented defaults of every field, as a constant (what [`Default`] gives).
    pub const DEFAULT: Self = Self {
        evals_per_tick: 12,
        min_samples: 1000,
        em_max_passes: 150,
        em_tolerance_nats: 2.0e-6,
        default_tau_ticks: 50.0,
        max_tau_ticks: TRIAL_LEN as f32,
        entry_dwell_ticks: 5,
        label_tolerance_rad: 20.0 * PI / 180.0,
        region_move_tolerance_rad: 2.0 * PI / 180.0,
        departure_margin_rad: DEPARTURE_MARGIN_RAD,
    };
}

impl Default for LearningConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why a [`LearningConfig`] was rejected (the field that is out of range).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LearningError {
    /// `evals_per_tick` outside 8..=1_000_000.
    EvalsPerTick,
    /// `min_samples` is 0.
    MinSamples,
    /// `em_max_passes` outside 1..=10_000.
    EmMaxPasses,
    /// `em_tolerance_nats` not finite or <= 0.
    EmTolerance,
    /// `default_tau_ticks` not finite or < 1.
    DefaultTau,
    /// `max_tau_ticks` not finite or < 1.
    MaxTau,
    /// `entry_dwell_ticks` outside 1..=1000.
    EntryDwell,
    /// `label_tolerance_rad` not finite or outside (0, pi).
    LabelTolerance,
    /// `region_move_tolerance_rad` not finite or < 0.
    RegionMoveTolerance,
    /// `departure_margin_rad` not finite or outside [0, pi/2).
    DepartureMargin,
}

impl core::fmt::Display for LearningError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::EvalsPerTick => "evals_per_tick must be in 8..=1000000",
            Self::MinSamples => "min_samples must be >= 1",
            Self::EmMaxPasses => "em_max_passes must be in 1..=10000",
            Self::EmTolerance => "em_tolerance_nats must be finite and > 0",
            Self::DefaultTau => "default_tau_ticks must be finite and >= 1",
            Self::MaxTau => "max_tau_ticks must be finite and >= 1",
            Self::EntryDwell => "entry_dwell_ticks must be in 1..=1000",
            Self::LabelTolerance => "label_tolerance_rad must be in (0, pi)",
            Self::RegionMoveTolerance => "region_move_tolerance_rad must be finite and >= 0",
            Self::DepartureMargin => "departure_margin_rad must be in [0, pi/2)",
        })
    }
}

impl core::error::Error for LearningError {}

impl LearningConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), LearningError> {
        if !(8..=1_000_000).contains(&self.evals_per_tick) {
            return Err(LearningError::EvalsPerTick);
        }
        if self.min_samples == 0 {
            return Err(LearningError::MinSamples);
        }
        if !(1..=10_000).contains(&self.em_max_passes) {
            return Err(LearningError::EmMaxPasses);
        }
        if !(self.em_tolerance_nats.is_finite() && self.em_tolerance_nats > 0.0) {
            return Err(LearningError::EmTolerance);
        }
        if !(self.default_tau_ticks.is_finite() && self.default_tau_ticks >= 1.0) {
            return Err(LearningError::DefaultTau);
        }
        if !(self.max_tau_ticks.is_finite() && self.max_tau_ticks >= 1.0) {
            return Err(LearningError::MaxTau);
        }
        if !(1..=1000).contains(&self.entry_dwell_ticks) {
            return Err(LearningError::EntryDwell);
        }
        let t = self.label_tolerance_rad;
        if !(t.is_finite() && t > 0.0 && t < PI) {
            return Err(LearningError::LabelTolerance);
        }
        let r = self.region_move_tolerance_rad;
        if !(r.is_finite() && r >= 0.0) {
            return Err(LearningError::RegionMoveTolerance);
        }
        let d = self.departure_margin_rad;
        if !(d.is_finite() && (0.0..0.5 * PI).contains(&d)) {
            return Err(LearningError::DepartureMargin);
        }
        Ok(())
    }
}
