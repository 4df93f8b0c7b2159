//! The linear float <-> unsigned mapping of every MIT-mode field.
//!
//! A field of `bits` bits maps `0 ..= 2^bits - 1` onto `[min, max]` of its
//! range: raw `r` means `min + r (max - min) / (2^bits - 1)` (the
//! mini-cheetah firmware's `uint_to_float`). Encoding clamps to the range
//! first (the motor cannot be sent more than its limit) and rounds to the
//! nearest raw value, so a value inside the range comes back within half a
//! [`step`]. The firmware's own encoder truncates instead (within one step);
//! the wire format is the same.

use super::model::Range;

/// The largest raw value of a `bits`-bit field.
#[inline]
pub fn raw_max(bits: u32) -> u32 {
    (1u32 << bits) - 1
}

/// One raw count of a `bits`-bit field over `range`, in the range's unit.
#[inline]
pub fn step(range: Range, bits: u32) -> f32 {
    (range.max - range.min) / raw_max(bits) as f32
}

/// `x` as a `bits`-bit raw value over `range`: clamped to the range, then
/// rounded to the nearest count. `x` must be finite (the callers check).
#[inline]
pub fn to_uint(x: f32, range: Range, bits: u32) -> u16 {
    let top = raw_max(bits) as f32;
    let span = range.max - range.min;
    let clamped = x.clamp(range.min, range.max);
    let scaled = libm::roundf((clamped - range.min) * top / span);
    // In 0..=top by the clamp; `as` saturates anyway.
    scaled.clamp(0.0, top) as u16
}

/// A `bits`-bit raw value as the physical value over `range`.
#[inline]
pub fn to_float(raw: u16, range: Range, bits: u32) -> f32 {
    let raw = u32::from(raw) & raw_max(bits);
    range.min + raw as f32 * (range.max - range.min) / raw_max(bits) as f32
}
