//! The serial link of processor-in-the-loop runs: the host simulates the body, the controller
//! runs on a microcontroller (the Cortex-M4F image `rollover-m4f-pil` under QEMU, or a board
//! behind a USB-serial adapter), and every 20 ms tick crosses a byte stream twice: a sensor
//! frame to the target, the commands back. Both ends use this module (`no_std`, no
//! allocation, no panics), so there is one encoder and one decoder of each message.
//!
//! ## Frames
//! ```text
//! line:  0x00 | COBS(body) | 0x00
//! body:  version u8 | kind u8 | seq u32 | payload (fixed length per kind) | crc32 u32
//! ```
//! Integers and f32 bits are little-endian; the CRC is CRC-32/ISO-HDLC (the trace's) over
//! version, kind, seq and payload. COBS (Cheshire & Baker, 1999) removes every 0x00 from the
//! body, so 0x00 only ever delimits frames: after garbage or a lost byte the receiver is back
//! in step at the next 0x00. Each frame starts with a delimiter as well as ending with one, so
//! garbage before a frame ends as a chunk of its own and costs no good frame. (COBS is written
//! here: no `no_std` COBS crate is among the workspace's dependencies, and the codec is 40
//! lines.)
//!
//! `seq` numbers the host's messages (+1 per new message, from 1); a reply carries the seq of
//! the message it answers. A message sent again (the host's retry after a lost or corrupt
//! reply) keeps its seq, and the target answers it from its copy of the last reply without
//! acting twice: a tick is never run twice for one frame.
//!
//! ## Messages
//! Host to target ([`HostMessage`]):
//!
//! | kind | message | payload bytes | payload |
//! |---|---|---|---|
//! | `H` | hello | 132 | a trace header ([`rollover_core::trace`]): muscles, source, the whole [`ControllerConfig`](rollover_core::ControllerConfig) |
//! | `S` | sensor | 24 | frame seq u32, time_us u64, gravity x, y, z (3 f32, any unit) |
//! | `R` | request | 11 | kind u8 (0 explore, 1 consolidate, 2 rest, 3 execute), labels len u8, labels 9 x u8 |
//! | `Q` | query | 0 | (asks for [`Learned`]) |
//! | `B` | bye | 0 | (the target answers, then stops) |
//!
//! Target to host ([`TargetMessage`]; every reply ends with the target's [`LinkStats`], 16 bytes):
//!
//! | kind | message | payload bytes | payload |
//! |---|---|---|---|
//! | `h` | hello ack | 19 | status i8, muscles u16, link stats |
//! | `c` | commands | 611 | frame seq u32, status i8, mode u8, flags u8 (bit 0: consolidation done), theta bits u32 (`u32::MAX`: none), 146 x f32 commands, link stats |
//! | `r` | request ack | 22 | status i8, refusal 4 x u8 ([`RequestError`], 0 = accepted), mode u8, link stats |
//! | `l` | learned | 339 | ticks u64, mode u8, consolidation done u8, fault counters 7 x u32, [`LearningDigest`] (3 x u32, 3 x u64), states (n u8, 6 x (label u8, peak, lower, upper, weight f32)), primitives (n u8, 12 x (from u8, to u8, kept u16)), executor steps (n u8, 8 x (step, from, to, outcome u8, wait u32, play u32)), link stats |
//! | `b` | bye ack | 16 | link stats |
//! | `n` | nack | 17 | error code u8 ([`FrameError::code`]), link stats (a frame the target could not decode) |
//!
//! `status` is a [`Status`] code: 0, a fault (1 to 7, the safe command was sent) or an error
//! of the call (negative: no controller yet, a refused configuration or request).
//!
//! ## What a damaged line costs
//! A changed data byte is always caught (CRC-32 detects every error burst up to 32 bits); a
//! changed COBS code byte moves the zeros it stands for, which the fixed length per kind or
//! the CRC catches (a CRC-32 collision, 2^-32, is the only miss); a lost or inserted byte
//! changes the length. Each damaged chunk costs the frames it touches (one, or two when a
//! delimiter between them was hit) and is counted ([`DecodeCounters`]).

use crate::{FirmwareController, MUSCLES, Status};
use core::marker::PhantomData;
use crc::{CRC_32_ISO_HDLC, Crc};
use rollover_core::bytes::{ByteReader, ByteWriter};
use rollover_core::command::ParamError;
use rollover_core::config::{MAX_CHAIN_STEPS, MAX_PRIMITIVES, MAX_STATES};
use rollover_core::consolidate::ConsolidationError;
use rollover_core::controller::{Chain, Request, RequestError};
use rollover_core::digest::{LearningDigest, learning_digest};
use rollover_core::executor::{ExecError, StepOutcome, StepReport};
use rollover_core::fisher::FisherError;
use rollover_core::states::StableState;
use rollover_core::trace::{BufferTooSmall, HEADER_BYTES, TraceEncoder, TraceHeader, TraceReader};
use rollover_core::{CommandFrame, Fault, Mode, SensorFrame};

static CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Protocol version: the first byte of every body. A frame of another version is rejected
/// ([`FrameError::Version`]), never guessed at. 2: the hello carries a version-4 trace header
/// (the primitives' length and representative, 132 bytes; version 1 had 129).
pub const VERSION: u8 = 2;
/// The frame delimiter; COBS keeps it out of every body.
pub const DELIMITER: u8 = 0x00;
/// Bytes of version, kind and seq.
const HEAD_BYTES: usize = 1 + 1 + 4;
/// Bytes of the CRC.
const CRC_BYTES: usize = 4;
/// Bytes of [`LinkStats`] on the wire.
const STATS_BYTES: usize = 16;
/// The `theta` of a rejected frame.
const THETA_NONE: u32 = u32::MAX;

const SENSOR_PAYLOAD: usize = 4 + 8 + 3 * 4;
const REQUEST_PAYLOAD: usize = 1 + 1 + (MAX_CHAIN_STEPS + 1);
const HELLO_ACK_PAYLOAD: usize = 1 + 2 + STATS_BYTES;
const TICK_PAYLOAD: usize = 4 + 1 + 1 + 1 + 4 + 4 * MUSCLES + STATS_BYTES;
const REQUEST_ACK_PAYLOAD: usize = 1 + 4 + 1 + STATS_BYTES;
const STATE_BYTES: usize = 1 + 4 * 4;
const PRIMITIVE_BYTES: usize = 1 + 1 + 2;
const STEP_BYTES: usize = 4 + 4 + 4;
const LEARNED_PAYLOAD: usize = 8
    + 1
    + 1
    + 4 * Fault::COUNT
    + (3 * 4 + 3 * 8)
    + (1 + MAX_STATES * STATE_BYTES)
    + (1 + MAX_PRIMITIVES * PRIMITIVE_BYTES)
    + (1 + MAX_CHAIN_STEPS * STEP_BYTES)
    + STATS_BYTES;
const NACK_PAYLOAD: usize = 1 + STATS_BYTES;

/// Largest payload of any kind (the commands).
const MAX_PAYLOAD_BYTES: usize = TICK_PAYLOAD;
const _: () = assert!(
    TICK_PAYLOAD >= LEARNED_PAYLOAD
        && TICK_PAYLOAD >= HEADER_BYTES
        && TICK_PAYLOAD >= SENSOR_PAYLOAD
);
/// Largest body (head, payload, CRC) before COBS.
const MAX_BODY_BYTES: usize = HEAD_BYTES + MAX_PAYLOAD_BYTES + CRC_BYTES;
/// Largest COBS encoding of a body: one code byte per started 254 bytes.
pub const MAX_ENCODED_BODY_BYTES: usize = MAX_BODY_BYTES + MAX_BODY_BYTES / 254 + 1;
/// Largest frame on the line, both delimiters included: the room [`encode`] needs.
pub const MAX_FRAME_BYTES: usize = MAX_ENCODED_BODY_BYTES + 2;

/// What a frame carries (the body's second byte).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Host: the configuration; the target (re)builds its controller.
    Hello = b'H',
    /// Host: one sensor frame; the target ticks.
    Sensor = b'S',
    /// Host: a [`Request`] for the controller.
    Request = b'R',
    /// Host: asks for what the controller has learned.
    Query = b'Q',
    /// Host: the run is over; the target answers and stops.
    Bye = b'B',
    /// Target: the answer to a hello.
    HelloAck = b'h',
    /// Target: the commands of a tick.
    Commands = b'c',
    /// Target: the answer to a request.
    RequestAck = b'r',
    /// Target: the answer to a query.
    Learned = b'l',
    /// Target: the answer to a bye.
    ByeAck = b'b',
    /// Target: a frame arrived that could not be decoded (the host may send again at once).
    Nack = b'n',
}

impl Kind {
    /// The kind with this code (`kind as u8`).
    pub const fn from_code(code: u8) -> Option<Kind> {
        Some(match code {
            b'H' => Kind::Hello,
            b'S' => Kind::Sensor,
            b'R' => Kind::Request,
            b'Q' => Kind::Query,
            b'B' => Kind::Bye,
            b'h' => Kind::HelloAck,
            b'c' => Kind::Commands,
            b'r' => Kind::RequestAck,
            b'l' => Kind::Learned,
            b'b' => Kind::ByeAck,
            b'n' => Kind::Nack,
            _ => return None,
        })
    }

    /// The payload length of this kind, in bytes (every kind has one fixed length).
    pub const fn payload_bytes(self) -> usize {
        match self {
            Kind::Hello => HEADER_BYTES,
            Kind::Sensor => SENSOR_PAYLOAD,
            Kind::Request => REQUEST_PAYLOAD,
            Kind::Query | Kind::Bye => 0,
            Kind::HelloAck => HELLO_ACK_PAYLOAD,
            Kind::Commands => TICK_PAYLOAD,
            Kind::RequestAck => REQUEST_ACK_PAYLOAD,
            Kind::Learned => LEARNED_PAYLOAD,
            Kind::ByeAck => STATS_BYTES,
            Kind::Nack => NACK_PAYLOAD,
        }
    }
}

/// Why a chunk between two delimiters was not a frame. The decoder counts each kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// More than [`MAX_ENCODED_BODY_BYTES`] bytes without a delimiter (the rest, up to the
    /// next delimiter, is discarded too).
    Overlong,
    /// Not a valid COBS encoding (a code byte points past the end).
    Cobs,
    /// Shorter than a head and a CRC (or a payload read past its end, which only a reader
    /// that disagreed with its kind's fixed length could do).
    Short,
    /// The CRC does not match: the bytes were damaged.
    Checksum,
    /// A sound frame of another protocol version.
    Version(u8),
    /// A sound frame of an unknown kind, or of a kind this end does not receive.
    Kind(u8),
    /// A sound frame whose payload has the wrong length for its kind.
    Length {
        /// The kind.
        kind: Kind,
        /// The payload's length, bytes.
        bytes: usize,
    },
    /// A sound frame with an impossible field value (the name of the field).
    Field(&'static str),
}

impl FrameError {
    /// Number of kinds (the length of [`DecodeCounters::errors`]).
    pub const COUNT: usize = 8;

    /// A stable code, 0 to [`COUNT`](Self::COUNT) - 1 (the index in [`DecodeCounters::errors`]
    /// and the nack's error byte).
    pub const fn code(self) -> u8 {
        match self {
            FrameError::Overlong => 0,
            FrameError::Cobs => 1,
            FrameError::Short => 2,
            FrameError::Checksum => 3,
            FrameError::Version(_) => 4,
            FrameError::Kind(_) => 5,
            FrameError::Length { .. } => 6,
            FrameError::Field(_) => 7,
        }
    }
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Overlong => {
                write!(f, "more than {MAX_ENCODED_BODY_BYTES} bytes without a delimiter")
            }
            Self::Cobs => f.write_str("not a COBS encoding"),
            Self::Short => f.write_str("shorter than a frame's head and CRC"),
            Self::Checksum => f.write_str("CRC mismatch"),
            Self::Version(v) => write!(f, "protocol version {v}, expected {VERSION}"),
            Self::Kind(k) => write!(f, "unexpected message kind 0x{k:02x}"),
            Self::Length { kind, bytes } => {
                write!(f, "{kind:?} payload of {bytes} bytes, expected {}", kind.payload_bytes())
            }
            Self::Field(name) => write!(f, "invalid field {name}"),
        }
    }
}

impl core::error::Error for FrameError {}

/// The link as one end has seen it so far, sent with every reply so that the host knows what
/// the target received. Counts wrap at 2^32.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames decoded.
    pub frames: u32,
    /// Chunks rejected (every [`FrameError`]).
    pub bad_frames: u32,
    /// Bytes discarded with them (delimiters not counted).
    pub discarded_bytes: u32,
    /// Messages answered again from the copy of the last reply (the other end's retries).
    pub resent: u32,
}

/// What a [`Decoder`] has seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecodeCounters {
    /// Frames decoded.
    pub frames: u32,
    /// Rejected chunks per [`FrameError::code`].
    pub errors: [u32; FrameError::COUNT],
    /// Bytes of rejected chunks (delimiters not counted).
    pub discarded_bytes: u32,
}

impl DecodeCounters {
    /// Rejected chunks of every kind.
    pub fn bad_frames(&self) -> u32 {
        self.errors.iter().fold(0u32, |a, &n| a.wrapping_add(n))
    }

    /// The [`LinkStats`] of these counters, with `resent` replies.
    pub fn stats(&self, resent: u32) -> LinkStats {
        LinkStats {
            frames: self.frames,
            bad_frames: self.bad_frames(),
            discarded_bytes: self.discarded_bytes,
            resent,
        }
    }
}

/// One decoded frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame<M> {
    /// The host message's sequence number (a reply: of the message it answers).
    pub seq: u32,
    /// The message.
    pub message: M,
}

/// A message of one direction: how its payload is written and read.
pub trait Message: Sized {
    /// The kind of this message.
    fn kind(&self) -> Kind;
    /// Writes the payload, [`Kind::payload_bytes`] of [`kind`](Self::kind) long; `None` when
    /// `w` has no room for it.
    fn write_payload(&self, w: &mut ByteWriter<'_>) -> Option<()>;
    /// Reads a payload of `kind` (its length already checked); [`FrameError::Kind`] for a
    /// kind of the other direction.
    fn parse(kind: Kind, payload: &[u8]) -> Result<Self, FrameError>;
}

/// What the host sends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HostMessage {
    /// The controller's configuration (and muscle count) as a trace header: the target
    /// builds its controller from it, so that it is the host's.
    Hello(TraceHeader),
    /// The sensor frame of a tick.
    Sensor(SensorFrame),
    /// A request, applied before the next tick.
    Request(Request),
    /// Asks for [`Learned`].
    Query,
    /// The run is over.
    Bye,
}

/// What the target sends.
// The commands are most of every reply's bytes, and without a heap there is nothing to box
// them into: a message lives once, on the stack.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TargetMessage {
    /// The answer to a hello.
    HelloAck(HelloAck),
    /// The commands of a tick.
    Commands(TickReply),
    /// The answer to a request.
    RequestAck(RequestAck),
    /// The answer to a query.
    Learned(Learned),
    /// The answer to a bye.
    ByeAck(LinkStats),
    /// A frame could not be decoded.
    Nack(Nack),
}

/// The answer to a hello.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HelloAck {
    /// [`Status::Ok`], or why the controller was not built ([`Status::ErrConfig`]: the
    /// configuration or the muscle count was refused).
    pub status: Status,
    /// Muscles of the target's controller.
    pub muscles: u16,
    /// The target's link counters.
    pub link: LinkStats,
}

/// The outcome of one tick: what a [`Controller`](rollover_core::Controller) tick gives the
/// host, bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReply {
    /// [`Status::Ok`], a fault (`output` is the safe command, `output.fault` says which), or
    /// [`Status::ErrNotInitialized`] (no hello yet; `output` is the safe command).
    pub status: Status,
    /// The commands, answering `output.seq` (the sensor frame's seq).
    pub output: CommandFrame<MUSCLES>,
    /// theta after the tick, radians in [0, 2 pi), or `None` when the frame was rejected.
    pub theta: Option<f32>,
    /// The mode after the tick.
    pub mode: Mode,
    /// Whether the last consolidation is done (`Consolidation::is_done`).
    pub consolidated: bool,
    /// The target's link counters.
    pub link: LinkStats,
}

impl TickReply {
    /// The reply of a tick that ran on `controller`: `fault` and `activation` are what
    /// `Controller::tick_into` gave.
    pub fn of(
        controller: &FirmwareController,
        seq: u32,
        fault: Option<Fault>,
        activation: &[f32; MUSCLES],
        link: LinkStats,
    ) -> Self {
        Self {
            status: Status::from_fault(fault),
            output: CommandFrame { seq, activation: *activation, fault },
            theta: controller.theta(),
            mode: controller.mode(),
            consolidated: controller.consolidation().is_done(),
            link,
        }
    }
}

/// The answer to a request.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RequestAck {
    /// [`Status::Ok`], [`Status::ErrRequest`] (`refused` says why) or
    /// [`Status::ErrNotInitialized`].
    pub status: Status,
    /// Why the controller refused the request.
    pub refused: Option<RequestError>,
    /// The mode after the request.
    pub mode: Mode,
    /// The target's link counters.
    pub link: LinkStats,
}

/// A frame the target could not decode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Nack {
    /// [`FrameError::code`] of the damage.
    pub error: u8,
    /// The target's link counters.
    pub link: LinkStats,
}

/// A primitive of the library, as the host needs it to plan a chain.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PrimitiveSummary {
    /// Label of the start state (0 = A).
    pub from: u8,
    /// Label of the target state.
    pub to: u8,
    /// Muscles the primitive drives.
    pub kept: u16,
}

const NO_STATE: StableState =
    StableState { label: 0, peak_rad: 0.0, lower_rad: 0.0, upper_rad: 0.0, weight: 0.0 };

/// What the controller has learned and done: the answer to a query, for the host's summary
/// and its choice of a chain to play.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Learned {
    /// Ticks run since the hello.
    pub ticks: u64,
    /// The current mode.
    pub mode: Mode,
    /// Whether the last consolidation is done.
    pub consolidated: bool,
    /// Rejected frames per [`Fault`] kind (code order).
    pub faults: [u32; Fault::COUNT],
    /// Counts and digests of the states, the memory and the library (bit-exact comparisons).
    pub digest: LearningDigest,
    states: [StableState; MAX_STATES],
    n_states: u8,
    primitives: [PrimitiveSummary; MAX_PRIMITIVES],
    n_primitives: u8,
    steps: [StepReport; MAX_CHAIN_STEPS],
    n_steps: u8,
    /// The target's link counters.
    pub link: LinkStats,
}

impl Learned {
    /// What `controller` has learned.
    pub fn of(controller: &FirmwareController, link: LinkStats) -> Self {
        let mut states = [NO_STATE; MAX_STATES];
        let learned = controller.states().states();
        states.iter_mut().zip(learned).for_each(|(d, s)| *d = *s);
        let mut primitives = [PrimitiveSummary::default(); MAX_PRIMITIVES];
        let library = controller.consolidation().library().as_slice();
        primitives.iter_mut().zip(library).for_each(|(d, p)| {
            *d = PrimitiveSummary { from: p.from, to: p.to, kept: p.kept() as u16 };
        });
        let mut steps = [StepReport::NOT_RUN; MAX_CHAIN_STEPS];
        let reports = controller.executor().reports();
        steps.iter_mut().zip(reports).for_each(|(d, s)| *d = *s);
        Self {
            ticks: controller.ticks(),
            mode: controller.mode(),
            consolidated: controller.consolidation().is_done(),
            faults: *controller.faults().as_array(),
            digest: learning_digest(controller),
            states,
            n_states: learned.len().min(MAX_STATES) as u8,
            primitives,
            n_primitives: library.len().min(MAX_PRIMITIVES) as u8,
            steps,
            n_steps: reports.len().min(MAX_CHAIN_STEPS) as u8,
            link,
        }
    }

    /// The stable states, in theta order.
    pub fn states(&self) -> &[StableState] {
        self.states.get(..self.n_states as usize).unwrap_or(&[])
    }

    /// The library of the last consolidation.
    pub fn primitives(&self) -> &[PrimitiveSummary] {
        self.primitives.get(..self.n_primitives as usize).unwrap_or(&[])
    }

    /// The executor's step reports of the last chain.
    pub fn steps(&self) -> &[StepReport] {
        self.steps.get(..self.n_steps as usize).unwrap_or(&[])
    }
}

/// Encodes `message` with sequence number `seq` into `out` as a whole frame (both
/// delimiters); returns its length, at most [`MAX_FRAME_BYTES`]. `Err` when `out` is shorter
/// than the frame, or (which the tests rule out for every kind) when the message's payload
/// is not its kind's length: nothing is sent padded or cut.
pub fn encode<M: Message>(seq: u32, message: &M, out: &mut [u8]) -> Result<usize, BufferTooSmall> {
    let kind = message.kind();
    let body_len = HEAD_BYTES + kind.payload_bytes() + CRC_BYTES;
    let needed = body_len + body_len / 254 + 1 + 2;
    let mut body = [0u8; MAX_BODY_BYTES];
    let mut w = ByteWriter::new(body.get_mut(..body_len).ok_or(BufferTooSmall { needed })?);
    write_body(seq, message, &mut w).ok_or(BufferTooSmall { needed })?;
    if w.pos() != body_len {
        return Err(BufferTooSmall { needed });
    }
    let body = w.written();
    let out = out.get_mut(..needed).ok_or(BufferTooSmall { needed })?;
    let (first, rest) = out.split_first_mut().ok_or(BufferTooSmall { needed })?;
    *first = DELIMITER;
    let n = cobs_encode(body, rest);
    let last = rest.get_mut(n).ok_or(BufferTooSmall { needed })?;
    *last = DELIMITER;
    Ok(n + 2)
}

/// Head, payload and CRC of a frame's body.
fn write_body<M: Message>(seq: u32, message: &M, w: &mut ByteWriter<'_>) -> Option<()> {
    w.put(&[VERSION, message.kind() as u8])?;
    w.put(&seq.to_le_bytes())?;
    message.write_payload(w)?;
    let crc = CRC32.checksum(w.written());
    w.put(&crc.to_le_bytes())
}

/// COBS-encodes `src` into `dst` (at least `src.len() + src.len() / 254 + 1` bytes); returns
/// the encoded length. No output byte is 0.
fn cobs_encode(src: &[u8], dst: &mut [u8]) -> usize {
    let mut code_at = 0;
    let mut write = 1;
    let mut code = 1u8;
    for &b in src {
        if b != 0 {
            if let Some(d) = dst.get_mut(write) {
                *d = b;
            }
            write += 1;
            code += 1;
        }
        if b == 0 || code == 0xFF {
            if let Some(d) = dst.get_mut(code_at) {
                *d = code;
            }
            code_at = write;
            write += 1;
            code = 1;
        }
    }
    if let Some(d) = dst.get_mut(code_at) {
        *d = code;
    }
    write.min(dst.len())
}

/// Decodes the COBS chunk `buf` (no 0 in it) in place; returns the decoded length, or `None`
/// when a code byte points past the end.
fn cobs_decode_in_place(buf: &mut [u8]) -> Option<usize> {
    let (mut read, mut write) = (0, 0);
    while read < buf.len() {
        let code = *buf.get(read)?;
        read += 1;
        for _ in 1..code {
            let b = *buf.get(read)?;
            *buf.get_mut(write)? = b;
            read += 1;
            write += 1;
        }
        // A group shorter than 254 data bytes stood for a 0, except at the very end.
        if code != 0xFF && read < buf.len() {
            *buf.get_mut(write)? = 0;
            write += 1;
        }
    }
    Some(write)
}

/// A streaming decoder of one direction's frames: push every received byte; a complete
/// frame or the reason a chunk was rejected comes out at its closing delimiter. Never
/// panics, whatever the bytes; resynchronises at the next delimiter.
#[derive(Clone, Debug)]
pub struct Decoder<M> {
    buf: [u8; MAX_ENCODED_BODY_BYTES],
    len: usize,
    /// The chunk grew too long; bytes are dropped up to the next delimiter.
    overlong: bool,
    counters: DecodeCounters,
    message: PhantomData<M>,
}

impl<M: Message> Default for Decoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: Message> Decoder<M> {
    /// A decoder waiting for a delimiter-started or plain chunk.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_ENCODED_BODY_BYTES],
            len: 0,
            overlong: false,
            counters: DecodeCounters {
                frames: 0,
                errors: [0; FrameError::COUNT],
                discarded_bytes: 0,
            },
            message: PhantomData,
        }
    }

    /// What has been decoded and rejected so far.
    pub fn counters(&self) -> &DecodeCounters {
        &self.counters
    }

    /// Takes one byte: `Some` when it closed a chunk (a frame, or why the chunk was
    /// rejected; it is counted either way), else `None`. An empty chunk (two delimiters in a
    /// row) is no frame and no error.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame<M>, FrameError>> {
        if byte != DELIMITER {
            if self.overlong {
                self.discard(1);
                return None;
            }
            if let Some(slot) = self.buf.get_mut(self.len) {
                *slot = byte;
                self.len += 1;
                return None;
            }
            self.overlong = true;
            self.discard(self.len + 1);
            self.len = 0;
            return Some(Err(self.reject(FrameError::Overlong)));
        }
        if self.overlong {
            self.overlong = false;
            return None;
        }
        let len = core::mem::take(&mut self.len);
        if len == 0 {
            return None;
        }
        let result = self.frame(len);
        match result {
            Ok(_) => self.counters.frames = self.counters.frames.wrapping_add(1),
            Err(e) => {
                self.discard(len);
                self.reject(e);
            }
        }
        Some(result)
    }

    fn discard(&mut self, bytes: usize) {
        self.counters.discarded_bytes = self.counters.discarded_bytes.wrapping_add(bytes as u32);
    }

    fn reject(&mut self, e: FrameError) -> FrameError {
        if let Some(n) = self.counters.errors.get_mut(e.code() as usize) {
            *n = n.wrapping_add(1);
        }
        e
    }

    /// Decodes the chunk of `len` bytes.
    fn frame(&mut self, len: usize) -> Result<Frame<M>, FrameError> {
        let chunk = self.buf.get_mut(..len).ok_or(FrameError::Overlong)?;
        let n = cobs_decode_in_place(chunk).ok_or(FrameError::Cobs)?;
        let body = chunk.get(..n).ok_or(FrameError::Cobs)?;
        if n < HEAD_BYTES + CRC_BYTES {
            return Err(FrameError::Short);
        }
        let (data, crc) = body.split_at(n - CRC_BYTES);
        let crc = ByteReader::at(crc, 0).u32().ok_or(FrameError::Short)?;
        if CRC32.checksum(data) != crc {
            return Err(FrameError::Checksum);
        }
        let mut r = ByteReader::at(data, 0);
        let [version, code] = r.take::<2>().ok_or(FrameError::Short)?;
        if version != VERSION {
            return Err(FrameError::Version(version));
        }
        let kind = Kind::from_code(code).ok_or(FrameError::Kind(code))?;
        let seq = r.u32().ok_or(FrameError::Short)?;
        let payload = data.get(HEAD_BYTES..).ok_or(FrameError::Short)?;
        if payload.len() != kind.payload_bytes() {
            return Err(FrameError::Length { kind, bytes: payload.len() });
        }
        Ok(Frame { seq, message: M::parse(kind, payload)? })
    }
}

impl Message for HostMessage {
    fn kind(&self) -> Kind {
        match self {
            HostMessage::Hello(_) => Kind::Hello,
            HostMessage::Sensor(_) => Kind::Sensor,
            HostMessage::Request(_) => Kind::Request,
            HostMessage::Query => Kind::Query,
            HostMessage::Bye => Kind::Bye,
        }
    }

    fn write_payload(&self, w: &mut ByteWriter<'_>) -> Option<()> {
        match self {
            HostMessage::Hello(header) => {
                let mut bytes = [0u8; HEADER_BYTES];
                TraceEncoder::new().header(header, &mut bytes).ok()?;
                w.put(&bytes)
            }
            HostMessage::Sensor(frame) => {
                w.put(&frame.seq.to_le_bytes())?;
                w.put(&frame.time_us.to_le_bytes())?;
                frame.gravity_head.iter().try_for_each(|g| put_f32(w, *g))
            }
            HostMessage::Request(request) => {
                let (kind, labels) = match request {
                    Request::Explore => (0, &[][..]),
                    Request::Consolidate => (1, &[][..]),
                    Request::Rest => (2, &[][..]),
                    Request::Execute(chain) => (3, chain.labels()),
                };
                w.put(&[kind, labels.len() as u8])?;
                let mut padded = [0u8; MAX_CHAIN_STEPS + 1];
                padded.iter_mut().zip(labels).for_each(|(d, s)| *d = *s);
                w.put(&padded)
            }
            HostMessage::Query | HostMessage::Bye => Some(()),
        }
    }

    fn parse(kind: Kind, payload: &[u8]) -> Result<Self, FrameError> {
        let mut r = ByteReader::at(payload, 0);
        Ok(match kind {
            Kind::Hello => {
                let (header, _) =
                    TraceReader::new(payload).map_err(|_| FrameError::Field("hello header"))?;
                HostMessage::Hello(header)
            }
            Kind::Sensor => HostMessage::Sensor(SensorFrame {
                seq: r.u32().ok_or(SHORT)?,
                time_us: r.u64().ok_or(SHORT)?,
                gravity_head: [f32_of(&mut r)?, f32_of(&mut r)?, f32_of(&mut r)?],
            }),
            Kind::Request => {
                let [kind, len] = r.take::<2>().ok_or(SHORT)?;
                let len = len as usize;
                let labels = payload.get(2..2 + len).ok_or(FrameError::Field("request labels"))?;
                HostMessage::Request(match kind {
                    0 => Request::Explore,
                    1 => Request::Consolidate,
                    2 => Request::Rest,
                    3 => Request::Execute(
                        Chain::new(labels).ok_or(FrameError::Field("request chain"))?,
                    ),
                    _ => return Err(FrameError::Field("request kind")),
                })
            }
            Kind::Query => HostMessage::Query,
            Kind::Bye => HostMessage::Bye,
            _ => return Err(FrameError::Kind(kind as u8)),
        })
    }
}

impl Message for TargetMessage {
    fn kind(&self) -> Kind {
        match self {
            TargetMessage::HelloAck(_) => Kind::HelloAck,
            TargetMessage::Commands(_) => Kind::Commands,
            TargetMessage::RequestAck(_) => Kind::RequestAck,
            TargetMessage::Learned(_) => Kind::Learned,
            TargetMessage::ByeAck(_) => Kind::ByeAck,
            TargetMessage::Nack(_) => Kind::Nack,
        }
    }

    fn write_payload(&self, w: &mut ByteWriter<'_>) -> Option<()> {
        let link = match self {
            TargetMessage::HelloAck(a) => {
                w.put(&[a.status as i8 as u8])?;
                w.put(&a.muscles.to_le_bytes())?;
                a.link
            }
            TargetMessage::Commands(t) => {
                w.put(&t.output.seq.to_le_bytes())?;
                w.put(&[t.status as i8 as u8, t.mode as u8, u8::from(t.consolidated)])?;
                w.put(&t.theta.map_or(THETA_NONE, f32::to_bits).to_le_bytes())?;
                t.output.activation.iter().try_for_each(|a| put_f32(w, *a))?;
                t.link
            }
            TargetMessage::RequestAck(a) => {
                w.put(&[a.status as i8 as u8])?;
                w.put(&refusal_code(a.refused))?;
                w.put(&[a.mode as u8])?;
                a.link
            }
            TargetMessage::Learned(l) => {
                w.put(&l.ticks.to_le_bytes())?;
                w.put(&[l.mode as u8, u8::from(l.consolidated)])?;
                l.faults.iter().try_for_each(|n| w.put(&n.to_le_bytes()))?;
                let d = &l.digest;
                [d.states, d.trials, d.primitives]
                    .iter()
                    .try_for_each(|n| w.put(&n.to_le_bytes()))?;
                [d.states_digest, d.memory_digest, d.library_digest]
                    .iter()
                    .try_for_each(|v| w.put(&v.to_le_bytes()))?;
                w.put(&[l.n_states])?;
                for s in &l.states {
                    w.put(&[s.label])?;
                    [s.peak_rad, s.lower_rad, s.upper_rad, s.weight]
                        .iter()
                        .try_for_each(|v| put_f32(w, *v))?;
                }
                w.put(&[l.n_primitives])?;
                for p in &l.primitives {
                    w.put(&[p.from, p.to])?;
                    w.put(&p.kept.to_le_bytes())?;
                }
                w.put(&[l.n_steps])?;
                for s in &l.steps {
                    w.put(&[s.step, s.from, s.to, outcome_code(s.outcome)])?;
                    w.put(&s.wait_ticks.to_le_bytes())?;
                    w.put(&s.play_ticks.to_le_bytes())?;
                }
                l.link
            }
            TargetMessage::ByeAck(link) => *link,
            TargetMessage::Nack(n) => {
                w.put(&[n.error])?;
                n.link
            }
        };
        [link.frames, link.bad_frames, link.discarded_bytes, link.resent]
            .iter()
            .try_for_each(|n| w.put(&n.to_le_bytes()))
    }

    fn parse(kind: Kind, payload: &[u8]) -> Result<Self, FrameError> {
        let mut r = ByteReader::at(payload, 0);
        // Every reply ends with the link stats; read only for a kind of this direction.
        let stats = || {
            let mut s = ByteReader::at(payload, payload.len().checked_sub(STATS_BYTES)?);
            Some(LinkStats {
                frames: s.u32()?,
                bad_frames: s.u32()?,
                discarded_bytes: s.u32()?,
                resent: s.u32()?,
            })
        };
        let link = || stats().ok_or(SHORT);
        Ok(match kind {
            Kind::HelloAck => TargetMessage::HelloAck(HelloAck {
                status: status(r.u8().ok_or(SHORT)?)?,
                muscles: r.u16().ok_or(SHORT)?,
                link: link()?,
            }),
            Kind::Commands => {
                let seq = r.u32().ok_or(SHORT)?;
                let [status_code, mode_code, flags] = r.take::<3>().ok_or(SHORT)?;
                let status = status(status_code)?;
                let mode = mode(mode_code)?;
                let consolidated = flag(flags)?;
                let theta = match r.u32().ok_or(SHORT)? {
                    THETA_NONE => None,
                    bits => Some(f32::from_bits(bits)),
                };
                let mut activation = [0.0f32; MUSCLES];
                for a in &mut activation {
                    *a = f32_of(&mut r)?;
                }
                let fault = fault_of(status);
                if (fault.is_some() || status != Status::Ok) && theta.is_some() {
                    return Err(FrameError::Field("theta of a rejected frame"));
                }
                TargetMessage::Commands(TickReply {
                    status,
                    output: CommandFrame { seq, activation, fault },
                    theta,
                    mode,
                    consolidated,
                    link: link()?,
                })
            }
            Kind::RequestAck => {
                let status = status(r.u8().ok_or(SHORT)?)?;
                let refused = refusal(r.take::<4>().ok_or(SHORT)?)?;
                if refused.is_some() != (status == Status::ErrRequest) {
                    return Err(FrameError::Field("request refusal"));
                }
                let mode = mode(r.u8().ok_or(SHORT)?)?;
                TargetMessage::RequestAck(RequestAck { status, refused, mode, link: link()? })
            }
            Kind::Learned => {
                let ticks = r.u64().ok_or(SHORT)?;
                let [mode_code, done] = r.take::<2>().ok_or(SHORT)?;
                let mode = mode(mode_code)?;
                let consolidated = flag(done)?;
                let mut faults = [0u32; Fault::COUNT];
                for n in &mut faults {
                    *n = r.u32().ok_or(SHORT)?;
                }
                let digest = LearningDigest {
                    states: r.u32().ok_or(SHORT)?,
                    trials: r.u32().ok_or(SHORT)?,
                    primitives: r.u32().ok_or(SHORT)?,
                    states_digest: r.u64().ok_or(SHORT)?,
                    memory_digest: r.u64().ok_or(SHORT)?,
                    library_digest: r.u64().ok_or(SHORT)?,
                };
                let n_states = count(r.u8().ok_or(SHORT)?, MAX_STATES)?;
                let mut states = [NO_STATE; MAX_STATES];
                for s in &mut states {
                    *s = StableState {
                        label: r.u8().ok_or(SHORT)?,
                        peak_rad: f32_of(&mut r)?,
                        lower_rad: f32_of(&mut r)?,
                        upper_rad: f32_of(&mut r)?,
                        weight: f32_of(&mut r)?,
                    };
                }
                let n_primitives = count(r.u8().ok_or(SHORT)?, MAX_PRIMITIVES)?;
                let mut primitives = [PrimitiveSummary::default(); MAX_PRIMITIVES];
                for p in &mut primitives {
                    let [from, to] = r.take::<2>().ok_or(SHORT)?;
                    *p = PrimitiveSummary { from, to, kept: r.u16().ok_or(SHORT)? };
                }
                let n_steps = count(r.u8().ok_or(SHORT)?, MAX_CHAIN_STEPS)?;
                let mut steps = [StepReport::NOT_RUN; MAX_CHAIN_STEPS];
                for s in &mut steps {
                    let [step, from, to, outcome] = r.take::<4>().ok_or(SHORT)?;
                    *s = StepReport {
                        step,
                        from,
                        to,
                        outcome: outcome_of(outcome)?,
                        wait_ticks: r.u32().ok_or(SHORT)?,
                        play_ticks: r.u32().ok_or(SHORT)?,
                    };
                }
                TargetMessage::Learned(Learned {
                    ticks,
                    mode,
                    consolidated,
                    faults,
                    digest,
                    states,
                    n_states,
                    primitives,
                    n_primitives,
                    steps,
                    n_steps,
                    link: link()?,
                })
            }
            Kind::ByeAck => TargetMessage::ByeAck(link()?),
            Kind::Nack => TargetMessage::Nack(Nack { error: r.u8().ok_or(SHORT)?, link: link()? }),
            _ => return Err(FrameError::Kind(kind as u8)),
        })
    }
}

/// Every status a target may send.
const STATUSES: [Status; 14] = [
    Status::Ok,
    Status::FaultNonFinite,
    Status::FaultZeroGravity,
    Status::FaultAxisAligned,
    Status::FaultSequenceGap,
    Status::FaultSequenceRepeat,
    Status::FaultOverrun,
    Status::FaultFrozen,
    Status::ErrNull,
    Status::ErrNotInitialized,
    Status::ErrConfig,
    Status::ErrBusy,
    Status::ErrBufferTooSmall,
    Status::ErrRequest,
];

fn status(code: u8) -> Result<Status, FrameError> {
    STATUSES.into_iter().find(|s| *s as i8 as u8 == code).ok_or(FrameError::Field("status"))
}

/// The fault a tick's status reports.
fn fault_of(status: Status) -> Option<Fault> {
    Fault::ALL.into_iter().find(|f| Status::from_fault(Some(*f)) == status)
}

fn mode(code: u8) -> Result<Mode, FrameError> {
    Mode::from_code(code).ok_or(FrameError::Field("mode"))
}

fn flag(b: u8) -> Result<bool, FrameError> {
    match b {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(FrameError::Field("flag")),
    }
}

fn count(n: u8, max: usize) -> Result<u8, FrameError> {
    if n as usize <= max { Ok(n) } else { Err(FrameError::Field("count")) }
}

const OUTCOMES: [StepOutcome; 5] = [
    StepOutcome::Reached,
    StepOutcome::TimedOut,
    StepOutcome::StartTimedOut,
    StepOutcome::Faulted,
    StepOutcome::NotRun,
];

fn outcome_code(o: StepOutcome) -> u8 {
    match o {
        StepOutcome::Reached => 0,
        StepOutcome::TimedOut => 1,
        StepOutcome::StartTimedOut => 2,
        StepOutcome::Faulted => 3,
        StepOutcome::NotRun => 4,
    }
}

fn outcome_of(code: u8) -> Result<StepOutcome, FrameError> {
    OUTCOMES.into_iter().find(|o| outcome_code(*o) == code).ok_or(FrameError::Field("outcome"))
}

const PARAM_ERRORS: [ParamError; 5] = [
    ParamError::NonFinite,
    ParamError::IntervalNotPositive,
    ParamError::IntervalNotTickMultiple,
    ParamError::NegativeDrift,
    ParamError::SigmaNotPositive,
];

fn param_code(e: ParamError) -> u8 {
    match e {
        ParamError::NonFinite => 1,
        ParamError::IntervalNotPositive => 2,
        ParamError::IntervalNotTickMultiple => 3,
        ParamError::NegativeDrift => 4,
        ParamError::SigmaNotPositive => 5,
    }
}

fn param_of(code: u8) -> Result<ParamError, FrameError> {
    PARAM_ERRORS.into_iter().find(|e| param_code(*e) == code).ok_or(FrameError::Field("refusal"))
}

/// (code, parameter code) of a Fisher error.
fn fisher_code(e: FisherError) -> (u8, u8) {
    match e {
        FisherError::BadConfig => (1, 0),
        FisherError::Params(p) => (2, param_code(p)),
        FisherError::TooFewTrials => (3, 0),
        FisherError::TooManyTrials => (4, 0),
        FisherError::InputsChanged => (5, 0),
        FisherError::NoActiveMuscles => (6, 0),
        FisherError::NotPositiveDefinite => (7, 0),
        FisherError::NoSeparation => (8, 0),
        FisherError::NoConvergence => (9, 0),
        FisherError::NonFinite => (10, 0),
    }
}

fn fisher_of(code: u8, param: u8) -> Result<FisherError, FrameError> {
    Ok(match (code, param) {
        (1, 0) => FisherError::BadConfig,
        (2, p) => FisherError::Params(param_of(p)?),
        (3, 0) => FisherError::TooFewTrials,
        (4, 0) => FisherError::TooManyTrials,
        (5, 0) => FisherError::InputsChanged,
        (6, 0) => FisherError::NoActiveMuscles,
        (7, 0) => FisherError::NotPositiveDefinite,
        (8, 0) => FisherError::NoSeparation,
        (9, 0) => FisherError::NoConvergence,
        (10, 0) => FisherError::NonFinite,
        _ => return Err(FrameError::Field("refusal")),
    })
}

/// A refusal in 4 bytes: [request error, its cause, two details]; all 0 = accepted.
fn refusal_code(e: Option<RequestError>) -> [u8; 4] {
    match e {
        None => [0; 4],
        Some(RequestError::NotConsolidated) => [1, 0, 0, 0],
        Some(RequestError::Chain(ExecError::ChainLength)) => [2, 1, 0, 0],
        Some(RequestError::Chain(ExecError::MissingPrimitive { from, to })) => [2, 2, from, to],
        Some(RequestError::Chain(ExecError::Params(p))) => [2, 3, param_code(p), 0],
        Some(RequestError::Consolidation(ConsolidationError::Config)) => [3, 1, 0, 0],
        Some(RequestError::Consolidation(ConsolidationError::Fisher(f))) => {
            let (code, param) = fisher_code(f);
            [3, 2, code, param]
        }
        Some(RequestError::Consolidation(ConsolidationError::Relabelled)) => [3, 3, 0, 0],
    }
}

fn refusal(b: [u8; 4]) -> Result<Option<RequestError>, FrameError> {
    const BAD: FrameError = FrameError::Field("refusal");
    Ok(Some(match b {
        [0, 0, 0, 0] => return Ok(None),
        [1, 0, 0, 0] => RequestError::NotConsolidated,
        [2, 1, 0, 0] => RequestError::Chain(ExecError::ChainLength),
        [2, 2, from, to] => RequestError::Chain(ExecError::MissingPrimitive { from, to }),
        [2, 3, p, 0] => RequestError::Chain(ExecError::Params(param_of(p)?)),
        [3, 1, 0, 0] => RequestError::Consolidation(ConsolidationError::Config),
        [3, 2, code, p] => {
            RequestError::Consolidation(ConsolidationError::Fisher(fisher_of(code, p)?))
        }
        [3, 3, 0, 0] => RequestError::Consolidation(ConsolidationError::Relabelled),
        _ => return Err(BAD),
    }))
}

/// A payload read past its end: the kind's fixed length rules it out for a frame that
/// passed the length check, so only a reader that disagrees with the sizes table meets it.
const SHORT: FrameError = FrameError::Short;

fn put_f32(w: &mut ByteWriter<'_>, v: f32) -> Option<()> {
    w.put(&v.to_bits().to_le_bytes())
}

fn f32_of(r: &mut ByteReader<'_>) -> Result<f32, FrameError> {
    r.f32().ok_or(SHORT)
}
