//! Deterministic replay of a recorded 60 s host-sim run (the rapier infant in the loop):
//! a fresh controller fed the recorded frames sends the recorded outputs bit for bit, and
//! damage to the file or a different configuration is reported, never silently accepted.
//! (The Cortex-M4F recording is replayed in `on_target.rs`.)

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_core::replay::{Field, ReplayError, replay};
use rollover_core::trace::{Source, TraceError, TraceReader};
use rollover_core::{Controller, MUSCLES};
use rollover_host_sim::experiments::explore::{self, CommandKind};

fn replay_bytes(bytes: &[u8]) -> Result<rollover_core::replay::ReplayReport, ReplayError> {
    let (header, reader) = TraceReader::new(bytes).map_err(ReplayError::Trace)?;
    let mut c = Box::new(Controller::<MUSCLES>::new(header.config).unwrap());
    replay(&header, &mut c, reader)
}

#[test]
fn a_recorded_host_sim_run_replays_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("rollover-replay-{}", std::process::id()));
    let args = explore::Args {
        age_months: 5.0,
        seconds: 60.0,
        seed: 3,
        commands: CommandKind::RandomWalk,
        out: dir.clone(),
        strength: 1.0,
        quiet: true,
    };
    explore::run(&args).unwrap();
    let bytes = std::fs::read(dir.join("run.trace")).unwrap();
    let (header, _) = TraceReader::new(&bytes).unwrap();
    assert_eq!(header.source, Source::HostSim);
    assert_eq!(header.config.seed, 3);

    let report = replay_bytes(&bytes).unwrap();
    assert_eq!(report.ticks, 3000);
    assert!(report.complete);

    // A flipped byte in a tick record: located by its offset, the replay refuses.
    let mut damaged = bytes.clone();
    let at = bytes.len() / 2;
    damaged[at] ^= 0x10;
    match replay_bytes(&damaged) {
        Err(ReplayError::Trace(TraceError::Corrupt { offset })) => {
            assert!(offset <= at && at < offset + 64, "offset {offset} for byte {at}")
        }
        other => panic!("expected corruption, got {other:?}"),
    }
    // A killed run (cut mid-file) replays up to its last complete record.
    let cut = replay_bytes(&bytes[..bytes.len() * 3 / 4]).unwrap();
    assert!(!cut.complete && cut.ticks > 2000 && cut.ticks < 2300, "{cut:?}");
    // Another seed is another run: the first tick differs in its commands.
    let (mut header, reader) = TraceReader::new(&bytes).unwrap();
    header.config.seed = 4;
    let mut c = Box::new(Controller::<MUSCLES>::new(header.config).unwrap());
    match replay(&header, &mut c, reader) {
        Err(ReplayError::Diverged(d)) => assert_eq!((d.tick, d.field), (1, Field::Commands)),
        other => panic!("expected a divergence, got {other:?}"),
    }

    // The primitives command rebuilds the memory from the trace and writes a library that
    // the core's decoder reads back (this short run has too few trials for a primitive).
    let args =
        rollover_host_sim::experiments::primitives::Args { dir: dir.clone(), contribution: 0.9 };
    rollover_host_sim::experiments::primitives::run(&args).unwrap();
    let json: serde_json::Value =
        rollover_host_sim::output::read_json(&dir.join("primitives.json")).unwrap();
    let library_bytes = std::fs::read(dir.join("primitives.bin")).unwrap();
    let mut library = Box::new(rollover_core::primitive::PrimitiveLibrary::<MUSCLES>::new());
    assert_eq!(library.decode(&library_bytes).unwrap(), library_bytes.len());
    assert_eq!(json["primitives"].as_u64().unwrap() as usize, library.len());
    assert_eq!(json["library_bytes"].as_u64().unwrap() as usize, library_bytes.len());
    let _ = std::fs::remove_dir_all(&dir);
}
