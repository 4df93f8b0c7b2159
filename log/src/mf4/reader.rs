//! [`MdfReader`]: the streaming reader, which walks the data groups at the
//! start and merges their frames in time order.

use super::block::*;
use super::data::{Fill, Stream, WINDOW, WINDOWS};
use super::error::{MdfError, bad_data};
use super::group::{CanGroup, Other, parse_record};
use crate::le_bytes::{u16_at, u32_at, uint_le};
use crate::mcap::FrameDir;
pub use crate::read::ReadEnd;
use flate2::Decompress;
use srx_protocol::frame::{Frame, Timestamp};
use std::io::{Read, Seek, SeekFrom};

/// The 8 bytes a finished MDF file starts with.
pub const MDF_MAGIC: &[u8; 8] = b"MDF     ";
/// The 8 bytes an unfinished MDF 4 file starts with.
pub const UNFINISHED_MAGIC: &[u8; 8] = b"UnFinMF ";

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

/// One data group being read.
pub(super) struct Dg {
    pub(super) offset: u64,
    pub(super) rec_id_size: u8,
    pub(super) groups: Vec<CanGroup>,
    pub(super) others: Vec<(u64, Other)>,
    pub(super) stream: Stream,
    pub(super) peek: Option<MdfFrame>,
    pub(super) done: bool,
}

/// A streaming reader of the CAN frames of an MDF 4 file (see the
/// [module docs](super)).
pub struct MdfReader<R: Read + Seek> {
    pub(super) src: Src<R>,
    pub(super) lenient: bool,
    start_ns: i128,
    version: u16,
    pub(super) dgs: Vec<Dg>,
    /// The data group whose peeked frame was given last.
    taken: Option<usize>,
    pub(super) inflate: Decompress,
    pub(super) skipped: u64,
    last_skip: Option<String>,
    end_state: Option<ReadEnd>,
    pub(super) done: bool,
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
    /// first byte); `lenient` skips damage (see the [module docs](super)).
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
        let version = u16_at(&id, 28).ok_or_else(|| MdfError::BadHeader {
            offset: 0,
            what: "the identification block ends before its version number".to_owned(),
        })?;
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
        let abs = BlockData::new(&hd, &d).u64(0)?;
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
    pub(super) fn absorb(&mut self, e: MdfError) -> Result<(), MdfError> {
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
            let rid = uint_le(&d.stream.buf[d.stream.pos..d.stream.pos + ids]);
            match d.groups.iter().position(|g| g.record_id == rid) {
                Some(gi) => (gi, ids as u64 + d.groups[gi].rec_len),
                None => match d.others.iter().find(|(r, _)| *r == rid).map(|(_, o)| *o) {
                    Some(Other::Fixed(n)) => {
                        got!(d.stream.skip(src, inflate, ids as u64 + n, lenient));
                        return Ok(());
                    }
                    Some(Other::Vlsd) => {
                        got!(d.stream.fill(src, inflate, ids + 4, lenient));
                        let Some(n) = u32_at(&d.stream.buf[..d.stream.end], d.stream.pos + ids) else {
                            return Err(bad_data(d.stream.block, "the data ends inside a VLSD record's length"));
                        };
                        let n = u64::from(n);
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
