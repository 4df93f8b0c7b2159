//! The block layer: the file read at offsets, each block's header, links,
//! data section and text checked against the file's length.

use super::error::{MdfError, bad_block};
use crate::le_bytes::{f64_at, u16_at, u32_at, u64_at, uint_le};
use std::io::{self, Read, Seek, SeekFrom};

/// Block header: id, reserved, length, link count.
pub(super) const BLOCK_HEADER: u64 = 24;
/// Bytes of a name read (longer names are not those of bus logging).
const MAX_NAME: usize = 128;

/// The file, with its length and the position of the last read (to seek
/// only when needed).
pub(super) struct Src<R> {
    pub(super) r: R,
    pub(super) pos: u64,
    pub(super) len: u64,
}

impl<R: Read + Seek> Src<R> {
    /// Reads up to `buf.len()` bytes at `offset`; the bytes read (fewer at
    /// the end of the file).
    pub(super) fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> Result<usize, MdfError> {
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
    pub(super) fn header(&mut self, offset: u64, want: &[&[u8; 2]]) -> Result<Head, MdfError> {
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
    pub(super) fn header_torn(&mut self, offset: u64, want: &[&[u8; 2]]) -> Result<(Head, bool), MdfError> {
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
        let (Some(len), Some(links)) = (u64_at(&h, 8), u64_at(&h, 16)) else {
            return Err(MdfError::Truncated {
                offset,
                file_len: self.len,
            });
        };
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
    pub(super) fn link(&mut self, h: &Head, i: u64) -> Result<u64, MdfError> {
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
    pub(super) fn links<const N: usize>(&mut self, h: &Head) -> Result<[u64; N], MdfError> {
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
        for (v, link) in out.iter_mut().zip(b.chunks_exact(8)) {
            *v = uint_le(link);
        }
        Ok(out)
    }

    /// The data section of `h` (after its links), its first `buf.len()`
    /// bytes, zero-padded; errors when the section is shorter than `need`.
    pub(super) fn data(&mut self, h: &Head, buf: &mut [u8], need: usize) -> Result<(), MdfError> {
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
    pub(super) fn text(&mut self, offset: u64) -> Result<String, MdfError> {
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

/// The numbers of a block's data section as [`Src::data`] read them, by
/// byte offset; one past the bytes read is an error naming the block.
pub(super) struct BlockData<'a> {
    block: u64,
    bytes: &'a [u8],
}

impl<'a> BlockData<'a> {
    /// The data `bytes` read of block `h`.
    pub(super) fn new(h: &Head, bytes: &'a [u8]) -> Self {
        BlockData { block: h.offset, bytes }
    }

    pub(super) fn u16(&self, at: usize) -> Result<u16, MdfError> {
        self.field(at, u16_at(self.bytes, at))
    }

    pub(super) fn u32(&self, at: usize) -> Result<u32, MdfError> {
        self.field(at, u32_at(self.bytes, at))
    }

    pub(super) fn u64(&self, at: usize) -> Result<u64, MdfError> {
        self.field(at, u64_at(self.bytes, at))
    }

    pub(super) fn f64(&self, at: usize) -> Result<f64, MdfError> {
        self.field(at, f64_at(self.bytes, at))
    }

    fn field<T>(&self, at: usize, v: Option<T>) -> Result<T, MdfError> {
        v.ok_or_else(|| {
            bad_block(
                self.block,
                format!(
                    "a field at byte {at} lies past the {} bytes of data read",
                    self.bytes.len()
                ),
            )
        })
    }
}

/// A block header.
#[derive(Clone, Copy, Debug)]
pub(super) struct Head {
    pub(super) offset: u64,
    pub(super) id: [u8; 2],
    pub(super) len: u64,
    pub(super) links: u64,
}
