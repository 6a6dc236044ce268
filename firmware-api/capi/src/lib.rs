//! `librollover_capi.a`: the C ABI of [`rollover_firmware_api::ffi`] as a static library,
//! declared by `firmware-api/include/rollover.h`.
//!
//! Build for a microcontroller: `cargo build --release -p rollover-capi --target
//! thumbv7em-none-eabihf`; for a host program: `cargo build --release -p rollover-capi`.
//! On a bare-metal target the library brings a panic handler that halts; the controller's
//! tick has no panic path (the Cortex-M4F image proves it at link time), so it is never
//! reached from the ABI.
#![no_std]

pub use rollover_firmware_api::ffi::{
    rollover_fault_counters, rollover_init, rollover_muscles, rollover_request, rollover_tick,
    rollover_ticks,
};

// On a host the static library links into a C program that has the platform's C runtime;
// std supplies the panic runtime there.
#[cfg(not(target_os = "none"))]
extern crate std;

#[cfg(target_os = "none")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {
        core::hint::spin_loop();
    }
}
