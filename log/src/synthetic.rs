//! The protocol's traffic made up for benchmarks and tests: the 1 kHz cycle
//! of `srxcan gen-log` (Sync, JointState, JointVelocity with the torque
//! echo, ForceSensor, PsdCamera and TorqueCmd, all E2E sealed, and EcuStatus
//! with its own counter every 100 cycles), smooth signals over time. The
//! caller adds what is random (timing jitter, sensor noise), so the same
//! cycle serves a seeded generator and a deterministic bench.

use srx_protocol::frame::Frame;
use srx_protocol::messages::*;

/// Where each frame of a cycle goes on the bus, after the cycle's start
/// \[ns\]: Sync at the period boundary, the samples 100-300 µs later, the
/// command 500 µs in, EcuStatus last.
pub const CYCLE_OFFSETS_NS: [u64; 7] = [0, 100_000, 150_000, 200_000, 250_000, 500_000, 800_000];

/// The cycles are 1 ms apart \[ns\].
pub const CYCLE_PERIOD_NS: u64 = 1_000_000;

/// The frames of cycle `k` in bus order (index into [`CYCLE_OFFSETS_NS`]);
/// the last, EcuStatus, only every 100th cycle. `force_noise` is added to
/// the ForceSensor's (fx, fy) \[N\].
pub fn cycle_frames(k: u64, force_noise: (f64, f64)) -> Result<[Option<Frame>; 7], EncodeError> {
    let s = k as f64 * 1e-3;
    let (q1, q2) = (0.8 * (0.5 * s).sin(), 1.2 + 0.4 * (0.3 * s).cos());
    // The torque echo: the command of the cycle before.
    let (tau1, tau2) = (2.0 * (0.5 * (s - 1e-3)).cos(), -(0.3 * (s - 1e-3)).sin());
    let (qd1, qd2) = (0.4 * (0.5 * s).cos(), -0.12 * (0.3 * s).sin());
    let fx = 5.0 * (0.2 * s).sin() + force_noise.0;
    let fy = 3.0 * (0.25 * s).cos() + force_noise.1;
    // The camera loses the spot for the last of every four 5 s stretches.
    let spot = if (k / 5000) % 4 != 3 {
        PsdCameraSpotValid::Seen
    } else {
        PsdCameraSpotValid::NotSeen
    };
    Ok([
        Some(Sync::new((k % (1 << 32)) as f64)?.to_frame()),
        Some(JointState::new(q1, q2, tau1)?.sealed(k).to_frame()),
        Some(JointVelocity::new(qd1, qd2, tau2)?.sealed(k).to_frame()),
        Some(
            ForceSensor::new(ForceSensorStatus::Ok, ForceSensorHandleSwitch::Released, fx, fy)?
                .sealed(k)
                .to_frame(),
        ),
        Some(
            PsdCamera::new(spot, 2.0 * (0.5 * s).sin(), -1.5 * (0.4 * s).cos(), 60.0)?
                .sealed(k)
                .to_frame(),
        ),
        Some(
            TorqueCmd::new(TorqueCmdEnable::On, 2.0 * (0.5 * s).cos(), -(0.3 * s).sin())?
                .sealed(k)
                .to_frame(),
        ),
        if k % 100 == 0 {
            Some(enabled_ecu_status(k / 100)?)
        } else {
            None
        },
    ])
}

/// An EcuStatus frame of an enabled ECU with no fault, torque on, the arm
/// moving and zero readings, sealed with `counter`.
pub fn enabled_ecu_status(counter: u64) -> Result<Frame, EncodeError> {
    Ok(EcuStatus::new(
        EcuStatusState::Enabled,
        EcuStatusFaultCode::None,
        EcuStatusTorqueActive::On,
        EcuStatusAtRest::Moving,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    )?
    .sealed(counter)
    .to_frame())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_hundredth_cycle_has_the_ecu_status_and_all_frames_encode() {
        let full = cycle_frames(0, (0.0, 0.0)).unwrap();
        assert!(full.iter().all(Option::is_some));
        let short = cycle_frames(1, (0.1, -0.1)).unwrap();
        assert_eq!(short.iter().flatten().count(), 6);
        // The camera's dark stretch still encodes.
        assert!(cycle_frames(3 * 5000, (0.0, 0.0)).is_ok());
    }
}
