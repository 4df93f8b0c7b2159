//! The arm's sensors as the ECU and its sensor nodes report them.
//!
//! - [`Encoders`]: joint angles quantised to the encoder resolution, and the
//!   joint velocity an ECU reports: the difference of consecutive quantised
//!   positions over one internal step, through a first-order low-pass;
//! - [`ForceSensor`]: the person's force at the end effector with bias,
//!   Gaussian noise and a range beyond which it clips and reports Saturated,
//!   and the guiding handle's enabling switch, which the same sensor node
//!   reads (held while the person guides);
//! - [`PsdCamera`]: the image position x_I = k R(phi) r + o of the end
//!   effector's light spot with Gaussian noise, or "not seen" outside the
//!   field of view.
//!
//! Noise comes from [`Gaussian`], a seeded ChaCha8 stream per sensor, so a
//! run is reproduced exactly by its seed and adding draws to one sensor does
//! not change another's.

use crate::config::{CameraConfig, SensorConfig};
use crate::plant::{flush_tiny, v2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srx_arm::model::{Camera, Vec2};
use srx_driver::messages::ForceSensorHandleSwitch;

/// Standard-normal samples from a seeded ChaCha8 stream (Box-Muller).
#[derive(Clone, Debug)]
pub struct Gaussian {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Gaussian {
    /// Stream `stream` of the run seeded with `seed`.
    pub fn new(seed: u64, stream: u64) -> Gaussian {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Gaussian { rng, spare: None }
    }

    /// One sample of N(0, 1).
    pub fn sample(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        // u1 in (0, 1] so that ln(u1) is finite.
        let u1: f64 = 1.0 - self.rng.random::<f64>();
        let u2: f64 = self.rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// Quantise `x` to a multiple of `res`.
pub fn quantise(x: f64, res: f64) -> f64 {
    (x / res).round() * res
}

/// Joint encoders and the ECU's velocity estimate.
#[derive(Clone, Debug)]
pub struct Encoders {
    res: f64,
    alpha: f64,
    inv_dt: f64,
    last: Vec2,
    vel: Vec2,
}

impl Encoders {
    /// Encoders read every internal step `dt` \[s\], starting at joint angles `q0`.
    pub fn new(cfg: &SensorConfig, dt: f64, q0: &Vec2) -> Encoders {
        let res = cfg.encoder_resolution_rad;
        Encoders {
            res,
            // Exact discretisation of a first-order low-pass with time constant tau.
            alpha: 1.0 - (-dt / cfg.velocity_filter_s).exp(),
            inv_dt: 1.0 / dt,
            last: Vec2::new(quantise(q0[0], res), quantise(q0[1], res)),
            vel: Vec2::zeros(),
        }
    }

    /// The same encoders with the velocity estimate settled at `qd0`: an
    /// ECU that has read them for a while with the arm moving at `qd0`.
    pub fn settled_at(mut self, qd0: &Vec2) -> Encoders {
        self.vel = *qd0;
        self
    }

    /// Read the encoders after one internal step: update the velocity estimate.
    pub fn update(&mut self, q: &Vec2) {
        let now = self.quantised(q);
        let raw = (now - self.last) * self.inv_dt;
        self.vel = (self.vel + (raw - self.vel) * self.alpha).map(flush_tiny);
        self.last = now;
    }

    /// Joint angles as the encoders report them.
    pub fn quantised(&self, q: &Vec2) -> Vec2 {
        Vec2::new(quantise(q[0], self.res), quantise(q[1], self.res))
    }

    /// The last quantised angles read.
    pub fn position(&self) -> Vec2 {
        self.last
    }

    /// The velocity the ECU reports \[rad/s\].
    pub fn velocity(&self) -> Vec2 {
        self.vel
    }
}

/// One force-sensor reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceReading {
    /// Force in the base frame \[N\], clipped to the range.
    pub f: Vec2,
    /// True when an axis clipped.
    pub saturated: bool,
    /// The guiding handle's 3-position enabling switch, which the force
    /// sensor node reads and sends in the same E2E-protected frame
    /// (`ForceSensor.HandleSwitch`).
    pub handle: ForceSensorHandleSwitch,
}

/// The force sensor at the end effector.
#[derive(Clone, Debug)]
pub struct ForceSensor {
    noise: f64,
    bias: Vec2,
    range: f64,
    rng: Gaussian,
}

impl ForceSensor {
    /// A sensor with its own noise stream.
    pub fn new(cfg: &SensorConfig, rng: Gaussian) -> ForceSensor {
        ForceSensor {
            noise: cfg.force_noise_n,
            bias: v2(cfg.force_bias_n),
            range: cfg.force_range_n,
            rng,
        }
    }

    /// Measure the true force `f` \[N\], with the handle's switch held in
    /// its middle position (`enabling`) or released.
    pub fn measure(&mut self, f: &Vec2, enabling: bool) -> ForceReading {
        let mut out = Vec2::zeros();
        let mut saturated = false;
        for i in 0..2 {
            let v = f[i] + self.bias[i] + self.noise * self.rng.sample();
            if v.abs() > self.range {
                saturated = true;
            }
            out[i] = v.clamp(-self.range, self.range);
        }
        let handle = if enabling {
            ForceSensorHandleSwitch::Enabling
        } else {
            ForceSensorHandleSwitch::Released
        };
        ForceReading {
            f: out,
            saturated,
            handle,
        }
    }
}

/// One PSD camera reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PsdReading {
    /// True when the spot is inside the field of view.
    pub seen: bool,
    /// Measured image position \[V\] (zero when not seen).
    pub x: Vec2,
    /// Spot intensity \[%\] (zero when not seen).
    pub intensity: f64,
}

/// The camera's mapping and field of view (no noise): what the PSD can see.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    camera: Camera,
    centre: Vec2,
    half: Vec2,
}

impl View {
    /// The view of the `[camera]` section.
    pub fn new(cfg: &CameraConfig) -> View {
        View {
            camera: cfg.camera(),
            centre: v2(cfg.centre_v),
            half: v2(cfg.fov_half_v),
        }
    }

    /// The true camera mapping.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The true (noise-free) image position of plane point `r` \[V\].
    pub fn image(&self, r: &Vec2) -> Vec2 {
        self.camera.image(r)
    }

    /// Whether image position `x` is inside the field of view (edges included).
    pub fn contains_image(&self, x: &Vec2) -> bool {
        (x[0] - self.centre[0]).abs() <= self.half[0] && (x[1] - self.centre[1]).abs() <= self.half[1]
    }

    /// Whether plane point `r` is seen.
    pub fn sees(&self, r: &Vec2) -> bool {
        self.contains_image(&self.image(r))
    }
}

/// The PSD camera looking down at the plane of the arm.
#[derive(Clone, Debug)]
pub struct PsdCamera {
    view: View,
    noise: f64,
    intensity: f64,
    rng: Gaussian,
}

impl PsdCamera {
    /// A camera with its own noise stream.
    pub fn new(cfg: &CameraConfig, rng: Gaussian) -> PsdCamera {
        PsdCamera {
            view: View::new(cfg),
            noise: cfg.noise_v,
            intensity: cfg.intensity_pct,
            rng,
        }
    }

    /// The mapping and field of view.
    pub fn view(&self) -> &View {
        &self.view
    }

    /// Measure the spot of the end effector at plane point `r` \[m\]. Whether it is
    /// seen is decided on the true position; noise is added to what is reported.
    pub fn measure(&mut self, r: &Vec2) -> PsdReading {
        let x = self.view.image(r);
        if !self.view.contains_image(&x) {
            return PsdReading {
                seen: false,
                x: Vec2::zeros(),
                intensity: 0.0,
            };
        }
        let n = Vec2::new(self.rng.sample(), self.rng.sample()) * self.noise;
        PsdReading {
            seen: true,
            x: x + n,
            intensity: self.intensity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_variance_and_is_reproducible() {
        let mut g = Gaussian::new(7, 1);
        let n = 20000;
        let xs: Vec<f64> = (0..n).map(|_| g.sample()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
        let mut h = Gaussian::new(7, 1);
        assert_eq!(h.sample(), xs[0]);
        let mut other = Gaussian::new(7, 2);
        assert_ne!(other.sample(), xs[0]);
    }

    #[test]
    fn force_sensor_clips_and_says_so() {
        let cfg = SensorConfig {
            force_noise_n: 0.0,
            force_range_n: 30.0,
            ..SensorConfig::default()
        };
        let mut s = ForceSensor::new(&cfg, Gaussian::new(1, 0));
        let r = s.measure(&Vec2::new(10.0, -5.0), false);
        assert!(!r.saturated && r.f == Vec2::new(10.0, -5.0));
        assert_eq!(r.handle, ForceSensorHandleSwitch::Released);
        let r = s.measure(&Vec2::new(40.0, -5.0), true);
        assert!(r.saturated && r.f == Vec2::new(30.0, -5.0));
        assert_eq!(r.handle, ForceSensorHandleSwitch::Enabling);
    }
}
