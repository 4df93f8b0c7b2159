//! The formats as the one reader drives them: each format's reader behind
//! [`FormatSource`], with the state only that format needs (the interface
//! names of BLF and MDF channels, MCAP's lenient skips, where a file was
//! torn). [`crate::read::LogReader`] holds one and knows no format's details.

use crate::blf::{self, BlfError, BlfReader};
use crate::candump::{CandumpReader, LineErrorKind};
use crate::mcap::FrameDir;
use crate::mcap::{self, McapError, McapFrameReader};
use crate::mf4::{self, MdfError, MdfReader};
use crate::read::{LogError, LogFormat, LogRecord, MCAP_IFACE, Place, ReadEnd};
use crate::text::{TextFormat, TextReader};
use srx_protocol::frame::{Frame, Timestamp};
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
    /// Event lines or records that carry no frame, skipped so far, by kind
    /// (what the kind is, how many); only ASC counts them.
    fn events(&self) -> Vec<(&'static str, u64)> {
        Vec::new()
    }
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
    fn events(&self) -> Vec<(&'static str, u64)> {
        self.0.asc_events().into_iter().map(|(k, n)| (k.name(), n)).collect()
    }
}

/// One frame of a log that numbers its channels, as [`ChannelLog`] gives it.
pub(crate) struct ChannelFrame<C> {
    t: Timestamp,
    channel: C,
    frame: Frame,
    dir: Option<FrameDir>,
    place: Place,
}

/// What the readers of BLF and MDF share: frames on numbered channels, named
/// as python-can names them, damaged parts skipped in lenient mode, and an
/// end that may be torn.
pub(crate) trait ChannelLog {
    /// How the format numbers a channel.
    type Channel: PartialEq + Copy;
    /// The reader's error.
    type Error;
    /// The format.
    const FORMAT: LogFormat;
    /// The next frame.
    fn next_frame(&mut self) -> Option<Result<ChannelFrame<Self::Channel>, Self::Error>>;
    /// The interface name of a channel.
    fn iface(channel: Self::Channel) -> String;
    /// Where the file was torn, when the error says it was.
    fn torn_at(e: &Self::Error) -> Option<(u64, u64)>;
    /// Where the file was torn, when it ended early.
    fn torn_end(&self) -> Option<(u64, u64)>;
    /// The error as the one reader reports it.
    fn log_error(name: &str, e: Self::Error) -> LogError;
    /// Damaged parts skipped (lenient mode).
    fn skipped(&self) -> u64;
    /// Where and why the last skip happened.
    fn last_skipped(&self) -> Option<&str>;
}

/// Vector BLF: channel `c` is interface `can{c-1}`.
impl<R: BufRead> ChannelLog for BlfReader<R> {
    type Channel = u16;
    type Error = BlfError;
    const FORMAT: LogFormat = LogFormat::Blf;
    fn next_frame(&mut self) -> Option<Result<ChannelFrame<u16>, BlfError>> {
        Some(BlfReader::next_frame(self)?.map(|f| ChannelFrame {
            t: f.t,
            channel: f.channel,
            frame: f.frame,
            dir: Some(f.dir),
            place: Place::Blf {
                container: f.container,
                offset: f.offset,
            },
        }))
    }
    fn iface(channel: u16) -> String {
        blf::channel_iface(channel)
    }
    fn torn_at(e: &BlfError) -> Option<(u64, u64)> {
        match *e {
            BlfError::Truncated { offset, file_len } => Some((offset, file_len)),
            _ => None,
        }
    }
    fn torn_end(&self) -> Option<(u64, u64)> {
        self.end().and_then(ReadEnd::truncation)
    }
    fn log_error(name: &str, source: BlfError) -> LogError {
        LogError::Blf {
            name: name.to_owned(),
            source,
        }
    }
    fn skipped(&self) -> u64 {
        BlfReader::skipped(self)
    }
    fn last_skipped(&self) -> Option<&str> {
        BlfReader::last_skipped(self)
    }
}

/// ASAM MDF 4: bus channel `n` is interface `can{n}`.
impl<R: Read + Seek> ChannelLog for MdfReader<R> {
    type Channel = Option<u32>;
    type Error = MdfError;
    const FORMAT: LogFormat = LogFormat::Mf4;
    fn next_frame(&mut self) -> Option<Result<ChannelFrame<Option<u32>>, MdfError>> {
        Some(MdfReader::next_frame(self)?.map(|f| ChannelFrame {
            t: f.t,
            channel: f.channel,
            frame: f.frame,
            dir: f.dir,
            place: Place::Mdf {
                block: f.block,
                record: f.record,
            },
        }))
    }
    fn iface(channel: Option<u32>) -> String {
        mf4::mdf_iface(channel)
    }
    fn torn_at(e: &MdfError) -> Option<(u64, u64)> {
        match *e {
            MdfError::Truncated { offset, file_len } => Some((offset, file_len)),
            _ => None,
        }
    }
    fn torn_end(&self) -> Option<(u64, u64)> {
        self.end().and_then(ReadEnd::truncation)
    }
    fn log_error(name: &str, source: MdfError) -> LogError {
        LogError::Mdf {
            name: name.to_owned(),
            source,
        }
    }
    fn skipped(&self) -> u64 {
        MdfReader::skipped(self)
    }
    fn last_skipped(&self) -> Option<&str> {
        MdfReader::last_skipped(self)
    }
}

/// A BLF or MDF log as a [`FormatSource`]: its reader, the names of the
/// channels seen and where the file was torn.
pub(crate) struct ChannelSource<L: ChannelLog> {
    reader: L,
    ifaces: IfaceNames<L::Channel>,
    truncation: Option<(u64, u64)>,
}

impl<L: ChannelLog> ChannelSource<L> {
    pub(crate) fn new(reader: L) -> Self {
        ChannelSource {
            reader,
            ifaces: IfaceNames::new(),
            truncation: None,
        }
    }
}

impl<L: ChannelLog> FormatSource for ChannelSource<L> {
    fn format(&self) -> LogFormat {
        L::FORMAT
    }
    fn next_record(&mut self, name: &str) -> Option<Result<LogRecord<'_>, LogError>> {
        match self.reader.next_frame() {
            Some(Ok(f)) => Some(Ok(LogRecord {
                t: f.t,
                iface: self.ifaces.get(f.channel, L::iface),
                frame: f.frame,
                dir: f.dir,
                place: f.place,
            })),
            Some(Err(e)) => {
                if let Some(torn) = L::torn_at(&e) {
                    self.truncation = Some(torn);
                }
                Some(Err(L::log_error(name, e)))
            }
            None => {
                if let Some(torn) = self.reader.torn_end() {
                    self.truncation = Some(torn);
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
