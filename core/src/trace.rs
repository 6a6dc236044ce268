//! Digests of the controller's outputs, for bit-exact comparison across runs and targets.
//!
//! A [`FrameDigest`] absorbs every output bit of every tick (sequence number, each muscle's
//! command as raw f32 bits, the fault code, theta's bits) into a CRC-64/XZ. Two runs that
//! agree on the digest agree on every output bit with overwhelming probability.

use crate::controller::CommandFrame;
use crc::{CRC_64_XZ, Crc, Digest};

static CRC64: Crc<u64> = Crc::<u64>::new(&CRC_64_XZ);

/// Running CRC-64/XZ over the outputs of a sequence of ticks.
#[derive(Clone)]
pub struct FrameDigest {
    digest: Digest<'static, u64>,
    frames: u64,
}

impl core::fmt::Debug for FrameDigest {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FrameDigest").field("frames", &self.frames).finish_non_exhaustive()
    }
}

impl Default for FrameDigest {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDigest {
    /// An empty digest.
    pub fn new() -> Self {
        Self { digest: CRC64.digest(), frames: 0 }
    }

    /// Absorbs one tick: the command frame and the theta the controller computed (`None` when
    /// the frame was rejected), all as little-endian bytes.
    pub fn absorb<const M: usize>(&mut self, frame: &CommandFrame<M>, theta: Option<f32>) {
        self.digest.update(&frame.seq.to_le_bytes());
        for a in &frame.activation {
            self.digest.update(&a.to_bits().to_le_bytes());
        }
        let fault = frame.fault.map_or(0xff, |f| f as u8);
        self.digest.update(&[fault]);
        self.digest.update(&theta.map_or(u32::MAX, f32::to_bits).to_le_bytes());
        self.frames += 1;
    }

    /// Absorbs raw bytes (for state that is not part of a command frame).
    pub fn absorb_bytes(&mut self, bytes: &[u8]) {
        self.digest.update(bytes);
    }

    /// Ticks absorbed so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The CRC-64/XZ of everything absorbed so far (the digest can keep absorbing).
    pub fn value(&self) -> u64 {
        self.digest.clone().finalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digest_sees_every_bit() {
        let mut a = FrameDigest::new();
        let mut b = FrameDigest::new();
        let f = CommandFrame::<3> { seq: 1, activation: [0.5, 0.25, 0.0], fault: None };
        a.absorb(&f, Some(1.0));
        b.absorb(&f, Some(1.0));
        assert_eq!(a.value(), b.value());
        let mut g = f;
        g.activation[2] = -0.0; // a sign bit only
        let mut c = FrameDigest::new();
        c.absorb(&g, Some(1.0));
        assert_ne!(a.value(), c.value());
        assert_eq!(a.frames(), 1);
    }
}
