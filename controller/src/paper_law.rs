//! The paper's law ([`crate::law::TrackingLaw`]) behind the loop's
//! [`ControlLaw`] trait: [`CycleInputs`] in, torque and diagnostics out.
//!
//! The estimate theta_hat adapts (the update law under (13)) only in cycles
//! whose torque is applied ([`CycleInputs::torque_applied`]): while the arm is
//! disabled, or in dry run, the law is evaluated with the held estimate, so
//! the record shows what it would command without the estimate drifting.
//! Where the PSD sees nothing in image space the law's x is `None` and the
//! robot is passive (the law's own rule); the loop then gets x = 0 with
//! [`LawDiag::x_measured`] false (recorded as `x_valid`).

use crate::cycle::{ControlLaw, CycleInputs, CycleOutput, LawDiag};
use crate::law::{LawInput, TrackingLaw, Vec2};

/// The paper's law as a [`ControlLaw`].
pub struct PaperLaw {
    ctl: TrackingLaw,
}

impl PaperLaw {
    /// Wrap a configured law.
    pub fn new(ctl: TrackingLaw) -> Self {
        PaperLaw { ctl }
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
        let out = if inp.torque_applied {
            self.ctl.step(&input, inp.dt)
        } else {
            self.ctl.evaluate(&self.ctl.theta_hat(), &input)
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
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::{ActiveRegion, LawConfig};
    use crate::safety::State;
    use srx_arm::model::{ArmParams, Camera};

    fn law() -> PaperLaw {
        let cfg: LawConfig = toml::from_str(
            r#"
            scenario = "robot-human"
            task_space = "cartesian"
            n = 4
            k_x = 2.0
            alpha = 10.0
            k_s = [2.0, 2.0]
            l_d = [0.5, 0.5, 0.5]
            trajectory = { kind = "setpoint", position = [-0.4, 0.2] }
            region = { n_x = 2, radius = [0.1, 0.1] }
        "#,
        )
        .unwrap();
        PaperLaw::new(TrackingLaw::new(&cfg, &ArmParams::default(), &Camera::default()).unwrap())
    }

    fn inputs(applied: bool) -> CycleInputs {
        CycleInputs {
            cycle: 1,
            t: 0.002,
            dt: 0.002,
            q: [0.5, 1.2],
            qd: [0.3, -0.2],
            fresh: [true; 4],
            state: if applied { State::Enabled } else { State::Disabled },
            torque_applied: applied,
            ..CycleInputs::default()
        }
    }

    #[test]
    fn estimate_adapts_only_when_the_torque_is_applied() {
        let mut l = law();
        let th0 = l.inner().theta_hat();
        let out = l.update(&inputs(false));
        assert_eq!(l.inner().theta_hat(), th0);
        assert!(out.tau.iter().all(|t| t.is_finite()));
        // Far from the target, in the robot region: the law drives.
        assert_eq!(out.diag.region, ActiveRegion::Robot);
        assert!(out.tau != [0.0, 0.0]);
        l.update(&inputs(true));
        assert_ne!(l.inner().theta_hat(), th0);
    }
}
