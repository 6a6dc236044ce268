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
        loop {}
    }

    #[panic_handler]
    fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
        hprintln!("panic: {}", info);
        debug::exit(debug::EXIT_FAILURE);
        loop {}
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
