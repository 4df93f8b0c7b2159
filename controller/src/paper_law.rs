//! The paper's law ([`crate::law::TrackingLaw`]) behind the loop's
//! [`ControlLaw`] trait: [`CycleInputs`] in, torque and diagnostics out.
//!
//! The handle's enabling switch ([`CycleInputs::handle`]) drives the
//! hand-over ([`crate::law::handover`]): while a hand holds it the robot
//! region's drive yields, and it blends back in after the hand lets go.
//!
//! The estimate theta_hat adapts (the update law under (13)) only in cycles
//! whose torque is applied ([`CycleInputs::torque_applied`]): while the arm is
//! disabled, or in dry run, the law is evaluated with the held estimate, so
//! the record shows what it would command without the estimate drifting.
//! Where the PSD sees nothing in image space the law's x is `None` and the
//! robot is passive (the law's own rule); the loop then gets x = 0 with
//! [`LawDiag::x_measured`] false (recorded as `x_valid`).

use crate::cycle::{ControlLaw, CycleInputs, CycleOutput, LawDiag, TorqueTerms};
use crate::law::config::AdaptIn;
use crate::law::{HandOver, LawInput, TrackingLaw, Vec2};

/// With `adapt_in = "robot-region"`, the measured force [N] from which the
/// person counts as touching the arm and theta_hat is held (the force
/// sensor's noise is about 0.05 N rms plus a 0.1 N bias).
pub const ADAPT_FORCE_MAX_N: f64 = 1.0;

/// The paper's law as a [`ControlLaw`].
pub struct PaperLaw {
    ctl: TrackingLaw,
    handover: HandOver,
}

impl PaperLaw {
    /// Wrap a configured law.
    pub fn new(ctl: TrackingLaw) -> Self {
        let p = ctl.params();
        let handover = HandOver::new(p.handover_s, p.yield_s);
        PaperLaw { ctl, handover }
    }
    /// The law inside.
    pub fn inner(&self) -> &TrackingLaw {
        &self.ctl
    }
}

impl ControlLaw for PaperLaw {
    fn update(&mut self, inp: &CycleInputs) -> CycleOutput {
        let input = LawInput {
            t: inp.t,
            q: Vec2::new(inp.q[0], inp.q[1]),
            qdot: Vec2::new(inp.qd[0], inp.qd[1]),
            psd: inp.psd.map(|x| Vec2::new(x[0], x[1])),
        };
        // The hand-over (law/handover.rs): a hand holding the handle's
        // enabling switch scales the robot region's potential down to zero,
        // and its release blends it back in.
        let blend = self.handover.step(inp.handle.enabling(), inp.dt);
        // adapt_in = "robot-region" also holds theta_hat while the force
        // sensor reads a push or a hand is on the handle: the update law
        // models the arm, not the person.
        let pushed = self.ctl.params().adapt_in == AdaptIn::RobotRegion
            && (inp.force[0].hypot(inp.force[1]) >= ADAPT_FORCE_MAX_N || !blend.is_full());
        let out = if inp.torque_applied && !pushed {
            self.ctl.step_blended(&input, blend, inp.dt)
        } else {
            self.ctl.evaluate_blended(&self.ctl.theta_hat(), &input, blend)
        };
        let v2 = |v: &Vec2| [v[0], v[1]];
        CycleOutput {
            tau: v2(&out.tau),
            diag: LawDiag {
                x: out.x.as_ref().map(v2).unwrap_or([0.0; 2]),
                x_d: v2(&out.desired.x),
                d_eps: v2(&out.eps),
                s: v2(&out.s),
                theta_hat: [out.theta_hat[0], out.theta_hat[1], out.theta_hat[2]],
                lyapunov: out.v_known(),
                f: out.f.unwrap_or(0.0),
                region: out.region,
                image_space: out.x.is_some() && inp.psd.is_some(),
                x_measured: out.x.is_some(),
                tau_terms: TorqueTerms {
                    region: v2(&out.tau_terms[0]),
                    damping: v2(&out.tau_terms[1]),
                    feedforward: v2(&out.tau_terms[2]),
                },
                qdot_r: v2(&out.qdot_r),
                theta_f_hat: [
                    out.theta_f_hat[0],
                    out.theta_f_hat[1],
                    out.theta_f_hat[2],
                    out.theta_f_hat[3],
                ],
                handing_over: !blend.is_full(),
            },
        }
    }
}
