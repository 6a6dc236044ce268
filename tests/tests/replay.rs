//! Deterministic replay of a recorded 60 s host-sim run (the rapier infant in the loop):
//! a fresh controller fed the recorded frames sends the recorded outputs bit for bit, and
//! damage to the file or a different configuration is reported, never silently accepted.
//! (The Cortex-M4F recording is replayed in `on_target.rs`.)

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_core::memory::{Direction, Outcome};
use rollover_core::replay::{Field, ReplayError, replay};
use rollover_core::trace::{Record, commands_digest};
use rollover_core::trace::{Source, TraceError, TraceReader};
use rollover_core::{Controller, MUSCLES};
use rollover_host_sim::experiments::explore;
use rollover_host_sim::experiments::realize;
use rollover_host_sim::run_memory::{self, MemorySource};

/// The commands digest of every tick record, in order.
fn tick_digests(bytes: &[u8]) -> Vec<u64> {
    let (_, reader) = TraceReader::new(bytes).unwrap();
    reader
        .filter_map(|r| match r {
            Ok(Record::Tick(t)) => Some(t.commands_digest),
            _ => None,
        })
        .collect()
}

fn replay_bytes(bytes: &[u8]) -> Result<rollover_core::replay::ReplayReport, ReplayError> {
    let (header, reader) = TraceReader::new(bytes).map_err(ReplayError::Trace)?;
    let mut c = Box::new(Controller::<MUSCLES>::new(header.config).unwrap());
    replay(&header, &mut c, reader)
}

#[test]
fn a_recorded_host_sim_run_replays_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("rollover-replay-{}", std::process::id()));
    // Seed 3's first 60 s store trials (and have two states, so no chain C,B,C).
    let args = explore::Args {
        seconds: 60.0,
        seed: 3,
        quiet: true,
        ..explore::Args::defaults(&dir).unwrap()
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
    // A record cut in half is damage (the writer only writes whole records).
    match replay_bytes(&bytes[..bytes.len() * 3 / 4]) {
        Err(ReplayError::Trace(TraceError::CutShort { offset })) => {
            assert!(offset < bytes.len() * 3 / 4, "{offset}")
        }
        other => panic!("expected a cut-short record, got {other:?}"),
    }
    // A killed run (its trace ends after a whole record) replays up to that record.
    let (_, mut reader) = TraceReader::new(&bytes).unwrap();
    while reader.offset() < bytes.len() * 3 / 4 {
        reader.next().unwrap().unwrap();
    }
    let cut = replay_bytes(&bytes[..reader.offset()]).unwrap();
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
    // the core's decoder reads back.
    let args = rollover_host_sim::experiments::primitives::Args {
        dir: dir.clone(),
        contribution: 0.9,
        memory: MemorySource::BatchStates,
        choice: Default::default(),
    };
    rollover_host_sim::experiments::primitives::run(&args).unwrap();
    let json: serde_json::Value =
        rollover_host_sim::output::read_json(&dir.join("primitives.json")).unwrap();
    let library_bytes = std::fs::read(dir.join("primitives.bin")).unwrap();
    let mut library = Box::new(rollover_core::primitive::PrimitiveLibrary::<MUSCLES>::new());
    assert_eq!(library.decode(&library_bytes).unwrap(), library_bytes.len());
    assert_eq!(json["primitives"].as_u64().unwrap() as usize, library.len());
    assert_eq!(json["library_bytes"].as_u64().unwrap() as usize, library_bytes.len());

    // The online memory is the replayed controller's; the re-segmented ones hold trials whose
    // regenerated windows are, column by column, the commands the run sent (tick digests).
    let digests = tick_digests(&bytes);
    let online = run_memory::load(&dir, MemorySource::Online).unwrap();
    assert_eq!(online.ticks, 3000);
    let mut stored = 0;
    for source in [MemorySource::FinalStates, MemorySource::BatchStates] {
        let run = run_memory::load(&dir, source).unwrap();
        assert_eq!(run.thetas.len(), 3000);
        for from in 0..run.states().len() as u8 {
            for d in [Direction::Next, Direction::Prev] {
                let (s, f) = run.memory.counts(from, d);
                if source == MemorySource::FinalStates {
                    // Segmenting the whole run with the final states sees what the online
                    // memory saw since its last relabelling (up to the trial that straddled
                    // the relabelling, which the online memory dropped or split).
                    let (os, of) = online.memory.counts(from, d);
                    assert!(s + f + 1 >= os + of, "{from} {d:?}: {s}+{f} < {os}+{of}");
                }
                for outcome in [Outcome::Success, Outcome::Failure] {
                    for trial in run.memory.trials(from, d, outcome) {
                        let mut r = trial.replay(run.header.config.drift).unwrap();
                        let mut tick = trial.window_start_step as usize; // no faults: step = tick - 1
                        while let Some(column) = r.next_column() {
                            assert_eq!(
                                commands_digest(&column),
                                digests[tick],
                                "tick {}",
                                tick + 1
                            );
                            tick += 1;
                        }
                        stored += 1;
                    }
                }
            }
        }
    }
    assert!(stored > 0, "the 60 s run stored no trial to check");
    // realize needs a primitive and the chain's states (this 60 s run has two states): a clear
    // one-line error, not a panic.
    let err = realize::run(&realize::Args {
        dir: dir.clone(),
        contribution: vec![0.9],
        sequence: vec!["C,B,C".into()],
        starts: 2,
        chain_contribution: 0.9,
        memory: MemorySource::BatchStates,
        jobs: Some(1),
        random_masks: 1,
        after_window: None,
        choice: Default::default(),
        step_timeout_ticks: None,
    })
    .unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("no primitive") || msg.contains("has no state C"), "{msg}");
    assert!(!msg.contains('\n'), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}
