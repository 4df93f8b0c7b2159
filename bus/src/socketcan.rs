//! A Linux SocketCAN interface (`vcan0`, `can0`) as a [`Bus`].
//!
//! [`SocketCanBus::open`] opens a raw CAN socket bound to one interface,
//! with:
//!
//! - CAN FD frames (`CAN_RAW_FD_FRAMES`, set through the socketcan crate's
//!   socket options): FD frames of up to 64 bytes with their BRS and ESI
//!   flags are received and sent beside classic ones, each read being a
//!   `canfd_frame` (72 bytes) or a `can_frame` (16), told apart by its size
//!   (FD frames are written as one 72-byte `canfd_frame`).
//!   A kernel that refuses the option leaves the socket classic
//!   ([`SocketCanBus::fd_frames`] is false; sending an FD frame is then an
//!   error that says so); an interface whose MTU is 16 (`ip link set vcan0
//!   mtu 72` makes a vcan FD-capable) refuses FD frames with an error that
//!   says how to fix it;
//! - kernel receive timestamps (`SO_TIMESTAMPNS`, delivered with each frame
//!   by `recvmsg`, so the time is when the kernel saw the frame, not when the
//!   program got round to reading it);
//! - the kernel's count of frames it dropped because this socket's receive
//!   queue was full (`SO_RXQ_OVFL`, delivered with each frame):
//!   [`SocketCanBus::kernel_drops`], so a reader that falls behind knows it
//!   lost frames instead of losing them silently;
//! - every error class enabled (`CAN_RAW_ERR_FILTER`), each error frame
//!   returned from [`Bus::recv`] as a typed [`BusError`] (bus-off,
//!   error-passive, restarted, other) for which
//!   [`BusError::is_error_frame`] holds; the socket stays usable;
//! - optional id filters ([`SocketCanBus::set_filters`]) applied in the kernel;
//! - a non-blocking socket: `recv` reads what is queued and otherwise waits in
//!   `ppoll` for at most the timeout; `send` never blocks and reports a full
//!   transmit queue as [`BusError::TxBufferFull`].
//!
//! Errors are mapped so a user knows what to do: a missing interface
//! (ENODEV) is [`BusError::NoSuchInterface`] with the `ip link` commands that
//! create it, a down interface is [`BusError::InterfaceDown`], a kernel
//! without CAN (EAFNOSUPPORT / EPROTONOSUPPORT) is
//! [`BusError::NoKernelSupport`], ENOBUFS is [`BusError::TxBufferFull`].
//!
//! The socket is created before the interface is looked up, so on a kernel
//! without CAN the error says that, not "create vcan0".
//!
//! Neither path allocates per frame: frames are converted between
//! [`Frame`] and the kernel's `can_frame` / `canfd_frame` on the stack.

use super::{AddressError, Bus, BusError, can_err};
use socketcan::{CanAddr, CanFilter, CanFrame, CanSocket, Socket, SocketOptions};
use srx_protocol::frame::{
    CAN_MAX_LEN, CANFD_MAX_LEN, EFF_MAX_ID, FD_BRS, FD_ESI, Frame, FrameError, FrameKind, SFF_MAX_ID, TimedFrame,
    Timestamp, is_valid_fd_len,
};
use std::io;
use std::os::fd::{FromRawFd, OwnedFd};
use std::time::{Duration, Instant, SystemTime};

const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;
const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// `canfd_frame.flags` bits (linux/can.h): bit rate switch, error state
/// indicator, and FDF, which newer kernels set on every FD frame.
const CANFD_BRS: u8 = 0x01;
const CANFD_ESI: u8 = 0x02;
const CANFD_FDF: u8 = 0x04;

/// Longest Linux interface name (`IFNAMSIZ - 1`).
pub const MAX_IFACE_LEN: usize = 15;

/// Check a Linux network interface name; the error says what is wrong.
pub fn check_iface(name: &str) -> Result<(), AddressError> {
    if name.is_empty() {
        return Err(AddressError::EmptyIface);
    }
    if name.len() > MAX_IFACE_LEN {
        return Err(AddressError::IfaceTooLong {
            name: name.to_owned(),
            len: name.len(),
        });
    }
    if name == "." || name == ".." {
        return Err(AddressError::DotIface(name.to_owned()));
    }
    if let Some(c) = name
        .chars()
        .find(|c| *c == '/' || *c == ':' || c.is_whitespace() || c.is_control())
    {
        return Err(AddressError::IfaceChar {
            name: name.to_owned(),
            c,
        });
    }
    Ok(())
}

/// A raw SocketCAN socket on one interface. See the [module docs](self).
#[derive(Debug)]
pub struct SocketCanBus {
    sock: CanSocket,
    iface: String,
    raw_error_frames: bool,
    /// `CAN_RAW_FD_FRAMES` is on: FD frames are read and written.
    fd_frames: bool,
    /// The last SO_RXQ_OVFL value (the kernel's u32 counter) and the total
    /// it adds up to (wraps counted).
    last_ovfl: u32,
    drops: u64,
}

/// Map an OS error from `op` on `iface` to the matching [`BusError`].
pub fn map_os_error(op: &'static str, iface: &str, e: io::Error) -> BusError {
    match e.raw_os_error() {
        Some(libc::ENODEV) | Some(libc::ENXIO) => BusError::NoSuchInterface {
            iface: iface.to_owned(),
        },
        Some(libc::ENETDOWN) => BusError::InterfaceDown {
            iface: iface.to_owned(),
        },
        Some(libc::EAFNOSUPPORT) | Some(libc::EPROTONOSUPPORT) => BusError::NoKernelSupport { detail: e.to_string() },
        Some(libc::ENOBUFS) => BusError::TxBufferFull {
            iface: iface.to_owned(),
        },
        _ => BusError::Io {
            op,
            iface: iface.to_owned(),
            source: e,
        },
    }
}

impl SocketCanBus {
    /// Open a raw CAN socket on `iface` (classic frames, kernel timestamps,
    /// all error frames, no filter).
    pub fn open(iface: &str) -> Result<Self, BusError> {
        check_iface(iface).map_err(|why| BusError::BadAddress {
            addr: format!("socketcan:{iface}"),
            why,
        })?;
        // 1. The socket first: on a kernel without CAN this is what fails.
        // SAFETY: plain socket(2) call; the result is checked before use.
        let fd = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW | libc::SOCK_CLOEXEC, libc::CAN_RAW) };
        if fd < 0 {
            return Err(map_os_error("socket", iface, io::Error::last_os_error()));
        }
        // SAFETY: `fd` is a fresh descriptor that nothing else owns.
        let owned = unsafe { OwnedFd::from_raw_fd(fd) };
        // 2. The interface.
        let cname = std::ffi::CString::new(iface).map_err(|_| BusError::BadAddress {
            addr: format!("socketcan:{iface}"),
            why: AddressError::IfaceNul,
        })?;
        // SAFETY: `cname` is a valid NUL-terminated string.
        let ifindex = unsafe { libc::if_nametoindex(cname.as_ptr()) };
        if ifindex == 0 {
            let e = io::Error::last_os_error();
            // if_nametoindex reports a missing name as ENODEV; treat any
            // failure without an errno the same way.
            return Err(match e.raw_os_error() {
                Some(0) | None => BusError::NoSuchInterface {
                    iface: iface.to_owned(),
                },
                _ => map_os_error("if_nametoindex", iface, e),
            });
        }
        // 3. Bind.
        let addr = CanAddr::new(ifindex);
        // SAFETY: `addr` is a valid sockaddr_can of `CanAddr::len()` bytes.
        let rc = unsafe { libc::bind(fd, addr.as_sockaddr_ptr(), CanAddr::len() as libc::socklen_t) };
        if rc != 0 {
            return Err(map_os_error("bind", iface, io::Error::last_os_error()));
        }
        // 4. Refuse an interface that is down now rather than at first send.
        if let Some(false) = interface_is_up(fd, &cname) {
            return Err(BusError::InterfaceDown {
                iface: iface.to_owned(),
            });
        }
        let sock = CanSocket::from(owned);
        let setup = |op: &'static str, r: io::Result<()>| r.map_err(|e| map_os_error(op, iface, e));
        setup("set O_NONBLOCK", sock.set_nonblocking(true))?;
        setup("enable SO_TIMESTAMPNS", sock.set_recv_timestamp(true))?;
        setup("enable error frames", sock.set_error_filter(can_err::MASK_ALL))?;
        let one: libc::c_int = 1;
        // SAFETY: setsockopt with a valid int option value of its size.
        let rc = unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_RXQ_OVFL,
                (&one as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if rc != 0 {
            return Err(map_os_error("enable SO_RXQ_OVFL", iface, io::Error::last_os_error()));
        }
        // CAN FD frames; a kernel without FD support (before 3.6) refuses
        // the option and the socket stays classic.
        let fd_frames = sock
            .set_socket_option_int(libc::SOL_CAN_RAW, libc::CAN_RAW_FD_FRAMES, 1)
            .is_ok();
        Ok(SocketCanBus {
            sock,
            iface: iface.to_owned(),
            raw_error_frames: false,
            fd_frames,
            last_ovfl: 0,
            drops: 0,
        })
    }

    /// Receive only frames whose id is in `ids` (exact match, in the
    /// kernel). Ids up to 0x7FF match standard frames, larger ones extended
    /// frames. An empty list receives no data frames at all (error frames
    /// still arrive). Remote frames with a listed id pass too.
    pub fn set_filters(&mut self, ids: &[u32]) -> Result<(), BusError> {
        let filters: Vec<CanFilter> = ids
            .iter()
            .map(|&id| {
                if id <= SFF_MAX_ID {
                    CanFilter::new(id, CAN_EFF_FLAG | SFF_MAX_ID)
                } else {
                    CanFilter::new((id & EFF_MAX_ID) | CAN_EFF_FLAG, CAN_EFF_FLAG | EFF_MAX_ID)
                }
            })
            .collect();
        let r = if filters.is_empty() {
            self.sock.set_filter_drop_all()
        } else {
            self.sock.set_filters(&filters)
        };
        r.map_err(|e| map_os_error("set CAN_RAW_FILTER", &self.iface, e))
    }

    /// Receive every frame again (the default).
    pub fn clear_filters(&mut self) -> Result<(), BusError> {
        self.sock
            .set_filter_accept_all()
            .map_err(|e| map_os_error("set CAN_RAW_FILTER", &self.iface, e))
    }

    /// Deliver error frames as [`FrameKind::Error`] frames instead of as
    /// typed errors (for a recorder that logs them).
    pub fn set_raw_error_frames(&mut self, raw: bool) {
        self.raw_error_frames = raw;
    }

    /// Whether the socket reads and writes CAN FD frames (`CAN_RAW_FD_FRAMES`
    /// on; whether the interface carries them is its MTU's say).
    pub fn fd_frames(&self) -> bool {
        self.fd_frames
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// The underlying socket, for options this type does not wrap.
    pub fn socket(&self) -> &CanSocket {
        &self.sock
    }

    /// Ask for a receive queue of `bytes` (SO_RCVBUFFORCE, which root may
    /// set beyond `net.core.rmem_max`; else SO_RCVBUF, which the kernel caps
    /// there). Returns the size the kernel granted (it doubles the request
    /// for its own bookkeeping).
    pub fn set_receive_buffer(&mut self, bytes: usize) -> Result<usize, BusError> {
        let fd = std::os::fd::AsRawFd::as_raw_fd(&self.sock);
        let v = bytes.min(i32::MAX as usize) as libc::c_int;
        let set = |opt: libc::c_int| {
            // SAFETY: setsockopt with an int of its size on our socket.
            unsafe {
                libc::setsockopt(
                    fd,
                    libc::SOL_SOCKET,
                    opt,
                    (&v as *const libc::c_int).cast(),
                    std::mem::size_of::<libc::c_int>() as libc::socklen_t,
                )
            }
        };
        if set(libc::SO_RCVBUFFORCE) != 0 && set(libc::SO_RCVBUF) != 0 {
            return Err(map_os_error("set SO_RCVBUF", &self.iface, io::Error::last_os_error()));
        }
        let mut got: libc::c_int = 0;
        let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
        // SAFETY: getsockopt into an int of the stated size.
        let rc = unsafe {
            libc::getsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_RCVBUF,
                (&mut got as *mut libc::c_int).cast(),
                &mut len,
            )
        };
        if rc != 0 {
            return Err(map_os_error("get SO_RCVBUF", &self.iface, io::Error::last_os_error()));
        }
        Ok(got.max(0) as usize)
    }

    /// Frames the kernel dropped since the socket was opened because its
    /// receive queue was full (SO_RXQ_OVFL, as of the last frame received).
    pub fn kernel_drops(&self) -> u64 {
        self.drops
    }

    /// One `recvmsg`: the frame, its kernel timestamp and the drop counter.
    fn try_read(&mut self) -> Result<Option<TimedFrame>, BusError> {
        // Room for an FD frame; a classic one fills the first 16 bytes,
        // which have the layout of a `can_frame`.
        // SAFETY: canfd_frame is plain data; all-zero is valid.
        let mut raw: libc::canfd_frame = unsafe { std::mem::zeroed() };
        let mut iov = libc::iovec {
            iov_base: (&mut raw as *mut libc::canfd_frame).cast(),
            iov_len: std::mem::size_of::<libc::canfd_frame>(),
        };
        // Room for SCM_TIMESTAMPNS and SO_RXQ_OVFL, aligned for cmsghdr.
        let mut control = [0u64; 16];
        // SAFETY: msghdr is plain data; all-zero is valid.
        let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = control.as_mut_ptr().cast();
        msg.msg_controllen = std::mem::size_of_val(&control) as _;
        let fd = std::os::fd::AsRawFd::as_raw_fd(&self.sock);
        // SAFETY: `msg` points at one valid iovec over `raw` and a control
        // buffer of the stated size, all alive for the call.
        let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
        if n < 0 {
            let e = io::Error::last_os_error();
            return match e.kind() {
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(None),
                _ => Err(map_os_error("recv", &self.iface, e)),
            };
        }
        let is_fd = n as usize == libc::CANFD_MTU;
        if !is_fd && n as usize != libc::CAN_MTU {
            return Err(BusError::Io {
                op: "recv",
                iface: self.iface.clone(),
                source: io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("read of {n} bytes: neither a classic CAN frame (16) nor a CAN FD frame (72)"),
                ),
            });
        }
        let mut stamp = None;
        // SAFETY: walking the control messages the kernel filled in, within
        // msg_controllen, with the libc macros; data read unaligned.
        unsafe {
            let mut c = libc::CMSG_FIRSTHDR(&msg);
            while !c.is_null() {
                let h = &*c;
                if h.cmsg_level == libc::SOL_SOCKET {
                    if h.cmsg_type == libc::SCM_TIMESTAMPNS {
                        let ts: libc::timespec = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast());
                        stamp = Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64);
                    } else if h.cmsg_type == libc::SO_RXQ_OVFL {
                        let v: u32 = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast());
                        self.drops += u64::from(v.wrapping_sub(self.last_ovfl));
                        self.last_ovfl = v;
                    }
                }
                c = libc::CMSG_NXTHDR(&msg, c);
            }
        }
        let t = Timestamp(stamp.unwrap_or_else(|| {
            SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .unwrap_or_default()
                .as_nanos() as u64
        }));
        let frame = if is_fd {
            from_canfd_frame(&raw)
        } else {
            from_can_frame(&classic_of(&raw))
        };
        let frame = frame.map_err(|e| BusError::Io {
            op: "recv",
            iface: self.iface.clone(),
            source: io::Error::new(io::ErrorKind::InvalidData, e),
        })?;
        if frame.kind == FrameKind::Error && !self.raw_error_frames {
            return Err(BusError::from_error_frame(&self.iface, &frame));
        }
        Ok(Some(TimedFrame { t, frame }))
    }
}

/// `Some(up)` from SIOCGIFFLAGS, `None` if the query failed.
fn interface_is_up(fd: libc::c_int, name: &std::ffi::CStr) -> Option<bool> {
    // SAFETY: ifreq is plain data; all-zero is a valid value.
    let mut req: libc::ifreq = unsafe { std::mem::zeroed() };
    let bytes = name.to_bytes();
    if bytes.len() >= req.ifr_name.len() {
        return None;
    }
    for (dst, &b) in req.ifr_name.iter_mut().zip(bytes) {
        *dst = b as libc::c_char;
    }
    // SAFETY: SIOCGIFFLAGS reads the name and writes ifr_flags in `req`.
    let rc = unsafe { libc::ioctl(fd, libc::SIOCGIFFLAGS as _, &mut req) };
    if rc != 0 {
        return None;
    }
    // SAFETY: after SIOCGIFFLAGS the union holds the flags.
    let flags = unsafe { req.ifr_ifru.ifru_flags };
    Some(flags as libc::c_int & libc::IFF_UP != 0)
}

/// Convert a kernel frame to a [`Frame`]. Ids are masked and lengths
/// clamped, so only a frame the kernel would never deliver can fail.
fn from_can_frame(raw: &libc::can_frame) -> Result<Frame, FrameError> {
    let id = raw.can_id;
    let len = (raw.can_dlc as usize).min(CAN_MAX_LEN);
    let data = &raw.data[..len];
    let extended = id & CAN_EFF_FLAG != 0;
    let f = if id & CAN_ERR_FLAG != 0 {
        Frame::new_error(id & EFF_MAX_ID, &raw.data)?
    } else if id & CAN_RTR_FLAG != 0 {
        Frame::new_remote(id & if extended { EFF_MAX_ID } else { SFF_MAX_ID }, extended, len)?
    } else if extended {
        Frame::new_extended(id & EFF_MAX_ID, data)?
    } else {
        Frame::new(id & SFF_MAX_ID, data)?
    };
    Ok(match raw.len8_dlc {
        d @ 9..=15 if len == CAN_MAX_LEN && f.kind != FrameKind::Error => f.with_len8_dlc(d)?,
        _ => f,
    })
}

/// The `can_frame` in the first 16 bytes of a read into a `canfd_frame`
/// (the two layouts share id, length and the first 8 data bytes; a classic
/// frame's `len8_dlc` sits where an FD frame's `__res1` does).
fn classic_of(raw: &libc::canfd_frame) -> libc::can_frame {
    const _: () = assert!(
        std::mem::size_of::<libc::can_frame>() <= std::mem::size_of::<libc::canfd_frame>()
            && std::mem::align_of::<libc::can_frame>() <= std::mem::align_of::<libc::canfd_frame>()
    );
    // SAFETY: both are plain data; a can_frame is no larger and no more
    // aligned than a canfd_frame, and its bytes are the first of it.
    unsafe { std::ptr::read((raw as *const libc::canfd_frame).cast::<libc::can_frame>()) }
}

/// Convert a kernel FD frame to a [`Frame`]: id masked, a length no FD DLC
/// has (the kernel never delivers one) refused, BRS and ESI kept.
fn from_canfd_frame(raw: &libc::canfd_frame) -> Result<Frame, FrameError> {
    let id = raw.can_id;
    let extended = id & CAN_EFF_FLAG != 0;
    let len = usize::from(raw.len).min(CANFD_MAX_LEN);
    if !is_valid_fd_len(len) {
        return Err(FrameError::BadFdLength { len });
    }
    let mut flags = 0;
    if raw.flags & CANFD_BRS != 0 {
        flags |= FD_BRS;
    }
    if raw.flags & CANFD_ESI != 0 {
        flags |= FD_ESI;
    }
    let masked = id & if extended { EFF_MAX_ID } else { SFF_MAX_ID };
    Frame::new_fd(masked, extended, flags, &raw.data[..len])
}

/// Convert an FD [`Frame`] to the kernel's `canfd_frame` (FDF set, as
/// kernels since 6.2 set it themselves); `None` for other kinds.
fn to_canfd_frame(f: &Frame) -> Option<libc::canfd_frame> {
    if f.kind != FrameKind::Fd {
        return None;
    }
    // SAFETY: canfd_frame is plain data; all-zero is valid.
    let mut raw: libc::canfd_frame = unsafe { std::mem::zeroed() };
    raw.can_id = if f.extended {
        CAN_EFF_FLAG | (f.id & EFF_MAX_ID)
    } else {
        f.id & SFF_MAX_ID
    };
    let d = f.data();
    raw.len = d.len() as u8;
    raw.flags = CANFD_FDF | if f.brs() { CANFD_BRS } else { 0 } | if f.esi() { CANFD_ESI } else { 0 };
    raw.data[..d.len()].copy_from_slice(d);
    Some(raw)
}

/// Convert a [`Frame`] to the kernel's `can_frame`; `None` for FD frames.
fn to_can_frame(f: &Frame) -> Option<libc::can_frame> {
    // SAFETY: can_frame is plain data; all-zero is valid.
    let mut raw: libc::can_frame = unsafe { std::mem::zeroed() };
    raw.can_id = match f.kind {
        FrameKind::Fd => return None,
        FrameKind::Error => CAN_ERR_FLAG | (f.id & EFF_MAX_ID),
        FrameKind::Remote | FrameKind::Data => {
            let mut id = if f.extended {
                CAN_EFF_FLAG | (f.id & EFF_MAX_ID)
            } else {
                f.id & SFF_MAX_ID
            };
            if f.kind == FrameKind::Remote {
                id |= CAN_RTR_FLAG;
            }
            id
        }
    };
    raw.can_dlc = f.len().min(CAN_MAX_LEN) as u8;
    let d = f.data();
    raw.data[..d.len()].copy_from_slice(d);
    if let Some(dlc) = f.len8_dlc() {
        raw.len8_dlc = dlc;
    }
    Some(raw)
}

impl Bus for SocketCanBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let written = if let Some(raw) = to_canfd_frame(frame) {
            if !self.fd_frames {
                return Err(BusError::Io {
                    op: "send",
                    iface: self.iface.clone(),
                    source: io::Error::new(
                        io::ErrorKind::InvalidInput,
                        "this kernel refused CAN_RAW_FD_FRAMES: the socket carries classic CAN frames only",
                    ),
                });
            }
            let fd = std::os::fd::AsRawFd::as_raw_fd(&self.sock);
            // SAFETY: one whole canfd_frame, alive for the call, to our socket.
            let n = unsafe {
                libc::write(
                    fd,
                    (&raw as *const libc::canfd_frame).cast(),
                    std::mem::size_of::<libc::canfd_frame>(),
                )
            };
            let r = if n < 0 {
                Err(io::Error::last_os_error())
            } else if n as usize != libc::CANFD_MTU {
                Err(io::Error::new(
                    io::ErrorKind::WriteZero,
                    format!("wrote {n} of 72 bytes of a CAN FD frame"),
                ))
            } else {
                Ok(())
            };
            match r {
                // A classic interface (MTU 16) refuses FD frames with EINVAL.
                Err(e) if e.raw_os_error() == Some(libc::EINVAL) => {
                    return Err(BusError::Io {
                        op: "send",
                        iface: self.iface.clone(),
                        source: io::Error::new(
                            io::ErrorKind::InvalidInput,
                            format!(
                                "{} does not carry CAN FD frames (its MTU is that of classic CAN): \
                                 'ip link set {} mtu 72' makes a vcan FD-capable, a real controller needs \
                                 'ip link set {} type can bitrate B dbitrate D fd on'",
                                self.iface, self.iface, self.iface
                            ),
                        ),
                    });
                }
                r => r,
            }
        } else {
            let raw = to_can_frame(frame).ok_or_else(|| BusError::Io {
                op: "send",
                iface: self.iface.clone(),
                source: io::Error::new(io::ErrorKind::InvalidInput, "a frame of no kind the kernel sends"),
            })?;
            self.sock.write_frame(&CanFrame::from(raw))
        };
        match written {
            Ok(()) => Ok(()),
            // A non-blocking socket reports a full queue as EAGAIN as well.
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Err(BusError::TxBufferFull {
                iface: self.iface.clone(),
            }),
            Err(e) => Err(map_os_error("send", &self.iface, e)),
        }
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        if let Some(tf) = self.try_read()? {
            return Ok(Some(tf));
        }
        if timeout.is_zero() {
            return Ok(None);
        }
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let ts = libc::timespec {
                tv_sec: left.as_secs().min(i32::MAX as u64) as libc::time_t,
                tv_nsec: left.subsec_nanos() as libc::c_long,
            };
            let mut pfd = libc::pollfd {
                fd: std::os::fd::AsRawFd::as_raw_fd(&self.sock),
                events: libc::POLLIN,
                revents: 0,
            };
            // SAFETY: one valid pollfd, a valid timespec, no signal mask.
            let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
            if rc < 0 {
                let e = io::Error::last_os_error();
                if e.kind() == io::ErrorKind::Interrupted {
                    continue;
                }
                return Err(map_os_error("poll", &self.iface, e));
            }
            if rc == 0 {
                return Ok(None);
            }
            if let Some(tf) = self.try_read()? {
                return Ok(Some(tf));
            }
        }
    }

    fn name(&self) -> &str {
        &self.iface
    }

    /// Wall-clock time, the clock SocketCAN stamps frames with.
    fn now(&self) -> Timestamp {
        super::Clock::now(&super::SystemClock)
    }
    fn receive_drops(&self) -> Option<u64> {
        Some(self.kernel_drops())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether this kernel can create a CAN socket at all.
    fn kernel_has_can() -> bool {
        // SAFETY: plain socket(2); closed right away.
        let fd = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW) };
        if fd >= 0 {
            // SAFETY: we own fd.
            unsafe { libc::close(fd) };
            true
        } else {
            false
        }
    }

    #[test]
    fn a_kernel_without_can_says_so_and_a_missing_interface_says_how_to_create_it() {
        let e = SocketCanBus::open("vcan0").err();
        if !kernel_has_can() {
            let e = e.expect("open must fail without kernel CAN");
            assert!(matches!(e, BusError::NoKernelSupport { .. }), "{e}");
            let msg = e.to_string();
            assert!(msg.contains("no SocketCAN support"), "{msg}");
            assert!(msg.contains("can-raw") && msg.contains("srx-controller demo"), "{msg}");
        }
        // With or without kernel CAN, a name nobody has is never "found".
        let e = SocketCanBus::open("nosuchcan7").unwrap_err();
        assert!(
            matches!(e, BusError::NoSuchInterface { .. } | BusError::NoKernelSupport { .. }),
            "{e}"
        );
    }

    #[test]
    fn bad_interface_names_are_refused_before_any_system_call() {
        for bad in ["", "a234567890123456", "can/0", "can 0"] {
            let e = SocketCanBus::open(bad).unwrap_err();
            assert!(matches!(e, BusError::BadAddress { .. }), "{bad:?}: {e}");
        }
    }

    #[test]
    fn os_errors_map_to_what_the_user_must_do() {
        let m = |errno| map_os_error("op", "vcan0", io::Error::from_raw_os_error(errno));
        assert_eq!(
            m(libc::ENODEV).to_string(),
            "interface vcan0 not found: create it with 'ip link add dev vcan0 type vcan && ip link set up vcan0'"
        );
        assert!(matches!(m(libc::ENETDOWN), BusError::InterfaceDown { .. }));
        assert!(matches!(m(libc::EAFNOSUPPORT), BusError::NoKernelSupport { .. }));
        assert!(matches!(m(libc::EPROTONOSUPPORT), BusError::NoKernelSupport { .. }));
        assert!(matches!(m(libc::ENOBUFS), BusError::TxBufferFull { .. }));
        let other = m(libc::EINVAL);
        assert!(matches!(other, BusError::Io { op: "op", .. }));
        assert!(other.to_string().starts_with("op on vcan0: "), "{other}");
    }

    #[test]
    fn frames_convert_to_and_from_the_kernel_layout_unchanged() {
        let frames = [
            Frame::new(0x123, &[1, 2, 3]).unwrap(),
            Frame::new(0x7FF, &[]).unwrap(),
            Frame::new_extended(0x1ABC_DEF0, &[9; 8]).unwrap(),
            Frame::new_remote(0x55, false, 4).unwrap(),
            Frame::new_remote(0x1555_5555, true, 0).unwrap(),
            Frame::new_error(can_err::BUSOFF | can_err::CRTL, &[0, 0x10, 0, 0, 0, 0, 0x80, 0]).unwrap(),
            Frame::new(0x10, &[7; 8]).unwrap().with_len8_dlc(13).unwrap(),
        ];
        for f in frames {
            let raw = to_can_frame(&f).unwrap();
            assert_eq!(from_can_frame(&raw).unwrap(), f, "{f:?}");
        }
        assert!(to_can_frame(&Frame::new_fd(1, false, 0, &[0; 12]).unwrap()).is_none());
    }

    /// FD frames of every FD length, both id widths and each flag survive
    /// the kernel's `canfd_frame` both ways; FDF is set on the way out and
    /// dropped on the way in; classic frames read through the FD buffer
    /// are unchanged.
    #[test]
    fn fd_frames_convert_to_and_from_the_kernel_layout_unchanged() {
        let payload: Vec<u8> = (1..=64).collect();
        for len in [0, 1, 8, 12, 16, 20, 24, 32, 48, 64] {
            for (id, ext) in [(0x123, false), (0x1ABC_DEF0, true)] {
                for flags in [0, FD_BRS, FD_ESI, FD_BRS | FD_ESI] {
                    let f = Frame::new_fd(id, ext, flags, &payload[..len]).unwrap();
                    let raw = to_canfd_frame(&f).unwrap();
                    assert_eq!(raw.flags & CANFD_FDF, CANFD_FDF);
                    assert_eq!(usize::from(raw.len), len);
                    assert_eq!(from_canfd_frame(&raw).unwrap(), f, "{f:?}");
                }
            }
        }
        assert!(to_canfd_frame(&Frame::new(1, &[1]).unwrap()).is_none());
        // A length no DLC has is refused, not cut.
        let mut raw = to_canfd_frame(&Frame::new_fd(1, false, 0, &[0; 12]).unwrap()).unwrap();
        raw.len = 10;
        assert_eq!(from_canfd_frame(&raw), Err(FrameError::BadFdLength { len: 10 }));
        // A classic frame as the kernel writes it into the first 16 bytes.
        let c = Frame::new(0x10, &[7; 8]).unwrap().with_len8_dlc(13).unwrap();
        let classic = to_can_frame(&c).unwrap();
        // SAFETY: plain data; the classic frame's 16 bytes copied in.
        let mut buf: libc::canfd_frame = unsafe { std::mem::zeroed() };
        unsafe {
            std::ptr::copy_nonoverlapping(
                (&classic as *const libc::can_frame).cast::<u8>(),
                (&mut buf as *mut libc::canfd_frame).cast::<u8>(),
                libc::CAN_MTU,
            )
        };
        assert_eq!(from_can_frame(&classic_of(&buf)).unwrap(), c);
    }

    #[test]
    fn kernel_error_frames_map_to_typed_errors() {
        let ef = |class: u32, d1: u8| {
            // SAFETY: plain data.
            let mut raw: libc::can_frame = unsafe { std::mem::zeroed() };
            raw.can_id = CAN_ERR_FLAG | class;
            raw.can_dlc = 8;
            raw.data[1] = d1;
            BusError::from_error_frame("can0", &from_can_frame(&raw).unwrap())
        };
        assert!(matches!(ef(can_err::BUSOFF, 0), BusError::BusOff { .. }));
        assert!(matches!(ef(can_err::RESTARTED, 0), BusError::Restarted { .. }));
        assert!(matches!(
            ef(can_err::CRTL, can_err::CRTL_TX_PASSIVE),
            BusError::ErrorPassive { .. }
        ));
        assert!(matches!(
            ef(can_err::CRTL, can_err::CRTL_RX_PASSIVE),
            BusError::ErrorPassive { .. }
        ));
        match ef(can_err::ACK, 0) {
            BusError::ErrorFrame { class, .. } => assert_eq!(class, can_err::ACK),
            e => panic!("{e}"),
        }
        // Warning level (0x04/0x08) is not error-passive.
        assert!(matches!(ef(can_err::CRTL, 0x08), BusError::ErrorFrame { .. }));
    }
}
