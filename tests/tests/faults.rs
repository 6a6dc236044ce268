//! The faults a controller must survive, as properties over arbitrary frame streams.
//!
//! - Arbitrary frames (any bits, any sequence numbers): no panic; every output is a valid
//!   exploration command or the safe command with its fault; the counters add up.
//! - Bad frames change no learning state: a run with faulty frames inserted equals the clean
//!   run, tick for tick, once the faulty ticks are removed (the generator pauses on a fault,
//!   the density and the states only see valid theta).

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use rollover_core::config::TICK_US;
use rollover_core::{Controller, ControllerConfig, Fault, SensorFrame};

const M: usize = 16;

fn controller() -> Box<Controller<M>> {
    Box::new(Controller::<M>::new(ControllerConfig::default()).unwrap())
}

fn any_frame() -> impl Strategy<Value = SensorFrame> {
    (any::<u32>(), any::<u64>(), any::<u32>(), any::<u32>(), any::<u32>()).prop_map(
        |(seq, time_us, x, y, z)| SensorFrame {
            seq,
            time_us,
            gravity_head: [f32::from_bits(x), f32::from_bits(y), f32::from_bits(z)],
        },
    )
}

/// A bad frame replacing nothing: it is inserted between two good ones.
#[derive(Clone, Copy, Debug)]
enum Bad {
    NaN,
    Infinite,
    Zero,
    AxisAligned,
    Repeat,
}

fn any_bad() -> impl Strategy<Value = Bad> {
    prop_oneof![
        Just(Bad::NaN),
        Just(Bad::Infinite),
        Just(Bad::Zero),
        Just(Bad::AxisAligned),
        Just(Bad::Repeat)
    ]
}

fn good_frame(seq: u32) -> SensorFrame {
    let a = seq as f32 * 0.013;
    SensorFrame {
        seq,
        time_us: seq as u64 * TICK_US,
        gravity_head: [libm::cosf(a) * 9.81, libm::sinf(a) * 9.81, 0.4],
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_frames_never_break_the_controller(frames in proptest::collection::vec(any_frame(), 1..400)) {
        let mut c = controller();
        let mut faults = 0u64;
        for f in &frames {
            let out = *c.tick(f);
            prop_assert_eq!(out.seq, f.seq);
            match out.fault {
                Some(_) => {
                    faults += 1;
                    prop_assert!(out.activation.iter().all(|&a| a == 0.0));
                    prop_assert!(c.theta().is_none());
                }
                None => {
                    prop_assert!(out.activation.iter().all(|&a| (0.0..=1.0).contains(&a)));
                    prop_assert!(c.theta().is_some());
                }
            }
        }
        prop_assert_eq!(c.faults().total(), faults);
    }

    /// Bad frames inserted into a clean stream (the sequence number of an inserted frame is
    /// the one the next good frame would have; the good frames after it are renumbered by one
    /// only for repeats, which reuse the previous number).
    #[test]
    fn inserted_bad_frames_change_nothing_else(
        inserts in proptest::collection::vec((1u32..1500, any_bad()), 0..12)
    ) {
        let ticks = 1500u32;
        let mut clean = controller();
        let mut faulty = controller();
        let mut seq = 0u32;
        let mut expected = [0u32; Fault::COUNT];
        for t in 0..ticks {
            for (_, bad) in inserts.iter().filter(|(at, _)| *at == t) {
                let (frame, fault) = match bad {
                    Bad::NaN => (SensorFrame { seq, time_us: seq as u64 * TICK_US, gravity_head: [f32::NAN, 0.0, 0.0] }, Fault::NonFinite),
                    Bad::Infinite => (SensorFrame { seq, time_us: seq as u64 * TICK_US, gravity_head: [0.0, f32::INFINITY, 0.0] }, Fault::NonFinite),
                    Bad::Zero => (SensorFrame { seq, time_us: seq as u64 * TICK_US, gravity_head: [0.0; 3] }, Fault::ZeroGravity),
                    Bad::AxisAligned => (SensorFrame { seq, time_us: seq as u64 * TICK_US, gravity_head: [0.0, 0.0, 9.81] }, Fault::AxisAligned),
                    Bad::Repeat => (good_frame(seq.wrapping_sub(1)), Fault::SequenceRepeat),
                };
                // A first frame cannot be a repeat of anything.
                if matches!(bad, Bad::Repeat) && t == 0 {
                    continue;
                }
                let out = faulty.tick(&frame);
                prop_assert_eq!(out.fault, Some(fault));
                expected[fault as usize] += 1;
                if !matches!(bad, Bad::Repeat) {
                    seq += 1; // the bad frame used up its sequence number
                }
            }
            let a = *clean.tick(&good_frame(t));
            let mut g = good_frame(t);
            g.seq = seq;
            g.time_us = seq as u64 * TICK_US;
            let b = *faulty.tick(&g);
            seq += 1;
            prop_assert_eq!(b.fault, None, "tick {}", t);
            prop_assert_eq!(a.activation, b.activation, "tick {}", t);
        }
        prop_assert_eq!(faulty.faults().as_array(), &expected);
        prop_assert_eq!(clean.generator_snapshot(), faulty.generator_snapshot());
        prop_assert_eq!(clean.density().histogram(), faulty.density().histogram());
        prop_assert_eq!(format!("{:?}", clean.density().mixture()), format!("{:?}", faulty.density().mixture()));
        prop_assert_eq!(format!("{:?}", clean.states().states()), format!("{:?}", faulty.states().states()));
    }
}
