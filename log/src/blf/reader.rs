//! [`BlfReader`]: the streaming reader of a BLF file's CAN objects, one
//! bounded buffer of decompressed container data at a time.

use super::object::*;
use super::systemtime::systemtime_to_ns;
use crate::le_bytes::{u16_at, u32_at, u64_at};
use crate::mcap::FrameDir;
pub use crate::read::ReadEnd;
use flate2::{Decompress, FlushDecompress, Status};
use srx_protocol::frame::{Frame, Timestamp};
use std::io::{self, BufRead};

/// The decompressed-data buffer at its largest \[bytes\].
pub(super) const INNER_BUF: usize = 256 << 10;
/// The decompressed-data buffer at the start \[bytes\]: it doubles each
/// time it has been used up, to [`INNER_BUF`], so a small file (or a
/// fuzzer's input) does not pay for zeroing the whole buffer.
pub(super) const INNER_BUF_START: usize = 4 << 10;

/// A CAN frame read from a BLF file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlfFrame {
    /// Measurement start plus the object's timestamp (see the module docs).
    pub t: Timestamp,
    /// The object's channel (1-based; 0 when the writer gave none).
    pub channel: u16,
    /// The frame.
    pub frame: Frame,
    /// Sent (Tx) or received (Rx), from the object's direction flag.
    pub dir: FrameDir,
    /// File offset \[bytes\] of the log container the object starts in.
    pub container: u64,
    /// Offset \[bytes\] of the object in that container's decompressed data.
    pub offset: u64,
}

/// Errors reading a BLF file; each names the byte offset.
#[derive(Debug, thiserror::Error)]
pub enum BlfError {
    /// Reading the file failed.
    #[error("reading BLF at offset {offset}: {source}")]
    Io {
        /// File offset \[bytes\] of the read.
        offset: u64,
        /// What the OS said.
        source: io::Error,
    },
    /// The file header is not a BLF header.
    #[error("not a BLF file header: {what}")]
    BadHeader {
        /// What is wrong.
        what: String,
    },
    /// A top-level object is malformed.
    #[error("malformed BLF object at offset {offset}: {what}")]
    BadObject {
        /// File offset \[bytes\] of the object.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A log container cannot be decompressed.
    #[error("damaged BLF log container at offset {offset}: {what}")]
    BadContainer {
        /// File offset \[bytes\] of the container object.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// An object inside a container is malformed.
    #[error("malformed BLF object at offset {offset} of the log container at file offset {container}: {what}")]
    BadInner {
        /// File offset \[bytes\] of the container.
        container: u64,
        /// Offset \[bytes\] in its decompressed data.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A CAN object whose fields make no frame (skipped in lenient mode).
    #[error(
        "BLF CAN object (type {obj_type}) at offset {offset} of the log container at file offset {container}: {what}"
    )]
    BadFrame {
        /// File offset \[bytes\] of the container.
        container: u64,
        /// Offset \[bytes\] in its decompressed data.
        offset: u64,
        /// The object type.
        obj_type: u32,
        /// What is wrong.
        what: String,
    },
    /// The file ends inside an object (strict mode).
    #[error(
        "the BLF file ends early, inside the object at offset {offset} (file length {file_len}): every object before it was read"
    )]
    Truncated {
        /// File offset \[bytes\] of the torn object (see [`ReadEnd::Truncated`]).
        offset: u64,
        /// Length of the file \[bytes\].
        file_len: u64,
    },
}

/// The container being read.
#[derive(Clone, Copy)]
enum Cur {
    None,
    Stored,
    Zlib,
}

/// What [`BlfReader::fill`] found.
enum Fill {
    /// The bytes asked for are in the buffer.
    Ready,
    /// The stream of objects ended first.
    End,
    /// Damage was skipped (lenient): the buffer was emptied.
    Gap,
}

/// A streaming reader of the CAN frames of a BLF file (see the
/// [module docs](super)).
pub struct BlfReader<R: BufRead> {
    src: R,
    /// Bytes consumed from `src`.
    file_pos: u64,
    /// Measurement start \[ns since the Unix epoch\], 0 when none.
    start_ns: u64,
    lenient: bool,
    cur: Cur,
    /// File offset of the current container object.
    cur_offset: u64,
    /// Compressed (or stored) bytes of the current container not yet read.
    cur_remaining: u64,
    /// Padding after the current container.
    cur_padding: u64,
    /// Decompressed bytes the current container has given.
    cur_out: u64,
    /// (file offset, position in the object stream) of the current and the
    /// previous container, for places.
    containers: [(u64, u64); 2],
    inflate: Decompress,
    /// Decompressed object data, [`INNER_BUF_START`] bytes growing to [`INNER_BUF`].
    pub(super) buf: Vec<u8>,
    pos: usize,
    end: usize,
    /// Position in the object stream of `buf[0]`.
    base: u64,
    /// After damage: look for the next `LOBJ` before parsing.
    resync: bool,
    /// `src` has ended (or was torn).
    src_done: bool,
    skipped: u64,
    last_skip: Option<String>,
    end_state: Option<ReadEnd>,
    done: bool,
}

impl<R: BufRead> BlfReader<R> {
    /// Reads the file header from `src`; `lenient` skips damage (see the
    /// [module docs](super)).
    pub fn new(mut src: R, lenient: bool) -> Result<Self, BlfError> {
        let mut h = [0u8; FILE_HEADER_FIELDS];
        let n = read_upto(&mut src, &mut h).map_err(|source| BlfError::Io { offset: 0, source })?;
        if n < h.len() {
            return Err(BlfError::BadHeader {
                what: format!(
                    "the file is {n} bytes long, shorter than a BLF file header ({FILE_HEADER_FIELDS} bytes)"
                ),
            });
        }
        if &h[..4] != BLF_MAGIC {
            return Err(BlfError::BadHeader {
                what: "it does not start with LOGG".to_owned(),
            });
        }
        let cut = || BlfError::BadHeader {
            what: format!("the file header's fields end before {FILE_HEADER_FIELDS} bytes"),
        };
        let header_size = u32_at(&h, 4).ok_or_else(cut)?;
        if !(FILE_HEADER_FIELDS as u32..=MAX_FILE_HEADER).contains(&header_size) {
            return Err(BlfError::BadHeader {
                what: format!(
                    "header size {header_size} at offset 4 is not in {FILE_HEADER_FIELDS}..={MAX_FILE_HEADER}: damaged at the start"
                ),
            });
        }
        let mut st = [0u16; 8];
        for (i, v) in st.iter_mut().enumerate() {
            *v = u16_at(&h, 40 + 2 * i).ok_or_else(cut)?;
        }
        let start_ns = systemtime_to_ns(st).unwrap_or(0);
        let rest = u64::from(header_size) - FILE_HEADER_FIELDS as u64;
        let skipped = skip(&mut src, rest).map_err(|source| BlfError::Io {
            offset: FILE_HEADER_FIELDS as u64,
            source,
        })?;
        if skipped < rest {
            return Err(BlfError::BadHeader {
                what: format!("the file ends inside its {header_size}-byte header"),
            });
        }
        Ok(BlfReader {
            src,
            file_pos: u64::from(header_size),
            start_ns,
            lenient,
            cur: Cur::None,
            cur_offset: 0,
            cur_remaining: 0,
            cur_padding: 0,
            cur_out: 0,
            containers: [(0, 0); 2],
            inflate: Decompress::new(true),
            buf: vec![0u8; INNER_BUF_START],
            pos: 0,
            end: 0,
            base: 0,
            resync: false,
            src_done: false,
            skipped: 0,
            last_skip: None,
            end_state: None,
            done: false,
        })
    }

    /// The measurement start from the file header \[ns since the Unix
    /// epoch\]; 0 when the file has none.
    pub fn start(&self) -> Timestamp {
        Timestamp(self.start_ns)
    }

    /// Damaged objects and containers skipped so far (lenient mode).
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

    /// Bytes of the file read so far.
    pub fn position(&self) -> u64 {
        self.file_pos
    }

    /// The next frame; `None` at the end (then see [`end`](Self::end)). After
    /// an error the reader yields `None`.
    pub fn next_frame(&mut self) -> Option<Result<BlfFrame, BlfError>> {
        loop {
            if self.done {
                return None;
            }
            match self.step() {
                Ok(Some(f)) => return Some(Ok(f)),
                Ok(None) => {}
                Err(e @ (BlfError::BadFrame { .. } | BlfError::BadInner { .. })) if self.lenient => {
                    if matches!(e, BlfError::BadInner { .. }) {
                        self.resync = true;
                        self.pos = (self.pos + 1).min(self.end);
                    }
                    self.note_skip(&e);
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
    }

    fn note_skip(&mut self, e: &BlfError) {
        self.skipped += 1;
        self.last_skip = Some(e.to_string());
    }

    /// Where the object at stream position `p` is: (container file offset,
    /// offset in its data).
    fn place(&self, p: u64) -> (u64, u64) {
        let [prev, cur] = self.containers;
        if p >= cur.1 {
            (cur.0, p - cur.1)
        } else {
            (prev.0, p.saturating_sub(prev.1))
        }
    }

    fn inner_err(&self, p: u64, what: String) -> BlfError {
        let (container, offset) = self.place(p);
        BlfError::BadInner {
            container,
            offset,
            what,
        }
    }

    /// Ends the read at a torn object that starts at stream position `p`
    /// (unless the file itself was found torn first).
    fn torn(&mut self, p: u64) -> Result<Option<BlfFrame>, BlfError> {
        self.done = true;
        let end = match self.end_state {
            Some(e @ ReadEnd::Truncated { .. }) => e,
            _ => ReadEnd::Truncated {
                offset: self.place(p).0,
                file_len: self.file_pos,
            },
        };
        self.end_state = Some(end);
        self.truncation_result(end)
    }

    fn truncation_result(&self, end: ReadEnd) -> Result<Option<BlfFrame>, BlfError> {
        match end {
            ReadEnd::Truncated { offset, file_len } if !self.lenient => Err(BlfError::Truncated { offset, file_len }),
            _ => Ok(None),
        }
    }

    /// One object: `Ok(Some)` a frame, `Ok(None)` nothing yet (an object of
    /// another type, a skip) or the end (then `done` is set).
    fn step(&mut self) -> Result<Option<BlfFrame>, BlfError> {
        if self.resync && !self.resync_scan()? {
            return self.finish_stream();
        }
        match self.fill(OBJ_BASE_LEN + 4)? {
            Fill::Ready => {}
            Fill::Gap => return Ok(None),
            Fill::End => {
                // Fewer than 20 bytes are left: padding, or a torn object.
                let rest = &self.buf[self.pos..self.end];
                if rest.len() >= 8 || rest.windows(4).any(|w| w == OBJ_MAGIC) {
                    let p = self.base + self.pos as u64;
                    return self.torn(p);
                }
                return self.finish_stream();
            }
        }
        // Objects are padded to 4 bytes; python-can looks for the signature
        // up to 4 bytes on.
        let b = &self.buf[self.pos..self.end];
        let Some(k) = (0..=4).find(|&k| &b[k..k + 4] == OBJ_MAGIC) else {
            let p = self.base + self.pos as u64;
            return Err(self.inner_err(
                p,
                "no object signature (LOBJ) where the next object should start".to_owned(),
            ));
        };
        self.pos += k;
        let p = self.base + self.pos as u64;
        let Some(base) = ObjBase::parse(&self.buf[self.pos..self.end]) else {
            return self.torn(p);
        };
        let (header_size, header_version) = (u32::from(base.header_size), base.header_version);
        let (obj_size, obj_type) = (base.obj_size, base.obj_type);
        if header_size < OBJ_BASE_LEN as u32 || obj_size < header_size {
            return Err(self.inner_err(
                p,
                format!("object size {obj_size} with header size {header_size}: damaged sizes"),
            ));
        }
        if obj_size > MAX_OBJECT {
            return Err(self.inner_err(
                p,
                format!("object size {obj_size} exceeds the {MAX_OBJECT}-byte cap: damaged size"),
            ));
        }
        let is_can = matches!(
            obj_type,
            CAN_MESSAGE | CAN_MESSAGE2 | CAN_ERROR_EXT | CAN_FD_MESSAGE | CAN_FD_MESSAGE_64
        );
        if !is_can {
            return match self.skip_inner(obj_size as u64)? {
                Fill::Ready | Fill::Gap => Ok(None),
                Fill::End => self.torn(p),
            };
        }
        if obj_size > MAX_CAN_OBJECT {
            return Err(self.inner_err(
                p,
                format!("CAN object (type {obj_type}) of {obj_size} bytes exceeds the {MAX_CAN_OBJECT}-byte cap: damaged size"),
            ));
        }
        match self.fill(obj_size as usize)? {
            Fill::Ready => {}
            Fill::Gap => return Ok(None),
            Fill::End => return self.torn(p),
        }
        let start = self.pos;
        self.pos += obj_size as usize;
        let min_header = match header_version {
            1 => OBJ_V1_LEN as u32,
            2 => OBJ_V2_LEN as u32,
            v => {
                return Err(self.frame_err(p, obj_type, format!("unknown object header version {v}")));
            }
        };
        if header_size < min_header {
            return Err(self.frame_err(
                p,
                obj_type,
                format!("header size {header_size} is too small for header version {header_version}"),
            ));
        }
        let o = &self.buf[start..start + obj_size as usize];
        let (Some(flags), Some(ts)) = (u32_at(o, 16), u64_at(o, 24)) else {
            return Err(self.frame_err(p, obj_type, format!("{obj_size} bytes are too few for its header")));
        };
        let rel = if flags == TIME_TEN_MICS {
            ts.saturating_mul(10_000)
        } else {
            ts
        };
        let t = Timestamp(self.start_ns.saturating_add(rel));
        match parse_can(obj_type, o, header_size as usize) {
            Ok((channel, frame, dir)) => {
                let (container, offset) = self.place(p);
                Ok(Some(BlfFrame {
                    t,
                    channel,
                    frame,
                    dir,
                    container,
                    offset,
                }))
            }
            Err(what) => Err(self.frame_err(p, obj_type, what)),
        }
    }

    fn frame_err(&self, p: u64, obj_type: u32, what: String) -> BlfError {
        let (container, offset) = self.place(p);
        BlfError::BadFrame {
            container,
            offset,
            obj_type,
            what,
        }
    }

    /// The object stream has ended cleanly (or after a torn file: see
    /// `end_state`).
    fn finish_stream(&mut self) -> Result<Option<BlfFrame>, BlfError> {
        self.done = true;
        match self.end_state {
            Some(e @ ReadEnd::Truncated { .. }) => self.truncation_result(e),
            _ => {
                self.end_state = Some(ReadEnd::Complete);
                Ok(None)
            }
        }
    }

    /// Skips `n` bytes of the object stream without holding them.
    fn skip_inner(&mut self, mut n: u64) -> Result<Fill, BlfError> {
        loop {
            let have = (self.end - self.pos) as u64;
            if have >= n {
                self.pos += n as usize;
                return Ok(Fill::Ready);
            }
            n -= have;
            self.pos = self.end;
            match self.fill(1)? {
                Fill::Ready => {}
                other => return Ok(other),
            }
        }
    }

    /// After damage: moves to the next `LOBJ` in the stream. False when the
    /// stream ended first.
    fn resync_scan(&mut self) -> Result<bool, BlfError> {
        loop {
            if let Some(i) = memchr::memmem::find(&self.buf[self.pos..self.end], OBJ_MAGIC) {
                self.pos += i;
                self.resync = false;
                return Ok(true);
            }
            // Keep the last 3 bytes: a signature may straddle the refill.
            self.pos = self.pos.max(self.end.saturating_sub(3));
            let want = self.end - self.pos + 1;
            match self.fill(want)? {
                Fill::Ready | Fill::Gap => {}
                Fill::End => return Ok(false),
            }
        }
    }

    /// Makes at least `need` bytes (at most [`INNER_BUF`]) available at `pos`,
    /// reading containers as needed.
    fn fill(&mut self, need: usize) -> Result<Fill, BlfError> {
        if self.end - self.pos >= need {
            return Ok(Fill::Ready);
        }
        if self.pos + need > self.buf.len() {
            self.buf.copy_within(self.pos..self.end, 0);
            self.base += self.pos as u64;
            self.end -= self.pos;
            self.pos = 0;
            // A buffer used up: the file is longer than it, so it grows
            // (amortised, as a Vec does), up to INNER_BUF.
            if self.buf.len() < INNER_BUF {
                let grown = (self.buf.len() * 2).max(need).min(INNER_BUF);
                self.buf.resize(grown, 0);
            }
        }
        while self.end - self.pos < need {
            match self.cur {
                Cur::None => {
                    if self.src_done {
                        return Ok(Fill::End);
                    }
                    match self.next_container()? {
                        Fill::Ready => {}
                        Fill::End => return Ok(Fill::End),
                        Fill::Gap => return Ok(self.gap()),
                    }
                }
                Cur::Stored | Cur::Zlib => match self.read_container() {
                    Ok(()) => {}
                    Err(e @ BlfError::BadContainer { .. }) if self.lenient => {
                        self.note_skip(&e);
                        let rest = self.cur_remaining + self.cur_padding;
                        self.cur = Cur::None;
                        self.skip_src(rest, self.cur_padding, self.cur_offset)?;
                        return Ok(self.gap());
                    }
                    Err(e) => return Err(e),
                },
            }
        }
        Ok(Fill::Ready)
    }

    /// Drops what the buffer holds (it belongs to damaged data) and looks
    /// for the next object signature.
    fn gap(&mut self) -> Fill {
        self.base += self.end as u64;
        self.pos = 0;
        self.end = 0;
        self.resync = true;
        Fill::Gap
    }

    /// Decompresses (or copies) more of the current container into the buffer.
    fn read_container(&mut self) -> Result<(), BlfError> {
        let input = match self.src.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => return Ok(()),
            Err(source) => {
                return Err(BlfError::Io {
                    offset: self.file_pos,
                    source,
                });
            }
        };
        let avail = input.len().min(self.cur_remaining.min(usize::MAX as u64) as usize);
        let input = &input[..avail];
        let out = &mut self.buf[self.end..];
        let (consumed, produced, stream_end) = match self.cur {
            Cur::Stored => {
                if avail == 0 && self.cur_remaining == 0 {
                    (0, 0, true)
                } else {
                    let k = avail.min(out.len());
                    out[..k].copy_from_slice(&input[..k]);
                    (k, k, false)
                }
            }
            _ => {
                let (i0, o0) = (self.inflate.total_in(), self.inflate.total_out());
                let status = self
                    .inflate
                    .decompress(input, out, FlushDecompress::None)
                    .map_err(|e| BlfError::BadContainer {
                        offset: self.cur_offset,
                        what: format!("zlib data: {e}"),
                    })?;
                let consumed = (self.inflate.total_in() - i0) as usize;
                let produced = (self.inflate.total_out() - o0) as usize;
                if consumed == 0 && produced == 0 && status != Status::StreamEnd && avail > 0 {
                    return Err(BlfError::BadContainer {
                        offset: self.cur_offset,
                        what: "the zlib stream makes no progress".to_owned(),
                    });
                }
                (consumed, produced, status == Status::StreamEnd)
            }
        };
        self.src.consume(consumed);
        self.file_pos += consumed as u64;
        self.cur_remaining -= consumed as u64;
        self.end += produced;
        self.cur_out += produced as u64;
        if self.cur_out > MAX_UNCOMPRESSED {
            return Err(BlfError::BadContainer {
                offset: self.cur_offset,
                what: format!("it decompresses to more than {MAX_UNCOMPRESSED} bytes"),
            });
        }
        if stream_end {
            // Done: skip any bytes after the zlib stream, and the padding.
            let rest = self.cur_remaining + self.cur_padding;
            self.cur = Cur::None;
            self.skip_src(rest, self.cur_padding, self.cur_offset)?;
            return Ok(());
        }
        if avail == 0 && produced == 0 {
            if self.cur_remaining == 0 {
                // The object's bytes are all read but zlib wants more.
                return Err(BlfError::BadContainer {
                    offset: self.cur_offset,
                    what: "the compressed data ends before the zlib stream does".to_owned(),
                });
            }
            // The file ends inside the container.
            self.tear(self.cur_offset);
        } else if matches!(self.cur, Cur::Stored) && self.cur_remaining == 0 {
            let pad = self.cur_padding;
            self.cur = Cur::None;
            self.skip_src(pad, pad, self.cur_offset)?;
        }
        Ok(())
    }

    /// The file ends inside the top-level object at `offset`.
    fn tear(&mut self, offset: u64) {
        self.cur = Cur::None;
        self.src_done = true;
        self.end_state = Some(ReadEnd::Truncated {
            offset,
            file_len: self.file_pos,
        });
    }

    /// Skips `n` bytes of the file, the last `pad` of them padding, of the
    /// object at `offset`. A file that ends before the padding is torn there;
    /// one that ends in the padding has simply ended.
    fn skip_src(&mut self, n: u64, pad: u64, offset: u64) -> Result<(), BlfError> {
        let k = skip(&mut self.src, n).map_err(|source| BlfError::Io {
            offset: self.file_pos,
            source,
        })?;
        self.file_pos += k;
        if k < n.saturating_sub(pad) {
            self.tear(offset);
        } else if k < n {
            self.src_done = true;
        }
        Ok(())
    }

    /// Reads top-level objects up to the next log container and starts it.
    /// `Ready`: a container started; `End`: the file ended (cleanly or torn);
    /// `Gap`: damage was skipped (lenient).
    fn next_container(&mut self) -> Result<Fill, BlfError> {
        let mut gap = false;
        loop {
            let offset = self.file_pos;
            let mut h = [0u8; OBJ_BASE_LEN + CONTAINER_HEADER_LEN];
            let n =
                read_upto(&mut self.src, &mut h[..OBJ_BASE_LEN]).map_err(|source| BlfError::Io { offset, source })?;
            self.file_pos += n as u64;
            if n == 0 {
                self.src_done = true;
                return Ok(if gap { Fill::Gap } else { Fill::End });
            }
            if n < OBJ_BASE_LEN {
                if h[..n].iter().all(|&b| b == 0) {
                    // Zero padding at the end of the file.
                    self.src_done = true;
                    return Ok(if gap { Fill::Gap } else { Fill::End });
                }
                self.tear(offset);
                return Ok(Fill::End);
            }
            let Some(base) = ObjBase::parse(&h[..n]) else {
                self.tear(offset);
                return Ok(Fill::End);
            };
            let (header_size, obj_size) = (u64::from(base.header_size), u64::from(base.obj_size));
            let obj_type = base.obj_type;
            let bad = if &h[..4] != OBJ_MAGIC {
                Some("no object signature (LOBJ)".to_owned())
            } else if obj_size < OBJ_BASE_LEN as u64 || obj_size < header_size {
                Some(format!(
                    "object size {obj_size} with header size {header_size}: damaged sizes"
                ))
            } else if obj_size > MAX_CONTAINER {
                Some(format!(
                    "object size {obj_size} exceeds the {MAX_CONTAINER}-byte cap: damaged size"
                ))
            } else if obj_type == LOG_CONTAINER && obj_size < (OBJ_BASE_LEN + CONTAINER_HEADER_LEN) as u64 {
                Some(format!("log container of {obj_size} bytes is shorter than its header"))
            } else {
                None
            };
            if let Some(what) = bad {
                let e = BlfError::BadObject { offset, what };
                if !self.lenient {
                    return Err(e);
                }
                self.note_skip(&e);
                gap = true;
                if !self.scan_src()? {
                    self.src_done = true;
                    return Ok(Fill::Gap);
                }
                continue;
            }
            let padding = obj_size % 4;
            if obj_type != LOG_CONTAINER {
                // A top-level object of another kind: not read.
                let rest = obj_size - OBJ_BASE_LEN as u64 + padding;
                self.skip_src(rest, padding, offset)?;
                if self.src_done {
                    return Ok(if gap { Fill::Gap } else { Fill::End });
                }
                continue;
            }
            let k = read_upto(&mut self.src, &mut h[OBJ_BASE_LEN..]).map_err(|source| BlfError::Io {
                offset: self.file_pos,
                source,
            })?;
            self.file_pos += k as u64;
            let method = u16_at(&h[..OBJ_BASE_LEN + k], OBJ_BASE_LEN).filter(|_| k >= CONTAINER_HEADER_LEN);
            let Some(method) = method else {
                // The file ends inside the container's header.
                self.tear(offset);
                return Ok(Fill::End);
            };
            self.cur_offset = offset;
            self.cur_remaining = obj_size - (OBJ_BASE_LEN + CONTAINER_HEADER_LEN) as u64;
            self.cur_padding = padding;
            self.cur_out = 0;
            let stream_pos = self.base + self.end as u64;
            self.containers = [self.containers[1], (offset, stream_pos)];
            self.cur = match method {
                NO_COMPRESSION => Cur::Stored,
                ZLIB_DEFLATE => {
                    self.inflate.reset(true);
                    Cur::Zlib
                }
                m => {
                    let e = BlfError::BadContainer {
                        offset,
                        what: format!("unknown compression method {m} (0: none and 2: zlib are known)"),
                    };
                    if !self.lenient {
                        return Err(e);
                    }
                    self.note_skip(&e);
                    self.skip_src(self.cur_remaining + padding, padding, offset)?;
                    self.cur = Cur::None;
                    gap = true;
                    continue;
                }
            };
            if matches!(self.cur, Cur::Stored) && self.cur_remaining == 0 {
                self.cur = Cur::None;
                self.skip_src(padding, padding, offset)?;
                continue;
            }
            return Ok(if gap { Fill::Gap } else { Fill::Ready });
        }
    }

    /// Lenient: skips file bytes up to the next `LOBJ` (left unread). False
    /// when the file ends first. A signature that straddles two reads of the
    /// buffered source is missed (the container after it is then skipped too).
    fn scan_src(&mut self) -> Result<bool, BlfError> {
        loop {
            let buf = match self.src.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(BlfError::Io {
                        offset: self.file_pos,
                        source,
                    });
                }
            };
            if buf.is_empty() {
                return Ok(false);
            }
            let (k, found) = match memchr::memmem::find(buf, OBJ_MAGIC) {
                Some(i) => (i, true),
                None => (buf.len(), false),
            };
            self.src.consume(k);
            self.file_pos += k as u64;
            if found {
                return Ok(true);
            }
        }
    }
}

/// Reads until `buf` is full or the source ends; the bytes read.
fn read_upto<R: BufRead>(src: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match src.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Skips up to `n` bytes; the bytes skipped (fewer when the source ends).
fn skip<R: BufRead>(src: &mut R, n: u64) -> io::Result<u64> {
    let mut left = n;
    while left > 0 {
        let buf = match src.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if buf.is_empty() {
            break;
        }
        let k = buf.len().min(left.min(usize::MAX as u64) as usize);
        src.consume(k);
        left -= k as u64;
    }
    Ok(n - left)
}
