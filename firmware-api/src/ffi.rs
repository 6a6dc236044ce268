//! The C ABI: one controller in static storage, driven through plain C structs.
//!
//! Threading: the controller is a single static object. Calls must not run concurrently;
//! a call that finds another in progress (an interrupt handler re-entering the main loop's
//! tick, say) returns [`Status::ErrBusy`] instead of touching the controller. Memory: the
//! controller lives in `.bss` (see BENCHMARKS.md for its size); nothing is allocated.
//!
//! Every function returns an `int32_t` [`Status`]; see `include/rollover.h`.

use crate::{FirmwareController, MUSCLES, Status};
use core::cell::UnsafeCell;
use core::mem::MaybeUninit;
// The slot's guard needs compare-and-swap, which ARMv6-M (thumbv6m: Cortex-M0/M0+, RP2040)
// lacks. There it comes from `portable-atomic` over a `critical-section` (the firmware
// provides the implementation: cortex-m's single-core one, or a multi-core-safe one such as
// the RP2040 HAL's spinlock, since that part has two cores). Every target with a native CAS
// keeps `core`'s atomics, so its code is unchanged.
#[cfg(target_has_atomic = "8")]
use core::sync::atomic::{AtomicU8, Ordering};
#[cfg(not(target_has_atomic = "8"))]
use portable_atomic::{AtomicU8, Ordering};
use rollover_core::controller::{Chain, Request};
use rollover_core::{ControllerConfig, DriftParams, Fault, SensorFrame};

/// Number of muscles of every command frame (equals `rollover_core::MUSCLES`).
pub const ROLLOVER_MUSCLES: usize = 146;
/// Number of fault kinds `rollover_fault_counters` reports.
pub const ROLLOVER_FAULT_KINDS: usize = 7;

const _: () = assert!(ROLLOVER_MUSCLES == MUSCLES);
const _: () = assert!(ROLLOVER_FAULT_KINDS == Fault::COUNT);

/// Configuration passed to `rollover_init`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RolloverConfig {
    /// Seed of the exploration generator.
    pub seed: u64,
    /// Delta t, the interval between command changes, in seconds (a whole multiple of
    /// 0.02; the paper: 0.02).
    pub interval_s: f32,
    /// B, the drift per step in command units (>= 0; the paper: 0.02).
    pub drift: f32,
    /// sigma, the step deviation in command units (> 0; the paper: 0.1).
    pub sigma: f32,
    /// Frames with a bit-identical gravity vector before the sensor counts as frozen
    /// (0 = never; 1 is refused; the default of the Rust API is 25).
    pub frozen_after_ticks: u32,
    /// Valid exploration ticks after which the controller consolidates by itself (0 = only
    /// on `rollover_request(ROLLOVER_REQUEST_CONSOLIDATE, ...)`).
    pub explore_ticks: u64,
    /// Consolidation work per tick, in Fisher-map operations (> 0; the Rust API's default is
    /// 4,000).
    pub consolidation_ops_per_tick: u32,
}

impl RolloverConfig {
    /// The Rust API's configuration this C configuration stands for: its fields, the rest at
    /// [`ControllerConfig::default`] (what `rollover_init` configures, and what a trace of the
    /// run records in its header).
    pub fn controller_config(&self) -> ControllerConfig {
        ControllerConfig {
            seed: self.seed,
            drift: DriftParams {
                interval_s: self.interval_s,
                drift: self.drift,
                sigma: self.sigma,
            },
            frozen_after_ticks: self.frozen_after_ticks,
            explore_ticks: self.explore_ticks,
            consolidation_ops_per_tick: self.consolidation_ops_per_tick,
            ..ControllerConfig::default()
        }
    }
}

/// `rollover_request` kinds.
pub const ROLLOVER_REQUEST_EXPLORE: u32 = 0;
/// Compute the Fisher maps and primitives (a bounded slice per tick).
pub const ROLLOVER_REQUEST_CONSOLIDATE: u32 = 1;
/// Rest: the safe command.
pub const ROLLOVER_REQUEST_REST: u32 = 2;
/// Play the chain of states given in `labels` (0 = A).
pub const ROLLOVER_REQUEST_EXECUTE: u32 = 3;

/// One sensor frame, every 20 ms.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RolloverSensorFrame {
    /// Sequence number, +1 per tick (wrapping).
    pub seq: u32,
    /// Sampling time in microseconds on the plant's clock; due every 20,000 us, a frame more
    /// than 5,000 us off its slot is a late tick (overrun).
    pub time_us: u64,
    /// Gravity in the head frame: x anterior (out of the face), y left, z cranial. Any unit.
    pub gravity_head: [f32; 3],
}

/// The commands of one tick, written by `rollover_tick`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RolloverCommandFrame {
    /// Sequence number of the sensor frame this answers.
    pub seq: u32,
    /// Status of the tick: 0, or the positive fault code when the safe command was written.
    pub status: i32,
    /// Head direction theta in radians, [0, 2 pi); -1 when the frame was rejected.
    pub theta_rad: f32,
    /// The controller's mode after the tick (0 = explore).
    pub mode: u32,
    /// Normalised command of each muscle in [0, 1], held for the 20 ms tick.
    pub activation: [f32; ROLLOVER_MUSCLES],
}

/// Lifecycle of the static controller.
const EMPTY: u8 = 0;
const READY: u8 = 1;
const BUSY: u8 = 2;

/// The static controller and its guard. `state` is the only way in: a call owns the
/// controller exactly while it has moved `state` to `BUSY`.
struct Slot {
    state: AtomicU8,
    controller: UnsafeCell<MaybeUninit<FirmwareController>>,
}

// SAFETY: all access to `controller` goes through `Slot::with`/`Slot::init`, which take
// exclusive ownership by a compare-exchange of `state` to BUSY, so no two threads or
// interrupt levels touch it at once.
unsafe impl Sync for Slot {}

static SLOT: Slot =
    Slot { state: AtomicU8::new(EMPTY), controller: UnsafeCell::new(MaybeUninit::uninit()) };

impl Slot {
    /// Runs `f` on the initialised controller, or reports why it cannot.
    fn with<R>(&self, f: impl FnOnce(&mut FirmwareController) -> R) -> Result<R, Status> {
        match self.state.compare_exchange(READY, BUSY, Ordering::Acquire, Ordering::Relaxed) {
            Ok(_) => {}
            Err(BUSY) => return Err(Status::ErrBusy),
            Err(_) => return Err(Status::ErrNotInitialized),
        }
        // SAFETY: state was READY, so the controller is initialised, and we hold BUSY, so
        // this is the only reference until we store READY again.
        let controller = unsafe { (*self.controller.get()).assume_init_mut() };
        let r = f(controller);
        self.state.store(READY, Ordering::Release);
        Ok(r)
    }

    /// (Re)initialises the controller in place.
    fn init(&self, config: ControllerConfig) -> Status {
        let previous = self.state.swap(BUSY, Ordering::Acquire);
        if previous == BUSY {
            return Status::ErrBusy;
        }
        // SAFETY: we hold BUSY, so nothing else references the slot. Building into the
        // MaybeUninit (in place: no copy of the controller on the stack) does not drop the
        // previous value, which is fine: Controller owns no resources (no heap, no handles).
        let slot = unsafe { &mut *self.controller.get() };
        if FirmwareController::new_in(slot, config).is_err() {
            self.state.store(previous, Ordering::Release);
            return Status::ErrConfig;
        }
        self.state.store(READY, Ordering::Release);
        Status::Ok
    }
}

/// Initialises (or re-initialises) the controller.
///
/// Returns 0, `ROLLOVER_STATUS_ERR_NULL` (-1) if `config` is null, `ROLLOVER_STATUS_ERR_CONFIG` (-3) if the
/// parameters are invalid (the previous controller, if any, is kept), `ROLLOVER_STATUS_ERR_BUSY` (-4).
///
/// # Safety
/// `config` is null or points to a valid `RolloverConfig`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn rollover_init(config: *const RolloverConfig) -> i32 {
    // SAFETY: the caller guarantees `config` is null or valid; `as_ref` handles null.
    let Some(c) = (unsafe { config.as_ref() }) else {
        return Status::ErrNull as i32;
    };
    SLOT.init(c.controller_config()) as i32
}

/// One 20 ms tick: reads `frame`, writes the commands to `out`.
///
/// Returns 0 or a positive fault code (the frame was rejected; `out` holds the safe command,
/// all muscles 0), or a negative error (nothing written): `ROLLOVER_STATUS_ERR_NULL`,
/// `ROLLOVER_STATUS_ERR_NOT_INITIALIZED`, `ROLLOVER_STATUS_ERR_BUSY`.
///
/// # Safety
/// `frame` is null or points to a valid `RolloverSensorFrame`; `out` is null or points to
/// writable memory for one `RolloverCommandFrame`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn rollover_tick(
    frame: *const RolloverSensorFrame,
    out: *mut RolloverCommandFrame,
) -> i32 {
    // SAFETY: the caller guarantees validity or null; `as_ref`/`as_mut` handle null.
    let (Some(frame), Some(out)) = (unsafe { frame.as_ref() }, unsafe { out.as_mut() }) else {
        return Status::ErrNull as i32;
    };
    let sensor =
        SensorFrame { seq: frame.seq, time_us: frame.time_us, gravity_head: frame.gravity_head };
    let result = SLOT.with(|c| {
        // The commands go straight into the caller's frame (no copy of the 146 floats).
        let fault = c.tick_into(&sensor, &mut out.activation);
        let status = Status::from_fault(fault) as i32;
        out.seq = sensor.seq;
        out.status = status;
        out.theta_rad = c.theta().unwrap_or(-1.0);
        out.mode = c.mode() as u32;
        status
    });
    result.unwrap_or_else(|e| e as i32)
}

/// Copies the fault counters (rejected frames per kind, in `Fault` code order: non-finite,
/// zero gravity, axis-aligned, sequence gap, sequence repeat, overrun, frozen) into
/// `out[0..ROLLOVER_FAULT_KINDS]`.
///
/// Returns 0, or `ROLLOVER_STATUS_ERR_NULL`, `ROLLOVER_STATUS_ERR_BUFFER_TOO_SMALL` (len <
/// `ROLLOVER_FAULT_KINDS`), `ROLLOVER_STATUS_ERR_NOT_INITIALIZED`, `ROLLOVER_STATUS_ERR_BUSY`.
///
/// # Safety
/// `out` is null or points to `len` writable `uint32_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn rollover_fault_counters(out: *mut u32, len: usize) -> i32 {
    if out.is_null() {
        return Status::ErrNull as i32;
    }
    if len < ROLLOVER_FAULT_KINDS {
        return Status::ErrBufferTooSmall as i32;
    }
    // SAFETY: non-null and, by the caller's guarantee, valid for `len` >= FAULT_KINDS writes.
    let out = unsafe { core::slice::from_raw_parts_mut(out, ROLLOVER_FAULT_KINDS) };
    match SLOT.with(|c| *c.faults().as_array()) {
        Ok(counts) => {
            out.copy_from_slice(&counts);
            Status::Ok as i32
        }
        Err(e) => e as i32,
    }
}

/// Asks the controller to change mode before the next tick: `kind` is one of
/// `ROLLOVER_REQUEST_*`; for `ROLLOVER_REQUEST_EXECUTE`, `labels[0..len]` are the states to
/// visit (2 to 9 labels, 0 = A), otherwise `labels` may be null.
///
/// Returns 0, `ROLLOVER_STATUS_ERR_NULL`, `ROLLOVER_STATUS_ERR_REQUEST` (unknown kind, bad
/// chain, no primitives yet; the mode is unchanged), `ROLLOVER_STATUS_ERR_NOT_INITIALIZED`,
/// `ROLLOVER_STATUS_ERR_BUSY`.
///
/// # Safety
/// `labels` is null or points to `len` readable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn rollover_request(kind: u32, labels: *const u8, len: usize) -> i32 {
    let request = match kind {
        ROLLOVER_REQUEST_EXPLORE => Request::Explore,
        ROLLOVER_REQUEST_CONSOLIDATE => Request::Consolidate,
        ROLLOVER_REQUEST_REST => Request::Rest,
        ROLLOVER_REQUEST_EXECUTE => {
            if labels.is_null() {
                return Status::ErrNull as i32;
            }
            // SAFETY: non-null and, by the caller's guarantee, valid for `len` bytes.
            let labels = unsafe { core::slice::from_raw_parts(labels, len) };
            match Chain::new(labels) {
                Some(chain) => Request::Execute(chain),
                None => return Status::ErrRequest as i32,
            }
        }
        _ => return Status::ErrRequest as i32,
    };
    match SLOT.with(|c| c.request(request)) {
        Ok(Ok(())) => Status::Ok as i32,
        Ok(Err(_)) => Status::ErrRequest as i32,
        Err(e) => e as i32,
    }
}

/// Number of muscles the library was built for (146).
#[unsafe(no_mangle)]
pub extern "C" fn rollover_muscles() -> u32 {
    ROLLOVER_MUSCLES as u32
}

/// Ticks run since the last `rollover_init` (0 if never initialised or busy).
#[unsafe(no_mangle)]
pub extern "C" fn rollover_ticks() -> u64 {
    SLOT.with(|c| c.ticks()).unwrap_or(0)
}

/// The Rust side of the same static controller: (re)initialises it with a complete
/// configuration (every field of [`ControllerConfig`], where `rollover_init` takes the C
/// struct's few and defaults the rest), in place like `rollover_init`. Returns
/// [`Status::Ok`], [`Status::ErrConfig`] (the previous controller, if any, is kept) or
/// [`Status::ErrBusy`]. The Cortex-M4F image replays a recorded trace with the trace's own
/// configuration through it.
pub fn init_static(config: ControllerConfig) -> Status {
    SLOT.init(config)
}

/// Runs `f` on the static controller (initialised by `rollover_init` or [`init_static`]);
/// [`Status::ErrNotInitialized`] or [`Status::ErrBusy`] when it cannot.
pub fn with_static<R>(f: impl FnOnce(&mut FirmwareController) -> R) -> Result<R, Status> {
    SLOT.with(f)
}
