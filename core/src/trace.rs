//! The record format of a run, and digests of the controller's outputs.
//!
//! A trace holds what the controller received and sent, enough for a fresh controller to
//! replay the run and check every output bit: the configuration and seed (header), every
//! sensor frame with the tick's outcome (status, mode, theta, a digest of the commands), and
//! an end marker with totals. It is written into caller-provided byte buffers
//! ([`TraceEncoder`]), so a firmware can record too, and read from a byte slice
//! ([`TraceReader`]), which detects corruption and resumes after it.
//!
//! ## Layout (version 2, all integers and floats little-endian)
//! ```text
//! header:  "RLVRTRC1" | version u16 | muscles u16 | source u8 | config (CONFIG_BYTES) | crc32 u32
//! record:  tag u8 | len u8 | payload (len bytes) | crc32 u32 (of tag, len and payload)
//!   'T' tick  (38): seq u32 | time_us u64 | gravity 3 x f32 | status u8 | mode u8 |
//!                   theta bits u32 | commands digest u64
//!   'M' mode   (9): tick u64 | mode u8                      (a mode change)
//!   'R' request (19): tick u64 | kind u8 | labels len u8 | labels 9 x u8
//!                   (an accepted request; it applies before tick `tick` + 1)
//!   'S' sync  (12): "RLVRSYNC" | records so far u32         (every SYNC_EVERY records)
//!   'E' end   (20): ticks u64 | records u32 | output digest u64
//! ```
//! `status` is 0 for a normal tick or 1 + the [`Fault`] code; theta is `u32::MAX` when the
//! frame was rejected. The CRC is CRC-32/ISO-HDLC. After a bad record the reader reports
//! the byte offset and skips to the next sync marker, so one damaged byte costs at most
//! [`SYNC_EVERY`] records. A trace that ends after a whole record without its end marker is
//! incomplete (an interrupted run, [`TraceError::Incomplete`]); one that ends inside a record
//! is damaged ([`TraceError::CutShort`]), as are bytes after the end marker
//! ([`TraceError::TrailingBytes`]) and records whose checksums hold but which contradict what
//! came before them ([`TraceError::Inconsistent`]: see [`TraceReader`]).

use crate::bytes::{ByteReader, ByteWriter};
use crate::command::DriftParams;
use crate::config::MAX_CHAIN_STEPS;
use crate::consolidate::ConsolidationConfig;
use crate::controller::{Chain, CommandFrame, ControllerConfig, Mode, Request};
use crate::executor::ExecutorConfig;
use crate::fisher::FisherConfig;
use crate::learning::LearningConfig;
use crate::primitive::AfterWindow;
use crate::primitive::WeightConvention;
use crate::sense::{Fault, SensorFrame};
use crc::{CRC_32_ISO_HDLC, CRC_64_XZ, Crc, Digest};

static CRC64: Crc<u64> = Crc::<u64>::new(&CRC_64_XZ);
static CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// First bytes of every trace.
pub const MAGIC: [u8; 8] = *b"RLVRTRC1";
/// Format version this code writes. It also reads [`VERSION_2`] traces.
pub const VERSION: u16 = 3;
/// The previous format: no departure margin (read as 0, the rule it was recorded with) and no
/// after-window policy (read as [`AfterWindow::Rest`]), so its runs replay as recorded.
pub const VERSION_2: u16 = 2;
/// Bytes a version-2 header lacks: the departure margin (f32) and the after-window byte.
const VERSION_2_MISSING: usize = 4 + 1;
/// Bytes of the encoded [`ControllerConfig`] in the header.
pub const CONFIG_BYTES: usize = 8 + 3 * 4 + 10 * 4 + 4 + CONSOLIDATION_BYTES;
/// Bytes of the exploration-time, consolidation and executor part of the configuration.
const CONSOLIDATION_BYTES: usize = 8 + 4 + 1 + 2 * 4 + 2 + 4 + 4 + 4 * 4 + 1;
/// Bytes of the header.
pub const HEADER_BYTES: usize = 8 + 2 + 2 + 1 + CONFIG_BYTES + 4;
/// A sync marker is written before every this many records (so corruption loses at most
/// this many; 256 ticks are 5 s of a run).
pub const SYNC_EVERY: u32 = 256;
/// The marker's payload begins with these bytes.
pub const SYNC_MAGIC: [u8; 8] = *b"RLVRSYNC";
/// Largest encoded record (a tick: 2 + 38 + 4 bytes).
pub const MAX_RECORD_BYTES: usize = 2 + TICK_PAYLOAD + 4;
/// Payload bytes of a tick record.
const TICK_PAYLOAD: usize = 38;
/// Bytes of an encoded sync marker (tag, length, payload, CRC).
const SYNC_RECORD_BYTES: usize = 2 + 12 + 4;
/// Room a caller must offer [`TraceEncoder::record`]: a record plus a sync marker.
pub const MAX_WRITE_BYTES: usize = MAX_RECORD_BYTES + 2 + 12 + 4;

const TAG_TICK: u8 = b'T';
const TAG_MODE: u8 = b'M';
const TAG_REQUEST: u8 = b'R';
/// Payload bytes of a request record.
const REQUEST_PAYLOAD: usize = 8 + 1 + 1 + MAX_CHAIN_STEPS + 1;
const TAG_SYNC: u8 = b'S';
const TAG_END: u8 = b'E';
const THETA_NONE: u32 = u32::MAX;

/// Who wrote a trace.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Source {
    /// The host simulation (`rollover explore`).
    HostSim = 1,
    /// A firmware (for example the Cortex-M4F image).
    Firmware = 2,
    /// A test or a tool.
    Other = 3,
}

/// The header: what a fresh controller needs to replay the run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceHeader {
    /// Number of muscles of the controller.
    pub muscles: u16,
    /// Who wrote it.
    pub source: Source,
    /// The controller's configuration, seed included.
    pub config: ControllerConfig,
}

/// One tick as recorded: the frame received and the outcome sent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickRecord {
    /// The sensor frame the controller received.
    pub frame: SensorFrame,
    /// `None` for a normal tick, else the fault that rejected the frame.
    pub fault: Option<Fault>,
    /// The mode after the tick.
    pub mode: Mode,
    /// theta in radians, or `None` when the frame was rejected.
    pub theta: Option<f32>,
    /// [`commands_digest`] of the tick's commands.
    pub commands_digest: u64,
}

impl TickRecord {
    /// The record of a tick: `frame` in, `out` (and the controller's theta and mode) out.
    pub fn new<const M: usize>(
        frame: &SensorFrame,
        out: &CommandFrame<M>,
        theta: Option<f32>,
        mode: Mode,
    ) -> Self {
        Self {
            frame: *frame,
            fault: out.fault,
            mode,
            theta,
            commands_digest: commands_digest(&out.activation),
        }
    }
}

/// A decoded record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Record {
    /// A tick.
    Tick(TickRecord),
    /// The controller changed mode after tick `tick`.
    Mode {
        /// Tick count at the change.
        tick: u64,
        /// The new mode.
        mode: Mode,
    },
    /// The caller made a request after tick `tick` (it was accepted).
    Request {
        /// Tick count when the request was made.
        tick: u64,
        /// The request.
        request: Request,
    },
    /// The end marker: the run finished cleanly.
    End {
        /// Ticks recorded.
        ticks: u64,
        /// Records before the end marker (sync markers excluded).
        records: u32,
        /// [`FrameDigest`] over every tick's outputs.
        output_digest: u64,
    },
}

/// The caller's buffer cannot hold the encoded bytes; nothing was written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferTooSmall {
    /// Bytes that were needed.
    pub needed: usize,
}

impl core::fmt::Display for BufferTooSmall {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "trace buffer too small: {} bytes needed", self.needed)
    }
}

impl core::error::Error for BufferTooSmall {}

/// Encodes a trace into caller-provided buffers, inserting sync markers.
#[derive(Clone, Debug, Default)]
pub struct TraceEncoder {
    records: u32,
}

impl TraceEncoder {
    /// A new encoder (write the header first).
    pub const fn new() -> Self {
        Self { records: 0 }
    }

    /// Records encoded so far (sync markers excluded).
    pub fn records(&self) -> u32 {
        self.records
    }

    /// Encodes the header into `out`; returns the bytes written ([`HEADER_BYTES`]).
    pub fn header(
        &mut self,
        header: &TraceHeader,
        out: &mut [u8],
    ) -> Result<usize, BufferTooSmall> {
        let too_small = BufferTooSmall { needed: HEADER_BYTES };
        let mut w = ByteWriter::new(out.get_mut(..HEADER_BYTES).ok_or(too_small)?);
        write_header(header, &mut w).ok_or(too_small)?;
        Ok(w.pos())
    }

    /// Encodes one record into `out` (preceded by a sync marker when one is due); returns the
    /// bytes written, at most [`MAX_WRITE_BYTES`].
    pub fn record(&mut self, record: &Record, out: &mut [u8]) -> Result<usize, BufferTooSmall> {
        let sync = self.records.is_multiple_of(SYNC_EVERY);
        let (tag, payload_len) = match record {
            Record::Tick(_) => (TAG_TICK, TICK_PAYLOAD),
            Record::Mode { .. } => (TAG_MODE, 9),
            Record::Request { .. } => (TAG_REQUEST, REQUEST_PAYLOAD),
            Record::End { .. } => (TAG_END, 20),
        };
        let needed = if sync { SYNC_RECORD_BYTES } else { 0 } + 2 + payload_len + 4;
        let too_small = BufferTooSmall { needed };
        let mut w = ByteWriter::new(out.get_mut(..needed).ok_or(too_small)?);
        if sync {
            write_sync(self.records, &mut w).ok_or(too_small)?;
        }
        write_record(record, tag, payload_len as u8, &mut w).ok_or(too_small)?;
        self.records = self.records.wrapping_add(1);
        Ok(w.pos())
    }
}

fn write_header(header: &TraceHeader, w: &mut ByteWriter<'_>) -> Option<()> {
    w.put(&MAGIC)?;
    w.put(&VERSION.to_le_bytes())?;
    w.put(&header.muscles.to_le_bytes())?;
    w.put(&[header.source as u8])?;
    encode_config(&header.config, w)?;
    let crc = CRC32.checksum(w.written());
    w.put(&crc.to_le_bytes())
}

/// A sync marker carrying `records`, the count of records before it.
fn write_sync(records: u32, w: &mut ByteWriter<'_>) -> Option<()> {
    let start = w.pos();
    w.put(&[TAG_SYNC, 12])?;
    w.put(&SYNC_MAGIC)?;
    w.put(&records.to_le_bytes())?;
    seal(w, start)
}

fn write_record(record: &Record, tag: u8, len: u8, w: &mut ByteWriter<'_>) -> Option<()> {
    let start = w.pos();
    w.put(&[tag, len])?;
    match record {
        Record::Tick(t) => {
            w.put(&t.frame.seq.to_le_bytes())?;
            w.put(&t.frame.time_us.to_le_bytes())?;
            for g in t.frame.gravity_head {
                w.put(&g.to_bits().to_le_bytes())?;
            }
            w.put(&[t.fault.map_or(0, |f| f as u8 + 1), t.mode as u8])?;
            w.put(&t.theta.map_or(THETA_NONE, f32::to_bits).to_le_bytes())?;
            w.put(&t.commands_digest.to_le_bytes())?;
        }
        Record::Mode { tick, mode } => {
            w.put(&tick.to_le_bytes())?;
            w.put(&[*mode as u8])?;
        }
        Record::Request { tick, request } => {
            w.put(&tick.to_le_bytes())?;
            let (kind, labels) = match request {
                Request::Explore => (0, &[][..]),
                Request::Consolidate => (1, &[][..]),
                Request::Rest => (2, &[][..]),
                Request::Execute(chain) => (3, chain.labels()),
            };
            let mut padded = [0u8; MAX_CHAIN_STEPS + 1];
            padded.iter_mut().zip(labels).for_each(|(d, s)| *d = *s);
            w.put(&[kind, labels.len() as u8])?;
            w.put(&padded)?;
        }
        Record::End { ticks, records, output_digest } => {
            w.put(&ticks.to_le_bytes())?;
            w.put(&records.to_le_bytes())?;
            w.put(&output_digest.to_le_bytes())?;
        }
    }
    seal(w, start)
}

/// Appends the CRC-32 of everything written from `start`.
fn seal(w: &mut ByteWriter<'_>, start: usize) -> Option<()> {
    let crc = CRC32.checksum(w.written().get(start..)?);
    w.put(&crc.to_le_bytes())
}

fn encode_config(c: &ControllerConfig, w: &mut ByteWriter<'_>) -> Option<()> {
    w.put(&c.seed.to_le_bytes())?;
    for v in [c.drift.interval_s, c.drift.drift, c.drift.sigma] {
        w.put(&v.to_bits().to_le_bytes())?;
    }
    let l = &c.learning;
    for v in [l.evals_per_tick, l.min_samples, l.em_max_passes, l.entry_dwell_ticks] {
        w.put(&v.to_le_bytes())?;
    }
    for v in [
        l.em_tolerance_nats,
        l.default_tau_ticks,
        l.max_tau_ticks,
        l.label_tolerance_rad,
        l.region_move_tolerance_rad,
        l.departure_margin_rad,
    ] {
        w.put(&v.to_bits().to_le_bytes())?;
    }
    w.put(&c.frozen_after_ticks.to_le_bytes())?;
    w.put(&c.explore_ticks.to_le_bytes())?;
    let k = &c.consolidation;
    w.put(&k.contribution.to_bits().to_le_bytes())?;
    w.put(&[match k.convention {
        WeightConvention::Magnitude => 0,
        WeightConvention::Signed => 1,
    }])?;
    w.put(&k.fisher.shrinkage.to_bits().to_le_bytes())?;
    w.put(&k.fisher.discriminant_shrinkage.to_bits().to_le_bytes())?;
    w.put(&[k.min_successes, k.min_failures])?;
    w.put(&k.rest_command.to_bits().to_le_bytes())?;
    w.put(&c.consolidation_ops_per_tick.to_le_bytes())?;
    let e = &c.executor;
    for v in
        [e.start_dwell_ticks, e.target_dwell_ticks, e.start_timeout_ticks, e.step_timeout_ticks]
    {
        w.put(&v.to_le_bytes())?;
    }
    w.put(&[e.after_window as u8])
}

fn decode_config(r: &mut ByteReader<'_>, version: u16) -> Result<ControllerConfig, &'static str> {
    // The header's length was checked with its checksum, so a short read cannot happen here.
    const SHORT: &str = "length";
    let seed = r.u64().ok_or(SHORT)?;
    let drift = DriftParams {
        interval_s: r.f32().ok_or(SHORT)?,
        drift: r.f32().ok_or(SHORT)?,
        sigma: r.f32().ok_or(SHORT)?,
    };
    let learning = LearningConfig {
        evals_per_tick: r.u32().ok_or(SHORT)?,
        min_samples: r.u32().ok_or(SHORT)?,
        em_max_passes: r.u32().ok_or(SHORT)?,
        entry_dwell_ticks: r.u32().ok_or(SHORT)?,
        em_tolerance_nats: r.f32().ok_or(SHORT)?,
        default_tau_ticks: r.f32().ok_or(SHORT)?,
        max_tau_ticks: r.f32().ok_or(SHORT)?,
        label_tolerance_rad: r.f32().ok_or(SHORT)?,
        region_move_tolerance_rad: r.f32().ok_or(SHORT)?,
        departure_margin_rad: if version == VERSION_2 { 0.0 } else { r.f32().ok_or(SHORT)? },
    };
    let frozen_after_ticks = r.u32().ok_or(SHORT)?;
    let explore_ticks = r.u64().ok_or(SHORT)?;
    let contribution = r.f32().ok_or(SHORT)?;
    let convention = match r.u8().ok_or(SHORT)? {
        0 => WeightConvention::Magnitude,
        1 => WeightConvention::Signed,
        _ => return Err("weight convention"),
    };
    let fisher = FisherConfig {
        shrinkage: r.f32().ok_or(SHORT)?,
        discriminant_shrinkage: r.f32().ok_or(SHORT)?,
    };
    let consolidation = ConsolidationConfig {
        contribution,
        convention,
        fisher,
        min_successes: r.u8().ok_or(SHORT)?,
        min_failures: r.u8().ok_or(SHORT)?,
        rest_command: r.f32().ok_or(SHORT)?,
    };
    let consolidation_ops_per_tick = r.u32().ok_or(SHORT)?;
    let executor = ExecutorConfig {
        start_dwell_ticks: r.u32().ok_or(SHORT)?,
        target_dwell_ticks: r.u32().ok_or(SHORT)?,
        start_timeout_ticks: r.u32().ok_or(SHORT)?,
        step_timeout_ticks: r.u32().ok_or(SHORT)?,
        after_window: if version == VERSION_2 {
            AfterWindow::Rest
        } else {
            AfterWindow::from_u8(r.u8().ok_or(SHORT)?).ok_or("after-window policy")?
        },
    };
    Ok(ControllerConfig {
        seed,
        drift,
        learning,
        frozen_after_ticks,
        explore_ticks,
        consolidation,
        consolidation_ops_per_tick,
        executor,
    })
}

/// What is wrong with a trace, and where.
///
/// [`TraceError::Incomplete`] is the one error of an undamaged file: the run stopped (it was
/// killed) after its last complete record. Every other variant means the bytes are damaged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceError {
    /// The first bytes are not [`MAGIC`]: not a rollover trace.
    NotATrace,
    /// A version this code does not read.
    UnknownVersion {
        /// The version found.
        version: u16,
    },
    /// The header's checksum does not match its bytes.
    HeaderChecksum,
    /// The header's checksum matches but a field holds a value no writer produces.
    BadHeaderField {
        /// The field: "source" or "weight convention".
        field: &'static str,
    },
    /// A record's checksum, tag or length is wrong at byte `offset`; the reader skipped to
    /// the next sync marker (losing at most [`SYNC_EVERY`] records).
    Corrupt {
        /// Byte offset of the bad record.
        offset: usize,
    },
    /// The bytes end inside the header or inside a record at byte `offset` (the writer only
    /// ever writes whole records, so this is damage, not an interrupted run).
    CutShort {
        /// Byte offset of the incomplete header or record.
        offset: usize,
    },
    /// The bytes end after a complete record but without the end marker: an interrupted run.
    Incomplete {
        /// Length of the bytes (where the end marker is missing).
        offset: usize,
    },
    /// Bytes follow the end marker, the first of them at `offset`.
    TrailingBytes {
        /// Byte offset of the first byte after the end marker.
        offset: usize,
    },
    /// A record with a valid checksum contradicts what was read before it (a sync marker
    /// missing, out of place or with the wrong count; an end marker whose counts differ from
    /// the records read; a mode or request record that no writer would produce there). The
    /// reader stops.
    Inconsistent {
        /// Byte offset of the record.
        offset: usize,
        /// What is wrong, in words.
        what: &'static str,
    },
}

impl TraceError {
    /// Whether this is [`TraceError::Incomplete`]: the run was interrupted, the bytes that
    /// are there are sound.
    pub const fn is_incomplete(&self) -> bool {
        matches!(self, Self::Incomplete { .. })
    }

    /// The same error with its byte offset moved on by `by` (a window's offset in the trace).
    const fn shifted(self, by: usize) -> Self {
        match self {
            Self::Corrupt { offset } => Self::Corrupt { offset: offset + by },
            Self::CutShort { offset } => Self::CutShort { offset: offset + by },
            Self::Incomplete { offset } => Self::Incomplete { offset: offset + by },
            Self::TrailingBytes { offset } => Self::TrailingBytes { offset: offset + by },
            Self::Inconsistent { offset, what } => Self::Inconsistent { offset: offset + by, what },
            e @ (Self::NotATrace
            | Self::UnknownVersion { .. }
            | Self::HeaderChecksum
            | Self::BadHeaderField { .. }) => e,
        }
    }
}

impl core::fmt::Display for TraceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotATrace => write!(f, "not a rollover trace (bad magic)"),
            Self::UnknownVersion { version } => {
                write!(f, "trace version {version} is not supported (this reader: {VERSION})")
            }
            Self::HeaderChecksum => write!(f, "trace header is corrupt (checksum mismatch)"),
            Self::BadHeaderField { field } => {
                write!(f, "trace header is corrupt: its {field} byte holds an unknown value")
            }
            Self::Corrupt { offset } => write!(f, "trace record corrupt at byte {offset}"),
            Self::CutShort { offset } => {
                write!(f, "trace is cut short inside a record at byte {offset} (damaged file)")
            }
            Self::Incomplete { offset } => write!(
                f,
                "trace is incomplete: no end marker after its last record at byte {offset} \
                 (an interrupted run)"
            ),
            Self::TrailingBytes { offset } => {
                write!(f, "trace has extra bytes after its end marker, from byte {offset}")
            }
            Self::Inconsistent { offset, what } => {
                write!(f, "trace record at byte {offset} is inconsistent: {what}")
            }
        }
    }
}

impl core::error::Error for TraceError {}

/// Where a [`TraceReader`] stands in a trace, without its bytes: the offset of the next
/// record and what the cross-checks remember. Taken by [`TraceReader::cursor`], given back to
/// [`TraceReader::resume`] with the next window of the bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceCursor {
    offset: usize,
    state: ReadState,
}

/// What a [`TraceReader`]'s cross-checks remember between records (all but its bytes and
/// position); a [`TraceCursor`] carries it from one window to the next.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ReadState {
    /// A resynchronisation reached the end of a window that is not the last: it goes on
    /// scanning at `pos` in the next window.
    resyncing: bool,
    done: bool,
    /// Records read (sync markers excluded), as the encoder counts them.
    records: u32,
    /// Whether the sync marker due before record `records` has been read.
    synced: bool,
    /// Tick records read.
    ticks: u64,
    /// Mode of the last tick record (the controller starts exploring).
    mode: Mode,
    /// The mode a mode record announced for the next tick.
    pending_mode: Option<Mode>,
    /// The previous record, when it was a request.
    last_request: Option<(u64, Request)>,
    /// Records were lost to corruption and no sync marker has re-anchored the count yet.
    lost: bool,
    /// Ticks were lost to corruption: tick numbers can no longer be checked.
    ticks_lost: bool,
}

impl ReadState {
    /// Before the first record.
    const START: Self = Self {
        resyncing: false,
        done: false,
        records: 0,
        synced: false,
        ticks: 0,
        mode: Mode::Explore,
        pending_mode: None,
        last_request: None,
        lost: false,
        ticks_lost: false,
    };
}

impl TraceCursor {
    /// Byte offset in the trace of the next byte to read: the next window starts here.
    pub fn offset(&self) -> usize {
        self.offset
    }

    /// Whether the reader has finished (after the end marker or an error that stops it): no
    /// window will give another record.
    pub fn is_done(&self) -> bool {
        self.state.done
    }

    /// Tick records read so far.
    pub fn ticks(&self) -> u64 {
        self.state.ticks
    }
}

/// Reads a trace from bytes: the header first ([`TraceReader::new`]), then records as an
/// iterator of `Result<Record, TraceError>`. After a corrupt record the iterator resumes at
/// the next sync marker; it ends after the end marker (or with [`TraceError::TrailingBytes`]
/// when bytes follow it), with one [`TraceError::Incomplete`] or [`TraceError::CutShort`]
/// when the bytes stop early, or after a [`TraceError::Inconsistent`] record.
///
/// Records with a valid checksum are cross-checked against what came before: a sync marker
/// must come before every [`SYNC_EVERY`]-th record and only there, carrying the count of
/// records before it; the end marker's tick and record counts must be those read; a mode
/// record must announce a change of mode for the next tick, which must then be in that
/// mode; a request must be for the ticks read so far and not repeat the record before it.
/// (The end marker's output digest needs the controller: [`crate::replay`] checks it.)
///
/// A trace too large for memory (a firmware reading a file through a small buffer) is read
/// in pieces: [`cursor`](Self::cursor) keeps where a reader stands and
/// [`resume`](Self::resume) goes on in the next piece of the bytes, with the same records,
/// errors and byte offsets as a reader over the whole trace.
#[derive(Clone, Debug)]
pub struct TraceReader<'a> {
    /// The bytes read: the whole trace, or (resumed) a window of it from byte `base` on.
    bytes: &'a [u8],
    /// Offset in the trace of `bytes[0]`.
    base: usize,
    /// Whether `bytes` reach the end of the trace.
    last: bool,
    /// Offset in `bytes` of the next record.
    pos: usize,
    /// The cross-checks' memory.
    state: ReadState,
}

impl<'a> TraceReader<'a> {
    /// Checks the header and returns it with a reader positioned at the first record.
    pub fn new(bytes: &'a [u8]) -> Result<(TraceHeader, Self), TraceError> {
        let mut r = ByteReader::at(bytes, 0);
        match r.take::<8>() {
            Some(m) if m == MAGIC => {}
            Some(_) => return Err(TraceError::NotATrace),
            None if bytes.starts_with(MAGIC.get(..bytes.len().min(8)).unwrap_or(&[])) => {
                return Err(TraceError::CutShort { offset: 0 });
            }
            None => return Err(TraceError::NotATrace),
        }
        let version = r.u16().ok_or(TraceError::CutShort { offset: 0 })?;
        let header_bytes = match version {
            VERSION => HEADER_BYTES,
            VERSION_2 => HEADER_BYTES - VERSION_2_MISSING,
            _ => return Err(TraceError::UnknownVersion { version }),
        };
        let body = bytes.get(..header_bytes - 4).ok_or(TraceError::CutShort { offset: 0 })?;
        let stored = bytes
            .get(header_bytes - 4..header_bytes)
            .and_then(|b| b.try_into().ok())
            .map(u32::from_le_bytes)
            .ok_or(TraceError::CutShort { offset: 0 })?;
        if CRC32.checksum(body) != stored {
            return Err(TraceError::HeaderChecksum);
        }
        let muscles = r.u16().ok_or(TraceError::CutShort { offset: 0 })?;
        let source = match r.u8() {
            Some(1) => Source::HostSim,
            Some(2) => Source::Firmware,
            Some(3) => Source::Other,
            _ => return Err(TraceError::BadHeaderField { field: "source" }),
        };
        let config =
            decode_config(&mut r, version).map_err(|field| TraceError::BadHeaderField { field })?;
        Ok((
            TraceHeader { muscles, source, config },
            Self { bytes, base: 0, last: true, pos: header_bytes, state: ReadState::START },
        ))
    }

    /// Byte offset in the trace of the next record.
    pub fn offset(&self) -> usize {
        self.base + self.pos
    }

    /// Where this reader stands (everything but the bytes), for [`resume`](Self::resume).
    pub fn cursor(&self) -> TraceCursor {
        TraceCursor { offset: self.base + self.pos, state: self.state }
    }

    /// Goes on reading where `cursor` stood, in `window`: the bytes of the trace from byte
    /// [`cursor.offset()`](TraceCursor::offset) on. `last` says whether `window` reaches the
    /// end of the trace. A window that is not the last must hold at least
    /// [`MAX_RECORD_BYTES`] bytes; the reader stops (its iterator returns `None` while
    /// [`TraceCursor::is_done`] is false) when fewer than that are left in it, and the caller
    /// resumes with a window from the new cursor's offset. Records, errors and their offsets
    /// are those of a reader over the whole trace.
    pub fn resume(cursor: &TraceCursor, window: &'a [u8], last: bool) -> Self {
        Self { bytes: window, base: cursor.offset, last, pos: 0, state: cursor.state }
    }

    /// Moves to the first sync marker at or after `start` (or to the end). In a window that
    /// is not the last, a marker may begin in its final bytes: the scan stops there and goes
    /// on in the next window.
    fn resync(&mut self, start: usize) {
        let mut i = start;
        while let Some(window) = self.bytes.get(i..i + SYNC_RECORD_BYTES) {
            if window.first() == Some(&TAG_SYNC)
                && window.get(1) == Some(&12)
                && window.get(2..10) == Some(&SYNC_MAGIC[..])
            {
                self.pos = i;
                self.state.resyncing = false;
                return;
            }
            i += 1;
        }
        if self.last {
            self.pos = self.bytes.len();
            self.state.resyncing = false;
        } else {
            self.pos = i.min(self.bytes.len());
            self.state.resyncing = true;
        }
    }

    /// Decodes the record at `pos`: Ok(Ok(record)), Ok(Err(count)) for a sync marker with its
    /// count of records before it, or an error.
    fn decode_at(&self, pos: usize) -> Result<(Result<Record, u32>, usize), TraceError> {
        let truncated = TraceError::CutShort { offset: pos };
        let corrupt = TraceError::Corrupt { offset: pos };
        let tag = *self.bytes.get(pos).ok_or(truncated)?;
        let len = *self.bytes.get(pos + 1).ok_or(truncated)? as usize;
        let expected = match tag {
            TAG_TICK => TICK_PAYLOAD,
            TAG_MODE => 9,
            TAG_REQUEST => REQUEST_PAYLOAD,
            TAG_SYNC => 12,
            TAG_END => 20,
            _ => return Err(corrupt),
        };
        if len != expected {
            return Err(corrupt);
        }
        let end = pos + 2 + len + 4;
        let body = self.bytes.get(pos..pos + 2 + len).ok_or(truncated)?;
        let stored = self
            .bytes
            .get(pos + 2 + len..end)
            .and_then(|b| b.try_into().ok())
            .map(u32::from_le_bytes)
            .ok_or(truncated)?;
        if CRC32.checksum(body) != stored {
            return Err(corrupt);
        }
        let mut r = ByteReader::at(body, 2);
        let record = match tag {
            TAG_TICK => {
                let seq = r.u32().ok_or(corrupt)?;
                let time_us = r.u64().ok_or(corrupt)?;
                let gravity_head =
                    [r.f32().ok_or(corrupt)?, r.f32().ok_or(corrupt)?, r.f32().ok_or(corrupt)?];
                let status = r.u8().ok_or(corrupt)?;
                let fault = match status {
                    0 => None,
                    s => Some(*Fault::ALL.get(s as usize - 1).ok_or(corrupt)?),
                };
                let mode = Mode::from_code(r.u8().ok_or(corrupt)?).ok_or(corrupt)?;
                let theta = match r.u32().ok_or(corrupt)? {
                    THETA_NONE => None,
                    bits => Some(f32::from_bits(bits)),
                };
                let commands_digest = r.u64().ok_or(corrupt)?;
                Some(Record::Tick(TickRecord {
                    frame: SensorFrame { seq, time_us, gravity_head },
                    fault,
                    mode,
                    theta,
                    commands_digest,
                }))
            }
            TAG_MODE => {
                let tick = r.u64().ok_or(corrupt)?;
                let mode = Mode::from_code(r.u8().ok_or(corrupt)?).ok_or(corrupt)?;
                Some(Record::Mode { tick, mode })
            }
            TAG_REQUEST => {
                let tick = r.u64().ok_or(corrupt)?;
                let kind = r.u8().ok_or(corrupt)?;
                let len = r.u8().ok_or(corrupt)? as usize;
                let labels = r.take::<{ MAX_CHAIN_STEPS + 1 }>().ok_or(corrupt)?;
                let request = match kind {
                    0 => Request::Explore,
                    1 => Request::Consolidate,
                    2 => Request::Rest,
                    3 => Request::Execute(labels.get(..len).and_then(Chain::new).ok_or(corrupt)?),
                    _ => return Err(corrupt),
                };
                Some(Record::Request { tick, request })
            }
            TAG_END => Some(Record::End {
                ticks: r.u64().ok_or(corrupt)?,
                records: r.u32().ok_or(corrupt)?,
                output_digest: r.u64().ok_or(corrupt)?,
            }),
            _ => None,
        };
        match record {
            Some(record) => Ok((Ok(record), end)),
            None => {
                let magic = r.take::<8>().ok_or(corrupt)?;
                if magic != SYNC_MAGIC {
                    return Err(corrupt);
                }
                Ok((Err(r.u32().ok_or(corrupt)?), end))
            }
        }
    }
}

impl TraceReader<'_> {
    /// Cross-checks a sync marker at `pos` carrying `count`.
    fn check_sync(&mut self, pos: usize, count: u32) -> Result<(), TraceError> {
        if self.state.lost {
            // After lost records the marker re-anchors the count.
            self.state.records = count;
            self.state.synced = true;
            self.state.lost = false;
            return Ok(());
        }
        let inconsistent = |what| Err(TraceError::Inconsistent { offset: pos, what });
        if !self.state.records.is_multiple_of(SYNC_EVERY) || self.state.synced {
            return inconsistent("a sync marker where none is due");
        }
        if count != self.state.records {
            return inconsistent("the sync marker's record count differs from the records read");
        }
        self.state.synced = true;
        Ok(())
    }

    /// Cross-checks a record at `pos` against what was read before it.
    fn check_record(&mut self, pos: usize, record: &Record) -> Result<(), TraceError> {
        let inconsistent = |what| Err(TraceError::Inconsistent { offset: pos, what });
        if !self.state.lost && self.state.records.is_multiple_of(SYNC_EVERY) && !self.state.synced {
            return inconsistent("the sync marker due before this record is missing");
        }
        let request = match record {
            Record::Tick(t) => {
                if let Some(announced) = self.state.pending_mode.take()
                    && t.mode != announced
                {
                    return inconsistent("the tick is not in the mode its mode record announced");
                }
                self.state.ticks += 1;
                self.state.mode = t.mode;
                None
            }
            Record::Mode { tick, mode } => {
                if self.state.pending_mode.is_some() {
                    return inconsistent("two mode records before one tick");
                }
                if !self.state.ticks_lost && *tick != self.state.ticks + 1 {
                    return inconsistent("a mode record for another tick than the next");
                }
                if *mode == self.state.mode {
                    return inconsistent("a mode record that changes nothing");
                }
                self.state.pending_mode = Some(*mode);
                None
            }
            Record::Request { tick, request } => {
                if !self.state.ticks_lost && *tick != self.state.ticks {
                    return inconsistent("a request record for another tick than the last");
                }
                if self.state.last_request == Some((*tick, *request)) {
                    return inconsistent("a request record repeated");
                }
                Some((*tick, *request))
            }
            Record::End { ticks, records, .. } => {
                if self.state.pending_mode.is_some() {
                    return inconsistent("a mode record without its tick before the end marker");
                }
                if !self.state.ticks_lost && *ticks != self.state.ticks {
                    return inconsistent("the end marker's tick count differs from the ticks read");
                }
                if !self.state.lost && *records != self.state.records {
                    return inconsistent(
                        "the end marker's record count differs from the records read",
                    );
                }
                None
            }
        };
        self.state.last_request = request;
        self.state.records = self.state.records.wrapping_add(1);
        self.state.synced = false;
        Ok(())
    }
}

impl Iterator for TraceReader<'_> {
    type Item = Result<Record, TraceError>;

    fn next(&mut self) -> Option<Self::Item> {
        let base = self.base;
        self.next_in_window().map(|r| r.map_err(|e| e.shifted(base)))
    }
}

impl TraceReader<'_> {
    /// The next record, with error offsets relative to the window.
    fn next_in_window(&mut self) -> Option<Result<Record, TraceError>> {
        // Each pass either returns or moves `pos` forward, so this loop is bounded by the
        // length of the bytes.
        while !self.state.done {
            if self.state.resyncing {
                self.resync(self.pos);
                if self.state.resyncing {
                    return None;
                }
            }
            if !self.last && self.bytes.len().saturating_sub(self.pos) < MAX_RECORD_BYTES {
                // The rest of the window may hold only part of a record: wait for the next.
                return None;
            }
            if self.pos >= self.bytes.len() {
                self.state.done = true;
                return Some(Err(TraceError::Incomplete { offset: self.bytes.len() }));
            }
            let pos = self.pos;
            let checked = match self.decode_at(pos) {
                Ok((Ok(record), end)) => self.check_record(pos, &record).map(|()| (record, end)),
                Ok((Err(count), end)) => match self.check_sync(pos, count) {
                    Ok(()) => {
                        self.pos = end;
                        continue;
                    }
                    Err(e) => Err(e),
                },
                Err(e) => Err(e),
            };
            match checked {
                Ok((record, end)) => {
                    self.pos = end;
                    if matches!(record, Record::End { .. }) {
                        self.state.done = true;
                        if end < self.bytes.len() || !self.last {
                            return Some(Err(TraceError::TrailingBytes { offset: end }));
                        }
                    }
                    return Some(Ok(record));
                }
                Err(e @ (TraceError::CutShort { .. } | TraceError::Inconsistent { .. })) => {
                    self.state.done = true;
                    return Some(Err(e));
                }
                Err(e) => {
                    self.state.lost = true;
                    self.state.ticks_lost = true;
                    self.state.pending_mode = None;
                    self.state.last_request = None;
                    self.resync(pos + 1);
                    return Some(Err(e));
                }
            }
        }
        None
    }
}

/// CRC-64/XZ of one tick's commands (their f32 bits, little-endian).
pub fn commands_digest<const M: usize>(activation: &[f32; M]) -> u64 {
    let mut d = CRC64.digest();
    for a in activation {
        d.update(&a.to_bits().to_le_bytes());
    }
    d.finalize()
}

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
    use std::vec::Vec;

    fn header() -> TraceHeader {
        TraceHeader { muscles: 4, source: Source::Other, config: ControllerConfig::default() }
    }

    fn tick(seq: u32) -> Record {
        Record::Tick(TickRecord {
            frame: SensorFrame {
                seq,
                time_us: seq as u64 * 20_000,
                gravity_head: [-9.81, seq as f32 * 1e-3, 0.25],
            },
            fault: if seq % 7 == 3 { Some(Fault::NonFinite) } else { None },
            mode: Mode::Explore,
            theta: if seq % 7 == 3 { None } else { Some(seq as f32 * 1e-4) },
            commands_digest: 0x0123_4567_89ab_cdef ^ seq as u64,
        })
    }

    fn encode(n: u32, end: bool) -> Vec<u8> {
        let mut enc = TraceEncoder::new();
        let mut bytes = std::vec![0u8; HEADER_BYTES];
        enc.header(&header(), &mut bytes).unwrap();
        let mut buf = [0u8; MAX_WRITE_BYTES];
        for seq in 0..n {
            let k = enc.record(&tick(seq), &mut buf).unwrap();
            bytes.extend_from_slice(&buf[..k]);
        }
        if end {
            let rec = Record::End { ticks: n as u64, records: enc.records(), output_digest: 42 };
            let k = enc.record(&rec, &mut buf).unwrap();
            bytes.extend_from_slice(&buf[..k]);
        }
        bytes
    }

    #[test]
    fn round_trip() {
        let bytes = encode(1000, true);
        let (h, reader) = TraceReader::new(&bytes).unwrap();
        assert_eq!(h, header());
        let records: Vec<_> = reader.collect();
        assert_eq!(records.len(), 1001);
        for (seq, r) in records.iter().take(1000).enumerate() {
            assert_eq!(r, &Ok(tick(seq as u32)));
        }
        assert_eq!(
            records[1000],
            Ok(Record::End { ticks: 1000, records: 1000, output_digest: 42 })
        );
    }

    /// A version-2 trace (before the departure margin and the after-window policy) still
    /// reads, with the rules it was recorded under.
    #[test]
    fn reads_version_2_traces() {
        let v3 = encode(10, true);
        // Drop the margin (after seed, drift, 4 u32 and 5 f32 learning fields) and the
        // after-window byte (the last config byte), then reseal as version 2.
        let margin_at = 13 + 8 + 12 + 16 + 20;
        let after_at = HEADER_BYTES - 4 - 1;
        let mut v2: Vec<u8> = Vec::new();
        v2.extend_from_slice(&v3[..margin_at]);
        v2.extend_from_slice(&v3[margin_at + 4..after_at]);
        v2[8..10].copy_from_slice(&VERSION_2.to_le_bytes());
        let crc = CRC32.checksum(&v2);
        v2.extend_from_slice(&crc.to_le_bytes());
        v2.extend_from_slice(&v3[HEADER_BYTES..]);
        let (h, reader) = TraceReader::new(&v2).unwrap();
        let mut want = header();
        want.config.learning.departure_margin_rad = 0.0;
        want.config.executor.after_window = AfterWindow::Rest;
        assert_eq!(h, want);
        let records: Vec<_> = reader.collect();
        assert_eq!(records.len(), 11);
        assert_eq!(records[3], Ok(tick(3)));
    }

    #[test]
    fn rejects_other_files_and_versions() {
        assert_eq!(
            TraceReader::new(b"hello world, not a trace").err(),
            Some(TraceError::NotATrace)
        );
        let mut bytes = encode(3, true);
        bytes[8] = 9;
        assert_eq!(TraceReader::new(&bytes).err(), Some(TraceError::UnknownVersion { version: 9 }));
        let mut bytes = encode(3, true);
        bytes[20] ^= 1;
        assert_eq!(TraceReader::new(&bytes).err(), Some(TraceError::HeaderChecksum));
        assert_eq!(TraceReader::new(&bytes[..5]).err(), Some(TraceError::CutShort { offset: 0 }));
        assert_eq!(TraceReader::new(&bytes[..30]).err(), Some(TraceError::CutShort { offset: 0 }));
    }

    /// Re-seals the header's checksum after an edit.
    fn reseal_header(bytes: &mut [u8]) {
        let crc = CRC32.checksum(&bytes[..HEADER_BYTES - 4]);
        bytes[HEADER_BYTES - 4..HEADER_BYTES].copy_from_slice(&crc.to_le_bytes());
    }

    /// Issue 16, also mend: a header whose checksum is right but whose source or weight
    /// convention byte is unknown names the field, not a checksum mismatch.
    #[test]
    fn a_bad_header_field_is_named() {
        let mut bytes = encode(3, true);
        bytes[12] = 7; // source
        reseal_header(&mut bytes);
        let e = TraceReader::new(&bytes).err().unwrap();
        assert_eq!(e, TraceError::BadHeaderField { field: "source" });
        assert!(!std::format!("{e}").contains("checksum"), "{e}");
        let mut bytes = encode(3, true);
        // The convention byte follows seed, drift, learning, frozen, explore, contribution.
        let at = 13 + 8 + 3 * 4 + 10 * 4 + 4 + 8 + 4;
        assert!(bytes[at] <= 1);
        bytes[at] = 5;
        reseal_header(&mut bytes);
        let e = TraceReader::new(&bytes).err().unwrap();
        assert_eq!(e, TraceError::BadHeaderField { field: "weight convention" });
        assert!(std::format!("{e}").contains("weight convention"), "{e}");
        // The after-window byte is the last of the configuration.
        let mut bytes = encode(3, true);
        bytes[HEADER_BYTES - 5] = 9;
        reseal_header(&mut bytes);
        let e = TraceReader::new(&bytes).err().unwrap();
        assert_eq!(e, TraceError::BadHeaderField { field: "after-window policy" });
    }

    #[test]
    fn truncation_reports_the_offset() {
        let bytes = encode(100, true);
        let cut = bytes.len() - 10;
        let (_, reader) = TraceReader::new(&bytes[..cut]).unwrap();
        let records: Vec<_> = reader.collect();
        assert_eq!(records.iter().filter(|r| r.is_ok()).count(), 100);
        // Cut inside the end marker: damage, located at the record.
        assert!(
            matches!(records.last(), Some(Err(TraceError::CutShort { offset })) if *offset < cut)
        );
        // No end marker after a complete record: an interrupted run.
        let bytes = encode(10, false);
        let (_, reader) = TraceReader::new(&bytes).unwrap();
        let records: Vec<_> = reader.collect();
        assert_eq!(records.len(), 11);
        assert_eq!(records[10], Err(TraceError::Incomplete { offset: bytes.len() }));
        assert!(records[10].unwrap_err().is_incomplete());
    }

    /// Encodes `records` after the header, with the encoder's sync markers.
    fn encode_records(records: &[Record]) -> Vec<u8> {
        let mut enc = TraceEncoder::new();
        let mut bytes = std::vec![0u8; HEADER_BYTES];
        enc.header(&header(), &mut bytes).unwrap();
        let mut buf = [0u8; MAX_WRITE_BYTES];
        for r in records {
            let k = enc.record(r, &mut buf).unwrap();
            bytes.extend_from_slice(&buf[..k]);
        }
        bytes
    }

    fn errors(bytes: &[u8]) -> Vec<TraceError> {
        let (_, reader) = TraceReader::new(bytes).unwrap();
        reader.filter_map(Result::err).collect()
    }

    fn inconsistent(bytes: &[u8]) -> &'static str {
        match errors(bytes).as_slice() {
            [TraceError::Inconsistent { what, .. }] => what,
            other => panic!("expected one inconsistency, got {other:?}"),
        }
    }

    fn ticks_then_end(n: u32, extra: &[(usize, Record)]) -> Vec<Record> {
        let mut v: Vec<Record> = (0..n).map(tick).collect();
        for (at, r) in extra.iter().rev() {
            v.insert(*at, *r);
        }
        let ticks = v.iter().filter(|r| matches!(r, Record::Tick(_))).count() as u64;
        v.push(Record::End { ticks, records: v.len() as u32, output_digest: 42 });
        v
    }

    /// Issue 16, finding 4: bytes after the end marker.
    #[test]
    fn bytes_after_the_end_marker_are_reported() {
        let bytes = encode(300, true);
        let mut twice = bytes.clone();
        twice.extend_from_slice(&bytes);
        assert_eq!(errors(&twice), [TraceError::TrailingBytes { offset: bytes.len() }]);
        assert_eq!(errors(&bytes), []);
    }

    /// Issue 16, finding 6: records with a valid CRC are cross-checked.
    #[test]
    fn valid_records_are_cross_checked() {
        // The end marker's counts.
        let mut v = ticks_then_end(300, &[]);
        if let Some(Record::End { records, .. }) = v.last_mut() {
            *records += 1;
        }
        assert!(inconsistent(&encode_records(&v)).contains("record count"));
        let mut v = ticks_then_end(300, &[]);
        if let Some(Record::End { ticks, .. }) = v.last_mut() {
            *ticks -= 1;
        }
        assert!(inconsistent(&encode_records(&v)).contains("tick count"));

        // Sync markers: the second (before record 256) deleted, or the first duplicated.
        let bytes = encode(300, true);
        let sync = 2 + 12 + 4;
        let second = HEADER_BYTES + sync + 256 * MAX_RECORD_BYTES;
        assert_eq!(bytes[second], TAG_SYNC);
        let mut deleted = bytes.clone();
        deleted.drain(second..second + sync);
        assert!(inconsistent(&deleted).contains("missing"));
        let mut duplicated = bytes.clone();
        let first = bytes[HEADER_BYTES..HEADER_BYTES + sync].to_vec();
        duplicated.splice(HEADER_BYTES..HEADER_BYTES, first);
        assert!(inconsistent(&duplicated).contains("none is due"));
        // A sync marker resealed with another count.
        let mut recount = bytes.clone();
        recount[second + 10..second + 14].copy_from_slice(&255u32.to_le_bytes());
        let crc = CRC32.checksum(&recount[second..second + 14]);
        recount[second + 14..second + 18].copy_from_slice(&crc.to_le_bytes());
        assert!(inconsistent(&recount).contains("count"));

        // Mode records: one that changes nothing, one for a later tick, two in a row, and
        // one whose tick is in another mode.
        let explore = Record::Mode { tick: 11, mode: Mode::Explore };
        assert!(
            inconsistent(&encode_records(&ticks_then_end(20, &[(10, explore)])))
                .contains("nothing")
        );
        let later = Record::Mode { tick: 15, mode: Mode::Rest };
        assert!(
            inconsistent(&encode_records(&ticks_then_end(20, &[(10, later)]))).contains("next")
        );
        let rest = Record::Mode { tick: 11, mode: Mode::Rest };
        let v = ticks_then_end(20, &[(10, rest), (10, rest)]);
        assert!(inconsistent(&encode_records(&v)).contains("two mode records"));
        assert!(
            inconsistent(&encode_records(&ticks_then_end(20, &[(10, rest)]))).contains("announced")
        );

        // Requests: for another tick, or repeated.
        let request = Record::Request { tick: 10, request: Request::Rest };
        let v = ticks_then_end(20, &[(10, request)]);
        assert_eq!(errors(&encode_records(&v)), []);
        let v = ticks_then_end(20, &[(10, request), (10, request)]);
        assert!(inconsistent(&encode_records(&v)).contains("repeated"));
        let v = ticks_then_end(20, &[(12, request)]);
        assert!(inconsistent(&encode_records(&v)).contains("another tick"));

        // A mode change the mode record announces is accepted.
        let mut v = ticks_then_end(20, &[(10, rest)]);
        for r in v.iter_mut().skip(11) {
            if let Record::Tick(t) = r {
                t.mode = Mode::Rest;
            }
        }
        assert_eq!(errors(&encode_records(&v)), []);
    }

    #[test]
    fn corruption_is_located_and_reading_resumes_at_the_next_sync() {
        let mut bytes = encode(1000, true);
        // Damage one byte of record 300 (it follows the sync marker before record 256).
        let record_300 = HEADER_BYTES + 2 * (2 + 12 + 4) + 300 * MAX_RECORD_BYTES;
        bytes[record_300 + 5] ^= 0x40;
        let (_, reader) = TraceReader::new(&bytes).unwrap();
        let records: Vec<_> = reader.collect();
        let errors: Vec<_> = records.iter().filter_map(|r| r.err()).collect();
        assert_eq!(errors, [TraceError::Corrupt { offset: record_300 }]);
        // Records 300..512 are lost (up to the sync before record 512); the rest is intact.
        let ticks: Vec<u32> = records
            .iter()
            .filter_map(|r| match r {
                Ok(Record::Tick(t)) => Some(t.frame.seq),
                _ => None,
            })
            .collect();
        assert_eq!(ticks.len(), 1000 - (512 - 300));
        assert_eq!(ticks[299], 299);
        assert_eq!(ticks[300], 512);
        assert!(matches!(records.last(), Some(Ok(Record::End { .. }))));
    }

    /// The records of `bytes` read the way a firmware reads a file: through a buffer of `cap`
    /// bytes, refilled from the file as the reader consumes it.
    fn read_in_pieces(bytes: &[u8], cap: usize) -> Vec<Result<Record, TraceError>> {
        let (_, reader) = TraceReader::new(&bytes[..HEADER_BYTES.min(bytes.len())]).unwrap();
        let mut cursor = reader.cursor();
        let mut out = Vec::new();
        loop {
            let start = cursor.offset();
            let end = (start + cap).min(bytes.len());
            let last = end == bytes.len();
            let mut reader = TraceReader::resume(&cursor, &bytes[start..end], last);
            let before = out.len();
            out.extend(reader.by_ref());
            cursor = reader.cursor();
            if cursor.is_done() || last {
                assert!(cursor.is_done() || out.last().is_some_and(|r| r.is_err()));
                return out;
            }
            // A window that is not the last always gives progress.
            assert!(out.len() > before || cursor.offset() > start, "no progress at {start}");
        }
    }

    fn whole(bytes: &[u8]) -> Vec<Result<Record, TraceError>> {
        TraceReader::new(bytes).unwrap().1.collect()
    }

    /// Read in pieces of any size (a record and more), a trace gives the records and errors,
    /// offsets included, that it gives read whole: intact, damaged, cut, incomplete, with
    /// bytes after its end.
    #[test]
    fn a_trace_read_in_pieces_reads_as_a_whole() {
        let intact = encode(700, true);
        let record_300 = HEADER_BYTES + 2 * SYNC_RECORD_BYTES + 300 * MAX_RECORD_BYTES;
        let mut corrupt = intact.clone();
        corrupt[record_300 + 5] ^= 0x40;
        // Damage right before a sync marker too, so that the resynchronisation scans across
        // window boundaries.
        let sync_512 = HEADER_BYTES + 2 * SYNC_RECORD_BYTES + 512 * MAX_RECORD_BYTES;
        corrupt[sync_512 - 3] ^= 1;
        let mut trailing = intact.clone();
        trailing.extend_from_slice(&[0, 1, 2]);
        let cut = &intact[..intact.len() - 7];
        let incomplete = encode(400, false);
        for bytes in [&intact[..], &corrupt, &trailing, cut, &incomplete] {
            let expected = whole(bytes);
            for cap in [MAX_RECORD_BYTES, MAX_RECORD_BYTES + 1, 61, 100, 257, 4096, 1 << 20] {
                assert_eq!(read_in_pieces(bytes, cap), expected, "cap {cap}");
            }
        }
        assert_eq!(whole(&intact).len(), 701);
    }

    #[test]
    fn small_buffers_are_refused_without_writing() {
        let mut enc = TraceEncoder::new();
        let mut small = [0u8; 10];
        assert_eq!(enc.header(&header(), &mut small), Err(BufferTooSmall { needed: HEADER_BYTES }));
        assert!(enc.record(&tick(0), &mut small).is_err());
        assert_eq!(enc.records(), 0);
        assert_eq!(small, [0u8; 10]);
    }

    proptest::proptest! {
        /// Any bytes after a valid header: the reader never panics and always terminates.
        #[test]
        fn arbitrary_bytes_never_panic(tail in proptest::collection::vec(proptest::num::u8::ANY, 0..2000)) {
            let mut bytes = encode(0, false);
            bytes.extend_from_slice(&tail);
            let (_, reader) = TraceReader::new(&bytes).unwrap();
            let n = reader.take(10_000).count();
            proptest::prop_assert!(n <= 2001);
        }

        /// A trace with any byte flipped reads the same in pieces of any size as whole.
        #[test]
        fn pieces_read_as_the_whole(at in HEADER_BYTES..(HEADER_BYTES + 40 * MAX_RECORD_BYTES), bit in 0u8..8, cap in MAX_RECORD_BYTES..300) {
            let mut bytes = encode(40, true);
            bytes[at] ^= 1 << bit;
            proptest::prop_assert_eq!(read_in_pieces(&bytes, cap), whole(&bytes));
        }

        /// Flipping any byte of a trace is detected (as a header or record error).
        #[test]
        fn any_flip_is_detected(at in 0usize..(HEADER_BYTES + 40 * MAX_RECORD_BYTES), bit in 0u8..8) {
            let mut bytes = encode(40, true);
            bytes[at] ^= 1 << bit;
            match TraceReader::new(&bytes) {
                Err(_) => {}
                Ok((_, reader)) => {
                    let all: Vec<_> = reader.collect();
                    proptest::prop_assert!(all.iter().any(|r| r.is_err()) || all.len() < 41);
                }
            }
        }
    }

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
        assert_ne!(commands_digest(&f.activation), commands_digest(&g.activation));
    }
}
