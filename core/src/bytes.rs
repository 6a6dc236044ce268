//! Little-endian byte cursors, shared by every byte format of the workspace: the core's
//! primitive library in flash ([`crate::primitive`]) and run trace ([`crate::trace`]), and
//! the serial link of processor-in-the-loop runs (firmware-api's `wire`).
//!
//! Past the end of its slice a cursor neither reads nor writes: a read returns `None`, and so
//! does a write (`#[must_use]`), without moving the cursor. Each format then says what a short
//! slice means for it (a truncated library, a record cut short, a buffer too small): nothing is
//! read as zeros and no byte is dropped silently.

/// Reads little-endian values from a byte slice, front to back.
#[derive(Clone, Debug)]
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> ByteReader<'a> {
    /// A reader at byte `pos` of `bytes`.
    pub const fn at(bytes: &'a [u8], pos: usize) -> Self {
        Self { bytes, pos }
    }

    /// The next `N` bytes, or `None` when fewer are left.
    pub fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let end = self.pos.checked_add(N)?;
        let b = self.bytes.get(self.pos..end)?.try_into().ok()?;
        self.pos = end;
        Some(b)
    }

    /// The next byte.
    pub fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|[b]| b)
    }

    /// The next u16.
    pub fn u16(&mut self) -> Option<u16> {
        self.take().map(u16::from_le_bytes)
    }

    /// The next u32.
    pub fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }

    /// The next u64.
    pub fn u64(&mut self) -> Option<u64> {
        self.take().map(u64::from_le_bytes)
    }

    /// The next f32 (its bits as a u32).
    pub fn f32(&mut self) -> Option<f32> {
        self.u32().map(f32::from_bits)
    }
}

/// Writes bytes into a slice, front to back.
#[derive(Debug)]
pub struct ByteWriter<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> ByteWriter<'a> {
    /// A writer at the start of `buf`.
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    /// Appends `bytes`; `None` (and nothing written) when they do not fit.
    #[must_use]
    pub fn put(&mut self, bytes: &[u8]) -> Option<()> {
        let end = self.pos.checked_add(bytes.len())?;
        self.buf.get_mut(self.pos..end)?.copy_from_slice(bytes);
        self.pos = end;
        Some(())
    }

    /// Bytes written so far.
    pub fn pos(&self) -> usize {
        self.pos
    }

    /// The bytes written so far.
    pub fn written(&self) -> &[u8] {
        self.buf.get(..self.pos).unwrap_or(&[])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn past_the_end_nothing_is_read_or_written() {
        let mut r = ByteReader::at(&[1, 2, 3, 4, 5, 6], 0);
        assert_eq!(r.u32(), Some(0x0403_0201));
        assert_eq!(r.u32(), None);
        // The failed read did not move the cursor.
        assert_eq!(r.u16(), Some(0x0605));
        assert_eq!(r.u8(), None);
        assert_eq!(ByteReader::at(&[0; 4], usize::MAX).u8(), None);

        let mut buf = [0u8; 5];
        let mut w = ByteWriter::new(&mut buf);
        assert_eq!(w.put(&7u32.to_le_bytes()), Some(()));
        assert_eq!(w.put(&[1, 2]), None);
        assert_eq!(w.pos(), 4);
        assert_eq!(w.put(&[9]), Some(()));
        assert_eq!(w.written(), &[7, 0, 0, 0, 9]);
    }
}
