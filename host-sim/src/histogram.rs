//! The histogram of a theta record: [`HIST_BINS`] integer counts over [0, 2 pi) (the paper's
//! 3600 bins of 0.1 degree), the one behind `explore`'s theta_histogram.csv and peaks and
//! `analyze`'s batch reference ([`crate::batch`]).

use rollover_core::config::HIST_BINS;
use rollover_core::density::BIN_WIDTH_RAD;

/// Which bin a theta falls in. The two rules agree but within an f32 rounding of a bin edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Binning {
    /// The core's (`rollover_core::density`'s histogram): theta wrapped into [0, 2 pi), then
    /// `theta / BIN_WIDTH_RAD` in f32, truncated. The batch reference bins so, to be the
    /// streaming model's oracle.
    Core,
    /// `theta / 2 pi * HIST_BINS` in f64, truncated, theta not wrapped: explore's rule since
    /// its first runs. It puts 704 of the 1.09e9 f32 values in [0, 2 pi) one bin above the
    /// core's (about one sample in 20,000 of a recorded run); kept so that explore's
    /// theta_histogram.csv and summary.json keep their bytes.
    F64,
}

impl Binning {
    /// The bin of `theta` (radians; `None` when not finite); the last bin takes what rounds
    /// past it.
    pub fn bin(self, theta: f32) -> Option<usize> {
        if !theta.is_finite() {
            return None;
        }
        let b = match self {
            Self::Core => (rollover_core::sense::wrap_angle(theta) / BIN_WIDTH_RAD) as usize,
            Self::F64 => (theta as f64 / std::f64::consts::TAU * HIST_BINS as f64) as usize,
        };
        Some(b.min(HIST_BINS - 1))
    }
}

/// Counts of `thetas` (radians) per bin; samples that are not finite are skipped.
pub fn histogram(thetas: &[f32], binning: Binning) -> Vec<u64> {
    let mut h = vec![0u64; HIST_BINS];
    for b in thetas.iter().filter_map(|&t| binning.bin(t)) {
        h[b] += 1;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rules_agree_but_at_an_edge() {
        // A spread of thetas, none within rounding of an edge: the same bins.
        let thetas: Vec<f32> = (0..100_000).map(|i| (i as f32 * 0.618_034).fract() * 6.0).collect();
        assert_eq!(histogram(&thetas, Binning::Core), histogram(&thetas, Binning::F64));
        // 0.040142573 rad is within an f32 rounding of the edge of bins 22 and 23.
        assert_eq!(Binning::Core.bin(0.040_142_573), Some(22));
        assert_eq!(Binning::F64.bin(0.040_142_573), Some(23));
        for b in [Binning::Core, Binning::F64] {
            assert_eq!(b.bin(0.0), Some(0));
            assert_eq!(b.bin(std::f32::consts::TAU - 1e-6), Some(HIST_BINS - 1));
            assert_eq!(b.bin(f32::NAN), None);
            let h = histogram(&[0.1, f32::NAN, f32::INFINITY, 3.0], b);
            assert_eq!(h.iter().sum::<u64>(), 2);
        }
        // Only the core's wraps.
        assert_eq!(Binning::Core.bin(-0.05), Binning::Core.bin(std::f32::consts::TAU - 0.05));
        assert_eq!(Binning::F64.bin(-0.05), Some(0));
    }
}
