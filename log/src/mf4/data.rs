//! The data of a data group as one stream of records: its `DT` blocks read
//! in windows, `DZ` blocks decompressed (and untransposed), `DL` and `HL`
//! lists followed.

use super::block::*;
use super::error::{MdfError, bad_data};
use super::group::MAX_GROUPS;
use crate::le_bytes::u64_at;
use flate2::{Decompress, FlushDecompress, Status};
use std::io::{Read, Seek};

/// Largest number of data blocks in one data list.
pub const MAX_LIST: u64 = 1 << 20;
/// Largest decompressed `DZ` block \[bytes\] (asammdf writes 4 MiB).
pub const MAX_DZ: u64 = 16 << 20;
/// The window of a `DT` block read at once, per data group \[bytes\]: 256
/// KiB, less when there are more than 16 data groups (4 MiB in all, at
/// least 16 KiB each).
pub(super) const WINDOW: usize = 256 << 10;
/// The windows of all data groups together \[bytes\].
pub(super) const WINDOWS: usize = 4 << 20;

/// Where the data blocks of a data group come from.
#[derive(Clone, Copy, Debug)]
pub(super) enum List {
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
pub(super) enum Cur {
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
pub(super) struct Stream {
    pub(super) list: List,
    cur: Cur,
    /// File offset of the current block.
    pub(super) block: u64,
    pub(super) buf: Vec<u8>,
    pub(super) pos: usize,
    pub(super) end: usize,
    zbuf: Vec<u8>,
    tbuf: Vec<u8>,
    zpos: usize,
    /// Bytes of the stream consumed before `buf[0]`.
    pub(super) base: u64,
    /// Lenient: the damage a [`Fill::Gap`] skipped, for the caller to count.
    pub(super) damage: Option<MdfError>,
    /// Lenient: after a gap, find the next record boundary first.
    pub(super) resync: bool,
    /// The size of `buf` once allocated.
    pub(super) window: usize,
    /// Lenient: a damaged block was skipped (its records are missing).
    pub(super) lost: bool,
}

/// What [`Stream::fill`] found.
pub(super) enum Fill {
    Ready,
    /// The stream ended (with fewer bytes than asked).
    End,
    /// A damaged block was skipped (lenient): the buffer was emptied.
    Gap,
}

impl Stream {
    /// The stream of the data blocks `list`, the first at file offset
    /// `block`; nothing is allocated before the first fill.
    pub(super) fn new(list: List, block: u64) -> Self {
        Stream {
            list,
            cur: Cur::None,
            block,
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
        }
    }

    /// Makes at least `need` bytes available at `pos`, opening data blocks
    /// as needed.
    #[inline(always)]
    pub(super) fn fill<R: Read + Seek>(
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
    pub(super) fn gap(&mut self) {
        self.base += self.end as u64;
        self.pos = 0;
        self.end = 0;
        self.cur = Cur::None;
    }

    /// Skips `n` bytes of the stream.
    pub(super) fn skip<R: Read + Seek>(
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
        let fields = BlockData::new(h, &d);
        let param = u64::from(fields.u32(4)?);
        let org_len = fields.u64(8)?;
        let z_len = fields.u64(16)?;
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
    let count = u64::from(BlockData::new(&h, &d).u32(4)?);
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
        BlockData::new(&h, &d).u64(8)?.max(1)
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
                // In `t`: column c + j < cols, rows r..r + 8 <= rows.
                *v = u64_at(t, (c + j) * rows + r).unwrap_or(0);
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
