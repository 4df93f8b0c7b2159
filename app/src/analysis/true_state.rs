//! The check of (17) on the simulated plant's true state ([`TrueStateCheck`]):
//! V (15) and its bound from the true q, qdot and image position the
//! simulator hands over beside the bus ([`TruthTap`]), next to the check on
//! the measured state ([`super::lyapunov`]), so that Theorem 1's claim is
//! judged on what the theorem speaks of and the measured V's rises are
//! set against the measurement noise in V.

use super::lyapunov::MeasuredCycle;
use super::summary::TrueStateReport;
use srx_arm::model::{Theta, Vec2};
use srx_controller::cycle::CycleRecord;
use srx_controller::law::adaptive;
use srx_controller::law::friction::{self, FrictionTheta};
use srx_controller::law::{ActiveRegion, LawInput, TrackingLaw};
use srx_sim_ecu::plant::Plant;
use srx_sim_ecu::{TrueSample, TruthTap};
use std::sync::Arc;

/// Machine epsilon of f64.
const EPS: f64 = f64::EPSILON;

/// The one-step trapezoid rule's error over a period T for an integrand g
/// sampled at the period's ends: |E| <= T^3 / 12 max|g''| (the trapezoid
/// rule's remainder), with g'' estimated from the samples as the second
/// difference (g_k - 2 g_(k-1) + g_(k-2)) / T^2, so |E| ~ T |Delta^2 g| / 12.
fn trapezoid_error(period_s: f64, second_difference: f64) -> f64 {
    period_s * second_difference.abs() / 12.0
}

/// Theorem 1's premise, (17) with W >= 0 left out, checked over every period
/// between two cycles in the robot region:
///
/// V(k) - V(k-1) <= integral over the period of s^T (tau_e - d) dt + D_tau + D_adapt
///
/// where everything is the simulated plant's true state at the sampling
/// instants kT: V (15) from the true q, qdot and image position x_I (the law's
/// own s and P at that state, the true theta, the law's theta_hat);
/// tau_e = J_r^T f_e the person's true joint torque; d the plant's friction
/// and bias at the true qdot (less Y_f theta_f with friction adaptation).
/// D_tau and D_adapt are what a digital controller does that the paper's
/// continuous one does not, and enter (17) as tau_e does (inputs at the port
/// s): D_tau = integral of s^T (tau_hold - tau_law), the torque held over the
/// period and computed from noisy measurements against the law (13) at the
/// true state; D_adapt = the change of V's parameter terms less what the
/// update law (12) at the true state would have changed them by (the
/// estimate steps once a period, with the measured s). The strict bound,
/// without D_tau and D_adapt, is checked and reported too.
///
/// The tolerance, per period, is what the numbers can resolve, derived, not
/// chosen:
///
/// - the integrals are the trapezoid rule over one period T (the integrand
///   g is known at the sampling instants only): error up to T^3/12 |g''|,
///   g'' from the samples' second difference ([`trapezoid_error`]); the
///   first period of a stretch has no second difference and is not judged;
/// - the plant's integrator: RK4 at step h = 0.1 ms (T/h = 20 steps a
///   period) has a local error of order h^5 |x^(5)| per step, ~1e-20 a
///   period for this arm's motion: below the next term;
/// - rounding: V and its bound are sums of a few dozen f64 products, so
///   64 eps max(|V(k)|, |V(k-1)|, |bound|).
///
/// tol_k = T |Delta^2 g| / 12 + 64 eps max(|V(k)|, |V(k-1)|, |bound|).
///
/// What the simulator does inside a period that this leaves out (the person
/// model's force is updated at its own sub-rate, held between; the end
/// stops) is not in the tolerance: where it matters, the check says so.
#[derive(Clone, Debug)]
pub(super) struct TrueStateCheck {
    tap: Arc<TruthTap>,
    law: TrackingLaw,
    plant: Plant,
    l_d: srx_controller::law::Vec3,
    friction: Option<srx_controller::law::friction::FrictionParams>,
    period_s: f64,
    /// The previous checked cycle (None: the comparison starts anew).
    prev: Option<Sampled>,
    /// The integrand's value at the start of the period before (for g'').
    g_before: Option<f64>,
    g_before_next: Option<f64>,
    pub(super) stats: TrueStateStats,
}

/// What the true-state check found over a run.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct TrueStateStats {
    /// Periods checked (both ends in the robot region, true and measured).
    pub(super) checked: u64,
    /// Of those, periods in which V rose above its bound by more than the tolerance.
    pub(super) rising: u64,
    /// The largest V(k) - V(k-1) - bound.
    pub(super) max_excess: f64,
    /// The largest rise of V alone.
    pub(super) max_rise: f64,
    /// Periods in which V rose above the strict bound (the integral of
    /// s^T (tau_e - d) only, the controller's departures not credited), and
    /// the largest such excess.
    pub(super) rising_strict: u64,
    pub(super) max_excess_strict: f64,
    /// The largest |work| of the departures (torque and adaptation) in a period.
    pub(super) max_departure: f64,
    /// The largest tolerance used in a period.
    pub(super) max_tolerance: f64,
    /// The largest (excess - tolerance): negative when every period is within.
    pub(super) max_excess_over_tolerance: f64,
    /// Cycles in which both V's were computed, and the sum of squares and
    /// the largest |V_measured - V_true| over them.
    pub(super) compared: u64,
    pub(super) noise_sq_sum: f64,
    pub(super) noise_max: f64,
    /// Periods checked on both states in which the measured V rose above
    /// its tolerance, and of those, the periods in which the true V kept to
    /// its bound (the rise is the measurement's).
    pub(super) measured_rising: u64,
    pub(super) measured_rising_true_within: u64,
    /// Periods not judged: the first of each stretch in the robot region
    /// (no second difference for the tolerance yet).
    pub(super) unjudged: u64,
    /// Cycles the tap had no sample for (0 in a simulated run).
    pub(super) missing: u64,
}

impl TrueStateStats {
    /// The summary's report of it.
    pub(super) fn report(&self) -> TrueStateReport {
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        TrueStateReport {
            nonincreasing: self.checked > 0 && self.rising == 0,
            periods_checked: self.checked,
            periods_unjudged: self.unjudged,
            periods_rising: self.rising,
            max_rise: finite(self.max_rise),
            max_excess_over_bound: finite(self.max_excess),
            max_tolerance: self.max_tolerance,
            max_excess_over_tolerance: finite(self.max_excess_over_tolerance),
            periods_rising_strict: self.rising_strict,
            max_excess_over_strict_bound: finite(self.max_excess_strict),
            max_departure_work: self.max_departure,
            measured_v_noise_rms: if self.compared > 0 {
                (self.noise_sq_sum / self.compared as f64).sqrt()
            } else {
                0.0
            },
            measured_v_noise_max: self.noise_max,
            measured_periods_rising: self.measured_rising,
            measured_rises_true_state_within: self.measured_rising_true_within,
        }
    }
}

/// One cycle on the true state.
#[derive(Clone, Copy, Debug)]
struct Sampled {
    v: f64,
    s: Vec2,
    /// tau_e - d at this instant: the inputs of (17).
    input: Vec2,
    /// tau_law (13) at the true state (tau_hold - tau_law is the torque's
    /// departure from the law, per period).
    tau_law: Vec2,
    /// The parameter terms of V (15) (theta, and theta_f with friction adaptation).
    param_v: f64,
    /// Their rate under the update law (12) at the true state:
    /// -theta_hat_dot^T L_d^-1 Delta theta (- the same for theta_f).
    param_rate: f64,
}

impl TrueStateCheck {
    /// The check of a run of `law` (the controller's, as configured: it is
    /// only evaluated, never stepped) against `plant` (the simulated one:
    /// its true theta and d), reading the true state from `tap`.
    pub(super) fn new(tap: Arc<TruthTap>, law: TrackingLaw, plant: Plant, period_s: f64) -> Self {
        let p = *law.params();
        TrueStateCheck {
            tap,
            l_d: p.l_d,
            friction: p.friction,
            law,
            plant,
            period_s,
            prev: None,
            g_before: None,
            g_before_next: None,
            stats: TrueStateStats {
                max_excess: f64::NEG_INFINITY,
                max_rise: f64::NEG_INFINITY,
                max_excess_over_tolerance: f64::NEG_INFINITY,
                max_excess_strict: f64::NEG_INFINITY,
                ..TrueStateStats::default()
            },
        }
    }

    /// One cycle, with what the measured check saw of it (`None`: not a
    /// cycle it counts: outside the robot region, not the law's own torque,
    /// somebody pushing, a hand-over).
    pub(super) fn observe(&mut self, rec: &CycleRecord, measured: Option<MeasuredCycle>) {
        let Some(truth) = self.tap.get(rec.cycle) else {
            self.stats.missing += 1;
            self.prev = None;
            self.g_before = None;
            return;
        };
        let here = measured.and_then(|_| self.sample(rec, &truth));
        let Some(here) = here else {
            self.prev = None;
            self.g_before = None;
            return;
        };
        if let Some(m) = measured {
            let e = (m.v - here.v).abs();
            self.stats.compared += 1;
            self.stats.noise_sq_sum += e * e;
            self.stats.noise_max = self.stats.noise_max.max(e);
        }
        if let Some(prev) = self.prev {
            // The torque the plant was driven with from the previous sample to this one.
            let hold = Vec2::new(truth.tau_applied[0], truth.tau_applied[1]);
            let t = self.period_s;
            // (17)'s inputs: s^T (tau_e - d), the trapezoid over the period.
            let strict = 0.5 * (prev.s.dot(&prev.input) + here.s.dot(&here.input)) * t;
            // The digital controller's departures from the continuous law at
            // the true state, which enter like tau_e: the torque (held over
            // the period, computed from measurements) ...
            let torque_dev = 0.5 * (prev.s.dot(&(hold - prev.tau_law)) + here.s.dot(&(hold - here.tau_law))) * t;
            // ... and the adaptation (a step per period, from measured s):
            // what the parameter terms changed by, less what (12) at the true
            // state would have changed them by.
            let adapt_dev = (here.param_v - prev.param_v) - 0.5 * (prev.param_rate + here.param_rate) * t;
            let g0 = prev.s.dot(&(prev.input + hold - prev.tau_law)) + prev.param_rate;
            let g1 = here.s.dot(&(here.input + hold - here.tau_law)) + here.param_rate;
            let bound = strict + torque_dev + adapt_dev;
            let rise = here.v - prev.v;
            let excess = rise - bound;
            self.g_before_next = Some(g0);
            // The first period of a stretch has no second difference to
            // estimate the quadrature's error with: it is not judged.
            let Some(gb) = self.g_before else {
                self.stats.unjudged += 1;
                self.g_before = self.g_before_next.take();
                self.prev = Some(here);
                return;
            };
            let d2g = g1 - 2.0 * g0 + gb;
            let tol =
                trapezoid_error(self.period_s, d2g) + 64.0 * EPS * here.v.abs().max(prev.v.abs()).max(bound.abs());
            let st = &mut self.stats;
            st.checked += 1;
            st.max_excess = st.max_excess.max(excess);
            st.max_rise = st.max_rise.max(rise);
            st.max_tolerance = st.max_tolerance.max(tol);
            st.max_excess_over_tolerance = st.max_excess_over_tolerance.max(excess - tol);
            if excess > tol {
                st.rising += 1;
            }
            let excess_strict = rise - strict;
            st.max_excess_strict = st.max_excess_strict.max(excess_strict);
            if excess_strict > tol {
                st.rising_strict += 1;
            }
            st.max_departure = st.max_departure.max(torque_dev.abs() + adapt_dev.abs());
            if measured.and_then(|m| m.rose) == Some(true) {
                st.measured_rising += 1;
                if excess <= tol {
                    st.measured_rising_true_within += 1;
                }
            }
            self.g_before = self.g_before_next.take();
        }
        self.prev = Some(here);
    }

    /// V (15) and the inputs of (17) at the true state of `truth`, with the
    /// law's theta_hat of `rec`; `None` outside the robot region (true state).
    fn sample(&self, rec: &CycleRecord, truth: &TrueSample) -> Option<Sampled> {
        let d = &rec.output.diag;
        let q = Vec2::new(truth.q[0], truth.q[1]);
        let qd = Vec2::new(truth.qd[0], truth.qd[1]);
        let input = LawInput {
            t: rec.t,
            q,
            qdot: qd,
            psd: truth.in_view.then(|| Vec2::new(truth.x_image[0], truth.x_image[1])),
        };
        let th_hat = Theta::new(d.theta_hat[0], d.theta_hat[1], d.theta_hat[2]);
        let out = self.law.evaluate(&th_hat, &input);
        if out.region != ActiveRegion::Robot {
            return None;
        }
        let theta = self.plant.theta_at(truth.t);
        let mut param_v = adaptive::parameter_term(&theta, &th_hat, &self.l_d);
        let mut param_rate = -out.theta_hat_dot.component_div(&self.l_d).dot(&(theta - th_hat));
        let mut dist = self.plant.disturbance(&qd);
        let mut tau_law = out.tau;
        if let Some(fp) = &self.friction {
            let theta_f = FrictionTheta::from(self.plant.friction());
            let th_f_hat = FrictionTheta::from_column_slice(&d.theta_f_hat);
            let y_f = friction::regressor(&out.qdot_r, fp.inv_vs);
            param_v += friction::parameter_term(&theta_f, &th_f_hat, &fp.l_f);
            param_rate -= out.theta_f_hat_dot.component_div(&fp.l_f).dot(&(theta_f - th_f_hat));
            dist -= y_f * theta_f;
            // The law's torque with the estimate the controller held this cycle.
            tau_law += y_f * th_f_hat - out.friction_tau;
        }
        let v = adaptive::kinetic_term(&theta, &q, &out.s) + out.potential + param_v;
        let tau_e = Vec2::new(truth.tau_person[0], truth.tau_person[1]);
        (v.is_finite() && param_rate.is_finite()).then_some(Sampled {
            v,
            s: out.s,
            input: tau_e - dist,
            tau_law,
            param_v,
            param_rate,
        })
    }
}
