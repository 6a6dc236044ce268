//! A digest of what a controller has learned, for bit-exact comparisons across targets.
//!
//! [`learning_digest`] reads a [`Controller`] through its public accessors and hashes, as
//! little-endian bytes with CRC-64/XZ (the same CRC as [`crate::trace::FrameDigest`]):
//! - the stable states: count, generation, epoch, and each state's label, peak, region
//!   bounds and weight (f32 bits);
//! - the transition memory: steps observed, the drop and overwrite counters, and for every
//!   transition slot (state label x direction) its lifetime success and failure counts and
//!   every stored trial: its generator snapshot (RNG state, the M command bits, phase),
//!   replay offset, window start, departure and outcome;
//! - the primitive library: each primitive's fields in the order of the flash format
//!   ([`crate::primitive`]): labels, direction, length, contribution, rest command, the
//!   random-walk parameters, the snapshot and the muscle mask.
//!
//! The Cortex-M4F image and the host call the same function on the same input, so equal
//! digests mean equal learned state, bit for bit.

use crate::config::MAX_STATES;
use crate::controller::Controller;
use crate::memory::{Direction, Outcome, Trial};
use crc::{CRC_64_XZ, Crc, Digest};

static CRC64: Crc<u64> = Crc::<u64>::new(&CRC_64_XZ);

/// What a controller has learned, in counts and digests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LearningDigest {
    /// Stable states known.
    pub states: u32,
    /// Trials stored in the transition memory (successes and failures, every slot).
    pub trials: u32,
    /// Primitives in the library of the last consolidation.
    pub primitives: u32,
    /// CRC-64 of the stable states.
    pub states_digest: u64,
    /// CRC-64 of the transition memory.
    pub memory_digest: u64,
    /// CRC-64 of the primitive library.
    pub library_digest: u64,
}

impl LearningDigest {
    /// One value for all three digests (CRC-64 of the counts and digests).
    pub fn value(&self) -> u64 {
        let mut d = CRC64.digest();
        for n in [self.states, self.trials, self.primitives] {
            d.update(&n.to_le_bytes());
        }
        for v in [self.states_digest, self.memory_digest, self.library_digest] {
            d.update(&v.to_le_bytes());
        }
        d.finalize()
    }
}

impl core::fmt::Display for LearningDigest {
    /// One line: `learned states N {digest} trials N {digest} primitives N {digest} all {value}`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "learned states {} {:016x} trials {} {:016x} primitives {} {:016x} all {:016x}",
            self.states,
            self.states_digest,
            self.trials,
            self.memory_digest,
            self.primitives,
            self.library_digest,
            self.value()
        )
    }
}

fn f32s(d: &mut Digest<'_, u64>, values: &[f32]) {
    for v in values {
        d.update(&v.to_bits().to_le_bytes());
    }
}

fn trial<const M: usize>(d: &mut Digest<'_, u64>, t: &Trial<M>) {
    d.update(&t.snapshot.rng_state);
    d.update(&t.snapshot.levels);
    d.update(&t.snapshot.phase.to_le_bytes());
    d.update(&[t.replay_offset]);
    d.update(&t.window_start_step.to_le_bytes());
    d.update(&t.departure.tick.to_le_bytes());
    d.update(&[t.departure.from, t.departure.to, t.departure.direction as u8, t.outcome as u8]);
    d.update(&t.resolved_after_ticks.to_le_bytes());
}

/// The digest of what `controller` has learned (module docs for what is hashed).
pub fn learning_digest<const M: usize>(controller: &Controller<M>) -> LearningDigest {
    let states = controller.states();
    let mut d = CRC64.digest();
    d.update(&(states.len() as u32).to_le_bytes());
    d.update(&states.generation().to_le_bytes());
    d.update(&states.epoch().to_le_bytes());
    for s in states.states() {
        d.update(&[s.label]);
        f32s(&mut d, &[s.peak_rad, s.lower_rad, s.upper_rad, s.weight]);
    }
    let states_digest = d.finalize();

    let memory = controller.memory();
    let mut d = CRC64.digest();
    d.update(&memory.steps().to_le_bytes());
    let c = memory.counters();
    for n in [
        c.dropped_fault,
        c.dropped_region_moved,
        c.dropped_relabel,
        c.dropped_skipped,
        c.dropped_too_early,
        c.dropped_in_flight_full,
        c.overwritten,
        c.kept_on_relabel,
        c.lost_on_relabel,
        c.evicted,
    ] {
        d.update(&n.to_le_bytes());
    }
    let mut trials = 0u32;
    for from in 0..MAX_STATES as u8 {
        for direction in [Direction::Next, Direction::Prev] {
            let (successes, failures) = memory.counts(from, direction);
            d.update(&successes.to_le_bytes());
            d.update(&failures.to_le_bytes());
            for outcome in [Outcome::Success, Outcome::Failure] {
                let stored = memory.trials(from, direction, outcome);
                d.update(&(stored.len() as u32).to_le_bytes());
                for t in stored {
                    trial(&mut d, t);
                }
                trials += stored.len() as u32;
            }
        }
    }
    let memory_digest = d.finalize();

    let library = controller.consolidation().library();
    let mut d = CRC64.digest();
    d.update(&(library.len() as u32).to_le_bytes());
    for p in library.as_slice() {
        d.update(&[p.from, p.to, p.direction as u8]);
        d.update(&p.length.to_le_bytes());
        f32s(
            &mut d,
            &[p.contribution, p.rest_command, p.params.interval_s, p.params.drift, p.params.sigma],
        );
        d.update(&p.snapshot.phase.to_le_bytes());
        d.update(&p.snapshot.rng_state);
        d.update(&p.snapshot.levels);
        for w in p.mask.words() {
            d.update(&w.to_le_bytes());
        }
    }
    LearningDigest {
        states: states.len() as u32,
        trials,
        primitives: library.len() as u32,
        states_digest,
        memory_digest,
        library_digest: d.finalize(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::ControllerConfig;
    use crate::sense::SensorFrame;

    /// A fresh controller has learned nothing; ticks change the memory's digest (its steps),
    /// and the same frames give the same digest.
    #[test]
    fn the_digest_follows_the_learning() {
        let config = ControllerConfig { frozen_after_ticks: 0, ..ControllerConfig::default() };
        let mut a = Controller::<8>::new(config).unwrap();
        let mut b = Controller::<8>::new(config).unwrap();
        let fresh = learning_digest(&a);
        assert_eq!((fresh.states, fresh.trials, fresh.primitives), (0, 0, 0));
        for i in 0..500u32 {
            let x = i as f32 * 0.02;
            let frame = SensorFrame {
                seq: i,
                time_us: i as u64 * 20_000,
                gravity_head: [libm::cosf(x), libm::sinf(x), 0.1],
            };
            a.tick(&frame);
            b.tick(&frame);
        }
        assert_eq!(learning_digest(&a), learning_digest(&b));
        assert_ne!(learning_digest(&a).memory_digest, fresh.memory_digest);
        assert_eq!(learning_digest(&a).library_digest, fresh.library_digest);
        let line = std::format!("{}", learning_digest(&a));
        assert!(line.starts_with("learned states "), "{line}");
    }
}
