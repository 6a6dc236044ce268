//! The fixed deterministic on-target scenario: a toy plant in the loop of the C ABI.
//!
//! The Cortex-M4F image runs it under QEMU and a host test runs it on x86_64; both print the
//! same [`Report`], and the test asserts the digests are equal. That is the guard rail for
//! every change to the tick: whatever the tick computes must be the same bits on both targets.
//!
//! The [`ToyPlant`] stands in for the infant body: one rotational degree of freedom theta
//! (the head direction) with four potential wells (at 0, 90, 180 and 270 degrees, like prone,
//! both sides and supine), pushed by a fixed weighted sum of the muscle commands, so the random
//! walk moves it between wells now and then. Every [`INJECT_EVERY`] ticks a fault is injected
//! instead of the plant's frame, cycling through every kind the controller knows: NaN,
//! infinity, a zero vector, an axis-aligned vector, a lost frame (sequence gap) and a repeated
//! frame.
//!
//! The run goes through every mode of the controller: 60,000 ticks exploring with learning,
//! the automatic consolidation (a bounded slice per tick), 100 ticks of rest, one chain of two
//! states played by the executor with a primitive the consolidation made, and rest to the end.
//! Each tick is bracketed by `marker_tick_start` and the end marker of the mode it ran in, for
//! the per-mode instruction counts of `scripts/m4f-insns.sh`.

use crate::ffi::{
    ROLLOVER_FAULT_KINDS, ROLLOVER_MUSCLES, ROLLOVER_REQUEST_EXECUTE, RolloverCommandFrame,
    RolloverConfig, RolloverSensorFrame, rollover_fault_counters, rollover_init, rollover_request,
    rollover_tick,
};
use crate::{FrameDigest, Mode, SensorFrame, Status};
use core::f32::consts::TAU;
use rollover_core::config::TICK_US;
use rollover_core::controller::{Chain, Request};

/// Labels tried when looking for a chain to play (at most this many states).
const MAX_LABEL: u8 = 6;
use rollover_core::trace::{
    HEADER_BYTES, MAX_WRITE_BYTES, Record, Source, TickRecord, TraceEncoder, TraceHeader,
};

/// Ticks of the scenario: 4,000 s of plant time at 20 ms (exploring, the automatic
/// consolidation at 2,000 ops per tick, about 128,000 ticks with 32 + 32 trials per
/// transition, rest, one chain played, rest).
pub const SCENARIO_TICKS: u32 = 200_000;
/// Seed of the scenario's controller.
pub const SCENARIO_SEED: u64 = 2007;
/// A fault is injected every this many ticks (a prime, so it meets every phase of the plant).
pub const INJECT_EVERY: u32 = 997;
/// A checkpoint digest is reported every this many ticks, to locate a divergence.
pub const CHECKPOINT_EVERY: u32 = 2_500;
/// Number of checkpoints in a [`Report`].
pub const CHECKPOINTS: usize = (SCENARIO_TICKS / CHECKPOINT_EVERY) as usize;

/// Plant integration substeps per 20 ms tick (2 ms each).
const SUBSTEPS: u32 = 10;
/// Substep length in seconds.
const SUBSTEP_S: f32 = 0.002;
/// Depth of the four wells, rad/s^2 (restoring acceleration -WELL sin(4 theta)).
const WELL: f32 = 6.0;
/// Viscous damping, 1/s.
const DAMPING: f32 = 3.0;
/// Drive gain, rad/s^2 per unit of weighted command.
const GAIN: f32 = 2.2;
/// Resting command subtracted from each muscle's command (the random walk's stationary mean),
/// so that the mean drive is near zero.
const REST: f32 = 0.18;
/// Gravity magnitude, m/s^2.
const G: f32 = 9.81;

/// One degree of freedom with four wells, driven by the commands.
#[derive(Clone, Debug)]
pub struct ToyPlant {
    theta: f32,
    omega: f32,
    weights: [f32; ROLLOVER_MUSCLES],
    seq: u32,
}

impl Default for ToyPlant {
    fn default() -> Self {
        Self::new()
    }
}

impl ToyPlant {
    /// Supine (theta = pi), at rest. The weights are a fixed integer pattern in [-1, 1].
    pub fn new() -> Self {
        let weights = core::array::from_fn(|i| ((i * 37 % 19) as f32 - 9.0) / 9.0);
        Self { theta: core::f32::consts::PI, omega: 0.0, weights, seq: 0 }
    }

    /// Holds `activation` for one 20 ms tick and returns the next sensor frame.
    pub fn tick(&mut self, activation: &[f32; ROLLOVER_MUSCLES]) -> RolloverSensorFrame {
        let mut drive = 0.0f32;
        for (w, a) in self.weights.iter().zip(activation) {
            drive += w * (a - REST);
        }
        for _ in 0..SUBSTEPS {
            let alpha = GAIN * drive - DAMPING * self.omega - WELL * libm::sinf(4.0 * self.theta);
            self.omega += SUBSTEP_S * alpha;
            self.theta = rollover_core::sense::wrap_angle(self.theta + SUBSTEP_S * self.omega);
        }
        self.seq = self.seq.wrapping_add(1);
        self.frame()
    }

    /// The current sensor frame (head frame: theta = atan2(g_y, g_x)). The axial component
    /// carries a little deterministic noise, as a real accelerometer's does, so that a body at
    /// rest is not mistaken for a frozen sensor; theta does not depend on it.
    pub fn frame(&self) -> RolloverSensorFrame {
        let noise = (self.seq.wrapping_mul(2_654_435_761) >> 22) as f32 * 1e-6;
        let (s, c) = (libm::sinf(self.theta), libm::cosf(self.theta));
        RolloverSensorFrame {
            seq: self.seq,
            time_us: self.seq as u64 * TICK_US,
            gravity_head: [G * c, G * s, 0.3 + noise],
        }
    }

    /// theta in radians, [0, 2 pi).
    pub fn theta(&self) -> f32 {
        self.theta
    }
}

/// What the scenario produced: equal on every target, or something is not deterministic.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Report {
    /// Ticks run.
    pub ticks: u32,
    /// [`FrameDigest`] (CRC-64/XZ) over every output bit of every tick (seq, the 146
    /// commands, status, theta): the digest `rollover replay` computes.
    pub digest: u64,
    /// Digests of the first `(i + 1) * CHECKPOINT_EVERY` ticks.
    pub checkpoints: [u64; CHECKPOINTS],
    /// Fault counters the controller reported at the end.
    pub faults: [u32; ROLLOVER_FAULT_KINDS],
    /// Faults the scenario injected, per kind (must equal `faults`).
    pub injected: [u32; ROLLOVER_FAULT_KINDS],
    /// Ticks the plant spent in each quarter of the circle (wells at 0, 90, 180, 270 deg).
    pub quadrant_ticks: [u32; 4],
    /// Ticks spent in each controller mode (explore, consolidate, rest, execute).
    pub mode_ticks: [u32; 4],
    /// The chain the scenario played after consolidation (labels; 0 = A), 0 labels if none
    /// could be played.
    pub chain: [u8; 2],
    /// Execute requests accepted.
    pub executed: u32,
    /// Status of the last call that failed, or 0.
    pub error: i32,
}

/// Marker for instruction counting under QEMU (`scripts/m4f-insns.sh`): entered right before
/// each `rollover_tick`. Never inlined, and its body differs from the end marker's so the two
/// are not merged.
#[inline(never)]
pub fn marker_tick_start() {
    core::hint::black_box(0x5a5a_0001u32);
}

/// Marker entered right after each `rollover_tick` returns (every mode; kept for tools that
/// count all ticks alike).
#[inline(never)]
pub fn marker_tick_end() {
    core::hint::black_box(0xa5a5_0002u32);
}

/// Marker entered after [`marker_tick_end`] when the tick ran in [`Mode::Explore`] (the mode
/// the controller was in when the frame arrived), so that `scripts/m4f-insns.sh` can count
/// instructions per mode. Each per-mode marker has its own body, so none are merged.
#[inline(never)]
pub fn marker_end_explore() {
    core::hint::black_box(0xa5a5_0010u32);
}

/// Marker entered after a tick in [`Mode::Consolidate`].
#[inline(never)]
pub fn marker_end_consolidate() {
    core::hint::black_box(0xa5a5_0011u32);
}

/// Marker entered after a tick in [`Mode::Rest`].
#[inline(never)]
pub fn marker_end_rest() {
    core::hint::black_box(0xa5a5_0012u32);
}

/// Marker entered after a tick in [`Mode::Execute`].
#[inline(never)]
pub fn marker_end_execute() {
    core::hint::black_box(0xa5a5_0013u32);
}

/// Enters the end marker of the mode the tick ran in.
fn mark_end(mode: u32) {
    match mode {
        0 => marker_end_explore(),
        1 => marker_end_consolidate(),
        2 => marker_end_rest(),
        _ => marker_end_execute(),
    }
}

/// A fault injected in place of the plant's frame.
#[derive(Clone, Copy)]
enum Injection {
    NaN,
    Infinity,
    Zero,
    AxisAligned,
    Drop,
    Duplicate,
    Late,
    Freeze,
}

const INJECTIONS: [Injection; 8] = [
    Injection::NaN,
    Injection::Infinity,
    Injection::Zero,
    Injection::AxisAligned,
    Injection::Drop,
    Injection::Duplicate,
    Injection::Late,
    Injection::Freeze,
];

/// Ticks a frozen sensor repeats its last vector: the controller rejects the frames from the
/// `frozen_after_ticks`-th identical one on.
const FREEZE_TICKS: u32 = 30;
/// The scenario's frozen-sensor threshold (the Rust API's default).
const FROZEN_AFTER: u32 = 25;
/// Exploration ticks before the controller consolidates by itself (20 minutes of plant time:
/// enough for the toy plant to show its four wells and store trials with successes).
const EXPLORE_TICKS: u64 = 60_000;
/// Consolidation work per tick in the scenario (the controller's default is 4,000): the slice
/// whose Cortex-M4F cost scripts/m4f-insns.sh reports; consolidation then takes about 61,000
/// ticks of the scenario.
const CONSOLIDATION_OPS: u32 = 2_000;

/// Ticks the scenario rests after consolidation before it plays a chain.
const REST_TICKS: u32 = 100;

/// How late an injected late frame is, in microseconds (the tolerance is 5,000).
const LATE_BY_US: u64 = 8_000;

/// Runs the scenario through the C ABI (`rollover_init`, `rollover_tick`,
/// `rollover_fault_counters`) on the process's single static controller.
pub fn run() -> Report {
    run_recording(&mut |_| {})
}

/// The scenario's fault injection and the state it needs: the vector a frozen sensor repeats
/// (and since which tick), and the previous frame sent (what a duplicate repeats).
struct FaultInjector {
    frozen: Option<([f32; 3], u32)>,
    previous: RolloverSensorFrame,
}

impl FaultInjector {
    /// The frame to send at tick `t` in place of the plant's `frame`, and whether it is a
    /// duplicate (the plant's pending frame then follows on the next tick). Counts in
    /// `injected` the faults the controller must report for it.
    fn frame_to_send(
        &mut self,
        t: u32,
        frame: RolloverSensorFrame,
        plant: &mut ToyPlant,
        injected: &mut [u32; ROLLOVER_FAULT_KINDS],
    ) -> (RolloverSensorFrame, bool) {
        let mut sent = frame;
        let mut duplicate = false;
        if let Some((gravity, since)) = self.frozen {
            if t - since < FREEZE_TICKS {
                sent.gravity_head = gravity;
                if t - since + 1 >= FROZEN_AFTER {
                    count(injected, Status::FaultFrozen);
                }
            } else {
                self.frozen = None;
            }
        }
        if t.is_multiple_of(INJECT_EVERY) {
            let kind = INJECTIONS[((t / INJECT_EVERY) as usize - 1) % INJECTIONS.len()];
            let code = match kind {
                Injection::NaN => {
                    sent.gravity_head[1] = f32::NAN;
                    Status::FaultNonFinite
                }
                Injection::Infinity => {
                    sent.gravity_head[0] = f32::NEG_INFINITY;
                    Status::FaultNonFinite
                }
                Injection::Zero => {
                    sent.gravity_head = [0.0; 3];
                    Status::FaultZeroGravity
                }
                Injection::AxisAligned => {
                    sent.gravity_head = [0.0, 0.0, -G];
                    Status::FaultAxisAligned
                }
                Injection::Drop => {
                    // The frame before this one was lost on the way: skip a number.
                    sent.seq = sent.seq.wrapping_add(1);
                    plant.seq = sent.seq;
                    Status::FaultSequenceGap
                }
                Injection::Duplicate => {
                    // The link delivers the previous frame again; the plant's pending frame
                    // follows on the next tick, so this is a repeat and not a loss.
                    sent = self.previous;
                    duplicate = true;
                    Status::FaultSequenceRepeat
                }
                Injection::Late => {
                    sent.time_us += LATE_BY_US;
                    Status::FaultOverrun
                }
                Injection::Freeze => {
                    // From here the sensor repeats this vector for FREEZE_TICKS frames; the
                    // faults are counted above as they come due.
                    self.frozen = Some((sent.gravity_head, t));
                    Status::Ok
                }
            };
            if code != Status::Ok {
                count(injected, code);
            }
        }
        (sent, duplicate)
    }
}

/// One more expected fault of kind `code` (a positive fault status).
fn count(injected: &mut [u32; ROLLOVER_FAULT_KINDS], code: Status) {
    if let Some(n) = injected.get_mut((code as usize).wrapping_sub(1)) {
        *n += 1;
    }
}

/// The trace a firmware would write: records encoded one at a time into a fixed buffer and
/// handed to the sink in order.
struct Recorder<'a> {
    encoder: TraceEncoder,
    buf: [u8; MAX_WRITE_BYTES],
    sink: &'a mut dyn FnMut(&[u8]),
}

impl Recorder<'_> {
    /// Writes the header of a run with `config` (as `rollover_init` configures the controller).
    fn header(&mut self, config: &RolloverConfig) {
        let header = TraceHeader {
            muscles: ROLLOVER_MUSCLES as u16,
            source: Source::Firmware,
            config: config.controller_config(),
        };
        let mut header_bytes = [0u8; HEADER_BYTES];
        if let Ok(n) = self.encoder.header(&header, &mut header_bytes) {
            (self.sink)(header_bytes.get(..n).unwrap_or(&[]));
        }
    }

    fn record(&mut self, record: &Record) {
        if let Ok(n) = self.encoder.record(record, &mut self.buf) {
            (self.sink)(self.buf.get(..n).unwrap_or(&[]));
        }
    }
}

impl Report {
    const EMPTY: Self = Self {
        ticks: 0,
        digest: 0,
        checkpoints: [0; CHECKPOINTS],
        faults: [0; ROLLOVER_FAULT_KINDS],
        injected: [0; ROLLOVER_FAULT_KINDS],
        quadrant_ticks: [0; 4],
        mode_ticks: [0; 4],
        chain: [0; 2],
        executed: 0,
        error: 0,
    };

    /// Counts tick `t`'s checkpoint, quadrant and mode.
    fn account(&mut self, t: u32, digest: &FrameDigest, plant_theta: f32, mode: u32) {
        if t.is_multiple_of(CHECKPOINT_EVERY)
            && let Some(c) = self.checkpoints.get_mut((t / CHECKPOINT_EVERY) as usize - 1)
        {
            *c = digest.value();
        }
        let quadrant = ((plant_theta + TAU / 8.0) / (TAU / 4.0)) as usize % 4;
        if let Some(q) = self.quadrant_ticks.get_mut(quadrant) {
            *q += 1;
        }
        if let Some(m) = self.mode_ticks.get_mut(mode as usize) {
            *m += 1;
        }
    }

    /// Requests the first chain of two states the controller has a primitive for (A-B, A-C,
    /// ..., in label order), once; records it in the report and returns it.
    fn play_first_chain(&mut self) -> Option<Request> {
        (0..MAX_LABEL)
            .flat_map(|a| (0..MAX_LABEL).map(move |b| [a, b]))
            .filter(|[a, b]| a != b)
            .find(|labels| {
                // SAFETY: `labels` is a valid 2-byte array for the call.
                let s = unsafe { rollover_request(ROLLOVER_REQUEST_EXECUTE, labels.as_ptr(), 2) };
                s == Status::Ok as i32
            })
            .and_then(|labels| {
                self.chain = labels;
                self.executed += 1;
                Chain::new(&labels).map(Request::Execute)
            })
    }
}

/// The command frame the ABI wrote, as the core's [`rollover_core::CommandFrame`], and theta
/// (None for a rejected frame).
fn core_frame(
    out: &RolloverCommandFrame,
) -> (rollover_core::CommandFrame<ROLLOVER_MUSCLES>, Option<f32>) {
    let fault = rollover_core::Fault::ALL.get((out.status as usize).wrapping_sub(1)).copied();
    let command = rollover_core::CommandFrame { seq: out.seq, activation: out.activation, fault };
    (command, (out.status == 0).then_some(out.theta_rad))
}

/// [`run`], recording the run as a trace ([`rollover_core::trace`]): `sink` receives the
/// encoded bytes in order (the header, then each record), as a firmware would write them to
/// flash or a serial line.
pub fn run_recording(sink: &mut dyn FnMut(&[u8])) -> Report {
    let mut report = Report::EMPTY;
    // black_box: the optimiser must treat the configuration and every frame as unknown
    // input, so the image's link-time panic check covers every path of the ABI and the tick,
    // not only those this scenario's constants reach.
    let config = core::hint::black_box(RolloverConfig {
        seed: SCENARIO_SEED,
        interval_s: 0.02,
        drift: 0.02,
        sigma: 0.1,
        frozen_after_ticks: FROZEN_AFTER,
        explore_ticks: EXPLORE_TICKS,
        consolidation_ops_per_tick: CONSOLIDATION_OPS,
    });
    // SAFETY: `config` is a valid, live RolloverConfig.
    let status = unsafe { rollover_init(&config) };
    if status != Status::Ok as i32 {
        report.error = status;
        return report;
    }
    let mut recorder = Recorder { encoder: TraceEncoder::new(), buf: [0; MAX_WRITE_BYTES], sink };
    recorder.header(&config);
    let mut plant = ToyPlant::new();
    let mut digest = FrameDigest::new();
    let mut out =
        RolloverCommandFrame { seq: 0, status: 0, theta_rad: 0.0, mode: 0, activation: [0.0; 146] };
    let mut frame = plant.frame();
    let mut injector = FaultInjector { frozen: None, previous: frame };
    // The mode the controller is in when the next frame arrives (for the per-mode markers).
    let mut mode_before = Mode::Explore as u32;
    let mut rested = 0u32;
    for t in 1..=SCENARIO_TICKS {
        let (sent, duplicate) = injector.frame_to_send(t, frame, &mut plant, &mut report.injected);
        // SAFETY: `sent` and `out` are valid and live for the call.
        marker_tick_start();
        let status = unsafe { rollover_tick(core::hint::black_box(&sent), &mut out) };
        marker_tick_end();
        mark_end(mode_before);
        if status < 0 {
            report.error = status;
            return report;
        }
        let (command, theta) = core_frame(&out);
        // One digest, the replay's: the report, its checkpoints and the trace's end marker.
        digest.absorb(&command, theta);
        let received =
            SensorFrame { seq: sent.seq, time_us: sent.time_us, gravity_head: sent.gravity_head };
        // The ABI only reports modes the controller has.
        let mode = u8::try_from(out.mode).ok().and_then(Mode::from_code).unwrap_or(Mode::Explore);
        recorder.record(&Record::Tick(TickRecord::new(&received, &command, theta, mode)));
        report.account(t, &digest, plant.theta(), out.mode);
        mode_before = out.mode;
        // After the automatic consolidation the controller rests: after REST_TICKS, play the
        // first chain of two states it has a primitive for, once; when that is over, rest
        // until the end.
        if out.mode == Mode::Rest as u32 {
            rested += 1;
        }
        if out.mode == Mode::Rest as u32
            && report.executed == 0
            && rested >= REST_TICKS
            && let Some(request) = report.play_first_chain()
        {
            mode_before = Mode::Execute as u32;
            recorder.record(&Record::Request { tick: t as u64, request });
        }
        if !duplicate {
            injector.previous = sent;
            frame = plant.tick(&out.activation);
        }
        report.ticks = t;
    }
    report.digest = digest.value();
    recorder.record(&Record::End {
        ticks: report.ticks as u64,
        records: recorder.encoder.records(),
        output_digest: digest.value(),
    });
    // SAFETY: `report.faults` is a valid buffer of ROLLOVER_FAULT_KINDS u32.
    let status =
        unsafe { rollover_fault_counters(report.faults.as_mut_ptr(), ROLLOVER_FAULT_KINDS) };
    if status != Status::Ok as i32 {
        report.error = status;
    }
    report
}

impl core::fmt::Display for Report {
    /// The lines the image prints and the host test parses.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        writeln!(f, "ticks {}", self.ticks)?;
        for (i, c) in self.checkpoints.iter().enumerate() {
            writeln!(f, "checkpoint {} {:016x}", (i as u32 + 1) * CHECKPOINT_EVERY, c)?;
        }
        write!(f, "faults")?;
        for n in &self.faults {
            write!(f, " {n}")?;
        }
        writeln!(f)?;
        write!(f, "injected")?;
        for n in &self.injected {
            write!(f, " {n}")?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "quadrants {} {} {} {}",
            self.quadrant_ticks[0],
            self.quadrant_ticks[1],
            self.quadrant_ticks[2],
            self.quadrant_ticks[3]
        )?;
        writeln!(
            f,
            "modes {} {} {} {}",
            self.mode_ticks[0], self.mode_ticks[1], self.mode_ticks[2], self.mode_ticks[3]
        )?;
        writeln!(f, "chain {} {} executed {}", self.chain[0], self.chain[1], self.executed)?;
        writeln!(f, "error {}", self.error)?;
        writeln!(f, "digest {:016x}", self.digest)
    }
}
