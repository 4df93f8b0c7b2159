//! The bus-logging channel groups: which channels of a group are the
//! frame's fields, where each lies in a record, and a record parsed into a
//! frame.

use super::block::*;
use super::data::{List, Stream};
use super::error::{MdfError, bad_block};
use super::reader::{Dg, MdfReader};
use crate::le_bytes::{array_at, f64_at, u16_at, u32_at, uint_le};
use crate::mcap::FrameDir;
use srx_protocol::frame::{CAN_MAX_LEN, CANFD_MAX_LEN, EFF_MAX_ID, Frame, SFF_MAX_ID, is_valid_fd_len};
use std::io::{Read, Seek};

/// Largest number of data groups, and of channel groups in one data group,
/// followed (more means a loop of links or damage).
pub const MAX_GROUPS: usize = 4096;
/// Largest number of channels followed in one channel group.
pub const MAX_CHANNELS: usize = 4096;
/// Largest record (record id, data and invalidation bytes) of a
/// bus-logging channel group \[bytes\] (python-can's is 84).
pub const MAX_RECORD: u64 = 4096;
/// Largest number of bus-logging data groups read at once.
pub const MAX_CAN_GROUPS: usize = 256;

/// The kinds of bus-logging channel groups read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    Data,
    Remote,
    Error,
}

impl Kind {
    pub(super) fn name(self) -> &'static str {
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
pub(super) struct Field {
    pub(super) byte: u32,
    pub(super) bit: u8,
    pub(super) bits: u32,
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
    /// the first bytes, little-endian, of a text or byte field). Every
    /// field lies inside the record (`read_cg` checked it against the
    /// record's length); bytes it would find missing read as zeros.
    #[inline(always)]
    fn uint(&self, rec: &[u8]) -> u64 {
        if self.bits == 0 {
            return 0;
        }
        let b = self.byte as usize;
        match (self.dtype, self.bit, self.bits) {
            (DT_UINT_LE | DT_INT_LE, 0, 8) => rec.get(b).map_or(0, |&v| u64::from(v)),
            (DT_UINT_LE | DT_INT_LE, 0, 32) => u32_at(rec, b).map_or(0, u64::from),
            (DT_UINT_LE | DT_INT_LE, 0, 16) => u16_at(rec, b).map_or(0, u64::from),
            (DT_UINT_BE | DT_INT_BE, _, _) => {
                let n = self.span().min(8) as usize;
                let mut v = 0u64;
                for &c in rec.get(b..b + n).unwrap_or_default() {
                    v = v << 8 | u64::from(c);
                }
                let shift = (8 * n as u32).saturating_sub(u32::from(self.bit) + self.bits.min(64));
                (v >> shift) & mask(self.bits)
            }
            _ => {
                let n = self.span().min(8) as usize;
                let v = uint_le(rec.get(b..b + n).unwrap_or_default());
                if matches!(self.dtype, DT_UINT_LE | DT_INT_LE) {
                    (v >> self.bit) & mask(self.bits)
                } else {
                    v
                }
            }
        }
    }

    /// The field as a number (a float field, or an integer one, signed
    /// where its type is); missing bytes read as zeros, as in
    /// [`uint`](Self::uint).
    pub(super) fn number(&self, rec: &[u8]) -> f64 {
        let b = self.byte as usize;
        match (self.dtype, self.bits) {
            (DT_FLOAT_LE, 64) => f64_at(rec, b).unwrap_or(0.0),
            (DT_FLOAT_LE, 32) => u32_at(rec, b).map_or(0.0, |v| f64::from(f32::from_bits(v))),
            (DT_FLOAT_BE, 64) => array_at(rec, b).map_or(0.0, |a| f64::from_bits(u64::from_be_bytes(a))),
            (DT_FLOAT_BE, 32) => array_at(rec, b).map_or(0.0, |a| f64::from(f32::from_bits(u32::from_be_bytes(a)))),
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
pub(super) struct Time {
    pub(super) field: Field,
    pub(super) a: f64,
    pub(super) b: f64,
}

/// A bus-logging channel group, resolved to fields.
#[derive(Clone, Debug)]
pub(super) struct CanGroup {
    pub(super) kind: Kind,
    /// File offset of the CG block.
    pub(super) cg: u64,
    pub(super) record_id: u64,
    /// Data plus invalidation bytes of a record (after the record id).
    pub(super) rec_len: u64,
    pub(super) cycles: u64,
    pub(super) time: Time,
    pub(super) id: Field,
    ide: Option<Field>,
    dlc: Option<Field>,
    data_length: Option<Field>,
    /// Byte offset and length of the data bytes.
    pub(super) data: Option<(u32, u32)>,
    pub(super) dir: Option<Field>,
    edl: Option<Field>,
    brs: Option<Field>,
    esi: Option<Field>,
    pub(super) bus: Option<Field>,
    /// Records read so far.
    pub(super) read: u64,
}

/// Record layouts of the other channel groups of an unsorted data group.
#[derive(Clone, Copy, Debug)]
pub(super) enum Other {
    /// Fixed-length records of this many bytes (after the record id).
    Fixed(u64),
    /// Variable-length signal data: a u32 length and that many bytes.
    Vlsd,
}

/// A channel group: read, or only its record layout known.
pub(super) enum Cg {
    /// A bus-logging group.
    Can(Box<CanGroup>),
    /// Another group: its record id and layout.
    Other(u64, Other),
}

impl<R: Read + Seek> MdfReader<R> {
    /// Walks the data groups from `first`.
    pub(super) fn read_groups(&mut self, first: u64) -> Result<(), MdfError> {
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
                stream: Stream::new(list, data),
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
        let d = BlockData::new(&h, &d);
        let record_id = d.u64(0)?;
        let cycles = d.u64(8)?;
        let flags = d.u16(16)?;
        let data_bytes = u64::from(d.u32(24)?);
        let inval_bytes = u64::from(d.u32(28)?);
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
                    byte: BlockData::new(&ch, &c).u32(4)?,
                    bits: BlockData::new(&ch, &c).u32(8)?,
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
    pub(super) fn conversion(&mut self, at: u64) -> Result<(f64, f64), MdfError> {
        if at == 0 {
            return Ok((0.0, 1.0));
        }
        let h = self.src.header(at, &[b"CC"])?;
        let mut d = [0u8; 40];
        self.src.data(&h, &mut d, 24)?;
        match d[0] {
            0 => Ok((0.0, 1.0)),
            1 => {
                if BlockData::new(&h, &d).u16(6)? < 2 {
                    return Err(bad_block(at, "a linear conversion with fewer than 2 values"));
                }
                self.src.data(&h, &mut d, 40)?;
                let d = BlockData::new(&h, &d);
                Ok((d.f64(24)?, d.f64(32)?))
            }
            t => Err(MdfError::Unsupported {
                offset: at,
                what: format!("the time channel's conversion is of type {t}; only linear ones (1) are read"),
            }),
        }
    }
}

/// The frame, bus channel and direction of record `rec` of group `g`.
#[inline]
pub(super) fn parse_record(g: &CanGroup, rec: &[u8]) -> Result<(Frame, Option<u32>, Option<FrameDir>), String> {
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
