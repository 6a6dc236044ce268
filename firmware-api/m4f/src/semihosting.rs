//! What every image shares: the `log` records of the core forwarded over semihosting, and the
//! panic handler that proves at link time that no panic path remains. Arm (cortex-m-semihosting)
//! and RISC-V (riscv-semihosting) speak the same semihosting calls, so one file serves both:
//! `src/main.rs` declares it as a module, `src/bin/rollover-m4f-replay.rs`,
//! `src/bin/rollover-m4f-pil.rs` and `firmware-api/rv32/src/main.rs` by path.

#[cfg(target_arch = "arm")]
use cortex_m_semihosting as sh;
#[cfg(target_arch = "riscv32")]
use riscv_semihosting as sh;
use sh::hprintln;

/// Forwards `log` records over semihosting, one line each.
#[cfg(target_has_atomic = "ptr")]
struct SemihostingLogger;

#[cfg(target_has_atomic = "ptr")]
impl log::Log for SemihostingLogger {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        metadata.level() <= log::Level::Info
    }
    fn log(&self, record: &log::Record<'_>) {
        if self.enabled(record.metadata()) {
            hprintln!("log {} {}: {}", record.level(), record.target(), record.args());
        }
    }
    fn flush(&self) {}
}

#[cfg(target_has_atomic = "ptr")]
static LOGGER: SemihostingLogger = SemihostingLogger;

/// Installs the semihosting logger at level Info (once; later calls change nothing).
///
/// Not on ARMv6-M (thumbv6m): without compare-and-swap `log` offers only `set_logger_racy`,
/// whose `unreachable!` for a concurrent initialisation the optimiser cannot remove, and the
/// link-time proof below admits no panic path. The core's records are not forwarded there;
/// the image's own lines go through [`info`], which needs no logger.
pub fn install_logger() {
    #[cfg(target_has_atomic = "ptr")]
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log::LevelFilter::Info);
    }
}

/// Prints one of the image's own lines in the logger's format (`log INFO target: ...`),
/// with or without an installed logger, so that host tools read it the same on every target.
#[allow(dead_code, reason = "the replay image prints no such line")]
pub fn info(target: &str, args: core::fmt::Arguments<'_>) {
    hprintln!("log INFO {}: {}", target, args);
}

// Panic-freedom, proven at link time: this handler calls a function that exists nowhere,
// so the image links only if the optimiser removed every call to it, i.e. if no panic
// path is reachable from `main` (the scenario, the C ABI and every controller tick; the
// trace reader and the replay in the replay image; the link's decoder and encoder in the
// processor-in-the-loop image).
// A link error naming `rollover_panic_path_is_reachable` means some change introduced
// a reachable panic. To find it, build with `--features find-panics` (a halting handler)
// and look for the callers of `core::panicking::*` in
// `llvm-objdump -d --demangle` of the image.
#[cfg(not(feature = "find-panics"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    unsafe extern "C" {
        fn rollover_panic_path_is_reachable() -> !;
    }
    // SAFETY: never executed: the symbol is undefined, so an image in which this call
    // survives optimisation does not link.
    unsafe { rollover_panic_path_is_reachable() }
}

#[cfg(feature = "find-panics")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    sh::debug::exit(sh::debug::EXIT_FAILURE);
    loop {
        core::hint::spin_loop();
    }
}
