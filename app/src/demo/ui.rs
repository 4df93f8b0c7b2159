//! The demo's side of the terminal: a progress bar per experiment, a
//! progress line redrawn in place (the sweep's), and the short table of
//! results the demo prints at the end.

use crate::analysis::{Progress, Summary, TrueStateLyapunov};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Whether a progress bar or line is drawn on stderr's last line, without a
/// newline (changed only with stderr locked).
static BAR_ON_LINE: AtomicBool = AtomicBool::new(false);

/// The log's writer on a terminal with a progress bar: a log line first
/// clears a bar drawn on the current line (the bar is drawn again below it
/// at its next tick), so that a log line never continues a bar's line.
/// Give it to `tracing_subscriber::fmt().with_writer(..)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct LogLines;

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for LogLines {
    type Writer = std::io::StderrLock<'static>;
    fn make_writer(&'a self) -> Self::Writer {
        use std::io::Write;
        let mut err = std::io::stderr().lock();
        if BAR_ON_LINE.swap(false, Ordering::AcqRel) {
            // Back to the line's start and erase it (ANSI EL).
            let _ = err.write_all(b"\r\x1b[K");
        }
        err
    }
}

/// Draw a progress bar on stderr until `done` (about 10 times a second).
pub fn progress_bar(name: &str, p: &Progress, total: u64, done: &AtomicBool) {
    use std::io::Write;
    let width = 40usize;
    loop {
        let finished = done.load(Ordering::Acquire);
        let k = p.cycles.load(Ordering::Relaxed).min(total);
        let frac = if total > 0 { k as f64 / total as f64 } else { 1.0 };
        let filled = (frac * width as f64).round() as usize;
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r{name:<16} [{}{}] {:>5.1} %  cycle {k}/{total}",
            "#".repeat(filled),
            "-".repeat(width - filled),
            frac * 100.0
        );
        if finished {
            let _ = writeln!(err);
            BAR_ON_LINE.store(false, Ordering::Release);
            return;
        }
        let _ = err.flush();
        BAR_ON_LINE.store(true, Ordering::Release);
        drop(err);
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One progress line on stderr, drawn over the last; `""` ends it (a newline).
pub fn progress_line(text: &str) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    if text.is_empty() {
        let _ = writeln!(err);
        BAR_ON_LINE.store(false, Ordering::Release);
    } else {
        let _ = write!(err, "\r{text:<72}");
        let _ = err.flush();
        BAR_ON_LINE.store(true, Ordering::Release);
    }
}

fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

/// The short table the demo prints at the end. Its V column is Theorem 1's
/// claim judged on the true state (`n/a` where the run has none: a real
/// arm, a replay), then on the measured state.
pub fn table(summaries: &[Summary]) -> String {
    let opt = |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |x| format!("{x:.digits$}"));
    let mut s = String::from(
        "experiment        outcome           entry [s]  final error      rms last 10 s    max |tau| [N m]  V non-incr. true/measured  cycles  late  e2e\n",
    );
    for m in summaries {
        // The kind of ending in the column ("fault", "not enabled"); the
        // whole line of anything but a completed run follows the table.
        let outcome = m.outcome.split(':').next().unwrap_or_default();
        s.push_str(&format!(
            "{:<17} {:<17} {:>9}  {:>10} {:<5} {:>10} {:<5} {:>15.2}  {:>25}  {:>6}  {:>4}  {:>3}\n",
            m.experiment,
            outcome,
            opt(m.region_entry_time_s, 2),
            opt(m.final_error, 4),
            m.error_unit,
            opt(m.rms_error_last_10s, 4),
            m.error_unit,
            m.max_torque_nm,
            format!(
                "{} / {}",
                match m.lyapunov_true_state.nonincreasing() {
                    Some(true) => "yes",
                    Some(false) => "no",
                    None => "n/a",
                },
                yes_no(m.lyapunov_nonincreasing_in_robot_region)
            ),
            m.cycles,
            m.late_cycles,
            m.e2e_errors
        ));
    }
    for m in summaries.iter().filter(|m| m.outcome != "completed") {
        s.push_str(&format!(
            "{}: {}{}\n",
            m.experiment,
            m.outcome,
            m.stopped_by.as_ref().map(|sig| format!(" ({sig})")).unwrap_or_default()
        ));
    }
    for m in summaries {
        s.push_str(&format!(
            "{}: V (15) in the robot region over {} cycles: largest rise {:.2e} with d left out ({} cycles above {:.1e}), \
             {:.2e} with the integral of s^T d added as (17) has it ({} above)\n",
            m.experiment,
            m.lyapunov_cycles_checked,
            m.lyapunov_max_rise,
            m.lyapunov_cycles_rising_without_d,
            m.lyapunov_tolerance,
            m.lyapunov_max_rise_with_d,
            m.lyapunov_cycles_rising,
        ));
    }
    for m in summaries {
        s.push_str(&match &m.lyapunov_true_state {
            TrueStateLyapunov::Checked(t) => format!(
                "{}: V (15) on the true state over {} periods (Theorem 1's claim): {} rose above its bound \
                 by more than the tolerance (largest excess {:.2e}, tolerance up to {:.2e}); the measured V \
                 is off the true one by {:.2e} rms, {:.2e} at most, and of its {} rises above {:.1e}, {} are \
                 periods in which the true V kept to its bound (measurement noise)\n",
                m.experiment,
                t.periods_checked,
                t.periods_rising,
                t.max_excess_over_bound,
                t.max_tolerance,
                t.measured_v_noise_rms,
                t.measured_v_noise_max,
                t.measured_periods_rising,
                m.lyapunov_tolerance,
                t.measured_rises_true_state_within,
            ),
            TrueStateLyapunov::NotAvailable(why) => format!("{}: V (15) on the true state: {why}\n", m.experiment),
        });
    }
    for m in summaries {
        if let (Some(to_rd), Some(to_target)) = (m.final_error_to_r_d, m.final_error) {
            s.push_str(&format!(
                "{}: at the end |r - r_d| = {:.1} mm, |r - the person's target| = {:.1} mm\n",
                m.experiment,
                to_rd * 1e3,
                to_target * 1e3
            ));
        }
    }
    for m in summaries {
        if let Some(p) = &m.peak_law_torque {
            let n = |v: [f64; 2]| format!("({:.1}, {:.1})", v[0], v[1]);
            s.push_str(&format!(
                "{}: the law's largest torque {} N m at t = {:.3} s (cycle {}): -J^T d_eps {}, -K_s s {}, \
                 Y_d theta_hat {}; reference tip speed {:.2} m/s\n",
                m.experiment,
                n(p.tau_nm),
                p.t_s,
                p.cycle,
                n(p.region_term_nm),
                n(p.damping_term_nm),
                n(p.feedforward_term_nm),
                p.reference_tip_speed_m_s,
            ));
        }
    }
    for m in summaries {
        for st in &m.stalls {
            s.push_str(&format!(
                "{}: {} {}: {} of {} at least 1 ms, {} at least 2 ms, {} at least 5 ms; longest {:.2} ms\n",
                m.experiment,
                st.thread,
                st.what,
                st.at_least_1_ms,
                st.samples,
                st.at_least_2_ms,
                st.at_least_5_ms,
                st.max_ms
            ));
        }
        if let Some(j) = m.jitter_us {
            s.push_str(&format!(
                "{}: loop wake-up lateness p50 {:.0} us, p99 {:.0} us, max {:.0} us over {} cycles; {} late, {} missed\n",
                m.experiment, j.p50, j.p99, j.max, j.samples, m.late_cycles, m.missed_cycles
            ));
        }
    }
    s
}
