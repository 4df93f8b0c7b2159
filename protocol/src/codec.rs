//! The bit-level signal codec: one implementation of DBC signal packing shared
//! by the generated message types ([`crate::messages`], which call it with
//! `const` [`SignalSpec`]s) and by the run-time decoder ([`crate::dbc`]).
//!
//! A signal is described by a [`SignalSpec`]: start bit, length (1..=64 bits),
//! byte order, value type (unsigned, signed, IEEE float32/float64 as declared by
//! `SIG_VALTYPE_`), factor, offset and the DBC's physical minimum and maximum.
//!
//! Start-bit conventions are those of the DBC format (and of cantools / Vector):
//!
//! - Intel (`@1`, little endian): the start bit is the signal's least
//!   significant bit, bits numbered `byte * 8 + bit` with bit 0 the LSB of a byte;
//!   the signal grows towards higher bit numbers.
//! - Motorola (`@0`, big endian): the start bit is the signal's *most*
//!   significant bit in the same numbering; the signal grows towards the LSB of
//!   that byte and continues at the MSB of the next byte ("sawtooth").
//!
//! Nothing here allocates or panics: bytes past the end of `data` read as zero
//! and are not written (callers check lengths once, per frame, and
//! [`SignalSpec::check_layout`] checks the spec against the payload length once,
//! when a DBC is loaded or generated).

use core::fmt;

/// Byte order of a signal, as in the DBC `@1` / `@0` marker.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ByteOrder {
    /// `@1`: Intel, little endian; start bit = LSB.
    LittleEndian,
    /// `@0`: Motorola, big endian; start bit = MSB.
    BigEndian,
}

/// How the raw bits of a signal are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ValueType {
    /// `+`: unsigned integer.
    Unsigned,
    /// `-`: two's complement signed integer.
    Signed,
    /// `SIG_VALTYPE_ .. : 1`: IEEE 754 binary32 (length must be 32).
    Float32,
    /// `SIG_VALTYPE_ .. : 2`: IEEE 754 binary64 (length must be 64).
    Float64,
}

/// Everything the codec needs to know about one signal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignalSpec {
    /// DBC start bit (LSB for Intel, MSB for Motorola; see the module docs).
    pub start_bit: u16,
    /// Length in bits, 1..=64.
    pub len: u8,
    /// Byte order.
    pub order: ByteOrder,
    /// Integer or float interpretation of the raw bits.
    pub value_type: ValueType,
    /// physical = raw * factor + offset.
    pub factor: f64,
    /// physical = raw * factor + offset.
    pub offset: f64,
    /// Physical minimum from the DBC. `min == max == 0` means "no range given".
    pub min: f64,
    /// Physical maximum from the DBC.
    pub max: f64,
}

/// A signal of an 8-byte payload as shifts of the payload's word
/// ([`SignalSpec::word_field`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WordField {
    big_endian: bool,
    shift: u32,
    mask: u64,
    sign_shift: u32,
}

impl WordField {
    /// [`SignalSpec::extract8`] of the payload whose words are `le`
    /// (`u64::from_le_bytes`) and `be` (`u64::from_be_bytes`).
    #[inline(always)]
    pub fn raw(&self, le: u64, be: u64) -> u64 {
        ((if self.big_endian { be } else { le }) >> self.shift) & self.mask
    }

    /// [`SignalSpec::raw_to_i64`] of `raw`.
    #[inline(always)]
    pub fn signed(&self, raw: u64) -> i64 {
        ((raw << self.sign_shift) as i64) >> self.sign_shift
    }
}

/// A value that cannot be put into a signal. Nothing is clamped: the caller
/// gets this error and the payload is left unchanged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RangeError {
    /// The physical value is NaN or infinite.
    NotFinite {
        /// The physical value given.
        value: f64,
    },
    /// The physical value is outside the DBC's `[min|max]`.
    OutOfRange {
        /// The physical value given, in the signal's unit.
        value: f64,
        /// The DBC's minimum, in the signal's unit.
        min: f64,
        /// The DBC's maximum, in the signal's unit.
        max: f64,
    },
    /// The raw value does not fit the signal's bits (`min`/`max` are the raw limits).
    RawOutOfRange {
        /// The raw value, after factor and offset.
        raw: i128,
        /// The smallest raw value the signal's bits hold.
        min: i128,
        /// The largest raw value the signal's bits hold.
        max: i128,
    },
}

impl fmt::Display for RangeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RangeError::NotFinite { value } => write!(f, "value {value} is not a finite number"),
            RangeError::OutOfRange { value, min, max } => {
                write!(f, "value {value} is outside the DBC range [{min}, {max}]")
            }
            RangeError::RawOutOfRange { raw, min, max } => {
                write!(f, "raw value {raw} does not fit the signal's bits [{min}, {max}]")
            }
        }
    }
}

impl core::error::Error for RangeError {}

/// Why a spec does not fit a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LayoutError {
    /// Length 0 or more than 64 bits.
    BadLength {
        /// The spec's length \[bits\].
        len: u64,
    },
    /// Float32 signals must be 32 bits long, float64 64.
    BadFloatLength {
        /// The spec's length \[bits\].
        len: u8,
        /// The length of its float type \[bits\] (32 or 64).
        expected: u8,
    },
    /// Some bit lies outside the payload.
    PastEnd {
        /// The payload length \[bytes\].
        payload_len: usize,
    },
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LayoutError::BadLength { len } => write!(f, "signal length {len} is not in 1..=64"),
            LayoutError::BadFloatLength { len, expected } => {
                write!(f, "float signal is {len} bits long, SIG_VALTYPE_ requires {expected}")
            }
            LayoutError::PastEnd { payload_len } => {
                write!(f, "signal does not fit inside the {payload_len}-byte payload")
            }
        }
    }
}

impl core::error::Error for LayoutError {}

/// Mask of the `len` low bits (len 1..=64).
#[inline(always)]
const fn mask(len: u8) -> u64 {
    if len >= 64 { u64::MAX } else { (1u64 << len) - 1 }
}

/// `x.round() as i128` without a libm call (baseline x86-64 has no SSE4.1
/// `roundsd`): exact for |x| < 2^53, where `x - trunc(x)` is exact.
#[inline(always)]
fn round_half_away(x: f64) -> i128 {
    if x.abs() < 9.0e15 {
        let i = x as i64;
        let frac = x - i as f64;
        let r = if frac >= 0.5 {
            i + 1
        } else if frac <= -0.5 {
            i - 1
        } else {
            i
        };
        r as i128
    } else {
        // Saturating conversion; the caller's range check refuses what does not fit.
        libm::round(x) as i128
    }
}

impl SignalSpec {
    /// Bit positions (0 = LSB of byte 0 for Intel; for Motorola `msb` and `lsb`
    /// are positions in big-endian linear numbering, 0 = MSB of byte 0).
    /// Returns (first byte, last byte) touched.
    #[inline(always)]
    fn byte_span(&self) -> (usize, usize) {
        let start = self.start_bit as usize;
        let len = self.len as usize;
        match self.order {
            ByteOrder::LittleEndian => (start / 8, (start + len - 1) / 8),
            ByteOrder::BigEndian => {
                let msb = (start / 8) * 8 + (7 - start % 8);
                let lsb = msb + len - 1;
                (msb / 8, lsb / 8)
            }
        }
    }

    /// Checks that the spec is well formed and lies inside a payload of
    /// `payload_len` bytes.
    pub fn check_layout(&self, payload_len: usize) -> Result<(), LayoutError> {
        if self.len == 0 || self.len > 64 {
            return Err(LayoutError::BadLength { len: self.len as u64 });
        }
        let expected = match self.value_type {
            ValueType::Float32 => Some(32),
            ValueType::Float64 => Some(64),
            _ => None,
        };
        if let Some(expected) = expected
            && self.len != expected
        {
            return Err(LayoutError::BadFloatLength {
                len: self.len,
                expected,
            });
        }
        let (_, last) = self.byte_span();
        if last >= payload_len {
            return Err(LayoutError::PastEnd { payload_len });
        }
        Ok(())
    }

    /// The raw bits of the signal (unsigned, `len` low bits).
    #[inline(always)]
    pub fn extract(&self, data: &[u8]) -> u64 {
        let (first, last) = self.byte_span();
        if last - first < 8 {
            // At most 8 bytes: a u64 window is enough (with `const` specs this
            // branch and the loop below are resolved at compile time).
            return match self.order {
                ByteOrder::LittleEndian => {
                    let mut w: u64 = 0;
                    for (k, i) in (first..=last).enumerate() {
                        w |= (*data.get(i).unwrap_or(&0) as u64) << (8 * k);
                    }
                    (w >> (self.start_bit % 8)) & mask(self.len)
                }
                ByteOrder::BigEndian => {
                    let mut w: u64 = 0;
                    for i in first..=last {
                        w = (w << 8) | *data.get(i).unwrap_or(&0) as u64;
                    }
                    (w >> self.be_shift()) & mask(self.len)
                }
            };
        }
        match self.order {
            ByteOrder::LittleEndian => {
                let mut w: u128 = 0;
                let mut i = last;
                loop {
                    w = (w << 8) | *data.get(i).unwrap_or(&0) as u128;
                    if i == first {
                        break;
                    }
                    i -= 1;
                }
                ((w >> (self.start_bit % 8)) as u64) & mask(self.len)
            }
            ByteOrder::BigEndian => {
                let mut w: u128 = 0;
                for i in first..=last {
                    w = (w << 8) | *data.get(i).unwrap_or(&0) as u128;
                }
                ((w >> self.be_shift()) as u64) & mask(self.len)
            }
        }
    }

    /// Right shift of the last byte for Motorola signals: 7 - (lsb % 8).
    #[inline(always)]
    fn be_shift(&self) -> u32 {
        let start = self.start_bit as usize;
        let msb = (start / 8) * 8 + (7 - start % 8);
        let lsb = msb + self.len as usize - 1;
        (7 - lsb % 8) as u32
    }

    /// Writes the `len` low bits of `raw` into the signal's bits, leaving every
    /// other bit of `data` unchanged.
    #[inline(always)]
    pub fn insert(&self, data: &mut [u8], raw: u64) {
        let (first, last) = self.byte_span();
        if last - first < 8 {
            let m = mask(self.len);
            let v = raw & m;
            let shift = match self.order {
                ByteOrder::LittleEndian => (self.start_bit % 8) as u32,
                ByteOrder::BigEndian => self.be_shift(),
            };
            let (m, v) = (m << shift, v << shift);
            for i in first..=last {
                let k = match self.order {
                    ByteOrder::LittleEndian => i - first,
                    ByteOrder::BigEndian => last - i,
                };
                if let Some(b) = data.get_mut(i) {
                    let bm = (m >> (8 * k)) as u8;
                    *b = (*b & !bm) | ((v >> (8 * k)) as u8 & bm);
                }
            }
            return;
        }
        let m = mask(self.len) as u128;
        let v = (raw as u128) & m;
        match self.order {
            ByteOrder::LittleEndian => {
                let shift = self.start_bit % 8;
                let (m, v) = (m << shift, v << shift);
                for (k, i) in (first..=last).enumerate() {
                    if let Some(b) = data.get_mut(i) {
                        let bm = (m >> (8 * k)) as u8;
                        *b = (*b & !bm) | ((v >> (8 * k)) as u8 & bm);
                    }
                }
            }
            ByteOrder::BigEndian => {
                let shift = self.be_shift();
                let (m, v) = (m << shift, v << shift);
                for i in first..=last {
                    let k = last - i;
                    if let Some(b) = data.get_mut(i) {
                        let bm = (m >> (8 * k)) as u8;
                        *b = (*b & !bm) | ((v >> (8 * k)) as u8 & bm);
                    }
                }
            }
        }
    }

    /// Word shift for the 8-byte fast path: the signal's LSB position in the
    /// payload read as a little-endian (Intel) or big-endian (Motorola) `u64`.
    #[inline(always)]
    const fn word_shift(&self) -> u32 {
        let start = self.start_bit as u32;
        match self.order {
            ByteOrder::LittleEndian => start,
            ByteOrder::BigEndian => {
                let msb = (start / 8) * 8 + (7 - start % 8);
                63 - (msb + self.len as u32 - 1)
            }
        }
    }

    #[inline(always)]
    fn load_word(&self, data: &[u8; 8]) -> u64 {
        match self.order {
            ByteOrder::LittleEndian => u64::from_le_bytes(*data),
            ByteOrder::BigEndian => u64::from_be_bytes(*data),
        }
    }

    /// [`extract`](Self::extract) for a payload held in an 8-byte array (bytes
    /// past the DLC zero): one word load and a shift. The spec must lie in the
    /// first 8 bytes ([`check_layout`](Self::check_layout) with 8 or less).
    /// The generated message types use this form: whole-word loads and stores
    /// avoid the store-forwarding stalls that byte-wise updates cause.
    #[inline(always)]
    pub fn extract8(&self, data: &[u8; 8]) -> u64 {
        (self.load_word(data) >> self.word_shift()) & mask(self.len)
    }

    /// [`extract8`](Self::extract8) and [`raw_to_i64`](Self::raw_to_i64)
    /// with the shift, mask and sign extension worked out once, for a decoder
    /// that applies the spec to many payloads.
    pub fn word_field(&self) -> WordField {
        WordField {
            big_endian: self.order == ByteOrder::BigEndian,
            shift: self.word_shift(),
            mask: mask(self.len),
            sign_shift: match self.value_type {
                ValueType::Signed if self.len < 64 => 64 - self.len as u32,
                _ => 0,
            },
        }
    }

    /// [`insert`](Self::insert) for an 8-byte payload array.
    #[inline(always)]
    pub fn insert8(&self, data: &mut [u8; 8], raw: u64) {
        let sh = self.word_shift();
        let m = mask(self.len) << sh;
        let w = (self.load_word(data) & !m) | ((raw << sh) & m);
        *data = match self.order {
            ByteOrder::LittleEndian => w.to_le_bytes(),
            ByteOrder::BigEndian => w.to_be_bytes(),
        };
    }

    /// [`decode`](Self::decode) for an 8-byte payload array.
    #[inline(always)]
    pub fn decode8(&self, data: &[u8; 8]) -> f64 {
        self.raw_to_physical(self.extract8(data))
    }

    /// [`encode`](Self::encode) for an 8-byte payload array.
    #[inline(always)]
    pub fn encode8(&self, data: &mut [u8; 8], value: f64) -> Result<(), RangeError> {
        let raw = self.physical_to_raw(value)?;
        self.insert8(data, raw);
        Ok(())
    }

    /// Raw bits as a signed integer (sign-extended for signed signals; the
    /// bits themselves for unsigned and float signals).
    #[inline(always)]
    pub fn raw_to_i64(&self, raw: u64) -> i64 {
        match self.value_type {
            ValueType::Signed if self.len < 64 => {
                let sh = 64 - self.len as u32;
                ((raw << sh) as i64) >> sh
            }
            _ => raw as i64,
        }
    }

    /// Physical value of raw bits: `raw * factor + offset` (floats: the IEEE
    /// value * factor + offset).
    #[inline(always)]
    pub fn raw_to_physical(&self, raw: u64) -> f64 {
        let x = match self.value_type {
            ValueType::Unsigned => raw as f64,
            ValueType::Signed => self.raw_to_i64(raw) as f64,
            ValueType::Float32 => f32::from_bits(raw as u32) as f64,
            ValueType::Float64 => f64::from_bits(raw),
        };
        x * self.factor + self.offset
    }

    /// Decodes the physical value of the signal from `data`.
    #[inline(always)]
    pub fn decode(&self, data: &[u8]) -> f64 {
        self.raw_to_physical(self.extract(data))
    }

    /// Whether the DBC gives a physical range (`[0|0]` means it does not).
    #[inline(always)]
    pub fn has_range(&self) -> bool {
        !(self.min == 0.0 && self.max == 0.0)
    }

    /// Smallest and largest raw integer the bits hold.
    #[inline(always)]
    pub fn raw_limits(&self) -> (i128, i128) {
        match self.value_type {
            ValueType::Signed => {
                let half = 1i128 << (self.len - 1);
                (-half, half - 1)
            }
            _ => (0, mask(self.len) as i128),
        }
    }

    /// Physical value to raw bits: checks `[min|max]`, rounds to the nearest
    /// raw value (ties away from zero) and checks that it fits the bits.
    #[inline(always)]
    pub fn physical_to_raw(&self, value: f64) -> Result<u64, RangeError> {
        if !value.is_finite() {
            return Err(RangeError::NotFinite { value });
        }
        if self.has_range() {
            // Tolerance for the decimal literals of the DBC (e.g. 262.143 is not
            // exactly representable): a millionth of a resolution step.
            let tol = (self.factor.abs() * 1e-6).max(f64::EPSILON * self.max.abs().max(self.min.abs()));
            if value < self.min - tol || value > self.max + tol {
                return Err(RangeError::OutOfRange {
                    value,
                    min: self.min,
                    max: self.max,
                });
            }
        }
        // `1.0 / factor` folds to a constant for the generated `const` specs:
        // a multiply instead of a divide on the hot path.
        let x = (value - self.offset) * (1.0 / self.factor);
        match self.value_type {
            ValueType::Float32 => {
                let f = x as f32;
                if !f.is_finite() {
                    return Err(RangeError::NotFinite { value });
                }
                Ok(f.to_bits() as u64)
            }
            ValueType::Float64 => {
                if !x.is_finite() {
                    return Err(RangeError::NotFinite { value });
                }
                Ok(x.to_bits())
            }
            ValueType::Unsigned | ValueType::Signed => {
                let ri = round_half_away(x);
                let (lo, hi) = self.raw_limits();
                if ri < lo || ri > hi {
                    return Err(RangeError::RawOutOfRange {
                        raw: ri,
                        min: lo,
                        max: hi,
                    });
                }
                Ok((ri as i64 as u64) & mask(self.len))
            }
        }
    }

    /// Raw integer (as the signal's signedness reads it) to raw bits, checking
    /// that it fits. Float signals take their IEEE bit pattern here.
    #[inline(always)]
    pub fn int_to_raw(&self, raw: i128) -> Result<u64, RangeError> {
        let (lo, hi) = match self.value_type {
            ValueType::Float32 | ValueType::Float64 => (0, mask(self.len) as i128),
            _ => self.raw_limits(),
        };
        if raw < lo || raw > hi {
            return Err(RangeError::RawOutOfRange { raw, min: lo, max: hi });
        }
        Ok((raw as i64 as u64) & mask(self.len))
    }

    /// Encodes a physical value into `data`; on error `data` is unchanged.
    #[inline(always)]
    pub fn encode(&self, data: &mut [u8], value: f64) -> Result<(), RangeError> {
        let raw = self.physical_to_raw(value)?;
        self.insert(data, raw);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(start_bit: u16, len: u8, order: ByteOrder, value_type: ValueType) -> SignalSpec {
        SignalSpec {
            start_bit,
            len,
            order,
            value_type,
            factor: 1.0,
            offset: 0.0,
            min: 0.0,
            max: 0.0,
        }
    }

    #[test]
    fn intel_crosses_bytes() {
        // 19-bit signal at bit 16 (TorqueCmd.Tau1 layout).
        let s = spec(16, 19, ByteOrder::LittleEndian, ValueType::Signed);
        let mut d = [0u8; 7];
        s.insert(&mut d, (-5i64) as u64);
        assert_eq!(s.raw_to_i64(s.extract(&d)), -5);
        assert_eq!(d, [0, 0, 0xFB, 0xFF, 0x07, 0, 0]);
    }

    #[test]
    fn motorola_sawtooth() {
        // cantools' example: Motorola 12-bit signal with start bit 7 covers
        // byte 0 fully and the high nibble of byte 1.
        let s = spec(7, 12, ByteOrder::BigEndian, ValueType::Unsigned);
        let mut d = [0u8; 2];
        s.insert(&mut d, 0xABC);
        assert_eq!(d, [0xAB, 0xC0]);
        assert_eq!(s.extract(&d), 0xABC);
        // Start bit 3, 8 bits: low nibble of byte 0 then high nibble of byte 1.
        let s = spec(3, 8, ByteOrder::BigEndian, ValueType::Unsigned);
        let mut d = [0u8; 2];
        s.insert(&mut d, 0x5A);
        assert_eq!(d, [0x05, 0xA0]);
    }

    #[test]
    fn sixty_four_bits_unaligned() {
        let s = spec(4, 60, ByteOrder::LittleEndian, ValueType::Unsigned);
        let mut d = [0xFFu8; 8];
        s.insert(&mut d, 0);
        assert_eq!(d, [0x0F, 0, 0, 0, 0, 0, 0, 0]);
        let s = spec(0, 64, ByteOrder::LittleEndian, ValueType::Float64);
        let mut d = [0u8; 8];
        s.encode(&mut d, -1.25).unwrap();
        assert_eq!(s.decode(&d), -1.25);
    }

    #[test]
    fn out_of_range_is_an_error_not_a_clamp() {
        let mut s = spec(0, 8, ByteOrder::LittleEndian, ValueType::Unsigned);
        s.min = 0.0;
        s.max = 100.0;
        let mut d = [7u8; 1];
        assert!(s.encode(&mut d, 100.5).is_err());
        assert_eq!(d, [7]);
        assert!(s.encode(&mut d, f64::NAN).is_err());
        s.max = 0.0; // no range: the raw bits limit
        assert!(s.encode(&mut d, 256.0).is_err());
        assert!(s.encode(&mut d, 255.0).is_ok());
    }

    #[test]
    fn rounding_is_half_away_from_zero_like_f64_round() {
        for x in [
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.4999999,
            -2.5000001,
            0.49999999999999994,
            1e15 + 0.5,
            3.0,
            -0.0,
        ] {
            assert_eq!(round_half_away(x), x.round() as i128, "{x}");
        }
        assert_eq!(round_half_away(1e300), i128::MAX);
    }

    #[test]
    fn word_path_equals_byte_path() {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for start in 0u16..64 {
            for len in 1u8..=64 {
                for order in [ByteOrder::LittleEndian, ByteOrder::BigEndian] {
                    let s = spec(start, len, order, ValueType::Unsigned);
                    if s.check_layout(8).is_err() {
                        continue;
                    }
                    let d = next().to_le_bytes();
                    assert_eq!(s.extract8(&d), s.extract(&d), "{start}|{len} {order:?}");
                    let (le, be) = (u64::from_le_bytes(d), u64::from_be_bytes(d));
                    for vt in [ValueType::Unsigned, ValueType::Signed] {
                        let s = spec(start, len, order, vt);
                        let f = s.word_field();
                        assert_eq!(f.raw(le, be), s.extract8(&d), "{start}|{len} {order:?}");
                        assert_eq!(
                            f.signed(f.raw(le, be)),
                            s.raw_to_i64(s.extract8(&d)),
                            "{start}|{len} {vt:?}"
                        );
                    }
                    let raw = next();
                    let (mut a, mut b) = (d, d);
                    s.insert8(&mut a, raw);
                    s.insert(&mut b, raw);
                    assert_eq!(a, b, "{start}|{len} {order:?}");
                }
            }
        }
    }

    #[test]
    fn layout_checks() {
        use ByteOrder::{BigEndian, LittleEndian};
        use ValueType::{Float32, Unsigned};
        // (start, len, order, type, fits in 8 bytes)
        for (start, len, order, vt, fits) in [
            (60, 8, LittleEndian, Unsigned, false),
            (56, 8, LittleEndian, Unsigned, true),
            (7, 64, BigEndian, Unsigned, true),
            (6, 64, BigEndian, Unsigned, false),
            (0, 16, LittleEndian, Float32, false),
        ] {
            let r = spec(start, len, order, vt).check_layout(8);
            assert_eq!(r.is_ok(), fits, "{start}|{len} {order:?} {vt:?}");
        }
    }
}
