//! `StableStates`: the peaks of the theta density (paper, section 3.3 steps 2-3), their
//! regions and labels, and the classification of the current theta.
//!
//! A scan evaluates the published [`Mixture`]'s density p and slope p' on the 3600 bin
//! centres, sliced across ticks ([`StableStates::work`], a budget of component evaluations
//! per call, one component at one grid point each). The slope's sign changes split the circle
//! into alternating runs of ascent and descent; each ascent followed by a descent is a peak
//! (the zero of p' between them, linearly interpolated). Region i runs from the steepest
//! ascent before peak i (argmax p' on that ascent, eq. 4) to the steepest descent after it
//! (argmin p' on the following descent; the paper's eq. 5 writes argmax, an erratum:
//! docs/DESIGN.md).
//! An isolated Gaussian peak's region is therefore mu +- sigma. A peak that rises less than
//! [`PEAK_MIN_PROMINENCE`] above its higher neighbouring valley is not a state (counted). Points where p' is exactly 0
//! (the density underflowed far from every component) keep the sign of the run they are in.
//!
//! States are kept sorted by peak theta; neighbours wrap (the last state's next is the
//! first). Labels: the first detection labels the states A, B, C, ... in theta order from 0.
//! A refit that finds the same number of peaks, each within
//! [`LearningConfig::label_tolerance_rad`] of an old one after a cyclic rotation, keeps every
//! label (so "A" stays on its peak even when the peak drifts across 0 and sorts last);
//! anything else relabels from scratch and increments the [`epoch`](StableStates::epoch).

use crate::bounded::Bounded;
use crate::config::{HIST_BINS, MAX_STATES};
use crate::density::{BIN_WIDTH_RAD, Mixture, wrapped_residual};
use crate::learning::LearningConfig;
use crate::tagged::Tagged;
use core::f32::consts::TAU;

/// A peak counts as a stable state only if it rises at least this fraction of its height above
/// the higher of its two neighbouring valleys (0.1: 10 %). Keeps the shallow local maximum a
/// broad background component can leave beside a sharp peak from becoming a "state"; a peak of
/// the paper's kind (Fig. 5) rises far more.
pub const PEAK_MIN_PROMINENCE: f32 = 0.1;

/// Most slope runs a scan records (two per peak); a density with more sign changes than
/// this is not a usable set of states and the scan is discarded (counted).
pub const MAX_RUNS: usize = 4 * MAX_STATES + 8;

/// One stable state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StableState {
    /// Label index: 0 = A, 1 = B, ... ([`label_char`]).
    pub label: u8,
    /// Peak of the density, radians in [0, 2 pi).
    pub peak_rad: f32,
    /// Lower region bound (steepest ascent before the peak), radians in [0, 2 pi).
    pub lower_rad: f32,
    /// Upper region bound (steepest descent after the peak), radians in [0, 2 pi). The
    /// region is the counter-clockwise arc from `lower_rad` to `upper_rad`.
    pub upper_rad: f32,
    /// Probability mass of the region under the mixture, in [0, 1].
    pub weight: f32,
}

impl StableState {
    /// Whether theta (radians, [0, 2 pi)) is in the region (bounds included).
    pub fn contains(&self, theta: f32) -> bool {
        arc_offset(self.lower_rad, theta) <= arc_offset(self.lower_rad, self.upper_rad)
    }
}

/// Counter-clockwise angle from `from` to `to`, in [0, 2 pi).
fn arc_offset(from: f32, to: f32) -> f32 {
    let d = to - from;
    if d < 0.0 { d + TAU } else { d }
}

/// The letter of a label index: 0 -> 'A', 1 -> 'B', ... ('?' beyond 'Z').
pub fn label_char(label: u8) -> char {
    if label < 26 { (b'A' + label) as char } else { '?' }
}

/// Why a set of regions was rejected by [`StableStates::set_regions`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StatesError {
    /// More than [`MAX_STATES`] regions.
    TooMany,
    /// A bound or peak is not finite or outside [0, 2 pi), or the peak is outside its region.
    BadRegion,
}

impl core::fmt::Display for StatesError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::TooMany => "more stable states than MAX_STATES",
            Self::BadRegion => "a stable region is out of range or does not hold its peak",
        })
    }
}

impl core::error::Error for StatesError {}

/// A region given to [`StableStates::set_regions`]: (peak, lower, upper, weight).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    /// Peak, radians in [0, 2 pi).
    pub peak_rad: f32,
    /// Lower bound, radians in [0, 2 pi).
    pub lower_rad: f32,
    /// Upper bound, radians in [0, 2 pi).
    pub upper_rad: f32,
    /// Probability mass, [0, 1].
    pub weight: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Run {
    positive: bool,
    ext: f32,
    ext_pos: f32,
    ext_cum: f32,
    /// Where the run ends (interpolated zero of p'), and p there.
    end_pos: f32,
    end_density: f32,
}

impl Run {
    const ZERO: Self = Self {
        positive: false,
        ext: 0.0,
        ext_pos: 0.0,
        ext_cum: 0.0,
        end_pos: 0.0,
        end_density: 0.0,
    };
}

/// A scan in progress.
#[derive(Clone, Copy, Debug)]
struct Scan {
    mixture: Mixture,
    cursor: usize,
    cum: f32,
    prev_dp: f32,
    prev_p: f32,
    current: Option<Run>,
    runs: Bounded<Run, MAX_RUNS>,
    overflow: bool,
}

/// The stable states and the sliced scan that refreshes them.
#[derive(Clone, Debug)]
pub struct StableStates {
    states: Bounded<StableState, MAX_STATES>,
    generation: u32,
    epoch: u32,
    /// `Tagged`: an `Option<Scan>` would keep `None` in the niche of `Scan::overflow`.
    scan: Tagged<Scan>,
    label_tolerance_rad: f32,
    scans: u32,
    scans_discarded: u32,
    peaks_dropped: u32,
}

const STATE_ZERO: StableState =
    StableState { label: 0, peak_rad: 0.0, lower_rad: 0.0, upper_rad: 0.0, weight: 0.0 };

const REGION_ZERO: Region = Region { peak_rad: 0.0, lower_rad: 0.0, upper_rad: 0.0, weight: 0.0 };

impl StableStates {
    /// No states yet; labels persist within `config.label_tolerance_rad`.
    pub const fn new(config: &LearningConfig) -> Self {
        Self {
            states: Bounded::new(STATE_ZERO),
            generation: 0,
            epoch: 0,
            scan: Tagged::None,
            label_tolerance_rad: config.label_tolerance_rad,
            scans: 0,
            scans_discarded: 0,
            peaks_dropped: 0,
        }
    }

    /// The states, sorted by peak theta.
    pub fn states(&self) -> &[StableState] {
        self.states.as_slice()
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are no states yet.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Incremented every time the states are replaced (a scan completed or
    /// [`set_regions`](Self::set_regions)).
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// Incremented every time the labels were assigned afresh (the state set changed).
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// Completed scans, scans discarded (too many slope runs), and peaks dropped beyond
    /// [`MAX_STATES`].
    pub fn counters(&self) -> (u32, u32, u32) {
        (self.scans, self.scans_discarded, self.peaks_dropped)
    }

    /// Whether a scan is in progress.
    pub fn scanning(&self) -> bool {
        self.scan.is_some()
    }

    /// The index (in theta order) of the state whose region holds theta, or `None` between
    /// states.
    pub fn classify(&self, theta: f32) -> Option<usize> {
        self.states().iter().position(|s| s.contains(theta))
    }

    /// The state at index i (theta order).
    pub fn get(&self, i: usize) -> Option<&StableState> {
        self.states().get(i)
    }

    /// The index of the state with this label.
    pub fn index_of(&self, label: u8) -> Option<usize> {
        self.states().iter().position(|s| s.label == label)
    }

    /// The neighbour of index i towards increasing theta (wraps: the last state's next is the
    /// first).
    pub fn next(&self, i: usize) -> usize {
        let n = self.len();
        if n == 0 { 0 } else { (i + 1) % n }
    }

    /// The neighbour of index i towards decreasing theta (wraps).
    pub fn prev(&self, i: usize) -> usize {
        let n = self.len();
        if n == 0 { 0 } else { (i + n - 1) % n }
    }

    /// Starts a scan of `mixture` (abandoning any scan in progress).
    pub fn begin(&mut self, mixture: &Mixture) {
        self.scan = Tagged::Some(Scan {
            mixture: *mixture,
            cursor: 0,
            cum: 0.0,
            prev_dp: 0.0,
            prev_p: 0.0,
            current: None,
            runs: Bounded::new(Run::ZERO),
            overflow: false,
        });
    }

    /// Spends at most `budget` component evaluations on the scan in progress (at least one
    /// grid point per call). Returns `true` when this call completed it and replaced the
    /// states.
    pub fn work(&mut self, budget: u32) -> bool {
        let Some(scan) = self.scan.as_mut() else {
            return false;
        };
        let k = scan.mixture.k().max(1) as u32;
        let mut used = 0u32;
        while scan.cursor < HIST_BINS && (used == 0 || used + k <= budget) {
            used += k;
            let theta = (scan.cursor as f32 + 0.5) * BIN_WIDTH_RAD;
            let (p, dp) = scan.mixture.density_and_slope(theta);
            scan.cum += p * BIN_WIDTH_RAD;
            scan_point(scan, theta, p, dp);
            scan.cursor += 1;
        }
        if scan.cursor < HIST_BINS {
            return false;
        }
        let done = *scan;
        self.scan = Tagged::None;
        self.finish(&done);
        true
    }

    /// Runs a whole scan of `mixture` at once (tools and tests; 3600 K evaluations).
    pub fn rescan(&mut self, mixture: &Mixture) {
        self.begin(mixture);
        while !self.work(u32::MAX) {}
    }

    fn finish(&mut self, scan: &Scan) {
        self.scans = self.scans.wrapping_add(1);
        let mut runs = scan.runs;
        let mut overflow = scan.overflow;
        let total = scan.cum;
        if let Some(mut last) = scan.current {
            match runs.as_mut_slice().first_mut() {
                Some(first) if first.positive == last.positive => {
                    // The last run continues into the first across 0.
                    if last.ext > first.ext {
                        first.ext = last.ext;
                        first.ext_pos = last.ext_pos;
                        first.ext_cum = last.ext_cum;
                    }
                }
                _ => {
                    // The sign changes across 0 (or there was no change at all).
                    let t0 = (0.5) * BIN_WIDTH_RAD + TAU;
                    let tl = (HIST_BINS as f32 - 0.5) * BIN_WIDTH_RAD;
                    last.end_pos = crate::sense::wrap_angle(zero_between(
                        tl,
                        t0,
                        scan.prev_dp,
                        first_dp(scan),
                    ));
                    last.end_density = scan.prev_p;
                    if !runs.is_empty() && runs.push(last).is_err() {
                        overflow = true;
                    }
                }
            }
        }
        if overflow {
            self.scans_discarded = self.scans_discarded.wrapping_add(1);
            return;
        }
        let runs = runs.as_slice();
        let n = runs.len();
        // Peaks: an ascent followed by a descent, with their heights.
        let mut found = Bounded::<Region, MAX_RUNS>::new(REGION_ZERO);
        let mut heights = Bounded::<f32, MAX_RUNS>::new(0.0);
        // The highest peak is always a state (the prominence test below is local).
        let highest =
            runs.iter().filter(|r| r.positive).map(|r| r.end_density).fold(0.0, libm::fmaxf);
        for (i, r) in runs.iter().enumerate() {
            let Some(next) = runs.get((i + 1) % n.max(1)) else {
                continue;
            };
            if !r.positive || next.positive || n < 2 {
                continue;
            }
            // Prominence: the peak must rise PEAK_MIN_PROMINENCE above the higher of the
            // valleys on either side (the end of the descent after it and of the one before).
            let before = runs.get((i + n - 1) % n).map_or(0.0, |v| v.end_density);
            let valley = libm::fmaxf(before, next.end_density);
            if r.end_density < highest
                && r.end_density - valley < PEAK_MIN_PROMINENCE * r.end_density
            {
                self.peaks_dropped = self.peaks_dropped.wrapping_add(1);
                continue;
            }
            let mut mass = next.ext_cum - r.ext_cum;
            if mass < 0.0 {
                mass += total;
            }
            let weight = if total > 0.0 { libm::fminf(mass / total, 1.0) } else { 0.0 };
            // At most one peak per run: both have room.
            let region = Region {
                peak_rad: r.end_pos,
                lower_rad: r.ext_pos,
                upper_rad: next.ext_pos,
                weight,
            };
            if found.push(region).is_ok() {
                let _ = heights.push(r.end_density);
            }
        }
        // Keep the MAX_STATES highest peaks.
        while found.len() > MAX_STATES {
            let mut lowest = 0;
            for (i, h) in heights.iter().enumerate().skip(1) {
                if Some(h) < heights.get(lowest) {
                    lowest = i;
                }
            }
            found.remove(lowest);
            heights.remove(lowest);
            self.peaks_dropped = self.peaks_dropped.wrapping_add(1);
        }
        // Regions from a scan are valid by construction; an error leaves the states as they
        // were.
        let _ = self.set_regions(found.as_slice());
    }

    /// Replaces the states by these regions (any order), with the label persistence rule.
    /// The scan uses this; tools and tests can give regions directly (e.g. the batch
    /// reference's).
    pub fn set_regions(&mut self, regions: &[Region]) -> Result<(), StatesError> {
        if regions.len() > MAX_STATES {
            return Err(StatesError::TooMany);
        }
        let mut new = Bounded::<StableState, MAX_STATES>::new(STATE_ZERO);
        for r in regions {
            let ok = [r.peak_rad, r.lower_rad, r.upper_rad]
                .iter()
                .all(|v| v.is_finite() && (0.0..TAU).contains(v));
            let s = StableState {
                label: 0,
                peak_rad: r.peak_rad,
                lower_rad: r.lower_rad,
                upper_rad: r.upper_rad,
                weight: r.weight,
            };
            if !ok || !s.contains(r.peak_rad) {
                return Err(StatesError::BadRegion);
            }
            new.push(s).map_err(|_| StatesError::TooMany)?;
        }
        // One slice for every access below (each deref of a `Bounded` checks its length).
        let sorted = new.as_mut_slice();
        let n = sorted.len();
        // Sort by peak (insertion sort; n <= MAX_STATES).
        for i in 1..n {
            let mut j = i;
            while j > 0 {
                match (sorted.get(j - 1), sorted.get(j)) {
                    (Some(a), Some(b)) if a.peak_rad > b.peak_rad => sorted.swap(j - 1, j),
                    _ => break,
                }
                j -= 1;
            }
        }
        // Label persistence: the same count, matched after a cyclic rotation.
        let mut kept = false;
        let old_states = self.states.as_slice();
        if n == old_states.len() && n > 0 {
            let mut best: Option<(usize, f32)> = None;
            for r in 0..n {
                let mut worst = 0.0f32;
                for (i, old) in old_states.iter().enumerate() {
                    if let Some(s) = sorted.get((i + r) % n) {
                        let d = libm::fabsf(wrapped_residual(s.peak_rad, old.peak_rad));
                        worst = libm::fmaxf(worst, d);
                    }
                }
                if best.is_none_or(|(_, w)| worst < w) {
                    best = Some((r, worst));
                }
            }
            if let Some((r, worst)) = best
                && worst < self.label_tolerance_rad
            {
                for (i, old) in old_states.iter().enumerate() {
                    if let Some(s) = sorted.get_mut((i + r) % n) {
                        s.label = old.label;
                    }
                }
                kept = true;
            }
        }
        if !kept {
            for (i, s) in sorted.iter_mut().enumerate() {
                s.label = i as u8;
            }
            if n > 0 || !old_states.is_empty() {
                self.epoch = self.epoch.wrapping_add(1);
            }
        }
        self.states = new;
        self.generation = self.generation.wrapping_add(1);
        Ok(())
    }
}

/// The zero of the linear interpolation of p' between (t0, d0) and (t1, d1).
fn zero_between(t0: f32, t1: f32, d0: f32, d1: f32) -> f32 {
    let den = d0 - d1;
    if den != 0.0 && d0 != 0.0 {
        let f = libm::fminf(libm::fmaxf(d0 / den, 0.0), 1.0);
        t0 + f * (t1 - t0)
    } else {
        t0
    }
}

/// The slope at the first grid point (recorded when the first run was opened).
fn first_dp(scan: &Scan) -> f32 {
    // The first run's extreme is at least as steep as its first point; the interpolation
    // across 0 only needs the sign and a magnitude, and the first point's slope is not kept,
    // so use the first point re-evaluated.
    scan.mixture.density_and_slope(0.5 * BIN_WIDTH_RAD).1
}

fn scan_point(scan: &mut Scan, theta: f32, p: f32, dp: f32) {
    let sign = if dp > 0.0 {
        Some(true)
    } else if dp < 0.0 {
        Some(false)
    } else {
        None
    };
    match (scan.current.as_mut(), sign) {
        (None, Some(positive)) => {
            scan.current = Some(Run {
                positive,
                ext: libm::fabsf(dp),
                ext_pos: theta,
                ext_cum: scan.cum,
                end_pos: 0.0,
                end_density: 0.0,
            });
        }
        (Some(run), Some(positive)) if run.positive != positive => {
            let mut done = *run;
            done.end_pos = crate::sense::wrap_angle(zero_between(
                theta - BIN_WIDTH_RAD,
                theta,
                scan.prev_dp,
                dp,
            ));
            // p at the zero of p': the larger of the two points at a peak, the smaller at a
            // valley.
            done.end_density = if done.positive {
                libm::fmaxf(scan.prev_p, p)
            } else {
                libm::fminf(scan.prev_p, p)
            };
            if scan.runs.push(done).is_err() {
                scan.overflow = true;
            }
            *run = Run {
                positive,
                ext: libm::fabsf(dp),
                ext_pos: theta,
                ext_cum: scan.cum,
                end_pos: 0.0,
                end_density: 0.0,
            };
        }
        (Some(run), _) => {
            if libm::fabsf(dp) > run.ext {
                run.ext = libm::fabsf(dp);
                run.ext_pos = theta;
                run.ext_cum = scan.cum;
            }
        }
        (None, None) => {}
    }
    if sign.is_some() {
        scan.prev_dp = dp;
    }
    scan.prev_p = p;
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::density::Component;
    use crate::test_support::{deg, dist_deg};

    fn mix(c: &[(f32, f32, f32)]) -> Mixture {
        let comps: Vec<Component> = c
            .iter()
            .map(|&(w, m, s)| Component {
                weight: w,
                mean_rad: crate::sense::wrap_angle(deg(m)),
                sigma_rad: deg(s),
            })
            .collect();
        Mixture::new(&comps).unwrap()
    }

    fn states_of(m: &Mixture) -> StableStates {
        let mut s = StableStates::new(&LearningConfig::default());
        s.rescan(m);
        s
    }

    #[test]
    fn isolated_peak_region_is_mu_plus_minus_sigma() {
        let s = states_of(&mix(&[(1.0, 100.0, 10.0)]));
        assert_eq!(s.len(), 1);
        let a = s.states()[0];
        assert!(dist_deg(a.peak_rad, deg(100.0)) < 0.1, "{a:?}");
        assert!(dist_deg(a.lower_rad, deg(90.0)) < 0.15, "{a:?}");
        assert!(dist_deg(a.upper_rad, deg(110.0)) < 0.15, "{a:?}");
        assert!((a.weight - 0.6827).abs() < 0.01, "{a:?}");
        assert_eq!(label_char(a.label), 'A');
    }

    #[test]
    fn four_peaks_sorted_and_wrapping() {
        let s = states_of(&mix(&[
            (0.3, 358.0, 8.0),
            (0.3, 80.0, 12.0),
            (0.25, 180.0, 15.0),
            (0.15, 280.0, 10.0),
        ]));
        assert_eq!(s.len(), 4);
        let peaks: Vec<f32> = s.states().iter().map(|x| x.peak_rad).collect();
        assert!(peaks.windows(2).all(|w| w[0] < w[1]), "{peaks:?}");
        // The peak straddling 0 sorts last and its region wraps.
        let last = s.states()[3];
        assert!(dist_deg(last.peak_rad, deg(358.0)) < 0.5, "{last:?}");
        assert!(last.contains(deg(1.0)) && last.contains(deg(352.0)));
        assert_eq!(s.classify(deg(3.0)), Some(3));
        assert_eq!(s.classify(deg(80.0)), Some(0));
        assert_eq!(s.classify(deg(130.0)), None);
        assert_eq!(s.next(3), 0);
        assert_eq!(s.prev(0), 3);
    }

    #[test]
    fn labels_persist_when_peaks_move_a_little() {
        let mut s = states_of(&mix(&[(0.5, 2.0, 8.0), (0.5, 180.0, 10.0)]));
        assert_eq!(s.states()[0].label, 0); // A at 2 degrees
        let epoch = s.epoch();
        // The first peak drifts across 0: it sorts last but stays A.
        s.rescan(&mix(&[(0.5, 357.0, 8.0), (0.5, 183.0, 10.0)]));
        assert_eq!(s.epoch(), epoch);
        let a = s.index_of(0).unwrap();
        assert!(dist_deg(s.states()[a].peak_rad, deg(357.0)) < 0.5);
        assert_eq!(a, 1);
        assert_eq!(s.states()[0].label, 1); // B
        // A third peak appears: fresh labels in theta order.
        s.rescan(&mix(&[(0.4, 357.0, 8.0), (0.4, 183.0, 10.0), (0.2, 270.0, 10.0)]));
        assert_eq!(s.epoch(), epoch + 1);
        let labels: Vec<char> = s.states().iter().map(|x| label_char(x.label)).collect();
        assert_eq!(labels, ['A', 'B', 'C']);
    }

    #[test]
    fn sliced_scan_equals_whole_scan() {
        let m = mix(&[(0.6, 30.0, 9.0), (0.4, 200.0, 20.0)]);
        let whole = states_of(&m);
        let mut sliced = StableStates::new(&LearningConfig::default());
        sliced.begin(&m);
        let mut calls = 0;
        while !sliced.work(100) {
            calls += 1;
        }
        assert!(calls > 10);
        assert_eq!(whole.states(), sliced.states());
    }

    #[test]
    fn bad_regions_are_errors() {
        let mut s = StableStates::new(&LearningConfig::default());
        let r = Region { peak_rad: 1.0, lower_rad: 1.5, upper_rad: 2.0, weight: 0.5 };
        assert_eq!(s.set_regions(&[r]), Err(StatesError::BadRegion));
        let r = Region { peak_rad: f32::NAN, ..r };
        assert_eq!(s.set_regions(&[r]), Err(StatesError::BadRegion));
        assert!(s.is_empty());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// For random mixtures: peaks sorted, each peak inside its own region, regions
        /// disjoint, labels a permutation, and a peak classifies as its own state.
        #[test]
        fn regions_are_ordered_and_disjoint(
            comps in proptest::collection::vec((0.05f32..1.0, 0.0f32..360.0, 3.5f32..60.0), 1..=6)
        ) {
            let s = states_of(&mix(&comps));
            let st = s.states();
            proptest::prop_assert!(!st.is_empty() && st.len() <= comps.len());
            for (i, a) in st.iter().enumerate() {
                proptest::prop_assert!(a.contains(a.peak_rad));
                proptest::prop_assert_eq!(s.classify(a.peak_rad), Some(i));
                proptest::prop_assert!((0.0..=1.0).contains(&a.weight));
                if let Some(b) = st.get(i + 1) {
                    proptest::prop_assert!(a.peak_rad < b.peak_rad);
                }
                for (j, b) in st.iter().enumerate() {
                    if i != j {
                        proptest::prop_assert!(!b.contains(a.lower_rad) && !b.contains(a.upper_rad));
                    }
                }
            }
            let mut labels: Vec<u8> = st.iter().map(|x| x.label).collect();
            labels.sort_unstable();
            proptest::prop_assert_eq!(labels, (0..st.len() as u8).collect::<Vec<u8>>());
        }
    }
}
