//! What `summary.json` holds for one run ([`Summary`]), and the parts of it
//! that have types of their own.

use serde::Serialize;
use srx_controller::cycle::Outcome;
use srx_controller::stats::RunStats;

/// What `summary.json` holds for one experiment.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Experiment name.
    pub experiment: String,
    /// How the run ended ("completed", "stopped", "stopped by signal",
    /// "not enabled: ..." or the fault's message).
    pub outcome: String,
    /// The signal that stopped the run (`SIGINT`, `SIGTERM`), when one did:
    /// the files then hold the part that ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped_by: Option<String>,
    /// Experiment time of the switch the scenario is about \[s\]: entering the
    /// robot region (human-robot) or the human region (robot-human).
    pub region_entry_time_s: Option<f64>,
    /// The error at the end of the run: |x - x_d| in image space \[V\]
    /// (visual tracking) or |r - target| to the person's true target \[m\] (setpoint).
    pub final_error: Option<f64>,
    /// Setpoint: |r - r_d| at the end of the run, to the law's desired
    /// position r_d (Fig. 4(b)'s errors) rather than the person's target \[m\].
    pub final_error_to_r_d: Option<f64>,
    /// The unit of `final_error` and `rms_error_last_10s`.
    pub error_unit: &'static str,
    /// RMS of that error over the last 10 s of the run.
    pub rms_error_last_10s: Option<f64>,
    /// Visual tracking: seconds from region entry until |x - x_d| < 0.05 V.
    pub settle_time_s: Option<f64>,
    /// Largest |tau| applied, over both joints \[N m\].
    pub max_torque_nm: f64,
    /// Largest |tau| applied, per joint \[N m\].
    pub max_torque_per_joint_nm: [f64; 2],
    /// The controller's safety limit per joint (`controller.safety.torque_max_nm`):
    /// a larger command is a fault, never clamped \[N m\].
    pub torque_limit_nm: [f64; 2],
    /// Largest |f| the force sensor measured over the run: how hard the
    /// person had to push or pull \[N\].
    pub max_person_force_n: f64,
    /// Visual tracking: cycles in the last 10 s in which the PSD saw no spot
    /// (they have no tracking error, so `rms_error_last_10s` leaves them out).
    pub x_lost_last_10s: u64,
    /// Cycles in the human region (the law's region error is zero there by
    /// construction: R-H f <= 0, H-R f_h > 0 or no spot).
    pub human_region_cycles: u64,
    /// The largest |Delta eps| component in those cycles (exactly 0.0 when the
    /// law is the paper's; with an `entry_margin` c, up to k_x c^(N-1) |grad f|
    /// in the shell -c < f <= 0 and 0.0 beyond it).
    pub human_region_max_abs_region_error: f64,
    /// The same, leaving out the entry margin's shell -c < f <= 0 (R-H with
    /// `entry_margin`): exactly 0.0 wherever the law promises passivity.
    pub human_region_max_abs_region_error_beyond_margin: f64,
    /// What (16)-(17) promise, checked: in every cycle in which the arm was
    /// in the robot region, enabled with the law's own torque (not while the
    /// torque ramps in after Enable) and the measured force was below 1 N
    /// (the person absent, tau_e = 0), V (15) computed with the simulated
    /// plant's true theta plus the integral of s^T d over the period (d: the
    /// plant's friction and bias at the measured joint velocity) did not rise
    /// by more than `lyapunov_tolerance`: Vdot = -W - s^T d. What does exceed
    /// it is measurement noise: V is evaluated at the measured x, and in image
    /// space PSD noise (0.002 V) moves P and, through qdot_r = -alpha J^+
    /// Delta eps, s by up to ~0.02 per cycle where x_d is near a bound (the
    /// stiff side). So experiment 1 shows `false` with the shipped noise and
    /// `true` without it (a test holds that); experiment 2 (Cartesian x from
    /// the encoders) `true`.
    pub lyapunov_nonincreasing_in_robot_region: bool,
    /// The largest rise of V alone in one such cycle (d left out: friction
    /// may raise V by s^T d T).
    pub lyapunov_max_rise: f64,
    /// The largest rise of V + integral s^T d dt in one such cycle (what (17)
    /// says is <= 0).
    pub lyapunov_max_rise_with_d: f64,
    /// Cycles checked for the Lyapunov property.
    pub lyapunov_cycles_checked: u64,
    /// Of those, cycles in which V + integral s^T d dt rose by more than the
    /// tolerance (the flag above is `false` when any did).
    pub lyapunov_cycles_rising: u64,
    /// Of those, cycles in which V alone rose by more than the tolerance.
    pub lyapunov_cycles_rising_without_d: u64,
    /// The tolerance per cycle: V is sampled once a period from quantised
    /// encoders, so it wobbles by ~1e-4 even without noise or friction.
    pub lyapunov_tolerance: f64,
    /// Theorem 1's claim judged on the simulated plant's true state (what the
    /// theorem speaks of), beside the check above on the measured state:
    /// an object in a simulated run, the string "n/a: ..." where the run has
    /// no true state (a real arm; an offline replay; a caller's own bus).
    pub lyapunov_true_state: TrueStateLyapunov,
    /// The cycle in which the law asked for its largest torque, term by term
    /// (in a run that faulted on the torque limit: the cycle that did).
    pub peak_law_torque: Option<PeakTorque>,
    /// theta_hat at the end of the run.
    pub theta_hat_final: [f64; 3],
    /// The simulated plant's true theta (the arm's, not the controller's
    /// nominal estimate).
    pub theta_true: [f64; 3],
    /// |theta_hat_final - theta_true| (Euclidean), the estimate's error at the end.
    pub theta_error_final: f64,
    /// With friction adaptation: the estimate (b_1, b_2, c_1, c_2) at the end.
    pub theta_f_hat_final: Option<[f64; 4]>,
    /// With friction adaptation: the plant's true (b_1, b_2, c_1, c_2).
    pub theta_f_true: Option<[f64; 4]>,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose sensor frames were not all there by the deadline.
    pub late_cycles: u64,
    /// Cycles with a missing sensor frame.
    pub missed_cycles: u64,
    /// E2E errors over all sensor ids.
    pub e2e_errors: u64,
    /// Records the recorder dropped (0 in lockstep: it is lossless there).
    pub records_dropped: u64,
    /// Authenticated runs only (`--key`): command frames on the bus that the
    /// controller did not send (security events; the ECU refused them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub security_events: Option<u64>,
    /// Realtime runs only: how late the loop woke against its absolute
    /// deadlines (1 us resolution).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jitter_us: Option<Jitter>,
    /// Frames meant for the controller that its bus dropped before the loop
    /// read them (its receive queue full: SocketCAN's `SO_RXQ_OVFL`, the
    /// memory bus's queue): they are in no recording; every other frame the
    /// bus delivered is. Absent where the bus cannot tell.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub receive_drops: Option<u64>,
    /// Wall-clock runs only: the delays each thread of the run met, by
    /// length (what makes a realtime run miss frames).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub stalls: Vec<ThreadStalls>,
    /// Wall time of the run \[s\].
    pub wall_time_s: f64,
    /// Files written.
    pub files: Vec<String>,
}

/// The true-state Lyapunov check of a run, or why there is none.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum TrueStateLyapunov {
    /// A simulated run: what the check found.
    Checked(TrueStateReport),
    /// No true state: "n/a: " and why.
    NotAvailable(String),
}

impl TrueStateLyapunov {
    /// The verdict: `Some(true)` when V (15) on the true state kept to its
    /// bound in every period checked (and some were), `None` without a true state.
    pub fn nonincreasing(&self) -> Option<bool> {
        match self {
            TrueStateLyapunov::Checked(r) => Some(r.nonincreasing),
            TrueStateLyapunov::NotAvailable(_) => None,
        }
    }
}

/// Theorem 1's premise (17), V(k) - V(k-1) <= integral of s^T (tau_e - d +
/// tau_hold - tau_law) dt (W >= 0 left out), checked over every period between
/// two cycles in the robot region on the simulated plant's true q, qdot and
/// image position (see `app/src/analysis/true_state.rs` for the terms and the
/// tolerance's derivation).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TrueStateReport {
    /// Every period checked kept to the bound within its tolerance (and at
    /// least one period was checked).
    pub nonincreasing: bool,
    /// Periods checked.
    pub periods_checked: u64,
    /// Periods not judged: the first of each stretch in the robot region,
    /// which has no second difference of the integrand for its tolerance.
    pub periods_unjudged: u64,
    /// Of those, periods in which V rose above its bound by more than the tolerance.
    pub periods_rising: u64,
    /// The largest rise of V in one period (with the inputs' work in it).
    pub max_rise: f64,
    /// The largest V(k) - V(k-1) - bound.
    pub max_excess_over_bound: f64,
    /// The largest tolerance of a period: T |second difference of the
    /// integrand| / 12 (the trapezoid rule's error) + 64 eps |V| (rounding).
    pub max_tolerance: f64,
    /// The largest (excess - tolerance) of a period: <= 0 when the claim holds.
    pub max_excess_over_tolerance: f64,
    /// Periods in which V rose above the strict bound, the integral of
    /// s^T (tau_e - d) alone, by more than the tolerance: the digital
    /// controller's departures from the continuous law (13) and (12) at the
    /// true state (torque held over the period and computed from noisy
    /// measurements; the adaptation stepped once a period from measured s)
    /// not credited. The continuous theorem says 0 for the continuous law.
    pub periods_rising_strict: u64,
    /// The largest V(k) - V(k-1) - that strict bound.
    pub max_excess_over_strict_bound: f64,
    /// The largest |work| the departures did in a period (what the strict
    /// bound leaves out).
    pub max_departure_work: f64,
    /// RMS of V (15) on the measured state minus V on the true state, over
    /// the cycles both were computed: the measurement noise in V.
    pub measured_v_noise_rms: f64,
    /// The largest |V measured - V true| over those cycles.
    pub measured_v_noise_max: f64,
    /// Periods in which the measured V + integral s^T d rose above
    /// `lyapunov_tolerance` (and the true state was checked too).
    pub measured_periods_rising: u64,
    /// Of those, periods in which the true V kept to its bound: the rise is
    /// the measurement's, not the closed loop's.
    pub measured_rises_true_state_within: u64,
}

/// The delays of one kind on one thread of a wall-clock run, by length.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ThreadStalls {
    /// The thread (`srx-ctl-loop`, `srx-sim-ecu`).
    pub thread: &'static str,
    /// What was measured.
    pub what: &'static str,
    /// Delays measured.
    pub samples: u64,
    /// Of those: at least 0.5 ms, 1 ms, 2 ms and 5 ms.
    pub at_least_0_5_ms: u64,
    /// At least 1 ms (half a period at 500 Hz).
    pub at_least_1_ms: u64,
    /// At least 2 ms (a period at 500 Hz).
    pub at_least_2_ms: u64,
    /// At least 5 ms.
    pub at_least_5_ms: u64,
    /// The longest \[ms\].
    pub max_ms: f64,
}

impl ThreadStalls {
    /// From counts at 0.5, 1, 2 and 5 ms.
    pub fn new(thread: &'static str, what: &'static str, samples: u64, at_least: [u64; 4], max_ns: u64) -> Self {
        ThreadStalls {
            thread,
            what,
            samples,
            at_least_0_5_ms: at_least[0],
            at_least_1_ms: at_least[1],
            at_least_2_ms: at_least[2],
            at_least_5_ms: at_least[3],
            max_ms: max_ns as f64 * 1e-6,
        }
    }

    /// The loop's wake-up lateness against its period boundaries (its
    /// histogram ends at 4.096 ms: "5 ms" counts from there).
    pub fn of_loop(stats: &RunStats) -> Option<ThreadStalls> {
        let h = &stats.jitter;
        (h.count() > 0).then(|| {
            let at = [500_000, 1_000_000, 2_000_000, 5_000_000].map(|ns| h.count_at_least_ns(ns));
            ThreadStalls::new(
                "srx-ctl-loop",
                "wake-up lateness against the period boundary",
                h.count(),
                at,
                h.max_ns(),
            )
        })
    }
}

/// Wake-up lateness of the realtime loop against its deadlines \[us\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Jitter {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Wake-ups measured.
    pub samples: u64,
}

impl Jitter {
    /// From the loop's statistics; `None` where it measured none (lockstep).
    pub fn of(stats: &RunStats) -> Option<Jitter> {
        let h = &stats.jitter;
        (h.count() > 0).then(|| Jitter {
            p50: h.quantile_ns(0.5) as f64 * 1e-3,
            p99: h.quantile_ns(0.99) as f64 * 1e-3,
            max: h.max_ns() as f64 * 1e-3,
            samples: h.count(),
        })
    }
}

/// How a run ended, as the summary names it: "completed", "stopped" or "fault: ...".
pub fn outcome_name(outcome: &Outcome) -> String {
    match outcome {
        Outcome::Completed => "completed".into(),
        Outcome::Stopped => "stopped".into(),
        Outcome::Faulted(f) => format!("fault: {f}"),
    }
}

/// E2E errors over all sensor ids.
pub(super) fn e2e_total(s: &RunStats) -> u64 {
    s.e2e.iter().map(|e| e.total()).sum()
}

/// The cycle in which the law asked for its largest torque (the law's own
/// tau (13), before the safety's limits), term by term: which part of the law
/// asks for it, and how fast the reference went.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PeakTorque {
    /// Experiment time \[s\].
    pub t_s: f64,
    /// The cycle.
    pub cycle: u64,
    /// tau (13) [N m].
    pub tau_nm: [f64; 2],
    /// Its term -J^T Delta eps [N m].
    pub region_term_nm: [f64; 2],
    /// Its term -K_s s [N m].
    pub damping_term_nm: [f64; 2],
    /// Its term Y_d theta_hat (the feed-forward through qddot_r) [N m].
    pub feedforward_term_nm: [f64; 2],
    /// The end effector's speed the reference asks for, |J_r(q) qdot_r| [m/s].
    pub reference_tip_speed_m_s: f64,
}
