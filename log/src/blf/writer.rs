//! [`BlfWriter`]: CAN frames written as python-can writes a BLF file.

use super::channel::iface_channel;
use super::object::*;
use super::systemtime::ns_to_systemtime;
use crate::mcap::FrameDir;
use crate::text_line::len_to_dlc;
use flate2::{Compress, Compression, FlushCompress, Status};
use srx_protocol::frame::{Frame, FrameKind, Timestamp};
use std::fmt;
use std::io::{self, Seek, SeekFrom, Write};

/// Unix time of 1990-01-01: earlier first frames are written with no start
/// time (as python-can does), their times as they are.
const MIN_START_SECS: u64 = 631_152_000;

/// What a [`BlfWriter`] wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BlfStats {
    /// Frames written.
    pub frames: u64,
    /// Log containers written.
    pub containers: u64,
    /// Frames earlier than the first frame's time (truncated to the
    /// millisecond), written at that time: BLF times cannot go before the
    /// measurement start.
    pub clamped: u64,
    /// The interfaces and the channels they were given, in order of first use.
    pub channels: Vec<(String, u16)>,
}

/// Errors writing a BLF file.
#[derive(Debug, thiserror::Error)]
pub enum BlfWriteError {
    /// Writing failed (disk full, ...).
    #[error("writing BLF failed: {0}")]
    Io(#[from] io::Error),
    /// Compressing a container failed.
    #[error("compressing a BLF log container failed: {0}")]
    Compress(String),
    /// More interfaces than BLF channels.
    #[error("interface {}: no BLF channel left (at most 65535)", crate::quote::quote(iface))]
    NoChannel {
        /// The interface that found none.
        iface: String,
    },
}

/// Writes CAN frames as a BLF file like python-can's (see the
/// [module docs](super)). Call [`finish`](Self::finish): it writes the last
/// container and the header's sizes and times.
pub struct BlfWriter<W: Write + Seek> {
    out: W,
    /// Objects not yet in a container.
    pending: Vec<u8>,
    zbuf: Vec<u8>,
    deflate: Compress,
    /// Write stored containers.
    stored: bool,
    /// Measurement start \[ns\], once the first frame fixed it.
    start: Option<u64>,
    stop: u64,
    file_size: u64,
    uncompressed: u64,
    objects: u64,
    stats: BlfStats,
    last: usize,
}

impl<W: Write + Seek> fmt::Debug for BlfWriter<W> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BlfWriter")
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl<W: Write + Seek> BlfWriter<W> {
    /// Starts a BLF file in `out` (its header is rewritten by
    /// [`finish`](Self::finish), so `out` must be seekable), with zlib
    /// level 1: about six times as fast as python-can's default level 6
    /// (`cargo bench -p srx-log --bench blf`), for somewhat larger files;
    /// readers see no difference. [`with_level`](Self::with_level) chooses.
    pub fn new(out: W) -> Result<Self, BlfWriteError> {
        Self::with_level(out, 1)
    }

    /// Like [`new`](Self::new) with zlib level `level` (1 fastest ..= 9
    /// smallest); 0 writes stored (uncompressed) containers.
    pub fn with_level(mut out: W, level: u32) -> Result<Self, BlfWriteError> {
        out.write_all(&[0u8; FILE_HEADER_LEN])?;
        Ok(BlfWriter {
            out,
            pending: Vec::with_capacity(CONTAINER_LEN + 256),
            zbuf: Vec::with_capacity(CONTAINER_LEN + CONTAINER_LEN / 8 + 1024),
            deflate: Compress::new(Compression::new(level.min(9)), true),
            stored: level == 0,
            start: None,
            stop: 0,
            file_size: FILE_HEADER_LEN as u64,
            uncompressed: FILE_HEADER_LEN as u64,
            objects: 0,
            stats: BlfStats::default(),
            last: usize::MAX,
        })
    }

    /// What was written so far.
    pub fn stats(&self) -> &BlfStats {
        &self.stats
    }

    fn channel(&mut self, iface: &str) -> Result<u16, BlfWriteError> {
        if let Some((name, c)) = self.stats.channels.get(self.last)
            && name == iface
        {
            return Ok(*c);
        }
        if let Some(i) = self.stats.channels.iter().position(|(n, _)| n == iface) {
            self.last = i;
            return Ok(self.stats.channels[i].1);
        }
        let c = match iface_channel(iface) {
            Some(c) => c,
            None => (1..=u16::MAX)
                .find(|c| !self.stats.channels.iter().any(|(_, k)| k == c))
                .ok_or_else(|| BlfWriteError::NoChannel {
                    iface: iface.to_owned(),
                })?,
        };
        self.stats.channels.push((iface.to_owned(), c));
        self.last = self.stats.channels.len() - 1;
        Ok(c)
    }

    /// Adds one frame seen at `t` on `iface`; `dir` `None` is written as received.
    pub fn write(
        &mut self,
        t: Timestamp,
        iface: &str,
        frame: &Frame,
        dir: Option<FrameDir>,
    ) -> Result<(), BlfWriteError> {
        let channel = self.channel(iface)?;
        let t = t.as_nanos();
        let start = *self.start.get_or_insert(if t / 1_000_000_000 < MIN_START_SECS {
            0
        } else {
            t - t % 1_000_000
        });
        if t < start {
            self.stats.clamped += 1;
        }
        self.stop = self.stop.max(t);
        let rel = t.saturating_sub(start);
        let mut raw_id = frame.id;
        if frame.extended {
            raw_id |= CAN_MSG_EXT;
        }
        let mut flags = if dir == Some(FrameDir::Tx) { DIR_TX } else { 0 };
        let mut body = [0u8; 84];
        let (obj_type, body_len) = match frame.kind {
            FrameKind::Data | FrameKind::Remote => {
                if frame.kind == FrameKind::Remote {
                    flags |= REMOTE_FLAG;
                }
                body[0..2].copy_from_slice(&channel.to_le_bytes());
                body[2] = flags;
                body[3] = frame.len8_dlc().unwrap_or(frame.len() as u8);
                body[4..8].copy_from_slice(&raw_id.to_le_bytes());
                body[8..8 + frame.data().len()].copy_from_slice(frame.data());
                (CAN_MESSAGE, 16)
            }
            FrameKind::Error => {
                body[0..2].copy_from_slice(&channel.to_le_bytes());
                body[10] = frame.len() as u8;
                body[16..20].copy_from_slice(&frame.id.to_le_bytes());
                body[24..24 + frame.data().len()].copy_from_slice(frame.data());
                (CAN_ERROR_EXT, 32)
            }
            FrameKind::Fd => {
                body[0..2].copy_from_slice(&channel.to_le_bytes());
                body[2] = flags;
                body[3] = len_to_dlc(frame.len());
                body[4..8].copy_from_slice(&raw_id.to_le_bytes());
                let mut fdf = EDL;
                if frame.fd_flags & 1 != 0 {
                    fdf |= BRS;
                }
                if frame.fd_flags & 2 != 0 {
                    fdf |= ESI;
                }
                body[13] = fdf;
                body[14] = frame.len() as u8;
                body[20..20 + frame.len()].copy_from_slice(frame.data());
                (CAN_FD_MESSAGE, 84)
            }
        };
        let obj_size = (OBJ_V1_LEN + body_len) as u32;
        let p = &mut self.pending;
        p.extend_from_slice(OBJ_MAGIC);
        p.extend_from_slice(&(OBJ_V1_LEN as u16).to_le_bytes());
        p.extend_from_slice(&1u16.to_le_bytes());
        p.extend_from_slice(&obj_size.to_le_bytes());
        p.extend_from_slice(&obj_type.to_le_bytes());
        p.extend_from_slice(&TIME_ONE_NANS.to_le_bytes());
        p.extend_from_slice(&[0u8; 4]); // client index, object version
        p.extend_from_slice(&rel.to_le_bytes());
        p.extend_from_slice(&body[..body_len]);
        // Padding as python-can writes it (all these sizes are multiples of 4).
        p.resize(p.len() + body_len % 4, 0);
        self.objects += 1;
        self.stats.frames += 1;
        while self.pending.len() >= CONTAINER_LEN {
            self.flush_container(CONTAINER_LEN)?;
        }
        Ok(())
    }

    /// Compresses the first `len` pending bytes into one container.
    fn flush_container(&mut self, len: usize) -> Result<(), BlfWriteError> {
        if len == 0 {
            return Ok(());
        }
        self.zbuf.clear();
        self.deflate.reset();
        let input = &self.pending[..len];
        let mut consumed = 0usize;
        if self.stored {
            self.zbuf.extend_from_slice(input);
        }
        while !self.stored {
            if self.zbuf.capacity() - self.zbuf.len() < 1024 {
                self.zbuf.reserve(len / 4 + 1024);
            }
            let i0 = self.deflate.total_in();
            let status = self
                .deflate
                .compress_vec(&input[consumed..], &mut self.zbuf, FlushCompress::Finish)
                .map_err(|e| BlfWriteError::Compress(e.to_string()))?;
            consumed += (self.deflate.total_in() - i0) as usize;
            if status == Status::StreamEnd {
                break;
            }
        }
        let obj_size = (OBJ_BASE_LEN + CONTAINER_HEADER_LEN + self.zbuf.len()) as u32;
        let mut h = [0u8; OBJ_BASE_LEN + CONTAINER_HEADER_LEN];
        h[..4].copy_from_slice(OBJ_MAGIC);
        h[4..6].copy_from_slice(&(OBJ_BASE_LEN as u16).to_le_bytes());
        h[6..8].copy_from_slice(&1u16.to_le_bytes());
        h[8..12].copy_from_slice(&obj_size.to_le_bytes());
        h[12..16].copy_from_slice(&LOG_CONTAINER.to_le_bytes());
        let method = if self.stored { NO_COMPRESSION } else { ZLIB_DEFLATE };
        h[16..18].copy_from_slice(&method.to_le_bytes());
        h[24..28].copy_from_slice(&(len as u32).to_le_bytes());
        self.out.write_all(&h)?;
        self.out.write_all(&self.zbuf)?;
        let pad = [0u8; 3];
        self.out.write_all(&pad[..obj_size as usize % 4])?;
        self.file_size += u64::from(obj_size) + u64::from(obj_size % 4);
        self.uncompressed += (OBJ_BASE_LEN + CONTAINER_HEADER_LEN + len) as u64;
        self.pending.drain(..len);
        self.stats.containers += 1;
        Ok(())
    }

    /// Writes the last container and the file header; returns the output
    /// and what was written.
    pub fn finish(mut self) -> Result<(W, BlfStats), BlfWriteError> {
        let len = self.pending.len();
        self.flush_container(len)?;
        let mut h = [0u8; FILE_HEADER_LEN];
        h[..4].copy_from_slice(BLF_MAGIC);
        h[4..8].copy_from_slice(&(FILE_HEADER_LEN as u32).to_le_bytes());
        // Application id 0 (unknown) 0.0.0; binary log format 2.6.8.1, as python-can writes.
        h[12..16].copy_from_slice(&[2, 6, 8, 1]);
        h[16..24].copy_from_slice(&self.file_size.to_le_bytes());
        h[24..32].copy_from_slice(&self.uncompressed.to_le_bytes());
        h[32..36].copy_from_slice(&(self.objects.min(u64::from(u32::MAX)) as u32).to_le_bytes());
        let (start, stop) = match self.start {
            Some(s) if s > 0 => (ns_to_systemtime(s), ns_to_systemtime(self.stop)),
            _ => ([0; 8], [0; 8]),
        };
        for (i, v) in start.iter().chain(stop.iter()).enumerate() {
            h[40 + 2 * i..42 + 2 * i].copy_from_slice(&v.to_le_bytes());
        }
        self.out.seek(SeekFrom::Start(0))?;
        self.out.write_all(&h)?;
        self.out.seek(SeekFrom::End(0))?;
        self.out.flush()?;
        Ok((self.out, self.stats))
    }
}
