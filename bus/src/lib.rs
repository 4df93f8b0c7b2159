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

use srx_protocol::frame::{Frame, TimedFrame, Timestamp};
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
    NoSuchInterface {
        /// The interface name, e.g. `vcan0`.
        iface: String,
    },
    /// The interface exists but is down (ENETDOWN, os error 100).
    #[error("interface {iface} is down: bring it up with 'ip link set up {iface}'")]
    InterfaceDown {
        /// The interface name.
        iface: String,
    },
    /// The kernel has no CAN support (EAFNOSUPPORT / EPROTONOSUPPORT).
    #[error(
        "this kernel has no SocketCAN support ({detail}): load the can, can-raw (and for a virtual bus vcan) modules; without kernel CAN, `srx-controller demo` runs on the in-process bus and tests/vm runs vcan0 inside a VM"
    )]
    NoKernelSupport {
        /// What the OS said.
        detail: String,
    },
    /// The controller went bus-off: it stopped taking part in bus traffic.
    #[error(
        "bus-off on {iface}: the CAN controller left the bus after too many errors; check wiring, termination and bitrate"
    )]
    BusOff {
        /// The interface name.
        iface: String,
    },
    /// The controller is error-passive (error counters over 127).
    #[error("error-passive on {iface}: many transmit or receive errors; check wiring, termination and bitrate")]
    ErrorPassive {
        /// The interface name.
        iface: String,
    },
    /// The controller restarted after bus-off.
    #[error("controller restarted on {iface} after bus-off")]
    Restarted {
        /// The interface name.
        iface: String,
    },
    /// Any other error frame, with its class bits.
    #[error("CAN error frame on {iface}: class 0x{class:08X}")]
    ErrorFrame {
        /// The interface name.
        iface: String,
        /// The error class bits (`CAN_ERR_*`, the error frame's id; see [`can_err`]).
        class: u32,
        /// The error frame's data bytes (details per class, `linux/can/error.h`).
        data: [u8; 8],
    },
    /// Transmit queue full (ENOBUFS): the bus is overloaded or nobody acknowledges.
    #[error("transmit buffer full on {iface}: the bus is overloaded or no other node acknowledges frames")]
    TxBufferFull {
        /// The interface name.
        iface: String,
    },
    /// The memory bus's other endpoints are all gone.
    #[error("memory bus {name} is closed: no other endpoint is attached")]
    Closed {
        /// The memory bus's name (`mem:NAME`).
        name: String,
    },
    /// A bus address that does not parse.
    #[error("bad bus address '{addr}': {why} (expected socketcan:IFACE or mem:NAME)")]
    BadAddress {
        /// The address as given.
        addr: String,
        /// What is wrong with it.
        why: AddressError,
    },
    /// Any other operating-system error, with the operation that failed.
    #[error("{op} on {iface}: {source}")]
    Io {
        /// The operation that failed, e.g. `send`.
        op: &'static str,
        /// The interface (or memory bus) name.
        iface: String,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
}

/// What is wrong with a bus address or an interface name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AddressError {
    /// No `scheme:` before the name.
    #[error("no scheme: it must start with 'socketcan:' or 'mem:'")]
    NoScheme,
    /// A scheme other than `socketcan` and `mem`.
    #[error("unknown scheme '{0}'")]
    UnknownScheme(String),
    /// An empty interface name.
    #[error("empty interface name")]
    EmptyIface,
    /// An interface name longer than the kernel's `IFNAMSIZ - 1`.
    #[error("interface name '{name}' is {len} bytes, the kernel allows at most {max}", max = socketcan::MAX_IFACE_LEN)]
    IfaceTooLong {
        /// The name given.
        name: String,
        /// Its length \[bytes\].
        len: usize,
    },
    /// `.` or `..`.
    #[error("'{0}' is not a valid interface name")]
    DotIface(String),
    /// A character the kernel refuses in an interface name.
    #[error("interface name '{name}' contains {c:?}, which the kernel does not allow")]
    IfaceChar {
        /// The name given.
        name: String,
        /// The first character refused.
        c: char,
    },
    /// An interface name with a NUL byte.
    #[error("interface name contains a NUL byte")]
    IfaceNul,
    /// An empty memory bus name.
    #[error("empty memory bus name")]
    EmptyMem,
    /// A memory bus name of more than 64 characters.
    #[error("memory bus name longer than 64 characters")]
    MemTooLong,
    /// Whitespace, a control character, `=` or `,` in a memory bus name.
    #[error("memory bus name '{name}' contains {c:?}")]
    MemChar {
        /// The name given.
        name: String,
        /// The first character refused.
        c: char,
    },
    /// A memory bus given to a tool in another process (it lives inside one).
    #[error(
        "a memory bus lives inside one process, so {tool} cannot listen to it; record a SocketCAN interface (socketcan:IFACE)"
    )]
    MemNotShared {
        /// The tool that was asked to, e.g. `srxcan`.
        tool: &'static str,
    },
}

/// Error-frame class bits and details (`linux/can/error.h`), as carried in
/// the `id` and `data` of a [`FrameKind::Error`](srx_protocol::frame::FrameKind::Error) frame.
pub mod can_err {
    /// TX timeout (by netdevice driver).
    pub const TX_TIMEOUT: u32 = 0x0001;
    /// Lost arbitration; `data[0]` is the bit.
    pub const LOSTARB: u32 = 0x0002;
    /// Controller problems; details in `data[1]`.
    pub const CRTL: u32 = 0x0004;
    /// Protocol violations; details in `data[2]`, `data[3]`.
    pub const PROT: u32 = 0x0008;
    /// Transceiver status; details in `data[4]`.
    pub const TRX: u32 = 0x0010;
    /// No acknowledgement on transmission.
    pub const ACK: u32 = 0x0020;
    /// Bus off.
    pub const BUSOFF: u32 = 0x0040;
    /// Bus error (may flood).
    pub const BUSERROR: u32 = 0x0080;
    /// Controller restarted.
    pub const RESTARTED: u32 = 0x0100;
    /// TX/RX error counters in `data[6]`, `data[7]`.
    pub const CNT: u32 = 0x0200;
    /// `data[1]` bit: reached error-passive level on receive.
    pub const CRTL_RX_PASSIVE: u8 = 0x10;
    /// `data[1]` bit: reached error-passive level on transmit.
    pub const CRTL_TX_PASSIVE: u8 = 0x20;
    /// Every class (the mask that enables all error frames on a socket).
    pub const MASK_ALL: u32 = 0x1FFF_FFFF;
}

impl BusError {
    /// The typed error for an error frame received on `iface`: bus-off,
    /// restarted and error-passive get their own variants (in that order of
    /// precedence), anything else is [`BusError::ErrorFrame`] with its class
    /// bits and data.
    pub fn from_error_frame(iface: &str, frame: &Frame) -> BusError {
        let class = frame.id;
        let mut data = [0u8; 8];
        let d = frame.data();
        let n = d.len().min(8);
        data[..n].copy_from_slice(&d[..n]);
        let iface = iface.to_owned();
        if class & can_err::BUSOFF != 0 {
            BusError::BusOff { iface }
        } else if class & can_err::RESTARTED != 0 {
            BusError::Restarted { iface }
        } else if class & can_err::CRTL != 0 && data[1] & (can_err::CRTL_RX_PASSIVE | can_err::CRTL_TX_PASSIVE) != 0 {
            BusError::ErrorPassive { iface }
        } else {
            BusError::ErrorFrame { iface, class, data }
        }
    }

    /// True for errors that report a bus condition from an error frame
    /// (bus-off, error-passive, restarted, other error frames): the bus is
    /// still open and `recv` can be called again.
    pub fn is_error_frame(&self) -> bool {
        matches!(
            self,
            BusError::BusOff { .. }
                | BusError::ErrorPassive { .. }
                | BusError::Restarted { .. }
                | BusError::ErrorFrame { .. }
        )
    }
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
    /// A zero timeout polls. An error frame from the bus comes back as an
    /// `Err` for which [`BusError::is_error_frame`] holds; the bus stays
    /// usable after it.
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError>;

    /// A short name for logs and errors (`vcan0`, `mem:demo`).
    fn name(&self) -> &str;

    /// The time this bus stamps frames with, now.
    fn now(&self) -> Timestamp;

    /// Frames meant for this endpoint that were dropped before it could
    /// receive them because its receive queue was full, since it was opened:
    /// the kernel's `SO_RXQ_OVFL` count on SocketCAN, the queue's on the
    /// memory bus. `None` where the bus cannot tell (a replayed log, an
    /// adapter). Every frame not counted here was received.
    fn receive_drops(&self) -> Option<u64> {
        None
    }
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
    fn receive_drops(&self) -> Option<u64> {
        (**self).receive_drops()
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
