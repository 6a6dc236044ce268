//! # rollover-core
//!
//! The allocation-free, `no_std` controller of the rollover scenario: a rebuild, as an
//! embedded real-time controller, of Mori & Kuniyoshi, "A cognitive developmental scenario of
//! transitional motor primitives acquisition" (EpiRob 2007). A simulated 5-month-old explores
//! with random-walk muscle commands, learns the stable states of its head direction, memorises
//! the movements between them, extracts the muscles that matter, and replays them as motor
//! primitives.
//!
//! ## One tick, in data order
//! Everything happens in [`Controller::tick`], once per 20 ms sensor frame:
//! - [`sense`]: the [`SensorFrame`] (sequence number, time, gravity in the head frame) passes
//!   the [`sense::FrameGate`]; a bad one becomes a [`Fault`], is counted, and is answered with
//!   the safe command; a good one gives theta ([`sense::head_direction`]), the floor direction
//!   seen from the face, in [0, 2 pi);
//! - [`command`]: the [`RandomWalkDrift`] generator (eq. 1-3) gives the M muscle commands,
//!   drawn with [`rng`]'s f32 ziggurat so that the bits are the same on every target;
//! - [`memory`]: departures from stable states become trials (success or failure, Fig. 10),
//!   stored as generator snapshots that regenerate their 101 command columns bit for bit;
//! - [`density`]: theta enters a 1-degree histogram (the paper's 3600 bins grouped by ten); a
//!   wrapped-normal mixture is refitted by EM with MDL model order, a bounded slice per tick;
//! - [`states`]: the mixture's peaks, regions and labels (A, B, C, ...), scanned in slices;
//! - [`trace`]: outputs can be digested for bit-exact comparisons ([`digest`]: the learned
//!   state too).
//!
//! The layers, the tick contract, the paper's sections by module and the reason for every
//! capacity are in the project's `docs/DESIGN.md`.
//!
//! ## A tick, in code
//! ```
//! use rollover_core::{Controller, ControllerConfig, Fault, Mode, SensorFrame, MUSCLES};
//!
//! // A few hundred kilobytes: a firmware builds it in place in a `static` with
//! // `Controller::new_in`; a host boxes it.
//! let mut controller =
//!     Box::new(Controller::<MUSCLES>::new(ControllerConfig::default()).expect("valid defaults"));
//! for seq in 0..50u32 {
//!     // Every 20 ms: gravity in the head frame (x anterior, y left, z cranial), here lying on
//!     // the left side (theta = pi / 2) with a little sensor noise.
//!     let noise = (seq % 3) as f32 * 1e-3;
//!     let frame = SensorFrame { seq, time_us: u64::from(seq) * 20_000, gravity_head: [0.0, 9.8, noise] };
//!     let out = controller.tick(&frame);
//!     assert_eq!(out.fault, None);
//!     // Hold out.activation (146 commands in [0, 1]) until the next frame.
//!     assert!(out.activation.iter().all(|a| (0.0..=1.0).contains(a)));
//! }
//! assert_eq!(controller.mode(), Mode::Explore);
//! assert!((controller.theta().unwrap() - core::f32::consts::FRAC_PI_2).abs() < 1e-3);
//!
//! // A bad frame is a fault: counted, answered with the safe command, learned from never.
//! let bad = SensorFrame { seq: 50, time_us: 50 * 20_000, gravity_head: [f32::NAN, 9.8, 0.0] };
//! let out = controller.tick(&bad);
//! assert_eq!(out.fault, Some(Fault::NonFinite));
//! assert!(out.activation.iter().all(|&a| a == 0.0));
//! assert_eq!(controller.faults().get(Fault::NonFinite), 1);
//! ```
//!
//! ## Guarantees
//! - No heap, no `unsafe`, no panics on the tick path: every size is a constant in [`config`]
//!   or the const generic `M`.
//! - Why the code reads `.get(i)` and `.get(..n).unwrap_or(..)`, never `x[i]`: an index the
//!   optimiser cannot prove in bounds keeps a bounds-check panic, and the Cortex-M4F image
//!   is linked with a panic handler that calls a symbol defined nowhere
//!   (`firmware-api/m4f/src/semihosting.rs`), so any panic path left reachable from a tick,
//!   the C ABI or the trace reader fails the link of the image. Slice methods that assert
//!   (`swap`, `copy_from_slice`) are used only where the operands were just checked; tests
//!   may index freely. `Bounded` (bounded.rs) writes the checked bounded list once.
//! - f32 only. Every square root, rounding and transcendental function (sqrtf, hypotf,
//!   floorf, roundf, atan2f, expf, logf, ...) is called as `libm::name`, by path; the one
//!   exception is exp, ln and sincos in the density's hot loops, which are [`math`]'s f32
//!   versions (Cephes polynomials in plain f32 arithmetic). Neither depends on a platform
//!   libm or on FMA contraction (Rust never fuses), so the same inputs give the same output
//!   bits on x86_64 and on a Cortex-M4F (checked under QEMU by the workspace tests).
//! - Events (faults, mode changes) are logged through the `log` facade; the caller installs
//!   whatever logger its platform has.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

mod bounded;
pub mod bytes;
pub mod command;
pub mod config;
pub mod consolidate;
pub mod controller;
pub mod density;
pub mod digest;
pub mod executor;
pub mod fisher;
pub mod learning;
pub mod math;
pub mod memory;
pub mod primitive;
pub mod replay;
pub mod rng;
pub mod sense;
pub mod states;
mod tagged;
#[cfg(test)]
mod test_support;
pub mod trace;

pub use command::{DriftParams, GeneratorSnapshot, ParamError, RandomWalkDrift};
pub use config::MUSCLES;
pub use controller::{CommandFrame, ConfigError, Controller, ControllerConfig, Mode};
pub use sense::{Fault, FaultCounters, SensorFrame};
pub use trace::FrameDigest;
