//! The RISC-V image (riscv32imac-unknown-none-elf: RV32IMAC, no FPU, as on ESP32-C3 or
//! GD32VF103): runs the on-target scenario ([`rollover_firmware_api::scenario`]) under
//! `qemu-system-riscv32 -machine virt -bios none`, prints its report over semihosting and
//! exits with status 0 (or 1 if a call failed). The report is the Cortex-M4F image's, line for
//! line; the logger, the link-time panic proof and the stack painting are that image's too
//! (`firmware-api/m4f/src/semihosting.rs` and `stack.rs`, by path). Unlike it, this image
//! writes no trace file: the report's digest covers every output bit.
//!
//! Run: `cargo build --release -p rollover-rv32 --target riscv32imac-unknown-none-elf`, then
//! `qemu-system-riscv32 -machine virt -bios none -nographic
//!  -semihosting-config enable=on,target=native -kernel target/riscv32imac-unknown-none-elf/release/rollover-rv32`.
#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
#[path = "../../m4f/src/semihosting.rs"]
mod semihosting;
#[cfg(target_os = "none")]
#[path = "../../m4f/src/stack.rs"]
mod stack;

#[cfg(target_os = "none")]
mod target {
    use crate::{semihosting, stack};
    use riscv_semihosting::{debug, hprint};
    use rollover_firmware_api::scenario;

    #[riscv_rt::entry]
    fn main() -> ! {
        stack::paint();
        semihosting::install_logger();
        // The first bytes (the trace header) come right after `rollover_init`: the stack peak
        // so far is the initialisation's; then the stack is painted again, and the final scan
        // gives the peak of the ticks (every mode). The trace itself is dropped.
        let mut init_peak = None;
        let report = scenario::run_recording(&mut |_| {
            if init_peak.is_none() {
                init_peak = Some(stack::peak_bytes());
                stack::paint();
            }
        });
        semihosting::info(
            "rv32",
            format_args!(
                "stack peak {} bytes (rollover_init {} bytes)",
                stack::peak_bytes(),
                init_peak.unwrap_or(0)
            ),
        );
        hprint!("{}", report);
        debug::exit(if report.error == 0 { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
        loop {
            riscv::asm::wfi();
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "rollover-rv32 is the RISC-V image: build it with \
         `cargo build --release -p rollover-rv32 --target riscv32imac-unknown-none-elf`"
    );
    std::process::exit(2);
}
