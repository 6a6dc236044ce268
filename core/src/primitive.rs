//! `Primitive`: a motor primitive (paper, section 3.4.2): the representative trial's
//! generator snapshot, the muscles it keeps (eq. 13), its length and its start and target
//! states; and a versioned, checksummed byte format for a library of them in flash.
//!
//! ## Muscle selection (eq. 13)
//! C_p = sum_{i <= p} w_(i) / sum_i w_(i) with the weights sorted in descending order; the
//! mask keeps the smallest p with C_p >= C. How negative weights count is a
//! [`WeightConvention`]:
//! - [`WeightConvention::Magnitude`] (the default) sorts and sums |w_i|. The Fisher criterion
//!   is invariant under w -> -w, so the sign of a weight only says in which direction a
//!   muscle discriminates; a muscle with a large negative weight matters as much as one with
//!   a large positive weight. |w| is the only reading that does not depend on the sign
//!   convention of [`crate::fisher`]. C = 1 keeps every muscle with a nonzero weight.
//! - [`WeightConvention::Signed`] is the paper's literal eq. 13 (signed weights, signed
//!   total). Negative weights come last and are never kept; the total must be positive.
//!   With nonnegative weights both conventions agree; C = 1 keeps every positive weight.
//!
//! Ties are broken by the lower muscle index; the sums run in sorted order, so "C_p >= C"
//! is decided in f32 exactly as documented (C = 1 is reached exactly at the last nonzero
//! magnitude). The kept set is monotone in C.
//!
//! Muscles outside the mask are driven at the generator's stationary mean
//! ([`STATIONARY_MEAN_COMMAND`], the paper's 0.18), stored per primitive as its
//! `rest_command`.
//!
//! ## Byte format (version [`FORMAT_VERSION`], all little-endian)
//! A hand layout rather than postcard: serde does not derive for arrays above 32 elements
//! (a primitive holds M = 146 commands), the records are fixed-size (so a reader can seek and
//! a C reader is a struct), and nothing is variable-length.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `RLVRPRIM` |
//! | 8 | 2 | version (2; version 1 held f32 commands, before the 256-level generator) |
//! | 10 | 2 | muscles M |
//! | 12 | 2 | count of primitives (<= [`MAX_PRIMITIVES`]) |
//! | 14 | 2 | record length ([`record_len`]: 48 + M + ceil(M / 8), 213 at M = 146) |
//! | 16 | count x record length | records |
//! | end | 4 | CRC-32 (ISO-HDLC) of every byte before it |
//!
//! A record: from u8, to u8, direction u8 (0 next, 1 prev), reserved u8 = 0, length u16
//! (ticks), reserved u16 = 0, contribution f32, rest command f32, Delta t f32, B f32,
//! sigma f32, generator phase u32, rng state 16 bytes, M command levels u8 (the command is
//! level / 255, [`crate::command::COMMAND_LEVELS`]), mask ceil(M / 8) bytes (muscle i is bit
//! i % 8 of byte i / 8).
//!
//! Decoding checks, in order: length of the header ([`FormatError::Truncated`]), magic,
//! version, muscle count, record length, count, total length, CRC, then each record's fields
//! ([`FormatError::BadRecord`]). Bytes after the CRC are ignored (a flash sector is larger
//! than the library). Encoded size at M = 146: 16 + 12 x 213 + 4 = 2,576 bytes for 12
//! primitives.

use crate::bounded::Bounded;
use crate::bytes::{ByteReader, ByteWriter};
use crate::command::{DriftParams, GeneratorSnapshot, ParamError, RandomWalkDrift, command_of};
use crate::config::{MASK_CAPACITY, MASK_WORDS, MAX_PRIMITIVES};
use crate::memory::{Direction, Trial};
use crc::{CRC_32_ISO_HDLC, Crc};

static CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// The generator's stationary mean command with the paper's parameters (20 ms, B = 0.02,
/// sigma = 0.1): 0.1835, measured over 8000 s x 146 muscles (see
/// [`RandomWalkDrift`]'s docs; the paper's Fig. 4 says 0.18). The command of the muscles a
/// primitive does not keep.
pub const STATIONARY_MEAN_COMMAND: f32 = 0.1835;

/// A set of muscles, as a bitset of up to [`MASK_CAPACITY`] muscles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct MuscleMask {
    words: [u32; MASK_WORDS],
}

impl MuscleMask {
    /// No muscle.
    pub const EMPTY: Self = Self { words: [0; MASK_WORDS] };

    /// The first `m` muscles.
    pub fn all(m: usize) -> Self {
        let mut s = Self::EMPTY;
        for i in 0..m.min(MASK_CAPACITY) {
            s.insert(i);
        }
        s
    }

    /// Whether muscle i is in the set (false beyond the capacity).
    pub fn contains(&self, i: usize) -> bool {
        self.words.get(i / 32).is_some_and(|w| w & (1 << (i % 32)) != 0)
    }

    /// Adds muscle i; false (and no change) beyond the capacity.
    pub fn insert(&mut self, i: usize) -> bool {
        match self.words.get_mut(i / 32) {
            Some(w) => {
                *w |= 1 << (i % 32);
                true
            }
            None => false,
        }
    }

    /// Number of muscles in the set.
    pub fn count(&self) -> u32 {
        self.words.iter().map(|w| w.count_ones()).sum()
    }

    /// Whether every muscle of `self` is in `other`.
    pub fn is_subset(&self, other: &Self) -> bool {
        self.words.iter().zip(other.words.iter()).all(|(a, b)| a & !b == 0)
    }

    /// The bitset words (muscle i is bit i % 32 of word i / 32).
    pub fn words(&self) -> &[u32; MASK_WORDS] {
        &self.words
    }
}

/// How eq. 13 treats negative weights (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum WeightConvention {
    /// Sort and sum |w_i| (sign-invariant; the default).
    #[default]
    Magnitude,
    /// The paper's literal signed eq. 13.
    Signed,
}

/// Why a muscle selection or a primitive could not be made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrimitiveError {
    /// The contribution C is not in (0, 1].
    BadContribution,
    /// A weight is NaN or infinite.
    NonFiniteWeight,
    /// The total of eq. 13's denominator is not positive (all weights 0, or, with
    /// [`WeightConvention::Signed`], a nonpositive signed sum).
    NoPositiveWeight,
    /// The rest command is not in [0, 1].
    BadRestCommand,
    /// The length is 0 ticks.
    BadLength,
    /// The random-walk parameters are invalid.
    Params(ParamError),
}

impl core::fmt::Display for PrimitiveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadContribution => f.write_str("the contribution must be in (0, 1]"),
            Self::NonFiniteWeight => f.write_str("a Fisher weight is NaN or infinite"),
            Self::NoPositiveWeight => f.write_str("the weights' total is not positive"),
            Self::BadRestCommand => f.write_str("the rest command must be in [0, 1]"),
            Self::BadLength => f.write_str("a primitive plays at least one tick"),
            Self::Params(e) => write!(f, "invalid random walk: {e}"),
        }
    }
}

impl core::error::Error for PrimitiveError {}

/// Swaps two entries (no panic path: out-of-range indices do nothing).
fn swap(a: &mut [u16], i: usize, j: usize) {
    if let (Some(&x), Some(&y)) = (a.get(i), a.get(j)) {
        if let Some(p) = a.get_mut(i) {
            *p = y;
        }
        if let Some(q) = a.get_mut(j) {
            *q = x;
        }
    }
}

/// The smallest set of muscles whose accumulated contribution (eq. 13) reaches
/// `contribution`, under `convention` (module docs). Work: a heap sort, at most about
/// 2 M log2 M comparisons (2,100 at M = 146); [`MuscleSelection`] is the same selection in
/// bounded units.
pub fn select_muscles<const M: usize>(
    weights: &[f32; M],
    contribution: f32,
    convention: WeightConvention,
) -> Result<MuscleMask, PrimitiveError> {
    let mut s = MuscleSelection::new(weights, contribution, convention)?;
    // Every unit makes progress: M / 2 sifts, M - 1 extractions, then the two scans.
    for _ in 0..(2 * M + 2 * M.div_ceil(SELECT_CHUNK) + 4) {
        if let Some(r) = s.result() {
            return r;
        }
        s.step();
    }
    s.result().unwrap_or(Err(PrimitiveError::NoPositiveWeight))
}

/// Muscles summed or added to the mask per [`MuscleSelection::step`] in its last two phases.
pub const SELECT_CHUNK: usize = 16;

/// Ops charged per [`MuscleSelection::step`] (a sift of the heap: at most 2 log2 M
/// comparisons, or [`SELECT_CHUNK`] muscles summed), in the units of [`crate::fisher`].
pub const SELECT_UNIT_OPS: u32 = 96;

#[derive(Clone, Copy, Debug, PartialEq)]
enum SelectPhase {
    /// Building the heap: the next root to sift down (counting down to 0), plus one.
    Heapify(usize),
    /// Sorting: the heap's current end.
    Extract(usize),
    /// Summing the sorted values from this position.
    Sum { k: usize, total: f32 },
    /// Adding muscles to the mask from this position.
    Mask { k: usize, partial: f32, target: f32 },
    /// Finished.
    Done(Result<MuscleMask, PrimitiveError>),
}

/// [`select_muscles`] as a state machine of bounded units ([`step`](Self::step), at most one
/// sift of the heap or [`SELECT_CHUNK`] muscles each), bit-identical to it: the same heap
/// sort, the same summation order.
#[derive(Clone, Debug)]
pub struct MuscleSelection<const M: usize> {
    values: [f32; M],
    order: [u16; M],
    contribution: f32,
    mask: MuscleMask,
    phase: SelectPhase,
}

impl<const M: usize> MuscleSelection<M> {
    /// Checks the inputs (the errors [`select_muscles`] reports before sorting) and takes the
    /// values of `weights` under `convention`. Work: O(M).
    pub fn new(
        weights: &[f32; M],
        contribution: f32,
        convention: WeightConvention,
    ) -> Result<Self, PrimitiveError> {
        const { assert!(M <= MASK_CAPACITY) };
        if !(contribution > 0.0 && contribution <= 1.0) {
            return Err(PrimitiveError::BadContribution);
        }
        if weights.iter().any(|w| !w.is_finite()) {
            return Err(PrimitiveError::NonFiniteWeight);
        }
        let mut values = [0.0f32; M];
        for (v, &w) in values.iter_mut().zip(weights.iter()) {
            *v = match convention {
                WeightConvention::Magnitude => libm::fabsf(w),
                WeightConvention::Signed => w,
            };
        }
        let mut order = [0u16; M];
        for (k, o) in order.iter_mut().enumerate() {
            *o = k as u16;
        }
        Ok(Self {
            values,
            order,
            contribution,
            mask: MuscleMask::EMPTY,
            phase: SelectPhase::Heapify(M / 2),
        })
    }

    /// The mask (or why there is none) once every unit has run.
    pub fn result(&self) -> Option<Result<MuscleMask, PrimitiveError>> {
        match self.phase {
            SelectPhase::Done(r) => Some(r),
            _ => None,
        }
    }

    fn value(&self, i: u16) -> f32 {
        self.values.get(i as usize).copied().unwrap_or(0.0)
    }

    // Descending value, ascending index on ties: a total order, so the result is that of a
    // stable sort.
    fn before(&self, a: u16, b: u16) -> bool {
        let (va, vb) = (self.value(a), self.value(b));
        va > vb || (va == vb && a < b)
    }

    // A max-heap of "comes last" (the smallest value, then the highest index, on top).
    fn sift(&mut self, mut root: usize, end: usize) {
        loop {
            let mut child = 2 * root + 1;
            if child >= end {
                break;
            }
            let (Some(&c0), Some(&c1)) = (self.order.get(child), self.order.get(child + 1)) else {
                // Only the left child exists.
                if let (Some(&r), Some(&c)) = (self.order.get(root), self.order.get(child))
                    && self.before(r, c)
                {
                    swap(&mut self.order, root, child);
                }
                break;
            };
            if child + 1 < end && self.before(c0, c1) {
                child += 1;
            }
            match (self.order.get(root), self.order.get(child)) {
                (Some(&r), Some(&c)) if self.before(r, c) => {
                    swap(&mut self.order, root, child);
                    root = child;
                }
                _ => break,
            }
        }
    }

    /// One unit of the selection; returns the ops it cost ([`SELECT_UNIT_OPS`], 0 when done).
    pub fn step(&mut self) -> u32 {
        self.phase = match self.phase {
            SelectPhase::Heapify(0) => SelectPhase::Extract(M),
            SelectPhase::Heapify(n) => {
                self.sift(n - 1, M);
                SelectPhase::Heapify(n - 1)
            }
            SelectPhase::Extract(end) if end <= 1 => SelectPhase::Sum { k: 0, total: 0.0 },
            SelectPhase::Extract(end) => {
                swap(&mut self.order, 0, end - 1);
                self.sift(0, end - 1);
                SelectPhase::Extract(end - 1)
            }
            SelectPhase::Sum { k, mut total } => {
                let stop = (k + SELECT_CHUNK).min(M);
                for &i in self.order.get(k..stop).unwrap_or(&[]) {
                    total += self.values.get(i as usize).copied().unwrap_or(0.0);
                }
                if stop < M {
                    SelectPhase::Sum { k: stop, total }
                } else if total.is_nan() || total <= 0.0 {
                    SelectPhase::Done(Err(PrimitiveError::NoPositiveWeight))
                } else {
                    SelectPhase::Mask { k: 0, partial: 0.0, target: self.contribution * total }
                }
            }
            SelectPhase::Mask { k, mut partial, target } => {
                let stop = (k + SELECT_CHUNK).min(M);
                let mut done = stop >= M;
                for &i in self.order.get(k..stop).unwrap_or(&[]) {
                    partial += self.values.get(i as usize).copied().unwrap_or(0.0);
                    self.mask.insert(i as usize);
                    if partial >= target {
                        done = true;
                        break;
                    }
                }
                if done {
                    SelectPhase::Done(Ok(self.mask))
                } else {
                    SelectPhase::Mask { k: stop, partial, target }
                }
            }
            SelectPhase::Done(r) => {
                self.phase = SelectPhase::Done(r);
                return 0;
            }
        };
        SELECT_UNIT_OPS
    }
}

/// A motor primitive: the commands of one recorded trial, regenerated from its snapshot, on a
/// subset of the muscles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive<const M: usize> {
    /// Label of the start state (0 = A).
    pub from: u8,
    /// Label of the target state.
    pub to: u8,
    /// The side of the start state it leaves by.
    pub direction: Direction,
    /// Generator state whose next step gives the first column (t_d - Tm) of the window.
    pub snapshot: GeneratorSnapshot<M>,
    /// The exploration parameters that regenerate the commands.
    pub params: DriftParams,
    /// Ticks of commands from the window's first column
    /// ([`crate::consolidate::ConsolidationConfig::primitive_ticks`]).
    pub length: u16,
    /// The muscles driven by the regenerated commands.
    pub mask: MuscleMask,
    /// The accumulated contribution C the mask was made for, in (0, 1].
    pub contribution: f32,
    /// Command of the other muscles, in [0, 1] (default [`STATIONARY_MEAN_COMMAND`]).
    pub rest_command: f32,
}

impl<const M: usize> Primitive<M> {
    /// A placeholder (all zeros) for fixed-capacity storage.
    pub const EMPTY: Self = Self {
        from: 0,
        to: 0,
        direction: Direction::Next,
        snapshot: GeneratorSnapshot { rng_state: [0; 16], levels: [0; M], phase: 0 },
        // Zero (invalid) parameters: an empty primitive cannot be played, and its bytes are
        // all 0, so that the libraries of a `static` controller are in `.bss`.
        params: DriftParams::ZEROED,
        length: 0,
        mask: MuscleMask::EMPTY,
        contribution: 0.0,
        rest_command: 0.0,
    };

    /// The primitive of `trial` (the representative of its transition) with the muscles
    /// [`select_muscles`] keeps from `weights`, playing `length` ticks from the trial's
    /// window start. Work: the mask's sort plus up to
    /// [`SNAPSHOT_STRIDE`](crate::config::SNAPSHOT_STRIDE) - 1 generator steps (to move the
    /// snapshot to the window's first column).
    pub fn build(
        trial: &Trial<M>,
        weights: &[f32; M],
        contribution: f32,
        convention: WeightConvention,
        params: DriftParams,
        rest_command: f32,
        length: u16,
    ) -> Result<Self, PrimitiveError> {
        if length == 0 {
            return Err(PrimitiveError::BadLength);
        }
        if !(0.0..=1.0).contains(&rest_command) {
            return Err(PrimitiveError::BadRestCommand);
        }
        let mask = select_muscles(weights, contribution, convention)?;
        let mut g = RandomWalkDrift::new(params, 0).map_err(PrimitiveError::Params)?;
        g.restore(&trial.snapshot);
        for _ in 0..trial.replay_offset {
            g.step();
        }
        Ok(Self {
            from: trial.departure.from,
            to: trial.departure.to,
            direction: trial.departure.direction,
            snapshot: g.snapshot(),
            params,
            length,
            mask,
            contribution,
            rest_command,
        })
    }

    /// Number of muscles kept.
    pub fn kept(&self) -> u32 {
        self.mask.count()
    }

    /// Starts playing it.
    pub fn player(&self) -> Result<PrimitivePlayer<M>, ParamError> {
        self.player_with(AfterWindow::Rest)
    }

    /// A player whose commands after the window follow `after`.
    pub fn player_with(&self, after: AfterWindow) -> Result<PrimitivePlayer<M>, ParamError> {
        let mut generator = RandomWalkDrift::new(self.params, 0)?;
        generator.restore(&self.snapshot);
        Ok(PrimitivePlayer {
            generator,
            remaining: self.length,
            mask: self.mask,
            rest: self.rest_command,
            after: after as u8,
        })
    }
}

/// What a primitive's kept muscles get once its window of columns is played; the others stay
/// at the rest command either way. A control played as a primitive with no muscle kept gets
/// every muscle at the rest command under every policy, so comparisons stay fair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum AfterWindow {
    /// The rest command (the stationary mean): the body relaxes into whatever its passive
    /// dynamics make of the last posture.
    #[default]
    Rest = 0,
    /// The last column, held: the posture the window drove towards is kept.
    HoldLast = 1,
    /// The random walk goes on from the window's end (the exploration the window was cut
    /// from, continued for the kept muscles).
    Continue = 2,
}

impl AfterWindow {
    /// The policy of a byte (trace and C ABI encoding), `None` when unknown.
    pub const fn from_u8(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::Rest),
            1 => Some(Self::HoldLast),
            2 => Some(Self::Continue),
            _ => None,
        }
    }
}

/// Plays a primitive one tick at a time: O(M) per tick (one generator step, all M muscles,
/// so that the kept ones regenerate bit for bit).
#[derive(Clone, Debug)]
pub struct PrimitivePlayer<const M: usize> {
    generator: RandomWalkDrift<M>,
    remaining: u16,
    mask: MuscleMask,
    rest: f32,
    /// The [`AfterWindow`] policy as its byte: an enum field here would give
    /// `Option<PrimitivePlayer>` a niche whose `None` is not all zeros, and the parked
    /// controller (all bytes 0, in `.bss`) would become a 325 KB constant in flash.
    after: u8,
}

impl<const M: usize> PrimitivePlayer<M> {
    /// Writes the next tick's commands (kept muscles regenerated, the others at the rest
    /// command) and returns true; after the last column, writes what the [`AfterWindow`]
    /// policy gives and returns false.
    pub fn next(&mut self, out: &mut [f32; M]) -> bool {
        let playing = self.remaining > 0;
        let after = AfterWindow::from_u8(self.after).unwrap_or(AfterWindow::Rest);
        let levels = match (playing, after) {
            (false, AfterWindow::Rest) => {
                *out = [self.rest; M];
                return false;
            }
            // The generator holds the last column it produced.
            (false, AfterWindow::HoldLast) => self.generator.levels(),
            (true, _) | (false, AfterWindow::Continue) => {
                self.remaining = self.remaining.saturating_sub(1);
                self.generator.step()
            }
        };
        for (i, (o, &k)) in out.iter_mut().zip(levels.iter()).enumerate() {
            *o = if self.mask.contains(i) { command_of(k) } else { self.rest };
        }
        playing
    }

    /// Ticks of commands left.
    pub fn remaining(&self) -> u16 {
        self.remaining
    }
}

/// Version of the byte format written by [`PrimitiveLibrary::encode`].
pub const FORMAT_VERSION: u16 = 2;

/// The magic bytes at the start of an encoded library.
pub const MAGIC: [u8; 8] = *b"RLVRPRIM";

const HEADER_LEN: usize = 16;

/// Bytes of one encoded primitive for M muscles.
pub const fn record_len(m: usize) -> usize {
    48 + m + m.div_ceil(8)
}

/// Bytes of an encoded library of `count` primitives for M muscles.
pub const fn encoded_len(m: usize, count: usize) -> usize {
    HEADER_LEN + count * record_len(m) + 4
}

/// A field of an encoded primitive that failed validation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordField {
    /// A label is not below 26.
    Label,
    /// The direction byte is not 0 or 1.
    Direction,
    /// A reserved byte is not 0, or a mask bit beyond M is set.
    Reserved,
    /// The length is 0.
    Length,
    /// The contribution is not in (0, 1].
    Contribution,
    /// The rest command is not in [0, 1].
    RestCommand,
    /// The random-walk parameters are invalid.
    Params,
}

/// Why a library could not be encoded or decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatError {
    /// The output buffer is smaller than the encoding.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
    },
    /// The input ends before the library does.
    Truncated {
        /// Bytes the header announces (or the header's length).
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// The input does not start with [`MAGIC`].
    BadMagic,
    /// A version this reader does not know.
    UnknownVersion(u16),
    /// Encoded for another number of muscles.
    MuscleCount {
        /// This library's M.
        expected: u16,
        /// The encoding's.
        found: u16,
    },
    /// The record length does not match the version and M.
    RecordLength {
        /// [`record_len`] of M.
        expected: u16,
        /// The encoding's.
        found: u16,
    },
    /// More primitives than [`MAX_PRIMITIVES`].
    TooMany {
        /// The encoding's count.
        count: u16,
    },
    /// The CRC does not match: the bytes are corrupt.
    Checksum {
        /// CRC stored in the encoding.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// A record passed the CRC but holds an invalid field (written by a faulty encoder).
    BadRecord {
        /// Index of the record.
        index: u16,
        /// The field.
        field: RecordField,
    },
}

impl core::fmt::Display for FormatError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BufferTooSmall { needed } => {
                write!(f, "output buffer too small: {needed} bytes needed")
            }
            Self::Truncated { needed, got } => {
                write!(f, "truncated primitive library: {got} of {needed} bytes")
            }
            Self::BadMagic => f.write_str("not a primitive library (bad magic)"),
            Self::UnknownVersion(v) => write!(f, "unknown primitive library version {v}"),
            Self::MuscleCount { expected, found } => {
                write!(f, "library for {found} muscles, expected {expected}")
            }
            Self::RecordLength { expected, found } => {
                write!(f, "record length {found}, expected {expected}")
            }
            Self::TooMany { count } => write!(f, "{count} primitives exceed the capacity"),
            Self::Checksum { stored, computed } => {
                write!(f, "primitive library corrupt: crc {computed:08x} != stored {stored:08x}")
            }
            Self::BadRecord { index, field } => write!(f, "primitive {index}: invalid {field:?}"),
        }
    }
}

impl core::error::Error for FormatError {}

/// A fixed-capacity library of primitives (one per transition, [`MAX_PRIMITIVES`]).
#[derive(Clone, Debug)]
pub struct PrimitiveLibrary<const M: usize> {
    items: Bounded<Primitive<M>, MAX_PRIMITIVES>,
}

impl<const M: usize> Default for PrimitiveLibrary<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const M: usize> PrimitiveLibrary<M> {
    /// An empty library.
    pub const fn new() -> Self {
        Self { items: Bounded::new(Primitive::EMPTY) }
    }

    /// The primitives, in insertion order.
    pub fn as_slice(&self) -> &[Primitive<M>] {
        self.items.as_slice()
    }

    /// Number of primitives.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether it is empty.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Removes every primitive.
    pub fn clear(&mut self) {
        self.items.clear();
    }

    /// Adds a primitive; when full, hands it back.
    pub fn push(&mut self, p: Primitive<M>) -> Result<(), Primitive<M>> {
        self.items.push(p)
    }

    /// The first primitive from state `from` to state `to` (labels).
    pub fn find(&self, from: u8, to: u8) -> Option<&Primitive<M>> {
        self.as_slice().iter().find(|p| p.from == from && p.to == to)
    }

    /// Bytes of [`encode`](Self::encode)'s output.
    pub fn encoded_len(&self) -> usize {
        encoded_len(M, self.len())
    }

    /// Encodes the library into `buf` (module docs); returns the bytes written.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, FormatError> {
        let needed = self.encoded_len();
        let too_small = FormatError::BufferTooSmall { needed };
        let mut w = ByteWriter::new(buf.get_mut(..needed).ok_or(too_small)?);
        self.write(&mut w).ok_or(too_small)?;
        let crc = CRC32.checksum(w.written());
        w.put(&crc.to_le_bytes()).ok_or(too_small)?;
        Ok(w.pos())
    }

    /// The header and the records (everything the CRC covers); `None` when `w` is full.
    fn write(&self, w: &mut ByteWriter<'_>) -> Option<()> {
        w.put(&MAGIC)?;
        w.put(&FORMAT_VERSION.to_le_bytes())?;
        w.put(&(M as u16).to_le_bytes())?;
        w.put(&(self.len() as u16).to_le_bytes())?;
        w.put(&(record_len(M) as u16).to_le_bytes())?;
        for p in self.as_slice() {
            w.put(&[p.from, p.to, p.direction as u8, 0])?;
            w.put(&p.length.to_le_bytes())?;
            w.put(&[0, 0])?;
            for v in [
                p.contribution,
                p.rest_command,
                p.params.interval_s,
                p.params.drift,
                p.params.sigma,
            ] {
                w.put(&v.to_le_bytes())?;
            }
            w.put(&p.snapshot.phase.to_le_bytes())?;
            w.put(&p.snapshot.rng_state)?;
            w.put(&p.snapshot.levels)?;
            let mut byte = 0u8;
            for i in 0..M {
                if p.mask.contains(i) {
                    byte |= 1 << (i % 8);
                }
                if i % 8 == 7 || i + 1 == M {
                    w.put(&[byte])?;
                    byte = 0;
                }
            }
        }
        Some(())
    }

    /// Replaces the contents by the library encoded in `bytes` (module docs for the checks);
    /// returns the bytes consumed. On error the library is left empty.
    pub fn decode(&mut self, bytes: &[u8]) -> Result<usize, FormatError> {
        self.clear();
        let decoded = self.decode_records(bytes);
        if decoded.is_err() {
            self.clear();
        }
        decoded
    }

    /// [`decode`](Self::decode) into the empty library; on error it may hold the records
    /// before the bad one.
    fn decode_records(&mut self, bytes: &[u8]) -> Result<usize, FormatError> {
        let got = bytes.len();
        let short = FormatError::Truncated { needed: HEADER_LEN, got };
        if got < HEADER_LEN {
            return Err(short);
        }
        let mut r = ByteReader::at(bytes, 0);
        if r.take::<8>().ok_or(short)? != MAGIC {
            return Err(FormatError::BadMagic);
        }
        let version = r.u16().ok_or(short)?;
        if version != FORMAT_VERSION {
            return Err(FormatError::UnknownVersion(version));
        }
        let muscles = r.u16().ok_or(short)?;
        if muscles as usize != M {
            return Err(FormatError::MuscleCount { expected: M as u16, found: muscles });
        }
        let count = r.u16().ok_or(short)?;
        let rec = r.u16().ok_or(short)?;
        if rec as usize != record_len(M) {
            return Err(FormatError::RecordLength { expected: record_len(M) as u16, found: rec });
        }
        if count as usize > MAX_PRIMITIVES {
            return Err(FormatError::TooMany { count });
        }
        let needed = encoded_len(M, count as usize);
        let short = FormatError::Truncated { needed, got };
        let body = bytes.get(..needed - 4).ok_or(short)?;
        let stored = ByteReader::at(bytes, needed - 4).u32().ok_or(short)?;
        let computed = CRC32.checksum(body);
        if stored != computed {
            return Err(FormatError::Checksum { stored, computed });
        }
        for index in 0..count {
            let p = read_record(&mut r)
                .ok_or(short)?
                .map_err(|field| FormatError::BadRecord { index, field })?;
            // count <= MAX_PRIMITIVES was checked above, so every record fits.
            let _ = self.push(p);
        }
        Ok(needed)
    }
}

/// The next record of an encoded library, its fields checked in the order of the module
/// docs; `None` when the bytes end inside it.
fn read_record<const M: usize>(
    r: &mut ByteReader<'_>,
) -> Option<Result<Primitive<M>, RecordField>> {
    let [from, to, dir, reserved] = r.take::<4>()?;
    let length = r.u16()?;
    let reserved2 = r.u16()?;
    let (contribution, rest) = (r.f32()?, r.f32()?);
    let params = DriftParams { interval_s: r.f32()?, drift: r.f32()?, sigma: r.f32()? };
    let phase = r.u32()?;
    let rng_state = r.take::<16>()?;
    let mut levels = [0u8; M];
    for k in levels.iter_mut() {
        *k = r.u8()?;
    }
    let mut mask = MuscleMask::EMPTY;
    let mut extra = false;
    for b in 0..M.div_ceil(8) {
        let byte = r.u8()?;
        for bit in 0..8 {
            if byte & (1 << bit) != 0 {
                let i = 8 * b + bit;
                if i < M {
                    mask.insert(i);
                } else {
                    extra = true;
                }
            }
        }
    }
    let direction = match dir {
        0 => Direction::Next,
        1 => Direction::Prev,
        _ => return Some(Err(RecordField::Direction)),
    };
    let bad = if from >= 26 || to >= 26 {
        Some(RecordField::Label)
    } else if reserved != 0 || reserved2 != 0 || extra {
        Some(RecordField::Reserved)
    } else if length == 0 {
        Some(RecordField::Length)
    } else if !(contribution > 0.0 && contribution <= 1.0) {
        Some(RecordField::Contribution)
    } else if !(0.0..=1.0).contains(&rest) {
        Some(RecordField::RestCommand)
    } else if params.validate().is_err() {
        Some(RecordField::Params)
    } else {
        None
    };
    Some(match bad {
        Some(field) => Err(field),
        None => Ok(Primitive {
            from,
            to,
            direction,
            snapshot: GeneratorSnapshot { rng_state, levels, phase },
            params,
            length,
            mask,
            contribution,
            rest_command: rest,
        }),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::config::TRIAL_LEN;
    use crate::fisher::test_support::random_trial;
    use crate::memory::Outcome;

    // The one-shot heap sort select_muscles was before it became a MuscleSelection.
    fn select_reference<const M: usize>(
        weights: &[f32; M],
        contribution: f32,
        convention: WeightConvention,
    ) -> Result<MuscleMask, PrimitiveError> {
        const { assert!(M <= MASK_CAPACITY) };
        if !(contribution > 0.0 && contribution <= 1.0) {
            return Err(PrimitiveError::BadContribution);
        }
        if weights.iter().any(|w| !w.is_finite()) {
            return Err(PrimitiveError::NonFiniteWeight);
        }
        let value = |i: u16| {
            let w = weights.get(i as usize).copied().unwrap_or(0.0);
            match convention {
                WeightConvention::Magnitude => libm::fabsf(w),
                WeightConvention::Signed => w,
            }
        };
        let mut order = [0u16; M];
        for (k, o) in order.iter_mut().enumerate() {
            *o = k as u16;
        }
        // Heap sort (O(M log M), no allocation, no panic path) into descending value, ascending
        // index on ties: a total order, so the result is that of a stable sort.
        let before = |a: u16, b: u16| {
            let (va, vb) = (value(a), value(b));
            va > vb || (va == vb && a < b)
        };
        // A max-heap of "comes last" (the smallest value, then the highest index, on top).
        let sift = |order: &mut [u16; M], mut root: usize, end: usize| {
            loop {
                let mut child = 2 * root + 1;
                if child >= end {
                    break;
                }
                let (Some(&c0), Some(&c1)) = (order.get(child), order.get(child + 1)) else {
                    // Only the left child exists.
                    if let (Some(&r), Some(&c)) = (order.get(root), order.get(child))
                        && before(r, c)
                    {
                        swap(order, root, child);
                    }
                    break;
                };
                if child + 1 < end && before(c0, c1) {
                    child += 1;
                }
                match (order.get(root), order.get(child)) {
                    (Some(&r), Some(&c)) if before(r, c) => {
                        swap(order, root, child);
                        root = child;
                    }
                    _ => break,
                }
            }
        };
        for start in (0..M / 2).rev() {
            sift(&mut order, start, M);
        }
        for end in (1..M).rev() {
            swap(&mut order, 0, end);
            sift(&mut order, 0, end);
        }
        let mut total = 0.0f32;
        for &i in order.iter() {
            total += value(i);
        }
        if total.is_nan() || total <= 0.0 {
            return Err(PrimitiveError::NoPositiveWeight);
        }
        let target = contribution * total;
        let mut mask = MuscleMask::EMPTY;
        let mut partial = 0.0f32;
        for &i in order.iter() {
            partial += value(i);
            mask.insert(i as usize);
            if partial >= target {
                break;
            }
        }
        Ok(mask)
    }

    proptest::proptest! {
        #[test]
        fn sliced_selection_is_the_one_shot(
            w in proptest::collection::vec(
                proptest::prop_oneof![-4.0f32..4.0, proptest::strategy::Just(0.0f32),
                    proptest::strategy::Just(-0.0f32), proptest::strategy::Just(1.5f32)],
                146),
            c in 0.01f32..=1.0,
            signed in proptest::bool::ANY,
        ) {
            let w: [f32; 146] = w.try_into().unwrap();
            let conv = if signed { WeightConvention::Signed } else { WeightConvention::Magnitude };
            let one = select_reference(&w, c, conv);
            proptest::prop_assert_eq!(select_muscles(&w, c, conv), one);
            // Stepped by hand, a bounded number of units.
            let mut s = MuscleSelection::new(&w, c, conv).unwrap();
            let mut units = 0;
            while s.result().is_none() {
                proptest::prop_assert_eq!(s.step(), SELECT_UNIT_OPS);
                units += 1;
            }
            proptest::prop_assert!(units <= 2 * 146 + 2 * 146usize.div_ceil(SELECT_CHUNK) + 4);
            proptest::prop_assert_eq!(s.result().unwrap(), one);
        }
    }

    fn kept<const M: usize>(w: &[f32; M], c: f32, conv: WeightConvention) -> Vec<usize> {
        let m = select_muscles(w, c, conv).unwrap();
        (0..M).filter(|&i| m.contains(i)).collect()
    }

    #[test]
    fn known_weights_give_known_masks() {
        // Magnitudes 4, 3, 2, 1 (total 10): 40 %, 70 %, 90 %, 100 %.
        let w = [1.0f32, -3.0, 4.0, 2.0];
        let mag = WeightConvention::Magnitude;
        assert_eq!(kept(&w, 0.4, mag), [2]);
        assert_eq!(kept(&w, 0.41, mag), [1, 2]);
        assert_eq!(kept(&w, 0.7, mag), [1, 2]);
        assert_eq!(kept(&w, 0.9, mag), [1, 2, 3]);
        assert_eq!(kept(&w, 1.0, mag), [0, 1, 2, 3]);
        // Signed (the paper's literal eq. 13): total 4; 4 alone reaches 100 %.
        let sig = WeightConvention::Signed;
        assert_eq!(kept(&w, 1.0, sig), [2]);
        let w2 = [1.0f32, -1.0, 2.0, 1.5];
        // Total 3.5; sorted 2, 1.5, 1, -1: partial 2 (57 %), 3.5 (100 %).
        assert_eq!(kept(&w2, 0.5, sig), [2]);
        assert_eq!(kept(&w2, 0.9, sig), [2, 3]);
        // Ties keep the lower index first.
        assert_eq!(kept(&[1.0f32, 1.0, 1.0, 1.0], 0.5, mag), [0, 1]);
    }

    #[test]
    fn contribution_one_keeps_every_positive_weight() {
        let w = [0.0f32, 0.3, 0.0, 0.01, 2.0, 0.0, 0.7, 1e-3];
        for conv in [WeightConvention::Magnitude, WeightConvention::Signed] {
            assert_eq!(kept(&w, 1.0, conv), [1, 3, 4, 6, 7], "{conv:?}");
        }
    }

    #[test]
    fn selection_errors() {
        let w = [1.0f32, 2.0];
        let mag = WeightConvention::Magnitude;
        assert_eq!(select_muscles(&w, 0.0, mag), Err(PrimitiveError::BadContribution));
        assert_eq!(select_muscles(&w, 1.01, mag), Err(PrimitiveError::BadContribution));
        assert_eq!(select_muscles(&w, f32::NAN, mag), Err(PrimitiveError::BadContribution));
        assert_eq!(select_muscles(&[0.0f32; 3], 0.9, mag), Err(PrimitiveError::NoPositiveWeight));
        assert_eq!(
            select_muscles(&[-1.0f32, 0.5], 0.9, WeightConvention::Signed),
            Err(PrimitiveError::NoPositiveWeight)
        );
        assert_eq!(
            select_muscles(&[f32::NAN, 1.0], 0.9, mag),
            Err(PrimitiveError::NonFiniteWeight)
        );
    }

    proptest::proptest! {
        /// The kept set grows with C (monotone), and reaches C.
        #[test]
        fn mask_is_monotone_in_contribution(
            w in proptest::array::uniform16(-1.0f32..1.0),
            a in 0.01f32..1.0,
            b in 0.01f32..1.0,
            signed in proptest::bool::ANY,
        ) {
            let conv = if signed { WeightConvention::Signed } else { WeightConvention::Magnitude };
            let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
            let m_lo = select_muscles(&w, lo, conv);
            let m_hi = select_muscles(&w, hi, conv);
            let (Ok(m_lo), Ok(m_hi)) = (m_lo, m_hi) else { return Ok(()) };
            proptest::prop_assert!(m_lo.is_subset(&m_hi));
            proptest::prop_assert!(m_lo.count() <= m_hi.count());
            let v = |x: f32| if signed { x } else { x.abs() };
            let total: f32 = w.iter().map(|&x| v(x)).sum();
            let kept: f32 = (0..16).filter(|&i| m_hi.contains(i)).map(|i| v(w[i])).sum();
            proptest::prop_assert!(kept >= hi * total * (1.0 - 1e-5));
        }
    }

    fn library() -> PrimitiveLibrary<146> {
        let mut lib = PrimitiveLibrary::new();
        for k in 0..3u64 {
            let t = random_trial::<146>(k, Outcome::Success);
            let mut w = [0.0f32; 146];
            for (i, x) in w.iter_mut().enumerate() {
                *x = ((i as f32 + k as f32) * 0.37).sin();
            }
            let mut p = Primitive::build(
                &t,
                &w,
                0.9,
                WeightConvention::Magnitude,
                DriftParams::PAPER,
                STATIONARY_MEAN_COMMAND,
                TRIAL_LEN as u16,
            )
            .unwrap();
            p.from = k as u8;
            p.to = k as u8 + 1;
            lib.push(p).unwrap();
        }
        lib
    }

    #[test]
    fn library_round_trip() {
        let lib = library();
        let mut buf = vec![0u8; lib.encoded_len() + 10];
        assert_eq!(lib.encoded_len(), 16 + 3 * 213 + 4);
        let n = lib.encode(&mut buf).unwrap();
        let mut back = PrimitiveLibrary::<146>::new();
        // Trailing bytes (the rest of a flash sector) are ignored.
        assert_eq!(back.decode(&buf).unwrap(), n);
        assert_eq!(back.as_slice(), lib.as_slice());
        // And the decoded primitive plays the same bits.
        let (mut a, mut b) =
            (lib.as_slice()[1].player().unwrap(), back.as_slice()[1].player().unwrap());
        let (mut oa, mut ob) = ([0.0f32; 146], [0.0f32; 146]);
        while a.next(&mut oa) {
            assert!(b.next(&mut ob));
            assert_eq!(oa.map(f32::to_bits), ob.map(f32::to_bits));
        }
        assert_eq!(lib.encode(&mut buf[..n - 1]), Err(FormatError::BufferTooSmall { needed: n }));
        // Empty library.
        let empty = PrimitiveLibrary::<146>::new();
        let mut e = [0u8; 20];
        assert_eq!(empty.encode(&mut e), Ok(20));
        assert_eq!(back.decode(&e), Ok(20));
        assert!(back.is_empty());
    }

    #[test]
    fn corrupt_truncated_and_unknown_bytes_are_rejected() {
        let lib = library();
        let mut buf = vec![0u8; lib.encoded_len()];
        let n = lib.encode(&mut buf).unwrap();
        let mut out = PrimitiveLibrary::<146>::new();
        // Every single flipped byte is caught (magic, version, sizes, records, crc).
        for k in (0..n).step_by(7).chain([n - 1]) {
            let mut b = buf.clone();
            b[k] ^= 0x5a;
            assert!(out.decode(&b).is_err(), "byte {k}");
            assert!(out.is_empty());
        }
        let mut b = buf.clone();
        b[100] ^= 1;
        assert!(matches!(out.decode(&b), Err(FormatError::Checksum { .. })));
        let mut b = buf.clone();
        b[0] = b'X';
        assert_eq!(out.decode(&b), Err(FormatError::BadMagic));
        let mut b = buf.clone();
        b[8] = 1;
        assert_eq!(out.decode(&b), Err(FormatError::UnknownVersion(1)));
        let mut b = buf.clone();
        b[10] = 100;
        assert_eq!(out.decode(&b), Err(FormatError::MuscleCount { expected: 146, found: 100 }));
        let mut b = buf.clone();
        b[12] = 200;
        assert_eq!(out.decode(&b), Err(FormatError::TooMany { count: 200 }));
        for len in [0, 5, 15, 16, 100, n - 1] {
            assert!(matches!(out.decode(&buf[..len]), Err(FormatError::Truncated { .. })), "{len}");
        }
        // A bad field behind a valid crc (a faulty encoder).
        let mut b = buf.clone();
        b[16 + 2] = 7;
        let crc = CRC32.checksum(&b[..n - 4]);
        b[n - 4..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            out.decode(&b),
            Err(FormatError::BadRecord { index: 0, field: RecordField::Direction })
        );
        assert!(out.is_empty());
    }

    /// A 16-muscle primitive over the whole trial, every weighted muscle kept (C = 1), the
    /// others at 0.25.
    fn whole_trial_primitive(t: &Trial<16>, w: &[f32; 16]) -> Primitive<16> {
        Primitive::build(
            t,
            w,
            1.0,
            WeightConvention::Magnitude,
            DriftParams::PAPER,
            0.25,
            TRIAL_LEN as u16,
        )
        .unwrap()
    }

    #[test]
    fn after_the_window_the_policy_decides() {
        let t = random_trial::<16>(5, Outcome::Success);
        let mut w = [0.0f32; 16];
        w[1] = 1.0;
        w[9] = 3.0;
        let p = whole_trial_primitive(&t, &w);
        // The window's last column, and the two columns the random walk would give next.
        let mut g = RandomWalkDrift::<16>::new(DriftParams::PAPER, 0).unwrap();
        g.restore(&p.snapshot);
        for _ in 0..TRIAL_LEN {
            g.step();
        }
        let last = g.commands();
        let next = [g.step().map(command_of), g.step().map(command_of)];
        let kept = |i: usize| i == 1 || i == 9;
        for after in [AfterWindow::Rest, AfterWindow::HoldLast, AfterWindow::Continue] {
            let mut pl = p.player_with(after).unwrap();
            let mut out = [0.0f32; 16];
            while pl.next(&mut out) {}
            for (k, next_k) in next.iter().enumerate() {
                // The call that returned false already wrote the first column after.
                if k == 1 {
                    assert!(!pl.next(&mut out));
                }
                for i in 0..16 {
                    let want = match after {
                        _ if !kept(i) => 0.25,
                        AfterWindow::Rest => 0.25,
                        AfterWindow::HoldLast => last[i],
                        AfterWindow::Continue => next_k[i],
                    };
                    assert_eq!(out[i].to_bits(), want.to_bits(), "{after:?} column {k} muscle {i}");
                }
            }
        }
        // A control (no muscle kept) rests under every policy.
        let none = Primitive { mask: MuscleMask::EMPTY, ..p };
        for after in [AfterWindow::Rest, AfterWindow::HoldLast, AfterWindow::Continue] {
            let mut pl = none.player_with(after).unwrap();
            let mut out = [0.0f32; 16];
            for _ in 0..TRIAL_LEN + 5 {
                pl.next(&mut out);
                assert_eq!(out, [0.25; 16]);
            }
        }
        assert_eq!(AfterWindow::from_u8(3), None);
        for a in [AfterWindow::Rest, AfterWindow::HoldLast, AfterWindow::Continue] {
            assert_eq!(AfterWindow::from_u8(a as u8), Some(a));
        }
    }

    #[test]
    fn player_masks_and_regenerates() {
        let t = random_trial::<16>(3, Outcome::Success);
        let mut w = [0.0f32; 16];
        w[2] = 1.0;
        w[5] = -2.0;
        let p = whole_trial_primitive(&t, &w);
        assert_eq!(p.kept(), 2);
        let mut replay = t.replay(DriftParams::PAPER).unwrap();
        let mut pl = p.player().unwrap();
        let mut out = [0.0f32; 16];
        let mut n = 0;
        while pl.next(&mut out) {
            let col = replay.next_column().unwrap();
            for i in 0..16 {
                let want = if i == 2 || i == 5 { col[i] } else { 0.25 };
                assert_eq!(out[i].to_bits(), want.to_bits());
            }
            n += 1;
        }
        assert_eq!(n, TRIAL_LEN);
        assert_eq!(out, [0.25; 16]);
        let mut lib = PrimitiveLibrary::<16>::new();
        for _ in 0..MAX_PRIMITIVES {
            lib.push(p).unwrap();
        }
        assert!(lib.push(p).is_err());
    }
}
