//! Realtime plumbing for the period loop's thread: the monotonic clock,
//! sleeping to absolute deadlines (`clock_nanosleep(CLOCK_MONOTONIC,
//! TIMER_ABSTIME)`, not a tokio timer with its 1 ms granularity), and the
//! optional SCHED_FIFO priority and `mlockall`.

/// CLOCK_MONOTONIC now \[ns\].
pub fn mono_now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleep until CLOCK_MONOTONIC reaches `deadline_ns` (returns at once if it
/// has). Restarts after signals, so a signal never shortens a period.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; with TIMER_ABSTIME the remainder pointer is unused.
        let r = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if r != libc::EINTR {
            return;
        }
    }
}

/// What [`setup_thread`] managed to do; `warnings` holds one line per thing it could not.
#[derive(Debug, Default, Clone)]
pub struct RtSetup {
    /// SCHED_FIFO with this priority is in force.
    pub fifo_priority: Option<i32>,
    /// All pages are locked in memory.
    pub memory_locked: bool,
    /// One clear line per request that was not granted.
    pub warnings: Vec<String>,
}

/// Prepare the calling thread for the realtime loop: SCHED_FIFO at
/// `fifo_priority` (1..=99) if given, and `mlockall(MCL_CURRENT | MCL_FUTURE)`
/// if `lock_memory`. Not being permitted is not an error: the run goes on with
/// a warning (timing then depends on the load of the machine).
pub fn setup_thread(fifo_priority: Option<i32>, lock_memory: bool) -> RtSetup {
    let mut out = RtSetup::default();
    if let Some(p) = fifo_priority {
        let param = libc::sched_param { sched_priority: p };
        // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            out.fifo_priority = Some(p);
        } else {
            out.warnings.push(format!(
                "cannot set SCHED_FIFO priority {p} ({}): running with normal scheduling; grant CAP_SYS_NICE or set an rtprio limit to get it",
                std::io::Error::last_os_error()
            ));
        }
    }
    if lock_memory {
        // SAFETY: plain syscall with flag arguments.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r == 0 {
            out.memory_locked = true;
        } else {
            out.warnings.push(format!(
                "cannot lock memory with mlockall ({}): page faults may delay cycles; grant CAP_IPC_LOCK or raise the memlock limit",
                std::io::Error::last_os_error()
            ));
        }
    }
    out
}

/// The kernel's preemption model when it is one that a SCHED_FIFO thread
/// cannot rely on: `none` or `voluntary` (from
/// `/sys/kernel/debug/sched/preempt`, else the `preempt=` of the kernel's
/// command line). Under those, a realtime thread that wakes waits until the
/// task running on its CPU leaves the kernel by itself: on a machine busy
/// with other work (compilers, I/O) that is milliseconds, whatever the
/// priority, and a realtime run misses frames. `None`: full preemption, or
/// not known.
pub fn weak_preemption() -> Option<String> {
    let debugfs = std::fs::read_to_string("/sys/kernel/debug/sched/preempt").ok();
    let cmdline = std::fs::read_to_string("/proc/cmdline").ok();
    weak_preemption_of(debugfs.as_deref(), cmdline.as_deref())
}

/// [`weak_preemption`] from the two files' texts: the debugfs file marks the
/// model in force with parentheses (`none (voluntary) full`).
fn weak_preemption_of(debugfs: Option<&str>, cmdline: Option<&str>) -> Option<String> {
    let model = debugfs
        .and_then(|s| {
            s.split_whitespace()
                .find(|w| w.starts_with('(') && w.ends_with(')'))
                .map(|w| w.trim_matches(['(', ')']).to_string())
        })
        .or_else(|| {
            cmdline?
                .split_whitespace()
                .take_while(|w| *w != "--")
                .find_map(|w| w.strip_prefix("preempt="))
                .map(str::to_string)
        })?;
    matches!(model.as_str(), "none" | "voluntary").then_some(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kernel_without_full_preemption_is_named() {
        assert_eq!(
            weak_preemption_of(Some("none (voluntary) full lazy\n"), None).as_deref(),
            Some("voluntary")
        );
        assert_eq!(
            weak_preemption_of(Some("none voluntary (full) lazy\n"), Some("preempt=none")),
            None
        );
        assert_eq!(
            weak_preemption_of(None, Some("quiet preempt=none sched_delay_zero=0 -- preempt=full")).as_deref(),
            Some("none")
        );
        assert_eq!(weak_preemption_of(None, Some("quiet -- preempt=none")), None);
        assert_eq!(weak_preemption_of(None, None), None);
    }

    #[test]
    fn sleeping_to_a_past_deadline_returns_and_time_moves_forward() {
        let a = mono_now_ns();
        sleep_until_ns(a.saturating_sub(1_000_000));
        sleep_until_ns(a + 100_000);
        assert!(mono_now_ns() >= a + 100_000);
    }
}
