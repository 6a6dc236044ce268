//! The offline reference of the paper's section 3.3 (std, f64): EM of a wrapped-normal
//! mixture on the 3600-bin histogram of a whole theta record, MDL over K = 1..=K_max, the
//! peaks of the fitted density and their stable regions (steepest ascent before a peak to the
//! steepest descent after it, the erratum of eq. 5 in docs/DESIGN.md).
//!
//! It is the oracle for the streaming model of `rollover_core::density` and shares its
//! definitions (wrapped normals with the images j = -1, 0, 1 of the wrapped residual, the same
//! sigma bounds, MDL = -n_eff l + ((3K - 1) / 2) ln n_eff with n_eff = n / min(tau, 101 ticks),
//! tau from batch means of (cos, sin) over 30 s batches), but runs every EM to convergence (1e-9 nats per
//! pass, up to 2000 passes) from several starts per K (the greedy split of the K - 1 fit,
//! K components at the circular quantiles of the data, and the [`POLISHED_STARTS`] most likely
//! of [`RANDOM_STARTS`] random starts after [`SCREEN_PASSES`] passes on the 1-degree
//! histogram), keeping the most likely. Peaks are
//! located on a grid 10x finer than the histogram.

use crate::histogram::{Binning, histogram};
use rollover_core::config::{HIST_BINS, MAX_COMPONENTS, TAU_BATCH_TICKS};
use rollover_core::density::{SIGMA_MAX_RAD, SIGMA_MIN_RAD};
use rollover_core::rng::splitmix64;
use serde::Serialize;
use std::f64::consts::{PI, TAU};

/// One wrapped-normal component (radians).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Component {
    /// Mixing weight.
    pub weight: f64,
    /// Mean direction, [0, 2 pi).
    pub mean_rad: f64,
    /// sigma, radians.
    pub sigma_rad: f64,
}

/// The fit for one K.
#[derive(Clone, Debug, Serialize)]
pub struct Fit {
    /// Number of components.
    pub k: usize,
    /// The components.
    pub components: Vec<Component>,
    /// Mean log bin probability per sample, nats.
    pub mean_log_likelihood: f64,
    /// MDL, nats.
    pub mdl: f64,
}

/// A stable state of the batch reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct State {
    /// Label index, 0 = A.
    pub label: u8,
    /// Peak, radians.
    pub peak_rad: f64,
    /// Lower bound, radians.
    pub lower_rad: f64,
    /// Upper bound, radians.
    pub upper_rad: f64,
    /// Probability mass of the region.
    pub weight: f64,
}

/// The whole analysis of one record.
#[derive(Clone, Debug, Serialize)]
pub struct BatchResult {
    /// Samples with a defined theta.
    pub n: u64,
    /// Correlation time, ticks.
    pub tau_ticks: f64,
    /// n / min(tau, LearningConfig::max_tau_ticks).
    pub n_eff: f64,
    /// Fits for K = 1..=K_max (index K - 1).
    pub fits: Vec<Fit>,
    /// Index into `fits` of the least MDL.
    pub best: usize,
    /// The stable states of the best fit, sorted by peak.
    pub states: Vec<State>,
}

impl BatchResult {
    /// The chosen fit.
    pub fn best_fit(&self) -> &Fit {
        &self.fits[self.best]
    }
}

const BIN: f64 = TAU / HIST_BINS as f64;

fn wrap(a: f64) -> f64 {
    let r = a.rem_euclid(TAU);
    if r >= TAU { 0.0 } else { r }
}

fn residual(t: f64, m: f64) -> f64 {
    let mut d = t - m;
    while d >= PI {
        d -= TAU;
    }
    while d < -PI {
        d += TAU;
    }
    d
}

/// Density per radian and its slope.
pub fn density_and_slope(comps: &[Component], theta: f64) -> (f64, f64) {
    let (mut p, mut dp) = (0.0, 0.0);
    for c in comps {
        let d = residual(theta, c.mean_rad);
        let norm = c.weight / (c.sigma_rad * TAU.sqrt());
        for j in [-1.0, 0.0, 1.0] {
            let x = d + j * TAU;
            let e = (-x * x / (2.0 * c.sigma_rad * c.sigma_rad)).exp();
            p += norm * e;
            dp -= norm * e * x / (c.sigma_rad * c.sigma_rad);
        }
    }
    (p, dp)
}

/// Batch-means correlation time of theta in ticks (the core's estimator, in f64); `None`
/// with fewer than two batches. Undefined samples are skipped.
pub fn correlation_time(thetas: &[f32]) -> Option<f64> {
    let v: Vec<f64> = thetas.iter().filter(|t| t.is_finite()).map(|&t| t as f64).collect();
    let l = TAU_BATCH_TICKS as usize;
    let nb = v.len() / l;
    if nb < 2 {
        return None;
    }
    let (c, s): (Vec<f64>, Vec<f64>) = v.iter().map(|t| (t.cos(), t.sin())).unzip();
    let n = v.len() as f64;
    let (mc, ms) = (c.iter().sum::<f64>() / n, s.iter().sum::<f64>() / n);
    let total_var = 1.0 - (mc * mc + ms * ms);
    if total_var <= 1e-6 {
        return Some(1.0);
    }
    let bm = |x: &[f64]| -> Vec<f64> {
        (0..nb).map(|b| x[b * l..(b + 1) * l].iter().sum::<f64>() / l as f64).collect()
    };
    let var = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        x.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / (x.len() as f64 - 1.0)
    };
    let tau = l as f64 * (var(&bm(&c)) + var(&bm(&s))) / total_var;
    Some(tau.clamp(1.0, n))
}

/// EM from `init` to convergence; returns (components, mean log-likelihood) or `None` when a
/// component empties.
fn em(hist: &[u64], init: &[Component], n_eff: f64) -> Option<(Vec<Component>, f64)> {
    em_limited(hist, init, n_eff, 2000)
}

/// [`em`] on a histogram of any number of bins over [0, 2 pi), at most `max_passes` passes.
fn em_limited(
    hist: &[u64],
    init: &[Component],
    n_eff: f64,
    max_passes: usize,
) -> Option<(Vec<Component>, f64)> {
    let bin = TAU / hist.len().max(1) as f64;
    let mut comps = init.to_vec();
    let k = comps.len();
    let total: f64 = hist.iter().map(|&c| c as f64).sum();
    let mut prev = f64::NEG_INFINITY;
    let mut ll = f64::NEG_INFINITY;
    for _ in 0..max_passes {
        let mut acc = vec![(0.0f64, 0.0f64, 0.0f64); k];
        ll = 0.0;
        for (b, &c) in hist.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let theta = (b as f64 + 0.5) * bin;
            let mut q = vec![[(0.0f64, 0.0f64); 3]; k];
            let mut p = 0.0;
            for (i, comp) in comps.iter().enumerate() {
                let d = residual(theta, comp.mean_rad);
                let norm = comp.weight / (comp.sigma_rad * TAU.sqrt());
                for (jj, j) in [-1.0, 0.0, 1.0].iter().enumerate() {
                    let x = d + j * TAU;
                    let v = norm * (-x * x / (2.0 * comp.sigma_rad * comp.sigma_rad)).exp();
                    q[i][jj] = (x, v);
                    p += v;
                }
            }
            let cf = c as f64;
            ll += cf * (p * bin).max(1e-300).ln();
            if p > 0.0 {
                for i in 0..k {
                    for &(x, v) in &q[i] {
                        let r = cf * v / p;
                        acc[i].0 += r;
                        acc[i].1 += r * x;
                        acc[i].2 += r * x * x;
                    }
                }
            }
        }
        ll /= total;
        for (c, &(n, s1, s2)) in comps.iter_mut().zip(&acc) {
            let w = n / total;
            if w < rollover_core::density::WEIGHT_MIN as f64 {
                return None;
            }
            let shift = s1 / n;
            c.weight = w;
            c.mean_rad = wrap(c.mean_rad + shift);
            c.sigma_rad = (s2 / n - shift * shift)
                .max(0.0)
                .sqrt()
                .clamp(SIGMA_MIN_RAD as f64, SIGMA_MAX_RAD as f64);
        }
        if (ll - prev) * n_eff < 1e-9 {
            break;
        }
        prev = ll;
    }
    Some((comps, ll))
}

/// Greedy split: the fit plus a component at the 3.6 degree block most under-modelled.
fn split(hist: &[u64], fit: &[Component]) -> Vec<Component> {
    let total: f64 = hist.iter().map(|&c| c as f64).sum();
    let block = 36;
    let mut best = (f64::NEG_INFINITY, 0usize);
    for b0 in (0..HIST_BINS).step_by(block) {
        let mut r = 0.0;
        for (b, &c) in hist.iter().enumerate().skip(b0).take(block) {
            let p = density_and_slope(fit, (b as f64 + 0.5) * BIN).0;
            r += c as f64 - total * BIN * p;
        }
        if r > best.0 {
            best = (r, b0);
        }
    }
    let k = fit.len() + 1;
    let share = 1.0 / k as f64;
    let mut out: Vec<Component> =
        fit.iter().map(|c| Component { weight: c.weight * (1.0 - share), ..*c }).collect();
    out.push(Component {
        weight: share,
        mean_rad: (best.1 as f64 + block as f64 / 2.0) * BIN,
        sigma_rad: 5f64.to_radians(),
    });
    out
}

/// K components at the circular quantiles of the histogram, starting from its emptiest bin.
fn quantile_start(hist: &[u64], k: usize) -> Vec<Component> {
    let total: f64 = hist.iter().map(|&c| c as f64).sum();
    let start = (0..HIST_BINS).min_by_key(|&b| hist[b]).unwrap_or(0);
    let mut out = Vec::with_capacity(k);
    let mut acc = 0.0;
    let mut q = 0;
    for i in 0..HIST_BINS {
        let b = (start + i) % HIST_BINS;
        acc += hist[b] as f64;
        while q < k && acc >= total * (q as f64 + 0.5) / k as f64 {
            out.push(Component {
                weight: 1.0 / k as f64,
                mean_rad: (b as f64 + 0.5) * BIN,
                sigma_rad: (TAU / (4.0 * k as f64)).min(SIGMA_MAX_RAD as f64),
            });
            q += 1;
        }
    }
    while out.len() < k {
        out.push(Component { weight: 1.0 / k as f64, mean_rad: 0.0, sigma_rad: 1.0 });
    }
    out
}

/// Random starts per K (besides the quantile and greedy-split starts), screened on the
/// 1-degree histogram.
pub const RANDOM_STARTS: usize = 24;

/// EM passes a random start gets on the 1-degree histogram before the screening.
pub const SCREEN_PASSES: usize = 300;

/// Screened random starts that are then run to convergence on the 3600 bins.
pub const POLISHED_STARTS: usize = 3;

/// `RANDOM_STARTS` K-component starts: means uniform on the circle, sigma uniform in
/// [3, 40] degrees, equal weights, from a fixed-seed SplitMix64 (so the batch result is a
/// pure function of the record).
fn random_starts(k: usize) -> Vec<Vec<Component>> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64 ^ (k as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    let mut unit = move || (splitmix64(&mut state) >> 11) as f64 / (1u64 << 53) as f64;
    (0..RANDOM_STARTS)
        .map(|_| {
            (0..k)
                .map(|_| Component {
                    weight: 1.0 / k as f64,
                    mean_rad: unit() * TAU,
                    sigma_rad: (3.0 + 37.0 * unit()).to_radians(),
                })
                .collect()
        })
        .collect()
}

/// The 3600-bin histogram summed into 360 bins of 1 degree.
fn coarse_histogram(hist: &[u64]) -> Vec<u64> {
    hist.chunks(HIST_BINS / 360).map(|c| c.iter().sum()).collect()
}

/// The peaks and regions of a mixture, sorted by peak, labelled in theta order.
pub fn stable_states(comps: &[Component]) -> Vec<State> {
    let n = HIST_BINS * 10;
    let h = TAU / n as f64;
    let pts: Vec<(f64, f64, f64)> = (0..n)
        .map(|g| {
            let t = (g as f64 + 0.5) * h;
            let (p, dp) = density_and_slope(comps, t);
            (t, p, dp)
        })
        .collect();
    // Runs of the slope's sign (zeros keep the sign of their run).
    struct Run {
        positive: bool,
        ext: f64,
        ext_pos: f64,
        end: f64,
        end_p: f64,
    }
    let mut runs: Vec<Run> = Vec::new();
    let mut cur: Option<Run> = None;
    let mut prev_dp = 0.0;
    let mut prev_p = 0.0;
    for &(t, p, dp) in &pts {
        if dp == 0.0 {
            continue;
        }
        let pos = dp > 0.0;
        match cur.as_mut() {
            None => {
                cur = Some(Run { positive: pos, ext: dp.abs(), ext_pos: t, end: 0.0, end_p: 0.0 })
            }
            Some(r) if r.positive != pos => {
                let f = prev_dp / (prev_dp - dp);
                let mut done = std::mem::replace(
                    r,
                    Run { positive: pos, ext: dp.abs(), ext_pos: t, end: 0.0, end_p: 0.0 },
                );
                done.end = wrap(t - h + f * h);
                done.end_p = if done.positive { p.max(prev_p) } else { p.min(prev_p) };
                runs.push(done);
            }
            Some(r) => {
                if dp.abs() > r.ext {
                    r.ext = dp.abs();
                    r.ext_pos = t;
                }
            }
        }
        prev_dp = dp;
        prev_p = p;
    }
    let Some(last) = cur else { return Vec::new() };
    if runs.is_empty() {
        return Vec::new();
    }
    if runs[0].positive == last.positive {
        if last.ext > runs[0].ext {
            runs[0].ext = last.ext;
            runs[0].ext_pos = last.ext_pos;
        }
    } else {
        let mut l = last;
        l.end = 0.0;
        l.end_p = density_and_slope(comps, 0.0).0;
        runs.push(l);
    }
    let m = runs.len();
    let total: f64 = pts.iter().map(|p| p.1 * h).sum();
    let mass = |a: f64, b: f64| -> f64 {
        let span = (b - a).rem_euclid(TAU);
        let steps = (span / h).round() as usize;
        (0..steps).map(|i| density_and_slope(comps, a + (i as f64 + 0.5) * h).0 * h).sum::<f64>()
            / total
    };
    let highest = runs.iter().filter(|r| r.positive).map(|r| r.end_p).fold(0.0, f64::max);
    let mut states: Vec<State> = (0..m)
        .filter(|&i| runs[i].positive && !runs[(i + 1) % m].positive)
        .filter(|&i| {
            // The core's prominence rule (the highest peak always counts).
            if runs[i].end_p >= highest {
                return true;
            }
            let valley = runs[(i + m - 1) % m].end_p.max(runs[(i + 1) % m].end_p);
            runs[i].end_p - valley
                >= rollover_core::states::PEAK_MIN_PROMINENCE as f64 * runs[i].end_p
        })
        .map(|i| {
            let (lo, hi) = (runs[i].ext_pos, runs[(i + 1) % m].ext_pos);
            State {
                label: 0,
                peak_rad: runs[i].end,
                lower_rad: lo,
                upper_rad: hi,
                weight: mass(lo, hi),
            }
        })
        .collect();
    states.sort_by(|a, b| a.peak_rad.total_cmp(&b.peak_rad));
    for (i, s) in states.iter_mut().enumerate() {
        s.label = i as u8;
    }
    states
}

/// The paper's section 3.3 on a theta record (radians per tick, NaN where undefined).
pub fn analyse(thetas: &[f32], k_max: usize) -> BatchResult {
    let k_max = k_max.clamp(1, MAX_COMPONENTS);
    let hist = histogram(thetas, Binning::Core);
    let coarse = coarse_histogram(&hist);
    let n: u64 = hist.iter().sum();
    let learning = rollover_core::learning::LearningConfig::default();
    let tau = correlation_time(thetas).unwrap_or(f64::from(learning.default_tau_ticks));
    // The same cap as the streaming model (rollover_core::density, "MDL and correlated samples").
    let n_eff = (n as f64 / tau.min(f64::from(learning.max_tau_ticks))).max(1.0);
    let mut fits: Vec<Fit> = Vec::new();
    for k in 1..=k_max {
        let mut starts = vec![quantile_start(&hist, k)];
        if let Some(prev) = fits.last()
            && !prev.components.is_empty()
        {
            starts.push(split(&hist, &prev.components));
        }
        // Random starts, screened on the 1-degree bins; the most likely go to the 3600 bins.
        let mut screened: Vec<(Vec<Component>, f64)> = random_starts(k)
            .iter()
            .filter_map(|s| em_limited(&coarse, s, n_eff, SCREEN_PASSES))
            .collect();
        screened.sort_by(|a, b| b.1.total_cmp(&a.1));
        starts.extend(screened.into_iter().take(POLISHED_STARTS).map(|(c, _)| c));
        let best =
            starts.iter().filter_map(|s| em(&hist, s, n_eff)).max_by(|a, b| a.1.total_cmp(&b.1));
        let fit = match best {
            Some((components, ll)) => {
                let kp = (3 * k - 1) as f64;
                Fit {
                    k,
                    components,
                    mean_log_likelihood: ll,
                    mdl: -n_eff * ll + 0.5 * kp * n_eff.ln(),
                }
            }
            None => Fit {
                k,
                components: Vec::new(),
                mean_log_likelihood: f64::NEG_INFINITY,
                mdl: f64::INFINITY,
            },
        };
        fits.push(fit);
    }
    let best = (0..fits.len()).min_by(|&a, &b| fits[a].mdl.total_cmp(&fits[b].mdl)).unwrap_or(0);
    let states = stable_states(&fits[best].components);
    BatchResult { n, tau_ticks: tau, n_eff, fits, best, states }
}
