//! Processor in the loop: the controller runs on the Cortex-M4F image `rollover-m4f-pil`
//! under QEMU (`-machine mps2-an386 -cpu cortex-m4`), the body on this host, and every tick
//! crosses the emulated UART0 both ways in the frames of [`rollover_firmware_api::wire`].
//!
//! [`PilController`] starts QEMU with the UART on a Unix socket this process listens on,
//! sends the controller's configuration (hello), then offers what the host build of the core
//! offers a run: [`tick`](PilController::tick) (a sensor frame in, the commands, theta and
//! mode out), [`request`](PilController::request) and [`learned`](PilController::learned).
//!
//! The link is stop-and-wait with retries. A message is sent again, with the same seq, after
//! [`PilOptions::resend_after`] of silence, or a quarter of that after a damaged chunk or a
//! nack (the target's report of a frame it could not decode); the target answers a repeat
//! from its copy of the last reply, so no tick runs twice. A tick without a valid reply by
//! [`PilOptions::tick_timeout`] is a [`LinkFault::Timeout`]: the caller gives the body the
//! safe command, as it would for a sensor fault, and the run goes on; a reply that turns up
//! later is counted late and dropped. An emulator that exits or closes the link is a
//! [`LinkFault::EmulatorDied`] on that call and on every later one, never a hang. Everything
//! is counted ([`LinkCounters`]), and the round trip of every exchange is kept.
//!
//! Instructions per tick: with [`PilOptions::count_instructions`], QEMU runs with
//! `-icount shift=0` and the plugin of `scripts/m4f-insns.sh` (`scripts/qemu-insn-modes.c`,
//! built here with the C compiler) counts the instructions between the image's tick markers,
//! per mode; [`PilController::finish`] reads them when the image has stopped.
//!
//! Line faults for tests ([`LineFaults`]): bytes dropped, flipped and inserted on both
//! directions, and replies held past their deadline, from a seeded stream.
#![cfg(unix)]

use crate::engine::SplitMix64;
use rollover_core::controller::{Request, RequestError};
use rollover_core::trace::{Source, TraceHeader};
use rollover_core::{ControllerConfig, MUSCLES, Mode, SensorFrame};
use rollover_firmware_api::Status;
use rollover_firmware_api::wire::{
    self, Decoder, HostMessage, Learned, LinkStats, MAX_FRAME_BYTES, TargetMessage, TickReply,
};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// The plugin that counts instructions between the tick markers (the one
/// `scripts/m4f-insns.sh` uses).
const INSN_PLUGIN_SOURCE: &str = include_str!("../../scripts/qemu-insn-modes.c");
/// Silence before the hello is sent again: its reply waits for QEMU to finish starting and
/// the image to boot, which takes far longer than a tick.
const HELLO_RESEND_AFTER: Duration = Duration::from_secs(1);
/// Name of the image in a Cortex-M4F build's output directory.
pub const IMAGE_NAME: &str = "rollover-m4f-pil";

/// How to run the image and how patient to be.
#[derive(Clone, Debug)]
pub struct PilOptions {
    /// The `rollover-m4f-pil` ELF image.
    pub image: PathBuf,
    /// The emulator (`qemu-system-arm`, searched on PATH).
    pub qemu: PathBuf,
    /// Wall time a tick (or a request, a query) may take, retries included, before it is a
    /// [`LinkFault::Timeout`].
    pub tick_timeout: Duration,
    /// Wall time without a reply before the message is sent again.
    pub resend_after: Duration,
    /// Wall time for QEMU to connect and the target to build its controller.
    pub start_timeout: Duration,
    /// Count the instructions of every tick (QEMU's `-icount` and the plugin; needs a C
    /// compiler, `cc` or `$CC`). Slows the emulator.
    pub count_instructions: bool,
    /// Faults injected on the line (tests).
    pub line_faults: Option<LineFaults>,
}

impl PilOptions {
    /// Defaults for `image`: `qemu-system-arm`, 1 s per tick, a resend after 100 ms of
    /// silence, 20 s to start, no instruction counts, a clean line.
    pub fn new(image: PathBuf) -> Self {
        Self {
            image,
            qemu: PathBuf::from("qemu-system-arm"),
            tick_timeout: Duration::from_secs(1),
            resend_after: Duration::from_millis(100),
            start_timeout: Duration::from_secs(20),
            count_instructions: false,
            line_faults: None,
        }
    }
}

/// Faults injected between this process and QEMU, both directions alike: each byte is
/// dropped or changed with the given probability, a burst of 1 to 16 non-zero bytes is
/// inserted between frames, and every `delay_every`-th exchange gets its reply only after its
/// deadline (a late reply). The default is a clean line (every rate 0, no delays).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LineFaults {
    /// Seed of the fault stream.
    pub seed: u64,
    /// Probability that a byte is lost.
    pub drop_rate: f64,
    /// Probability that a byte is changed (XOR with a random non-zero byte).
    pub flip_rate: f64,
    /// Probability of a garbage burst at each gap between frames.
    pub garbage_rate: f64,
    /// Every this many exchanges, the reply is held until the deadline has passed (0: never).
    pub delay_every: u64,
}

/// What the injector did on one direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LineCounts {
    /// Bytes dropped.
    pub dropped: u64,
    /// Bytes changed.
    pub flipped: u64,
    /// Garbage bytes inserted (never 0x00).
    pub garbage_bytes: u64,
}

/// What the injector did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InjectedFaults {
    /// On the bytes to the target.
    pub to_target: LineCounts,
    /// On the bytes from the target.
    pub to_host: LineCounts,
    /// Exchanges whose reply was held past the deadline.
    pub delayed: u64,
}

/// The link's counters, on the host's side, and the target's own.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkCounters {
    /// Exchanges answered in time (hello, ticks, requests, queries, bye).
    pub exchanges: u64,
    /// Exchanges without a valid reply by the deadline (a missing or late reply: the body got
    /// the safe command).
    pub timeouts: u64,
    /// Replies that came after their exchange's deadline (dropped).
    pub late_replies: u64,
    /// Replies to a message already answered (the target's answers to a resend).
    pub duplicate_replies: u64,
    /// Chunks from the target that were no frame (damaged, cut, garbage).
    pub corrupt_frames: u64,
    /// Bytes of those chunks (delimiters not counted).
    pub discarded_bytes: u64,
    /// Messages sent again.
    pub resends: u64,
    /// Frames the target could not decode (its nacks).
    pub nacks: u64,
    /// Whether the emulator died (or closed the link) during the run.
    pub emulator_died: bool,
    /// The target's counters as of its last reply.
    pub target: TargetLinkCounters,
}

/// The target's side of [`LinkCounters`] ([`LinkStats`] as it last reported them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TargetLinkCounters {
    /// Frames it decoded.
    pub frames: u32,
    /// Chunks it rejected.
    pub bad_frames: u32,
    /// Bytes of those chunks.
    pub discarded_bytes: u32,
    /// Replies it sent again from its copy.
    pub resent: u32,
}

impl From<LinkStats> for TargetLinkCounters {
    fn from(s: LinkStats) -> Self {
        Self {
            frames: s.frames,
            bad_frames: s.bad_frames,
            discarded_bytes: s.discarded_bytes,
            resent: s.resent,
        }
    }
}

/// Round-trip times of the answered exchanges (first send to valid reply, retries included),
/// microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundTrip {
    /// Exchanges measured.
    pub count: u64,
    /// Mean, us.
    pub mean_us: f64,
    /// Median, us.
    pub median_us: u32,
    /// 99th percentile, us.
    pub p99_us: u32,
    /// Largest, us.
    pub max_us: u32,
}

impl RoundTrip {
    fn of(samples: &[u32]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let mut s = samples.to_vec();
        s.sort_unstable();
        let at = |q: f64| s[((s.len() - 1) as f64 * q).round() as usize];
        Self {
            count: s.len() as u64,
            mean_us: s.iter().map(|&v| f64::from(v)).sum::<f64>() / s.len() as f64,
            median_us: at(0.5),
            p99_us: at(0.99),
            max_us: at(1.0),
        }
    }
}

/// Instructions the image executed per tick in one mode (from the tick's start marker to its
/// end marker: the controller's tick alone, not the link).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModeInstructions {
    /// The mode the frames arrived in.
    pub mode: String,
    /// Ticks counted.
    pub ticks: u64,
    /// Mean instructions per tick.
    pub mean: u64,
    /// Largest.
    pub max: u64,
}

/// What a finished link reports: for the run's summary.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PilReport {
    /// The link's counters.
    pub link: LinkCounters,
    /// Round trips of the ticks.
    pub tick_round_trip: RoundTrip,
    /// Instructions per tick per mode (with [`PilOptions::count_instructions`]).
    pub instructions: Option<Vec<ModeInstructions>>,
    /// Wall time from QEMU's start to its exit, s.
    pub wall_seconds: f64,
    /// What the line-fault injector did, over the whole run (with [`PilOptions::line_faults`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub injected: Option<InjectedFaults>,
}

/// Why an exchange with the target failed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkFault {
    /// No valid reply within the deadline: lost or damaged past the retries, or late.
    Timeout {
        /// The message's seq.
        seq: u32,
        /// Times it was sent.
        sends: u32,
        /// The deadline, ms.
        waited_ms: u64,
    },
    /// QEMU exited or closed the link.
    EmulatorDied {
        /// How it ended (its exit status, or the closed link).
        how: String,
        /// The last lines QEMU printed.
        log_tail: String,
    },
    /// The target answered outside the protocol (a wrong kind, an error status).
    Protocol(String),
    /// The emulator could not be started or the link set up.
    Start(String),
}

impl std::fmt::Display for LinkFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Timeout { seq, sends, waited_ms } => write!(
                f,
                "link: no valid reply to message {seq} within {waited_ms} ms ({sends} sends)"
            ),
            Self::EmulatorDied { how, log_tail } => {
                write!(f, "link: the emulator died ({how})")?;
                if !log_tail.is_empty() {
                    write!(f, "; it printed: {log_tail}")?;
                }
                Ok(())
            }
            Self::Protocol(m) => write!(f, "link: protocol error: {m}"),
            Self::Start(m) => write!(f, "link: cannot start the emulator: {m}"),
        }
    }
}

impl std::error::Error for LinkFault {}

/// The seeded fault stream of [`LineFaults`], one state per direction.
struct Injector {
    faults: LineFaults,
    rng: SplitMix64,
    /// Whether the last byte seen on each direction was a delimiter (a gap between frames).
    after_delimiter: [bool; 2],
    injected: InjectedFaults,
}

impl Injector {
    fn new(faults: LineFaults) -> Self {
        Self {
            faults,
            rng: SplitMix64(faults.seed),
            after_delimiter: [true; 2],
            injected: InjectedFaults::default(),
        }
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && ((self.rng.next() >> 11) as f64 / (1u64 << 53) as f64) < p
    }

    /// `bytes` as the line delivers them, on direction `dir` (0: to the target).
    fn pass(&mut self, dir: usize, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(bytes.len() + 16);
        let mut counts = if dir == 0 { self.injected.to_target } else { self.injected.to_host };
        for &b in bytes {
            // A delimiter after a delimiter: the gap between two frames.
            if b == wire::DELIMITER
                && self.after_delimiter[dir]
                && self.chance(self.faults.garbage_rate)
            {
                let n = 1 + self.rng.below(16);
                for _ in 0..n {
                    out.push(1 + self.rng.below(255) as u8);
                }
                counts.garbage_bytes += n;
            }
            self.after_delimiter[dir] = b == wire::DELIMITER;
            if self.chance(self.faults.drop_rate) {
                counts.dropped += 1;
                continue;
            }
            if self.chance(self.faults.flip_rate) {
                out.push(b ^ (1 + self.rng.below(255) as u8));
                counts.flipped += 1;
                continue;
            }
            out.push(b);
        }
        if dir == 0 {
            self.injected.to_target = counts;
        } else {
            self.injected.to_host = counts;
        }
        out
    }
}

/// Distinguishes the temporary directories of the links of one process.
static LINKS: AtomicU32 = AtomicU32::new(0);

/// The controller on the emulated Cortex-M4F, over its UART.
pub struct PilController {
    child: Child,
    stream: UnixStream,
    dir: PathBuf,
    log: PathBuf,
    options: PilOptions,
    decoder: Decoder<TargetMessage>,
    /// Seq of the last message sent.
    seq: u32,
    /// Seqs whose exchange timed out (a reply to one of them is late), the latest last.
    expired: Vec<u32>,
    counters: LinkCounters,
    injector: Option<Injector>,
    /// Bytes from the target held back by a delayed exchange, delivered at the next one.
    held: Vec<u8>,
    /// Round trips of the answered ticks, us.
    round_trips: Vec<u32>,
    dead: Option<LinkFault>,
    /// QEMU's exit status, once it has exited.
    exit: Option<ExitStatus>,
    started: Instant,
}

impl PilController {
    /// Starts QEMU with the image and builds the target's controller from `config` (the host
    /// run's, so that both controllers are the same).
    pub fn start(config: &ControllerConfig, options: PilOptions) -> Result<Self, LinkFault> {
        let n = LINKS.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("rollover-pil-{}-{n}", std::process::id()));
        let log = dir.join("qemu.log");
        let (child, stream) = launch(&dir, &log, &options).inspect_err(|_| {
            let _ = std::fs::remove_dir_all(&dir);
        })?;
        let started = Instant::now();
        let injector = options.line_faults.map(Injector::new);
        // From here on, Drop stops QEMU and removes the directory.
        let mut link = Self {
            child,
            stream,
            dir,
            log,
            options,
            decoder: Decoder::new(),
            seq: 0,
            expired: Vec::new(),
            counters: LinkCounters::default(),
            injector,
            held: Vec::new(),
            round_trips: Vec::new(),
            dead: None,
            exit: None,
            started,
        };
        let header =
            TraceHeader { muscles: MUSCLES as u16, source: Source::HostSim, config: *config };
        let timeout = link.options.start_timeout;
        let hello = link.exchange(&HostMessage::Hello(header), timeout, HELLO_RESEND_AFTER);
        let hello = hello.map_err(|e| match e {
            LinkFault::Timeout { waited_ms, .. } => LinkFault::Start(format!(
                "{} did not answer the hello within {} s: is it the {IMAGE_NAME} image?",
                link.options.image.display(),
                waited_ms / 1000
            )),
            e => e,
        })?;
        match hello {
            (TargetMessage::HelloAck(ack), _) if ack.status == Status::Ok => Ok(link),
            (TargetMessage::HelloAck(ack), _) => Err(LinkFault::Protocol(format!(
                "the target refused the configuration ({:?}, {} muscles there, {MUSCLES} here)",
                ack.status, ack.muscles
            ))),
            (other, _) => {
                Err(LinkFault::Protocol(format!("{:?} answering the hello", other_kind(&other))))
            }
        }
    }

    /// One tick on the target: `frame` in, the commands, theta and mode out. On `Err` the
    /// body gets the safe command (every muscle 0), as for a rejected sensor frame.
    pub fn tick(&mut self, frame: &SensorFrame) -> Result<TickReply, LinkFault> {
        let (reply, rtt) = self.call(&HostMessage::Sensor(*frame))?;
        match reply {
            TargetMessage::Commands(t) if t.status as i32 >= 0 && t.output.seq == frame.seq => {
                self.round_trips.push(rtt);
                Ok(t)
            }
            TargetMessage::Commands(t) if t.status as i32 >= 0 => Err(LinkFault::Protocol(
                format!("the commands answer frame {}, not {}", t.output.seq, frame.seq),
            )),
            TargetMessage::Commands(t) => {
                Err(LinkFault::Protocol(format!("the target could not tick: {:?}", t.status)))
            }
            other => Err(LinkFault::Protocol(format!("{:?} answering a tick", other_kind(&other)))),
        }
    }

    /// Passes a request to the target's controller (it applies from the next tick): the
    /// controller's own answer, or the link's fault.
    pub fn request(&mut self, request: Request) -> Result<Result<(), RequestError>, LinkFault> {
        match self.call(&HostMessage::Request(request))?.0 {
            TargetMessage::RequestAck(ack) => match (ack.status, ack.refused) {
                (Status::Ok, None) => Ok(Ok(())),
                (Status::ErrRequest, Some(e)) => Ok(Err(e)),
                (s, _) => Err(LinkFault::Protocol(format!("request answered with {s:?}"))),
            },
            other => {
                Err(LinkFault::Protocol(format!("{:?} answering a request", other_kind(&other))))
            }
        }
    }

    /// What the target's controller has learned and done so far.
    pub fn learned(&mut self) -> Result<Learned, LinkFault> {
        match self.call(&HostMessage::Query)?.0 {
            TargetMessage::Learned(l) => Ok(l),
            other => {
                Err(LinkFault::Protocol(format!("{:?} answering a query", other_kind(&other))))
            }
        }
    }

    /// The link's counters so far.
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// Round trips of the ticks so far.
    pub fn tick_round_trip(&self) -> RoundTrip {
        RoundTrip::of(&self.round_trips)
    }

    /// QEMU's process id (tests stop it to check that a dead emulator is reported).
    pub fn emulator_pid(&self) -> u32 {
        self.child.id()
    }

    /// Ends the run: the target answers a bye and stops; then the counters, the round trips
    /// and (when counted) the instructions per tick.
    pub fn finish(mut self) -> Result<PilReport, LinkFault> {
        match self.call(&HostMessage::Bye) {
            Ok((TargetMessage::ByeAck(link), _)) => self.counters.target = link.into(),
            Ok((other, _)) => {
                return Err(LinkFault::Protocol(format!(
                    "{:?} answering the bye",
                    other_kind(&other)
                )));
            }
            // The image stops right after its answer (and only then with success): a resend
            // of the bye that finds it gone is no fault.
            Err(LinkFault::EmulatorDied { .. }) if self.exit.is_some_and(|s| s.success()) => {
                self.counters.emulator_died = false;
            }
            Err(e) => return Err(e),
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        let status = loop {
            if let Some(s) = self.exit {
                break s;
            }
            match self.child.try_wait() {
                Ok(Some(s)) => break s,
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                _ => return Err(self.died_now("it did not stop after the bye")),
            }
        };
        if !status.success() {
            return Err(self.died_now(&format!("after the bye: {status}")));
        }
        let instructions = if self.options.count_instructions {
            Some(parse_instructions(&std::fs::read_to_string(&self.log).unwrap_or_default())?)
        } else {
            None
        };
        Ok(PilReport { instructions, ..self.report() })
    }

    /// The report so far, without instruction counts (those need the image stopped): for a
    /// run that ends on a fault, without a bye.
    pub fn report(&self) -> PilReport {
        PilReport {
            link: self.counters,
            tick_round_trip: self.tick_round_trip(),
            instructions: None,
            wall_seconds: self.started.elapsed().as_secs_f64(),
            injected: self.injector.as_ref().map(|i| i.injected),
        }
    }

    /// [`exchange`](Self::exchange) with a tick's deadline and resend interval.
    fn call(&mut self, message: &HostMessage) -> Result<(TargetMessage, u32), LinkFault> {
        let (timeout, resend_after) = (self.options.tick_timeout, self.options.resend_after);
        self.exchange(message, timeout, resend_after)
    }

    /// Sends `message` and waits up to `timeout` for its reply, sending it again after
    /// `resend_after` of silence (module docs). Returns the reply and the round trip in us.
    fn exchange(
        &mut self,
        message: &HostMessage,
        timeout: Duration,
        resend_after: Duration,
    ) -> Result<(TargetMessage, u32), LinkFault> {
        if let Some(dead) = &self.dead {
            return Err(dead.clone());
        }
        self.seq = self.seq.wrapping_add(1);
        let seq = self.seq;
        let mut frame = [0u8; MAX_FRAME_BYTES];
        let n = wire::encode(seq, message, &mut frame)
            .map_err(|e| LinkFault::Protocol(e.to_string()))?;
        let frame = &frame[..n];
        let start = Instant::now();
        let deadline = start + timeout;
        let delayed = self.injector.as_ref().is_some_and(|i| {
            i.faults.delay_every > 0 && u64::from(seq).is_multiple_of(i.faults.delay_every)
        });
        if delayed && let Some(i) = self.injector.as_mut() {
            i.injected.delayed += 1;
        }
        // A delayed exchange before this one left its bytes for now.
        let mut pending = std::mem::take(&mut self.held);
        let mut sends = 0u32;
        let mut resend_at = start;
        // A damaged chunk or a nack may have been our reply or our message (or garbage
        // before the reply still on its way): the resend comes sooner, not at once.
        let grace = resend_after / 4;
        let mut buf = [0u8; 4096];
        loop {
            let now = Instant::now();
            // A delayed exchange (line faults) is sent once: its reply must come late.
            if now >= resend_at && now < deadline && !(delayed && sends > 0) {
                self.send(frame)?;
                sends += 1;
                if sends > 1 {
                    self.counters.resends += 1;
                }
                resend_at = Instant::now() + resend_after;
            }
            for i in 0..pending.len() {
                let Some(result) = self.decoder.push(pending[i]) else { continue };
                match result {
                    Ok(wire::Frame { message: TargetMessage::Nack(nack), .. }) => {
                        self.counters.nacks += 1;
                        self.counters.target = nack.link.into();
                        resend_at = resend_at.min(Instant::now() + grace);
                    }
                    Ok(f) if f.seq == seq => {
                        self.counters.exchanges += 1;
                        self.counters.target = target_stats(&f.message).into();
                        // Bytes after the reply are a later reply's: keep them.
                        self.held = pending[i + 1..].to_vec();
                        self.count_decoder();
                        let rtt = start.elapsed().as_micros().min(u128::from(u32::MAX)) as u32;
                        return Ok((f.message, rtt));
                    }
                    Ok(f) => {
                        if let Some(k) = self.expired.iter().position(|&s| s == f.seq) {
                            self.expired.remove(k);
                            self.counters.late_replies += 1;
                        } else {
                            self.counters.duplicate_replies += 1;
                        }
                    }
                    Err(_) => resend_at = resend_at.min(Instant::now() + grace),
                }
            }
            pending.clear();
            self.count_decoder();
            let now = Instant::now();
            if now >= deadline {
                self.counters.timeouts += 1;
                self.expired.push(seq);
                if self.expired.len() > 64 {
                    self.expired.remove(0);
                }
                return Err(LinkFault::Timeout {
                    seq,
                    sends,
                    waited_ms: timeout.as_millis() as u64,
                });
            }
            let wake = if delayed { deadline } else { resend_at.min(deadline) };
            let wait = wake.saturating_duration_since(now).max(Duration::from_micros(50));
            self.stream
                .set_read_timeout(Some(wait))
                .map_err(|e| LinkFault::Protocol(e.to_string()))?;
            match self.stream.read(&mut buf) {
                Ok(0) => return Err(self.died_now("it closed the link")),
                Ok(k) => {
                    let bytes = match self.injector.as_mut() {
                        Some(i) => i.pass(1, &buf[..k]),
                        None => buf[..k].to_vec(),
                    };
                    if delayed {
                        self.held.extend_from_slice(&bytes);
                    } else {
                        pending = bytes;
                    }
                }
                // Time to resend, or the deadline: the loop's top decides.
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) => {}
                Err(e) => return Err(self.died_now(&format!("reading the link: {e}"))),
            }
        }
    }

    /// Copies the decoder's counts of rejected chunks and their bytes.
    fn count_decoder(&mut self) {
        let counts = self.decoder.counters();
        self.counters.corrupt_frames = u64::from(counts.bad_frames());
        self.counters.discarded_bytes = u64::from(counts.discarded_bytes);
    }

    fn send(&mut self, frame: &[u8]) -> Result<(), LinkFault> {
        let bytes = match self.injector.as_mut() {
            Some(i) => i.pass(0, frame),
            None => frame.to_vec(),
        };
        match self.stream.write_all(&bytes) {
            Ok(()) => Ok(()),
            Err(e) => Err(self.died_now(&format!("writing the link: {e}"))),
        }
    }

    /// Records that the emulator is gone (every later call fails at once) and why.
    fn died_now(&mut self, how: &str) -> LinkFault {
        // Whatever closed the link, QEMU may be exiting by itself: its status says more.
        let give_up = Instant::now() + Duration::from_millis(500);
        while self.exit.is_none() && Instant::now() < give_up {
            match self.child.try_wait() {
                Ok(Some(s)) => self.exit = Some(s),
                Ok(None) => std::thread::sleep(Duration::from_millis(5)),
                Err(_) => break,
            }
        }
        if self.exit.is_none() {
            let _ = self.child.kill();
            self.exit = self.child.wait().ok();
        }
        let how = match self.exit {
            Some(s) => format!("{how}; qemu {s}"),
            None => how.to_string(),
        };
        let fault = LinkFault::EmulatorDied { how, log_tail: tail(&self.log) };
        self.counters.emulator_died = true;
        self.dead = Some(fault.clone());
        fault
    }
}

impl Drop for PilController {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Starts QEMU with the image, its UART0 on a socket in `dir` (created) and its output in
/// `log`; returns it once the UART has connected.
fn launch(dir: &Path, log: &Path, options: &PilOptions) -> Result<(Child, UnixStream), LinkFault> {
    let start = |e: String| LinkFault::Start(e);
    // QEMU runs in `dir`: a relative path must not be read from there.
    let image = std::fs::canonicalize(&options.image)
        .map_err(|e| start(format!("the image {}: {e}", options.image.display())))?;
    std::fs::create_dir_all(dir).map_err(|e| start(format!("{}: {e}", dir.display())))?;
    let socket = dir.join("uart0.sock");
    // A socket left by a killed process of the same id.
    let _ = std::fs::remove_file(&socket);
    let listener = UnixListener::bind(&socket)
        .map_err(|e| start(format!("cannot listen on {}: {e}", socket.display())))?;
    listener.set_nonblocking(true).map_err(|e| start(e.to_string()))?;
    let log_file = File::create(log).map_err(|e| start(format!("{}: {e}", log.display())))?;
    let log_err = log_file.try_clone().map_err(|e| start(e.to_string()))?;
    let mut qemu = Command::new(&options.qemu);
    qemu.current_dir(dir)
        .args(["-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .arg("-chardev")
        .arg(format!("socket,id=uart0,path={}", socket.display()))
        .args(["-serial", "chardev:uart0"]);
    if options.count_instructions {
        let plugin = insn_plugin(&image, dir)?;
        qemu.args(["-icount", "shift=0,align=off,sleep=off", "-plugin", &plugin, "-d", "plugin"]);
    }
    qemu.arg("-kernel").arg(&image);
    let mut child =
        qemu.stdin(Stdio::null()).stdout(log_file).stderr(log_err).spawn().map_err(|e| {
            start(format!("{} not found or not runnable: {e}", options.qemu.display()))
        })?;
    let started = Instant::now();
    loop {
        let fail = match listener.accept() {
            Ok((stream, _)) => match stream.set_nonblocking(false) {
                Ok(()) => return Ok((child, stream)),
                Err(e) => e.to_string(),
            },
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if let Ok(Some(status)) = child.try_wait() {
                    return Err(start(format!("qemu exited ({status}): {}", tail(log))));
                }
                if started.elapsed() <= options.start_timeout {
                    std::thread::sleep(Duration::from_millis(2));
                    continue;
                }
                format!("qemu did not connect its UART within {:?}", options.start_timeout)
            }
            Err(e) => format!("accepting the emulator's UART: {e}"),
        };
        let _ = child.kill();
        let _ = child.wait();
        return Err(start(fail));
    }
}

/// The target's link counters a reply carries.
fn target_stats(m: &TargetMessage) -> LinkStats {
    match m {
        TargetMessage::HelloAck(a) => a.link,
        TargetMessage::Commands(t) => t.link,
        TargetMessage::RequestAck(a) => a.link,
        TargetMessage::Learned(l) => l.link,
        TargetMessage::ByeAck(s) => *s,
        TargetMessage::Nack(n) => n.link,
    }
}

fn other_kind(m: &TargetMessage) -> wire::Kind {
    use wire::Message;
    m.kind()
}

/// The last lines of QEMU's output, on one line; the counting plugin's report left out (it
/// closes every log and would hide QEMU's or the image's own words).
fn tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> =
        text.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("insns ")).collect();
    lines[lines.len().saturating_sub(3)..].join(" | ")
}

/// Builds the instruction-count plugin in `dir` and returns QEMU's `-plugin` argument with
/// the image's marker addresses.
fn insn_plugin(image: &Path, dir: &Path) -> Result<String, LinkFault> {
    let start = |e: String| LinkFault::Start(e);
    let source = dir.join("qemu-insn-modes.c");
    let lib = dir.join("libinsnmodes.so");
    std::fs::write(&source, INSN_PLUGIN_SOURCE).map_err(|e| start(e.to_string()))?;
    let cc = std::env::var_os("CC").unwrap_or_else(|| "cc".into());
    let status = Command::new(&cc)
        .args(["-shared", "-fPIC", "-O2", "-o"])
        .arg(&lib)
        .arg(&source)
        .status()
        .map_err(|e| {
            start(format!(
                "counting instructions needs a C compiler ({}): {e}",
                cc.to_string_lossy()
            ))
        })?;
    if !status.success() {
        return Err(start(format!("building the instruction-count plugin failed ({status})")));
    }
    let elf = std::fs::read(image).map_err(|e| start(format!("{}: {e}", image.display())))?;
    let addr = |name: &str| {
        elf32_function(&elf, name)
            .ok_or_else(|| start(format!("marker {name} not found in {}", image.display())))
    };
    let mut arg = format!("{},start=0x{:x}", lib.display(), addr("marker_tick_start")?);
    for (k, mode) in Mode::ALL.iter().enumerate() {
        arg.push_str(&format!(",stop{k}=0x{:x}", addr(&format!("marker_end_{}", mode.name()))?));
    }
    Ok(arg)
}

/// The address of the function whose (legacy-mangled) symbol contains the path segment
/// `name`, in a 32-bit little-endian ELF; the Thumb bit cleared.
fn elf32_function(elf: &[u8], name: &str) -> Option<u32> {
    let u16_at = |o: usize| Some(u16::from_le_bytes(elf.get(o..o + 2)?.try_into().ok()?) as usize);
    let u32_at = |o: usize| Some(u32::from_le_bytes(elf.get(o..o + 4)?.try_into().ok()?));
    if elf.get(..6)? != b"\x7fELF\x01\x01" {
        return None;
    }
    let (shoff, shentsize, shnum) = (u32_at(0x20)? as usize, u16_at(0x2e)?, u16_at(0x30)?);
    let section = |i: usize| shoff + i * shentsize;
    const SHT_SYMTAB: u32 = 2;
    let symtab = (0..shnum).find(|&i| u32_at(section(i) + 4) == Some(SHT_SYMTAB))?;
    let (off, size) =
        (u32_at(section(symtab) + 0x10)? as usize, u32_at(section(symtab) + 0x14)? as usize);
    let strtab = section(u32_at(section(symtab) + 0x18)? as usize);
    let strings = u32_at(strtab + 0x10)? as usize;
    let segment = format!("{}{name}", name.len());
    (0..size / 16).find_map(|k| {
        let sym = off + 16 * k;
        let info = *elf.get(sym + 12)?;
        const STT_FUNC: u8 = 2;
        if info & 0xf != STT_FUNC {
            return None;
        }
        let start = strings + u32_at(sym)? as usize;
        let end = start + elf.get(start..)?.iter().position(|&b| b == 0)?;
        let symbol = std::str::from_utf8(elf.get(start..end)?).ok()?;
        let named = symbol.contains(&segment) && symbol.ends_with('E') || symbol == name;
        named.then(|| u32_at(sym + 4).map(|v| v & !1)).flatten()
    })
}

/// The plugin's per-mode lines (`insns stopK windows=N mean=M max=X ...`).
fn parse_instructions(log: &str) -> Result<Vec<ModeInstructions>, LinkFault> {
    let mut modes: Vec<ModeInstructions> = Mode::ALL
        .iter()
        .map(|m| ModeInstructions { mode: m.name().into(), ..ModeInstructions::default() })
        .collect();
    let mut found = false;
    for line in log.lines().filter(|l| l.starts_with("insns stop")) {
        let mut words = line.split_whitespace().skip(1);
        let k: usize = words
            .next()
            .and_then(|w| w.strip_prefix("stop"))
            .and_then(|k| k.parse().ok())
            .ok_or_else(|| LinkFault::Protocol(format!("plugin line: {line}")))?;
        let Some(m) = modes.get_mut(k) else { continue };
        for w in words {
            let (key, value) = w.split_once('=').unwrap_or((w, ""));
            let v: u64 = value.parse().unwrap_or(0);
            match key {
                "windows" => m.ticks = v,
                "mean" => m.mean = v,
                "max" => m.max = v,
                _ => {}
            }
        }
        found = true;
    }
    if !found {
        return Err(LinkFault::Protocol("the instruction-count plugin printed nothing".into()));
    }
    Ok(modes)
}
