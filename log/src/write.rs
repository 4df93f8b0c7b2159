//! Writing a log in any format we write, chosen by the file's extension:
//! `.log` (candump -L), `.asc` (Vector ASC), `.blf` (Vector BLF) and `.mcap`
//! (raw and DBC-decoded channels, [`crate::convert::Converter`]).
//!
//! [`LogWriter`] is one writer over all four, for a program that takes the
//! output format from the user's file name (`srxcan record`);
//! [`RotatingLog`] cuts such a log into numbered files by size or by time
//! without losing or repeating a frame between them.
//!
//! Output goes through a 64 KiB buffer; [`LogWriter::bytes`] counts what has
//! reached the file, so a size limit holds to within that buffer (and, for
//! the compressed formats, one compressed block).

use crate::asc::{AscWriteError, AscWriter};
use crate::blf::{BlfWriteError, BlfWriter};
use crate::candump::{CandumpError, CandumpWriter};
use crate::convert::{ConvertStats, Converter};
use crate::mcap::{FrameDir, McapError, McapWriter, McapWriterOptions};
use srx_dbc::Database;
use srx_protocol::frame::{Frame, Timestamp};
use std::cell::Cell;
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Duration;

/// The output formats, by extension, for errors and help.
pub const WRITE_FORMATS: &str =
    ".log (candump -L), .asc (Vector ASC), .blf (Vector BLF), .mcap (MCAP with raw and decoded channels)";

const BUFFER: usize = 64 * 1024;

/// A format we write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WriteFormat {
    /// `candump -L` text (`.log`).
    Candump,
    /// Vector ASC text (`.asc`).
    Asc,
    /// Vector BLF (`.blf`), compressed containers.
    Blf,
    /// MCAP (`.mcap`): `/can/raw` and `/can/decoded/<Message>`.
    Mcap,
}

impl WriteFormat {
    /// The format `path`'s extension names (case-insensitive), if any.
    pub fn from_path(path: &Path) -> Option<WriteFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "log" => WriteFormat::Candump,
            "asc" => WriteFormat::Asc,
            "blf" => WriteFormat::Blf,
            "mcap" => WriteFormat::Mcap,
            _ => return None,
        })
    }
}

/// Why writing a log failed; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The file could not be created.
    #[error("{path}: cannot create the log: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// The name does not say which format to write.
    #[error("{path}: cannot tell the log format from the name; the formats written are {WRITE_FORMATS}")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// A candump write failed.
    #[error("{path}: {source}")]
    Candump {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        source: CandumpError,
    },
    /// An ASC write failed.
    #[error("{path}: {source}")]
    Asc {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        source: AscWriteError,
    },
    /// A BLF write failed.
    #[error("{path}: {source}")]
    Blf {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        source: BlfWriteError,
    },
    /// An MCAP write failed.
    #[error("{path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        source: McapError,
    },
    /// Flushing the file at the end failed (a full disk).
    #[error("{path}: {source}")]
    Flush {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
}

/// A file that knows its size: the furthest byte written (a writer that
/// seeks back to fill in a header does not count it twice).
struct Counted {
    file: File,
    pos: u64,
    bytes: Rc<Cell<u64>>,
}

impl Write for Counted {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.pos += n as u64;
        if self.pos > self.bytes.get() {
            self.bytes.set(self.pos);
        }
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl Seek for Counted {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.pos = self.file.seek(pos)?;
        Ok(self.pos)
    }
}

type Sink = BufWriter<Counted>;

enum Inner<'db> {
    Candump(CandumpWriter<Sink>),
    Asc(AscWriter<Sink>),
    Blf(Box<BlfWriter<Sink>>),
    Mcap(Box<Converter<'db, Sink>>),
}

/// What a finished log holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WrittenLog {
    /// The file.
    pub path: PathBuf,
    /// Frames written.
    pub frames: u64,
    /// Bytes in the file.
    pub bytes: u64,
    /// The first and last frame's time, if any frame was written.
    pub span: Option<(Timestamp, Timestamp)>,
}

/// One log file being written, in the format its name says.
pub struct LogWriter<'db> {
    inner: Inner<'db>,
    path: PathBuf,
    bytes: Rc<Cell<u64>>,
    frames: u64,
    span: Option<(Timestamp, Timestamp)>,
}

impl<'db> LogWriter<'db> {
    /// Create `path` (replacing a file there) in `format`; `db` decodes the
    /// MCAP's `/can/decoded/*` channels (the other formats ignore it).
    pub fn create(path: &Path, format: WriteFormat, db: &'db Database) -> Result<LogWriter<'db>, WriteError> {
        let file = File::create(path).map_err(|source| WriteError::Create {
            path: path.to_owned(),
            source,
        })?;
        let bytes = Rc::new(Cell::new(0));
        let sink = BufWriter::with_capacity(
            BUFFER,
            Counted {
                file,
                pos: 0,
                bytes: bytes.clone(),
            },
        );
        let p = || path.to_owned();
        let inner = match format {
            WriteFormat::Candump => Inner::Candump(CandumpWriter::new(sink)),
            WriteFormat::Asc => Inner::Asc(AscWriter::new(sink)),
            WriteFormat::Blf => Inner::Blf(Box::new(
                BlfWriter::new(sink).map_err(|source| WriteError::Blf { path: p(), source })?,
            )),
            WriteFormat::Mcap => {
                let w = McapWriter::new(sink, McapWriterOptions::default())
                    .map_err(|source| WriteError::Mcap { path: p(), source })?;
                Inner::Mcap(Box::new(Converter::new(db, w)))
            }
        };
        Ok(LogWriter {
            inner,
            path: path.to_owned(),
            bytes,
            frames: 0,
            span: None,
        })
    }

    /// [`Self::create`] with the format from `path`'s extension.
    pub fn create_by_name(path: &Path, db: &'db Database) -> Result<LogWriter<'db>, WriteError> {
        let format = WriteFormat::from_path(path).ok_or_else(|| WriteError::UnknownFormat { path: path.to_owned() })?;
        Self::create(path, format, db)
    }

    /// Write `frame`, seen at `t` on `iface` (`dir`: `None` is received).
    pub fn write(&mut self, t: Timestamp, iface: &str, frame: &Frame, dir: Option<FrameDir>) -> Result<(), WriteError> {
        let p = || self.path.clone();
        match &mut self.inner {
            Inner::Candump(w) => w
                .write(t, iface, frame)
                .map_err(|source| WriteError::Candump { path: p(), source })?,
            Inner::Asc(w) => w
                .write(t, iface, frame, dir)
                .map_err(|source| WriteError::Asc { path: p(), source })?,
            Inner::Blf(w) => w
                .write(t, iface, frame, dir)
                .map_err(|source| WriteError::Blf { path: p(), source })?,
            Inner::Mcap(w) => w
                .add_with_dir(t, iface, frame, dir)
                .map_err(|source| WriteError::Mcap { path: p(), source })?,
        }
        self.frames += 1;
        self.span = Some(match self.span {
            None => (t, t),
            Some((a, _)) => (a, t),
        });
        Ok(())
    }

    /// Bytes that have reached the file so far (not those still buffered).
    pub fn bytes(&self) -> u64 {
        self.bytes.get()
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write the format's trailer (BLF header counts, MCAP summary), flush
    /// and close the file.
    pub fn finish(self) -> Result<WrittenLog, WriteError> {
        let path = self.path;
        let flush = |mut s: Sink, path: &Path| -> Result<(), WriteError> {
            s.flush().map_err(|source| WriteError::Flush {
                path: path.to_owned(),
                source,
            })
        };
        match self.inner {
            Inner::Candump(w) => {
                let s = w.into_inner().map_err(|source| WriteError::Candump {
                    path: path.clone(),
                    source,
                })?;
                flush(s, &path)?;
            }
            Inner::Asc(w) => {
                let s = w.finish().map_err(|source| WriteError::Asc {
                    path: path.clone(),
                    source,
                })?;
                flush(s, &path)?;
            }
            Inner::Blf(w) => {
                let (s, _) = w.finish().map_err(|source| WriteError::Blf {
                    path: path.clone(),
                    source,
                })?;
                flush(s, &path)?;
            }
            Inner::Mcap(w) => {
                let _: (_, ConvertStats) = w.finish().map_err(|source| WriteError::Mcap {
                    path: path.clone(),
                    source,
                })?;
            }
        }
        Ok(WrittenLog {
            path,
            frames: self.frames,
            bytes: self.bytes.get(),
            span: self.span,
        })
    }
}

/// When [`RotatingLog`] starts the next file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rotation {
    /// One file.
    Never,
    /// Once this many bytes have reached the file.
    Bytes(u64),
    /// Once a frame comes this long after the file's first frame (by the
    /// frames' own timestamps, so a capture rotates by bus time).
    Every(Duration),
}

/// A log cut into numbered files: `OUT` as given with [`Rotation::Never`],
/// else `name-000.ext`, `name-001.ext`, ... beside it. A file is finished and
/// the next created between two frames, so every frame is in exactly one
/// file, in order.
pub struct RotatingLog<'db> {
    base: PathBuf,
    format: WriteFormat,
    db: &'db Database,
    rotation: Rotation,
    index: u32,
    current: Option<LogWriter<'db>>,
    done: Vec<WrittenLog>,
}

impl<'db> RotatingLog<'db> {
    /// Start the first file. The format comes from `base`'s extension.
    pub fn create(base: &Path, db: &'db Database, rotation: Rotation) -> Result<RotatingLog<'db>, WriteError> {
        let format = WriteFormat::from_path(base).ok_or_else(|| WriteError::UnknownFormat { path: base.to_owned() })?;
        let mut log = RotatingLog {
            base: base.to_owned(),
            format,
            db,
            rotation,
            index: 0,
            current: None,
            done: Vec::new(),
        };
        log.current = Some(LogWriter::create(&log.path_of(0), format, db)?);
        Ok(log)
    }

    /// The name of file `index`: the base itself without rotation, else
    /// `stem-NNN.ext` (at least three digits).
    pub fn path_of(&self, index: u32) -> PathBuf {
        rotated_path(&self.base, self.rotation, index)
    }

    /// Write one frame, starting the next file first when the rotation says so.
    pub fn write(&mut self, t: Timestamp, iface: &str, frame: &Frame, dir: Option<FrameDir>) -> Result<(), WriteError> {
        let due = match (&self.current, self.rotation) {
            (Some(w), Rotation::Bytes(n)) => w.frames() > 0 && w.bytes() >= n,
            (Some(w), Rotation::Every(d)) => w
                .span
                .is_some_and(|(first, _)| t.as_nanos().saturating_sub(first.as_nanos()) >= d.as_nanos() as u64),
            _ => false,
        };
        if due {
            self.rotate()?;
        }
        match &mut self.current {
            Some(w) => w.write(t, iface, frame, dir),
            None => Ok(()),
        }
    }

    /// Finish the current file and start the next one now.
    pub fn rotate(&mut self) -> Result<(), WriteError> {
        if let Some(w) = self.current.take() {
            self.done.push(w.finish()?);
        }
        self.index += 1;
        self.current = Some(LogWriter::create(&self.path_of(self.index), self.format, self.db)?);
        Ok(())
    }

    /// Frames written to every file so far.
    pub fn frames(&self) -> u64 {
        self.done.iter().map(|d| d.frames).sum::<u64>() + self.current.as_ref().map_or(0, |w| w.frames())
    }

    /// The file being written now.
    pub fn current_path(&self) -> Option<&Path> {
        self.current.as_ref().map(|w| w.path())
    }

    /// Finish the last file; every file written, in order.
    pub fn finish(mut self) -> Result<Vec<WrittenLog>, WriteError> {
        if let Some(w) = self.current.take() {
            self.done.push(w.finish()?);
        }
        Ok(self.done)
    }
}

/// `base` for file `index` under `rotation` (see [`RotatingLog::path_of`]).
pub fn rotated_path(base: &Path, rotation: Rotation, index: u32) -> PathBuf {
    if rotation == Rotation::Never {
        return base.to_owned();
    }
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match base.extension() {
        Some(ext) => format!("{stem}-{index:03}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{index:03}"),
    };
    base.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::read::LogReader;

    fn db() -> Database {
        Database::parse(srx_protocol::SRX4CH_DBC).unwrap()
    }

    fn frames(n: u64) -> Vec<(Timestamp, Frame)> {
        (0..n)
            .map(|i| {
                let data = [(i & 0xFF) as u8, (i >> 8) as u8, 3, 4];
                (
                    Timestamp(1_700_000_000_000_000_000 + i * 1_000_000),
                    Frame::new((0x100 + i % 7) as u32, &data).unwrap(),
                )
            })
            .collect()
    }

    fn read_all(path: &Path) -> Vec<(Timestamp, Frame)> {
        let mut r = LogReader::open_file(path, false).unwrap();
        let mut out = Vec::new();
        r.for_each(|t, _, f| {
            out.push((t, *f));
            Ok::<(), ()>(())
        })
        .unwrap();
        out
    }

    fn tempdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("srx-write-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn each_format_reads_back_frame_for_frame() {
        let dir = tempdir("formats");
        let db = db();
        let want = frames(500);
        for ext in ["log", "asc", "blf", "mcap"] {
            let path = dir.join(format!("cap.{ext}"));
            let mut w = LogWriter::create_by_name(&path, &db).unwrap();
            for (t, f) in &want {
                w.write(*t, "vcan0", f, None).unwrap();
            }
            let done = w.finish().unwrap();
            assert_eq!(done.frames, 500);
            assert_eq!(done.bytes, std::fs::metadata(&path).unwrap().len(), "{ext}");
            let got = read_all(&path);
            assert_eq!(got.len(), want.len(), "{ext}");
            for ((ta, fa), (tb, fb)) in want.iter().zip(&got) {
                assert_eq!(fa, fb, "{ext}");
                // ASC keeps microseconds, the others nanoseconds.
                assert!(ta.as_nanos().abs_diff(tb.as_nanos()) < 1_000, "{ext}: {ta:?} {tb:?}");
            }
        }
    }

    #[test]
    fn rotation_by_size_and_by_time_loses_and_repeats_no_frame() {
        let dir = tempdir("rotation");
        let db = db();
        let want = frames(20_000);
        for (ext, rotation) in [
            ("log", Rotation::Bytes(100_000)),
            ("blf", Rotation::Bytes(10_000)),
            ("mcap", Rotation::Every(Duration::from_secs(3))),
        ] {
            let base = dir.join(format!("rot.{ext}"));
            let mut log = RotatingLog::create(&base, &db, rotation).unwrap();
            for (t, f) in &want {
                log.write(*t, "vcan0", f, None).unwrap();
            }
            let files = log.finish().unwrap();
            assert!(files.len() >= 3, "{ext}: {} files", files.len());
            assert_eq!(files[0].path, dir.join(format!("rot-000.{ext}")));
            let mut got = Vec::new();
            for f in &files {
                got.extend(read_all(&f.path));
                if let (Rotation::Every(d), Some((a, b))) = (rotation, f.span) {
                    assert!(b.as_nanos() - a.as_nanos() < d.as_nanos() as u64, "{f:?}");
                }
            }
            assert_eq!(got.len(), want.len(), "{ext}");
            assert!(want.iter().zip(&got).all(|(a, b)| a.1 == b.1), "{ext}: frames differ");
        }
    }

    #[test]
    fn names_without_a_known_extension_are_refused_with_the_formats() {
        let e = LogWriter::create_by_name(Path::new("cap.txt"), &db()).err().unwrap();
        assert!(e.to_string().contains(".blf (Vector BLF)"), "{e}");
        assert_eq!(
            rotated_path(Path::new("/x/cap.log"), Rotation::Bytes(1), 12),
            PathBuf::from("/x/cap-012.log")
        );
    }
}
