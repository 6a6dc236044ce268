//! Deterministic replay: a fresh controller fed a trace's recorded sensor frames must send
//! the recorded outputs, bit for bit.
//!
//! [`replay`] drives a caller-provided [`Controller`] (built from the trace header's
//! configuration, so a firmware can replay too without a second 150 KB controller on its
//! stack) through every tick record and compares status, mode, theta bits and the commands'
//! digest. The first difference stops the replay with a [`Divergence`] naming the tick and
//! the field.

use crate::controller::Controller;
use crate::trace::{FrameDigest, Record, TickRecord, TraceError, TraceHeader};

/// Which output of a tick differed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// The sequence number echoed in the command frame.
    Seq,
    /// The fault status (a frame accepted by one, rejected by the other, or another kind).
    Status,
    /// The controller's mode after the tick.
    Mode,
    /// theta's bits.
    Theta,
    /// The digest of the 146 commands.
    Commands,
    /// A recorded request that the fresh controller refused (recorded 0, replayed 1).
    Request,
    /// The end marker's output digest or tick count.
    EndMarker,
}

impl Field {
    /// A stable lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Field::Seq => "seq",
            Field::Status => "status",
            Field::Mode => "mode",
            Field::Theta => "theta",
            Field::Commands => "commands",
            Field::Request => "request",
            Field::EndMarker => "end marker",
        }
    }
}

/// The first tick at which the replay differs from the recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Divergence {
    /// Tick index in the trace (1 = first tick).
    pub tick: u64,
    /// Sequence number of that tick's sensor frame.
    pub seq: u32,
    /// What differed.
    pub field: Field,
    /// The recorded value: seq, status (0 or 1 + fault code), mode code, theta bits
    /// (`u32::MAX` for none), commands digest, or the end marker's output digest.
    pub recorded: u64,
    /// The replayed value, in the same encoding.
    pub replayed: u64,
}

/// Why a replay stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReplayError {
    /// The trace is for another number of muscles.
    MuscleCount {
        /// Muscles in the trace header.
        trace: u16,
        /// Muscles of the controller.
        controller: usize,
    },
    /// The trace is damaged (frames are missing, so the replay cannot go on).
    Trace(TraceError),
    /// An output differed.
    Diverged(Divergence),
}

impl core::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::MuscleCount { trace, controller } => {
                write!(f, "trace is for {trace} muscles, the controller has {controller}")
            }
            Self::Trace(e) => write!(f, "{e}"),
            Self::Diverged(d) => write!(
                f,
                "diverged at tick {} (frame seq {}): {} differs (recorded {:#x}, replayed {:#x})",
                d.tick,
                d.seq,
                d.field.name(),
                d.recorded,
                d.replayed
            ),
        }
    }
}

impl core::error::Error for ReplayError {}

/// What an identical replay covered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReplayReport {
    /// Ticks replayed.
    pub ticks: u64,
    /// Ticks whose frame was rejected (faults), in the recording and the replay alike.
    pub fault_ticks: u64,
    /// Whether the trace ended with its end marker (a clean end) and its digest matched.
    pub complete: bool,
    /// The replay's [`FrameDigest`] over every tick's outputs.
    pub output_digest: u64,
}

/// Replays `records` (the rest of a [`crate::trace::TraceReader`]) through `controller`,
/// which must be fresh and built from `header.config`.
///
/// A trace that stops early after a complete record (killed run) replays up to that record
/// and reports `complete: false`; a corrupt, inconsistent or cut-short record, or bytes after
/// the end marker, are an error, because the file is damaged.
pub fn replay<const M: usize>(
    header: &TraceHeader,
    controller: &mut Controller<M>,
    records: impl Iterator<Item = Result<Record, TraceError>>,
) -> Result<ReplayReport, ReplayError> {
    if header.muscles as usize != M {
        return Err(ReplayError::MuscleCount { trace: header.muscles, controller: M });
    }
    let mut report = ReplayReport { ticks: 0, fault_ticks: 0, complete: false, output_digest: 0 };
    let mut digest = FrameDigest::new();
    for record in records {
        match record {
            Ok(Record::Tick(recorded)) => {
                report.ticks += 1;
                controller.tick(&recorded.frame);
                let out = controller.output();
                digest.absorb(out, controller.theta());
                let replayed =
                    TickRecord::new(&recorded.frame, out, controller.theta(), controller.mode());
                if replayed.fault.is_some() {
                    report.fault_ticks += 1;
                }
                let status = |t: &TickRecord| t.fault.map_or(0, |f| f as u64 + 1);
                let theta = |t: &TickRecord| t.theta.map_or(u32::MAX, f32::to_bits) as u64;
                let checks = [
                    (Field::Seq, recorded.frame.seq as u64, out.seq as u64),
                    (Field::Status, status(&recorded), status(&replayed)),
                    (Field::Mode, recorded.mode as u64, replayed.mode as u64),
                    (Field::Theta, theta(&recorded), theta(&replayed)),
                    (Field::Commands, recorded.commands_digest, replayed.commands_digest),
                ];
                if let Some(&(field, want, got)) = checks.iter().find(|(_, a, b)| a != b) {
                    return Err(ReplayError::Diverged(Divergence {
                        tick: report.ticks,
                        seq: recorded.frame.seq,
                        field,
                        recorded: want,
                        replayed: got,
                    }));
                }
            }
            Ok(Record::Mode { .. }) => {}
            Ok(Record::Request { request, .. }) => {
                if controller.request(request).is_err() {
                    return Err(ReplayError::Diverged(Divergence {
                        tick: report.ticks,
                        seq: controller.output().seq,
                        field: Field::Request,
                        recorded: 0,
                        replayed: 1,
                    }));
                }
            }
            Ok(Record::End { ticks, output_digest, .. }) => {
                report.output_digest = digest.value();
                let end = [(ticks, report.ticks), (output_digest, report.output_digest)];
                if let Some(&(want, got)) = end.iter().find(|(a, b)| a != b) {
                    return Err(ReplayError::Diverged(Divergence {
                        tick: report.ticks,
                        seq: controller.output().seq,
                        field: Field::EndMarker,
                        recorded: want,
                        replayed: got,
                    }));
                }
                report.complete = true;
                return Ok(report);
            }
            Err(TraceError::Incomplete { .. }) => break,
            Err(e) => return Err(ReplayError::Trace(e)),
        }
    }
    report.output_digest = digest.value();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::ControllerConfig;
    use crate::sense::SensorFrame;
    use crate::trace::{HEADER_BYTES, MAX_WRITE_BYTES, Source, TraceEncoder, TraceReader};
    use std::vec::Vec;

    const M: usize = 8;

    /// Records `n` ticks of a controller on a turning head, with a NaN and a gap.
    fn record(n: u32, end: bool) -> Vec<u8> {
        let config = ControllerConfig { seed: 5, ..ControllerConfig::default() };
        let header = TraceHeader { muscles: M as u16, source: Source::Other, config };
        let mut c = Controller::<M>::new(config).unwrap();
        let mut enc = TraceEncoder::new();
        let mut bytes = std::vec![0u8; HEADER_BYTES];
        enc.header(&header, &mut bytes).unwrap();
        let mut buf = [0u8; MAX_WRITE_BYTES];
        let mut digest = FrameDigest::new();
        for i in 0..n {
            let a = i as f32 * 0.01;
            let seq = i + (i > 300) as u32;
            let mut frame = SensorFrame {
                seq,
                time_us: seq as u64 * 20_000,
                gravity_head: [libm::cosf(a), libm::sinf(a), 0.1],
            };
            if i == 200 {
                frame.gravity_head[2] = f32::NAN;
            }
            c.tick(&frame);
            let out = c.output();
            digest.absorb(out, c.theta());
            let rec = Record::Tick(TickRecord::new(&frame, out, c.theta(), c.mode()));
            let k = enc.record(&rec, &mut buf).unwrap();
            bytes.extend_from_slice(&buf[..k]);
        }
        if end {
            let rec = Record::End {
                ticks: n as u64,
                records: enc.records(),
                output_digest: digest.value(),
            };
            let k = enc.record(&rec, &mut buf).unwrap();
            bytes.extend_from_slice(&buf[..k]);
        }
        bytes
    }

    fn run(bytes: &[u8]) -> Result<ReplayReport, ReplayError> {
        let (header, reader) = TraceReader::new(bytes).unwrap();
        let mut c = Controller::<M>::new(header.config).unwrap();
        replay(&header, &mut c, reader)
    }

    #[test]
    fn identical_replay() {
        let r = run(&record(1000, true)).unwrap();
        assert_eq!(r.ticks, 1000);
        assert_eq!(r.fault_ticks, 2); // the NaN and the gap
        assert!(r.complete);
    }

    #[test]
    fn killed_run_replays_up_to_its_last_record() {
        let bytes = record(500, false);
        let r = run(&bytes).unwrap();
        assert_eq!(r.ticks, 500);
        assert!(!r.complete);
        // A header alone is an incomplete run of no ticks.
        let r = run(&bytes[..HEADER_BYTES]).unwrap();
        assert_eq!((r.ticks, r.complete), (0, false));
    }

    /// Issue 16, finding 5: a record cut in half is damage, not an interrupted run.
    #[test]
    fn a_record_cut_in_half_is_an_error() {
        let bytes = record(500, false);
        let cut = bytes.len() - 7;
        match run(&bytes[..cut]) {
            Err(ReplayError::Trace(TraceError::CutShort { offset })) => {
                assert_eq!(offset, bytes.len() - crate::trace::MAX_RECORD_BYTES);
            }
            other => panic!("expected a cut-short error, got {other:?}"),
        }
    }

    /// Issue 16, finding 4: bytes after the end marker are an error at the first extra byte.
    #[test]
    fn bytes_after_the_end_marker_are_an_error() {
        let bytes = record(100, true);
        let mut twice = bytes.clone();
        twice.extend_from_slice(&bytes);
        assert_eq!(
            run(&twice),
            Err(ReplayError::Trace(TraceError::TrailingBytes { offset: bytes.len() }))
        );
        let mut one = bytes.clone();
        one.push(0);
        assert_eq!(
            run(&one),
            Err(ReplayError::Trace(TraceError::TrailingBytes { offset: bytes.len() }))
        );
    }

    #[test]
    fn a_changed_output_names_its_tick_and_field() {
        let mut bytes = record(600, true);
        // Re-encode tick 400 with a wrong commands digest (valid CRC, wrong content).
        let (_, reader) = TraceReader::new(&bytes).unwrap();
        let mut enc = TraceEncoder::new();
        let mut out = std::vec![0u8; HEADER_BYTES];
        out.copy_from_slice(&bytes[..HEADER_BYTES]);
        let mut buf = [0u8; MAX_WRITE_BYTES];
        for (i, r) in reader.enumerate() {
            let mut r = r.unwrap();
            if let (399, Record::Tick(t)) = (i, &mut r) {
                t.commands_digest ^= 1;
            }
            let k = enc.record(&r, &mut buf).unwrap();
            out.extend_from_slice(&buf[..k]);
        }
        bytes = out;
        match run(&bytes) {
            Err(ReplayError::Diverged(d)) => {
                assert_eq!((d.tick, d.field), (400, Field::Commands));
                assert_eq!(d.recorded ^ d.replayed, 1);
            }
            other => panic!("expected a divergence, got {other:?}"),
        }
    }

    #[test]
    fn another_seed_diverges_at_the_first_tick() {
        let bytes = record(50, true);
        let (mut header, reader) = TraceReader::new(&bytes).unwrap();
        header.config.seed += 1;
        let mut c = Controller::<M>::new(header.config).unwrap();
        match replay(&header, &mut c, reader) {
            Err(ReplayError::Diverged(d)) => assert_eq!((d.tick, d.field), (1, Field::Commands)),
            other => panic!("expected a divergence, got {other:?}"),
        }
        let mut c = Controller::<4>::new(header.config).unwrap();
        let (_, reader) = TraceReader::new(&bytes).unwrap();
        assert_eq!(
            replay(&header, &mut c, reader),
            Err(ReplayError::MuscleCount { trace: 8, controller: 4 })
        );
    }
}
