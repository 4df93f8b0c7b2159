//! CAN FD frames on the memory bus and through the fault bus: carried
//! unchanged (64 bytes, BRS, ESI) beside classic frames, and a bit flip
//! lands anywhere in an FD payload, not only in its first 8 bytes.

use srx_bus::fault::{Direction, FaultConfig, FaultyBus};
use srx_bus::mem::MemBus;
use srx_bus::{Bus, ManualClock};
use srx_protocol::frame::{FD_BRS, FD_ESI, Frame};
use std::sync::Arc;
use std::time::Duration;

fn fd(i: usize) -> Frame {
    let len = [12, 16, 20, 24, 32, 48, 64][i % 7];
    let payload: Vec<u8> = (0..len).map(|k| (i + k) as u8).collect();
    Frame::new_fd(
        0x100 + (i % 8) as u32,
        i % 3 == 0,
        [0, FD_BRS, FD_ESI, FD_BRS | FD_ESI][i % 4],
        &payload,
    )
    .unwrap()
}

#[test]
fn the_memory_bus_carries_fd_frames_unchanged_beside_classic_ones() {
    let bus = MemBus::new("fd-mem", Arc::new(ManualClock::default()));
    let (mut tx, mut rx) = (bus.endpoint(), bus.endpoint());
    let frames: Vec<Frame> = (0..50)
        .map(|i| {
            if i % 5 == 0 {
                Frame::new(0x7FF, &[i as u8]).unwrap()
            } else {
                fd(i)
            }
        })
        .collect();
    for f in &frames {
        tx.send(f).unwrap();
    }
    for f in &frames {
        let got = rx.recv(Duration::ZERO).unwrap().expect("a queued frame");
        assert_eq!(&got.frame, f);
    }
}

#[test]
fn bit_flips_hit_the_whole_fd_payload_and_nothing_else_changes() {
    let bus = MemBus::with_queue_len("fd-fault", Arc::new(ManualClock::default()), 4000);
    let mut tx = bus.endpoint();
    let cfg = FaultConfig {
        flip: 1.0,
        direction: Direction::Recv,
        ..FaultConfig::default()
    };
    let mut rx = FaultyBus::new(bus.endpoint(), cfg, 7).unwrap();
    let sent: Vec<Frame> = (0..2000).map(|i| fd(i * 7 + 6)).collect(); // all 64 bytes
    for f in &sent {
        tx.send(f).unwrap();
    }
    let mut past_8 = 0;
    for f in &sent {
        let got = rx.recv(Duration::ZERO).unwrap().expect("a queued frame").frame;
        assert_eq!(
            (got.id, got.extended, got.kind, got.fd_flags, got.len()),
            (f.id, f.extended, f.kind, f.fd_flags, 64)
        );
        let diff: Vec<(usize, u8)> = got
            .data()
            .iter()
            .zip(f.data())
            .enumerate()
            .filter(|(_, (a, b))| a != b)
            .map(|(k, (a, b))| (k, a ^ b))
            .collect();
        assert_eq!(diff.len(), 1, "one flipped byte: {diff:?}");
        assert_eq!(diff[0].1.count_ones(), 1, "one flipped bit: {diff:?}");
        past_8 += usize::from(diff[0].0 >= 8);
    }
    // Uniform over 512 bits: 7/8 of the flips land past byte 8.
    assert!(past_8 > 1600, "{past_8} of 2000 flips past byte 8");
}
