//! The file header's Windows `SYSTEMTIME`s (read as UTC) as Unix
//! nanoseconds, and back, through [`crate::civil_time`].

use crate::civil_time::{CivilTime, days_in_month, unix_secs};

/// A `SYSTEMTIME` (year, month, day of week, day, hour, minute, second,
/// millisecond) as nanoseconds since the Unix epoch, read as UTC; `None`
/// when it is not a valid date from 1970 on (the zeros of a file without a
/// start time) or lies past 2554, beyond u64 nanoseconds.
pub(super) fn systemtime_to_ns(st: [u16; 8]) -> Option<u64> {
    let [year, month, _, day, hour, minute, second, ms] = st;
    let valid = year >= 1970
        && day >= 1
        && u32::from(day) <= days_in_month(i32::from(year), u32::from(month))
        && hour < 24
        && minute < 60
        && second < 60
        && ms < 1000;
    if !valid {
        return None;
    }
    let [year, month, day, hour, minute, second] = [year, month, day, hour, minute, second].map(u32::from);
    // From 1970 on: the seconds are positive.
    let secs = unix_secs(year as i32, month, day, hour, minute, second) as u64;
    secs.checked_mul(1_000_000_000)?.checked_add(u64::from(ms) * 1_000_000)
}

/// Nanoseconds since the Unix epoch as a `SYSTEMTIME` (UTC; truncated to the
/// millisecond; day of week 0 = Sunday).
pub(super) fn ns_to_systemtime(ns: u64) -> [u16; 8] {
    let t = CivilTime::from_unix_secs(ns / 1_000_000_000);
    [
        t.year.clamp(0, i64::from(u16::MAX)) as u16,
        t.month as u16,
        t.weekday as u16,
        t.day as u16,
        t.hour as u16,
        t.minute as u16,
        t.second as u16,
        (ns / 1_000_000 % 1000) as u16,
    ]
}
