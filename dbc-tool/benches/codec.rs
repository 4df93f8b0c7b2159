//! Codec speed: typed decode and encode per frame (generated types), and the
//! run-time DBC decoder on frames. `srxcan decode` of a whole log file is
//! `cargo bench -p srxcan --bench decode`.
//!
//! `cargo bench -p srx-dbc --bench codec`. Criterion prints time per
//! iteration, one frame per iteration.

use criterion::{Criterion, criterion_group, criterion_main};
use srx_dbc::{Database, Lookup};
use srx_protocol::frame::Frame;
use srx_protocol::messages::*;
use std::hint::black_box;

/// One control cycle's frames, as the bus carries them.
fn cycle_frames(k: u64) -> Vec<Frame> {
    let a = (k as f64 * 0.01).sin();
    vec![
        Sync::new(k as f64).unwrap().to_frame(),
        JointState::new(a, -a, 0.5 * a).unwrap().sealed(k).to_frame(),
        JointVelocity::new(2.0 * a, a, -0.5 * a).unwrap().sealed(k).to_frame(),
        ForceSensor::new(
            ForceSensorStatus::Ok,
            ForceSensorHandleSwitch::Enabling,
            10.0 * a,
            -5.0 * a,
        )
        .unwrap()
        .sealed(k)
        .to_frame(),
        PsdCamera::new(PsdCameraSpotValid::Seen, a, -a, 80.0)
            .unwrap()
            .sealed(k)
            .to_frame(),
        TorqueCmd::new(TorqueCmdEnable::On, 3.0 * a, -a)
            .unwrap()
            .sealed(k)
            .to_frame(),
    ]
}

/// The frames one after the other, round and round: the next on each call.
fn in_turn<'a>(frames: &'a [Frame]) -> impl FnMut() -> &'a Frame {
    let mut i = 0;
    move || {
        let f = &frames[i % frames.len()];
        i += 1;
        f
    }
}

fn typed(c: &mut Criterion) {
    let frames: Vec<Frame> = (0..64).flat_map(cycle_frames).filter(|f| f.id != Sync::ID).collect();
    let mut next = in_turn(&frames);
    let mut g = c.benchmark_group("typed per frame");
    g.bench_function("decode (from_frame + crc_ok + every signal)", |b| {
        b.iter(|| {
            let f = next();
            let s = match decode_frame(black_box(f)) {
                Ok(Message::TorqueCmd(m)) => {
                    m.crc_ok() as u64 as f64 + m.tau1() + m.tau2() + m.enable().to_raw() as f64
                }
                Ok(Message::JointState(m)) => m.crc_ok() as u64 as f64 + m.q1() + m.q2(),
                Ok(Message::JointVelocity(m)) => m.crc_ok() as u64 as f64 + m.qd1() + m.qd2(),
                Ok(Message::ForceSensor(m)) => m.crc_ok() as u64 as f64 + m.fx() + m.fy() + m.status().to_raw() as f64,
                Ok(Message::PsdCamera(m)) => m.crc_ok() as u64 as f64 + m.x1() + m.x2() + m.intensity(),
                _ => 0.0,
            };
            black_box(s)
        })
    });
    let mut k = 0u64;
    g.bench_function("encode TorqueCmd (new + seal + to_frame)", |b| {
        b.iter(|| {
            k += 1;
            let m = TorqueCmd::new(TorqueCmdEnable::On, black_box(1.234), black_box(-0.5)).map(|m| m.sealed(k));
            black_box(m.map(|m| m.to_frame()))
        })
    });
    g.bench_function("to_frame alone (sealed TorqueCmd)", |b| {
        let m = TorqueCmd::new(TorqueCmdEnable::On, 1.234, -0.5).unwrap().sealed(3);
        b.iter(|| black_box(black_box(&m).to_frame()))
    });
    g.bench_function("Frame::new alone (8 bytes)", |b| {
        let p = [1u8, 2, 3, 4, 5, 6, 7, 8];
        b.iter(|| black_box(Frame::new(black_box(0x44), black_box(&p[..]))))
    });
    g.bench_function("decode + encode (JointState in, TorqueCmd out)", |b| {
        let js = JointState::new(0.3, -0.2, 1.0).unwrap().sealed(5).to_frame();
        b.iter(|| {
            k += 1;
            let m = JointState::from_frame(black_box(&js)).unwrap();
            let ok = m.crc_ok();
            let out = TorqueCmd::new(TorqueCmdEnable::from_raw(ok as u64), m.q1() * 2.0, m.q2() * 2.0)
                .map(|t| t.sealed(k).to_frame());
            black_box(out)
        })
    });
    g.finish();
}

fn runtime(c: &mut Criterion) {
    let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
    let frames: Vec<Frame> = (0..64).flat_map(cycle_frames).collect();
    let mut next = in_turn(&frames);
    let mut g = c.benchmark_group("run-time DBC per frame");
    g.bench_function("decode + every signal value", |b| {
        b.iter(|| {
            let f = next();
            let mut s = 0.0;
            if let Ok(Lookup::Known(d)) = db.decode(black_box(f)) {
                for v in d.signals() {
                    s += v.value;
                }
            }
            black_box(s)
        })
    });
    g.finish();
}

criterion_group!(benches, typed, runtime);
criterion_main!(benches);
