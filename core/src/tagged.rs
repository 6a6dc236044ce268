//! [`Tagged`]: an `Option` whose `None` is stored as zero bytes.
//!
//! Why it exists: `Option<T>` keeps `None` in a niche of `T` when `T` has one (an unused enum
//! discriminant or bool value), and that value is not 0. The parked controller
//! (`Controller::PARKED`, what a firmware's `static` is initialised with) must be zero in
//! every byte, so that the static is in `.bss` and writing it is a memset instead of a copy of
//! a 325 KB constant from flash. The few optional fields whose `T` has a niche use this type;
//! its `#[repr(u8)]` puts an explicit tag first (RFC 2195), 0 for [`Tagged::None`].

/// An optional value with an explicit tag byte (0 = none, 1 = some).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(u8)]
pub(crate) enum Tagged<T> {
    /// No value (tag 0).
    None = 0,
    /// A value (tag 1).
    Some(T) = 1,
}

impl<T> Tagged<T> {
    /// The value, by reference.
    pub(crate) fn as_ref(&self) -> Option<&T> {
        match self {
            Self::Some(v) => Some(v),
            Self::None => None,
        }
    }

    /// The value, by mutable reference.
    pub(crate) fn as_mut(&mut self) -> Option<&mut T> {
        match self {
            Self::Some(v) => Some(v),
            Self::None => None,
        }
    }

    /// Takes the value out, leaving [`Tagged::None`].
    pub(crate) fn take(&mut self) -> Option<T> {
        match core::mem::replace(self, Self::None) {
            Self::Some(v) => Some(v),
            Self::None => None,
        }
    }

    /// Whether there is a value.
    pub(crate) fn is_some(&self) -> bool {
        matches!(self, Self::Some(_))
    }
}
