//! Numbers read out of byte slices at an offset, bounds-checked: each
//! reader gives `None` when the slice ends before the number does, and none
//! panics, whatever the offset. BLF's objects and MF4's blocks and records
//! are read with them (both formats are little-endian).

/// The `N` bytes at `at`; `None` when `b` ends first.
#[inline(always)]
pub(crate) fn array_at<const N: usize>(b: &[u8], at: usize) -> Option<[u8; N]> {
    b.get(at..)?.first_chunk().copied()
}

/// The little-endian `u16` at `at`.
#[inline(always)]
pub(crate) fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    array_at(b, at).map(u16::from_le_bytes)
}

/// The little-endian `u32` at `at`.
#[inline(always)]
pub(crate) fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    array_at(b, at).map(u32::from_le_bytes)
}

/// The little-endian `u64` at `at`.
#[inline(always)]
pub(crate) fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    array_at(b, at).map(u64::from_le_bytes)
}

/// The little-endian IEEE 754 `f64` at `at`.
#[inline(always)]
pub(crate) fn f64_at(b: &[u8], at: usize) -> Option<f64> {
    u64_at(b, at).map(f64::from_bits)
}

/// The first bytes of `b` (at most 8) as a little-endian unsigned number:
/// a shorter `b` is a narrower number (its missing high bytes are zero).
#[inline(always)]
pub(crate) fn uint_le(b: &[u8]) -> u64 {
    let n = b.len().min(8);
    let mut a = [0u8; 8];
    a[..n].copy_from_slice(&b[..n]);
    u64::from_le_bytes(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_little_endian_where_they_fit() {
        let b = [0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09];
        assert_eq!(u16_at(&b, 0), Some(0x0201));
        assert_eq!(u32_at(&b, 1), Some(0x0504_0302));
        assert_eq!(u64_at(&b, 1), Some(0x0908_0706_0504_0302));
        assert_eq!(f64_at(&1.5f64.to_le_bytes(), 0), Some(1.5));
        assert_eq!(array_at::<2>(&b, 7), Some([0x08, 0x09]));
        assert_eq!(uint_le(&b[..3]), 0x03_0201);
        assert_eq!(uint_le(&b), 0x0807_0605_0403_0201);
        assert_eq!(uint_le(&[]), 0);
    }

    #[test]
    fn a_number_past_the_end_is_none_not_a_panic() {
        let b = [0u8; 8];
        assert_eq!(u16_at(&b, 7), None);
        assert_eq!(u32_at(&b, 5), None);
        assert_eq!(u64_at(&b, 1), None);
        assert_eq!(u64_at(&b, usize::MAX), None);
        assert_eq!(f64_at(&b[..7], 0), None);
        assert_eq!(u16_at(&[], 0), None);
    }
}
