//! Counting over sliding windows of cycles, in fixed-size state: the
//! one-bit-per-cycle histories of missing frames and E2E errors
//! ([`count_in_window`]), and the ECU's rejected commands ([`RejectWindow`])
//! with the check on its rejection counters ([`Rejections`]).

use super::{Fault, SafetyLimits};
use crate::wire::EcuStatus;

/// How many of the last `window` (1..=128) cycles are set in `hist`, a
/// history with one bit per cycle, the newest in bit 0.
pub(super) fn count_in_window(hist: u128, window: u32) -> u32 {
    let mask = if window >= 128 {
        u128::MAX
    } else {
        (1u128 << window) - 1
    };
    (hist & mask).count_ones()
}

/// The largest value of an EcuStatus rejection counter (7 bits; the ECU
/// saturates there, so a counter standing at it hides further rejections).
pub const REJECTED_WIRE_MAX: u8 = 127;

/// Buckets of [`RejectWindow`].
const REJECT_BUCKETS: usize = 16;

/// Rejections counted over a sliding window of cycles, in 16 buckets of
/// ceil(window / 16) cycles each, so any rate of EcuStatus frames fits.
/// The window counted is up to one bucket longer than asked (never
/// shorter). Fixed-size: no allocation.
#[derive(Clone, Copy, Debug, Default)]
struct RejectWindow {
    /// Rejections per bucket.
    count: [u32; REJECT_BUCKETS],
    /// The bucket number (cycle / bucket length) each slot holds.
    bucket: [u64; REJECT_BUCKETS],
}

impl RejectWindow {
    fn bucket_len(window: u32) -> u64 {
        u64::from(window).div_ceil(REJECT_BUCKETS as u64).max(1)
    }

    fn add(&mut self, cycle: u64, n: u32, window: u32) {
        let b = cycle / Self::bucket_len(window);
        let slot = (b % REJECT_BUCKETS as u64) as usize;
        if self.bucket[slot] != b || self.count[slot] == 0 {
            self.bucket[slot] = b;
            self.count[slot] = 0;
        }
        self.count[slot] = self.count[slot].saturating_add(n);
    }

    /// Rejections in the window that ends at `cycle`.
    fn count(&self, cycle: u64, window: u32) -> u32 {
        let b = cycle / Self::bucket_len(window);
        (0..REJECT_BUCKETS)
            .filter(|&i| self.count[i] > 0 && self.bucket[i] <= b && b - self.bucket[i] < REJECT_BUCKETS as u64)
            .map(|i| self.count[i])
            .fold(0u32, u32::saturating_add)
    }
}

/// The ECU's rejection counters (EcuStatus RejectedCrc, RejectedCounter,
/// RejectedLimit, RejectedState) from one valid status to the next, and
/// the commands lost on the way counted over `rejected_window_periods`.
/// The ECU's counters are cumulative: only rises count. Fixed-size.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Rejections {
    /// The counters of the previous valid EcuStatus.
    previous: Option<[u8; 4]>,
    /// RejectedCrc + RejectedCounter rises while arming or enabled.
    window: RejectWindow,
}

impl Rejections {
    /// Count the lost commands afresh (on arming: before, the ECU may not
    /// have been running); the previous counters stay, so that a rise is
    /// still one.
    pub(super) fn restart_window(&mut self) {
        self.window = RejectWindow::default();
    }

    /// Take cycle `cycle`'s valid EcuStatus `st`; `driving` while arming or
    /// enabled, when lost commands count. The fault its counters show, if
    /// any: RejectedLimit or RejectedState rose (or RejectedCrc or
    /// RejectedCounter with `rejected_max_in_window` = 0), more commands
    /// were lost within the window than `rejected_max_in_window`, or a
    /// counter stands at [`REJECTED_WIRE_MAX`]. The machine trips on it only
    /// while driving outside dry run.
    pub(super) fn update(&mut self, st: &EcuStatus, cycle: u64, driving: bool, limits: &SafetyLimits) -> Option<Fault> {
        let mut fault = None;
        let now = [
            st.rejected_crc,
            st.rejected_counter,
            st.rejected_limit,
            st.rejected_state,
        ];
        const NAMES: [&str; 4] = ["RejectedCrc", "RejectedCounter", "RejectedLimit", "RejectedState"];
        if let Some(before) = self.previous {
            // Crc and Counter: commands lost on the way (damaged, or a
            // cycle late); counted in a window. Limit and State: the ECU
            // refused a command on its own terms, a fault at once.
            let tolerant = limits.rejected_max_in_window > 0;
            fault = (0..4)
                .find(|&i| now[i] > before[i] && (i >= 2 || !tolerant))
                .map(|i| Fault::EcuRejected {
                    counter: NAMES[i],
                    from: before[i],
                    to: now[i],
                });
            let lost = u32::from(now[0].saturating_sub(before[0])) + u32::from(now[1].saturating_sub(before[1]));
            let window = limits.rejected_window_periods.max(1);
            if lost > 0 && driving {
                self.window.add(cycle, lost, window);
            }
            let rejected = self.window.count(cycle, window);
            if fault.is_none() && tolerant && rejected > limits.rejected_max_in_window {
                fault = Some(Fault::EcuRejectedRate {
                    rejected,
                    window,
                    max: limits.rejected_max_in_window,
                });
            }
        }
        if fault.is_none() {
            fault = (0..4)
                .find(|&i| now[i] >= REJECTED_WIRE_MAX)
                .map(|i| Fault::EcuCounterSaturated { counter: NAMES[i] });
        }
        self.previous = Some(now);
        fault
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{assert_trips, enabled, good, status};
    use super::super::{Fault, Observation, Reaction, Safety, SafetyLimits, State, Verdict};
    use super::*;
    use crate::wire::{Command, EcuState, EcuStatus};

    #[test]
    fn a_command_the_ecu_refused_on_its_own_terms_is_a_fault_naming_the_counter() {
        let (mut s, k) = enabled(false);
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                rejected_limit: 1,
                ..status(EcuState::Enabled)
            }),
            ..good(k, None)
        });
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::EcuRejected {
                counter: "RejectedLimit",
                from: 0,
                to: 1
            }
        );
        assert_eq!(f.reaction(), Reaction::QuickStop);
        assert_eq!(f.reaction().command(), Command::QuickStop);
        // Counts from before the run (the ECU's are cumulative) are no fault.
        let mut s = Safety::new(SafetyLimits::default(), false);
        let old = EcuStatus {
            rejected_crc: 40,
            ..status(EcuState::Ready)
        };
        s.request_arm();
        assert_eq!(
            s.observe(&Observation {
                status: Some(old),
                ..good(0, None)
            })
            .command,
            Some(Command::Enable)
        );
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                state: EcuState::Enabled,
                ..old
            }),
            ..good(1, None)
        });
        assert_eq!(v.state, State::Enabled);
    }

    /// Enabled at cycle `k`, EcuStatus every 50 cycles (10 Hz at 500 Hz)
    /// reporting `crc` and `counter` as given per status; the verdicts.
    fn statuses(s: &mut Safety, k: u64, counts: &[(u8, u8)]) -> Vec<Verdict> {
        counts
            .iter()
            .enumerate()
            .map(|(i, &(crc, counter))| {
                s.observe(&Observation {
                    status: Some(EcuStatus {
                        rejected_crc: crc,
                        rejected_counter: counter,
                        ..status(EcuState::Enabled)
                    }),
                    ..good(k + 50 * i as u64, None)
                })
            })
            .collect()
    }

    #[test]
    fn isolated_commands_lost_to_the_bus_are_tolerated_within_the_window() {
        // Defaults: at most 5 rejected as damaged or late in 500 periods.
        let (mut s, k) = enabled(false);
        // Two rejections a second (one every fifth EcuStatus, RejectedCrc
        // and RejectedCounter in turn), for a minute.
        let counts: Vec<(u8, u8)> = (0..600u32).map(|i| ((i / 10) as u8, ((i + 5) / 10) as u8)).collect();
        for v in statuses(&mut s, k, &counts) {
            assert_eq!((v.state, v.new_fault), (State::Enabled, None));
            assert!(v.torque_allowed);
        }
    }

    #[test]
    fn more_rejected_commands_than_the_window_allows_are_a_fault() {
        let (mut s, k) = enabled(false);
        // 2 + 3 = 5 within 100 periods: still running; the sixth trips.
        let v = statuses(&mut s, k, &[(0, 0), (1, 1), (2, 3)]);
        assert!(v.iter().all(|v| v.state == State::Enabled && v.new_fault.is_none()));
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                rejected_crc: 2,
                rejected_counter: 4,
                ..status(EcuState::Enabled)
            }),
            ..good(k + 150, None)
        });
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::EcuRejectedRate {
                rejected: 6,
                window: 500,
                max: 5
            }
        );
        assert_eq!(f.reaction(), Reaction::QuickStop);
        assert!(
            f.to_string().contains("controller.safety.rejected_max_in_window = 5"),
            "{f}"
        );
    }

    #[test]
    fn rejections_older_than_the_window_no_longer_count() {
        let (mut s, k) = enabled(false);
        // 5 at once, then 5 more 600 periods later (the first five out of
        // the window by then): no fault.
        let mut counts = vec![(0, 0), (0, 5)];
        counts.extend(std::iter::repeat_n((0, 5), 11));
        counts.push((0, 10));
        let v = statuses(&mut s, k, &counts);
        assert!(v.iter().all(|v| v.state == State::Enabled), "{:?}", v.last());
    }

    #[test]
    fn with_no_tolerance_the_first_rejected_command_is_a_fault() {
        let limits = SafetyLimits {
            rejected_max_in_window: 0,
            ..SafetyLimits::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        s.observe(&good(0, Some(EcuState::Ready)));
        assert_eq!(s.observe(&good(1, Some(EcuState::Enabled))).state, State::Enabled);
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                rejected_counter: 1,
                ..status(EcuState::Enabled)
            }),
            ..good(2, None)
        });
        assert_eq!(
            assert_trips(v, false),
            Fault::EcuRejected {
                counter: "RejectedCounter",
                from: 0,
                to: 1
            }
        );
    }

    #[test]
    fn a_rejection_counter_at_its_wire_maximum_is_a_fault_as_it_hides_further_rejections() {
        // Already saturated before the run (the ECU's counts are cumulative):
        // arming faults, naming the counter and the remedy.
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.request_arm();
        let saturated = EcuStatus {
            rejected_counter: REJECTED_WIRE_MAX,
            ..status(EcuState::Ready)
        };
        let v = s.observe(&Observation {
            status: Some(saturated),
            ..good(0, None)
        });
        assert_eq!(v.state, State::Arming);
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                state: EcuState::Enabled,
                ..saturated
            }),
            ..good(1, None)
        });
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::EcuCounterSaturated {
                counter: "RejectedCounter"
            }
        );
        assert!(f.to_string().contains("power-cycle the ECU"), "{f}");
        // Reaching it during the run, within the tolerance, faults too.
        // One rejection every 12 EcuStatus frames (1.2 s), alone in its window.
        let (mut s, k) = enabled(false);
        let counts: Vec<(u8, u8)> = (0..=12 * u32::from(REJECTED_WIRE_MAX))
            .map(|i| (0, (i / 12) as u8))
            .collect();
        let v = statuses(&mut s, k, &counts);
        assert!(v[..v.len() - 1].iter().all(|v| v.new_fault.is_none()));
        let last = v.iter().find(|v| v.new_fault.is_some()).expect("a fault");
        assert_eq!(
            last.new_fault,
            Some(Fault::EcuCounterSaturated {
                counter: "RejectedCounter"
            })
        );
    }
}
