//! The theta trace of an exploration run: a compact, versioned binary file (reader and writer
//! in this one module, so the format can later be replaced by the unified trace format in one
//! place).
//!
//! ## Format, version 1 (all integers and floats little-endian)
//! Header, 32 bytes:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `b"RTHT"` (rollover theta trace) |
//! | 4 | 2 | format version, `1` |
//! | 6 | 2 | header length in bytes, `32` |
//! | 8 | 2 | number of links per keyframe, L |
//! | 10 | 2 | keyframe interval in ticks |
//! | 12 | 4 | tick length in s, f32 (0.02) |
//! | 16 | 4 | age in months, f32 |
//! | 20 | 8 | seed, u64 |
//! | 28 | 1 | command kind: 0 random walk, 1 shuffled |
//! | 29 | 3 | reserved, zero |
//!
//! Then records, each starting with a tag byte:
//! - `1` tick, 8 more bytes: the tick index (u32, 1 = the first tick's result) and theta's
//!   f32 bits (radians in [0, 2 pi); a quiet NaN when the frame had no defined theta);
//! - `2` keyframe, 4 + 28 L more bytes: the tick index (u32), then per link the translation
//!   (3 x f32, m) and rotation quaternion (x, y, z, w, 4 x f32): enough to draw the posture and
//!   to find, for any stretch of theta, the body's configuration around it;
//! - `3` end, 12 more bytes: the number of tick records (u64) and the CRC-32 (ISO-HDLC) of
//!   every byte before this record's tag. A file without a valid end record is incomplete.

use crate::plant::LinkPose;
use std::io::{self, Write};

/// File magic.
pub const MAGIC: [u8; 4] = *b"RTHT";
/// Format version written by this module.
pub const VERSION: u16 = 1;
/// Header length, bytes.
pub const HEADER_LEN: usize = 32;
const TAG_TICK: u8 = 1;
const TAG_KEYFRAME: u8 = 2;
const TAG_END: u8 = 3;
/// Bytes per link in a keyframe.
const LINK_BYTES: usize = 28;

static CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// The run a trace belongs to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceHeader {
    /// Links per keyframe.
    pub links: u16,
    /// Keyframe interval, ticks.
    pub keyframe_interval: u16,
    /// Tick length, s.
    pub tick_s: f32,
    /// Age of the body, months.
    pub age_months: f32,
    /// Seed of the run.
    pub seed: u64,
    /// 0 random walk, 1 shuffled.
    pub command_kind: u8,
}

/// One posture sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Keyframe {
    /// Tick index.
    pub tick: u32,
    /// Link poses.
    pub poses: Vec<LinkPose>,
}

/// A decoded trace.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// Header.
    pub header: TraceHeader,
    /// (tick index, theta in rad; NaN when undefined), in order.
    pub ticks: Vec<(u32, f32)>,
    /// Posture samples, in order.
    pub keyframes: Vec<Keyframe>,
}

/// Why a trace could not be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TraceError {
    /// Not a trace file.
    BadMagic,
    /// A version this reader does not know.
    Version(u16),
    /// A header field holds a value the writer never writes (the field is named).
    BadHeader(&'static str),
    /// The file ends inside a record, or has no end record (an interrupted run).
    Truncated,
    /// An unknown record tag at this byte offset.
    BadTag(usize),
    /// The end record's CRC or count does not match.
    Corrupt,
    /// Bytes follow the end record, the first at this offset.
    TrailingBytes(usize),
}

impl std::fmt::Display for TraceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TraceError::BadMagic => write!(f, "not a rollover theta trace"),
            TraceError::Version(v) => write!(f, "theta trace version {v} is not supported"),
            TraceError::BadHeader(field) => {
                write!(f, "theta trace header is corrupt: bad {field}")
            }
            TraceError::Truncated => write!(f, "theta trace is truncated (incomplete run)"),
            TraceError::BadTag(o) => write!(f, "theta trace has an unknown record at byte {o}"),
            TraceError::Corrupt => {
                write!(f, "theta trace is corrupt: its checksum or count does not match")
            }
            TraceError::TrailingBytes(o) => {
                write!(f, "theta trace has extra bytes after its end record, from byte {o}")
            }
        }
    }
}

impl std::error::Error for TraceError {}

/// Streams a trace to a writer, keeping the running CRC.
pub struct TraceWriter<W: Write> {
    out: W,
    digest: crc::Digest<'static, u32>,
    links: u16,
    ticks: u64,
}

impl<W: Write> TraceWriter<W> {
    /// Writes the header.
    pub fn new(out: W, header: &TraceHeader) -> io::Result<Self> {
        let mut w = Self { out, digest: CRC.digest(), links: header.links, ticks: 0 };
        let mut h = [0u8; HEADER_LEN];
        h[0..4].copy_from_slice(&MAGIC);
        h[4..6].copy_from_slice(&VERSION.to_le_bytes());
        h[6..8].copy_from_slice(&(HEADER_LEN as u16).to_le_bytes());
        h[8..10].copy_from_slice(&header.links.to_le_bytes());
        h[10..12].copy_from_slice(&header.keyframe_interval.to_le_bytes());
        h[12..16].copy_from_slice(&header.tick_s.to_le_bytes());
        h[16..20].copy_from_slice(&header.age_months.to_le_bytes());
        h[20..28].copy_from_slice(&header.seed.to_le_bytes());
        h[28] = header.command_kind;
        w.put(&h)?;
        Ok(w)
    }

    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.digest.update(bytes);
        self.out.write_all(bytes)
    }

    /// One tick's theta (NaN when undefined).
    pub fn tick(&mut self, tick: u32, theta: f32) -> io::Result<()> {
        let mut r = [0u8; 9];
        r[0] = TAG_TICK;
        r[1..5].copy_from_slice(&tick.to_le_bytes());
        r[5..9].copy_from_slice(&theta.to_bits().to_le_bytes());
        self.ticks += 1;
        self.put(&r)
    }

    /// A posture sample; `poses` must have the header's number of links.
    pub fn keyframe(&mut self, tick: u32, poses: &[LinkPose]) -> io::Result<()> {
        if poses.len() != self.links as usize {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "keyframe link count"));
        }
        let mut r = Vec::with_capacity(5 + LINK_BYTES * poses.len());
        r.push(TAG_KEYFRAME);
        r.extend_from_slice(&tick.to_le_bytes());
        for p in poses {
            for v in p.translation.iter().chain(p.rotation.iter()) {
                r.extend_from_slice(&v.to_le_bytes());
            }
        }
        self.put(&r)
    }

    /// Writes the end record and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        let crc = self.digest.finalize();
        let mut r = [0u8; 13];
        r[0] = TAG_END;
        r[1..9].copy_from_slice(&self.ticks.to_le_bytes());
        r[9..13].copy_from_slice(&crc.to_le_bytes());
        self.out.write_all(&r)?;
        self.out.flush()?;
        Ok(self.out)
    }
}

fn take<'a>(b: &'a [u8], at: &mut usize, n: usize) -> Result<&'a [u8], TraceError> {
    let s = b.get(*at..*at + n).ok_or(TraceError::Truncated)?;
    *at += n;
    Ok(s)
}

fn u32_at(b: &[u8], at: &mut usize) -> Result<u32, TraceError> {
    let s = take(b, at, 4)?;
    Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

fn f32_at(b: &[u8], at: &mut usize) -> Result<f32, TraceError> {
    u32_at(b, at).map(f32::from_bits)
}

/// Whether `bytes` end with an end record whose CRC covers everything before it: the file
/// was written whole, so any later parse failure is damage, not an interrupted run.
fn sealed(bytes: &[u8]) -> bool {
    let Some(at) = bytes.len().checked_sub(13).filter(|&a| a >= HEADER_LEN) else {
        return false;
    };
    bytes[at] == TAG_END
        && bytes[at + 9..].try_into().map(u32::from_le_bytes).ok()
            == Some(CRC.checksum(&bytes[..at]))
}

/// Whether the last 13 bytes look like an end record (its tag and a tick count the file could
/// hold): a file ending so is damaged when it does not parse, not cut short.
fn ends_like_a_trace(bytes: &[u8]) -> bool {
    let Some(at) = bytes.len().checked_sub(13).filter(|&a| a >= HEADER_LEN) else {
        return false;
    };
    let count = bytes[at + 1..at + 9].try_into().map(u64::from_le_bytes).unwrap_or(u64::MAX);
    bytes[at] == TAG_END && count <= (bytes.len() / 9) as u64
}

/// Decodes a whole trace, checking the header, the end record and that nothing follows it.
pub fn read_trace(bytes: &[u8]) -> Result<Trace, TraceError> {
    let damaged = sealed(bytes) || ends_like_a_trace(bytes);
    match decode(bytes) {
        // A whole file that does not parse was damaged, not interrupted.
        Err(TraceError::Truncated) if damaged && bytes.len() >= HEADER_LEN => {
            Err(TraceError::Corrupt)
        }
        r => r,
    }
}

fn decode(bytes: &[u8]) -> Result<Trace, TraceError> {
    let h = bytes.get(..HEADER_LEN).ok_or(TraceError::Truncated)?;
    if h[0..4] != MAGIC {
        return Err(TraceError::BadMagic);
    }
    let version = u16::from_le_bytes([h[4], h[5]]);
    if version != VERSION {
        return Err(TraceError::Version(version));
    }
    let header_len = u16::from_le_bytes([h[6], h[7]]) as usize;
    if header_len != HEADER_LEN {
        return Err(TraceError::BadHeader("header length"));
    }
    if h[28] > 1 {
        return Err(TraceError::BadHeader("command kind"));
    }
    if h[29..32] != [0, 0, 0] {
        return Err(TraceError::BadHeader("reserved bytes"));
    }
    let f32_of = |i: usize| f32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
    let mut seed = [0u8; 8];
    seed.copy_from_slice(&h[20..28]);
    let header = TraceHeader {
        links: u16::from_le_bytes([h[8], h[9]]),
        keyframe_interval: u16::from_le_bytes([h[10], h[11]]),
        tick_s: f32_of(12),
        age_months: f32_of(16),
        seed: u64::from_le_bytes(seed),
        command_kind: h[28],
    };
    let mut at = HEADER_LEN;
    let mut trace = Trace { header, ticks: Vec::new(), keyframes: Vec::new() };
    loop {
        let tag_at = at;
        let tag = *take(bytes, &mut at, 1)?.first().ok_or(TraceError::Truncated)?;
        match tag {
            TAG_TICK => {
                let tick = u32_at(bytes, &mut at)?;
                let theta = f32_at(bytes, &mut at)?;
                trace.ticks.push((tick, theta));
            }
            TAG_KEYFRAME => {
                let tick = u32_at(bytes, &mut at)?;
                let mut poses = Vec::with_capacity(header.links as usize);
                for _ in 0..header.links {
                    let mut v = [0f32; 7];
                    for x in v.iter_mut() {
                        *x = f32_at(bytes, &mut at)?;
                    }
                    poses.push(LinkPose {
                        translation: [v[0], v[1], v[2]],
                        rotation: [v[3], v[4], v[5], v[6]],
                    });
                }
                trace.keyframes.push(Keyframe { tick, poses });
            }
            TAG_END => {
                let s = take(bytes, &mut at, 12)?;
                let mut n = [0u8; 8];
                n.copy_from_slice(&s[0..8]);
                let count = u64::from_le_bytes(n);
                let crc = u32::from_le_bytes([s[8], s[9], s[10], s[11]]);
                if count != trace.ticks.len() as u64 || crc != CRC.checksum(&bytes[..tag_at]) {
                    return Err(TraceError::Corrupt);
                }
                if at != bytes.len() {
                    return Err(TraceError::TrailingBytes(at));
                }
                return Ok(trace);
            }
            _ => return Err(TraceError::BadTag(tag_at)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> TraceHeader {
        TraceHeader {
            links: 2,
            keyframe_interval: 25,
            tick_s: 0.02,
            age_months: 5.0,
            seed: 7,
            command_kind: 0,
        }
    }

    #[test]
    fn round_trip_and_truncation() {
        let pose = LinkPose { translation: [1.0, 2.0, 3.0], rotation: [0.0, 0.0, 0.0, 1.0] };
        let mut w = TraceWriter::new(Vec::new(), &header()).unwrap();
        w.tick(1, 0.5).unwrap();
        w.keyframe(1, &[pose, pose]).unwrap();
        w.tick(2, f32::NAN).unwrap();
        let bytes = w.finish().unwrap();
        let t = read_trace(&bytes).unwrap();
        assert_eq!(t.header, header());
        assert_eq!(t.ticks[0], (1, 0.5));
        assert!(t.ticks[1].1.is_nan());
        assert_eq!(t.keyframes.len(), 1);
        assert_eq!(t.keyframes[0].poses[1], pose);
        assert_eq!(read_trace(&bytes[..bytes.len() - 13]), Err(TraceError::Truncated));
        let mut bad = bytes.clone();
        bad[40] ^= 1;
        assert!(read_trace(&bad).is_err());
    }

    fn sample() -> Vec<u8> {
        let pose = LinkPose { translation: [1.0, 2.0, 3.0], rotation: [0.0, 0.0, 0.0, 1.0] };
        let mut w = TraceWriter::new(Vec::new(), &header()).unwrap();
        for t in 1..=50 {
            w.tick(t, 0.01 * t as f32).unwrap();
            if t % 25 == 0 {
                w.keyframe(t, &[pose, pose]).unwrap();
            }
        }
        w.finish().unwrap()
    }

    /// Issue 16, finding 4: bytes after the end record name the first extra byte.
    #[test]
    fn bytes_after_the_end_record_are_an_error() {
        let bytes = sample();
        let mut twice = bytes.clone();
        twice.extend_from_slice(&bytes);
        assert_eq!(read_trace(&twice), Err(TraceError::TrailingBytes(bytes.len())));
        let mut one = bytes.clone();
        one.push(0);
        assert_eq!(read_trace(&one), Err(TraceError::TrailingBytes(bytes.len())));
    }

    /// Issue 16, also mend: a damaged header is reported as corrupt, never as truncated.
    #[test]
    fn a_damaged_header_is_corrupt_not_truncated() {
        let bytes = sample();
        for at in 6..HEADER_LEN {
            for bit in 0..8 {
                let mut bad = bytes.clone();
                bad[at] ^= 1 << bit;
                let e = read_trace(&bad).unwrap_err();
                assert_ne!(e, TraceError::Truncated, "byte {at} bit {bit}");
                let text = e.to_string();
                assert!(text.contains("corrupt") || text.contains("unknown record"), "{text}");
            }
        }
        // A file cut short is still truncated.
        assert_eq!(read_trace(&bytes[..bytes.len() - 20]), Err(TraceError::Truncated));
    }
}
