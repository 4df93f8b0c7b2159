//! The file header's Windows `SYSTEMTIME`s (read as UTC) as Unix
//! nanoseconds, and back.

/// Days since 1970-01-01 of the proleptic Gregorian date `y-m-d`: Howard
/// Hinnant's `days_from_civil` ("chrono-Compatible Low-Level Date
/// Algorithms", 2013).
pub(super) fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m as i64 + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d as i64 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date `(y, m, d)` of day `z` since 1970-01-01: Hinnant's
/// `civil_from_days` (same source).
pub(super) fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// A `SYSTEMTIME` (year, month, day of week, day, hour, minute, second,
/// millisecond) as nanoseconds since the Unix epoch, read as UTC; `None`
/// when it is not a valid date from 1970 on (the zeros of a file without a
/// start time) or lies past 2554, beyond u64 nanoseconds.
pub(super) fn systemtime_to_ns(st: [u16; 8]) -> Option<u64> {
    let [year, month, _, day, hour, minute, second, ms] = st;
    let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
    let mdays = [31, if leap { 29 } else { 28 }, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    let valid = year >= 1970
        && (1..=12).contains(&month)
        && day >= 1
        && day <= mdays[usize::from(month - 1).min(11)]
        && hour < 24
        && minute < 60
        && second < 60
        && ms < 1000;
    if !valid {
        return None;
    }
    let days = days_from_civil(i64::from(year), u32::from(month), u32::from(day));
    let secs = days as u64 * 86_400 + u64::from(hour) * 3600 + u64::from(minute) * 60 + u64::from(second);
    secs.checked_mul(1_000_000_000)?.checked_add(u64::from(ms) * 1_000_000)
}

/// Nanoseconds since the Unix epoch as a `SYSTEMTIME` (UTC; truncated to the
/// millisecond; day of week 0 = Sunday).
pub(super) fn ns_to_systemtime(ns: u64) -> [u16; 8] {
    let secs = ns / 1_000_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let (y, m, d) = civil_from_days(days);
    let dow = (days + 4).rem_euclid(7); // 1970-01-01 was a Thursday
    [
        y.clamp(0, i64::from(u16::MAX)) as u16,
        m as u16,
        dow as u16,
        d as u16,
        (rem / 3600) as u16,
        (rem % 3600 / 60) as u16,
        (rem % 60) as u16,
        (ns / 1_000_000 % 1000) as u16,
    ]
}
