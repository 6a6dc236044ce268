//! [`Bounded`]: at most `N` values in a fixed array, and how many there are: the one
//! bounded list of the core (a chain's labels, a mixture's components, the stable states and
//! a scan's slope runs, the primitive library, the executor's step reports, the memory's
//! known states).
//!
//! Why not `heapless::Vec` (issue 17, measured in BENCHMARKS.md, "Issue 17"): tried on the
//! stable states and the primitive library of the Cortex-M4F image it works (the same `.bss`,
//! the link-time no-panic check passes, the same digest, slightly less flash), but it
//! implements `Drop`, so it is never `Copy`, and half of these lists are parts of `Copy`
//! values that are passed and stored by copy: a [`Chain`](crate::controller::Chain) in a
//! `Request` and a trace `Record`, a [`Mixture`](crate::density::Mixture) in the density's
//! fits, a scan's runs. One type for all of them instead of two ways to write one thing.
//! Without `unsafe` an unused slot must hold a value: the `fill` given to
//! [`new`](Bounded::new), a constant (all zero bytes where a parked controller holds the list,
//! so that it stays in `.bss`), never read.

/// At most `N` values of `T` (`N` <= 255), in insertion order. Every access is checked: no
/// index can panic (the core's tick path has no panic, lib.rs).
#[derive(Clone, Copy)]
pub(crate) struct Bounded<T: Copy, const N: usize> {
    items: [T; N],
    len: u8,
}

impl<T: Copy, const N: usize> Bounded<T, N> {
    /// An empty list whose unused slots hold `fill`.
    pub(crate) const fn new(fill: T) -> Self {
        const { assert!(N <= u8::MAX as usize, "the length is a u8") };
        Self { items: [fill; N], len: 0 }
    }

    /// A list of `values`, or `None` when there are more than `N`.
    pub(crate) fn from_slice(fill: T, values: &[T]) -> Option<Self> {
        let mut b = Self::new(fill);
        b.extend_from_slice(values).ok()?;
        Some(b)
    }

    /// The values.
    pub(crate) fn as_slice(&self) -> &[T] {
        self.items.get(..self.len as usize).unwrap_or(&[])
    }

    /// The values, mutable.
    pub(crate) fn as_mut_slice(&mut self) -> &mut [T] {
        self.items.get_mut(..self.len as usize).unwrap_or(&mut [])
    }

    /// Number of values.
    pub(crate) fn len(&self) -> usize {
        self.len as usize
    }

    /// Whether there is no value.
    pub(crate) fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every value (the slots keep their bytes; they are never read again before
    /// being written).
    pub(crate) fn clear(&mut self) {
        self.len = 0;
    }

    /// Appends `value`; when full, hands it back.
    pub(crate) fn push(&mut self, value: T) -> Result<(), T> {
        match self.items.get_mut(self.len as usize) {
            Some(slot) => {
                *slot = value;
                self.len += 1;
                Ok(())
            }
            None => Err(value),
        }
    }

    /// Appends every value of `values`, or none of them when they do not all fit.
    pub(crate) fn extend_from_slice(&mut self, values: &[T]) -> Result<(), ()> {
        let start = self.len as usize;
        let end = start.checked_add(values.len()).filter(|&e| e <= N).ok_or(())?;
        if let Some(dst) = self.items.get_mut(start..end) {
            dst.copy_from_slice(values);
            self.len = end as u8;
        }
        Ok(())
    }

    /// Removes and returns value `i`, moving the later ones down; `None` beyond the length.
    pub(crate) fn remove(&mut self, i: usize) -> Option<T> {
        let value = *self.as_slice().get(i)?;
        // Element by element (`rotate_left` and `copy_within` carry panic paths).
        for j in i + 1..self.len as usize {
            let next = self.items.get(j).copied();
            if let (Some(next), Some(slot)) = (next, self.items.get_mut(j - 1)) {
                *slot = next;
            }
        }
        self.len -= 1;
        Some(value)
    }
}

/// The values, as a slice (so `get`, `iter`, `first`... read only the values).
impl<T: Copy, const N: usize> core::ops::Deref for Bounded<T, N> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        self.as_slice()
    }
}

impl<T: Copy, const N: usize> core::ops::DerefMut for Bounded<T, N> {
    fn deref_mut(&mut self) -> &mut [T] {
        self.as_mut_slice()
    }
}

/// Equal when the values are (the unused slots do not count).
impl<T: Copy + PartialEq, const N: usize> PartialEq for Bounded<T, N> {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl<T: Copy + Eq, const N: usize> Eq for Bounded<T, N> {}

/// The values, as a list.
impl<T: Copy + core::fmt::Debug, const N: usize> core::fmt::Debug for Bounded<T, N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn push_remove_and_the_bound() {
        let mut b = Bounded::<u16, 3>::new(0);
        assert!(b.is_empty());
        assert_eq!((b.push(1), b.push(2), b.push(3)), (Ok(()), Ok(()), Ok(())));
        assert_eq!(b.push(4), Err(4));
        assert_eq!(b.as_slice(), &[1, 2, 3]);
        assert_eq!(b.remove(0), Some(1));
        assert_eq!(b.remove(5), None);
        assert_eq!(b.as_slice(), &[2, 3]);
        b.as_mut_slice()[1] = 7;
        assert_eq!(b.extend_from_slice(&[8, 9]), Err(()));
        assert_eq!(b.extend_from_slice(&[8]), Ok(()));
        assert_eq!(b.as_slice(), &[2, 7, 8]);
        // Equality and Debug see the values only, not the unused slots.
        let mut c = Bounded::<u16, 3>::from_slice(5, &[2, 7]).unwrap();
        assert_ne!(b, c);
        c.push(8).unwrap();
        assert_eq!(b, c);
        assert_eq!(std::format!("{c:?}"), "[2, 7, 8]");
        assert!(Bounded::<u16, 3>::from_slice(0, &[1, 2, 3, 4]).is_none());
        b.clear();
        assert_eq!(b.len(), 0);
    }
}
