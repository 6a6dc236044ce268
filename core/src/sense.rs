//! `SensorFrame`, its checks ([`FrameGate`]: a bad frame becomes a [`Fault`]), and the head
//! direction theta.
//!
//! The only sense of the scenario is vestibular: the gravity vector measured in the head frame
//! (what an IMU fixed to a robot's head gives). The head frame is right-handed:
//! - x: anterior, out through the face;
//! - y: the head's left;
//! - z: cranial, along the cranio-caudal axis towards the vertex.
//!
//! theta is the direction of the floor (gravity projected on the head's transverse x-y plane)
//! measured from the face direction about +z: theta = atan2(g_y, g_x) in [0, 2 pi).
//! 0 = face down (prone), pi/2 = the left side of the head towards the floor (lying on the
//! left side), pi = face up (supine), 3 pi/2 = lying on the right side.

use crate::config::TICK_US;
use core::f32::consts::TAU;

/// Smallest transverse part of the gravity vector, relative to its largest component, for
/// which theta is defined: 1e-3 (0.057 degrees from the cranio-caudal axis). Closer to the
/// axis (the infant upright or upside down) the floor direction is undefined and theta would be
/// noise.
pub const MIN_TRANSVERSE_RATIO: f32 = 1.0e-3;

/// Largest deviation of a frame's timestamp from its 20 ms slot, in microseconds, before the
/// frame counts as late ([`Fault::Overrun`]): a quarter of a tick. The slot is the previous
/// frame's timestamp plus 20 ms per sequence step.
pub const OVERRUN_TOLERANCE_US: u64 = 5_000;

/// One sensor sample, delivered every 20 ms tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorFrame {
    /// Sequence number, +1 per tick (wrapping at 2^32). The controller detects lost and
    /// repeated frames from it.
    pub seq: u32,
    /// When the plant sampled the frame, in microseconds on the plant's clock (any origin;
    /// wrapping is not handled: 2^64 us is 584,000 years). Frames are due every 20,000 us; one
    /// more than [`OVERRUN_TOLERANCE_US`] off its slot is a late tick ([`Fault::Overrun`]).
    pub time_us: u64,
    /// Gravity in the head frame (x anterior, y left, z cranial), any consistent unit
    /// (m/s^2 from an accelerometer, or a unit vector). Only its direction is used.
    pub gravity_head: [f32; 3],
}

/// Why a tick's frame was rejected. The controller counts each kind, answers with the safe
/// command and leaves its learning state untouched.
///
/// When a frame has several problems the first in this order is reported: a repeated
/// sequence number, a gap, a late frame, a non-finite value, a zero vector, an axis-aligned
/// vector, a frozen sensor.
///
/// What each kind leaves untouched ("learning stays uncorrupted"): a rejected frame never
/// reaches the density, the stable states or the generator (exploration pauses), and any
/// trial whose window or outcome spans it is dropped and counted. The density after a run
/// with rejected frames therefore equals the density of the same frame stream with those
/// frames removed. A frozen sensor is recognised only after
/// [`ControllerConfig::frozen_after_ticks`](crate::ControllerConfig::frozen_after_ticks)
/// identical frames, so up to that many - 1 stale samples enter the density per freeze.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Fault {
    /// A gravity component is NaN or infinite.
    NonFinite = 0,
    /// The gravity vector is exactly zero (a dead or disconnected sensor).
    ZeroGravity = 1,
    /// The gravity vector is within [`MIN_TRANSVERSE_RATIO`] of the cranio-caudal axis, where
    /// the floor direction is undefined.
    AxisAligned = 2,
    /// The sequence number skipped ahead: frames were lost. The controller resynchronises on
    /// the new number.
    SequenceGap = 3,
    /// The sequence number did not advance: a frame was delivered twice.
    SequenceRepeat = 4,
    /// The frame's timestamp is more than [`OVERRUN_TOLERANCE_US`] off its 20 ms slot: a late
    /// tick (the loop overran) or a clock jump. The next frame is judged from this one.
    Overrun = 5,
    /// The gravity vector has been bit-for-bit identical for
    /// [`ControllerConfig::frozen_after_ticks`](crate::ControllerConfig::frozen_after_ticks)
    /// frames: a real accelerometer always has noise, so the sensor or its driver is stuck.
    Frozen = 6,
}

impl Fault {
    /// Number of fault kinds (the length of [`FaultCounters`]).
    pub const COUNT: usize = 7;
    /// Every kind, in code order.
    pub const ALL: [Fault; Self::COUNT] = [
        Fault::NonFinite,
        Fault::ZeroGravity,
        Fault::AxisAligned,
        Fault::SequenceGap,
        Fault::SequenceRepeat,
        Fault::Overrun,
        Fault::Frozen,
    ];

    /// A stable lower-case name, for logs and machine-readable summaries.
    pub const fn name(self) -> &'static str {
        match self {
            Fault::NonFinite => "non_finite",
            Fault::ZeroGravity => "zero_gravity",
            Fault::AxisAligned => "axis_aligned",
            Fault::SequenceGap => "sequence_gap",
            Fault::SequenceRepeat => "sequence_repeat",
            Fault::Overrun => "overrun",
            Fault::Frozen => "frozen",
        }
    }
}

impl core::fmt::Display for Fault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Fault::NonFinite => "sensor frame has a NaN or infinite gravity component",
            Fault::ZeroGravity => "sensor frame has a zero gravity vector",
            Fault::AxisAligned => "gravity is along the cranio-caudal axis; theta is undefined",
            Fault::SequenceGap => "sensor frames were lost (sequence number skipped ahead)",
            Fault::SequenceRepeat => "sensor frame repeated (sequence number did not advance)",
            Fault::Overrun => "sensor frame late: more than 5 ms off its 20 ms slot (overrun)",
            Fault::Frozen => "sensor frozen: the gravity vector has not changed at all",
        })
    }
}

impl core::error::Error for Fault {}

/// Count of rejected frames per [`Fault`] kind. Saturates at `u32::MAX` (2.7 years of faults
/// at 50 Hz) instead of wrapping.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounters {
    counts: [u32; Fault::COUNT],
}

impl FaultCounters {
    /// No faults counted.
    pub const ZERO: Self = Self { counts: [0; Fault::COUNT] };

    /// Counts one fault of this kind.
    pub fn record(&mut self, fault: Fault) {
        if let Some(c) = self.counts.get_mut(fault as usize) {
            *c = c.saturating_add(1);
        }
    }

    /// Faults of this kind so far.
    pub fn get(&self, fault: Fault) -> u32 {
        self.counts.get(fault as usize).copied().unwrap_or(0)
    }

    /// Faults of every kind, indexed by `Fault as usize`.
    pub fn as_array(&self) -> &[u32; Fault::COUNT] {
        &self.counts
    }

    /// All faults together.
    pub fn total(&self) -> u64 {
        self.counts.iter().map(|&c| c as u64).sum()
    }
}

/// The checks every [`SensorFrame`] passes before its theta is used, the state they keep from
/// frame to frame, and the count of the frames they rejected. In the order of [`Fault`]'s
/// docs: the sequence number (a repeat, then a gap), the schedule (a late frame), the
/// gravity vector ([`head_direction`]: non-finite, zero, axis-aligned), a frozen sensor.
/// [`Controller::tick`](crate::Controller::tick) calls [`check`](Self::check) once per frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameGate {
    /// Identical gravity vectors in a row that make a frozen sensor (0: never).
    frozen_after_ticks: u32,
    /// Sequence number of the last frame that was not a repeat.
    last_seq: Option<u32>,
    /// (seq, time) of the last punctual frame: the schedule frames are judged against.
    anchor: (u32, u64),
    /// (seq, time) of the previous frame if it was off the schedule.
    off_schedule: Option<(u32, u64)>,
    /// Gravity bits of the last valid-looking frame, and how many frames in a row had them.
    last_gravity_bits: [u32; 3],
    unchanged: u32,
    faults: FaultCounters,
}

impl FrameGate {
    /// All bytes 0: the placeholder of a parked controller (`Controller::new_in`), replaced by
    /// [`new`](Self::new) before the first frame.
    pub(crate) const PARKED: Self = Self {
        frozen_after_ticks: 0,
        last_seq: None,
        anchor: (0, 0),
        off_schedule: None,
        last_gravity_bits: [0; 3],
        unchanged: 0,
        faults: FaultCounters::ZERO,
    };

    /// A gate that has seen no frame. A gravity vector bit-for-bit identical for
    /// `frozen_after_ticks` frames in a row is [`Fault::Frozen`]; 0 disables that check (1
    /// would reject every frame: [`ControllerConfig`](crate::ControllerConfig) refuses it).
    pub const fn new(frozen_after_ticks: u32) -> Self {
        Self { frozen_after_ticks, last_gravity_bits: [u32::MAX; 3], ..Self::PARKED }
    }

    /// theta of the frame in radians, [0, 2 pi), or the first [`Fault`] it has (counted in
    /// [`faults`](Self::faults)).
    pub fn check(&mut self, frame: &SensorFrame) -> Result<f32, Fault> {
        let checked = self.sequence(frame);
        if let Err(fault) = checked {
            self.faults.record(fault);
        }
        checked
    }

    /// Rejected frames per kind so far.
    pub fn faults(&self) -> &FaultCounters {
        &self.faults
    }

    /// Sequence check, then the schedule, then the gravity vector. Updates the expected
    /// sequence number.
    fn sequence(&mut self, frame: &SensorFrame) -> Result<f32, Fault> {
        let Some(last_seq) = self.last_seq else {
            self.last_seq = Some(frame.seq);
            self.anchor = (frame.seq, frame.time_us);
            return self.gravity(frame);
        };
        if last_seq == frame.seq {
            return Err(Fault::SequenceRepeat);
        }
        // Any non-repeated frame moves the expectation on: after a gap the gate
        // resynchronises on it, so one incident costs one tick.
        self.last_seq = Some(frame.seq);
        let on_time = self.on_schedule(frame);
        if frame.seq.wrapping_sub(last_seq) != 1 {
            return Err(Fault::SequenceGap);
        }
        if !on_time {
            return Err(Fault::Overrun);
        }
        self.gravity(frame)
    }

    /// Whether the frame is within [`OVERRUN_TOLERANCE_US`] of its slot on the schedule of
    /// the last punctual frame (the anchor). One late frame does not move the schedule, so
    /// the punctual frame after it is accepted; two consecutive frames that agree with each
    /// other but not with the anchor mean the plant's clock moved, and the schedule follows.
    fn on_schedule(&mut self, frame: &SensorFrame) -> bool {
        let (anchor_seq, anchor_time) = self.anchor;
        let steps = frame.seq.wrapping_sub(anchor_seq) as u64;
        let slot = anchor_time.wrapping_add(steps.wrapping_mul(TICK_US));
        let punctual = frame.time_us.abs_diff(slot) <= OVERRUN_TOLERANCE_US;
        let clock_moved = self.off_schedule.is_some_and(|(seq, time)| {
            frame.seq.wrapping_sub(seq) == 1
                && frame.time_us.abs_diff(time.wrapping_add(TICK_US)) <= OVERRUN_TOLERANCE_US
        });
        if punctual || clock_moved {
            self.anchor = (frame.seq, frame.time_us);
            self.off_schedule = None;
            true
        } else {
            self.off_schedule = Some((frame.seq, frame.time_us));
            false
        }
    }

    /// theta of the frame, or why its gravity vector is unusable (including a stuck sensor).
    fn gravity(&mut self, frame: &SensorFrame) -> Result<f32, Fault> {
        let theta = head_direction(frame.gravity_head)?;
        let bits = frame.gravity_head.map(f32::to_bits);
        if bits == self.last_gravity_bits {
            self.unchanged = self.unchanged.saturating_add(1);
        } else {
            self.last_gravity_bits = bits;
            self.unchanged = 1;
        }
        let limit = self.frozen_after_ticks;
        if limit > 0 && self.unchanged >= limit {
            return Err(Fault::Frozen);
        }
        Ok(theta)
    }
}

/// Below this |g_z| (2^-64) [`head_direction`] compares on a scaled copy, so that the
/// axis-aligned test cannot underflow.
const SUBNORMAL_SAFE_AXIAL: f32 = 1.0 / AXIAL_SCALE;
/// 2^64, the exact scale of that copy.
const AXIAL_SCALE: f32 = 18_446_744_073_709_551_616.0;

/// theta, the head direction in radians in [0, 2 pi), from gravity in the head frame.
///
/// Errors: [`Fault::NonFinite`], [`Fault::ZeroGravity`], [`Fault::AxisAligned`]. Works for any
/// finite magnitude (no squares are formed, so nothing overflows).
pub fn head_direction(gravity_head: [f32; 3]) -> Result<f32, Fault> {
    let [gx, gy, gz] = gravity_head;
    if !(gx.is_finite() && gy.is_finite() && gz.is_finite()) {
        return Err(Fault::NonFinite);
    }
    let transverse = libm::fmaxf(libm::fabsf(gx), libm::fabsf(gy));
    let axial = libm::fabsf(gz);
    if transverse == 0.0 && axial == 0.0 {
        return Err(Fault::ZeroGravity);
    }
    // `MIN_TRANSVERSE_RATIO * axial` underflows for a subnormal `axial` (|g_z| <= 1e-35): the
    // product loses its bits or rounds to 0, and a vector along z would pass. Scaling both
    // sides by 2^64 (exact: a power of two) keeps the product a normal number; the scaling
    // only applies where it is needed, so every other frame is compared as before.
    let (transverse, axial) = if axial < SUBNORMAL_SAFE_AXIAL {
        (transverse * AXIAL_SCALE, axial * AXIAL_SCALE)
    } else {
        (transverse, axial)
    };
    if transverse < MIN_TRANSVERSE_RATIO * axial {
        return Err(Fault::AxisAligned);
    }
    let angle = libm::atan2f(gy, gx);
    if (0.0..TAU).contains(&angle) {
        return Ok(angle);
    }
    // `wrap_angle` without its division and floor on atan2f's negative half, [-pi, 0): on
    // [-2 pi, 0) it computes angle - 2 pi floor(angle / 2 pi) = angle + 2 pi (the floor is -1;
    // for |angle| <= 3 x 2^-149 the quotient rounds to -0, and it then adds 2 pi after the
    // floor), then 0 if that rounded up to 2 pi. The same bits (tested on every such f32).
    if (-TAU..0.0).contains(&angle) {
        let a = angle + TAU;
        return Ok(if a < TAU { a } else { 0.0 });
    }
    Ok(wrap_angle(angle))
}

/// Wraps an angle in radians into [0, 2 pi).
///
/// The result is never 2 pi itself, even when adding 2 pi to a tiny negative angle rounds up.
/// A non-finite angle gives 0. (Written with `floorf` rather than `fmodf`: libm's `fmodf`
/// carries panic paths, and the tick must have none.)
pub fn wrap_angle(angle: f32) -> f32 {
    if (0.0..TAU).contains(&angle) {
        return angle;
    }
    let mut a = angle - TAU * libm::floorf(angle / TAU);
    if a < 0.0 {
        a += TAU;
    }
    if (0.0..TAU).contains(&a) { a } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::{FRAC_PI_2, PI};

    const G: f32 = 9.81;

    #[test]
    fn cardinal_postures() {
        // Face down: the face (+x) points at the floor, so gravity is along +x.
        assert_eq!(head_direction([G, 0.0, 0.0]), Ok(0.0));
        assert_eq!(head_direction([0.0, G, 0.0]), Ok(FRAC_PI_2)); // left side down
        assert_eq!(head_direction([-G, 0.0, 0.0]), Ok(PI)); // face up
        let right = head_direction([0.0, -G, 0.0]).unwrap();
        assert!((right - 3.0 * FRAC_PI_2).abs() < 1e-6, "{right}");
        // Magnitude and the axial part do not matter.
        assert_eq!(head_direction([1.0, 0.0, 5.0]), Ok(0.0));
        assert_eq!(head_direction([-1e30, 0.0, -1e30]), Ok(PI));
    }

    /// Issue 16, finding 7: gravity along z with a subnormal magnitude is axis-aligned, not a
    /// made-up theta (0, or pi for g_x = -0), because `1e-3 * |g_z|` no longer underflows.
    #[test]
    fn subnormal_axial_gravity_is_axis_aligned() {
        let tiny = f32::from_bits(1); // 2^-149, the smallest subnormal
        for gz in [9.9e-44, -9.9e-44, tiny, -tiny, 1e-40, 1.0e-38, 1e-36] {
            for (gx, gy) in [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0)] {
                assert_eq!(head_direction([gx, gy, gz]), Err(Fault::AxisAligned), "{gx} {gy} {gz}");
            }
        }
        // The ratio still decides at the subnormal edge: 1/100 of the axial part is enough,
        // 1/2000 is not.
        let axial = f32::from_bits(2000);
        assert_eq!(head_direction([f32::from_bits(20), 0.0, axial]), Ok(0.0));
        assert_eq!(head_direction([-f32::from_bits(20), 0.0, axial]), Ok(PI));
        assert_eq!(head_direction([tiny, 0.0, axial]), Err(Fault::AxisAligned));
        // Huge transverse parts against a subnormal axial one do not overflow into a fault.
        assert_eq!(head_direction([f32::MAX, 0.0, tiny]), Ok(0.0));
        // Where the product is a normal number the decision is the unscaled one.
        for gz in [1.0f32, 9.81, 1e-30, 1e30, 5.0e-20, 6.0e-20] {
            let edge = MIN_TRANSVERSE_RATIO * gz;
            let below = f32::from_bits(edge.to_bits() - 1);
            assert_eq!(head_direction([below, 0.0, gz]), Err(Fault::AxisAligned), "{gz}");
            assert_eq!(head_direction([edge, 0.0, gz]), Ok(0.0), "{gz}");
        }
    }

    #[test]
    fn just_below_zero_wraps_into_range() {
        let t = head_direction([G, -1e-7, 0.0]).unwrap();
        assert!((0.0..TAU).contains(&t), "{t}");
        assert!(t > TAU - 1e-5 || t == 0.0);
        assert_eq!(wrap_angle(-1e-9), 0.0);
        assert_eq!(wrap_angle(TAU), 0.0);
        assert!((wrap_angle(-FRAC_PI_2) - 3.0 * FRAC_PI_2).abs() < 1e-6);
        assert!((wrap_angle(7.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(-7.0 * PI) - PI).abs() < 1e-5);
        assert_eq!(wrap_angle(f32::NAN), 0.0);
        assert_eq!(wrap_angle(f32::INFINITY), 0.0);
        assert_eq!(wrap_angle(1.0), 1.0);
    }

    #[test]
    fn near_the_cranio_caudal_axis() {
        // 0.1 degree off the axis is still defined, and points the right way.
        let off = libm::tanf(0.1f32.to_radians());
        let t = head_direction([0.0, off * G, G]).unwrap();
        assert!((t - FRAC_PI_2).abs() < 1e-5, "{t}");
        let t = head_direction([-off * G, 0.0, -G]).unwrap();
        assert!((t - PI).abs() < 1e-5, "{t}");
        // 0.01 degree off is too close to tell the floor direction.
        let off = libm::tanf(0.01f32.to_radians());
        assert_eq!(head_direction([off * G, 0.0, G]), Err(Fault::AxisAligned));
        assert_eq!(head_direction([0.0, 0.0, -G]), Err(Fault::AxisAligned));
    }

    #[test]
    fn invalid_vectors() {
        assert_eq!(head_direction([f32::NAN, 0.0, 0.0]), Err(Fault::NonFinite));
        assert_eq!(head_direction([0.0, f32::INFINITY, 0.0]), Err(Fault::NonFinite));
        assert_eq!(head_direction([1.0, 0.0, f32::NEG_INFINITY]), Err(Fault::NonFinite));
        assert_eq!(head_direction([0.0, 0.0, 0.0]), Err(Fault::ZeroGravity));
        assert_eq!(head_direction([-0.0, 0.0, -0.0]), Err(Fault::ZeroGravity));
        // Subnormal but non-zero is a direction like any other.
        assert_eq!(head_direction([1e-40, 0.0, 0.0]), Ok(0.0));
    }

    /// `head_direction`'s short cut for a negative atan2f is `wrap_angle`, bit for bit: on
    /// every f32 in [-2 pi, 0) at a stride (an exhaustive run over all 1.09e9 of them was
    /// done once), on the edges, and through whole vectors in every quadrant.
    #[test]
    fn negative_angles_wrap_like_wrap_angle() {
        let short = |angle: f32| {
            let a = angle + TAU;
            if a < TAU { a } else { 0.0 }
        };
        let (lo, hi) = ((-TAU).to_bits(), (-f32::from_bits(1)).to_bits());
        let edges = [lo, lo - 1, hi, hi + 1, hi + 2, hi + 3, (-PI).to_bits(), (-1e-8f32).to_bits()];
        for bits in (hi..=lo).step_by(997).chain(edges) {
            let angle = f32::from_bits(bits);
            assert!((-TAU..0.0).contains(&angle), "{angle:e}");
            assert_eq!(short(angle).to_bits(), wrap_angle(angle).to_bits(), "{angle:e}");
        }
        let mut a = 0.0f32;
        for i in 0..200_000 {
            a += 3.1e-5 * (1 + i % 7) as f32;
            let g = [libm::cosf(a) * G, libm::sinf(a) * G, (i % 5) as f32];
            let want = wrap_angle(libm::atan2f(g[1], g[0]));
            assert_eq!(head_direction(g).map(f32::to_bits), Ok(want.to_bits()), "{g:?}");
        }
        for g in [[G, -0.0, 0.0], [-G, -0.0, 0.0], [G, -1e-45, 0.0], [1e-40, -1e-45, 0.0]] {
            let want = wrap_angle(libm::atan2f(g[1], g[0]));
            assert_eq!(head_direction(g).map(f32::to_bits), Ok(want.to_bits()), "{g:?}");
        }
    }

    proptest::proptest! {
        /// Any finite, non-degenerate vector gives a theta in [0, 2 pi) that points back along
        /// the transverse part of the vector.
        #[test]
        fn theta_in_range_and_consistent(x in -1e6f32..1e6, y in -1e6f32..1e6, z in -1e6f32..1e6) {
            if let Ok(t) = head_direction([x, y, z]) {
                proptest::prop_assert!((0.0..TAU).contains(&t));
                let (s, c) = (libm::sinf(t), libm::cosf(t));
                let n = libm::hypotf(x, y);
                proptest::prop_assert!((c * n - x).abs() <= 1e-3 * n + 1e-6);
                proptest::prop_assert!((s * n - y).abs() <= 1e-3 * n + 1e-6);
            }
        }
    }
}
