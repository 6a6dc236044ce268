//! `DIR/run.trace`: the controller's inputs and outputs of a host run in the core's trace
//! format ([`rollover_core::trace`]), the file `rollover replay` checks.
//!
//! The writer streams records through a buffer and ends the file with the end marker; a run
//! that dies before [`RunTraceWriter::finish`] leaves a file whose reader stops at the last
//! complete record and reports it incomplete (`rollover replay` exits 3). A target that is
//! not a regular file (a FIFO, a device, a link) is refused.

use anyhow::{Context, Result};
use rollover_core::controller::Request;
use rollover_core::trace::{
    FrameDigest, HEADER_BYTES, MAX_WRITE_BYTES, Record, Source, TickRecord, TraceEncoder,
    TraceHeader,
};
use rollover_core::{CommandFrame, ControllerConfig, MUSCLES, Mode, SensorFrame};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// File name of the trace inside a run directory.
pub const FILE_NAME: &str = "run.trace";

/// Streams a run's ticks into `run.trace`.
pub struct RunTraceWriter {
    path: PathBuf,
    out: BufWriter<File>,
    encoder: TraceEncoder,
    digest: FrameDigest,
    ticks: u64,
    mode: Mode,
}

impl RunTraceWriter {
    /// Creates `path` and writes the header for a controller built from `config`.
    pub fn create(path: &Path, config: &ControllerConfig) -> Result<Self> {
        crate::output::check_target(path)?;
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = Self {
            path: path.to_path_buf(),
            out: BufWriter::with_capacity(1 << 16, file),
            encoder: TraceEncoder::new(),
            digest: FrameDigest::new(),
            ticks: 0,
            mode: Mode::Explore,
        };
        let header =
            TraceHeader { muscles: MUSCLES as u16, source: Source::HostSim, config: *config };
        let mut bytes = [0u8; HEADER_BYTES];
        let n = w.encoder.header(&header, &mut bytes).map_err(|e| anyhow::anyhow!("{e}"))?;
        w.write(&bytes[..n])?;
        Ok(w)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.out.write_all(bytes).with_context(|| format!("cannot write {}", self.path.display()))
    }

    fn record(&mut self, record: &Record) -> Result<()> {
        let mut buf = [0u8; MAX_WRITE_BYTES];
        let n = self.encoder.record(record, &mut buf).map_err(|e| anyhow::anyhow!("{e}"))?;
        self.write(&buf[..n])
    }

    /// Records one tick: the frame the controller received and what it sent.
    pub fn tick(
        &mut self,
        frame: &SensorFrame,
        out: &CommandFrame<MUSCLES>,
        theta: Option<f32>,
        mode: Mode,
    ) -> Result<()> {
        self.ticks += 1;
        if mode != self.mode {
            self.mode = mode;
            self.record(&Record::Mode { tick: self.ticks, mode })?;
        }
        self.digest.absorb(out, theta);
        self.record(&Record::Tick(TickRecord::new(frame, out, theta, mode)))
    }

    /// Records a request the controller accepted after the ticks recorded so far (it
    /// applies from the next tick).
    pub fn request(&mut self, request: Request) -> Result<()> {
        self.record(&Record::Request { tick: self.ticks, request })
    }

    /// Ticks recorded so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Writes the end marker and flushes: the trace is complete.
    pub fn finish(mut self) -> Result<u64> {
        let end = Record::End {
            ticks: self.ticks,
            records: self.encoder.records(),
            output_digest: self.digest.value(),
        };
        self.record(&end)?;
        self.out.flush().with_context(|| format!("cannot write {}", self.path.display()))?;
        self.out
            .get_ref()
            .sync_all()
            .with_context(|| format!("cannot sync {}", self.path.display()))?;
        Ok(self.digest.value())
    }
}
