//! `srxcan gen-log --frames N OUT`: a synthetic candump log of the protocol
//! for benchmarks: a 1 kHz cycle of Sync, JointState, JointVelocity (with
//! the torque echo), ForceSensor, PsdCamera and TorqueCmd (E2E sealed), EcuStatus
//! (sealed with its own counter) every 100 cycles, with seeded timing jitter
//! and smooth signals.

use crate::error::{Error, Result};
use rand::{Rng, SeedableRng};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::CandumpWriter;
use srx_driver::messages::*;
use std::io::{self, BufWriter, Write};

pub fn gen_log_cmd(frames: u64, out: &str, seed: u64, start: f64) -> Result<()> {
    let sink: Box<dyn Write> = if out == "-" {
        Box::new(io::stdout().lock())
    } else {
        Box::new(std::fs::File::create(out).map_err(|e| Error::Failed(format!("{out}: cannot create the log: {e}")))?)
    };
    let mut w = CandumpWriter::new(BufWriter::with_capacity(1 << 20, sink));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let t0 = Timestamp::from_secs_f64(start).as_nanos();
    let mut written = 0u64;
    let mut k = 0u64;
    let bad = |e: EncodeError| Error::Failed(format!("gen-log: {e}"));
    // A closed pipe (`gen-log - | head`) is a quiet end.
    let write_err = |e: srx_driver::log::candump::CandumpError| match &e {
        srx_driver::log::candump::CandumpError::Write(io) if io.kind() == io::ErrorKind::BrokenPipe => {
            Error::OutputClosed
        }
        _ => Error::Failed(format!("{out}: {e}")),
    };
    while written < frames {
        let base = t0 + k * 1_000_000;
        let s = k as f64 * 1e-3;
        let mut cycle: [Option<Frame>; 7] = [None; 7];
        cycle[0] = Some(Sync::new((k % (1 << 32)) as f64).map_err(bad)?.to_frame());
        let (q1, q2) = (0.8 * (0.5 * s).sin(), 1.2 + 0.4 * (0.3 * s).cos());
        let (tau1, tau2) = (2.0 * (0.5 * (s - 1e-3)).cos(), -(0.3 * (s - 1e-3)).sin());
        cycle[1] = Some(JointState::new(q1, q2, tau1).map_err(bad)?.sealed(k).to_frame());
        let (qd1, qd2) = (0.4 * (0.5 * s).cos(), -0.12 * (0.3 * s).sin());
        cycle[2] = Some(JointVelocity::new(qd1, qd2, tau2).map_err(bad)?.sealed(k).to_frame());
        let fx = 5.0 * (0.2 * s).sin() + rng.random_range(-0.2..0.2);
        let fy = 3.0 * (0.25 * s).cos() + rng.random_range(-0.2..0.2);
        cycle[3] = Some(
            ForceSensor::new(ForceSensorStatus::Ok, fx, fy)
                .map_err(bad)?
                .sealed(k)
                .to_frame(),
        );
        let seen = (k / 5000) % 4 != 3;
        let spot = if seen {
            PsdCameraSpotValid::Seen
        } else {
            PsdCameraSpotValid::NotSeen
        };
        cycle[4] = Some(
            PsdCamera::new(spot, 2.0 * (0.5 * s).sin(), -1.5 * (0.4 * s).cos(), 60.0)
                .map_err(bad)?
                .sealed(k)
                .to_frame(),
        );
        cycle[5] = Some(
            TorqueCmd::new(TorqueCmdEnable::On, 2.0 * (0.5 * s).cos(), -(0.3 * s).sin())
                .map_err(bad)?
                .sealed(k)
                .to_frame(),
        );
        if k % 100 == 0 {
            cycle[6] = Some(
                EcuStatus::new(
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
                )
                .map_err(bad)?
                .sealed(k / 100)
                .to_frame(),
            );
        }
        // Sync at the period boundary, sensors 100-300 us later, the command 500-700 us in.
        let offsets = [0u64, 100_000, 150_000, 200_000, 250_000, 500_000, 800_000];
        // In bus order: Sync, the samples, TorqueCmd, EcuStatus.
        for i in 0..7usize {
            let f = &cycle[i];
            let Some(f) = f else { continue };
            if written == frames {
                break;
            }
            let jitter = if i == 0 {
                rng.random_range(0..20_000)
            } else {
                rng.random_range(0..100_000)
            };
            w.write(Timestamp(base + offsets[i] + jitter), "vcan0", f)
                .map_err(write_err)?;
            written += 1;
        }
        k += 1;
    }
    w.flush().map_err(write_err)
}
