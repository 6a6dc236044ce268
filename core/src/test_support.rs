//! Helpers shared by the unit tests of several modules (compiled for tests only).

use crate::density::wrapped_residual;
use crate::rng::{open_unit_f32, rng_from_seed, standard_normal};
use core::f32::consts::PI;
use std::vec::Vec;

/// Degrees to radians.
pub(crate) fn deg(x: f32) -> f32 {
    x * PI / 180.0
}

/// Circular distance between two angles in radians, in degrees.
pub(crate) fn dist_deg(a: f32, b: f32) -> f32 {
    libm::fabsf(wrapped_residual(a, b)) * 180.0 / PI
}

/// A theta stream (radians) of `n` ticks from a Markov switching process between three
/// states at 40, 160 and 270 degrees: AR(1) within a state (rho = 0.98, tau ~ 100 ticks), a
/// jump to another state with probability 1/400 per tick. Raw n would overstate the evidence
/// a hundredfold; the batch-means n_eff must keep K honest.
pub(crate) fn correlated_stream(seed: u64, n: usize) -> Vec<f32> {
    let centres = [(40.0f32, 10.0f32), (160.0, 12.0), (270.0, 8.0)];
    let mut rng = rng_from_seed(seed);
    let rho = 0.98f32;
    let q = libm::sqrtf(1.0 - rho * rho);
    let (mut state, mut z) = (0usize, 0.0f32);
    (0..n)
        .map(|_| {
            if open_unit_f32(&mut rng) < 1.0 / 400.0 {
                state = (state + 1 + (open_unit_f32(&mut rng) < 0.5) as usize) % 3;
            }
            z = rho * z + q * standard_normal(&mut rng);
            let (m, s) = centres[state];
            crate::sense::wrap_angle(deg(m) + deg(s) * z)
        })
        .collect()
}
