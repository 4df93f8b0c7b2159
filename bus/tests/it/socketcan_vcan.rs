//! SocketCanBus against a real virtual CAN interface.
//!
//! These need a kernel with CAN and a `vcan0` that is up, so they are
//! ignored by default and run inside the VM harness (tests/vm):
//!
//! ```text
//! ip link add dev vcan0 type vcan && ip link set up vcan0
//! cargo test -p srx-bus --test it socketcan_vcan:: -- --ignored
//! ```
//!
//! `SRX_VCAN=vcan1` picks another interface. The tests share the interface,
//! so they take a lock and run one at a time (each socket sees every frame
//! on the interface, error frames included).

use srx_bus::socketcan::SocketCanBus;
use srx_bus::{Bus, BusError, Clock, SystemClock, can_err};
use srx_protocol::frame::{Frame, FrameKind, Timestamp};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

fn iface() -> String {
    std::env::var("SRX_VCAN").unwrap_or_else(|_| "vcan0".into())
}

fn open() -> SocketCanBus {
    let name = iface();
    match SocketCanBus::open(&name) {
        Ok(b) => b,
        Err(e) => panic!("{e}"),
    }
}

/// Drain whatever an earlier test left queued.
fn quiet(b: &mut SocketCanBus) {
    while let Ok(Some(_)) = b.recv(Duration::ZERO) {}
}

/// Two sockets on the interface, both drained of what earlier tests left.
fn two_sockets() -> (SocketCanBus, SocketCanBus) {
    let mut a = open();
    let mut b = open();
    quiet(&mut a);
    quiet(&mut b);
    (a, b)
}

fn recv(b: &mut SocketCanBus) -> Result<Frame, BusError> {
    match b.recv(Duration::from_secs(5))? {
        Some(tf) => Ok(tf.frame),
        None => panic!("no frame on {} within 5 s", b.name()),
    }
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn frames_cross_between_two_sockets_in_order_with_kernel_timestamps() {
    let _one_at_a_time = serial();
    let (mut a, mut b) = two_sockets();
    // 100 frames stay well inside a default socket receive buffer.
    let frames: Vec<Frame> = (0..100u32)
        .map(|i| match i % 4 {
            0 => Frame::new(0x100 + (i % 0x600), &[i as u8, (i >> 8) as u8]).unwrap(),
            1 => Frame::new_extended(0x1800_0000 | i, &[0xA5; 8]).unwrap(),
            2 => Frame::new_remote(0x321, false, (i % 9) as usize).unwrap(),
            _ => Frame::new(0x7FF, &[]).unwrap(),
        })
        .collect();
    let before = SystemClock.now();
    for f in &frames {
        a.send(f).unwrap();
    }
    let mut last = Timestamp(0);
    for (i, f) in frames.iter().enumerate() {
        let tf = b.recv(Duration::from_secs(5)).unwrap().expect("frame within 5 s");
        assert_eq!(tf.frame, *f, "frame {i}");
        assert!(tf.t >= last, "kernel timestamps never go back (frame {i})");
        assert!(tf.t >= before, "stamped after it was sent (frame {i})");
        last = tf.t;
    }
    assert!(last <= SystemClock.now(), "stamped before it was read");
    assert_eq!(
        a.recv(Duration::from_millis(50)).unwrap(),
        None,
        "no loopback to the sender"
    );
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn kernel_filters_pass_only_the_listed_ids() {
    let _one_at_a_time = serial();
    let (mut a, mut b) = two_sockets();
    b.set_filters(&[0x100, 0x1234_5678]).unwrap();
    quiet(&mut b);
    let sent = [
        Frame::new(0x101, &[1]).unwrap(),
        Frame::new(0x100, &[2]).unwrap(),
        Frame::new_extended(0x100, &[3]).unwrap(), // extended 0x100 is another id
        Frame::new_extended(0x1234_5678, &[4]).unwrap(),
        Frame::new(0x200, &[5]).unwrap(),
        Frame::new(0x100, &[6]).unwrap(),
    ];
    for f in &sent {
        a.send(f).unwrap();
    }
    assert_eq!(recv(&mut b).unwrap(), sent[1]);
    assert_eq!(recv(&mut b).unwrap(), sent[3]);
    assert_eq!(recv(&mut b).unwrap(), sent[5]);
    assert_eq!(b.recv(Duration::from_millis(100)).unwrap(), None);

    b.set_filters(&[]).unwrap();
    a.send(&sent[1]).unwrap();
    assert_eq!(b.recv(Duration::from_millis(100)).unwrap(), None, "empty list: nothing");
    b.clear_filters().unwrap();
    a.send(&sent[0]).unwrap();
    assert_eq!(recv(&mut b).unwrap(), sent[0], "cleared: everything");
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn error_frames_arrive_as_typed_errors_and_the_socket_stays_usable() {
    let _one_at_a_time = serial();
    // vcan passes an error frame written by one socket to the others whose
    // error mask matches; SocketCanBus enables every class.
    let (mut a, mut b) = two_sockets();
    let ef = |class, d1| Frame::new_error(class, &[0, d1, 0, 0, 0, 0, 0, 0]).unwrap();
    a.send(&ef(can_err::BUSOFF, 0)).unwrap();
    a.send(&ef(can_err::CRTL, can_err::CRTL_TX_PASSIVE)).unwrap();
    a.send(&ef(can_err::RESTARTED, 0)).unwrap();
    a.send(&ef(can_err::ACK, 0)).unwrap();
    a.send(&Frame::new(0x10, &[1]).unwrap()).unwrap();
    let iface = iface();
    match recv(&mut b) {
        Err(BusError::BusOff { iface: i }) => assert_eq!(i, iface),
        other => panic!("expected bus-off, got {other:?}"),
    }
    assert!(matches!(recv(&mut b), Err(BusError::ErrorPassive { .. })));
    assert!(matches!(recv(&mut b), Err(BusError::Restarted { .. })));
    match recv(&mut b) {
        Err(
            e @ BusError::ErrorFrame {
                class: can_err::ACK, ..
            },
        ) => assert!(e.is_error_frame()),
        other => panic!("expected an ACK error frame, got {other:?}"),
    }
    assert_eq!(recv(&mut b).unwrap(), Frame::new(0x10, &[1]).unwrap());

    b.set_raw_error_frames(true);
    a.send(&ef(can_err::BUSOFF, 0)).unwrap();
    let f = recv(&mut b).unwrap();
    assert_eq!(f.kind, FrameKind::Error);
    assert_eq!(f.id, can_err::BUSOFF);
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn a_missing_interface_names_the_commands_that_create_it() {
    let _one_at_a_time = serial();
    let e = SocketCanBus::open("vcan9").unwrap_err();
    assert_eq!(
        e.to_string(),
        "interface vcan9 not found: create it with 'ip link add dev vcan9 type vcan && ip link set up vcan9'"
    );
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn recv_on_a_quiet_bus_times_out_with_none() {
    let _one_at_a_time = serial();
    let mut b = open();
    b.set_filters(&[0x6FE]).unwrap(); // an id nobody sends
    assert_eq!(b.recv(Duration::from_millis(20)).unwrap(), None);
    assert_eq!(b.recv(Duration::ZERO).unwrap(), None);
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn an_interface_that_is_down_is_reported_as_down() {
    let _one_at_a_time = serial();
    // Needs root for `ip link`; the VM harness runs as root.
    let name = "srxdown0";
    let ip = |args: &[&str]| std::process::Command::new("ip").args(args).status();
    let _ = ip(&["link", "del", name]);
    match ip(&["link", "add", "dev", name, "type", "vcan"]) {
        Ok(s) if s.success() => {}
        other => panic!("cannot create {name} with ip link (run as root in the VM): {other:?}"),
    }
    let e = SocketCanBus::open(name).unwrap_err();
    let _ = ip(&["link", "del", name]);
    assert!(matches!(e, BusError::InterfaceDown { .. }), "{e}");
    assert_eq!(
        e.to_string(),
        format!("interface {name} is down: bring it up with 'ip link set up {name}'")
    );
}

/// CAN FD on the interface: with MTU 72 (`ip link set vcan0 mtu 72`) FD
/// frames of every FD length, with BRS and ESI, cross between two sockets
/// unchanged beside classic ones; with MTU 16 sending one is an error that
/// names the command that makes the interface FD-capable.
#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn fd_frames_cross_on_an_fd_interface_and_a_classic_one_says_how_to_enable_them() {
    let _one_at_a_time = serial();
    let (mut a, mut b) = two_sockets();
    assert!(a.fd_frames(), "the kernel refused CAN_RAW_FD_FRAMES");
    let mtu = std::fs::read_to_string(format!("/sys/class/net/{}/mtu", iface())).unwrap_or_default();
    let fd = Frame::new_fd(0x123, false, srx_protocol::frame::FD_BRS, &[0x5A; 24]).unwrap();
    if mtu.trim() != "72" {
        let e = a.send(&fd).unwrap_err().to_string();
        assert!(e.contains("mtu 72"), "{e}");
        return;
    }
    let payload: Vec<u8> = (0..64).collect();
    let mut frames = Vec::new();
    for (i, len) in [0usize, 8, 12, 16, 20, 24, 32, 48, 64].into_iter().enumerate() {
        let flags = (i % 4) as u8;
        frames.push(Frame::new_fd(0x200 + i as u32, i % 2 == 1, flags, &payload[..len]).unwrap());
        frames.push(Frame::new(0x300 + i as u32, &payload[..i % 9]).unwrap());
    }
    for f in &frames {
        a.send(f).unwrap();
    }
    for f in &frames {
        assert_eq!(&recv(&mut b).unwrap(), f);
    }
}
