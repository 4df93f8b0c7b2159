//! ASAM MDF 4 (MF4) bus logging: a streaming reader of the CAN frames in it.
//!
//! An MDF 4 file is a 64-byte identification block (`MDF     ` and the
//! version `4.xx`, or `UnFinMF ` for a file its writer did not finish) and
//! blocks that link to each other by file offset: the header block (`HD`,
//! at offset 64) links the data groups (`DG`), each data group its channel
//! groups (`CG`) and its data, each channel group its channels (`CN`). The
//! data of a data group is one stream of records, held in a data block
//! (`DT`), a zlib-compressed one (`DZ`, optionally transposed), or a list of
//! them (`DL`, under an `HL` for compressed lists). The layout here follows
//! the ASAM MDF 4.1 standard and its bus-logging association standard, as
//! asammdf and python-can (which writes through asammdf) write them.
//!
//! # What is read
//!
//! A channel group is read when it has a channel named `CAN_DataFrame`,
//! `CAN_RemoteFrame` or `CAN_ErrorFrame` whose members (composed child
//! channels, or channels of the group) are named `<that>.<field>`:
//!
//! | field | becomes |
//! |---|---|
//! | `ID` | the id (bit 31 also marks a 29-bit id, as some writers store it) |
//! | `IDE` | a 29-bit id (without it: ids above 0x7FF are 29-bit) |
//! | `DLC`, `DataLength` | the length (a classic DLC 9..=15 is kept as [`Frame::len8_dlc`]; a remote frame's length is its DLC) |
//! | `DataBytes` | the data, `DataLength` bytes of it |
//! | `Dir` | [`FrameDir::Rx`] (0, or the text `Rx`) or [`FrameDir::Tx`] (1, `Tx`) |
//! | `EDL`, `BRS`, `ESI` | an FD frame and its flags |
//! | `BusChannel` | [`MdfFrame::channel`]; the [one log reader](crate::read) names bus channel `n` interface `can{n}`, the name python-can gives it |
//!
//! Every field is found by name and read where its `CN` block says (byte
//! offset, bit offset, bit count, data type), never at a fixed offset of one
//! writer's records. Error frames become [`Frame::new_error`] frames with
//! the `ID` field as the class bits and up to 8 data bytes, as python-can
//! writes a SocketCAN error frame. Channel groups of other buses (the
//! source's bus type is not CAN) or without those channels are skipped.
//!
//! Times: each group's time master channel (a float of seconds, or an
//! integer with a linear conversion) plus the header's start time. A start
//! time flagged as local time (what asammdf writes for a naive `datetime`,
//! as python-can gives it) is read in the machine's time zone, as python-can
//! reads it; otherwise it is UTC. Frames of all groups are given in time
//! order (each group's records are; the groups are merged).
//!
//! A sorted data group (no record ids) is read for the records its channel
//! group counts; an unsorted one (record ids) to the end of its data, the
//! records of other channel groups (fixed-length or VLSD) skipped. An
//! unfinished file (`UnFinMF `, a logger that stopped before finishing it)
//! is read to the end of its data, whatever counts its writer left.
//!
//! Not read: variable-length data bytes (`DataBytes` stored as VLSD), MDF
//! 4.3's zstd and LZ4 compression, MDF 3 files: each is refused with an error
//! that says so (in lenient mode the block or group is skipped and counted).
//!
//! # Memory and damage
//!
//! The file is read through [`Read`] + [`Seek`], one block at a time: per
//! data group one window of a `DT` block (256 KiB, less beyond 16 groups),
//! or one decompressed `DZ` block (at most [`MAX_DZ`] bytes; asammdf writes
//! 4 MiB), for at most [`MAX_CAN_GROUPS`] bus-logging data groups. Nothing is
//! allocated from a length field before the bytes it claims have been read,
//! and lengths are capped: a record may be at most [`MAX_RECORD`] bytes, a
//! file at most [`MAX_GROUPS`] data groups and channel groups and
//! [`MAX_CHANNELS`] channels per group, a list at most [`MAX_LIST`] blocks.
//! Every error names the file offset of the block that is wrong.
//!
//! In lenient mode damage is skipped and counted ([`MdfReader::skipped`]): a
//! record whose fields make no frame is dropped; a damaged data block is
//! skipped (reading resumes at the next record boundary of the next block
//! of a sorted group; the rest of an unsorted group's data is dropped); a
//! damaged data group or channel group is dropped with what it links to
//! after it. A file that ends inside a block (a crashed recording, a copy
//! cut short) is not an error in lenient mode: what lies before the end is
//! read and [`MdfReader::end`] says where it stopped. In strict mode (the
//! default) the first damage is an error, and a truncated file an error
//! after the frames before the tear.
//!
//! ```no_run
//! use srx_log::mf4::MdfReader;
//! let file = std::fs::File::open("bus.mf4")?;
//! let mut r = MdfReader::new(std::io::BufReader::new(file), false)?;
//! while let Some(f) = r.next_frame() {
//!     let f = f?;
//!     println!("{} {:?} {:X}", f.t.as_nanos(), f.channel, f.frame.id);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::mcap::FrameDir;
use flate2::{Decompress, FlushDecompress, Status};
use srx_protocol::frame::{CAN_MAX_LEN, CANFD_MAX_LEN, EFF_MAX_ID, Frame, SFF_MAX_ID, Timestamp, is_valid_fd_len};
use std::io::{self, Read, Seek, SeekFrom};

/// The 8 bytes a finished MDF file starts with.
pub const MDF_MAGIC: &[u8; 8] = b"MDF     ";
/// The 8 bytes an unfinished MDF 4 file starts with.
pub const UNFINISHED_MAGIC: &[u8; 8] = b"UnFinMF ";
/// Largest number of data groups, and of channel groups in one data group,
/// followed (more means a loop of links or damage).
pub const MAX_GROUPS: usize = 4096;
/// Largest number of channels followed in one channel group.
pub const MAX_CHANNELS: usize = 4096;
/// Largest number of data blocks in one data list.
pub const MAX_LIST: u64 = 1 << 20;
/// Largest decompressed `DZ` block \[bytes\] (asammdf writes 4 MiB).
pub const MAX_DZ: u64 = 16 << 20;
/// Largest record (record id, data and invalidation bytes) of a
/// bus-logging channel group \[bytes\] (python-can's is 84).
pub const MAX_RECORD: u64 = 4096;
/// Largest number of bus-logging data groups read at once.
pub const MAX_CAN_GROUPS: usize = 256;
/// The window of a `DT` block read at once, per data group \[bytes\]: 256
/// KiB, less when there are more than 16 data groups (4 MiB in all, at
/// least 16 KiB each).
const WINDOW: usize = 256 << 10;
/// The windows of all data groups together \[bytes\].
const WINDOWS: usize = 4 << 20;
/// Block header: id, reserved, length, link count.
const BLOCK_HEADER: u64 = 24;
/// Bytes of a name read (longer names are not those of bus logging).
const MAX_NAME: usize = 128;

/// The interface name the log reader gives MDF bus channel `channel`:
/// `can{channel}` (python-can's name for it), `can0` when the group has no
/// `BusChannel`.
pub fn mdf_iface(channel: Option<u32>) -> String {
    format!("can{}", channel.unwrap_or(0))
}

/// A CAN frame read from an MDF file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MdfFrame {
    /// The header's start time plus the record's time.
    pub t: Timestamp,
    /// The record's `BusChannel`, when its group has one.
    pub channel: Option<u32>,
    /// The frame.
    pub frame: Frame,
    /// The record's `Dir`, when its group has one.
    pub dir: Option<FrameDir>,
    /// File offset \[bytes\] of the data block the record starts in.
    pub block: u64,
    /// Index of the record in its channel group (0-based).
    pub record: u64,
}

/// How a read ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadEnd {
    /// The whole file was read.
    Complete,
    /// The file ends inside (or before) the block at file offset `offset`:
    /// what lies before it was read.
    Truncated {
        /// File offset \[bytes\] of the block the file ends in.
        offset: u64,
        /// Length of the file \[bytes\].
        file_len: u64,
    },
}

/// Errors reading an MDF file; each names the file offset.
#[derive(Debug, thiserror::Error)]
pub enum MdfError {
    /// Reading the file failed.
    #[error("reading MDF at offset {offset}: {source}")]
    Io {
        /// File offset \[bytes\] of the read.
        offset: u64,
        /// What the OS said.
        source: io::Error,
    },
    /// The identification or header block is not that of an MDF 4 file.
    #[error("not an MDF 4 file (offset {offset}): {what}")]
    BadHeader {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A block of the file's structure (data group, channel group, channel,
    /// text, conversion, source) is malformed.
    #[error("malformed MDF block at offset {offset}: {what}")]
    BadBlock {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A data block (DT, DZ, DL, HL) is malformed or cannot be decompressed.
    #[error("damaged MDF data block at offset {offset}: {what}")]
    BadData {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A record whose fields make no frame (skipped in lenient mode).
    #[error("MDF record {record} of the {group} group at offset {cg}, in the data block at offset {block}: {what}")]
    BadRecord {
        /// `CAN_DataFrame`, `CAN_RemoteFrame` or `CAN_ErrorFrame`.
        group: &'static str,
        /// File offset \[bytes\] of its channel group block.
        cg: u64,
        /// File offset \[bytes\] of the data block the record starts in.
        block: u64,
        /// Index of the record in its channel group.
        record: u64,
        /// What is wrong.
        what: String,
    },
    /// Something the standard allows that this reader does not read.
    #[error("MDF block at offset {offset}: {what}")]
    Unsupported {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What it is.
        what: String,
    },
    /// The file ends inside a block (strict mode).
    #[error(
        "the MDF file ends early, inside (or before) the block at offset {offset} (file length {file_len}): what lies before it was read"
    )]
    Truncated {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// Length of the file \[bytes\].
        file_len: u64,
    },
}

fn bad_block(offset: u64, what: impl Into<String>) -> MdfError {
    MdfError::BadBlock {
        offset,
        what: what.into(),
    }
}

fn bad_data(offset: u64, what: impl Into<String>) -> MdfError {
    MdfError::BadData {
        offset,
        what: what.into(),
    }
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

fn u64_at(b: &[u8], i: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[i..i + 8]);
    u64::from_le_bytes(a)
}

fn f64_at(b: &[u8], i: usize) -> f64 {
    f64::from_bits(u64_at(b, i))
}

/// The file, with its length and the position of the last read (to seek
/// only when needed).
struct Src<R> {
    r: R,
    pos: u64,
    len: u64,
}

impl<R: Read + Seek> Src<R> {
    /// Reads up to `buf.len()` bytes at `offset`; the bytes read (fewer at
    /// the end of the file).
    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> Result<usize, MdfError> {
        if self.pos != offset {
            self.r
                .seek(SeekFrom::Start(offset))
                .map_err(|source| MdfError::Io { offset, source })?;
            self.pos = offset;
        }
        let mut n = 0;
        while n < buf.len() {
            match self.r.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(MdfError::Io {
                        offset: offset + n as u64,
                        source,
                    });
                }
            }
        }
        self.pos += n as u64;
        Ok(n)
    }

    /// A block's header at `offset`: its id (`##XX` without the `##`), length
    /// and link count, checked against the file. `want` is the id expected
    /// (`None`: any).
    fn header(&mut self, offset: u64, want: &[&[u8; 2]]) -> Result<Head, MdfError> {
        let (h, torn) = self.header_torn(offset, want)?;
        if torn {
            return Err(MdfError::Truncated {
                offset,
                file_len: self.len,
            });
        }
        Ok(h)
    }

    /// Like [`header`](Self::header), for a block the file may end inside:
    /// true when it does.
    fn header_torn(&mut self, offset: u64, want: &[&[u8; 2]]) -> Result<(Head, bool), MdfError> {
        if offset < 64 {
            return Err(bad_block(offset, "a link points into the identification block"));
        }
        if offset.saturating_add(BLOCK_HEADER) > self.len {
            return Err(MdfError::Truncated {
                offset,
                file_len: self.len,
            });
        }
        let mut h = [0u8; BLOCK_HEADER as usize];
        let n = self.read_at(offset, &mut h)?;
        if n < h.len() {
            return Err(MdfError::Truncated {
                offset,
                file_len: self.len,
            });
        }
        if &h[..2] != b"##" {
            return Err(bad_block(offset, "no block id (##..) where a link points"));
        }
        let id = [h[2], h[3]];
        if !want.is_empty() && !want.iter().any(|w| **w == id) {
            let names: Vec<String> = want
                .iter()
                .map(|w| String::from_utf8_lossy(&w[..]).into_owned())
                .collect();
            return Err(bad_block(
                offset,
                format!(
                    "a {} block where a {} block should be",
                    String::from_utf8_lossy(&id).escape_debug(),
                    names.join(" or ")
                ),
            ));
        }
        let len = u64_at(&h, 8);
        let links = u64_at(&h, 16);
        if len < BLOCK_HEADER {
            return Err(bad_block(
                offset,
                format!("block length {len} is shorter than a block header"),
            ));
        }
        if links > (len.saturating_sub(BLOCK_HEADER)) / 8 {
            return Err(bad_block(
                offset,
                format!("{links} links do not fit the block's length {len}: damaged length or link count"),
            ));
        }
        // The links must be in the file; the data may be torn.
        if offset.saturating_add(BLOCK_HEADER + 8 * links) > self.len {
            return Err(MdfError::Truncated {
                offset,
                file_len: self.len,
            });
        }
        let torn = offset.saturating_add(len) > self.len;
        Ok((Head { offset, id, len, links }, torn))
    }

    /// Link `i` of the block `h` (0 when it has fewer links).
    fn link(&mut self, h: &Head, i: u64) -> Result<u64, MdfError> {
        if i >= h.links {
            return Ok(0);
        }
        let mut b = [0u8; 8];
        let at = h.offset + BLOCK_HEADER + 8 * i;
        if self.read_at(at, &mut b)? < 8 {
            return Err(MdfError::Truncated {
                offset: h.offset,
                file_len: self.len,
            });
        }
        Ok(u64::from_le_bytes(b))
    }

    /// The first links of `h` (up to `N`; missing ones are 0).
    fn links<const N: usize>(&mut self, h: &Head) -> Result<[u64; N], MdfError> {
        let mut out = [0u64; N];
        let n = (h.links.min(N as u64)) as usize;
        let mut b = [0u8; 8 * 16];
        let b = &mut b[..8 * n];
        if self.read_at(h.offset + BLOCK_HEADER, b)? < b.len() {
            return Err(MdfError::Truncated {
                offset: h.offset,
                file_len: self.len,
            });
        }
        for (i, v) in out.iter_mut().take(n).enumerate() {
            *v = u64_at(b, 8 * i);
        }
        Ok(out)
    }

    /// The data section of `h` (after its links), its first `buf.len()`
    /// bytes, zero-padded; errors when the section is shorter than `need`.
    fn data(&mut self, h: &Head, buf: &mut [u8], need: usize) -> Result<(), MdfError> {
        let start = BLOCK_HEADER + 8 * h.links;
        let have = h.len - start;
        if have < need as u64 {
            return Err(bad_block(
                h.offset,
                format!(
                    "the {} block's data is {have} bytes, fewer than the {need} it has",
                    String::from_utf8_lossy(&h.id)
                ),
            ));
        }
        let k = (have.min(buf.len() as u64)) as usize;
        buf.fill(0);
        if self.read_at(h.offset + start, &mut buf[..k])? < k {
            return Err(MdfError::Truncated {
                offset: h.offset,
                file_len: self.len,
            });
        }
        Ok(())
    }

    /// The text of the `TX` block at `offset` (0: none), at most [`MAX_NAME`] bytes.
    fn text(&mut self, offset: u64) -> Result<String, MdfError> {
        if offset == 0 {
            return Ok(String::new());
        }
        let h = self.header(offset, &[b"TX", b"MD"])?;
        let mut b = [0u8; MAX_NAME];
        self.data(&h, &mut b, 0)?;
        let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
        Ok(String::from_utf8_lossy(&b[..end]).trim().to_owned())
    }
}

/// A block header.
#[derive(Clone, Copy, Debug)]
struct Head {
    offset: u64,
    id: [u8; 2],
    len: u64,
    links: u64,
}

/// The kinds of bus-logging channel groups read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Data,
    Remote,
    Error,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Data => "CAN_DataFrame",
            Kind::Remote => "CAN_RemoteFrame",
            Kind::Error => "CAN_ErrorFrame",
        }
    }

    fn from_name(s: &str) -> Option<Kind> {
        match s {
            "CAN_DataFrame" => Some(Kind::Data),
            "CAN_RemoteFrame" => Some(Kind::Remote),
            "CAN_ErrorFrame" => Some(Kind::Error),
            _ => None,
        }
    }
}

/// The member channels read, `<kind>.<field>`.
const FIELDS: [&str; 10] = [
    "ID",
    "IDE",
    "DLC",
    "DataLength",
    "DataBytes",
    "Dir",
    "EDL",
    "BRS",
    "ESI",
    "BusChannel",
];

/// Where a channel's value lies in a record (offsets after the record id).
#[derive(Clone, Copy, Debug)]
struct Field {
    byte: u32,
    bit: u8,
    bits: u32,
    dtype: u8,
}

const DT_UINT_LE: u8 = 0;
const DT_UINT_BE: u8 = 1;
const DT_INT_LE: u8 = 2;
const DT_INT_BE: u8 = 3;
const DT_FLOAT_LE: u8 = 4;
const DT_FLOAT_BE: u8 = 5;
const DT_STRING_LATIN1: u8 = 6;
const DT_STRING_UTF8: u8 = 7;
const DT_BYTES: u8 = 10;

impl Field {
    /// Bytes the field spans from `byte`.
    fn span(&self) -> u64 {
        (u64::from(self.bit) + u64::from(self.bits)).div_ceil(8)
    }

    /// The field as an unsigned integer (the raw bits of an integer field;
    /// the first bytes, little-endian, of a text or byte field).
    #[inline(always)]
    fn uint(&self, rec: &[u8]) -> u64 {
        if self.bits == 0 {
            return 0;
        }
        let b = self.byte as usize;
        match (self.dtype, self.bit, self.bits) {
            (DT_UINT_LE | DT_INT_LE, 0, 8) => u64::from(rec[b]),
            (DT_UINT_LE | DT_INT_LE, 0, 32) => u64::from(u32_at(rec, b)),
            (DT_UINT_LE | DT_INT_LE, 0, 16) => u64::from(u16_at(rec, b)),
            (DT_UINT_BE | DT_INT_BE, _, _) => {
                let n = self.span().min(8) as usize;
                let mut v = 0u64;
                for &c in &rec[b..b + n] {
                    v = v << 8 | u64::from(c);
                }
                let shift = (8 * n as u32).saturating_sub(u32::from(self.bit) + self.bits.min(64));
                (v >> shift) & mask(self.bits)
            }
            _ => {
                let n = self.span().min(8) as usize;
                let mut a = [0u8; 8];
                a[..n].copy_from_slice(&rec[b..b + n]);
                let v = u64::from_le_bytes(a);
                if matches!(self.dtype, DT_UINT_LE | DT_INT_LE) {
                    (v >> self.bit) & mask(self.bits)
                } else {
                    v
                }
            }
        }
    }

    /// The field as a number (a float field, or an integer one, signed
    /// where its type is).
    fn number(&self, rec: &[u8]) -> f64 {
        let b = self.byte as usize;
        match (self.dtype, self.bits) {
            (DT_FLOAT_LE, 64) => f64_at(rec, b),
            (DT_FLOAT_LE, 32) => f64::from(f32::from_bits(u32_at(rec, b))),
            (DT_FLOAT_BE, 64) => f64::from_bits(u64::from_be_bytes(rec[b..b + 8].try_into().unwrap_or([0; 8]))),
            (DT_FLOAT_BE, 32) => f64::from(f32::from_bits(u32::from_be_bytes(
                rec[b..b + 4].try_into().unwrap_or([0; 4]),
            ))),
            (DT_INT_LE | DT_INT_BE, n) if n > 0 && n < 64 => {
                let v = self.uint(rec);
                let sign = 1u64 << (n - 1);
                ((v ^ sign).wrapping_sub(sign)) as i64 as f64
            }
            (DT_INT_LE | DT_INT_BE, _) => self.uint(rec) as i64 as f64,
            _ => self.uint(rec) as f64,
        }
    }
}

fn mask(bits: u32) -> u64 {
    if bits >= 64 { u64::MAX } else { (1u64 << bits) - 1 }
}

/// How a time master channel's raw value becomes seconds: `a + b * raw`.
#[derive(Clone, Copy, Debug)]
struct Time {
    field: Field,
    a: f64,
    b: f64,
}

/// A bus-logging channel group, resolved to fields.
#[derive(Clone, Debug)]
struct CanGroup {
    kind: Kind,
    /// File offset of the CG block.
    cg: u64,
    record_id: u64,
    /// Data plus invalidation bytes of a record (after the record id).
    rec_len: u64,
    cycles: u64,
    time: Time,
    id: Field,
    ide: Option<Field>,
    dlc: Option<Field>,
    data_length: Option<Field>,
    /// Byte offset and length of the data bytes.
    data: Option<(u32, u32)>,
    dir: Option<Field>,
    edl: Option<Field>,
    brs: Option<Field>,
    esi: Option<Field>,
    bus: Option<Field>,
    /// Records read so far.
    read: u64,
}

/// Record layouts of the other channel groups of an unsorted data group.
#[derive(Clone, Copy, Debug)]
enum Other {
    /// Fixed-length records of this many bytes (after the record id).
    Fixed(u64),
    /// Variable-length signal data: a u32 length and that many bytes.
    Vlsd,
}

/// A channel group: read, or only its record layout known.
enum Cg {
    /// A bus-logging group.
    Can(Box<CanGroup>),
    /// Another group: its record id and layout.
    Other(u64, Other),
}

/// Where the data blocks of a data group come from.
#[derive(Clone, Copy, Debug)]
enum List {
    /// One block, not yet opened.
    One(u64),
    /// Entry `i` of the `DL` block `dl` (`count` entries; `equal`: the
    /// equal length of its blocks, else 0).
    Dl {
        dl: Head,
        count: u64,
        i: u64,
        equal: u64,
        lists: usize,
    },
    Done,
}

/// The data block being read.
#[derive(Clone, Copy, Debug)]
enum Cur {
    None,
    /// A `DT` block: file offset of the next byte, bytes left (of those in
    /// the file), whether the file ends inside the block.
    Dt {
        at: u64,
        left: u64,
        torn: bool,
    },
    /// A decompressed `DZ` block in `zbuf`, from `zpos`.
    Dz,
}

/// The stream of records of one data group.
struct Stream {
    list: List,
    cur: Cur,
    /// File offset of the current block.
    block: u64,
    buf: Vec<u8>,
    pos: usize,
    end: usize,
    zbuf: Vec<u8>,
    tbuf: Vec<u8>,
    zpos: usize,
    /// Bytes of the stream consumed before `buf[0]`.
    base: u64,
    /// Lenient: the damage a [`Fill::Gap`] skipped, for the caller to count.
    damage: Option<MdfError>,
    /// Lenient: after a gap, find the next record boundary first.
    resync: bool,
    /// The size of `buf` once allocated.
    window: usize,
    /// Lenient: a damaged block was skipped (its records are missing).
    lost: bool,
}

/// What [`Stream::fill`] found.
enum Fill {
    Ready,
    /// The stream ended (with fewer bytes than asked).
    End,
    /// A damaged block was skipped (lenient): the buffer was emptied.
    Gap,
}

/// One data group being read.
struct Dg {
    offset: u64,
    rec_id_size: u8,
    groups: Vec<CanGroup>,
    others: Vec<(u64, Other)>,
    stream: Stream,
    peek: Option<MdfFrame>,
    done: bool,
}

/// A streaming reader of the CAN frames of an MDF 4 file (see the
/// [module docs](self)).
pub struct MdfReader<R: Read + Seek> {
    src: Src<R>,
    lenient: bool,
    start_ns: i128,
    version: u16,
    dgs: Vec<Dg>,
    /// The data group whose peeked frame was given last.
    taken: Option<usize>,
    inflate: Decompress,
    skipped: u64,
    last_skip: Option<String>,
    end_state: Option<ReadEnd>,
    done: bool,
    unfinished: bool,
}

impl<R: Read + Seek> std::fmt::Debug for MdfReader<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MdfReader")
            .field("version", &self.version)
            .field("groups", &self.dgs.iter().map(|d| d.groups.len()).sum::<usize>())
            .finish_non_exhaustive()
    }
}

/// The UTC offset \[s\] of this machine's time zone at the local wall time
/// `local` \[s since 1970 as if UTC\] (two rounds of `localtime_r`, which
/// gives the offset at a UTC time).
fn local_offset(local: i64) -> i64 {
    let at = |t: i64| -> i64 {
        let tt = t as libc::time_t;
        // SAFETY: an all-zero `tm` is a valid value for localtime_r to overwrite.
        let mut tm: libc::tm = unsafe { std::mem::zeroed() };
        // SAFETY: valid pointers to a time_t and a tm, both live for the call.
        let r = unsafe { libc::localtime_r(&tt, &mut tm) };
        if r.is_null() { 0 } else { tm.tm_gmtoff as i64 }
    };
    let first = at(local);
    at(local - first)
}

impl<R: Read + Seek> MdfReader<R> {
    /// Reads the file's structure from `src` (its first byte is the file's
    /// first byte); `lenient` skips damage (see the [module docs](self)).
    pub fn new(mut r: R, lenient: bool) -> Result<Self, MdfError> {
        let len = r
            .seek(SeekFrom::End(0))
            .map_err(|source| MdfError::Io { offset: 0, source })?;
        let mut src = Src { r, pos: len, len };
        let mut id = [0u8; 64];
        let n = src.read_at(0, &mut id)?;
        if n < 64 {
            return Err(MdfError::BadHeader {
                offset: 0,
                what: format!("the file is {n} bytes long, shorter than the 64-byte identification block"),
            });
        }
        let unfinished = &id[..8] == UNFINISHED_MAGIC;
        if &id[..8] != MDF_MAGIC && !unfinished {
            return Err(MdfError::BadHeader {
                offset: 0,
                what: "it does not start with \"MDF     \"".to_owned(),
            });
        }
        // Quoted: a damaged identification block holds any bytes.
        let version_text = crate::quote::quote(String::from_utf8_lossy(&id[8..16]).trim());
        let version = u16_at(&id, 28);
        if !(400..500).contains(&version) {
            return Err(MdfError::BadHeader {
                offset: 0,
                what: format!(
                    "MDF version {version_text} ({version}): only MDF 4 is read; convert it with asammdf (MDF(path).convert(\"4.10\").save(...))"
                ),
            });
        }
        let hd = src.header(64, &[b"HD"]).map_err(|e| match e {
            MdfError::BadBlock { offset, what } => MdfError::BadHeader { offset, what },
            e => e,
        })?;
        let [dg_first] = src.links::<1>(&hd)?;
        let mut d = [0u8; 16];
        src.data(&hd, &mut d, 16)?;
        let abs = u64_at(&d, 0);
        // The time zone and DST offsets (bytes 8..12) only describe where the
        // recording was made: the time itself is UTC unless flagged local.
        let flags = d[12];
        let mut start_ns = i128::from(abs);
        if flags & 1 != 0 {
            // Local time: as python-can reads it, in this machine's zone.
            let secs = (abs / 1_000_000_000) as i64;
            start_ns -= i128::from(local_offset(secs)) * 1_000_000_000;
        }
        let mut me = MdfReader {
            src,
            lenient,
            start_ns,
            version,
            dgs: Vec::new(),
            taken: None,
            inflate: Decompress::new(true),
            skipped: 0,
            last_skip: None,
            end_state: None,
            done: false,
            unfinished,
        };
        me.read_groups(dg_first)?;
        let window = (WINDOWS / me.dgs.len().max(1)).clamp(16 << 10, WINDOW);
        for d in &mut me.dgs {
            d.stream.window = window;
        }
        Ok(me)
    }

    /// The version number of the file (`410` for 4.10).
    pub fn version(&self) -> u16 {
        self.version
    }

    /// The bus-logging channel groups found: (name, file offset of its CG
    /// block, records it says it has).
    pub fn groups(&self) -> Vec<(&'static str, u64, u64)> {
        self.dgs
            .iter()
            .flat_map(|d| d.groups.iter().map(|g| (g.kind.name(), g.cg, g.cycles)))
            .collect()
    }

    /// Damaged records, blocks and groups skipped so far (lenient mode).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// What the last skip was (lenient mode).
    pub fn last_skipped(&self) -> Option<&str> {
        self.last_skip.as_deref()
    }

    /// How the read ended, once [`next_frame`](Self::next_frame) has returned `None`.
    pub fn end(&self) -> Option<ReadEnd> {
        self.end_state
    }

    fn note_skip(&mut self, e: &MdfError) {
        self.skipped += 1;
        self.last_skip = Some(e.to_string());
    }

    /// Lenient handling of an error found while reading the structure:
    /// a truncation is remembered, anything else counted.
    fn absorb(&mut self, e: MdfError) -> Result<(), MdfError> {
        if !self.lenient {
            return Err(e);
        }
        match e {
            MdfError::Truncated { offset, file_len } => {
                if self.end_state.is_none() {
                    self.end_state = Some(ReadEnd::Truncated { offset, file_len });
                }
                Ok(())
            }
            MdfError::Io { .. } => Err(e),
            e => {
                self.note_skip(&e);
                Ok(())
            }
        }
    }

    /// Walks the data groups from `first`.
    fn read_groups(&mut self, first: u64) -> Result<(), MdfError> {
        let mut at = first;
        let mut n = 0;
        while at != 0 {
            n += 1;
            if n > MAX_GROUPS {
                let e = bad_block(at, format!("more than {MAX_GROUPS} data groups: a loop of links?"));
                return self.absorb(e);
            }
            match self.read_dg(at) {
                Ok((next, dg)) => {
                    if let Some(dg) = dg {
                        if self.dgs.len() == MAX_CAN_GROUPS {
                            return self.absorb(MdfError::Unsupported {
                                offset: at,
                                what: format!("more than {MAX_CAN_GROUPS} data groups of bus logging"),
                            });
                        }
                        self.dgs.push(dg);
                    }
                    at = next;
                }
                Err(e) => return self.absorb(e),
            }
        }
        Ok(())
    }

    /// The data group at `at`: its next link, and what of it is read (none
    /// when it has no bus-logging channel group).
    fn read_dg(&mut self, at: u64) -> Result<(u64, Option<Dg>), MdfError> {
        let h = self.src.header(at, &[b"DG"])?;
        let [next, cg_first, data] = self.src.links::<3>(&h)?;
        let mut d = [0u8; 1];
        self.src.data(&h, &mut d, 1)?;
        let rec_id_size = d[0];
        if !matches!(rec_id_size, 0 | 1 | 2 | 4 | 8) {
            return Err(bad_block(at, format!("record id size {rec_id_size} (0, 1, 2, 4 or 8)")));
        }
        let mut groups = Vec::new();
        let mut others = Vec::new();
        let mut cg_at = cg_first;
        let mut n = 0;
        while cg_at != 0 {
            n += 1;
            if n > MAX_GROUPS {
                return Err(bad_block(
                    cg_at,
                    format!("more than {MAX_GROUPS} channel groups: a loop of links?"),
                ));
            }
            let (next_cg, g) = self.read_cg(cg_at)?;
            match g {
                Cg::Can(g) => groups.push(*g),
                Cg::Other(rid, o) => others.push((rid, o)),
            }
            cg_at = next_cg;
        }
        if rec_id_size == 0 && groups.len() + others.len() > 1 {
            return Err(bad_block(
                at,
                "a data group without record ids has more than one channel group",
            ));
        }
        if groups.is_empty() {
            return Ok((next, None));
        }
        if let Some(g) = groups.iter().find(|g| g.rec_len + u64::from(rec_id_size) > MAX_RECORD) {
            return Err(bad_block(
                g.cg,
                format!("records of {} bytes exceed the {MAX_RECORD}-byte cap", g.rec_len),
            ));
        }
        let list = if data == 0 { List::Done } else { List::One(data) };
        Ok((
            next,
            Some(Dg {
                offset: at,
                rec_id_size,
                groups,
                others,
                stream: Stream {
                    list,
                    cur: Cur::None,
                    block: data,
                    buf: Vec::new(),
                    pos: 0,
                    end: 0,
                    zbuf: Vec::new(),
                    tbuf: Vec::new(),
                    zpos: 0,
                    base: 0,
                    damage: None,
                    resync: false,
                    window: WINDOW,
                    lost: false,
                },
                peek: None,
                done: false,
            }),
        ))
    }

    /// The channel group at `at`: its next link and either the bus-logging
    /// group it is or the record layout of another group.
    fn read_cg(&mut self, at: u64) -> Result<(u64, Cg), MdfError> {
        let h = self.src.header(at, &[b"CG"])?;
        let [next, cn_first, _acq_name, acq_source] = self.src.links::<4>(&h)?;
        let mut d = [0u8; 32];
        self.src.data(&h, &mut d, 32)?;
        let record_id = u64_at(&d, 0);
        let cycles = u64_at(&d, 8);
        let flags = u16_at(&d, 16);
        let data_bytes = u64::from(u32_at(&d, 24));
        let inval_bytes = u64::from(u32_at(&d, 28));
        if flags & 1 != 0 {
            return Ok((next, Cg::Other(record_id, Other::Vlsd)));
        }
        let rec_len = data_bytes + inval_bytes;
        let other = Cg::Other(record_id, Other::Fixed(rec_len));
        // Another bus than CAN: not read.
        if acq_source != 0 {
            let sh = self.src.header(acq_source, &[b"SI"])?;
            let mut s = [0u8; 3];
            self.src.data(&sh, &mut s, 3)?;
            if s[1] > 2 {
                return Ok((next, other));
            }
        }
        // The channels, one level of composition deep (a structure's members).
        // Per kind, the channel of each field name (the first of that name).
        let mut fields: [[Option<(Field, u8, u64)>; FIELDS.len()]; 3] = [[None; FIELDS.len()]; 3];
        let mut kind = None;
        let mut master = None;
        let mut stack = vec![(cn_first, 0u8)];
        let mut n = 0;
        while let Some((cn_at, depth)) = stack.pop() {
            let mut a = cn_at;
            while a != 0 {
                n += 1;
                if n > MAX_CHANNELS {
                    return Err(bad_block(
                        a,
                        format!("more than {MAX_CHANNELS} channels in a group: a loop of links?"),
                    ));
                }
                let ch = self.src.header(a, &[b"CN"])?;
                let [cn_next, composition, tx_name, _si, cc] = self.src.links::<5>(&ch)?;
                let mut c = [0u8; 16];
                self.src.data(&ch, &mut c, 16)?;
                let cn_type = c[0];
                let sync = c[1];
                let f = Field {
                    dtype: c[2],
                    bit: c[3] & 7,
                    byte: u32_at(&c, 4),
                    bits: u32_at(&c, 8),
                };
                let name = self.src.text(tx_name)?;
                if (cn_type == 2 || cn_type == 3) && sync == 1 && master.is_none() {
                    master = Some((a, f, cn_type, cc));
                } else if let Some(k) = Kind::from_name(&name) {
                    kind = Some(k);
                } else if let Some((k, field)) = name.split_once('.')
                    && let Some(k) = Kind::from_name(k)
                    && let Some(i) = FIELDS.iter().position(|x| *x == field)
                {
                    fields[k as usize][i].get_or_insert((f, cn_type, a));
                }
                if composition != 0 && depth < 2 {
                    let comp = self.src.header(composition, &[])?;
                    if comp.id == *b"CN" {
                        stack.push((composition, depth + 1));
                    }
                }
                a = cn_next;
            }
        }
        let Some(kind) = kind else {
            return Ok((next, other));
        };
        let prefix = format!("{}.", kind.name());
        let get = |field: &str| {
            FIELDS
                .iter()
                .position(|x| *x == field)
                .and_then(|i| fields[kind as usize][i])
        };
        let check = |(f, _, cn): (Field, u8, u64), what: &str| -> Result<Field, MdfError> {
            if u64::from(f.byte) + f.span() > data_bytes {
                return Err(bad_block(
                    cn,
                    format!(
                        "{}.{what} at byte {} ({} bits) lies outside the {data_bytes}-byte record",
                        kind.name(),
                        f.byte,
                        f.bits
                    ),
                ));
            }
            if f.dtype > DT_BYTES {
                return Err(MdfError::Unsupported {
                    offset: cn,
                    what: format!(
                        "{}.{what} has data type {}, not a number, text or bytes",
                        kind.name(),
                        f.dtype
                    ),
                });
            }
            Ok(f)
        };
        let int = |x: Option<(Field, u8, u64)>, what: &str| -> Result<Option<Field>, MdfError> {
            match x {
                None => Ok(None),
                Some(v) => {
                    let f = check(v, what)?;
                    let int = matches!(f.dtype, DT_UINT_LE | DT_UINT_BE | DT_INT_LE | DT_INT_BE) && f.bits <= 64;
                    let text = matches!(f.dtype, DT_STRING_LATIN1 | DT_STRING_UTF8);
                    if !int && !text {
                        return Err(bad_block(
                            v.2,
                            format!("{}.{what} is not an integer of at most 64 bits", kind.name()),
                        ));
                    }
                    Ok(Some(f))
                }
            }
        };
        let Some(id) = get("ID") else {
            return Err(bad_block(
                at,
                format!("the {} group has no {}ID channel", kind.name(), prefix),
            ));
        };
        let id = int(Some(id), "ID")?.unwrap_or(Field {
            byte: 0,
            bit: 0,
            bits: 0,
            dtype: 0,
        });
        let data = match get("DataBytes") {
            None => None,
            Some((f, t, cn)) => {
                if t == 1 {
                    return Err(MdfError::Unsupported {
                        offset: cn,
                        what: format!(
                            "{}.DataBytes is stored as variable-length signal data (VLSD), which this reader does not read",
                            kind.name()
                        ),
                    });
                }
                let f = check((f, t, cn), "DataBytes")?;
                if f.bit != 0 || f.bits % 8 != 0 {
                    return Err(bad_block(
                        cn,
                        format!("{}.DataBytes does not start and end on a byte", kind.name()),
                    ));
                }
                Some((f.byte, (f.bits / 8).min(CANFD_MAX_LEN as u32)))
            }
        };
        let Some((m_at, mf, m_type, cc)) = master else {
            return Err(bad_block(
                at,
                format!("the {} group has no time master channel", kind.name()),
            ));
        };
        if m_type == 3 {
            return Err(MdfError::Unsupported {
                offset: m_at,
                what: "a virtual time master channel (times from the record index)".to_owned(),
            });
        }
        let mf = check((mf, 0, m_at), "time")?;
        if !(mf.dtype <= DT_FLOAT_BE && mf.bits <= 64 && mf.bits > 0)
            || (mf.dtype >= DT_FLOAT_LE && mf.bits != 32 && mf.bits != 64)
        {
            return Err(bad_block(m_at, "the time master channel is not a number"));
        }
        let (a, b) = self.conversion(cc)?;
        let g = CanGroup {
            kind,
            cg: at,
            record_id,
            rec_len,
            cycles,
            time: Time { field: mf, a, b },
            id,
            ide: int(get("IDE"), "IDE")?,
            dlc: int(get("DLC"), "DLC")?,
            data_length: int(get("DataLength"), "DataLength")?,
            data,
            dir: int(get("Dir"), "Dir")?,
            edl: int(get("EDL"), "EDL")?,
            brs: int(get("BRS"), "BRS")?,
            esi: int(get("ESI"), "ESI")?,
            bus: int(get("BusChannel"), "BusChannel")?,
            read: 0,
        };
        Ok((next, Cg::Can(Box::new(g))))
    }

    /// The linear conversion `(a, b)` (`a + b * raw`) of the `CC` block at
    /// `at` (0: none, the identity).
    fn conversion(&mut self, at: u64) -> Result<(f64, f64), MdfError> {
        if at == 0 {
            return Ok((0.0, 1.0));
        }
        let h = self.src.header(at, &[b"CC"])?;
        let mut d = [0u8; 40];
        self.src.data(&h, &mut d, 24)?;
        match d[0] {
            0 => Ok((0.0, 1.0)),
            1 => {
                if u16_at(&d, 6) < 2 {
                    return Err(bad_block(at, "a linear conversion with fewer than 2 values"));
                }
                self.src.data(&h, &mut d, 40)?;
                Ok((f64_at(&d, 24), f64_at(&d, 32)))
            }
            t => Err(MdfError::Unsupported {
                offset: at,
                what: format!("the time channel's conversion is of type {t}; only linear ones (1) are read"),
            }),
        }
    }

    /// The next frame, in time order; `None` at the end (then see
    /// [`end`](Self::end)). After an error the reader yields `None`.
    pub fn next_frame(&mut self) -> Option<Result<MdfFrame, MdfError>> {
        if self.done {
            return None;
        }
        // Refill what was taken (or, at the start, every group).
        let (from, to) = match self.taken.take() {
            Some(i) => (i, i + 1),
            None => (0, self.dgs.len()),
        };
        for i in from..to {
            if let Err(e) = self.advance(i) {
                self.done = true;
                return Some(Err(e));
            }
        }
        let mut best: Option<(usize, Timestamp)> = None;
        for (i, d) in self.dgs.iter().enumerate() {
            if let Some(f) = &d.peek
                && best.is_none_or(|(_, t)| f.t < t)
            {
                best = Some((i, f.t));
            }
        }
        match best {
            Some((i, _)) => {
                self.taken = Some(i);
                self.dgs[i].peek.take().map(Ok)
            }
            None => {
                self.done = true;
                match self.end_state {
                    Some(ReadEnd::Truncated { offset, file_len }) if !self.lenient => {
                        Some(Err(MdfError::Truncated { offset, file_len }))
                    }
                    Some(_) => None,
                    None => {
                        self.end_state = Some(ReadEnd::Complete);
                        None
                    }
                }
            }
        }
    }

    /// Fills data group `i`'s peeked frame (none at its end), skipping
    /// damage in lenient mode.
    fn advance(&mut self, i: usize) -> Result<(), MdfError> {
        loop {
            if self.dgs[i].done || self.dgs[i].peek.is_some() {
                return Ok(());
            }
            match self.step(i) {
                Ok(()) => {}
                Err(MdfError::Truncated { offset, file_len }) => {
                    // The other groups are read on; the truncation is
                    // reported at the end (an error in strict mode).
                    self.dgs[i].done = true;
                    if self.end_state.is_none() {
                        self.end_state = Some(ReadEnd::Truncated { offset, file_len });
                    }
                }
                Err(e @ MdfError::BadRecord { .. }) if self.lenient => self.note_skip(&e),
                Err(e @ (MdfError::BadData { .. } | MdfError::Unsupported { .. })) if self.lenient => {
                    self.note_skip(&e);
                    // An unsorted group cannot find its next record.
                    let d = &mut self.dgs[i];
                    if d.rec_id_size != 0 {
                        d.done = true;
                    }
                }
                Err(e) => {
                    self.dgs[i].done = true;
                    return Err(e);
                }
            }
        }
    }

    /// Reads one record of data group `i`: a frame into its `peek`, a
    /// record of another group skipped, or the end (`done`).
    fn step(&mut self, i: usize) -> Result<(), MdfError> {
        let ids = usize::from(self.dgs[i].rec_id_size);
        let lenient = self.lenient;
        let unfinished = self.unfinished;
        let d = &mut self.dgs[i];
        let (src, inflate) = (&mut self.src, &mut self.inflate);
        // What a fill or skip found: go on, or return (a gap, the end).
        macro_rules! got {
            ($e:expr) => {
                match $e? {
                    Fill::Ready => {}
                    Fill::Gap => return Self::gap(d),
                    Fill::End => return Self::stream_end(d, ids),
                }
            };
        }
        // A sorted group ends after its records.
        if ids == 0 {
            let g = &d.groups[0];
            if g.read >= g.cycles && !unfinished {
                d.done = true;
                return Ok(());
            }
        }
        if d.stream.resync {
            // After a skipped block: on to the next record boundary.
            got!(d.stream.fill(src, inflate, 1, lenient));
            let rec = d.groups[0].rec_len.max(1);
            let at = d.stream.base + d.stream.pos as u64;
            d.stream.resync = false;
            d.groups[0].read = at.div_ceil(rec);
            let skip = (rec - at % rec) % rec;
            got!(d.stream.skip(src, inflate, skip, lenient));
            return Ok(());
        }
        got!(d.stream.fill(src, inflate, ids.max(1), lenient));
        let (gi, need) = if ids == 0 {
            (0, d.groups[0].rec_len)
        } else {
            let b = &d.stream.buf[d.stream.pos..d.stream.pos + ids];
            let mut a = [0u8; 8];
            a[..ids].copy_from_slice(b);
            let rid = u64::from_le_bytes(a);
            match d.groups.iter().position(|g| g.record_id == rid) {
                Some(gi) => (gi, ids as u64 + d.groups[gi].rec_len),
                None => match d.others.iter().find(|(r, _)| *r == rid).map(|(_, o)| *o) {
                    Some(Other::Fixed(n)) => {
                        got!(d.stream.skip(src, inflate, ids as u64 + n, lenient));
                        return Ok(());
                    }
                    Some(Other::Vlsd) => {
                        got!(d.stream.fill(src, inflate, ids + 4, lenient));
                        let n = u64::from(u32_at(&d.stream.buf, d.stream.pos + ids));
                        got!(d.stream.skip(src, inflate, ids as u64 + 4 + n, lenient));
                        return Ok(());
                    }
                    None => {
                        return Err(bad_data(
                            d.stream.block,
                            format!(
                                "record id {rid} at offset {} of the data group at offset {}'s data is that of no channel group",
                                d.stream.base + d.stream.pos as u64,
                                d.offset
                            ),
                        ));
                    }
                },
            }
        };
        got!(d.stream.fill(src, inflate, need as usize, lenient));
        let block = d.stream.block;
        let rec = &d.stream.buf[d.stream.pos + ids..d.stream.pos + need as usize];
        d.stream.pos += need as usize;
        let g = &mut d.groups[gi];
        let record = g.read;
        g.read += 1;
        let raw_t = g.time.field.number(rec);
        let secs = g.time.a + g.time.b * raw_t;
        let t_ns = self.start_ns.saturating_add((secs * 1e9).round() as i128);
        let t = Timestamp(t_ns.clamp(0, i128::from(u64::MAX)) as u64);
        match parse_record(g, rec) {
            Ok((frame, channel, dir)) => {
                d.peek = Some(MdfFrame {
                    t,
                    channel,
                    frame,
                    dir,
                    block,
                    record,
                });
                Ok(())
            }
            Err(what) => Err(MdfError::BadRecord {
                group: g.kind.name(),
                cg: g.cg,
                block,
                record,
                what,
            }),
        }
    }

    /// A damaged block was skipped (lenient): the damage, to be counted; a
    /// sorted group looks for its next record boundary next.
    fn gap(d: &mut Dg) -> Result<(), MdfError> {
        if d.rec_id_size == 0 {
            d.stream.resync = true;
        }
        Err(d
            .stream
            .damage
            .take()
            .unwrap_or_else(|| bad_data(d.stream.block, "damaged data block skipped")))
    }

    /// The data stream of `d` ended: done, or an error when a sorted group
    /// has fewer records than its channel group says.
    fn stream_end(d: &mut Dg, ids: usize) -> Result<(), MdfError> {
        d.done = true;
        let left = d.stream.end - d.stream.pos;
        if ids == 0 {
            let g = &d.groups[0];
            if g.read < g.cycles && !d.stream.lost {
                return Err(bad_data(
                    d.stream.block,
                    format!(
                        "the data of the {} group at offset {} ends after {} of its {} records{}",
                        g.kind.name(),
                        g.cg,
                        g.read,
                        g.cycles,
                        if left > 0 {
                            format!(" and {left} bytes of a torn one")
                        } else {
                            String::new()
                        }
                    ),
                ));
            }
        } else if left > 0 && d.stream.buf[d.stream.pos..d.stream.end].iter().any(|&b| b != 0) {
            return Err(bad_data(
                d.stream.block,
                format!("the data of the data group at offset {} ends inside a record", d.offset),
            ));
        }
        Ok(())
    }
}

/// The frame, bus channel and direction of record `rec` of group `g`.
#[inline]
fn parse_record(g: &CanGroup, rec: &[u8]) -> Result<(Frame, Option<u32>, Option<FrameDir>), String> {
    let raw_id = g.id.uint(rec);
    let id = (raw_id as u32) & EFF_MAX_ID;
    let ext = match g.ide {
        Some(f) => f.uint(rec) != 0,
        None => raw_id & 0x8000_0000 != 0 || id > SFF_MAX_ID,
    } || raw_id & 0x8000_0000 != 0;
    let dlc = g.dlc.map(|f| f.uint(rec));
    let data_length = g.data_length.map(|f| f.uint(rec));
    let edl = g.edl.is_some_and(|f| f.uint(rec) != 0);
    let channel = g.bus.map(|f| f.uint(rec).min(u64::from(u32::MAX)) as u32);
    let dir = g.dir.map(|f| {
        let v = f.uint(rec);
        let tx = if f.dtype == DT_STRING_LATIN1 || f.dtype == DT_STRING_UTF8 {
            v & 0xFFFF == u64::from(u16::from_le_bytes(*b"Tx"))
        } else {
            v != 0
        };
        if tx { FrameDir::Tx } else { FrameDir::Rx }
    });
    let ferr = |e: srx_protocol::frame::FrameError| e.to_string();
    let bytes: &[u8] = match g.data {
        Some((at, n)) => &rec[at as usize..(at + n) as usize],
        None => &[],
    };
    let frame = match g.kind {
        Kind::Remote => {
            let dlc = dlc.or(data_length).unwrap_or(0);
            if dlc > 15 {
                return Err(format!("DLC {dlc} is more than 15"));
            }
            let f = Frame::new_remote(id, ext, (dlc as usize).min(CAN_MAX_LEN)).map_err(ferr)?;
            if dlc > 8 {
                f.with_len8_dlc(dlc as u8).map_err(ferr)?
            } else {
                f
            }
        }
        Kind::Error => {
            let n = data_length
                .unwrap_or(bytes.len() as u64)
                .min(bytes.len() as u64)
                .min(CAN_MAX_LEN as u64);
            Frame::new_error(id, &bytes[..n as usize]).map_err(ferr)?
        }
        Kind::Data if edl => {
            let n = match data_length {
                Some(n) => n,
                None => fd_len(dlc.unwrap_or(0)),
            };
            if n as usize > bytes.len() || !is_valid_fd_len(n as usize) {
                return Err(format!(
                    "data length {n} is not that of an FD frame with {} data bytes",
                    bytes.len()
                ));
            }
            let flags = u8::from(g.brs.is_some_and(|f| f.uint(rec) != 0))
                | u8::from(g.esi.is_some_and(|f| f.uint(rec) != 0)) << 1;
            Frame::new_fd(id, ext, flags, &bytes[..n as usize]).map_err(ferr)?
        }
        Kind::Data => {
            let n = match data_length {
                Some(n) => n,
                None => dlc.unwrap_or(0).min(8),
            };
            if n > 8 || n as usize > bytes.len() {
                return Err(format!(
                    "data length {n} in a classic frame (not FD) with {} data bytes",
                    bytes.len()
                ));
            }
            let data = &bytes[..n as usize];
            let f = if ext {
                Frame::new_extended(id, data)
            } else {
                Frame::new(id, data)
            }
            .map_err(ferr)?;
            match dlc {
                Some(d @ 9..=15) if n == 8 => f.with_len8_dlc(d as u8).map_err(ferr)?,
                Some(d) if d > 15 => return Err(format!("DLC {d} is more than 15")),
                _ => f,
            }
        }
    };
    Ok((frame, channel, dir))
}

/// The length of an FD frame of DLC `dlc`.
fn fd_len(dlc: u64) -> u64 {
    match dlc {
        0..=8 => dlc,
        9 => 12,
        10 => 16,
        11 => 20,
        12 => 24,
        13 => 32,
        14 => 48,
        _ => 64,
    }
}

impl Stream {
    /// Makes at least `need` bytes available at `pos`, opening data blocks
    /// as needed.
    #[inline(always)]
    fn fill<R: Read + Seek>(
        &mut self,
        src: &mut Src<R>,
        inflate: &mut Decompress,
        need: usize,
        lenient: bool,
    ) -> Result<Fill, MdfError> {
        if self.end - self.pos >= need {
            return Ok(Fill::Ready);
        }
        self.refill(src, inflate, need, lenient)
    }

    /// [`fill`](Self::fill) when the buffer holds too little (kept out of
    /// line: opening a block needs a large stack frame).
    #[inline(never)]
    fn refill<R: Read + Seek>(
        &mut self,
        src: &mut Src<R>,
        inflate: &mut Decompress,
        need: usize,
        lenient: bool,
    ) -> Result<Fill, MdfError> {
        if self.buf.is_empty() {
            self.buf = vec![0u8; self.window.max(need)];
        }
        if self.pos + need > self.buf.len() {
            self.buf.copy_within(self.pos..self.end, 0);
            self.base += self.pos as u64;
            self.end -= self.pos;
            self.pos = 0;
        }
        while self.end - self.pos < need {
            match self.cur {
                Cur::None => match self.open_next(src, inflate) {
                    Ok(true) => {}
                    Ok(false) => return Ok(Fill::End),
                    Err(e @ (MdfError::BadData { .. } | MdfError::Unsupported { .. } | MdfError::BadBlock { .. }))
                        if lenient =>
                    {
                        // The damaged block is dropped; the caller counts it.
                        self.gap();
                        self.lost = true;
                        self.damage = Some(match e {
                            MdfError::BadBlock { offset, what } => MdfError::BadData { offset, what },
                            e => e,
                        });
                        return Ok(Fill::Gap);
                    }
                    Err(e) => return Err(e),
                },
                Cur::Dt {
                    left: 0, torn: true, ..
                } => {
                    self.cur = Cur::None;
                    self.list = List::Done;
                    return Err(MdfError::Truncated {
                        offset: self.block,
                        file_len: src.len,
                    });
                }
                Cur::Dt { at, left, torn } => {
                    let room = (self.buf.len() - self.end) as u64;
                    let k = left.min(room) as usize;
                    let n = src.read_at(at, &mut self.buf[self.end..self.end + k])?;
                    self.end += n;
                    if n < k {
                        return Err(MdfError::Truncated {
                            offset: self.block,
                            file_len: src.len,
                        });
                    }
                    let left = left - n as u64;
                    self.cur = if left == 0 && !torn {
                        Cur::None
                    } else {
                        Cur::Dt {
                            at: at + n as u64,
                            left,
                            torn,
                        }
                    };
                }
                Cur::Dz => {
                    let room = self.buf.len() - self.end;
                    let k = (self.zbuf.len() - self.zpos).min(room);
                    self.buf[self.end..self.end + k].copy_from_slice(&self.zbuf[self.zpos..self.zpos + k]);
                    self.end += k;
                    self.zpos += k;
                    if self.zpos == self.zbuf.len() {
                        self.cur = Cur::None;
                    }
                }
            }
        }
        Ok(Fill::Ready)
    }

    /// Drops what the buffer holds (lenient, after damage).
    fn gap(&mut self) {
        self.base += self.end as u64;
        self.pos = 0;
        self.end = 0;
        self.cur = Cur::None;
    }

    /// Skips `n` bytes of the stream.
    fn skip<R: Read + Seek>(
        &mut self,
        src: &mut Src<R>,
        inflate: &mut Decompress,
        mut n: u64,
        lenient: bool,
    ) -> Result<Fill, MdfError> {
        loop {
            let have = (self.end - self.pos) as u64;
            if have >= n {
                self.pos += n as usize;
                return Ok(Fill::Ready);
            }
            n -= have;
            self.pos = self.end;
            match self.fill(src, inflate, 1, lenient)? {
                Fill::Ready => {}
                other => return Ok(other),
            }
        }
    }

    /// Opens the next data block of the list; false at the end of the list.
    #[inline(never)]
    fn open_next<R: Read + Seek>(&mut self, src: &mut Src<R>, inflate: &mut Decompress) -> Result<bool, MdfError> {
        loop {
            let (at, stream_at) = match self.list {
                List::Done => return Ok(false),
                List::One(at) => {
                    self.list = List::Done;
                    let (h, _) = src.header_torn(at, &[b"DT", b"DZ", b"DL", b"HL", b"DV"])?;
                    match &h.id {
                        b"HL" => {
                            let [dl] = src.links::<1>(&h)?;
                            self.list = if dl == 0 { List::Done } else { List::One(dl) };
                            continue;
                        }
                        b"DL" => {
                            self.list = open_dl(src, h, 0)?;
                            continue;
                        }
                        _ => (at, None),
                    }
                }
                List::Dl {
                    dl,
                    count,
                    i,
                    equal,
                    lists,
                } => {
                    if i >= count {
                        let next = src.link(&dl, 0)?;
                        self.list = if next == 0 {
                            List::Done
                        } else {
                            if lists >= MAX_GROUPS {
                                return Err(bad_data(
                                    next,
                                    format!("more than {MAX_GROUPS} chained data lists: a loop of links?"),
                                ));
                            }
                            let h = src.header(next, &[b"DL"])?;
                            open_dl(src, h, lists + 1)?
                        };
                        continue;
                    }
                    self.list = List::Dl {
                        dl,
                        count,
                        i: i + 1,
                        equal,
                        lists,
                    };
                    let at = src.link(&dl, 1 + i)?;
                    if at == 0 {
                        continue;
                    }
                    // Where the block starts in the stream: its DL offset.
                    let off = if equal != 0 {
                        Some(equal.saturating_mul(i))
                    } else {
                        let mut b = [0u8; 8];
                        let p = dl.offset + BLOCK_HEADER + 8 * dl.links + 8 + 8 * i;
                        if p + 8 <= dl.offset + dl.len && src.read_at(p, &mut b)? == 8 {
                            Some(u64::from_le_bytes(b))
                        } else {
                            None
                        }
                    };
                    (at, off)
                }
            };
            self.block = at;
            let block_stream_pos = self.base + self.end as u64;
            // A lenient skip dropped bytes: move to where this block starts.
            if let Some(s) = stream_at
                && s > block_stream_pos
                && self.end == self.pos
            {
                self.base = s - self.end as u64;
            }
            let (h, torn) = src.header_torn(at, &[b"DT", b"DZ", b"DV"])?;
            match &h.id {
                b"DT" | b"DV" => {
                    let start = at + BLOCK_HEADER + 8 * h.links;
                    let end = at.saturating_add(h.len).min(src.len);
                    let left = end.saturating_sub(start);
                    if left > 0 || torn {
                        self.cur = Cur::Dt { at: start, left, torn };
                        return Ok(true);
                    }
                }
                _ if torn => {
                    return Err(MdfError::Truncated {
                        offset: at,
                        file_len: src.len,
                    });
                }
                _ => {
                    self.read_dz(src, inflate, &h)?;
                    if !self.zbuf.is_empty() {
                        self.cur = Cur::Dz;
                        return Ok(true);
                    }
                }
            }
        }
    }

    /// Decompresses the `DZ` block `h` into `zbuf` (untransposed).
    #[inline(never)]
    fn read_dz<R: Read + Seek>(
        &mut self,
        src: &mut Src<R>,
        inflate: &mut Decompress,
        h: &Head,
    ) -> Result<(), MdfError> {
        let at = h.offset;
        let mut d = [0u8; 24];
        src.data(h, &mut d, 24).map_err(|e| {
            if let MdfError::BadBlock { what, .. } = e {
                bad_data(at, what)
            } else {
                e
            }
        })?;
        let org = [d[0], d[1]];
        let zip_type = d[2];
        let param = u64::from(u32_at(&d, 4));
        let org_len = u64_at(&d, 8);
        let z_len = u64_at(&d, 16);
        let data_at = at + BLOCK_HEADER + 8 * h.links + 24;
        if &org != b"DT" && &org != b"DV" {
            return Err(bad_data(
                at,
                format!(
                    "a DZ block of {} data where records should be",
                    String::from_utf8_lossy(&org).escape_debug()
                ),
            ));
        }
        if zip_type > 1 {
            let name = match zip_type {
                2 | 3 => "zstd",
                4 | 5 => "LZ4",
                _ => "unknown",
            };
            return Err(MdfError::Unsupported {
                offset: at,
                what: format!(
                    "DZ compression type {zip_type} ({name}); only deflate (0) and transposed deflate (1) are read"
                ),
            });
        }
        if org_len > MAX_DZ {
            return Err(bad_data(
                at,
                format!("decompressed size {org_len} exceeds the {MAX_DZ}-byte cap: damaged size"),
            ));
        }
        // Deflate expands at most 1032-fold (RFC 1951: 258 bytes from 2 bits).
        if org_len > z_len.saturating_mul(1032).saturating_add(64) {
            return Err(bad_data(
                at,
                format!(
                    "decompressed size {org_len} from {z_len} compressed bytes is more than deflate makes: damaged size"
                ),
            ));
        }
        if z_len > h.len - (data_at - at) {
            return Err(bad_data(
                at,
                format!("compressed size {z_len} does not fit the block's length {}", h.len),
            ));
        }
        inflate.reset(true);
        self.zbuf.clear();
        self.zpos = 0;
        let mut inb = [0u8; 16 << 10];
        let (mut read, mut in_pos, mut in_end) = (0u64, 0usize, 0usize);
        loop {
            if in_pos == in_end && read < z_len {
                let k = (z_len - read).min(inb.len() as u64) as usize;
                let n = src.read_at(data_at + read, &mut inb[..k])?;
                if n < k {
                    return Err(MdfError::Truncated {
                        offset: at,
                        file_len: src.len,
                    });
                }
                read += n as u64;
                (in_pos, in_end) = (0, n);
            }
            // Into the spare room of `zbuf` (grown as the data comes, never
            // to the stated size at once); one byte more than the stated
            // size shows a stream that makes more.
            let room = (org_len.saturating_sub(self.zbuf.len() as u64)).min(64 << 10) as usize + 1;
            if self.zbuf.capacity() - self.zbuf.len() < room {
                self.zbuf.reserve(room);
            }
            let (i0, o0) = (inflate.total_in(), inflate.total_out());
            let status = inflate
                .decompress_vec(&inb[in_pos..in_end], &mut self.zbuf, FlushDecompress::None)
                .map_err(|e| bad_data(at, format!("zlib data: {e}")))?;
            let consumed = (inflate.total_in() - i0) as usize;
            let produced = (inflate.total_out() - o0) as usize;
            in_pos += consumed;
            if self.zbuf.len() as u64 > org_len {
                return Err(bad_data(
                    at,
                    format!("it decompresses to more than its stated {org_len} bytes"),
                ));
            }
            if status == Status::StreamEnd {
                break;
            }
            if consumed == 0 && produced == 0 {
                return Err(bad_data(
                    at,
                    if in_pos == in_end && read >= z_len {
                        "the compressed data ends before the zlib stream does"
                    } else {
                        "the zlib stream makes no progress"
                    },
                ));
            }
        }
        if self.zbuf.len() as u64 != org_len {
            return Err(bad_data(
                at,
                format!("it decompresses to {} bytes, not its stated {org_len}", self.zbuf.len()),
            ));
        }
        if zip_type == 1 && param > 1 {
            let cols = param as usize;
            let rows = self.zbuf.len() / cols;
            if rows > 1 {
                let n = rows * cols;
                let total = self.zbuf.len();
                if self.tbuf.len() < total {
                    self.tbuf.resize(total, 0);
                }
                untranspose(&self.zbuf[..n], &mut self.tbuf[..n], rows, cols);
                let (zb, tb) = (&self.zbuf, &mut self.tbuf);
                tb[n..total].copy_from_slice(&zb[n..]);
                std::mem::swap(&mut self.zbuf, &mut self.tbuf);
                self.zbuf.truncate(total);
            }
        }
        Ok(())
    }
}

/// The entries of the `DL` block `h`, from its first.
fn open_dl<R: Read + Seek>(src: &mut Src<R>, h: Head, lists: usize) -> Result<List, MdfError> {
    let mut d = [0u8; 16];
    src.data(&h, &mut d, 8).map_err(|e| {
        if let MdfError::BadBlock { offset, what } = e {
            bad_data(offset, what)
        } else {
            e
        }
    })?;
    let flags = d[0];
    let count = u64::from(u32_at(&d, 4));
    if count > MAX_LIST || count + 1 > h.links {
        return Err(bad_data(
            h.offset,
            format!("a data list of {count} blocks with {} links: damaged count", h.links),
        ));
    }
    let equal = if flags & 1 != 0 {
        src.data(&h, &mut d, 16).map_err(|e| {
            if let MdfError::BadBlock { offset, what } = e {
                bad_data(offset, what)
            } else {
                e
            }
        })?;
        u64_at(&d, 8).max(1)
    } else {
        0
    };
    Ok(List::Dl {
        dl: h,
        count,
        i: 0,
        equal,
        lists,
    })
}

/// Undoes the transposition of a `DZ` block (zip type 1, ASAM MDF 4.1
/// section 6.25: the bytes of `rows` records of `cols` bytes stored column
/// by column): `out[r * cols + c] = t[c * rows + r]`. Blocks of 8 rows by 8
/// columns are transposed as eight 64-bit words (the recursive block
/// transposition of Hacker's Delight, 2nd ed., section 7-3); the rest byte
/// by byte.
fn untranspose(t: &[u8], out: &mut [u8], rows: usize, cols: usize) {
    let (r8, c8) = (rows / 8 * 8, cols / 8 * 8);
    for r in (0..r8).step_by(8) {
        for c in (0..c8).step_by(8) {
            let mut a = [0u64; 8];
            for (j, v) in a.iter_mut().enumerate() {
                *v = u64_at(t, (c + j) * rows + r);
            }
            transpose8(&mut a);
            for (i, v) in a.iter().enumerate() {
                let d = (r + i) * cols + c;
                out[d..d + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
        for c in c8..cols {
            for i in 0..8 {
                out[(r + i) * cols + c] = t[c * rows + r + i];
            }
        }
    }
    for r in r8..rows {
        for c in 0..cols {
            out[r * cols + c] = t[c * rows + r];
        }
    }
}

/// Transposes the 8 x 8 byte matrix whose row `j` is `a[j]` (byte `i` of a
/// word is column `i`): swaps the off-diagonal 4 x 4, then 2 x 2, then 1 x 1
/// blocks (Hacker's Delight, 2nd ed., section 7-3).
#[inline(always)]
fn transpose8(a: &mut [u64; 8]) {
    for j in 0..4 {
        let t = ((a[j] >> 32) ^ a[j + 4]) & 0x0000_0000_FFFF_FFFF;
        a[j] ^= t << 32;
        a[j + 4] ^= t;
    }
    for j in [0, 1, 4, 5] {
        let t = ((a[j] >> 16) ^ a[j + 2]) & 0x0000_FFFF_0000_FFFF;
        a[j] ^= t << 16;
        a[j + 2] ^= t;
    }
    for j in [0, 2, 4, 6] {
        let t = ((a[j] >> 8) ^ a[j + 1]) & 0x00FF_00FF_00FF_00FF;
        a[j] ^= t << 8;
        a[j + 1] ^= t;
    }
}
