//! The bus: one trait, [`Bus`], for sending and receiving timestamped frames,
//! and its transports.
//!
//! - [`mem`]: an in-process bus with vcan semantics (every frame reaches every
//!   other endpoint, in order), timestamped by an injected [`Clock`];
//! - [`socketcan`]: a Linux SocketCAN interface (`vcan0`, `can0`);
//! - [`fault`]: a seeded fault-injecting wrapper over any bus;
//! - [`addr`]: parsing `socketcan:IFACE` and `mem:NAME` addresses.
//!
//! All transports are blocking with a timeout: the controller's period loop
//! runs on a dedicated thread, and a blocking receive with a deadline is what
//! it needs. No transport allocates per frame.

use crate::frame::{Frame, TimedFrame, Timestamp};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

pub mod addr;
pub mod fault;
pub mod mem;
pub mod socketcan;

/// Errors a bus reports. Bus-level conditions reported by the controller
/// hardware (error frames) are typed so that a safety layer can act on them.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The interface does not exist (SocketCAN reports ENODEV, os error 19).
    #[error(
        "interface {iface} not found: create it with 'ip link add dev {iface} type vcan && ip link set up {iface}'"
    )]
    NoSuchInterface { iface: String },
    /// The interface exists but is down (ENETDOWN, os error 100).
    #[error("interface {iface} is down: bring it up with 'ip link set up {iface}'")]
    InterfaceDown { iface: String },
    /// The kernel has no CAN support (EAFNOSUPPORT / EPROTONOSUPPORT).
    #[error(
        "this kernel has no SocketCAN support ({detail}): load the can and can-raw modules, or use a memory bus (mem:NAME)"
    )]
    NoKernelSupport { detail: String },
    /// The controller went bus-off: it stopped taking part in bus traffic.
    #[error(
        "bus-off on {iface}: the CAN controller left the bus after too many errors; check wiring, termination and bitrate"
    )]
    BusOff { iface: String },
    /// The controller is error-passive (error counters over 127).
    #[error("error-passive on {iface}: many transmit or receive errors; check wiring, termination and bitrate")]
    ErrorPassive { iface: String },
    /// The controller restarted after bus-off.
    #[error("controller restarted on {iface} after bus-off")]
    Restarted { iface: String },
    /// Any other error frame, with its class bits.
    #[error("CAN error frame on {iface}: class 0x{class:08X}")]
    ErrorFrame { iface: String, class: u32, data: [u8; 8] },
    /// Transmit queue full (ENOBUFS): the bus is overloaded or nobody acknowledges.
    #[error("transmit buffer full on {iface}: the bus is overloaded or no other node acknowledges frames")]
    TxBufferFull { iface: String },
    /// The memory bus's other endpoints are all gone.
    #[error("memory bus {name} is closed: no other endpoint is attached")]
    Closed { name: String },
    /// A bus address that does not parse.
    #[error("bad bus address '{addr}': {why} (expected socketcan:IFACE or mem:NAME)")]
    BadAddress { addr: String, why: String },
    /// Any other operating-system error, with the operation that failed.
    #[error("{op} on {iface}: {source}")]
    Io {
        op: &'static str,
        iface: String,
        #[source]
        source: std::io::Error,
    },
}

/// A CAN bus endpoint.
///
/// Semantics follow SocketCAN's raw sockets: a sent frame reaches every other
/// endpoint but not the sender itself (no loopback to self), in the order it
/// was sent.
pub trait Bus: Send {
    /// Queue one frame for transmission.
    fn send(&mut self, frame: &Frame) -> Result<(), BusError>;

    /// Wait at most `timeout` for the next frame; `Ok(None)` on timeout.
    /// A zero timeout polls.
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError>;

    /// A short name for logs and errors (`vcan0`, `mem:demo`).
    fn name(&self) -> &str;

    /// The time this bus stamps frames with, now.
    fn now(&self) -> Timestamp;
}

impl<B: Bus + ?Sized> Bus for Box<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        (**self).recv(timeout)
    }
    fn name(&self) -> &str {
        (**self).name()
    }
    fn now(&self) -> Timestamp {
        (**self).now()
    }
}

/// A source of time, injected wherever time matters so that the demo, a real
/// arm and a replay run one code path.
pub trait Clock: Send + Sync {
    /// The time now.
    fn now(&self) -> Timestamp;
}

/// Wall-clock time since the Unix epoch (what SocketCAN stamps frames with).
#[derive(Clone, Copy, Debug, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Timestamp {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Timestamp(d.as_nanos() as u64)
    }
}

/// A clock that moves only when told: simulated time for lockstep runs and tests.
/// Clones share the same time.
#[derive(Clone, Debug, Default)]
pub struct ManualClock(Arc<AtomicU64>);

impl ManualClock {
    /// A clock at `t`.
    pub fn new(t: Timestamp) -> Self {
        ManualClock(Arc::new(AtomicU64::new(t.0)))
    }
    /// Set the time.
    pub fn set(&self, t: Timestamp) {
        self.0.store(t.0, Ordering::Release);
    }
    /// Move the time forward by `d`.
    pub fn advance(&self, d: Duration) {
        self.0.fetch_add(d.as_nanos() as u64, Ordering::AcqRel);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Timestamp {
        Timestamp(self.0.load(Ordering::Acquire))
    }
}
