//! The simulated person who guides the arm.
//!
//! A deliberately simple model of a hand on the end effector:
//!
//! 1. **Perception with a reaction delay**: the person acts on the end
//!    effector's position and velocity as they were `reaction_delay_s` ago (a
//!    delay line sampled at the person's step).
//! 2. **Intent**: a spring-damper pull toward a point p_v,
//!    f_cmd = K (p_v - r_seen) - D v_seen + f_ff, limited to `force_max_n` in
//!    magnitude (direction kept). As in the equilibrium-point picture of arm
//!    movement, p_v is a virtual point that starts where the person takes
//!    hold and travels to the intended point at `approach_speed_m_s`, so the
//!    person moves the arm at a comfortable speed instead of yanking it. f_ff
//!    is an integral (adaptive feed-forward) term, f_ff' = K_i (p_v - r_seen),
//!    learnt once p_v has arrived (no wind-up on the way) and limited to the
//!    force limit too: at rest
//!    at the target it supplies exactly the force that balances the steady
//!    disturbance, so the person's joint torque J_r^T f_e tends to d, as the
//!    paper's Theorem 2 assumes.
//! 3. **Muscle**: the force follows f_cmd through a first-order low-pass
//!    (`muscle_time_s`). While the hand is on, the arm's tissue adds a small
//!    undelayed damping (`intrinsic_damping_ns_per_m`).
//! 4. **Impedance adaptation** (optional, `[person.adapt]`): people stiffen
//!    the arm by co-contraction when the task feels unstable and relax it
//!    when it does not (Burdet et al., "The central nervous system
//!    stabilizes unstable dynamics by learning optimal impedance", Nature
//!    414, 2001). Co-contraction raises the muscles' *intrinsic* stiffness
//!    and damping, which act without the reaction delay; the model adds
//!    them as an undelayed spring-damper toward the intended point,
//!    f_c = K_c (p_v - r) - D_c v, with D_c = `damping_per_stiffness_s` K_c
//!    (intrinsic damping grows with stiffness, Perreault et al., J. Biomech.
//!    37, 2004). K_c is learnt by the V-shaped rule of Franklin et al. ("CNS
//!    learns stable, accurate, and efficient movements using a simple
//!    algorithm", J. Neurosci. 28(44), 2008), reduced to one co-contraction
//!    level for the hand: with the felt error
//!    e = |p_v - r_seen| + w |v_v - v_seen| (v_v the intended point's
//!    velocity, w = `velocity_weight_s`),
//!    dK_c/dt = a (e - e_0)^+ - K_c / T_r
//!    (a = `stiffening_n_per_m2_s`, e_0 = `error_dead_m`, T_r =
//!    `relax_time_s`), clamped to [0, `stiffness_max_n_per_m`]. Errors above
//!    e_0 raise the co-contraction (Franklin's alpha |e| term, one-signed
//!    here); the decay is the rule's efficiency term (gamma), which takes it
//!    away again once the error is small. K_c starts at 0 when the hand
//!    takes hold.
//!
//! What the person intends depends on the task ([`PersonTask`]):
//!
//! - `PullIntoView` (experiment 1, human first): pull toward
//!   `intended_point_m` from the start; once the spot has been inside the
//!   camera's field of view (the robot region) for `release_after_s`, let go
//!   for good.
//! - `GuideToTarget` (experiment 2, robot first): hands off while the robot
//!   drives; once the end effector is within `engage_radius_m` of the robot's
//!   goal `robot_goal_m` (or has come to rest within
//!   `engage_at_rest_within_m` of it), guide it to `target_m` and hold it there.
//! - `None`: hands off.
//!
//! Decisions (in view? close to the goal?) are taken on the delayed perception too.
//!
//! The person holds the guiding handle's 3-position enabling switch (ISO
//! 10218 hand guiding) in its middle position exactly while guiding
//! ([`Person::enabling`]); letting go releases it at once, while the force
//! itself relaxes with the muscle's time constant.

use crate::config::{CameraConfig, ImpedanceAdaptConfig, PersonConfig, PersonTask};
use crate::plant::{flush_tiny, v2};
use crate::sensors::View;
use srx_arm::model::Vec2;

/// Below this speed the person sees the arm as at rest \[m/s\].
const REST_SPEED: f64 = 0.01;
/// How long the arm must rest near the goal before the person takes over \[s\].
const REST_TIME: f64 = 0.3;

/// What the person is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PersonPhase {
    /// Hands off for the whole run (task `None`).
    Idle,
    /// Hands off, watching the robot (GuideToTarget before engaging).
    Waiting,
    /// Hand on, pulling toward the intended point or the target.
    Guiding,
    /// Let go after the arm reached the robot region (PullIntoView).
    Released,
}

/// The person, stepped at a fixed step of its own.
#[derive(Clone, Debug)]
pub struct Person {
    task: PersonTask,
    k: f64,
    d: f64,
    d_tissue: f64,
    adapt: Option<ImpedanceAdaptConfig>,
    /// The co-contraction stiffness K_c now (0 unless adapting) \[N/m\].
    k_c: f64,
    /// The intended point one step ago (for v_v).
    last_virtual_point: Vec2,
    f_max: f64,
    k_i: f64,
    alpha: f64,
    dt: f64,
    view: View,
    intended: Vec2,
    goal: Vec2,
    engage_radius: f64,
    target: Vec2,
    release_after: f64,
    /// `enabling_switch`: whether the person holds the switch while guiding.
    uses_switch: bool,
    rest_radius: f64,
    at_rest_for: f64,
    speed: f64,
    virtual_point: Vec2,
    /// Delay line of (position, velocity), oldest at `head`.
    delay: Vec<(Vec2, Vec2)>,
    head: usize,
    phase: PersonPhase,
    in_view_for: f64,
    f_ff: Vec2,
    muscle: Vec2,
    force: Vec2,
}

impl Person {
    /// A person stepped every `dt` \[s\], the arm starting at rest at `r0` \[m\].
    /// Allocates the delay line once, here.
    pub fn new(cfg: &PersonConfig, camera: &CameraConfig, dt: f64, r0: &Vec2) -> Person {
        let n = (cfg.reaction_delay_s / dt).round().max(0.0) as usize + 1;
        let phase = match cfg.task {
            PersonTask::None => PersonPhase::Idle,
            PersonTask::PullIntoView => PersonPhase::Guiding,
            PersonTask::GuideToTarget => PersonPhase::Waiting,
        };
        Person {
            task: cfg.task,
            k: cfg.stiffness_n_per_m,
            d: cfg.damping_ns_per_m,
            d_tissue: cfg.intrinsic_damping_ns_per_m,
            adapt: cfg.adapt.clone(),
            k_c: 0.0,
            last_virtual_point: *r0,
            f_max: cfg.force_max_n,
            k_i: cfg.integral_gain_n_per_m_s,
            alpha: 1.0 - (-dt / cfg.muscle_time_s).exp(),
            dt,
            view: View::new(camera),
            intended: v2(cfg.intended_point_m),
            goal: v2(cfg.robot_goal_m),
            engage_radius: cfg.engage_radius_m,
            target: v2(cfg.target_m),
            release_after: cfg.release_after_s,
            uses_switch: cfg.enabling_switch,
            rest_radius: cfg.engage_at_rest_within_m,
            at_rest_for: 0.0,
            speed: cfg.approach_speed_m_s,
            virtual_point: *r0,
            delay: vec![(*r0, Vec2::zeros()); n],
            head: 0,
            phase,
            in_view_for: 0.0,
            f_ff: Vec2::zeros(),
            muscle: Vec2::zeros(),
            force: Vec2::zeros(),
        }
    }

    /// The co-contraction stiffness K_c now \[N/m\] (0 unless `[person.adapt]`).
    pub fn co_contraction_stiffness(&self) -> f64 {
        self.k_c
    }

    /// One step of the co-contraction rule (module doc, item 4) from the
    /// felt position and velocity errors \[m\], \[m/s\].
    fn adapt_impedance(&mut self, pos_err: f64, vel_err: f64) {
        let Some(a) = &self.adapt else { return };
        let e = pos_err + a.velocity_weight_s * vel_err;
        let k_dot = a.stiffening_n_per_m2_s * (e - a.error_dead_m).max(0.0) - self.k_c / a.relax_time_s;
        self.k_c = (self.k_c + k_dot * self.dt).clamp(0.0, a.stiffness_max_n_per_m);
    }

    /// The person's step \[s\].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// What the person is doing now.
    pub fn phase(&self) -> PersonPhase {
        self.phase
    }

    /// Whether the person holds the guiding handle's enabling switch in its
    /// middle position: exactly while guiding (hand on), unless the
    /// experiment's person has no switch (`enabling_switch = false`, the
    /// paper's). Letting go releases
    /// the switch at once, while the force relaxes with `muscle_time_s`.
    pub fn enabling(&self) -> bool {
        self.uses_switch && self.phase == PersonPhase::Guiding
    }

    /// The force the person applies to the end effector now \[N\] (base frame).
    pub fn force(&self) -> Vec2 {
        self.force
    }

    /// The point the person pulls toward now \[m\] (moves toward the intended point).
    pub fn virtual_point(&self) -> Vec2 {
        self.virtual_point
    }

    /// The integral (feed-forward) part of the person's intent \[N\].
    pub fn feed_forward(&self) -> Vec2 {
        self.f_ff
    }

    /// One step: the arm's end effector is at `r` \[m\] moving at `v` \[m/s\] now.
    /// Returns the force to apply until the next step.
    pub fn update(&mut self, r: &Vec2, v: &Vec2) -> Vec2 {
        // The delay line: read the oldest sample, overwrite it with the newest.
        let (r_seen, v_seen) = self.delay[self.head];
        self.delay[self.head] = (*r, *v);
        self.head = (self.head + 1) % self.delay.len();

        match (self.task, self.phase) {
            (PersonTask::PullIntoView, PersonPhase::Guiding) => {
                if self.view.sees(&r_seen) {
                    self.in_view_for += self.dt;
                } else {
                    self.in_view_for = 0.0;
                }
                if self.in_view_for >= self.release_after {
                    self.phase = PersonPhase::Released;
                    self.f_ff = Vec2::zeros();
                    // The hand relaxes from the force it applied last.
                    self.muscle = self.force;
                }
            }
            (PersonTask::GuideToTarget, PersonPhase::Waiting) => {
                let dist = (r_seen - self.goal).norm();
                if dist <= self.rest_radius && v_seen.norm() < REST_SPEED {
                    self.at_rest_for += self.dt;
                } else {
                    self.at_rest_for = 0.0;
                }
                if dist <= self.engage_radius || self.at_rest_for >= REST_TIME {
                    self.phase = PersonPhase::Guiding;
                    self.virtual_point = r_seen;
                    self.last_virtual_point = r_seen;
                }
            }
            _ => {}
        }

        let hand_on = self.phase == PersonPhase::Guiding;
        let command = if hand_on {
            let aim = match self.task {
                PersonTask::GuideToTarget => self.target,
                _ => self.intended,
            };
            let to_go = aim - self.virtual_point;
            let dist = to_go.norm();
            let stride = self.speed * self.dt;
            self.virtual_point = if dist <= stride {
                aim
            } else {
                self.virtual_point + to_go * (stride / dist)
            };
            let e = self.virtual_point - r_seen;
            let v_intended = (self.virtual_point - self.last_virtual_point) / self.dt;
            self.last_virtual_point = self.virtual_point;
            self.adapt_impedance(e.norm(), (v_intended - v_seen).norm());
            if self.virtual_point == aim {
                // Learn the steady force only while holding at the aim (no wind-up on the way).
                self.f_ff = limit(self.f_ff + e * (self.k_i * self.dt), self.f_max);
            }
            limit(e * self.k - v_seen * self.d + self.f_ff, self.f_max)
        } else {
            Vec2::zeros()
        };
        self.muscle = (self.muscle + (command - self.muscle) * self.alpha).map(flush_tiny);
        self.force = if hand_on {
            // Intrinsic impedance, undelayed: tissue damping and co-contraction.
            let d_c = self
                .adapt
                .as_ref()
                .map_or(0.0, |a| a.damping_per_stiffness_s * self.k_c);
            let f_c = (self.virtual_point - r) * self.k_c - v * d_c;
            limit(self.muscle - v * self.d_tissue + f_c, self.f_max)
        } else {
            self.muscle
        };
        self.force
    }
}

/// `f` scaled down to magnitude `max` if it is longer.
fn limit(f: Vec2, max: f64) -> Vec2 {
    let n = f.norm();
    if n > max { f * (max / n) } else { f }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(task: PersonTask) -> PersonConfig {
        PersonConfig {
            task,
            ..PersonConfig::default()
        }
    }

    #[test]
    fn force_is_limited_and_comes_after_the_delay() {
        let c = PersonConfig {
            reaction_delay_s: 0.1,
            ..cfg(PersonTask::PullIntoView)
        };
        let far = Vec2::new(0.5, -0.2);
        let mut p = Person::new(&c, &CameraConfig::default(), 1e-3, &far);
        let mut max: f64 = 0.0;
        for _ in 0..2000 {
            max = max.max(p.update(&far, &Vec2::zeros()).norm());
        }
        assert!(max <= c.force_max_n + 1e-9 && max > 0.9 * c.force_max_n, "{max}");
        assert_eq!(p.phase(), PersonPhase::Guiding);
    }

    #[test]
    fn waits_until_the_robot_is_near_its_goal() {
        let c = cfg(PersonTask::GuideToTarget);
        let start = Vec2::new(0.3, 0.35);
        let mut p = Person::new(&c, &CameraConfig::default(), 1e-3, &start);
        for _ in 0..1000 {
            assert_eq!(p.update(&start, &Vec2::zeros()), Vec2::zeros());
        }
        assert_eq!(p.phase(), PersonPhase::Waiting);
        let near = Vec2::new(-0.35, 0.22);
        for _ in 0..1000 {
            p.update(&near, &Vec2::zeros());
        }
        assert_eq!(p.phase(), PersonPhase::Guiding);
        assert!(p.force().norm() > 1.0);
    }

    #[test]
    fn co_contraction_rises_with_a_felt_error_and_relaxes_when_it_is_gone() {
        let a = ImpedanceAdaptConfig {
            stiffening_n_per_m2_s: 2e4,
            error_dead_m: 0.002,
            relax_time_s: 2.0,
            stiffness_max_n_per_m: 600.0,
            damping_per_stiffness_s: 0.05,
            velocity_weight_s: 0.1,
        };
        let c = PersonConfig {
            adapt: Some(a),
            target_m: [-0.4, 0.2],
            ..cfg(PersonTask::GuideToTarget)
        };
        let target = Vec2::new(-0.4, 0.2);
        let mut p = Person::new(&c, &CameraConfig::default(), 1e-3, &target);
        // Held at the target: no error, no co-contraction.
        for _ in 0..2000 {
            p.update(&target, &Vec2::zeros());
        }
        assert_eq!(p.phase(), PersonPhase::Guiding);
        assert_eq!(p.co_contraction_stiffness(), 0.0);
        // The arm stuck 3 cm off: K_c rises to the cap (its equilibrium
        // a (e - e_0) T_r = 1120 N/m is beyond it), never past it.
        let off = target + Vec2::new(0.03, 0.0);
        let mut k_prev = 0.0;
        for i in 0..5000 {
            p.update(&off, &Vec2::zeros());
            let k = p.co_contraction_stiffness();
            assert!(k <= 600.0, "{k}");
            if i > 200 && k < 600.0 {
                assert!(k >= k_prev, "K_c fell while the error stayed: {k_prev} -> {k}");
            }
            k_prev = k;
        }
        assert!(k_prev > 500.0, "{k_prev}");
        // Back at the target: it relaxes with the 2 s time constant.
        for _ in 0..6000 {
            p.update(&target, &Vec2::zeros());
        }
        let k = p.co_contraction_stiffness();
        assert!(k < 600.0 * (-2.0f64).exp() && k > 0.0, "{k}");
    }

    #[test]
    fn without_adapt_the_hand_never_co_contracts() {
        let c = cfg(PersonTask::GuideToTarget);
        let near = Vec2::new(-0.35, 0.22);
        let mut p = Person::new(&c, &CameraConfig::default(), 1e-3, &near);
        for _ in 0..3000 {
            p.update(&near, &Vec2::zeros());
        }
        assert_eq!(p.phase(), PersonPhase::Guiding);
        assert_eq!(p.co_contraction_stiffness(), 0.0);
    }
}
