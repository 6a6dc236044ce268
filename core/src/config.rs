//! Every fixed size and timing constant of the controller, with the reason for its value.
//!
//! Buffers are sized by these constants or by the const generic `M` (number of muscles), so the
//! controller's memory is known at compile time and nothing grows at run time.

/// Number of muscles of the paper's infant model (198 minus the neck and trunk muscles that
/// were removed to hold the head still, section 3.1). The controller is generic over `M`;
/// this is the value the host simulation, the firmware API and the benchmarks use.
pub const MUSCLES: usize = 146;

/// Control period Delta t in milliseconds (paper, section 3.2): one [`crate::Controller::tick`]
/// per 20 ms of the plant's time.
pub const TICK_MS: u32 = 20;

/// Control period Delta t in seconds.
pub const TICK_S: f32 = 0.02;

/// Ticks per second of plant time (1 / Delta t).
pub const TICKS_PER_SECOND: u32 = 1000 / TICK_MS;
