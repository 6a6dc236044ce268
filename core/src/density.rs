//! The streaming circular mixture of theta: an incremental 1-degree histogram, EM refits of a
//! wrapped-Gaussian mixture over it as a resumable sliced state machine, and MDL model order.
//!
//! ## Model
//! Components are **wrapped normals** WN(mu, sigma): p(theta) = sum_j N(theta + 2 pi j; mu,
//! sigma). Chosen over von Mises because (1) the paper fits "mixtures of gaussians", and a
//! wrapped normal is that Gaussian on the circle, with the same mu and sigma the paper's
//! figures show; (2) EM stays closed-form: treating the image j as a latent variable, the
//! M-step is the ordinary weighted mean and variance of the unwrapped residuals, while von
//! Mises needs I1/I0 inversions (libm has no Bessel functions). The images j = -1, 0, 1 of the
//! wrapped residual d in [-pi, pi) are kept: the first one left out is at least 3 pi away, so
//! for sigma <= [`SIGMA_MAX_RAD`] = 1.5 rad the truncation is below exp(-(3 pi)^2 / 4.5) =
//! 2.7e-9 of the peak ([`IMAGE_TRUNCATION_BOUND`], pinned by a test). Image terms whose
//! exponent is below -[`EXP_CUTOFF`] (< 4e-18) are skipped, which is exact in f32 for every
//! term that matters and makes narrow components cost one `expf` per bin.
//!
//! ## Streaming
//! [`DensityLearner::observe`] adds one theta to a coarse 360-bin histogram ([`EM_BINS`], 1
//! degree: the paper's 3600 bins of [`BIN_WIDTH_RAD`] grouped by ten) with its occupancy
//! bitmap, and to the circular moments: O(1), one f32 [`sincos_f32`]. The paper's 3600-bin
//! histogram itself is the host's (`rollover analyze`, the batch reference, builds it from the
//! theta record): the refits never read it, and it would cost 14,400 B of the controller's
//! RAM (issue 14).
//! [`DensityLearner::work`] spends a fixed budget of units on the current refit, then
//! returns: an occupied coarse bin costs K component evaluations plus
//! [`BIN_OVERHEAD_UNITS`] (one component: at most 3 [`exp_f32`], only the image at the
//! wrapped residual unless sigma > 20 degrees; per bin one [`ln_f32`]), a bitmap word of 32
//! empty bins costs 1 (empty bins are skipped in O(1)), and the end of a pass
//! [`PASS_END_UNITS_PER_COMPONENT`] per component. A refit cycle is, for K = 1, 2, ...,
//! EM passes over the coarse histogram (the E and M step of one pass are folded: a pass
//! accumulates each component's (N_k, sum r d, sum r d^2) over the bins it visits, then the
//! M-step is O(K), with Sheppard's correction [`SHEPPARD_VARIANCE_RAD2`] for the 1-degree
//! bins) until the mean log-likelihood stops improving, then the next K starts from a greedy
//! split (Vlassis & Likas 2002): the K-1 fit plus a component where the histogram most
//! exceeds it (in 4-degree blocks of occupied bins). The cycle stops at K_max, at an invalid
//! fit (a component emptied), or after MDL rose twice in a row; the K with the least MDL is
//! published, and the next cycle starts on the updated histogram. The histogram changes
//! during a pass; each pass normalises by the counts it actually visited, so the statistics
//! stay consistent.
//!
//! Why coarse bins: the narrowest component (sigma >= [`SIGMA_MIN_RAD`] = 3 degrees) spans 3
//! coarse bins either side, so the bin-centre rule biases no mean and Sheppard's h^2 / 12
//! removes the variance the binning adds; a pass costs 10x fewer evaluations than on the
//! 3600 bins. Why f32 transcendentals: libm's `expf`/`logf`/`sinf`/`cosf` compute in f64,
//! which the Cortex-M4F emulates in software (hundreds of instructions each); the f32
//! versions of [`crate::math`] are bit-identical on every IEEE-754 target and within their
//! pinned error bounds of libm.
//!
//! Worst case per tick: `budget` units (default [`LearningConfig::evals_per_tick`] = 12: one
//! occupied bin at K = 6 plus a few words, up to 6 bins at K = 1) plus, at most once, one
//! O(K_max) pass end (charged in the budget) and one O(1) cycle start. The cost per unit on the
//! Cortex-M4F (BENCHMARKS.md, "Controller per tick, every mode") and the length of a refit
//! cycle on recorded body runs (its table of budgets) are measured in BENCHMARKS.md.
//!
//! ## MDL and correlated samples
//! MDL(K) = -n_eff * l_K + ((3K - 1) / 2) ln n_eff, where l_K is the mean log-likelihood
//! per sample (log of the bin probability p(theta_b) * bin width) and n_eff = n / tau is the
//! **effective sample size**: tau, the integrated correlation time of theta, is estimated by
//! batch means of the unit vector (cos theta, sin theta) over batches of
//! [`TAU_BATCH_TICKS`] (30 s): tau = L (Var(batch mean cos) + Var(batch mean sin)) /
//! (Var(cos) + Var(sin)). Every sample still enters the histogram (no thinning, so no data is
//! lost); only the evidence is discounted. Before two batches exist, tau is the configured
//! prior [`LearningConfig::default_tau_ticks`].
//!
//! tau is capped at [`LearningConfig::max_tau_ticks`] (default 101 ticks, one movement window
//! Tm + Tp + 1): on the body, theta dwells tens of seconds in a state, so the batch-means tau
//! (26 s on a 3000 s run) measures how slowly the *occupancy* of the states fluctuates, not how
//! much independent evidence the samples carry about the density's shape. Uncapped it left
//! n_eff = 116 for 150,000 samples and MDL kept 3 states where the histogram shows 4 clear
//! peaks (the paper's A-D); capped at one window, each 2 s of movement counts once and the
//! 4 peaks are found (BENCHMARKS.md, "Stable states and n_eff").

use crate::bounded::Bounded;
use crate::config::{EM_BIN_GROUP, EM_BINS, HIST_BINS, MAX_COMPONENTS, TAU_BATCH_TICKS};
use crate::learning::LearningConfig;
use crate::learning::LearningError;
use crate::math::{exp_f32, exp_neg, ln_f32, sincos_f32};
use core::f32::consts::{PI, TAU};

/// Width of one histogram bin in radians (2 pi / 3600, 0.1 degree).
pub const BIN_WIDTH_RAD: f32 = TAU / HIST_BINS as f32;

/// Smallest component sigma in radians (3 degrees, 30 bins). Keeps a component from
/// collapsing onto one bin (where the binned likelihood grows without bound) and onto the
/// near-constant theta of a body lying still, which makes sub-degree spikes in the histogram
/// (seen in the host-sim runs): a stable state is a posture, resolved to a few degrees.
pub const SIGMA_MIN_RAD: f32 = 3.0 * PI / 180.0;

/// Largest component sigma in radians. Beyond 1.5 rad a wrapped normal is within 1 % of
/// uniform, and the three-image sum stays exact to [`IMAGE_TRUNCATION_BOUND`].
pub const SIGMA_MAX_RAD: f32 = 1.5;

/// Relative error bound of the three-image wrapped normal for sigma <= [`SIGMA_MAX_RAD`]:
/// exp(-(3 pi)^2 / (2 * 1.5^2)).
pub const IMAGE_TRUNCATION_BOUND: f32 = 2.7e-9;

/// Image terms exp(-x) with x above this are skipped (exp(-40) = 4.2e-18, far below an f32
/// ulp of any density that matters).
pub const EXP_CUTOFF: f32 = 40.0;

/// Smallest weight of a fitted component; a fit where a component's weight falls below it is
/// degenerate (the component emptied) and is not used.
pub const WEIGHT_MIN: f32 = 1.0e-3;

/// sigma given to the component a greedy split adds, in radians (5 degrees).
pub const SPLIT_SIGMA_RAD: f32 = 5.0 * PI / 180.0;

/// Width of one coarse EM bin in radians (1 degree).
pub const EM_BIN_WIDTH_RAD: f32 = TAU / EM_BINS as f32;

/// Sheppard's correction: the variance a uniform spread over one coarse bin adds to binned
/// data, h^2 / 12 (h = 1 degree: 2.5e-5 rad^2, 0.9 % of the narrowest component's variance),
/// subtracted in the M-step.
pub const SHEPPARD_VARIANCE_RAD2: f32 = EM_BIN_WIDTH_RAD * EM_BIN_WIDTH_RAD / 12.0;

/// Words of the coarse bins' occupancy bitmap.
const EM_WORDS: usize = EM_BINS.div_ceil(32);

/// Coarse bins per residual block of the greedy split (4 bins, 4 degrees).
const SPLIT_BLOCK_BINS: usize = 4;

/// Budget units charged per occupied coarse bin on top of its K component evaluations (the
/// log of the bin probability, the Kahan sum and the responsibilities' normalisation).
pub const BIN_OVERHEAD_UNITS: u32 = 2;

/// Budget units charged per component for the end of a pass (M-step, convergence test, MDL).
pub const PASS_END_UNITS_PER_COMPONENT: u32 = 2;

/// 1 / sqrt(2 pi).
const INV_SQRT_TAU: f32 = 0.398_942_3;

/// One wrapped-normal component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Component {
    /// Mixing weight in (0, 1]; the weights of a mixture sum to 1.
    pub weight: f32,
    /// Mean direction mu in radians, [0, 2 pi).
    pub mean_rad: f32,
    /// sigma of the underlying normal in radians, [`SIGMA_MIN_RAD`, `SIGMA_MAX_RAD`].
    pub sigma_rad: f32,
}

impl Component {
    const ZERO: Self = Self { weight: 0.0, mean_rad: 0.0, sigma_rad: 1.0 };
}

/// Why a [`Mixture`] could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MixtureError {
    /// No components, or more than [`MAX_COMPONENTS`].
    BadCount,
    /// A weight, mean or sigma is not finite, a weight is <= 0, a mean is outside
    /// [0, 2 pi), or a sigma outside [`SIGMA_MIN_RAD`, `SIGMA_MAX_RAD`].
    BadComponent,
}

impl core::fmt::Display for MixtureError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::BadCount => "a mixture has 1 to MAX_COMPONENTS components",
            Self::BadComponent => "a mixture component has an invalid weight, mean or sigma",
        })
    }
}

impl core::error::Error for MixtureError {}

/// A mixture of 1..=[`MAX_COMPONENTS`] wrapped normals on [0, 2 pi).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mixture {
    components: Bounded<Component, MAX_COMPONENTS>,
}

/// The wrapped residual theta - mu in [-pi, pi) for theta, mu in [0, 2 pi) (or any two
/// finite angles less than 2 pi apart in the unwrapped sense).
#[inline]
pub fn wrapped_residual(theta: f32, mu: f32) -> f32 {
    let mut d = theta - mu;
    if d >= PI {
        d -= TAU;
    } else if d < -PI {
        d += TAU;
    }
    d
}

/// The three images x_j = d + 2 pi j (j = 0, -sign d, +sign d) of a component at theta and
/// their Gaussian kernels exp(-x^2 / (2 sigma^2)) (0 when skipped by [`EXP_CUTOFF`]).
#[inline]
fn images(theta: f32, mean: f32, inv_two_var: f32) -> ([f32; 3], [f32; 3]) {
    let d = wrapped_residual(theta, mean);
    let s = if d >= 0.0 { TAU } else { -TAU };
    let x = [d, d - s, d + s];
    let mut e = [0.0f32; 3];
    for (ej, &xj) in e.iter_mut().zip(x.iter()) {
        let a = xj * xj * inv_two_var;
        if a <= EXP_CUTOFF {
            *ej = exp_f32(-a);
        }
    }
    (x, e)
}

impl Mixture {
    /// A checked mixture; the weights are renormalised to sum to 1.
    pub fn new(components: &[Component]) -> Result<Self, MixtureError> {
        if components.is_empty() || components.len() > MAX_COMPONENTS {
            return Err(MixtureError::BadCount);
        }
        let mut out =
            Bounded::from_slice(Component::ZERO, components).ok_or(MixtureError::BadCount)?;
        let mut total = 0.0f32;
        for c in out.as_slice() {
            let ok = c.weight.is_finite()
                && c.weight > 0.0
                && (0.0..TAU).contains(&c.mean_rad)
                && (SIGMA_MIN_RAD..=SIGMA_MAX_RAD).contains(&c.sigma_rad);
            if !ok {
                return Err(MixtureError::BadComponent);
            }
            total += c.weight;
        }
        if !(total.is_finite() && total > 0.0) {
            return Err(MixtureError::BadComponent);
        }
        for o in out.as_mut_slice() {
            o.weight /= total;
        }
        Ok(Self { components: out })
    }

    /// Number of components K.
    pub fn k(&self) -> usize {
        self.components.len()
    }

    /// The K components.
    pub fn components(&self) -> &[Component] {
        self.components.as_slice()
    }

    /// Probability density at theta (radians), per radian.
    pub fn density(&self, theta: f32) -> f32 {
        self.density_and_slope(theta).0
    }

    /// Density p(theta) per radian and its derivative dp/dtheta per radian^2. Cost: K
    /// components of at most 3 [`exp_f32`] each.
    pub fn density_and_slope(&self, theta: f32) -> (f32, f32) {
        let mut p = 0.0f32;
        let mut dp = 0.0f32;
        for c in self.components() {
            let inv_var = 1.0 / (c.sigma_rad * c.sigma_rad);
            let (x, e) = images(theta, c.mean_rad, 0.5 * inv_var);
            let norm = c.weight * INV_SQRT_TAU / c.sigma_rad;
            for (&xj, &ej) in x.iter().zip(e.iter()) {
                p += norm * ej;
                dp -= norm * ej * xj * inv_var;
            }
        }
        (p, dp)
    }
}

/// The result of fitting one K in a refit cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitSummary {
    /// Number of components.
    pub k: usize,
    /// The fitted mixture (`None` when the fit was degenerate).
    pub mixture: Option<Mixture>,
    /// Mean log-likelihood per sample of the binned data, in nats (log of bin probability).
    pub mean_log_likelihood: f32,
    /// Description length MDL(K) in nats (`f32::INFINITY` when degenerate).
    pub mdl: f32,
    /// EM passes spent.
    pub passes: u32,
}

impl FitSummary {
    const NONE: Self = Self {
        k: 0,
        mixture: None,
        mean_log_likelihood: f32::NEG_INFINITY,
        mdl: f32::INFINITY,
        passes: 0,
    };

    /// All bytes 0 ([`DensityLearner::PARKED`]); [`NONE`](Self::NONE) after a reset.
    const PARKED: Self =
        Self { k: 0, mixture: None, mean_log_likelihood: 0.0, mdl: 0.0, passes: 0 };
}

/// Running sums of the circular moments and of the batch means of (cos theta, sin theta).
#[derive(Clone, Copy, Debug, Default)]
struct Moments {
    /// Sums of the completed batches (two-level summation keeps f32 precise).
    cos: f32,
    sin: f32,
    batch_cos: f32,
    batch_sin: f32,
    batch_len: u32,
    batches: u32,
    bm_cos: f32,
    bm_sin: f32,
    bm_cos2: f32,
    bm_sin2: f32,
}

impl Moments {
    const ZERO: Self = Self {
        cos: 0.0,
        sin: 0.0,
        batch_cos: 0.0,
        batch_sin: 0.0,
        batch_len: 0,
        batches: 0,
        bm_cos: 0.0,
        bm_sin: 0.0,
        bm_cos2: 0.0,
        bm_sin2: 0.0,
    };

    fn add(&mut self, theta: f32) {
        let (sin, cos) = sincos_f32(theta);
        self.batch_cos += cos;
        self.batch_sin += sin;
        self.batch_len += 1;
        if self.batch_len >= TAU_BATCH_TICKS {
            let l = self.batch_len as f32;
            let (mc, ms) = (self.batch_cos / l, self.batch_sin / l);
            self.bm_cos += mc;
            self.bm_sin += ms;
            self.bm_cos2 += mc * mc;
            self.bm_sin2 += ms * ms;
            self.batches += 1;
            self.cos += self.batch_cos;
            self.sin += self.batch_sin;
            self.batch_cos = 0.0;
            self.batch_sin = 0.0;
            self.batch_len = 0;
        }
    }

    /// (sum cos, sum sin) over all samples.
    fn sums(&self) -> (f32, f32) {
        (self.cos + self.batch_cos, self.sin + self.batch_sin)
    }

    /// Batch-means correlation time in ticks, or `None` before two batches.
    fn tau(&self, n: u32) -> Option<f32> {
        if self.batches < 2 || n == 0 {
            return None;
        }
        let b = self.batches as f32;
        let var_c = libm::fmaxf(self.bm_cos2 / b - (self.bm_cos / b) * (self.bm_cos / b), 0.0);
        let var_s = libm::fmaxf(self.bm_sin2 / b - (self.bm_sin / b) * (self.bm_sin / b), 0.0);
        // Bessel's correction for the batch means.
        let scale = b / (b - 1.0);
        let (sc, ss) = self.sums();
        let nf = n as f32;
        let r2 = (sc / nf) * (sc / nf) + (ss / nf) * (ss / nf);
        let total_var = 1.0 - r2;
        if total_var <= 1.0e-6 {
            return Some(1.0);
        }
        let tau = TAU_BATCH_TICKS as f32 * (var_c + var_s) * scale / total_var;
        Some(libm::fminf(libm::fmaxf(tau, 1.0), nf))
    }
}

/// Where the refit state machine is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for [`LearningConfig::min_samples`] samples.
    Waiting,
    /// EM passes for the given K.
    Fitting {
        /// The K being fitted.
        k: usize,
    },
}

/// The state of the EM pass in progress.
#[derive(Clone, Copy, Debug)]
struct Pass {
    k: usize,
    passes: u32,
    cursor: usize,
    comps: [Component; MAX_COMPONENTS],
    /// Per component: 1/(2 sigma^2), weight / (sigma sqrt(2 pi)).
    inv_two_var: [f32; MAX_COMPONENTS],
    norm: [f32; MAX_COMPONENTS],
    /// Whether the images one turn away can pass [`EXP_CUTOFF`] (sigma above 20 degrees).
    wide: [bool; MAX_COMPONENTS],
    acc_n: [f32; MAX_COMPONENTS],
    acc_d: [f32; MAX_COMPONENTS],
    acc_d2: [f32; MAX_COMPONENTS],
    /// Kahan sum of count * log(bin probability).
    ll: f32,
    ll_carry: f32,
    count: f32,
    prev_mean_ll: f32,
    /// Expected count of a bin per unit density (n at pass start * bin width).
    expected_scale: f32,
    block_resid: f32,
    /// The block `block_resid` belongs to (`usize::MAX` before the first occupied bin).
    block: usize,
    best_block_resid: f32,
    best_block: usize,
    /// Best block of the previous completed pass (the split point for K + 1).
    split_block: usize,
}

impl Pass {
    /// A placeholder for [`DensityLearner::PARKED`]; replaced by [`Pass::new`] on reset.
    const PARKED: Self = Self {
        k: 0,
        passes: 0,
        cursor: 0,
        comps: [Component { weight: 0.0, mean_rad: 0.0, sigma_rad: 0.0 }; MAX_COMPONENTS],
        inv_two_var: [0.0; MAX_COMPONENTS],
        norm: [0.0; MAX_COMPONENTS],
        wide: [false; MAX_COMPONENTS],
        acc_n: [0.0; MAX_COMPONENTS],
        acc_d: [0.0; MAX_COMPONENTS],
        acc_d2: [0.0; MAX_COMPONENTS],
        ll: 0.0,
        ll_carry: 0.0,
        count: 0.0,
        prev_mean_ll: 0.0,
        expected_scale: 0.0,
        block_resid: 0.0,
        block: 0,
        best_block_resid: 0.0,
        best_block: 0,
        split_block: 0,
    };

    fn new(k: usize, comps: [Component; MAX_COMPONENTS], n: u32) -> Self {
        let mut p = Self {
            k,
            comps,
            prev_mean_ll: f32::NEG_INFINITY,
            block: usize::MAX,
            best_block_resid: f32::NEG_INFINITY,
            ..Self::PARKED
        };
        p.begin(n);
        p
    }

    /// Resets the accumulators and precomputes the per-component constants.
    fn begin(&mut self, n: u32) {
        self.cursor = 0;
        self.acc_n = [0.0; MAX_COMPONENTS];
        self.acc_d = [0.0; MAX_COMPONENTS];
        self.acc_d2 = [0.0; MAX_COMPONENTS];
        self.ll = 0.0;
        self.ll_carry = 0.0;
        self.count = 0.0;
        self.expected_scale = n as f32 * EM_BIN_WIDTH_RAD;
        self.block_resid = 0.0;
        self.block = usize::MAX;
        self.best_block_resid = f32::NEG_INFINITY;
        self.best_block = 0;
        for (((c, itv), norm), wide) in self
            .comps
            .iter()
            .zip(self.inv_two_var.iter_mut())
            .zip(self.norm.iter_mut())
            .zip(self.wide.iter_mut())
        {
            *itv = 0.5 / (c.sigma_rad * c.sigma_rad);
            *norm = c.weight * INV_SQRT_TAU / c.sigma_rad;
            *wide = PI * PI * *itv <= EXP_CUTOFF;
        }
    }

    /// E-step accumulation of one coarse bin with count `c` > 0.
    fn visit(&mut self, bin: usize, c: u32) {
        let block = bin / SPLIT_BLOCK_BINS;
        if block != self.block {
            self.end_block();
            self.block = block;
        }
        let theta = (bin as f32 + 0.5) * EM_BIN_WIDTH_RAD;
        let k = self.k.min(MAX_COMPONENTS);
        // Per component: sum_j q_j, sum_j q_j x_j, sum_j q_j x_j^2 over its images
        // (q_j = weight N(x_j; 0, sigma)); the responsibilities are these times count / p.
        let mut q0 = [0.0f32; MAX_COMPONENTS];
        let mut q1 = [0.0f32; MAX_COMPONENTS];
        let mut q2 = [0.0f32; MAX_COMPONENTS];
        let mut p = 0.0f32;
        let comps = self.comps.iter().zip(self.inv_two_var.iter()).zip(self.norm.iter());
        let outs = q0.iter_mut().zip(q1.iter_mut()).zip(q2.iter_mut());
        for ((((comp, &itv), &norm), ((s0, s1), s2)), &wide) in
            comps.zip(outs).zip(self.wide.iter()).take(k)
        {
            let d = wrapped_residual(theta, comp.mean_rad);
            let mut add = |x: f32| {
                let a = x * x * itv;
                if a <= EXP_CUTOFF {
                    let q = norm * exp_neg(a);
                    let qx = q * x;
                    *s0 += q;
                    *s1 += qx;
                    *s2 += qx * x;
                }
            };
            add(d);
            if wide {
                // The images one turn away (|x| >= pi) only matter for wide components.
                let s = if d >= 0.0 { TAU } else { -TAU };
                add(d - s);
                add(d + s);
            }
            p += *s0;
        }
        let cf = c as f32;
        // log of the bin probability; a bin the model gives no mass is floored (it only
        // happens with a degenerate start, and keeps the sum finite).
        let mass = libm::fmaxf(p * EM_BIN_WIDTH_RAD, 1.0e-30);
        let term = cf * ln_f32(mass) - self.ll_carry;
        let t = self.ll + term;
        self.ll_carry = (t - self.ll) - term;
        self.ll = t;
        self.count += cf;
        // Residual of the greedy split.
        self.block_resid += cf - self.expected_scale * p;
        if p > 0.0 {
            let w = cf / p;
            let accs = self.acc_n.iter_mut().zip(self.acc_d.iter_mut()).zip(self.acc_d2.iter_mut());
            for (((an, ad), ad2), ((&s0, &s1), &s2)) in
                accs.zip(q0.iter().zip(q1.iter()).zip(q2.iter())).take(k)
            {
                *an += w * s0;
                *ad += w * s1;
                *ad2 += w * s2;
            }
        }
    }

    /// Closes the residual block in progress (blocks without an occupied bin are never
    /// candidates: their residual is not positive).
    fn end_block(&mut self) {
        if self.block != usize::MAX && self.block_resid > self.best_block_resid {
            self.best_block_resid = self.block_resid;
            self.best_block = self.block;
        }
        self.block_resid = 0.0;
    }

    /// The M-step. Returns `false` when a component emptied (degenerate fit).
    fn m_step(&mut self) -> bool {
        if self.count <= 0.0 {
            return false;
        }
        let k = self.k.min(MAX_COMPONENTS);
        let mut ok = true;
        for ((c, &n), (&d, &d2)) in self
            .comps
            .iter_mut()
            .zip(self.acc_n.iter())
            .zip(self.acc_d.iter().zip(self.acc_d2.iter()))
            .take(k)
        {
            let w = n / self.count;
            if !(w.is_finite() && w >= WEIGHT_MIN) {
                ok = false;
                continue;
            }
            let shift = d / n;
            // Sheppard's correction for the coarse bins.
            let var = libm::fmaxf(d2 / n - shift * shift - SHEPPARD_VARIANCE_RAD2, 0.0);
            let sigma = libm::sqrtf(var);
            c.weight = w;
            c.mean_rad = crate::sense::wrap_angle(c.mean_rad + shift);
            c.sigma_rad = libm::fminf(libm::fmaxf(sigma, SIGMA_MIN_RAD), SIGMA_MAX_RAD);
        }
        ok
    }
}

/// The streaming density of theta: histogram, circular moments, and the refit state machine.
/// The coarse [`EM_BINS`] histogram with its occupancy bitmap, and the refit's state
/// (`size_of` is pinned by a test).
#[derive(Clone, Debug)]
pub struct DensityLearner {
    config: LearningConfig,
    /// The coarse histogram of the refits and its occupancy bitmap (bit b of word b / 32).
    coarse: [u32; EM_BINS],
    occupied: [u32; EM_WORDS],
    n: u32,
    moments: Moments,
    phase: Phase,
    pass: Pass,
    n_eff: f32,
    rises: u8,
    fits: [FitSummary; MAX_COMPONENTS],
    best: Option<(Mixture, f32)>,
    published: Option<Mixture>,
    published_fits: [FitSummary; MAX_COMPONENTS],
    published_n_eff: f32,
    cycles: u32,
}

impl DensityLearner {
    /// An empty learner with checked parameters.
    pub fn new(config: LearningConfig) -> Result<Self, LearningError> {
        config.validate()?;
        Ok(Self::with_checked_config(config))
    }

    /// [`new`](Self::new) for a configuration the caller has validated.
    pub(crate) fn with_checked_config(config: LearningConfig) -> Self {
        let mut d = Self::PARKED;
        d.reset(config);
        d
    }

    /// A placeholder for const construction of a `static` controller (no stack): every field
    /// is overwritten by [`reset`](Self::reset) before use.
    pub(crate) const PARKED: Self = Self {
        config: LearningConfig::ZEROED,
        coarse: [0; EM_BINS],
        occupied: [0; EM_WORDS],
        n: 0,
        moments: Moments::ZERO,
        phase: Phase::Waiting,
        pass: Pass::PARKED,
        n_eff: 0.0,
        rises: 0,
        fits: [FitSummary::PARKED; MAX_COMPONENTS],
        best: None,
        published: None,
        published_fits: [FitSummary::PARKED; MAX_COMPONENTS],
        published_n_eff: 0.0,
        cycles: 0,
    };

    /// Empties the learner in place (the histogram is cleared element by element, so no
    /// learner-sized temporary is built on the stack) and takes the validated `config`.
    pub(crate) fn reset(&mut self, config: LearningConfig) {
        self.config = config;
        self.coarse.fill(0);
        self.occupied.fill(0);
        self.n = 0;
        self.moments = Moments::ZERO;
        self.phase = Phase::Waiting;
        self.pass = Pass::new(1, [Component::ZERO; MAX_COMPONENTS], 0);
        self.n_eff = 0.0;
        self.rises = 0;
        self.fits = [FitSummary::NONE; MAX_COMPONENTS];
        self.best = None;
        self.published = None;
        self.published_fits = [FitSummary::NONE; MAX_COMPONENTS];
        self.published_n_eff = 0.0;
        self.cycles = 0;
    }

    /// The parameters it was built with.
    pub fn config(&self) -> &LearningConfig {
        &self.config
    }

    /// Adds one theta (radians; wrapped into [0, 2 pi), a non-finite value is ignored) to the
    /// histogram and the moments. O(1).
    pub fn observe(&mut self, theta: f32) {
        if !theta.is_finite() || self.n == u32::MAX {
            return;
        }
        let theta = crate::sense::wrap_angle(theta);
        // theta / width is in [0, 3600]: through u32 the same bin as through usize, in one
        // conversion on x86_64 (f32 to usize there is two, and a select).
        let bin = ((theta / BIN_WIDTH_RAD) as u32 as usize).min(HIST_BINS - 1);
        let coarse = bin / EM_BIN_GROUP;
        if let Some(h) = self.coarse.get_mut(coarse) {
            *h = h.saturating_add(1);
        }
        if let Some(w) = self.occupied.get_mut(coarse / 32) {
            *w |= 1 << (coarse % 32);
        }
        self.n += 1;
        self.moments.add(theta);
    }

    /// Samples observed so far.
    pub fn samples(&self) -> u32 {
        self.n
    }

    /// The 1-degree histogram the refits read (counts; bin b covers [b, b + 1) degrees, the
    /// paper's 0.1-degree bins grouped by [`EM_BIN_GROUP`]).
    pub fn histogram(&self) -> &[u32; EM_BINS] {
        &self.coarse
    }

    /// Estimated correlation time of theta in ticks (the prior until two batches exist),
    /// before the cap [`LearningConfig::max_tau_ticks`].
    pub fn tau_ticks(&self) -> f32 {
        self.moments.tau(self.n).unwrap_or(self.config.default_tau_ticks)
    }

    /// Effective sample size n / min(tau, max_tau_ticks) (at least 1 once a sample exists).
    pub fn effective_samples(&self) -> f32 {
        let tau = libm::fminf(self.tau_ticks(), self.config.max_tau_ticks);
        if self.n == 0 { 0.0 } else { libm::fmaxf(self.n as f32 / tau, 1.0) }
    }

    /// The last published mixture (the least-MDL fit of the last complete refit cycle).
    pub fn mixture(&self) -> Option<&Mixture> {
        self.published.as_ref()
    }

    /// The per-K fits of the last complete cycle (index K - 1; untried K have `k == 0`).
    pub fn fits(&self) -> &[FitSummary; MAX_COMPONENTS] {
        &self.published_fits
    }

    /// n_eff used by the last complete cycle.
    pub fn published_effective_samples(&self) -> f32 {
        self.published_n_eff
    }

    /// Complete refit cycles so far.
    pub fn cycles(&self) -> u32 {
        self.cycles
    }

    /// Where the refit state machine is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Spends at most `budget` component evaluations (plus one O(K_max) M-step and one cycle
    /// start) on the refit. Returns `true` when this call completed a cycle and published a
    /// new mixture ([`mixture`](Self::mixture)); it then returns at once, so a caller can give
    /// the next tick to the stable-state scan.
    pub fn work(&mut self, budget: u32) -> bool {
        let mut used = 0u32;
        loop {
            match self.phase {
                Phase::Waiting => {
                    if self.n < self.config.min_samples {
                        return false;
                    }
                    self.start_cycle();
                }
                Phase::Fitting { .. } => {
                    let k = self.pass.k.max(1) as u32;
                    let cost = k + BIN_OVERHEAD_UNITS;
                    while self.pass.cursor < EM_BINS {
                        // The next occupied coarse bin, a bitmap word at a time.
                        let cursor = self.pass.cursor;
                        let w = cursor / 32;
                        let word = self.occupied.get(w).copied().unwrap_or(0)
                            & (u32::MAX << (cursor % 32));
                        if word == 0 {
                            if used + 1 > budget {
                                return false;
                            }
                            used += 1;
                            self.pass.cursor = (w + 1) * 32;
                            continue;
                        }
                        let bin = w * 32 + word.trailing_zeros() as usize;
                        if bin >= EM_BINS {
                            self.pass.cursor = EM_BINS;
                            break;
                        }
                        if used + cost > budget {
                            return false;
                        }
                        used += cost;
                        let c = self.coarse.get(bin).copied().unwrap_or(0);
                        self.pass.visit(bin, c);
                        self.pass.cursor = bin + 1;
                    }
                    // The pass end (M-step, MDL) is charged too, so that it never rides on a
                    // full slice.
                    if used > 0 && used + PASS_END_UNITS_PER_COMPONENT * k > budget {
                        return false;
                    }
                    self.pass.end_block();
                    if self.end_pass() {
                        return true;
                    }
                    // One pass end per call keeps the O(K) work per tick bounded.
                    return false;
                }
            }
        }
    }

    fn start_cycle(&mut self) {
        self.n_eff = self.effective_samples();
        self.rises = 0;
        self.fits = [FitSummary::NONE; MAX_COMPONENTS];
        self.best = None;
        let (sc, ss) = self.moments.sums();
        let nf = libm::fmaxf(self.n as f32, 1.0);
        let r = libm::sqrtf((sc / nf) * (sc / nf) + (ss / nf) * (ss / nf));
        let mean = crate::sense::wrap_angle(libm::atan2f(ss, sc));
        // Wrapped normal: R = exp(-sigma^2 / 2).
        let sigma = if r > 0.0 { libm::sqrtf(-2.0 * ln_f32(r)) } else { SIGMA_MAX_RAD };
        let mut comps = [Component::ZERO; MAX_COMPONENTS];
        comps[0] = Component {
            weight: 1.0,
            mean_rad: mean,
            sigma_rad: libm::fminf(libm::fmaxf(sigma, SIGMA_MIN_RAD), SIGMA_MAX_RAD),
        };
        self.pass = Pass::new(1, comps, self.n);
        self.phase = Phase::Fitting { k: 1 };
    }

    /// Completes a pass: M-step, convergence test, next K or publish. Returns `true` on
    /// publish.
    fn end_pass(&mut self) -> bool {
        let count = self.pass.count;
        let mean_ll = if count > 0.0 { self.pass.ll / count } else { f32::NEG_INFINITY };
        let improvement = mean_ll - self.pass.prev_mean_ll;
        let before = self.pass.comps;
        let ok = self.pass.m_step();
        self.pass.passes += 1;
        self.pass.split_block = self.pass.best_block;
        let k = self.pass.k;
        let converged = improvement.is_finite() && improvement < self.config.em_tolerance_nats;
        if ok && !converged && self.pass.passes < self.config.em_max_passes {
            self.pass.prev_mean_ll = mean_ll;
            self.pass.begin(self.n);
            return false;
        }
        // Done with this K. The fit is the parameters that scored mean_ll (before the
        // M-step) unless the M-step produced a valid refinement.
        let comps = if ok { self.pass.comps } else { before };
        let mixture = if ok { Mixture::new(comps.get(..k).unwrap_or(&[])).ok() } else { None };
        let kp = (3 * k - 1) as f32;
        let mdl = if mixture.is_some() && mean_ll.is_finite() {
            -self.n_eff * mean_ll + 0.5 * kp * ln_f32(libm::fmaxf(self.n_eff, 1.0))
        } else {
            f32::INFINITY
        };
        if let Some(f) = self.fits.get_mut(k.wrapping_sub(1)) {
            *f = FitSummary {
                k,
                mixture,
                mean_log_likelihood: mean_ll,
                mdl,
                passes: self.pass.passes,
            };
        }
        let prev_mdl = self.best.map_or(f32::INFINITY, |(_, m)| m);
        if let Some(m) = mixture {
            if mdl < prev_mdl {
                self.best = Some((m, mdl));
                self.rises = 0;
            } else {
                self.rises += 1;
            }
        }
        let stop = mixture.is_none() || k >= MAX_COMPONENTS || self.rises >= 2;
        if stop {
            self.publish();
            return true;
        }
        // Greedy split: the K fit plus a component at the block most under-modelled.
        let mut next = comps;
        let kn = k + 1;
        let share = 1.0 / kn as f32;
        for c in next.iter_mut().take(k) {
            c.weight *= 1.0 - share;
        }
        let centre = (self.pass.split_block * SPLIT_BLOCK_BINS) as f32 * EM_BIN_WIDTH_RAD
            + 0.5 * SPLIT_BLOCK_BINS as f32 * EM_BIN_WIDTH_RAD;
        if let Some(c) = next.get_mut(k) {
            *c = Component {
                weight: share,
                mean_rad: crate::sense::wrap_angle(centre),
                sigma_rad: SPLIT_SIGMA_RAD,
            };
        }
        self.pass = Pass::new(kn, next, self.n);
        self.phase = Phase::Fitting { k: kn };
        false
    }

    fn publish(&mut self) {
        if let Some((m, _)) = self.best {
            self.published = Some(m);
            self.published_fits = self.fits;
            self.published_n_eff = self.n_eff;
        }
        self.cycles = self.cycles.wrapping_add(1);
        self.phase = Phase::Waiting;
    }

    /// Runs [`work`](Self::work) until the next cycle completes, at most `max_calls` calls of
    /// `budget` each (for tests and tools; the controller calls `work` once per tick).
    /// Returns whether a cycle completed.
    pub fn finish_cycle(&mut self, budget: u32, max_calls: u32) -> bool {
        (0..max_calls).any(|_| self.work(budget))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::rng::{CoreRng, open_unit_f32, rng_from_seed, standard_normal};
    use crate::test_support::{correlated_stream, deg, dist_deg};

    /// i.i.d. draw from a mixture given as (weight, mean_deg, sigma_deg).
    fn draw(rng: &mut CoreRng, mix: &[(f32, f32, f32)]) -> f32 {
        let u = open_unit_f32(rng);
        let mut acc = 0.0;
        let mut pick = mix.len() - 1;
        for (i, &(w, _, _)) in mix.iter().enumerate() {
            acc += w;
            if u < acc {
                pick = i;
                break;
            }
        }
        let (_, m, s) = mix[pick];
        crate::sense::wrap_angle(deg(m) + deg(s) * standard_normal(rng))
    }

    #[test]
    fn three_images_are_exact_to_the_bound() {
        // Compare with 21 images at the widest sigma.
        let m = Mixture::new(&[Component { weight: 1.0, mean_rad: 0.3, sigma_rad: SIGMA_MAX_RAD }])
            .unwrap();
        let s = SIGMA_MAX_RAD as f64;
        let mut worst = 0f64;
        for i in 0..720 {
            let theta = i as f32 * TAU / 720.0;
            let mut exact = 0f64;
            for j in -10..=10 {
                let x = theta as f64 - 0.3 + j as f64 * core::f64::consts::TAU;
                exact +=
                    (-x * x / (2.0 * s * s)).exp() / (s * (2.0 * core::f64::consts::PI).sqrt());
            }
            let got = m.density(theta) as f64;
            worst = worst.max(((got - exact) / exact).abs());
        }
        // f32 rounding dominates the truncation bound.
        assert!(worst < 1e-5 + IMAGE_TRUNCATION_BOUND as f64, "{worst}");
        let bound = (-(3.0 * core::f64::consts::PI).powi(2) / (2.0 * s * s)).exp();
        assert!(bound <= IMAGE_TRUNCATION_BOUND as f64 * 1.01);
    }

    #[test]
    fn slope_matches_finite_differences_and_integral_is_one() {
        let m = Mixture::new(&[
            Component { weight: 0.6, mean_rad: 0.1, sigma_rad: 0.3 },
            Component { weight: 0.4, mean_rad: 3.0, sigma_rad: 1.2 },
        ])
        .unwrap();
        let mut total = 0.0f64;
        for b in 0..HIST_BINS {
            let t = (b as f32 + 0.5) * BIN_WIDTH_RAD;
            total += m.density(t) as f64 * BIN_WIDTH_RAD as f64;
            if b % 100 == 0 {
                let h = 1e-3;
                let fd = (m.density(t + h) - m.density(t - h)) / (2.0 * h);
                let (_, dp) = m.density_and_slope(t);
                assert!((fd - dp).abs() < 2e-3 * (1.0 + dp.abs()), "{t}: {fd} vs {dp}");
            }
        }
        assert!((total - 1.0).abs() < 1e-4, "{total}");
    }

    #[test]
    fn bad_configs_and_mixtures_are_errors() {
        let c = LearningConfig::default();
        assert_eq!(c.validate(), Ok(()));
        let bad = [
            (LearningConfig { evals_per_tick: 0, ..c }, LearningError::EvalsPerTick),
            (LearningConfig { min_samples: 0, ..c }, LearningError::MinSamples),
            (LearningConfig { em_max_passes: 0, ..c }, LearningError::EmMaxPasses),
            (LearningConfig { em_tolerance_nats: f32::NAN, ..c }, LearningError::EmTolerance),
            (LearningConfig { default_tau_ticks: 0.5, ..c }, LearningError::DefaultTau),
            (LearningConfig { max_tau_ticks: f32::INFINITY, ..c }, LearningError::MaxTau),
            (LearningConfig { entry_dwell_ticks: 0, ..c }, LearningError::EntryDwell),
            (LearningConfig { label_tolerance_rad: 4.0, ..c }, LearningError::LabelTolerance),
            (
                LearningConfig { region_move_tolerance_rad: -1.0, ..c },
                LearningError::RegionMoveTolerance,
            ),
            (LearningConfig { departure_margin_rad: -0.1, ..c }, LearningError::DepartureMargin),
            (LearningConfig { departure_margin_rad: 1.6, ..c }, LearningError::DepartureMargin),
            (
                LearningConfig { departure_margin_rad: f32::NAN, ..c },
                LearningError::DepartureMargin,
            ),
        ];
        for (cfg, e) in bad {
            assert_eq!(DensityLearner::new(cfg).err(), Some(e));
        }
        assert_eq!(Mixture::new(&[]), Err(MixtureError::BadCount));
        let z = Component { weight: 1.0, mean_rad: 7.0, sigma_rad: 0.1 };
        assert_eq!(Mixture::new(&[z]), Err(MixtureError::BadComponent));
    }

    /// Streams `n` samples tick by tick with the default budget, then lets the state machine
    /// finish a fresh cycle. Returns the learner.
    fn stream(samples: impl Iterator<Item = f32>) -> DensityLearner {
        let mut d = DensityLearner::new(LearningConfig::default()).unwrap();
        let budget = d.config().evals_per_tick;
        for t in samples {
            d.observe(t);
            d.work(budget);
        }
        // A cycle that started before the last samples arrived: finish it, then one more.
        d.finish_cycle(budget, 2_000_000);
        assert!(d.finish_cycle(budget, 2_000_000));
        d
    }

    #[test]
    fn one_component_is_recovered() {
        let mut rng = rng_from_seed(3);
        let d = stream((0..20_000).map(|_| draw(&mut rng, &[(1.0, 180.0, 25.0)])));
        let m = d.mixture().unwrap();
        assert_eq!(m.k(), 1, "{:?}", d.fits());
        let c = m.components()[0];
        assert!(dist_deg(c.mean_rad, deg(180.0)) < 1.0, "{c:?}");
        assert!((c.sigma_rad / deg(25.0) - 1.0).abs() < 0.05, "{c:?}");
        assert!((d.tau_ticks() - 1.0).abs() < 1.0, "tau {}", d.tau_ticks());
    }

    /// Peaks of the streamed model (degrees), via the stable-state scan.
    fn streamed_peaks(d: &DensityLearner) -> Vec<f32> {
        let mut s = crate::states::StableStates::new(d.config());
        s.rescan(d.mixture().unwrap());
        s.states().iter().map(|x| x.peak_rad * 180.0 / PI).collect()
    }

    fn assert_peaks(got: &[f32], want: &[f32], tol_deg: f32, what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: peaks {got:?}, want {want:?}");
        let mut want: Vec<f32> = want.to_vec();
        want.sort_by(|a, b| a.partial_cmp(b).unwrap());
        for (g, w) in got.iter().zip(&want) {
            let e = dist_deg(deg(*g), deg(*w));
            std::println!("{what}: peak {g:.2} (truth {w}) error {e:.3} deg");
            assert!(e < tol_deg, "{what}: peak {g} vs {w}: {e} deg");
        }
    }

    #[test]
    fn streaming_peak_straddling_zero() {
        let truth = [(0.6, 2.0, 12.0), (0.4, 175.0, 15.0)];
        let mut rng = rng_from_seed(11);
        let d = stream((0..30_000).map(|_| draw(&mut rng, &truth)));
        assert_peaks(&streamed_peaks(&d), &[2.0, 175.0], 2.0, "straddling 0");
    }

    #[test]
    fn streaming_one_peak() {
        let mut rng = rng_from_seed(12);
        let d = stream((0..30_000).map(|_| draw(&mut rng, &[(1.0, 250.0, 40.0)])));
        assert_peaks(&streamed_peaks(&d), &[250.0], 2.0, "one peak");
    }

    #[test]
    fn streaming_four_unequal_peaks() {
        let truth = [(0.4, 10.0, 8.0), (0.25, 85.0, 12.0), (0.2, 180.0, 15.0), (0.15, 280.0, 10.0)];
        let mut rng = rng_from_seed(13);
        let d = stream((0..40_000).map(|_| draw(&mut rng, &truth)));
        assert_peaks(&streamed_peaks(&d), &[10.0, 85.0, 180.0, 280.0], 2.0, "four unequal");
    }

    #[test]
    fn streaming_strongly_correlated_samples() {
        let d = stream(correlated_stream(14, 90_000).into_iter());
        assert!(d.tau_ticks() > 30.0, "tau {}", d.tau_ticks());
        std::println!("correlated: tau {} ticks, K {}", d.tau_ticks(), d.mixture().unwrap().k());
        assert_peaks(&streamed_peaks(&d), &[40.0, 160.0, 270.0], 2.0, "correlated");
    }

    /// The controller's learning schedule (one scan or refit slice per tick) on a recorded
    /// theta stream: raw little-endian f32 radians in the file named by `ROLLOVER_THETA_F32`
    /// (e.g. converted from a host-sim run's theta_trace.bin). Prints every published cycle
    /// (its tick and length), the passes per K, and the final stable states. Run with
    /// `ROLLOVER_THETA_F32=FILE cargo test --release -p rollover-core --lib
    /// body_trace_learning -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn body_trace_learning() {
        let Ok(path) = std::env::var("ROLLOVER_THETA_F32") else {
            std::println!("ROLLOVER_THETA_F32 not set");
            return;
        };
        let bytes = std::fs::read(path).unwrap();
        let thetas: Vec<f32> =
            bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        let cfg = LearningConfig::default();
        let mut d = DensityLearner::new(cfg).unwrap();
        let mut st = crate::states::StableStates::new(&cfg);
        let budget = cfg.evals_per_tick;
        let mut last = 0usize;
        for (i, &t) in thetas.iter().enumerate() {
            if !t.is_finite() {
                continue;
            }
            d.observe(t);
            if st.scanning() {
                if st.work(budget) {
                    let peaks: Vec<String> = st
                        .states()
                        .iter()
                        .map(|s| format!("{:.1}", s.peak_rad * 180.0 / PI))
                        .collect();
                    std::println!("  tick {}: states {:?}", i + 1, peaks);
                }
            } else if d.work(budget) {
                let passes: Vec<u32> =
                    d.fits().iter().filter(|f| f.k > 0).map(|f| f.passes).collect();
                std::println!(
                    "cycle {} published at tick {} (length {} ticks): K {} passes {:?}",
                    d.cycles(),
                    i + 1,
                    i + 1 - last,
                    d.mixture().map_or(0, |m| m.k()),
                    passes
                );
                last = i + 1;
                if let Some(m) = d.mixture() {
                    st.begin(m);
                }
            }
        }
        let m = d.mixture().unwrap();
        for c in m.components() {
            std::println!(
                "component w {:.4} mean {:.2} sigma {:.2}",
                c.weight,
                c.mean_rad * 180.0 / PI,
                c.sigma_rad * 180.0 / PI
            );
        }
        for s in st.states() {
            std::println!(
                "state {} peak {:.2} [{:.2}, {:.2}]",
                crate::states::label_char(s.label),
                s.peak_rad * 180.0 / PI,
                s.lower_rad * 180.0 / PI,
                s.upper_rad * 180.0 / PI
            );
        }
    }

    #[test]
    fn learner_state_size() {
        let size = core::mem::size_of::<DensityLearner>();
        std::println!("DensityLearner: {size} bytes");
        assert!(size < EM_BINS * 4 + 2048, "{size}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]
        /// The slicing is invisible: any budget gives the same mixture bits (bins are visited
        /// in the same order), and a published mixture is a valid one.
        #[test]
        fn budget_does_not_change_the_fit(seed in 0u64..1000, budget in 8u32..5000) {
            let mut rng = rng_from_seed(seed);
            let truth = [(0.5, 30.0, 10.0), (0.5, 200.0, 20.0)];
            let mut a = DensityLearner::new(LearningConfig::default()).unwrap();
            let mut b = a.clone();
            for _ in 0..5000 {
                let t = draw(&mut rng, &truth);
                a.observe(t);
                b.observe(t);
            }
            proptest::prop_assert!(a.finish_cycle(budget, 10_000_000));
            proptest::prop_assert!(b.finish_cycle(100_000, 10_000_000));
            let (ma, mb) = (a.mixture().unwrap(), b.mixture().unwrap());
            proptest::prop_assert_eq!(ma, mb);
            let total: f32 = ma.components().iter().map(|c| c.weight).sum();
            proptest::prop_assert!((total - 1.0).abs() < 1e-5);
            for c in ma.components() {
                proptest::prop_assert!((0.0..TAU).contains(&c.mean_rad));
                proptest::prop_assert!((SIGMA_MIN_RAD..=SIGMA_MAX_RAD).contains(&c.sigma_rad));
            }
        }
    }
}
