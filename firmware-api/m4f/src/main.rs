//! The Cortex-M4F image: runs the on-target scenario ([`rollover_firmware_api::scenario`])
//! under `qemu-system-arm -machine mps2-an386 -cpu cortex-m4`, prints its report over
//! semihosting and exits with status 0 (or 1 if a call failed).
//!
//! Log records of the core (`log` facade) are forwarded over semihosting too. The other
//! images of this crate (`src/bin/`): `rollover-m4f-replay` replays a recorded trace read
//! from a host file, `rollover-m4f-pil` is the controller in the loop of the host's body over
//! UART0.
//!
//! Run: `cargo build --release -p rollover-m4f --target thumbv7em-none-eabihf`, then
//! `qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic
//!  -semihosting-config enable=on,target=native -kernel target/thumbv7em-none-eabihf/release/rollover-m4f`.
//!
//! The same source builds for the other Cortex-M targets (`build.rs` picks the board's memory
//! map): thumbv8m.main-none-eabihf (Cortex-M33 with FPU) runs under `-machine mps2-an505 -cpu
//! cortex-m33`; thumbv6m-none-eabi (ARMv6-M, no FPU: Cortex-M0/M0+) runs under `-machine
//! mps2-an385 -cpu cortex-m3`, since QEMU models no Cortex-M0+ board with enough RAM and
//! ARMv6-M code is a subset of ARMv7-M: that checks thumbv6m code on a Cortex-M3 core, not an
//! M0+ part.
#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
mod semihosting;
#[cfg(target_os = "none")]
mod stack;

#[cfg(target_os = "none")]
mod target {
    use crate::stack;
    use cortex_m_rt::entry;
    use cortex_m_semihosting::{debug, hprint, hprintln};
    use rollover_firmware_api::scenario;

    /// Name of the trace file the image writes in QEMU's working directory.
    const TRACE_FILE: &str = "m4f-trace.bin\0";
    /// Bytes buffered before each semihosting write (one host call per 4 KiB).
    const CHUNK: usize = 4096;

    /// A host file opened over semihosting, written through a RAM buffer.
    struct HostFile {
        fd: usize,
        buf: [u8; CHUNK],
        len: usize,
        failed: bool,
    }

    impl HostFile {
        fn create(name: &str) -> Option<Self> {
            // SAFETY: SYS_OPEN reads `name` (nul-terminated, length without the nul) and
            // returns a handle or -1; the pointer is valid for the call.
            let fd = unsafe {
                cortex_m_semihosting::syscall!(
                    OPEN,
                    name.as_ptr(),
                    cortex_m_semihosting::nr::open::W_TRUNC_BINARY,
                    name.len() - 1
                )
            };
            (fd as isize != -1).then_some(Self { fd, buf: [0; CHUNK], len: 0, failed: false })
        }

        fn write(&mut self, mut bytes: &[u8]) {
            // Written with get/split_at on proven lengths: the image links only if no panic
            // path remains.
            while !bytes.is_empty() {
                let free = self.buf.get_mut(self.len..).unwrap_or(&mut []);
                let n = free.len().min(bytes.len());
                let (head, tail) = bytes.split_at(n);
                if let Some(dst) = free.get_mut(..n) {
                    dst.copy_from_slice(head);
                }
                self.len += n;
                bytes = tail;
                if self.len >= CHUNK {
                    self.flush();
                }
            }
        }

        fn flush(&mut self) {
            if self.len > 0 {
                // SAFETY: SYS_WRITE reads `len` bytes of `buf`, valid for the call; it returns
                // the number of bytes NOT written.
                let left = unsafe {
                    cortex_m_semihosting::syscall!(WRITE, self.fd, self.buf.as_ptr(), self.len)
                };
                self.failed |= left != 0;
                self.len = 0;
            }
        }

        fn close(mut self) -> bool {
            self.flush();
            // SAFETY: closes the handle SYS_OPEN returned.
            let r = unsafe { cortex_m_semihosting::syscall!(CLOSE, self.fd) };
            !self.failed && r == 0
        }
    }

    #[entry]
    fn main() -> ! {
        stack::paint();
        crate::semihosting::install_logger();
        // The run is recorded as a trace in QEMU's working directory, for the host to replay.
        let mut file = HostFile::create(TRACE_FILE);
        // The first bytes (the trace header) come right after `rollover_init`: the stack
        // peak so far is the initialisation's; then the stack is painted again, and the final
        // scan gives the peak of the ticks (every mode).
        let mut init_peak = None;
        let report = scenario::run_recording(&mut |bytes| {
            if init_peak.is_none() {
                init_peak = Some(stack::peak_bytes());
                stack::paint();
            }
            if let Some(f) = file.as_mut() {
                f.write(bytes);
            }
        });
        let recorded = file.map(HostFile::close).unwrap_or(false);
        // A log-format line (the host test compares only the report lines): read by
        // scripts/m4f-size.sh.
        crate::semihosting::info(
            "m4f",
            format_args!(
                "stack peak {} bytes (rollover_init {} bytes)",
                stack::peak_bytes(),
                init_peak.unwrap_or(0)
            ),
        );
        hprint!("{}", report);
        hprintln!("trace {}", if recorded { "written" } else { "failed" });
        if report.error == 0 && recorded {
            debug::exit(debug::EXIT_SUCCESS);
        } else {
            debug::exit(debug::EXIT_FAILURE);
        }
        loop {
            cortex_m::asm::wfi();
        }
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
