//! What the Cortex-M4F images share: the `log` records of the core forwarded over
//! semihosting, and the panic handler that proves at link time that no panic path remains.
//! (`src/main.rs` declares it as a module, the images of `src/bin/` by path.)

use cortex_m_semihosting::hprintln;

/// Forwards `log` records over semihosting, one line each.
struct SemihostingLogger;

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

static LOGGER: SemihostingLogger = SemihostingLogger;

/// Installs the semihosting logger at level Info (once; later calls change nothing).
pub fn install_logger() {
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log::LevelFilter::Info);
    }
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
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
