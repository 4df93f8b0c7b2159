//! JSON writers without allocation per value: numbers (integers, fixed
//! point, floats with a DBC's decimals), times as `seconds.nanoseconds`, and
//! string literals, appended to a reused byte buffer. The decoded MCAP layout
//! ([`crate::decoded`]), [`crate::convert`] and `srxcan decode` use them.

use srx_protocol::frame::{POW10, Timestamp};
use std::io::Write as _;

const POW10F: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// `"00" "01" ... "99"`: two decimal digits per table entry, so a number is
/// formatted with half the divisions of a digit-at-a-time loop.
static DIGIT_PAIRS: [u8; 200] = {
    let mut t = [0u8; 200];
    let mut i = 0;
    while i < 100 {
        t[2 * i] = b'0' + (i / 10) as u8;
        t[2 * i + 1] = b'0' + (i % 10) as u8;
        i += 1;
    }
    t
};

/// Writes the decimal digits of `v` into `out`, ending just before `end`;
/// the bytes to their left are left as they are (a caller that wants zero
/// padding fills `out` with `b'0'` first).
#[inline(always)]
fn digits_into(out: &mut [u8], mut end: usize, mut v: u64) {
    while v >= 100 {
        let r = (v % 100) as usize * 2;
        v /= 100;
        end -= 2;
        out[end] = DIGIT_PAIRS[r];
        out[end + 1] = DIGIT_PAIRS[r + 1];
    }
    if v >= 10 {
        let r = v as usize * 2;
        out[end - 2] = DIGIT_PAIRS[r];
        out[end - 1] = DIGIT_PAIRS[r + 1];
    } else if end > 0 {
        out[end - 1] = b'0' + v as u8;
    }
}

/// Appends the block `tmp` cut to its first `len` bytes: a copy of constant
/// size (inlined stores) instead of a `memcpy` call of run-time length.
#[inline(always)]
fn put_prefix<const N: usize>(b: &mut Vec<u8>, tmp: &[u8; N], len: usize) {
    let at = b.len();
    b.extend_from_slice(tmp);
    b.truncate(at + len);
}

/// Appends the decimal digits of `v`.
#[inline]
pub fn push_u64(b: &mut Vec<u8>, v: u64) {
    if v < 10 {
        b.push(b'0' + v as u8);
        return;
    }
    if v < 100 {
        let r = v as usize * 2;
        b.extend_from_slice(&[DIGIT_PAIRS[r], DIGIT_PAIRS[r + 1]]);
        return;
    }
    let n = v.ilog10() as usize + 1;
    let mut tmp = [0u8; 20];
    digits_into(&mut tmp, n, v);
    put_prefix(b, &tmp, n);
}

/// `(a / 10^d, a % 10^d)` for `d <= 9`, each divisor a constant so that the
/// division is a multiplication.
#[inline(always)]
fn split_pow10(a: u64, d: u8) -> (u64, u64) {
    macro_rules! by {
        ($p:expr) => {
            (a / $p, a % $p)
        };
    }
    match d {
        0 => (a, 0),
        1 => by!(10),
        2 => by!(100),
        3 => by!(1_000),
        4 => by!(10_000),
        5 => by!(100_000),
        6 => by!(1_000_000),
        7 => by!(10_000_000),
        8 => by!(100_000_000),
        _ => by!(POW10[9]),
    }
}

/// Appends `v / 10^d` (d <= 9) as the shortest exact decimal.
#[inline]
pub fn push_fixed(b: &mut Vec<u8>, v: i64, d: u8) {
    if v < 0 {
        b.push(b'-');
    }
    let (int, frac) = split_pow10(v.unsigned_abs(), d.min(9));
    push_u64(b, int);
    push_fraction(b, frac, d.min(9) as usize);
}

/// Appends `.` and the `digits`-digit decimal fraction `frac` (`frac <
/// 10^digits`, `digits <= 9`) without its trailing zeros; nothing for 0.
#[inline]
fn push_fraction(b: &mut Vec<u8>, mut frac: u64, mut digits: usize) {
    if frac == 0 {
        return;
    }
    while frac % 10 == 0 {
        frac /= 10;
        digits -= 1;
    }
    // `.` then the digits, zero-padded on the left to `digits`.
    let mut tmp = [b'0'; 10];
    tmp[0] = b'.';
    digits_into(&mut tmp, digits + 1, frac);
    put_prefix(b, &tmp, digits + 1);
}

/// Appends `v` (`< 10^6`) as exactly six digits, zero-padded.
#[inline]
pub fn push_6_digits(b: &mut Vec<u8>, v: u32) {
    let mut tmp = [b'0'; 6];
    let v = v as usize % 1_000_000;
    let (hi, mid, lo) = (v / 10_000 * 2, v / 100 % 100 * 2, v % 100 * 2);
    tmp[0] = DIGIT_PAIRS[hi];
    tmp[1] = DIGIT_PAIRS[hi + 1];
    tmp[2] = DIGIT_PAIRS[mid];
    tmp[3] = DIGIT_PAIRS[mid + 1];
    tmp[4] = DIGIT_PAIRS[lo];
    tmp[5] = DIGIT_PAIRS[lo + 1];
    b.extend_from_slice(&tmp);
}

/// A JSON number: the exact short decimal when the signal's scaling has
/// `decimals` digits, else the shortest round-trip form; `null` for NaN and
/// infinities.
#[inline]
pub fn push_number(b: &mut Vec<u8>, v: f64, decimals: Option<u8>) {
    if !v.is_finite() {
        b.extend_from_slice(b"null");
        return;
    }
    if let Some(d) = decimals {
        let d = (d as usize).min(9);
        let scaled = (v * POW10F[d]).round();
        if scaled.abs() < 9.0e15 {
            push_fixed(b, scaled as i64, d as u8);
            return;
        }
    }
    let _ = write!(b, "{v}");
}

/// A decoded signal's value: an integer signal whose factor and offset are
/// whole numbers is written from the integer `raw × factor + offset`,
/// exactly (64-bit values: 2^53 + 1 stays 9007199254740993, not the
/// double's 9007199254740992); every other value as [`push_number`] writes it.
#[inline]
pub fn push_signal(
    b: &mut Vec<u8>,
    spec: &srx_protocol::codec::SignalSpec,
    raw: u64,
    value: f64,
    decimals: Option<u8>,
) {
    use srx_protocol::codec::ValueType;
    let whole = |x: f64| x.fract() == 0.0 && x.abs() < 9.2e18;
    if spec.len > 52
        && matches!(spec.value_type, ValueType::Unsigned | ValueType::Signed)
        && whole(spec.factor)
        && whole(spec.offset)
    {
        let int = match spec.value_type {
            ValueType::Signed => spec.raw_to_i64(raw) as i128,
            _ => raw as i128,
        };
        let exact = int
            .checked_mul(spec.factor as i128)
            .and_then(|x| x.checked_add(spec.offset as i128));
        if let Some(v) = exact {
            let _ = write!(b, "{v}");
            return;
        }
    }
    push_number(b, value, decimals);
}

/// `seconds.nanoseconds` with trailing zeros dropped (`12.001`).
#[inline]
pub fn push_secs(b: &mut Vec<u8>, t: Timestamp) {
    let ns = t.as_nanos();
    push_u64(b, ns / 1_000_000_000);
    push_fraction(b, ns % 1_000_000_000, 9);
}

/// A JSON string literal.
pub fn push_json_str(b: &mut Vec<u8>, s: &str) {
    b.push(b'"');
    if s.bytes().all(|c| c >= 0x20 && c != b'"' && c != b'\\') {
        b.extend_from_slice(s.as_bytes());
        b.push(b'"');
        return;
    }
    for c in s.chars() {
        match c {
            '"' => b.extend_from_slice(b"\\\""),
            '\\' => b.extend_from_slice(b"\\\\"),
            '\n' => b.extend_from_slice(b"\\n"),
            '\r' => b.extend_from_slice(b"\\r"),
            '\t' => b.extend_from_slice(b"\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(b, "\\u{:04x}", c as u32);
            }
            c => {
                let mut tmp = [0u8; 4];
                b.extend_from_slice(c.encode_utf8(&mut tmp).as_bytes());
            }
        }
    }
    b.push(b'"');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_and_fixed_point_numbers_drop_trailing_zeros_only() {
        let secs = |ns| {
            let mut b = Vec::new();
            push_secs(&mut b, Timestamp(ns));
            String::from_utf8(b).unwrap()
        };
        assert_eq!(secs(12_001_000_000), "12.001");
        assert_eq!(secs(12_000_000_000), "12");
        assert_eq!(secs(1_700_000_000_000_000_001), "1700000000.000000001");
        assert_eq!(secs(999_999_999), "0.999999999");
        let fixed = |v, d| {
            let mut b = Vec::new();
            push_fixed(&mut b, v, d);
            String::from_utf8(b).unwrap()
        };
        assert_eq!(fixed(-5, 4), "-0.0005");
        assert_eq!(fixed(262_143, 3), "262.143");
        assert_eq!(fixed(1_000_000_000, 9), "1");
        assert_eq!(fixed(-1_234_567_890, 9), "-1.23456789");
        assert_eq!(fixed(7, 0), "7");
    }

    /// The table-driven writers against `format!` on every digit count and
    /// around each power of ten (a wrong pair index or length shows here).
    #[test]
    fn integer_and_fraction_writers_agree_with_format() {
        let mut values: Vec<u64> = vec![0, 1, 9, 10, 11, 99, 100, 101, 999, u64::MAX, u64::MAX - 1];
        for p in 1..20 {
            let t = 10u64.pow(p);
            values.extend([t - 1, t, t + 1, t + t / 2 + 7]);
        }
        let mut b = Vec::new();
        for &v in &values {
            b.clear();
            push_u64(&mut b, v);
            assert_eq!(std::str::from_utf8(&b).unwrap(), v.to_string());
            for d in 0..=9u8 {
                let Ok(v) = i64::try_from(v) else { continue };
                for v in [v, -v] {
                    b.clear();
                    push_fixed(&mut b, v, d);
                    let p = 10i128.pow(d as u32);
                    let (int, frac) = ((v as i128).abs() / p, (v as i128).abs() % p);
                    let mut want = if v < 0 { "-".to_owned() } else { String::new() };
                    want += &int.to_string();
                    if frac != 0 {
                        let f = format!("{frac:0w$}", w = d as usize);
                        want += ".";
                        want += f.trim_end_matches('0');
                    }
                    assert_eq!(std::str::from_utf8(&b).unwrap(), want, "{v} / 10^{d}");
                }
            }
        }
        for v in [0u32, 7, 10, 999, 1000, 123_456, 999_999] {
            b.clear();
            push_6_digits(&mut b, v);
            assert_eq!(std::str::from_utf8(&b).unwrap(), format!("{v:06}"));
        }
    }
}
