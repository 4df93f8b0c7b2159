//! The demo's side of the terminal: a progress bar per experiment, a
//! progress line redrawn in place (the sweep's), and the short table of
//! results the demo prints at the end.

use crate::analysis::{Progress, Summary};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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
            return;
        }
        let _ = err.flush();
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
    } else {
        let _ = write!(err, "\r{text:<72}");
        let _ = err.flush();
    }
}

/// The short table the demo prints at the end.
pub fn table(summaries: &[Summary]) -> String {
    let opt = |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |x| format!("{x:.digits$}"));
    let mut s = String::from(
        "experiment        outcome     entry [s]  final error      rms last 10 s    max |tau| [N m]  V non-increasing  cycles  late  e2e\n",
    );
    for m in summaries {
        let outcome: String = m.outcome.chars().take(10).collect();
        s.push_str(&format!(
            "{:<17} {:<11} {:>9}  {:>10} {:<5} {:>10} {:<5} {:>15.2}  {:>16}  {:>6}  {:>4}  {:>3}\n",
            m.experiment,
            outcome,
            opt(m.region_entry_time_s, 2),
            opt(m.final_error, 4),
            m.error_unit,
            opt(m.rms_error_last_10s, 4),
            m.error_unit,
            m.max_torque_nm,
            if m.lyapunov_nonincreasing_in_robot_region {
                "yes"
            } else {
                "no"
            },
            m.cycles,
            m.late_cycles,
            m.e2e_errors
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
        if let Some(j) = m.jitter_us {
            s.push_str(&format!(
                "{}: loop wake-up lateness p50 {:.0} us, p99 {:.0} us, max {:.0} us over {} cycles; {} late, {} missed\n",
                m.experiment, j.p50, j.p99, j.max, j.samples, m.late_cycles, m.missed_cycles
            ));
        }
    }
    s
}
