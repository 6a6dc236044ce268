//! Arbitrary sensor frames (16 bytes each: seq, then gravity x, y, z as raw bits; the frame
//! time is the seq on its 20 ms slot, or 9 ms late when the seq is odd and its top bit set) through the
//! controller: no panic; every output is either a valid exploration command (all in [0, 1])
//! or the safe command (all 0) with a fault; the fault counters add up to the fault outputs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rollover_core::{Controller, ControllerConfig, MUSCLES, SensorFrame};
use std::sync::Mutex;

// One controller reused across inputs would carry state between runs; a fresh one per input
// costs 150 KB of memset, which is fine for the fuzzer.
static GUARD: Mutex<()> = Mutex::new(());

fuzz_target!(|data: &[u8]| {
    let _g = GUARD.lock();
    let mut c = Box::new(Controller::<MUSCLES>::new(ControllerConfig::default()).unwrap());
    let mut faults = 0u64;
    for chunk in data.chunks_exact(16) {
        let word = |i: usize| u32::from_le_bytes(chunk[i..i + 4].try_into().unwrap());
        let seq = word(0);
        let late = if seq & 0x8000_0001 == 0x8000_0001 { 9_000 } else { 0 };
        let frame = SensorFrame {
            seq,
            time_us: seq as u64 * 20_000 + late,
            gravity_head: [f32::from_bits(word(4)), f32::from_bits(word(8)), f32::from_bits(word(12))],
        };
        let out = *c.tick(&frame);
        assert_eq!(out.seq, frame.seq);
        match out.fault {
            Some(_) => {
                faults += 1;
                assert!(out.activation.iter().all(|&a| a == 0.0));
                assert!(c.theta().is_none());
            }
            None => {
                assert!(out.activation.iter().all(|&a| (0.0..=1.0).contains(&a)));
                let t = c.theta().unwrap();
                assert!((0.0..core::f32::consts::TAU).contains(&t));
            }
        }
    }
    assert_eq!(c.faults().total(), faults);
});
