//! Civil dates (proleptic Gregorian, UTC) and Unix time, both ways: what
//! ASC's date lines and BLF's `SYSTEMTIME` fields are read and written with.
//!
//! The day counts are Howard Hinnant's `days_from_civil` and
//! `civil_from_days` ("chrono-Compatible Low-Level Date Algorithms", 2013).
//! Nothing here panics or overflows: years are `i32`, their day counts fit
//! an `i64` many times over.

/// Seconds in a day (UTC has no leap seconds in Unix time).
const SECS_PER_DAY: u64 = 86_400;

/// Days since 1970-01-01 of the date `year-month-day` (month 1..=12; a day
/// past the month's end counts on into the next).
pub(crate) fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (i64::from(month) + 9) % 12;
    let doy = (153 * mp + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date `(year, month, day)` of day `days` since 1970-01-01 (`days` of
/// a `u64` of seconds: within ±2^48).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// The days of month `month` (1..=12) of `year`; 0 for another month.
pub(crate) fn days_in_month(year: i32, month: u32) -> u32 {
    let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if leap => 29,
        2 => 28,
        _ => 0,
    }
}

/// Seconds since the Unix epoch of a UTC wall time (negative before 1970).
pub(crate) fn unix_secs(year: i32, month: u32, day: u32, hour: u32, minute: u32, second: u32) -> i64 {
    days_from_civil(year, month, day) * SECS_PER_DAY as i64
        + i64::from(hour) * 3600
        + i64::from(minute) * 60
        + i64::from(second)
}

/// A Unix time's UTC wall time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct CivilTime {
    pub(crate) year: i64,
    /// 1..=12.
    pub(crate) month: u32,
    /// 1..=31.
    pub(crate) day: u32,
    /// 0 = Sunday ..= 6 = Saturday.
    pub(crate) weekday: u32,
    pub(crate) hour: u32,
    pub(crate) minute: u32,
    pub(crate) second: u32,
}

impl CivilTime {
    /// The wall time `secs` seconds after 1970-01-01 00:00:00 UTC.
    pub(crate) fn from_unix_secs(secs: u64) -> Self {
        let days = (secs / SECS_PER_DAY) as i64;
        let rem = (secs % SECS_PER_DAY) as u32;
        let (year, month, day) = civil_from_days(days);
        CivilTime {
            year,
            month,
            day,
            weekday: (days + 4).rem_euclid(7) as u32, // 1970-01-01 was a Thursday
            hour: rem / 3600,
            minute: rem % 3600 / 60,
            second: rem % 60,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_day_counts_map_both_ways() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2000, 3, 1), 11_017);
        assert_eq!(days_from_civil(1969, 12, 31), -1);
        for days in [-800_000, -1, 0, 59, 60, 11_016, 19_782, 2_000_000] {
            let (y, m, d) = civil_from_days(days);
            assert_eq!(days_from_civil(y as i32, m, d), days, "{y}-{m}-{d}");
        }
        // The extremes of the argument types neither panic nor overflow.
        let _ = days_from_civil(i32::MIN, u32::MAX, u32::MAX);
        let _ = unix_secs(i32::MAX, u32::MAX, u32::MAX, u32::MAX, u32::MAX, u32::MAX);
    }

    #[test]
    fn a_unix_time_has_its_utc_wall_time_and_weekday() {
        // 2023-11-14 22:13:20 UTC, a Tuesday.
        let t = CivilTime::from_unix_secs(1_700_000_000);
        assert_eq!(
            (t.year, t.month, t.day, t.weekday, t.hour, t.minute, t.second),
            (2023, 11, 14, 2, 22, 13, 20)
        );
        assert_eq!(unix_secs(2023, 11, 14, 22, 13, 20), 1_700_000_000);
        assert_eq!(CivilTime::from_unix_secs(0).weekday, 4);
    }

    #[test]
    fn february_has_29_days_in_leap_years_only() {
        assert_eq!(days_in_month(2024, 2), 29);
        assert_eq!(days_in_month(2023, 2), 28);
        assert_eq!(days_in_month(1900, 2), 28);
        assert_eq!(days_in_month(2000, 2), 29);
        assert_eq!(days_in_month(2023, 4), 30);
        assert_eq!(days_in_month(2023, 13), 0);
    }
}
