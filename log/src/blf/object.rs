//! The layout of BLF objects (their header, the log container, the CAN
//! object types and their flags) and the CAN objects parsed into frames.

use crate::le_bytes::{u16_at, u32_at};
use crate::mcap::FrameDir;
use srx_protocol::frame::{CANFD_MAX_LEN, EFF_MAX_ID, Frame, FrameError};

/// The 4 bytes a BLF file starts with.
pub const BLF_MAGIC: &[u8; 4] = b"LOGG";
/// The 4 bytes every object starts with.
pub(super) const OBJ_MAGIC: &[u8; 4] = b"LOBJ";
/// Size of the file header as written \[bytes\].
pub(super) const FILE_HEADER_LEN: usize = 144;
/// The fields of the file header that are read \[bytes\].
pub(super) const FILE_HEADER_FIELDS: usize = 72;
/// Largest file header accepted \[bytes\].
pub(super) const MAX_FILE_HEADER: u32 = 1 << 16;
/// Object header base: signature, header size, header version, object size, type.
pub(super) const OBJ_BASE_LEN: usize = 16;
/// Object header base plus the version 1 header (flags, client, version, time).
pub(super) const OBJ_V1_LEN: usize = 32;
/// Object header base plus the version 2 header.
pub(super) const OBJ_V2_LEN: usize = 40;
/// Container header after the object header base: method, sizes.
pub(super) const CONTAINER_HEADER_LEN: usize = 16;
/// Largest container object accepted (its compressed size) \[bytes\].
pub const MAX_CONTAINER: u64 = 64 << 20;
/// Largest decompressed container accepted \[bytes\].
pub const MAX_UNCOMPRESSED: u64 = 64 << 20;
/// Largest inner object accepted (objects of other types are skipped
/// without being held) \[bytes\].
pub const MAX_OBJECT: u32 = 16 << 20;
/// Largest CAN object accepted \[bytes\] (the largest real one,
/// `CAN_FD_MESSAGE_64` with 64 data bytes, is about 150).
pub const MAX_CAN_OBJECT: u32 = 4096;
/// Decompressed data per container the writer puts in one container \[bytes\].
pub const CONTAINER_LEN: usize = 128 << 10;

pub(super) const CAN_MESSAGE: u32 = 1;
pub(super) const LOG_CONTAINER: u32 = 10;
pub(super) const CAN_ERROR_EXT: u32 = 73;
pub(super) const CAN_MESSAGE2: u32 = 86;
pub(super) const CAN_FD_MESSAGE: u32 = 100;
pub(super) const CAN_FD_MESSAGE_64: u32 = 101;

pub(super) const NO_COMPRESSION: u16 = 0;
pub(super) const ZLIB_DEFLATE: u16 = 2;

/// Bit 31 of an object's id: a 29-bit id.
pub(super) const CAN_MSG_EXT: u32 = 0x8000_0000;
/// `CAN_MESSAGE` flags: sent (Tx).
pub(super) const DIR_TX: u8 = 0x01;
/// `CAN_MESSAGE` flags: remote frame.
pub(super) const REMOTE_FLAG: u8 = 0x80;
/// `CAN_FD_MESSAGE` FD flags.
pub(super) const EDL: u8 = 0x1;
pub(super) const BRS: u8 = 0x2;
pub(super) const ESI: u8 = 0x4;
/// `CAN_FD_MESSAGE_64` flags.
pub(super) const FD64_REMOTE: u32 = 0x0010;
pub(super) const FD64_EDL: u32 = 0x1000;
pub(super) const FD64_BRS: u32 = 0x2000;
pub(super) const FD64_ESI: u32 = 0x4000;
/// Object flags: timestamp in 10 µs units (otherwise 1 ns).
pub(super) const TIME_TEN_MICS: u32 = 1;
pub(super) const TIME_ONE_NANS: u32 = 2;

/// The base of an object header, after its signature: the header's size and
/// version, the object's size and type.
#[derive(Clone, Copy, Debug)]
pub(super) struct ObjBase {
    pub(super) header_size: u16,
    pub(super) header_version: u16,
    pub(super) obj_size: u32,
    pub(super) obj_type: u32,
}

impl ObjBase {
    /// The base of the object that `b` starts with; `None` when `b` is
    /// shorter than [`OBJ_BASE_LEN`].
    pub(super) fn parse(b: &[u8]) -> Option<ObjBase> {
        Some(ObjBase {
            header_size: u16_at(b, 4)?,
            header_version: u16_at(b, 6)?,
            obj_size: u32_at(b, 8)?,
            obj_type: u32_at(b, 12)?,
        })
    }
}

/// The channel, frame and direction of CAN object `o` of type `obj_type`
/// whose header is `h` bytes (layouts: python-can's `CAN_MSG_STRUCT`,
/// `CAN_ERROR_EXT_STRUCT`, `CAN_FD_MSG_STRUCT`, `CAN_FD_MSG_64_STRUCT`).
pub(super) fn parse_can(obj_type: u32, o: &[u8], h: usize) -> Result<(u16, Frame, FrameDir), String> {
    let body = o.get(h..).unwrap_or_default();
    let cut = |need: usize| {
        format!(
            "{} bytes after the header, fewer than the {need} this object type has",
            body.len()
        )
    };
    let short = |need: usize| if body.len() < need { Err(cut(need)) } else { Ok(()) };
    let ferr = |e: FrameError| e.to_string();
    let dir = |tx: bool| if tx { FrameDir::Tx } else { FrameDir::Rx };
    match obj_type {
        CAN_MESSAGE | CAN_MESSAGE2 => {
            short(16)?;
            let channel = u16_at(body, 0).ok_or_else(|| cut(16))?;
            let flags = body[2];
            let dlc = body[3];
            let raw_id = u32_at(body, 4).ok_or_else(|| cut(16))?;
            let frame = classic(raw_id, flags & REMOTE_FLAG != 0, dlc, &body[8..16])?;
            Ok((channel, frame, dir(flags & DIR_TX != 0)))
        }
        CAN_ERROR_EXT => {
            short(32)?;
            let channel = u16_at(body, 0).ok_or_else(|| cut(32))?;
            let dlc = usize::from(body[10]).min(8);
            let id = u32_at(body, 16).ok_or_else(|| cut(32))? & EFF_MAX_ID;
            let frame = Frame::new_error(id, &body[24..24 + dlc]).map_err(ferr)?;
            Ok((channel, frame, FrameDir::Rx))
        }
        CAN_FD_MESSAGE => {
            short(84)?;
            let channel = u16_at(body, 0).ok_or_else(|| cut(84))?;
            let flags = body[2];
            let dlc = body[3];
            let raw_id = u32_at(body, 4).ok_or_else(|| cut(84))?;
            let fd_flags = body[13];
            let valid = usize::from(body[14]);
            let frame = if fd_flags & EDL != 0 {
                if valid > CANFD_MAX_LEN {
                    return Err(format!("{valid} valid data bytes, more than an FD frame has"));
                }
                fd(raw_id, fd_flags & BRS != 0, fd_flags & ESI != 0, &body[20..20 + valid])?
            } else {
                if valid > 8 && flags & REMOTE_FLAG == 0 {
                    return Err(format!("{valid} valid data bytes in a classic frame"));
                }
                let dlc = if flags & REMOTE_FLAG != 0 { dlc } else { valid as u8 };
                classic(raw_id, flags & REMOTE_FLAG != 0, dlc, &body[20..28])?
            };
            Ok((channel, frame, dir(flags & DIR_TX != 0)))
        }
        CAN_FD_MESSAGE_64 => {
            short(40)?;
            let channel = u16::from(body[0]);
            let dlc = body[1];
            let valid = usize::from(body[2]);
            let raw_id = u32_at(body, 4).ok_or_else(|| cut(40))?;
            let flags = u32_at(body, 12).ok_or_else(|| cut(40))?;
            let tx = body[34] != 0;
            let ext_data_offset = usize::from(body[35]);
            if valid > CANFD_MAX_LEN {
                return Err(format!("{valid} valid data bytes, more than an FD frame has"));
            }
            // python-can issue 1905: valid_bytes may exceed the data
            // present; the rest reads as zeros, as CANoe does.
            let field_end = if ext_data_offset != 0 { ext_data_offset } else { o.len() };
            let present = field_end.saturating_sub(h + 40).min(valid).min(body.len() - 40);
            let mut data = [0u8; CANFD_MAX_LEN];
            data[..present].copy_from_slice(&body[40..40 + present]);
            let frame = if flags & FD64_EDL != 0 {
                fd(raw_id, flags & FD64_BRS != 0, flags & FD64_ESI != 0, &data[..valid])?
            } else {
                let remote = flags & FD64_REMOTE != 0;
                if valid > 8 && !remote {
                    return Err(format!("{valid} valid data bytes in a classic frame"));
                }
                classic(raw_id, remote, if remote { dlc } else { valid as u8 }, &data[..8])?
            };
            Ok((channel, frame, dir(tx)))
        }
        t => Err(format!("object type {t} is not a CAN frame")),
    }
}

/// A classic data or remote frame from an object's raw id (bit 31: 29-bit),
/// DLC and 8 data bytes.
pub(super) fn classic(raw_id: u32, remote: bool, dlc: u8, data: &[u8]) -> Result<Frame, String> {
    let ext = raw_id & CAN_MSG_EXT != 0;
    let id = raw_id & EFF_MAX_ID;
    if dlc > 15 {
        return Err(format!("DLC {dlc} is more than 15"));
    }
    let len = usize::from(dlc).min(8);
    let f = if remote {
        Frame::new_remote(id, ext, len)
    } else if ext {
        Frame::new_extended(id, &data[..len])
    } else {
        Frame::new(id, &data[..len])
    }
    .map_err(|e| e.to_string())?;
    if dlc > 8 {
        f.with_len8_dlc(dlc).map_err(|e| e.to_string())
    } else {
        Ok(f)
    }
}

pub(super) fn fd(raw_id: u32, brs: bool, esi: bool, data: &[u8]) -> Result<Frame, String> {
    let flags = u8::from(brs) | u8::from(esi) << 1;
    Frame::new_fd(raw_id & EFF_MAX_ID, raw_id & CAN_MSG_EXT != 0, flags, data).map_err(|e| e.to_string())
}
