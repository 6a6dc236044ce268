//! Cross-crate tests live in `tests/tests/`; this library holds what the on-target ones
//! share: building the microcontroller images and running them under QEMU.

// Test support: a failure here is a failed test, with the reason.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod qemu;
