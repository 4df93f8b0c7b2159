//! Stopping a run on SIGINT or SIGTERM the way a fault stops it: the loop
//! ends its cycle, disables the arm (Disable or a quick stop on the bus), the
//! recorder closes `run.mcap` and `bus.log` completely, and the summary and
//! figures of the part that ran are written with the outcome
//! [`STOPPED_BY_SIGNAL`].
//!
//! [`StopRequest`] is the flag the period loop polls once a cycle
//! ([`StopRequest::flag`], what [`srx_controller::runner::spawn`] and
//! [`srx_controller::cycle::run`] take) and the signal that set it.
//! [`on_signals`] installs the handler thread of a binary: the first SIGINT or
//! SIGTERM asks for the stop; a second one, if the run is stuck, ends the
//! process at once with the signal's exit status (the files may then be
//! incomplete). [`StopRequest::exit_code`] is the shell's convention,
//! 128 + the signal's number: 130 for SIGINT, 143 for SIGTERM.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// The outcome a summary names for a run a signal stopped.
pub const STOPPED_BY_SIGNAL: &str = "stopped by signal";

/// A request to stop the runs of this process, and the signal behind it.
#[derive(Debug, Default)]
pub struct StopRequest {
    flag: Arc<AtomicBool>,
    /// The signal's number; 0: none (yet).
    signal: AtomicI32,
}

impl StopRequest {
    /// No stop requested.
    pub fn new() -> Self {
        StopRequest::default()
    }

    /// The flag the loop polls (set by [`request`](Self::request); a replay's
    /// bus sets it too, at the end of its log).
    pub fn flag(&self) -> &Arc<AtomicBool> {
        &self.flag
    }

    /// Ask for the stop because of signal `signal` (its number).
    pub fn request(&self, signal: i32) {
        // The signal first: whoever sees the flag sees why.
        self.signal.store(signal, Ordering::Release);
        self.flag.store(true, Ordering::Release);
    }

    /// The signal that asked for the stop, if one did.
    pub fn signal(&self) -> Option<i32> {
        match self.signal.load(Ordering::Acquire) {
            0 => None,
            s => Some(s),
        }
    }

    /// Its name (`SIGINT`, `SIGTERM`, else `signal N`).
    pub fn signal_name(&self) -> Option<String> {
        self.signal().map(signal_name)
    }

    /// The process's exit status after the stop: 128 + the signal's number
    /// (130 for SIGINT, 143 for SIGTERM); `None` when no signal asked.
    pub fn exit_code(&self) -> Option<u8> {
        self.signal().and_then(|s| u8::try_from(128 + s).ok())
    }
}

/// The name of signal `n`.
pub fn signal_name(n: i32) -> String {
    match n {
        signal_hook::consts::SIGINT => "SIGINT".into(),
        signal_hook::consts::SIGTERM => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

/// Install the SIGINT/SIGTERM handler of the binary `program` on a thread of
/// its own: the first signal calls [`StopRequest::request`] and says on
/// stderr that the run is stopping; a second one ends the process at once
/// with exit status 128 + its number.
pub fn on_signals(stop: Arc<StopRequest>, program: &'static str) -> std::io::Result<()> {
    let mut signals = signal_hook::iterator::Signals::new([signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM])?;
    std::thread::Builder::new().name("srx-signals".into()).spawn(move || {
        for (n, sig) in signals.forever().enumerate() {
            if n == 0 {
                stop.request(sig);
                srx_driver::cli::errln(&format!(
                    "{program}: {}: stopping after this cycle, the arm disabled, the files finished (a second signal ends at once)",
                    signal_name(sig)
                ));
                continue;
            }
            srx_driver::cli::errln(&format!("{program}: second {}: exiting at once", signal_name(sig)));
            std::process::exit(128 + sig);
        }
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signal_sets_the_flag_and_gives_the_shells_exit_status() {
        let s = StopRequest::new();
        assert!(!s.flag().load(Ordering::Acquire));
        assert_eq!(s.exit_code(), None);
        s.request(signal_hook::consts::SIGTERM);
        assert!(s.flag().load(Ordering::Acquire));
        assert_eq!(s.exit_code(), Some(143));
        assert_eq!(s.signal_name().as_deref(), Some("SIGTERM"));
        let i = StopRequest::new();
        i.request(signal_hook::consts::SIGINT);
        assert_eq!(i.exit_code(), Some(130));
    }
}
