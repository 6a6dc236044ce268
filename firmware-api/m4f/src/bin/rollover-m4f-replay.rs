//! The second Cortex-M4F image: a recorded run (a trace in the core's format, for example
//! `rollover explore`'s `run.trace` of the rapier body) read through semihosting file input
//! and replayed on the static controller. (Its own image, so that the scenario image's
//! flash, which `scripts/m4f-size.sh` tracks, holds no trace reader.)
//!
//! The file comes from the semihosting command line `rollover-m4f-replay FILE` (QEMU:
//! `-semihosting-config enable=on,target=native,arg=rollover-m4f-replay,arg=FILE`, FILE
//! relative to QEMU's working directory). The file is read in 4 KiB pieces (`CHUNK`)
//! (SYS_OPEN, SYS_FLEN, SYS_READ) and decoded by the core's trace reader, resumed on every
//! piece (`TraceReader::resume`); the controller is built in its `.bss` slot from the
//! trace header's configuration and fed every recorded frame and request by
//! `rollover_core::replay::replay`, which checks every output bit against the recording.
//! Then the image prints two lines the host test compares with its own:
//!
//! ```text
//! replay ticks N modes E/C/R/X requests N faults N output DIGEST
//! learned states N DIGEST trials N DIGEST primitives N DIGEST all DIGEST
//! ```
//!
//! and exits with one of the `exit` codes (never a panic: a damaged file is an error line
//! and a code).
//!
//! Build: `cargo build --release -p rollover-m4f --target thumbv7em-none-eabihf` (both
//! images); tests/tests/on_target.rs runs it.
#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
#[path = "../semihosting.rs"]
mod semihosting;

#[cfg(target_os = "none")]
mod replay_image {
    use cortex_m_semihosting::{hprintln, nr};
    use rollover_core::Mode;
    use rollover_core::digest::learning_digest;
    use rollover_core::replay::{ReplayError, replay};
    use rollover_core::trace::{
        MAX_RECORD_BYTES, Record, TraceCursor, TraceError, TraceHeader, TraceReader,
    };
    use rollover_firmware_api::{Status, ffi};

    /// Bytes read from the file per semihosting call (the reader's window).
    const CHUNK: usize = 4096;
    const _: () = assert!(CHUNK >= 2 * MAX_RECORD_BYTES);

    /// Exit codes of the replay image (QEMU's exit status, through SYS_EXIT_EXTENDED).
    pub mod exit {
        /// Every output bit matched and the trace ended with its end marker.
        pub const OK: u32 = 0;
        /// The command line or the file could not be read (missing file, a failed read).
        pub const IO: u32 = 2;
        /// The trace is damaged or not a trace (bad header, a corrupt, cut short or
        /// inconsistent record, bytes after the end marker).
        pub const DAMAGED: u32 = 3;
        /// The trace is sound but has no end marker (an interrupted run).
        pub const INCOMPLETE: u32 = 4;
        /// An output differed from the recording.
        pub const DIVERGED: u32 = 5;
        /// The trace's configuration or muscle count does not fit this controller.
        pub const CONFIG: u32 = 6;
    }

    /// The file name on the semihosting command line (its second word), nul-terminated in
    /// `buf` (what SYS_OPEN takes).
    fn file_argument(buf: &mut [u8; 256]) -> Option<&[u8]> {
        let mut line = [0u8; 256];
        let mut block = [line.as_mut_ptr() as usize, line.len() - 1];
        // SAFETY: SYS_GET_CMDLINE writes at most block[1] bytes (and a nul) into `line` and the
        // length into block[1]; both live for the call. It returns 0 on success.
        let r =
            unsafe { cortex_m_semihosting::syscall1(nr::GET_CMDLINE, block.as_mut_ptr() as usize) };
        if r != 0 {
            return None;
        }
        let text = line.get(..block[1].min(line.len())).unwrap_or(&[]);
        let mut words = text.split(|&b| b == b' ' || b == 0).filter(|w| !w.is_empty());
        let _program = words.next()?;
        let name = words.next()?;
        let dst = buf.get_mut(..name.len() + 1)?;
        for (d, s) in dst.iter_mut().zip(name.iter().chain(&[0])) {
            *d = *s;
        }
        Some(dst)
    }

    /// A host file opened for reading over semihosting.
    struct InputFile {
        fd: usize,
        len: usize,
        read: usize,
        failed: bool,
    }

    impl InputFile {
        /// Opens `name` (nul-terminated) and takes its length.
        fn open(name: &[u8]) -> Option<Self> {
            // SAFETY: SYS_OPEN reads `name` (nul-terminated, length without the nul) and returns
            // a handle or -1; the pointer is valid for the call.
            let fd = unsafe {
                cortex_m_semihosting::syscall!(
                    OPEN,
                    name.as_ptr(),
                    nr::open::R_BINARY,
                    name.len().saturating_sub(1)
                )
            };
            if fd as isize == -1 {
                return None;
            }
            // SAFETY: SYS_FLEN takes the handle SYS_OPEN returned; it returns the length or -1.
            let len = unsafe { cortex_m_semihosting::syscall!(FLEN, fd) };
            if len as isize == -1 {
                return None;
            }
            Some(Self { fd, len, read: 0, failed: false })
        }

        /// Whether every byte of the file has been read.
        fn at_end(&self) -> bool {
            self.read >= self.len
        }

        /// Reads the next bytes of the file into `dst` (as many as fit); returns how many.
        fn read_into(&mut self, dst: &mut [u8]) -> usize {
            let n = dst.len().min(self.len.saturating_sub(self.read));
            if n == 0 || self.failed {
                return 0;
            }
            // SAFETY: SYS_READ writes at most `n` bytes into `dst` (valid and exclusive for the
            // call) and returns the number of bytes NOT read.
            let left =
                unsafe { cortex_m_semihosting::syscall!(READ, self.fd, dst.as_mut_ptr(), n) };
            if left != 0 {
                self.failed = true;
                return 0;
            }
            self.read += n;
            n
        }
    }

    impl Drop for InputFile {
        fn drop(&mut self) {
            // SAFETY: closes the handle SYS_OPEN returned.
            let _ = unsafe { cortex_m_semihosting::syscall!(CLOSE, self.fd) };
        }
    }

    /// The records of a trace file, decoded a window of [`CHUNK`] bytes at a time; counts the
    /// ticks per mode and the requests that pass.
    struct FileRecords {
        file: InputFile,
        buf: [u8; CHUNK],
        /// The unread bytes are `buf[start..end]`; `buf[start]` is byte `cursor.offset()`.
        start: usize,
        end: usize,
        cursor: TraceCursor,
        mode_ticks: [u64; 4],
        requests: u64,
    }

    impl FileRecords {
        /// Reads the first window and the header.
        fn open(mut file: InputFile) -> Result<(TraceHeader, Self), TraceError> {
            let mut buf = [0u8; CHUNK];
            let end = file.read_into(&mut buf);
            let (header, reader) = TraceReader::new(buf.get(..end).unwrap_or(&[]))?;
            let cursor = reader.cursor();
            let start = cursor.offset().min(end);
            Ok((header, Self { file, buf, start, end, cursor, mode_ticks: [0; 4], requests: 0 }))
        }

        /// Moves the unread bytes to the front and reads more after them; false if nothing
        /// more could be read.
        fn refill(&mut self) -> bool {
            let keep = self.end.saturating_sub(self.start);
            for i in 0..keep {
                let b = self.buf.get(self.start + i).copied().unwrap_or(0);
                if let Some(d) = self.buf.get_mut(i) {
                    *d = b;
                }
            }
            self.start = 0;
            self.end = keep;
            let n = self.file.read_into(self.buf.get_mut(keep..).unwrap_or(&mut []));
            self.end += n;
            n > 0
        }
    }

    impl Iterator for FileRecords {
        type Item = Result<Record, TraceError>;

        fn next(&mut self) -> Option<Self::Item> {
            loop {
                let last = self.file.at_end();
                let window = self.buf.get(self.start..self.end).unwrap_or(&[]);
                let mut reader = TraceReader::resume(&self.cursor, window, last);
                let item = reader.next();
                let cursor = reader.cursor();
                self.start += cursor.offset().saturating_sub(self.cursor.offset());
                self.cursor = cursor;
                match &item {
                    Some(Ok(Record::Tick(t))) => {
                        if let Some(n) = self.mode_ticks.get_mut(t.mode as usize) {
                            *n += 1;
                        }
                    }
                    Some(Ok(Record::Request { .. })) => self.requests += 1,
                    _ => {}
                }
                if item.is_some() || cursor.is_done() || last || !self.refill() {
                    return item;
                }
            }
        }
    }

    /// Exits QEMU with `code` (SYS_EXIT_EXTENDED: an application exit with a status).
    fn exit_with(code: u32) -> ! {
        const ADP_STOPPED_APPLICATION_EXIT: usize = 0x20026;
        const SYS_EXIT_EXTENDED: usize = 0x20;
        let block = [ADP_STOPPED_APPLICATION_EXIT, code as usize];
        // SAFETY: SYS_EXIT_EXTENDED reads the two-word block (reason, status) and ends the
        // program; the block lives for the call.
        unsafe { cortex_m_semihosting::syscall1(SYS_EXIT_EXTENDED, block.as_ptr() as usize) };
        loop {
            cortex_m::asm::wfi();
        }
    }

    #[cortex_m_rt::entry]
    fn main() -> ! {
        crate::semihosting::install_logger();
        let mut name = [0u8; 256];
        let code = match file_argument(&mut name) {
            Some(name) => replay_file(name),
            None => {
                hprintln!("error: no file: the command line is rollover-m4f-replay FILE");
                exit::IO
            }
        };
        exit_with(code)
    }

    #[inline(never)]
    fn replay_file(name: &[u8]) -> u32 {
        let shown = core::str::from_utf8(name.strip_suffix(&[0]).unwrap_or(name)).unwrap_or("?");
        let Some(file) = InputFile::open(name) else {
            hprintln!("error: cannot open {}", shown);
            return exit::IO;
        };
        let (header, mut records) = match FileRecords::open(file) {
            Ok(x) => x,
            Err(e) => {
                hprintln!("error: {}: {}", shown, e);
                return exit::DAMAGED;
            }
        };
        if ffi::init_static(header.config) != Status::Ok {
            hprintln!("error: {}: the trace's configuration is refused", shown);
            return exit::CONFIG;
        }
        let outcome = ffi::with_static(|c| {
            let result = replay(&header, c, records.by_ref());
            (result, learning_digest(c))
        });
        let Ok((result, learned)) = outcome else {
            hprintln!("error: the static controller is busy");
            return exit::CONFIG;
        };
        if records.file.failed {
            hprintln!("error: reading {} failed", shown);
            return exit::IO;
        }
        let report = match result {
            Ok(report) => report,
            Err(e) => {
                hprintln!("error: {}: {}", shown, e);
                return match e {
                    ReplayError::Trace(_) => exit::DAMAGED,
                    ReplayError::Diverged(_) => exit::DIVERGED,
                    ReplayError::MuscleCount { .. } => exit::CONFIG,
                };
            }
        };
        let m = &records.mode_ticks;
        hprintln!(
            "replay ticks {} modes {}/{}/{}/{} requests {} faults {} output {:016x}",
            report.ticks,
            m[Mode::Explore as usize],
            m[Mode::Consolidate as usize],
            m[Mode::Rest as usize],
            m[Mode::Execute as usize],
            records.requests,
            report.fault_ticks,
            report.output_digest
        );
        hprintln!("{}", learned);
        if report.complete {
            exit::OK
        } else {
            hprintln!("error: {}: no end marker (an interrupted run)", shown);
            exit::INCOMPLETE
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "rollover-m4f-replay is a Cortex-M4F image: build it with \
         `cargo build --release -p rollover-m4f --target thumbv7em-none-eabihf`"
    );
    std::process::exit(2);
}
