//! `srxcan gen-log --frames N OUT`: a synthetic candump log of the protocol
//! for benchmarks: a 1 kHz cycle of Sync, JointState, JointVelocity (with
//! the torque echo), ForceSensor, PsdCamera and TorqueCmd (E2E sealed), EcuStatus
//! (sealed with its own counter) every 100 cycles, with seeded timing jitter
//! and smooth signals.

use crate::error::{Error, Result};
use rand::{Rng, SeedableRng};
use srx_driver::frame::Timestamp;
use srx_driver::log::candump::CandumpWriter;
use srx_driver::log::synthetic::{CYCLE_OFFSETS_NS, CYCLE_PERIOD_NS, cycle_frames};
use srx_driver::messages::EncodeError;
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
        let base = t0 + k * CYCLE_PERIOD_NS;
        let noise = (rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2));
        let cycle = cycle_frames(k, noise).map_err(bad)?;
        // In bus order: Sync, the samples, TorqueCmd, EcuStatus.
        for (i, f) in cycle.iter().enumerate() {
            let Some(f) = f else { continue };
            if written == frames {
                break;
            }
            let jitter = if i == 0 {
                rng.random_range(0..20_000)
            } else {
                rng.random_range(0..100_000)
            };
            w.write(Timestamp(base + CYCLE_OFFSETS_NS[i] + jitter), "vcan0", f)
                .map_err(write_err)?;
            written += 1;
        }
        k += 1;
    }
    w.flush().map_err(write_err)
}
