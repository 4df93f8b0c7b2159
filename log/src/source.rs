//! The formats as the one reader drives them: each format's reader behind
//! [`FormatSource`], with the state only that format needs (the interface
//! names of BLF and MDF channels, MCAP's lenient skips, where a file was
//! torn). [`crate::read::LogReader`] holds one and knows no format's details.

use crate::blf::{self, BlfError, BlfReader};
use crate::candump::{CandumpReader, LineErrorKind};
use crate::mcap::{self, McapError, McapFrameReader};
use crate::mf4::{self, MdfError, MdfReader};
use crate::read::{LogError, LogFormat, LogRecord, MCAP_IFACE, Place};
use crate::text::{TextFormat, TextReader};
use std::io::{BufRead, Read, Seek};

/// One format's reader as [`LogReader`](crate::read::LogReader) drives it.
pub(crate) trait FormatSource {
    /// The format read.
    fn format(&self) -> LogFormat;
    /// The next record, `None` at the end; `name` is the log's name for
    /// errors. After `None` or an error the reader is not asked again.
    fn next_record(&mut self, name: &str) -> Option<Result<LogRecord<'_>, LogError>>;
    /// Bad lines, messages, objects or records skipped so far (lenient mode).
    fn skipped(&self) -> u64;
    /// Where and why the last skip happened.
    fn last_skipped(&self) -> Option<String>;
    /// For a file that ended early: `(offset of the torn record, file length)`.
    fn truncation(&self) -> Option<(u64, u64)>;
}

/// The interface names of the channels of a log that numbers them (BLF,
/// MDF), each made once; the channel of the frame before is found without a
/// search, since most logs have one.
struct IfaceNames<K> {
    names: Vec<(K, String)>,
    last: usize,
}

impl<K: PartialEq + Copy> IfaceNames<K> {
    fn new() -> Self {
        IfaceNames {
            names: Vec::new(),
            last: 0,
        }
    }

    /// The name of channel `key`, made by `name_of` the first time.
    fn get(&mut self, key: K, name_of: impl FnOnce(K) -> String) -> &str {
        if self.names.get(self.last).is_none_or(|(k, _)| *k != key) {
            self.last = match self.names.iter().position(|(k, _)| *k == key) {
                Some(i) => i,
                None => {
                    self.names.push((key, name_of(key)));
                    self.names.len() - 1
                }
            };
        }
        self.names.get(self.last).map_or("", |(_, n)| n.as_str())
    }
}

/// `candump -L` logs.
pub(crate) struct CandumpSource<R>(pub(crate) CandumpReader<R>);

impl<R: BufRead> FormatSource for CandumpSource<R> {
    fn format(&self) -> LogFormat {
        LogFormat::Candump
    }
    fn next_record(&mut self, name: &str) -> Option<Result<LogRecord<'_>, LogError>> {
        Some(match self.0.next_numbered()? {
            Ok((line, rec)) => Ok(LogRecord {
                t: rec.t,
                iface: rec.iface,
                frame: rec.frame,
                dir: None,
                place: Place::Line(line),
            }),
            Err(source) => Err(LogError::Candump {
                name: name.to_owned(),
                source,
            }),
        })
    }
    fn skipped(&self) -> u64 {
        self.0.skipped()
    }
    fn last_skipped(&self) -> Option<String> {
        self.0
            .last_skipped()
            .map(|(line, kind): (u64, LineErrorKind)| format!("line {line}: {kind}"))
    }
    fn truncation(&self) -> Option<(u64, u64)> {
        None
    }
}

/// The text formats of other tools: Vector ASC, PEAK TRC, python-can CSV.
pub(crate) struct TextSource<R>(pub(crate) TextReader<R>);

impl<R: BufRead> FormatSource for TextSource<R> {
    fn format(&self) -> LogFormat {
        match self.0.format() {
            TextFormat::Asc => LogFormat::Asc,
            TextFormat::Trc => LogFormat::Trc,
            TextFormat::Csv => LogFormat::Csv,
        }
    }
    fn next_record(&mut self, name: &str) -> Option<Result<LogRecord<'_>, LogError>> {
        Some(match self.0.next_numbered()? {
            Ok((line, rec)) => Ok(LogRecord {
                t: rec.t,
                iface: rec.iface,
                frame: rec.frame,
                dir: rec.dir,
                place: Place::Line(line),
            }),
            Err(source) => Err(LogError::Text {
                name: name.to_owned(),
                source,
            }),
        })
    }
    fn skipped(&self) -> u64 {
        self.0.skipped()
    }
    fn last_skipped(&self) -> Option<String> {
        self.0.last_skipped().map(|(line, kind)| format!("line {line}: {kind}"))
    }
    fn truncation(&self) -> Option<(u64, u64)> {
        None
    }
}

/// Vector BLF: channel `c` is interface `can{c-1}`.
pub(crate) struct BlfSource<R: BufRead> {
    reader: BlfReader<R>,
    ifaces: IfaceNames<u16>,
    truncation: Option<(u64, u64)>,
}

impl<R: BufRead> BlfSource<R> {
    pub(crate) fn new(reader: BlfReader<R>) -> Self {
        BlfSource {
            reader,
            ifaces: IfaceNames::new(),
            truncation: None,
        }
    }
}

impl<R: BufRead> FormatSource for BlfSource<R> {
    fn format(&self) -> LogFormat {
        LogFormat::Blf
    }
    fn next_record(&mut self, name: &str) -> Option<Result<LogRecord<'_>, LogError>> {
        match self.reader.next_frame() {
            Some(Ok(f)) => Some(Ok(LogRecord {
                t: f.t,
                iface: self.ifaces.get(f.channel, blf::channel_iface),
                frame: f.frame,
                dir: Some(f.dir),
                place: Place::Blf {
                    container: f.container,
                    offset: f.offset,
                },
            })),
            Some(Err(source)) => {
                if let BlfError::Truncated { offset, file_len } = source {
                    self.truncation = Some((offset, file_len));
                }
                Some(Err(LogError::Blf {
                    name: name.to_owned(),
                    source,
                }))
            }
            None => {
                if let Some(blf::ReadEnd::Truncated { offset, file_len }) = self.reader.end() {
                    self.truncation = Some((offset, file_len));
                }
                None
            }
        }
    }
    fn skipped(&self) -> u64 {
        self.reader.skipped()
    }
    fn last_skipped(&self) -> Option<String> {
        self.reader.last_skipped().map(str::to_owned)
    }
    fn truncation(&self) -> Option<(u64, u64)> {
        self.truncation
    }
}

/// ASAM MDF 4: bus channel `n` is interface `can{n}`.
pub(crate) struct MdfSource<R: Read + Seek> {
    reader: MdfReader<R>,
    ifaces: IfaceNames<Option<u32>>,
    truncation: Option<(u64, u64)>,
}

impl<R: Read + Seek> MdfSource<R> {
    pub(crate) fn new(reader: MdfReader<R>) -> Self {
        MdfSource {
            reader,
            ifaces: IfaceNames::new(),
            truncation: None,
        }
    }
}

impl<R: Read + Seek> FormatSource for MdfSource<R> {
    fn format(&self) -> LogFormat {
        LogFormat::Mf4
    }
    fn next_record(&mut self, name: &str) -> Option<Result<LogRecord<'_>, LogError>> {
        match self.reader.next_frame() {
            Some(Ok(f)) => Some(Ok(LogRecord {
                t: f.t,
                iface: self.ifaces.get(f.channel, mf4::mdf_iface),
                frame: f.frame,
                dir: f.dir,
                place: Place::Mdf {
                    block: f.block,
                    record: f.record,
                },
            })),
            Some(Err(source)) => {
                if let MdfError::Truncated { offset, file_len } = source {
                    self.truncation = Some((offset, file_len));
                }
                Some(Err(LogError::Mdf {
                    name: name.to_owned(),
                    source,
                }))
            }
            None => {
                if let Some(mf4::ReadEnd::Truncated { offset, file_len }) = self.reader.end() {
                    self.truncation = Some((offset, file_len));
                }
                None
            }
        }
    }
    fn skipped(&self) -> u64 {
        self.reader.skipped()
    }
    fn last_skipped(&self) -> Option<String> {
        self.reader.last_skipped().map(str::to_owned)
    }
    fn truncation(&self) -> Option<(u64, u64)> {
        self.truncation
    }
}

/// Our MCAP recordings' `/can/raw` channel. In lenient mode a bad message is
/// skipped and a file torn after its last message (only the summary
/// missing) is read to its end; in strict mode a torn data section is a
/// [`LogError::Truncated`] after the last complete chunk's frames.
pub(crate) struct McapSource<R: Read> {
    reader: McapFrameReader<R>,
    lenient: bool,
    skipped: u64,
    last_skip: Option<String>,
    truncation: Option<(u64, u64)>,
}

impl<R: Read> McapSource<R> {
    pub(crate) fn new(reader: McapFrameReader<R>, lenient: bool) -> Self {
        McapSource {
            reader,
            lenient,
            skipped: 0,
            last_skip: None,
            truncation: None,
        }
    }
}

impl<R: BufRead> FormatSource for McapSource<R> {
    fn format(&self) -> LogFormat {
        LogFormat::Mcap
    }
    fn next_record(&mut self, name: &str) -> Option<Result<LogRecord<'_>, LogError>> {
        loop {
            match self.reader.next_message() {
                Some(Ok(m)) => {
                    return Some(Ok(LogRecord {
                        t: m.t,
                        iface: MCAP_IFACE,
                        frame: m.frame,
                        dir: m.dir,
                        place: Place::Mcap {
                            offset: m.offset,
                            sequence: m.sequence,
                        },
                    }));
                }
                Some(Err(e @ McapError::BadFrame { .. })) if self.lenient => {
                    self.skipped += 1;
                    self.last_skip = Some(e.to_string());
                }
                Some(Err(source)) => {
                    return Some(Err(LogError::Mcap {
                        name: name.to_owned(),
                        source,
                    }));
                }
                None => {
                    if let Some(mcap::ReadEnd::Truncated {
                        offset,
                        file_len,
                        data_end_seen,
                    }) = self.reader.end()
                    {
                        self.truncation = Some((offset, file_len));
                        // Only the summary missing: every message was read.
                        if !self.lenient && !data_end_seen {
                            return Some(Err(LogError::Truncated {
                                name: name.to_owned(),
                                offset,
                                file_len,
                            }));
                        }
                    }
                    return None;
                }
            }
        }
    }
    fn skipped(&self) -> u64 {
        self.skipped
    }
    fn last_skipped(&self) -> Option<String> {
        self.last_skip.clone()
    }
    fn truncation(&self) -> Option<(u64, u64)> {
        self.truncation
    }
}
