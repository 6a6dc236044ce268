//! The core's own f32 exp, ln and sincos: the only transcendentals that do not go through
//! `libm` (lib.rs, "Guarantees").
//!
//! Why they exist: libm's `expf`, `logf`, `sinf` and `cosf` evaluate in f64 (musl's
//! algorithms), which the Cortex-M4F emulates in software: hundreds of instructions each, and
//! the density's EM pass calls them per bin and component. These f32-only versions (Cephes'
//! polynomials, range reduction by exact bit manipulation) take 20-40 instructions, are
//! bit-identical on every IEEE-754 target (Rust never contracts into an FMA, and no platform
//! libm is involved), and their error against libm is pinned by a test
//! ([`EXP_F32_MAX_REL_ERROR`], [`LN_F32_MAX_ABS_ERROR`], [`SINCOS_F32_MAX_ABS_ERROR`]).
//!
//! exp has one polynomial, in `exp_neg` (the unchecked exp(-a) of the EM's inner loop);
//! [`exp_f32`] is its range checks around it.

/// exp(-a) for a in [0, 87], without range checks: -a = n ln 2 + r (Cody-Waite, |r| <=
/// ln 2 / 2), a degree-5 minimax polynomial for e^r (Cephes `expf`), 2^n from the exponent
/// bits (n in [-126, 0], so 2^n is a normal number). For the EM's inner loop, whose caller
/// has already cut a off at 40; outside [0, 87] the result is wrong (but nothing panics:
/// the casts saturate).
#[inline(always)]
pub(crate) fn exp_neg(a: f32) -> f32 {
    const LOG2E: f32 = core::f32::consts::LOG2_E;
    // ln 2 split so that n * LN2_HI is exact for |n| < 2^10.
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = -a;
    // Round to nearest (x <= 0: subtracting 0.5 and truncating towards zero).
    let n = (x * LOG2E - 0.5) as i32;
    let nf = n as f32;
    let r = (x - nf * LN2_HI) - nf * LN2_LO;
    let z = r * r;
    let p = ((((1.987_569_2e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 0.5;
    let y = p * z + r + 1.0;
    // The exponent field n + 127, in [1, 127] for a in [0, 87].
    y * f32::from_bits(((n + 127) as u32 & 0xff) << 23)
}

/// exp(x) for x in [-87, 0], in f32 only (`exp_neg` of -x). Relative error against
/// `libm::expf` below [`EXP_F32_MAX_REL_ERROR`] on [-87, 0] (a test sweeps it); x above 0 is
/// treated as 0, and x below -87 or NaN gives 0.
#[inline]
pub fn exp_f32(x: f32) -> f32 {
    if x.is_nan() || x < -87.0 {
        return 0.0;
    }
    exp_neg(if x > 0.0 { 0.0 } else { -x })
}

/// Relative error bound of [`exp_f32`] against `libm::expf` on [-87, 0].
pub const EXP_F32_MAX_REL_ERROR: f32 = 5.0e-7;

/// ln(x) for finite x > 0 in f32 only: x = 2^e m with m in [sqrt(1/2), sqrt(2)), ln m =
/// 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.172, by its odd series to s^9 (truncation
/// below 2e-9). Absolute error against `libm::logf` below [`LN_F32_MAX_ABS_ERROR`] for
/// x in [1e-30, 1e30] (pinned by a test). Returns -104 for x <= 0 or subnormal x, and
/// treats non-finite x as the largest f32.
#[inline]
pub fn ln_f32(x: f32) -> f32 {
    const LN2: f32 = core::f32::consts::LN_2;
    const SQRT_HALF_BITS: u32 = 0x3f35_04f3;
    if x.is_nan() || x < f32::MIN_POSITIVE {
        return -104.0;
    }
    let x = if x > f32::MAX { f32::MAX } else { x };
    let bits = x.to_bits();
    // Exponent relative to m in [sqrt(1/2), sqrt(2)).
    let e = (bits.wrapping_sub(SQRT_HALF_BITS) as i32) >> 23;
    let m = f32::from_bits(bits.wrapping_sub((e << 23) as u32));
    let s = (m - 1.0) / (m + 1.0);
    let z = s * s;
    let series = (((z * (1.0 / 9.0) + 1.0 / 7.0) * z + 1.0 / 5.0) * z + 1.0 / 3.0) * z;
    let ln_m = 2.0 * s + 2.0 * s * series;
    e as f32 * LN2 + ln_m
}

/// Absolute error bound of [`ln_f32`] against `libm::logf` on [1e-30, 1e30].
pub const LN_F32_MAX_ABS_ERROR: f32 = 1.0e-5;

/// (sin theta, cos theta) for theta in [0, 2 pi) (any finite theta within a few turns), in
/// f32 only: quadrant reduction by multiples of pi / 2 (Cody-Waite), Cephes' `sinf`/`cosf`
/// polynomials on [-pi/4, pi/4]. Absolute error against `libm::sinf`/`cosf` below
/// [`SINCOS_F32_MAX_ABS_ERROR`] on [0, 2 pi) (pinned by a test).
#[inline]
pub fn sincos_f32(theta: f32) -> (f32, f32) {
    const TWO_OVER_PI: f32 = core::f32::consts::FRAC_2_PI;
    const PIO2_HI: f32 = 1.570_312_5;
    const PIO2_LO: f32 = 4.838_268e-4;
    let k = (theta * TWO_OVER_PI + if theta < 0.0 { -0.5 } else { 0.5 }) as i32;
    let kf = k as f32;
    let r = (theta - kf * PIO2_HI) - kf * PIO2_LO;
    let z = r * r;
    let sin_r = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * r + r;
    let cos_r =
        ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    match k & 3 {
        0 => (sin_r, cos_r),
        1 => (cos_r, -sin_r),
        2 => (-sin_r, -cos_r),
        _ => (-cos_r, sin_r),
    }
}

/// Absolute error bound of [`sincos_f32`] against `libm::sinf`/`libm::cosf` on [0, 2 pi).
pub const SINCOS_F32_MAX_ABS_ERROR: f32 = 1.0e-6;

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::TAU;

    #[test]
    fn fast_transcendentals_are_within_their_bounds() {
        // exp on [-87, 0], relative, and on the EM's range [-40, 0] more densely.
        let mut worst = 0f64;
        for i in 0..=2_000_000u32 {
            let x = -87.0 * i as f32 / 2_000_000.0;
            let (got, want) = (exp_f32(x) as f64, libm::expf(x) as f64);
            worst = worst.max(((got - want) / want).abs());
        }
        std::println!("exp_f32: max relative error {worst:.3e}");
        assert!(worst < EXP_F32_MAX_REL_ERROR as f64, "{worst}");
        assert_eq!(exp_f32(0.0), 1.0);
        assert_eq!(exp_f32(-100.0), 0.0);
        assert_eq!(exp_f32(f32::NAN), 0.0);
        // ln on [1e-30, 1e30], absolute.
        let mut worst = 0f64;
        for i in 0..=2_000_000u32 {
            let x = libm::powf(10.0, -30.0 + 60.0 * i as f32 / 2_000_000.0);
            worst = worst.max((ln_f32(x) as f64 - libm::logf(x) as f64).abs());
        }
        std::println!("ln_f32: max absolute error {worst:.3e}");
        assert!(worst < LN_F32_MAX_ABS_ERROR as f64, "{worst}");
        assert_eq!(ln_f32(1.0), 0.0);
        assert_eq!(ln_f32(0.0), -104.0);
        // sin and cos on [0, 2 pi), absolute.
        let mut worst = 0f64;
        for i in 0..2_000_000u32 {
            let t = TAU * i as f32 / 2_000_000.0;
            let (s, c) = sincos_f32(t);
            worst = worst.max((s as f64 - libm::sinf(t) as f64).abs());
            worst = worst.max((c as f64 - libm::cosf(t) as f64).abs());
        }
        std::println!("sincos_f32: max absolute error {worst:.3e}");
        assert!(worst < SINCOS_F32_MAX_ABS_ERROR as f64, "{worst}");
    }

    /// The output bits of all three functions on every 4099th f32 (sincos within 4 turns),
    /// hashed with FNV-1a 64: the value was computed with the two exp copies this module
    /// replaced (density.rs before issue 17), so the one polynomial gives their bits. (An
    /// exhaustive run over all 2^32 inputs, and over every a in [0, 87] for the unchecked
    /// copy, found no difference either.)
    #[test]
    fn output_bits_are_those_of_the_replaced_copies() {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut mix = |b: u32| {
            for byte in b.to_le_bytes() {
                h ^= byte as u64;
                h = h.wrapping_mul(0x100_0000_01b3);
            }
        };
        for bits in (0..=u32::MAX).step_by(4099) {
            let x = f32::from_bits(bits);
            mix(exp_f32(x).to_bits());
            mix(ln_f32(x).to_bits());
            if libm::fabsf(x) <= 8.0 * core::f32::consts::PI {
                let (s, c) = sincos_f32(x);
                mix(s.to_bits());
                mix(c.to_bits());
            }
        }
        assert_eq!(h, 0x9338_4d0f_1e16_19f9);
        // The unchecked exp is exp_f32 of the negated argument on its whole domain.
        for bits in (0..=87.0f32.to_bits()).step_by(997).chain([0, 87.0f32.to_bits()]) {
            let a = f32::from_bits(bits);
            assert_eq!(exp_neg(a).to_bits(), exp_f32(-a).to_bits(), "{a:e}");
        }
    }
}
