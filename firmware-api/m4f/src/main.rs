//! The Cortex-M4F image: runs the on-target scenario ([`rollover_firmware_api::scenario`])
//! under `qemu-system-arm -machine mps2-an386 -cpu cortex-m4`, prints its report over
//! semihosting and exits with status 0 (or 1 if a call failed).
//!
//! Log records of the core (`log` facade) are forwarded over semihosting too.
//!
//! Run: `cargo build --release -p rollover-m4f --target thumbv7em-none-eabihf`, then
//! `qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic
//!  -semihosting-config enable=on,target=native -kernel target/thumbv7em-none-eabihf/release/rollover-m4f`.
#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
mod target {
    use cortex_m_rt::entry;
    use cortex_m_semihosting::{debug, hprint, hprintln};
    use rollover_firmware_api::scenario;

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

    #[entry]
    fn main() -> ! {
        if log::set_logger(&LOGGER).is_ok() {
            log::set_max_level(log::LevelFilter::Info);
        }
        let report = scenario::run();
        hprint!("{}", report);
        if report.error == 0 {
            debug::exit(debug::EXIT_SUCCESS);
        } else {
            debug::exit(debug::EXIT_FAILURE);
        }
        loop {
            cortex_m::asm::wfi();
        }
    }

    // Panic-freedom, proven at link time: this handler calls a function that exists nowhere,
    // so the image links only if the optimiser removed every call to it, i.e. if no panic
    // path is reachable from `main` (the scenario, the C ABI and every controller tick).
    // A link error naming `rollover_panic_path_is_reachable` means some change introduced
    // a reachable panic; `cargo build --release` with `-C link-arg=--no-gc-sections` and
    // the map file show where.
    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
        unsafe extern "C" {
            fn rollover_panic_path_is_reachable() -> !;
        }
        // SAFETY: never executed: the symbol is undefined, so an image in which this call
        // survives optimisation does not link.
        unsafe { rollover_panic_path_is_reachable() }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "rollover-m4f is the Cortex-M4F image: build it with \
         `cargo build --release -p rollover-m4f --target thumbv7em-none-eabihf`"
    );
    std::process::exit(2);
}
