//! The simulated world without the bus: plant, person and sensors stepped
//! together at the internal step.
//!
//! Per internal step: the person (at its own, coarser step) looks at the arm
//! and sets its force; the plant integrates one RK4 step with the held motor
//! torque and that force; the encoders are read. The force sensor and the PSD
//! camera are sampled only when asked (once per control cycle).

use crate::config::SimConfig;
use crate::hand::RemoteHand;
use crate::person::{Person, PersonPhase};
use crate::plant::{Plant, v2};
use crate::sensors::{Encoders, ForceReading, ForceSensor, Gaussian, PsdCamera, PsdReading};
use srx_arm::model::Vec2;
use srx_driver::frame::Frame;
use srx_driver::messages::{self as msg, EncodeError, ForceSensorStatus, PsdCameraSpotValid};

/// The person's step \[s\] (rounded to a whole number of internal steps).
pub const PERSON_STEP_S: f64 = 1e-3;

/// Noise stream numbers of the seeded RNG, one per sensor.
const STREAM_FORCE: u64 = 1;
const STREAM_PSD: u64 = 2;

/// The true state of the simulation, for tests, plots and the demo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldTruth {
    /// Time since the start of the experiment \[s\].
    pub t: f64,
    /// Joint angles \[rad\].
    pub q: Vec2,
    /// Joint velocities \[rad/s\].
    pub qd: Vec2,
    /// End-effector position \[m\].
    pub r: Vec2,
    /// End-effector velocity \[m/s\].
    pub rd: Vec2,
    /// True image position of the end effector \[V\] (also outside the field of view).
    pub x_i: Vec2,
    /// Whether the end effector is inside the camera's field of view.
    pub in_view: bool,
    /// Motor torque applied (after saturation) \[N m\].
    pub tau_applied: Vec2,
    /// The person's force on the end effector \[N\].
    pub f_person: Vec2,
    /// The person's joint torque J_r^T f_e \[N m\].
    pub tau_person: Vec2,
    /// The unmodelled torque d at the current velocity \[N m\].
    pub disturbance: Vec2,
    /// What the person is doing.
    pub phase: PersonPhase,
}

/// Plant, person and sensors.
#[derive(Clone, Debug)]
pub struct World {
    plant: Plant,
    person: Person,
    encoders: Encoders,
    force: ForceSensor,
    psd: PsdCamera,
    person_every: u64,
    hand: Option<RemoteHand>,
    f_person: Vec2,
    /// Whether the person holds the handle's enabling switch (in the middle).
    enabling: bool,
    tau_applied: Vec2,
}

impl World {
    /// The world of a validated configuration; noise seeded with `seed`.
    pub fn new(cfg: &SimConfig, seed: u64) -> World {
        let dt = cfg.internal_step_s();
        let plant = Plant::new(&cfg.plant, dt);
        let person_every = ((PERSON_STEP_S / dt).round() as u64).max(1);
        let r0 = plant.position();
        World {
            person: Person::new(&cfg.person, &cfg.camera, dt * person_every as f64, &r0),
            // Settled at the start velocity: the ECU has read its encoders
            // since before the first Sync (its AtRest must not claim rest
            // for an arm that starts moving).
            encoders: Encoders::new(&cfg.sensors, dt, &v2(cfg.plant.q0_rad)).settled_at(&v2(cfg.plant.qd0_rad_s)),
            force: ForceSensor::new(&cfg.sensors, Gaussian::new(seed, STREAM_FORCE)),
            psd: PsdCamera::new(&cfg.camera, Gaussian::new(seed, STREAM_PSD)),
            plant,
            person_every,
            hand: None,
            f_person: Vec2::zeros(),
            enabling: false,
            tau_applied: Vec2::zeros(),
        }
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, mutably (tests).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// The person.
    pub fn person(&self) -> &Person {
        &self.person
    }

    /// Replace the model person by a real one's hand ([`crate::hand`]): from
    /// now on the force on the end effector is what `hand` makes of the
    /// person's input, applied where the model's force was.
    pub fn set_remote_hand(&mut self, hand: RemoteHand) {
        self.hand = Some(hand);
    }

    /// The real person's hand, if [`set_remote_hand`](Self::set_remote_hand) put one in.
    pub fn remote_hand(&self) -> Option<&RemoteHand> {
        self.hand.as_ref()
    }

    /// The internal step \[s\].
    pub fn dt(&self) -> f64 {
        self.plant.dt()
    }

    /// Internal steps taken.
    pub fn steps(&self) -> u64 {
        self.plant.steps()
    }

    /// Time since the start \[s\].
    pub fn time(&self) -> f64 {
        self.plant.time()
    }

    /// One internal step with the motor torque `tau_cmd` \[N m\] (saturated by the plant).
    pub fn step(&mut self, tau_cmd: &Vec2) {
        if self.plant.steps() % self.person_every == 0 {
            let (r, v) = (self.plant.position(), self.plant.velocity());
            self.f_person = match self.hand.as_mut() {
                Some(h) => h.force(&r, &v, self.plant.dt() * self.person_every as f64),
                None => self.person.update(&r, &v),
            };
            self.enabling = match self.hand.as_ref() {
                Some(h) => h.enabling(),
                None => self.person.enabling(),
            };
        }
        self.tau_applied = self.plant.saturate(tau_cmd);
        self.plant.step(&self.tau_applied, &self.f_person);
        self.encoders.update(&self.plant.q());
    }

    /// Step until `steps()` reaches `target` (no step if it already has).
    pub fn advance_to_step(&mut self, target: u64, tau_cmd: &Vec2) {
        while self.plant.steps() < target {
            self.step(tau_cmd);
        }
    }

    /// Joint angles as the encoders report them \[rad\].
    pub fn encoder_position(&self) -> Vec2 {
        self.encoders.position()
    }

    /// Joint velocities as the ECU reports them \[rad/s\].
    pub fn encoder_velocity(&self) -> Vec2 {
        self.encoders.velocity()
    }

    /// Whether the person holds the handle's enabling switch now.
    pub fn enabling(&self) -> bool {
        self.enabling
    }

    /// Sample the force sensor (draws noise) and read the handle's switch.
    pub fn sample_force(&mut self) -> ForceReading {
        self.force.measure(&self.f_person, self.enabling)
    }

    /// Sample the PSD camera (draws noise when the spot is seen).
    pub fn sample_psd(&mut self) -> PsdReading {
        self.psd.measure(&self.plant.position())
    }

    /// The force sensor's and the PSD camera's frames of cycle k (sampled
    /// now, sealed with k): the arm's other nodes, whichever ECU or drives
    /// move the joints. Readings are clamped into their signals' DBC ranges,
    /// so a reading at the edge of a sensor's range still encodes; NaN stays
    /// NaN and is an error, for the caller to count or report.
    pub fn sensor_node_frames(&mut self, k: u64) -> [Result<Frame, EncodeError>; 2] {
        let force = self.sample_force();
        let psd = self.sample_psd();
        let fit = |v: f64, spec: &srx_driver::codec::SignalSpec| v.clamp(spec.min, spec.max);
        let status = if force.saturated {
            ForceSensorStatus::Saturated
        } else {
            ForceSensorStatus::Ok
        };
        let valid = if psd.seen {
            PsdCameraSpotValid::Seen
        } else {
            PsdCameraSpotValid::NotSeen
        };
        [
            msg::ForceSensor::new(
                status,
                force.handle,
                fit(force.f[0], &msg::ForceSensor::FX),
                fit(force.f[1], &msg::ForceSensor::FY),
            )
            .map(|m| m.sealed(k).to_frame()),
            msg::PsdCamera::new(
                valid,
                fit(psd.x[0], &msg::PsdCamera::X1),
                fit(psd.x[1], &msg::PsdCamera::X2),
                fit(psd.intensity, &msg::PsdCamera::INTENSITY),
            )
            .map(|m| m.sealed(k).to_frame()),
        ]
    }

    /// The true state.
    pub fn truth(&self) -> WorldTruth {
        let q = self.plant.q();
        let qd = self.plant.qd();
        let r = self.plant.position();
        let x_i = self.psd.view().image(&r);
        WorldTruth {
            t: self.plant.time(),
            q,
            qd,
            r,
            rd: self.plant.velocity(),
            x_i,
            in_view: self.psd.view().contains_image(&x_i),
            tau_applied: self.tau_applied,
            f_person: self.f_person,
            tau_person: self.plant.person_torque(&self.f_person),
            disturbance: self.plant.disturbance(&qd),
            phase: self.person.phase(),
        }
    }
}
