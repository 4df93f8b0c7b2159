//! CAN frames as plain values: [`Frame`] (id, flags, up to 64 data bytes) and
//! [`TimedFrame`] (a frame with the time it was seen on the bus).
//!
//! A `Frame` is `Copy` and holds its data inline, so the hot loop can pass
//! frames around without allocating.

use core::fmt;

/// Largest payload of a classic CAN frame.
pub const CAN_MAX_LEN: usize = 8;
/// Largest payload of a CAN FD frame.
pub const CANFD_MAX_LEN: usize = 64;
/// [`Frame::fd_flags`] bit: bit rate switch (the data phase at the data bitrate).
pub const FD_BRS: u8 = 0x01;
/// [`Frame::fd_flags`] bit: error state indicator (the sender is error-passive).
pub const FD_ESI: u8 = 0x02;
/// The payload length of each DLC 0..=15 of a CAN FD frame \[bytes\].
pub const FD_DLC_LEN: [u8; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
/// Largest 11-bit (standard) identifier.
pub const SFF_MAX_ID: u32 = 0x7FF;
/// Largest 29-bit (extended) identifier.
pub const EFF_MAX_ID: u32 = 0x1FFF_FFFF;

/// What kind of frame this is on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// Classic CAN data frame (0..=8 bytes).
    Data,
    /// Classic CAN remote frame: no data, `len` is the requested DLC.
    Remote,
    /// Error frame as SocketCAN reports it (`CAN_ERR_FLAG`); `id` holds the
    /// error class bits, `data` the details (see `linux/can/error.h`).
    Error,
    /// CAN FD data frame (0..=64 bytes); `fd_flags` holds BRS/ESI.
    Fd,
}

/// One CAN frame. `id` is the bare identifier (no flag bits).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    /// Identifier, 11 bits unless `extended`.
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// Data, remote, error or FD frame.
    pub kind: FrameKind,
    /// CAN FD flags ([`FD_BRS`], [`FD_ESI`]); zero for classic frames.
    pub fd_flags: u8,
    len: u8,
    /// Raw DLC 9..=15 of a classic 8-byte frame (`len8_dlc`), 0 when none.
    len8_dlc: u8,
    data: [u8; CANFD_MAX_LEN],
}

/// A frame that does not fit its kind.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The identifier has more bits than the frame format allows.
    #[error("CAN id 0x{id:X} does not fit a {} frame (max 0x{max:X})", if *.extended { "29-bit" } else { "11-bit" })]
    IdTooLarge {
        /// The identifier given.
        id: u32,
        /// The frame format: 29-bit (`true`) or 11-bit ids.
        extended: bool,
        /// The largest id of that format (0x7FF or 0x1FFF_FFFF).
        max: u32,
    },
    /// Too many data bytes for the kind of frame.
    #[error("{len} data bytes do not fit a {kind:?} frame (max {max})")]
    TooLong {
        /// The number of data bytes given.
        len: usize,
        /// The kind of frame.
        kind: FrameKind,
        /// The most data bytes that kind carries.
        max: usize,
    },
    /// A CAN FD length that no DLC encodes (valid: 0..=8, 12, 16, 20, 24, 32, 48, 64).
    #[error("{len} is not a valid CAN FD length (0-8, 12, 16, 20, 24, 32, 48, 64)")]
    BadFdLength {
        /// The length given \[bytes\].
        len: usize,
    },
    /// A raw DLC (`len8_dlc`) that does not apply: it must be 9..=15 and the
    /// frame a classic data or remote frame of length 8.
    #[error("raw DLC {dlc} does not apply: it must be 9-15, on a classic data or remote frame of length 8")]
    BadLen8Dlc {
        /// The raw DLC given.
        dlc: u8,
    },
}

impl Frame {
    /// A classic data frame with a standard (11-bit) id.
    #[inline]
    pub fn new(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_kind(id, false, FrameKind::Data, data)
    }

    /// A classic data frame with an 11-bit id `ID` whose payload is the first
    /// `LEN` bytes of `payload`: the constructor the generated `to_frame` uses.
    ///
    /// `ID` and `LEN` are checked when the call is compiled (`ID` at most
    /// [`SFF_MAX_ID`], `LEN` at most [`CAN_MAX_LEN`]), so there is nothing left
    /// to fail at run time: no `Result`, no copy of a variable length, and once
    /// inlined the frame is written straight into its destination. The result
    /// equals `Frame::new(ID, &payload[..LEN])`; bytes past `LEN` stay zero.
    #[inline(always)]
    pub(crate) fn classic<const ID: u32, const LEN: usize>(payload: &[u8; CAN_MAX_LEN]) -> Self {
        const {
            assert!(ID <= SFF_MAX_ID, "classic frame id has more than 11 bits");
            assert!(LEN <= CAN_MAX_LEN, "classic frame payload longer than 8 bytes");
        }
        // The payload as one 64-bit word with the bytes past `LEN` masked off:
        // a single 8-byte store. Copying `LEN` bytes (7 for TorqueCmd) becomes
        // overlapping narrow stores that the later whole-frame copies cannot
        // forward from, which costs more than building the frame.
        let keep = if LEN >= CAN_MAX_LEN {
            u64::MAX
        } else {
            (1u64 << (8 * LEN)) - 1
        };
        let word = u64::from_le_bytes(*payload) & keep;
        let mut data = [0u8; CANFD_MAX_LEN];
        data[..CAN_MAX_LEN].copy_from_slice(&word.to_le_bytes());
        Frame {
            id: ID,
            extended: false,
            kind: FrameKind::Data,
            fd_flags: 0,
            len: LEN as u8,
            len8_dlc: 0,
            data,
        }
    }

    /// A CAN FD data frame with an 11-bit id `ID`, flags `FLAGS` ([`FD_BRS`],
    /// [`FD_ESI`]) and the first `LEN` bytes of `payload` (of `N` bytes): the
    /// constructor the generated `to_frame` of an FD message uses.
    ///
    /// Like [`Self::classic`], everything is checked when the call is compiled
    /// (`ID` at most [`SFF_MAX_ID`], `LEN` a CAN FD length no longer than `N`,
    /// `FLAGS` only BRS and ESI), so nothing is left to fail at run time. The
    /// result equals `Frame::new_fd(ID, false, FLAGS, &payload[..LEN])`.
    #[inline(always)]
    pub fn fd<const ID: u32, const LEN: usize, const FLAGS: u8, const N: usize>(payload: &[u8; N]) -> Self {
        const {
            assert!(ID <= SFF_MAX_ID, "FD frame id has more than 11 bits");
            assert!(
                LEN <= N && LEN <= CANFD_MAX_LEN,
                "FD frame payload longer than its buffer or 64 bytes"
            );
            assert!(
                matches!(LEN, 0..=8 | 12 | 16 | 20 | 24 | 32 | 48 | 64),
                "no CAN FD DLC has this length"
            );
            assert!(FLAGS & !(FD_BRS | FD_ESI) == 0, "FD flags other than BRS and ESI");
        }
        let mut data = [0u8; CANFD_MAX_LEN];
        if let (Some(to), Some(from)) = (data.get_mut(..LEN), payload.get(..LEN)) {
            to.copy_from_slice(from);
        }
        Frame {
            id: ID,
            extended: false,
            kind: FrameKind::Fd,
            fd_flags: FLAGS,
            len: LEN as u8,
            len8_dlc: 0,
            data,
        }
    }

    /// A classic data frame with an extended (29-bit) id.
    pub fn new_extended(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_kind(id, true, FrameKind::Data, data)
    }

    /// A remote frame requesting `dlc` bytes.
    pub fn new_remote(id: u32, extended: bool, dlc: usize) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        if dlc > CAN_MAX_LEN {
            return Err(FrameError::TooLong {
                len: dlc,
                kind: FrameKind::Remote,
                max: CAN_MAX_LEN,
            });
        }
        Ok(Frame {
            id,
            extended,
            kind: FrameKind::Remote,
            fd_flags: 0,
            len: dlc as u8,
            len8_dlc: 0,
            data: [0; CANFD_MAX_LEN],
        })
    }

    /// An error frame: `class` holds the `CAN_ERR_*` class bits, `data` the 8 detail bytes.
    pub fn new_error(class: u32, data: &[u8]) -> Result<Self, FrameError> {
        let mut f = Self::with_kind(class & EFF_MAX_ID, true, FrameKind::Error, data)?;
        f.extended = false;
        Ok(f)
    }

    /// A CAN FD frame: `data` of a CAN FD length (0..=8, 12, 16, 20, 24, 32,
    /// 48, 64), `fd_flags` of [`FD_BRS`] and [`FD_ESI`] (other bits, such as
    /// the FDF bit 0x04 newer can-utils write, are kept as given, so a log
    /// copied from candump's format to it again keeps its bytes).
    pub fn new_fd(id: u32, extended: bool, fd_flags: u8, data: &[u8]) -> Result<Self, FrameError> {
        let mut f = Self::with_kind(id, extended, FrameKind::Fd, data)?;
        f.fd_flags = fd_flags;
        Ok(f)
    }

    /// The checks of [`Self::with_kind`] for a payload of `len` bytes.
    #[inline]
    fn check_kind(id: u32, extended: bool, kind: FrameKind, len: usize) -> Result<(), FrameError> {
        if kind != FrameKind::Error {
            check_id(id, extended)?;
        }
        let max = if kind == FrameKind::Fd {
            CANFD_MAX_LEN
        } else {
            CAN_MAX_LEN
        };
        if len > max {
            return Err(FrameError::TooLong { len, kind, max });
        }
        if kind == FrameKind::Fd && !is_valid_fd_len(len) {
            return Err(FrameError::BadFdLength { len });
        }
        Ok(())
    }

    /// A data or FD frame whose payload is the first `len` bytes of `data`
    /// (a parser's filled array, taken by value: no second copy of the
    /// payload); bytes past `len` are zeroed, as every `Frame` keeps them.
    #[inline]
    pub fn from_padded(
        id: u32,
        extended: bool,
        kind: FrameKind,
        mut data: [u8; CANFD_MAX_LEN],
        len: usize,
    ) -> Result<Self, FrameError> {
        Self::check_kind(id, extended, kind, len)?;
        if let Some(tail) = data.get_mut(len..) {
            tail.fill(0);
        }
        Ok(Frame {
            id,
            extended,
            kind,
            fd_flags: 0,
            len: len as u8,
            len8_dlc: 0,
            data,
        })
    }

    #[inline]
    fn with_kind(id: u32, extended: bool, kind: FrameKind, data: &[u8]) -> Result<Self, FrameError> {
        Self::check_kind(id, extended, kind, data.len())?;
        let mut buf = [0u8; CANFD_MAX_LEN];
        buf[..data.len()].copy_from_slice(data);
        Ok(Frame {
            id,
            extended,
            kind,
            fd_flags: 0,
            len: data.len() as u8,
            len8_dlc: 0,
            data: buf,
        })
    }

    /// The payload (empty for remote frames).
    #[inline]
    pub fn data(&self) -> &[u8] {
        if self.kind == FrameKind::Remote {
            &[]
        } else {
            // `len` is at most 64 by construction; `get` leaves no panic path
            // in the code of a caller this is inlined into (srx-ecu-core's
            // check-no-panic.sh).
            self.data.get(..usize::from(self.len)).unwrap_or(&[])
        }
    }

    /// The payload, writable (empty for remote frames). The length stays as it is.
    pub fn data_mut(&mut self) -> &mut [u8] {
        if self.kind == FrameKind::Remote {
            &mut []
        } else {
            &mut self.data[..self.len as usize]
        }
    }

    /// The raw DLC 9..=15 of a classic 8-byte frame, when the sender used one
    /// (Linux `len8_dlc`, candump's `_X` suffix); `None` for the plain DLC 8.
    pub fn len8_dlc(&self) -> Option<u8> {
        (self.len8_dlc != 0).then_some(self.len8_dlc)
    }

    /// This frame with raw DLC `dlc` (9..=15); only for classic data and
    /// remote frames of length 8.
    pub fn with_len8_dlc(mut self, dlc: u8) -> Result<Self, FrameError> {
        let applies = matches!(self.kind, FrameKind::Data | FrameKind::Remote) && self.len as usize == CAN_MAX_LEN;
        if !applies || !(9..=15).contains(&dlc) {
            return Err(FrameError::BadLen8Dlc { dlc });
        }
        self.len8_dlc = dlc;
        Ok(self)
    }

    /// Payload length, or the requested DLC of a remote frame.
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// True when the frame carries no data bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True for classic and FD data frames.
    pub fn is_data(&self) -> bool {
        matches!(self.kind, FrameKind::Data | FrameKind::Fd)
    }

    /// True for CAN FD frames.
    #[inline]
    pub fn is_fd(&self) -> bool {
        self.kind == FrameKind::Fd
    }

    /// An FD frame sent with the bit rate switch (its data phase at the data bitrate).
    #[inline]
    pub fn brs(&self) -> bool {
        self.is_fd() && self.fd_flags & FD_BRS != 0
    }

    /// An FD frame whose sender was error-passive (error state indicator).
    #[inline]
    pub fn esi(&self) -> bool {
        self.is_fd() && self.fd_flags & FD_ESI != 0
    }

    /// The DLC on the wire: the length for 0..=8 bytes, 9..=15 for an FD
    /// frame of 12..=64 bytes, the raw DLC of a classic 8-byte frame that has one.
    pub fn dlc(&self) -> u8 {
        match self.len8_dlc() {
            Some(d) => d,
            None => fd_len_to_dlc(self.len()).unwrap_or(0),
        }
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Frame({:?} ", self.kind)?;
        if self.extended {
            write!(f, "{:08X}", self.id)?
        } else {
            write!(f, "{:03X}", self.id)?
        }
        write!(f, " [")?;
        for (i, b) in self.data().iter().enumerate() {
            if i > 0 {
                write!(f, " ")?
            }
            write!(f, "{b:02X}")?;
        }
        write!(f, "]")?;
        if let Some(dlc) = self.len8_dlc() {
            write!(f, " dlc {dlc}")?;
        }
        write!(f, ")")
    }
}

fn check_id(id: u32, extended: bool) -> Result<(), FrameError> {
    let max = if extended { EFF_MAX_ID } else { SFF_MAX_ID };
    if id > max {
        Err(FrameError::IdTooLarge { id, extended, max })
    } else {
        Ok(())
    }
}

/// Whether `len` is a payload length that a CAN FD DLC can encode.
pub fn is_valid_fd_len(len: usize) -> bool {
    matches!(len, 0..=8 | 12 | 16 | 20 | 24 | 32 | 48 | 64)
}

/// The DLC of a CAN FD payload of `len` bytes; `None` for a length no DLC
/// encodes (see [`is_valid_fd_len`]). 0..=8 map to themselves.
pub fn fd_len_to_dlc(len: usize) -> Option<u8> {
    FD_DLC_LEN.iter().position(|&l| usize::from(l) == len).map(|d| d as u8)
}

/// The payload length of a CAN FD frame with DLC `dlc` (only its low 4 bits count).
pub fn fd_dlc_to_len(dlc: u8) -> usize {
    usize::from(FD_DLC_LEN[usize::from(dlc & 0xF)])
}

/// The shortest CAN FD length that holds `len` bytes (a payload is padded up
/// to it); `None` past 64.
pub fn fd_padded_len(len: usize) -> Option<usize> {
    FD_DLC_LEN.iter().map(|&l| usize::from(l)).find(|&l| l >= len)
}

/// `10^i` for `i` in 0..=9: the place values of a nanosecond fraction, for
/// the log readers and writers that turn times and scaled values to and from
/// decimal digits.
pub const POW10: [u64; 10] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
];

/// A point in time in nanoseconds. On SocketCAN and in logs this is time since
/// the Unix epoch; on the memory bus it is whatever the injected clock says
/// (simulated time in lockstep runs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Timestamp(pub u64);

impl Timestamp {
    /// From seconds (rounded to the nearest nanosecond; negative becomes zero).
    pub fn from_secs_f64(s: f64) -> Self {
        Timestamp(libm::round(s * 1e9).max(0.0) as u64)
    }
    /// As seconds.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }
    /// Nanoseconds.
    pub fn as_nanos(self) -> u64 {
        self.0
    }
    /// Microseconds (the resolution of candump logs).
    pub fn as_micros(self) -> u64 {
        self.0 / 1000
    }
}

/// A frame with the time it was received (or, for our own frames, sent).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TimedFrame {
    /// When it was received (or sent).
    pub t: Timestamp,
    /// The frame.
    pub frame: Frame,
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::string::ToString;

    /// `Frame::classic::<ID, LEN>` for each LEN 0..=8, next to `Frame::new`.
    fn classic_and_new<const ID: u32>(p: &[u8; CAN_MAX_LEN]) -> [(Frame, Result<Frame, FrameError>); 9] {
        [
            (Frame::classic::<ID, 0>(p), Frame::new(ID, &p[..0])),
            (Frame::classic::<ID, 1>(p), Frame::new(ID, &p[..1])),
            (Frame::classic::<ID, 2>(p), Frame::new(ID, &p[..2])),
            (Frame::classic::<ID, 3>(p), Frame::new(ID, &p[..3])),
            (Frame::classic::<ID, 4>(p), Frame::new(ID, &p[..4])),
            (Frame::classic::<ID, 5>(p), Frame::new(ID, &p[..5])),
            (Frame::classic::<ID, 6>(p), Frame::new(ID, &p[..6])),
            (Frame::classic::<ID, 7>(p), Frame::new(ID, &p[..7])),
            (Frame::classic::<ID, 8>(p), Frame::new(ID, &p[..8])),
        ]
    }

    /// The const FD constructor builds what `Frame::new_fd` does, for each
    /// FD length up to its buffer, with the flags it was given.
    #[test]
    fn fd_const_is_new_fd() {
        let mut p = [0u8; 24];
        for (i, b) in p.iter_mut().enumerate() {
            *b = i as u8 + 1;
        }
        let built = [
            Frame::fd::<0x123, 0, 0, 24>(&p),
            Frame::fd::<0x123, 8, FD_BRS, 24>(&p),
            Frame::fd::<0x123, 12, FD_BRS, 24>(&p),
            Frame::fd::<0x123, 20, FD_ESI, 24>(&p),
            Frame::fd::<0x7FF, 24, { FD_BRS | FD_ESI }, 24>(&p),
        ];
        let expected = [
            (0x123, 0, 0),
            (0x123, 8, 1),
            (0x123, 12, 1),
            (0x123, 20, 2),
            (0x7FF, 24, 3),
        ];
        for (f, (id, len, flags)) in built.into_iter().zip(expected) {
            assert_eq!(Ok(f), Frame::new_fd(id, false, flags, &p[..len]));
            assert!(f.is_fd() && f.is_data());
            assert_eq!(f.brs(), flags & FD_BRS != 0);
            assert_eq!(f.esi(), flags & FD_ESI != 0);
        }
    }

    /// DLC codes 9..=15 stand for 12..=64 bytes, both ways; lengths between
    /// them have no DLC and pad up to the next length.
    #[test]
    fn fd_dlc_codes() {
        let table = [(9, 12), (10, 16), (11, 20), (12, 24), (13, 32), (14, 48), (15, 64)];
        for (dlc, len) in table {
            assert_eq!(fd_dlc_to_len(dlc), len);
            assert_eq!(fd_len_to_dlc(len), Some(dlc));
            assert_eq!(Frame::new_fd(1, false, 0, &[0; 64][..len]).map(|f| f.dlc()), Ok(dlc));
        }
        for len in 0..=8 {
            assert_eq!(fd_len_to_dlc(len), Some(len as u8));
            assert_eq!(fd_padded_len(len), Some(len));
        }
        assert_eq!(fd_len_to_dlc(9), None);
        assert_eq!(fd_padded_len(9), Some(12));
        assert_eq!(fd_padded_len(33), Some(48));
        assert_eq!(fd_padded_len(65), None);
        assert_eq!(
            Frame::new_fd(1, false, 0, &[0; 9]),
            Err(FrameError::BadFdLength { len: 9 })
        );
        // A classic frame's raw DLC, and no flags on classic frames.
        let c = Frame::new(1, &[0; 8]).and_then(|f| f.with_len8_dlc(12));
        assert_eq!(c.map(|f| (f.dlc(), f.is_fd(), f.brs())), Ok((12, false, false)));
    }

    proptest! {
        /// The fast constructor of `to_frame` builds exactly the frame `Frame::new`
        /// does (equal as values, so also in the bytes past the payload), whatever
        /// the bytes past `LEN` in its input.
        #[test]
        fn classic_is_frame_new(p in any::<[u8; 8]>()) {
            for (fast, checked) in classic_and_new::<0x7FF>(&p).into_iter().chain(classic_and_new::<0>(&p)) {
                prop_assert_eq!(Ok(fast), checked);
                prop_assert_eq!(fast.kind, FrameKind::Data);
                prop_assert!(!fast.extended);
            }
        }

        /// Generated `to_frame` gives the frame a user would build by hand.
        #[test]
        fn to_frame_is_frame_new_of_payload(tau1 in -20.0f64..20.0, tau2 in -20.0f64..20.0, k in any::<u64>()) {
            use crate::messages::{TorqueCmd, TorqueCmdEnable};
            let m = TorqueCmd::new(TorqueCmdEnable::On, tau1, tau2).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let m = m.sealed(k);
            prop_assert_eq!(Ok(m.to_frame()), Frame::new(TorqueCmd::ID, m.payload()));
        }
    }
}
