//! The run-time DBC database: load any DBC file (parsed with can-dbc 10),
//! look messages up by id and decode frames into named signal values and
//! value-table labels, with the same codec (`srx_protocol::codec`) the
//! generated types use. The generator ([`codegen`](crate::codegen)) loads
//! `dbc/srx4ch.dbc` through this same module, so the generated code and the
//! run-time decoder cannot disagree on a layout.
//!
//! - [`Database::parse`] / [`Database::from_file`]: load and validate (every
//!   signal inside its payload, no overlapping bits, lengths 1..=64, float
//!   signals 32/64 bits, no duplicate ids or names). Errors name line and column.
//! - [`Database::message`]: the [`MessageDef`] of an id (`None` if unknown).
//! - [`Database::decode`]: a frame to a [`Decoded`] view that yields
//!   [`SignalValue`]s lazily: no allocation per frame.
//! - CAN FD: a message is FD ([`MessageDef::fd`]) when its `VFrameFormat`
//!   attribute says `StandardCAN_FD` or `ExtendedCAN_FD` (the enum index 14
//!   or 15 that Vector's tools and cantools write, or the name), or when it
//!   is longer than 8 bytes; `CANFD_BRS` (enum `"0"`, `"1"`, by Vector's
//!   default on) gives its bit rate switch ([`MessageDef::brs`]). The `BO_` line's
//!   length is in bytes; [`MessageDef::dlc`] is the DLC code (9..=15 for
//!   12..=64 bytes).

use crate::quote::{quote, quote_cut};
use srx_protocol::codec::{ByteOrder, SignalSpec, ValueType};
use srx_protocol::frame::Frame;
use std::collections::HashMap;
use std::fmt;
use std::path::Path;

/// How a signal takes part in multiplexing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Multiplex {
    /// Always present.
    Plain,
    /// The multiplexer switch (`M`).
    Multiplexor,
    /// Present when the switch has this value (`mN`).
    Multiplexed(u64),
}

/// One signal of a message.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalDef {
    /// Name: the `SystemSignalLongSymbol` attribute if the DBC gives one
    /// (CANdb++ writes names longer than 32 characters there), else as in
    /// the `SG_` line.
    pub name: String,
    /// Bit layout, scaling and range, for [`crate::codec`].
    pub spec: SignalSpec,
    /// Unit string (may be empty).
    pub unit: String,
    /// Value table (`VAL_`), sorted by raw value.
    pub values: Vec<(i64, String)>,
    /// Multiplexing role as the `SG_` line writes it (a signal that an
    /// `SG_MUL_VAL_` line selects is [`Multiplex::Multiplexed`] even if its
    /// line has no `mN`).
    pub multiplex: Multiplex,
    /// The switch that selects this signal (index into its message's
    /// `signals`): the message's multiplexor for an `mN` signal, the one
    /// `SG_MUL_VAL_` names under extended multiplexing (which may itself be
    /// selected by another: cascaded multiplexors). `None`: always present.
    pub mux_switch: Option<usize>,
    /// The switch's raw values that select this signal, as inclusive
    /// ranges, sorted (`mN` alone: `[(N, N)]`; `SG_MUL_VAL_ ... 0-0, 3-5`:
    /// `[(0, 0), (3, 5)]`). Empty when `mux_switch` is `None`.
    pub mux_ranges: Vec<(u64, u64)>,
    /// Receiving nodes.
    pub receivers: Vec<String>,
    /// `CM_ SG_` comment.
    pub comment: Option<String>,
    /// Decimal places that write every value of this signal exactly (from the
    /// decimal digits of factor and offset); `None` for float signals or
    /// scalings that are not short decimals. Lets tools print `0.001`-scaled
    /// values as `1.5`, not `1.5000000000000002`.
    pub decimals: Option<u8>,
    /// 1-based line of the `SG_` definition in the DBC text.
    pub line: usize,
}

impl SignalDef {
    /// The value-table label of a raw value (`raw` as the signal's signedness reads it).
    pub fn label(&self, raw: i64) -> Option<&str> {
        self.values
            .binary_search_by_key(&raw, |(v, _)| *v)
            .ok()
            .map(|i| self.values[i].1.as_str())
    }
}

/// One message (frame layout) of the database.
#[derive(Clone, Debug, PartialEq)]
pub struct MessageDef {
    /// Bare identifier (no flag bits).
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// Name: the `SystemMessageLongSymbol` attribute if the DBC gives one,
    /// else as in the `BO_` line.
    pub name: String,
    /// Payload length in bytes (the DBC's DLC): what the signals need;
    /// frames may be longer (the rest is ignored), not shorter.
    pub size: usize,
    /// A CAN FD message (`VFrameFormat` `StandardCAN_FD` / `ExtendedCAN_FD`,
    /// or longer than 8 bytes).
    pub fd: bool,
    /// An FD message sent with the bit rate switch (`CANFD_BRS` 1, the
    /// default); always false for classic messages.
    pub brs: bool,
    /// Transmitting node.
    pub transmitter: Option<String>,
    /// `GenMsgCycleTime` (message attribute or its default); `None` if 0 or absent.
    pub cycle_time_ms: Option<u32>,
    /// Signals in DBC order.
    pub signals: Vec<SignalDef>,
    /// `CM_ BO_` comment.
    pub comment: Option<String>,
    /// 1-based line of the `BO_` definition.
    pub line: usize,
    /// Position in [`Database::messages`].
    pub index: usize,
    /// Index of the multiplexer switch signal, if the message is
    /// multiplexed: the first `M` signal that no other selects (under
    /// extended multiplexing the root of the switches).
    pub multiplexor: Option<usize>,
}

impl MessageDef {
    /// The length of the frames of this message on the wire \[bytes\]: its
    /// size, padded up to the next CAN FD length when no DLC encodes it.
    pub fn frame_len(&self) -> usize {
        srx_protocol::frame::fd_padded_len(self.size).unwrap_or(self.size)
    }

    /// The DLC code of its frames: the length for 0..=8 bytes, 9..=15 for
    /// 12..=64 bytes (of [`Self::frame_len`]).
    pub fn dlc(&self) -> u8 {
        srx_protocol::frame::fd_len_to_dlc(self.frame_len()).unwrap_or(15)
    }

    /// The `fd_flags` of its frames ([`FD_BRS`](srx_protocol::frame::FD_BRS) when [`Self::brs`]).
    pub fn fd_flags(&self) -> u8 {
        if self.brs { srx_protocol::frame::FD_BRS } else { 0 }
    }

    /// A frame of this message carrying `payload` (its id, FD or classic,
    /// its flags; an FD payload padded with zeros to the next FD length).
    pub fn frame(&self, payload: &[u8]) -> Result<Frame, srx_protocol::frame::FrameError> {
        if self.fd {
            let len = srx_protocol::frame::fd_padded_len(payload.len()).unwrap_or(payload.len());
            let mut buf = [0u8; srx_protocol::frame::CANFD_MAX_LEN];
            let n = payload.len().min(buf.len());
            buf[..n].copy_from_slice(&payload[..n]);
            Frame::new_fd(
                self.id,
                self.extended,
                self.fd_flags(),
                buf.get(..len).unwrap_or(payload),
            )
        } else if self.extended {
            Frame::new_extended(self.id, payload)
        } else {
            Frame::new(self.id, payload)
        }
    }

    /// A signal by name.
    pub fn signal(&self, name: &str) -> Option<&SignalDef> {
        self.signals.iter().find(|s| s.name == name)
    }
}

/// The largest DBC [`Database::from_file`] and [`Database::parse`] accept
/// \[bytes\]: 16 MiB. The largest DBCs of whole vehicles are a few
/// megabytes; a larger file is the wrong one (`/dev/zero`, a generated
/// monster), refused from its size before it is read (or after reading one
/// byte more, for a file whose size is not known in advance). Loading is
/// linear in the file's size (every lookup is indexed once) and takes about
/// 9 times the file's size in memory at its peak (a 12 MB DBC: 1 s, 110 MB).
pub const MAX_DBC_BYTES: u64 = 16 << 20;

/// A DBC file that does not load.
#[derive(Debug, thiserror::Error)]
pub enum DbcError {
    /// The file could not be read.
    #[error("{path}: cannot read the DBC file: {source}")]
    Io {
        /// The DBC file.
        path: String,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_DBC_BYTES`].
    #[error("{path}: larger than {limit} bytes, the most a DBC file may be: is it a DBC file?")]
    TooLarge {
        /// The DBC file.
        path: String,
        /// The limit \[bytes\].
        limit: u64,
    },
    /// Syntax error, or a definition the database refuses, at a place in the text.
    #[error("{}{line}:{column}: {message}", .path.as_deref().map(|p| format!("{p}:")).unwrap_or_default())]
    At {
        /// The file, when loaded from one.
        path: Option<String>,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong and what to do.
        message: String,
    },
}

/// Two databases that cannot be one ([`Database::merge`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MergeError {
    /// Both define a message with this id.
    #[error("id {id} is {first} in one DBC and {second} in another: a frame of that id would be ambiguous")]
    SameId {
        /// The CAN id.
        id: u32,
        /// The message name in the first database.
        first: String,
        /// The message name in the second.
        second: String,
    },
    /// Both define a message of this name (under different ids).
    #[error("message {name} is id {first_id} in one DBC and id {second_id} in another: rename one")]
    SameName {
        /// The message name.
        name: String,
        /// Its id in the first database.
        first_id: u32,
        /// Its id in the second.
        second_id: u32,
    },
}

impl DbcError {
    /// Line and column (1-based) of the problem, if it has a place.
    pub fn line_col(&self) -> Option<(usize, usize)> {
        match self {
            DbcError::At { line, column, .. } => Some((*line, *column)),
            DbcError::Io { .. } | DbcError::TooLarge { .. } => None,
        }
    }
}

/// A frame the database cannot decode.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameDecodeError {
    /// The frame is shorter than the DBC's length for its id (a longer one
    /// decodes from its first bytes).
    #[error("frame 0x{id:X} ({name}) has {got} data bytes, the DBC says {expected}")]
    WrongLength {
        /// The frame's CAN id.
        id: u32,
        /// The DBC's name of the message with that id.
        name: String,
        /// The DBC's DLC for this id \[bytes\].
        expected: usize,
        /// The frame's data length \[bytes\].
        got: usize,
    },
    /// A remote or error frame carries no signals.
    #[error("frame 0x{id:X} is not a data frame")]
    NotData {
        /// The frame's CAN id.
        id: u32,
    },
}

/// A loaded, validated DBC.
#[derive(Clone, Debug)]
pub struct Database {
    messages: Vec<MessageDef>,
    /// Index+1 into `messages` for standard ids (0: unknown); u32, so that
    /// any number of messages a file within [`MAX_DBC_BYTES`] holds fits.
    standard: Vec<u32>,
    extended: HashMap<u32, usize>,
    /// `BA_ "Baudrate"` of the database, if given.
    pub baudrate: Option<u64>,
    /// What the loader accepted but a user should know, one line each
    /// (a placeholder message skipped, a length that is no frame length).
    notes: Vec<String>,
}

/// Result of looking a frame up: a decoded view, or an id the DBC does not define.
#[derive(Clone, Copy, Debug)]
pub enum Lookup<'db, 'd> {
    /// The id is defined; signals decode lazily from the view.
    Known(Decoded<'db, 'd>),
    /// The DBC has no message with this id (not an error: logs carry foreign frames).
    Unknown,
}

/// A frame matched to its message; iterate [`signals`](Decoded::signals) to decode.
#[derive(Clone, Copy, Debug)]
pub struct Decoded<'db, 'd> {
    /// The message definition.
    pub message: &'db MessageDef,
    /// The payload, cut to the message's length (the frame may be longer).
    pub data: &'d [u8],
}

/// One decoded signal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignalValue<'db> {
    /// The definition (name, unit, spec).
    pub def: &'db SignalDef,
    /// Position of the signal in its message's `signals`.
    pub index: usize,
    /// Raw bits.
    pub raw: u64,
    /// Physical value.
    pub value: f64,
    /// Value-table label of the raw value, if any.
    pub label: Option<&'db str>,
}

impl<'db> SignalValue<'db> {
    /// Signal name.
    pub fn name(&self) -> &'db str {
        &self.def.name
    }
}

impl<'db, 'd> Decoded<'db, 'd> {
    /// Message name.
    pub fn name(&self) -> &'db str {
        &self.message.name
    }

    /// Decodes the signals present in this frame (multiplexed signals only
    /// when the switch selects them), in DBC order, without allocating.
    pub fn signals(&self) -> impl Iterator<Item = SignalValue<'db>> + 'd
    where
        'db: 'd,
    {
        let data = self.data;
        // A payload of at most 8 bytes (every classic frame) as one zero-padded
        // word: each signal is then a load and a shift (`extract8`). The DBC's
        // signals were checked to lie inside the message's size, which is
        // `data.len()` here.
        let word: Option<[u8; 8]> = (data.len() <= 8).then(|| {
            let mut w = [0u8; 8];
            w[..data.len()].copy_from_slice(data);
            w
        });
        let extract = move |spec: &srx_protocol::codec::SignalSpec| match &word {
            Some(w) => spec.extract8(w),
            None => spec.extract(data),
        };
        let signals = &self.message.signals;
        // Present when each switch up the chain has a selecting value (the
        // loader refused cycles, so the chain ends within `signals.len()`).
        let present = move |def: &SignalDef| {
            let mut cur = def;
            for _ in 0..=signals.len() {
                let Some(switch) = cur.mux_switch.and_then(|i| signals.get(i)) else {
                    return true;
                };
                let raw = extract(&switch.spec);
                if !cur.mux_ranges.iter().any(|&(lo, hi)| (lo..=hi).contains(&raw)) {
                    return false;
                }
                cur = switch;
            }
            false
        };
        signals.iter().enumerate().filter_map(move |(index, def)| {
            if !present(def) {
                return None;
            }
            let raw = extract(&def.spec);
            let label = if def.values.is_empty() {
                None
            } else {
                def.label(def.spec.raw_to_i64(raw))
            };
            Some(SignalValue {
                def,
                index,
                raw,
                value: def.spec.raw_to_physical(raw),
                label,
            })
        })
    }
}

impl Database {
    /// Loads a DBC file (UTF-8, or Windows-1252 as Vector tools write it).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, DbcError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let io = |source| DbcError::Io {
            path: shown.clone(),
            source,
        };
        let mut bytes = Vec::new();
        {
            use std::io::Read;
            let f = std::fs::File::open(path).map_err(io)?;
            if f.metadata().is_ok_and(|m| m.is_file() && m.len() > MAX_DBC_BYTES) {
                return Err(DbcError::TooLarge {
                    path: shown,
                    limit: MAX_DBC_BYTES,
                });
            }
            f.take(MAX_DBC_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
        }
        if bytes.len() as u64 > MAX_DBC_BYTES {
            return Err(DbcError::TooLarge {
                path: shown,
                limit: MAX_DBC_BYTES,
            });
        }
        let text = match String::from_utf8(bytes) {
            Ok(t) => t,
            Err(e) => cp1252(e.as_bytes()),
        };
        Self::parse(&text).map_err(|e| match e {
            DbcError::At {
                line, column, message, ..
            } => DbcError::At {
                path: Some(shown),
                line,
                column,
                message,
            },
            other => other,
        })
    }

    /// Parses and validates DBC text.
    pub fn parse(text: &str) -> Result<Self, DbcError> {
        if text.len() as u64 > MAX_DBC_BYTES {
            return Err(at(
                1,
                1,
                format!("the DBC text is larger than {MAX_DBC_BYTES} bytes, the most a DBC may be"),
            ));
        }
        let mut dbc = parse_in_chunks(text)?;
        check_counts(text, &dbc)?;
        // Each of can-dbc's messages is dropped once converted, so the two
        // forms of the signals are not all in memory at once.
        let raw_messages = std::mem::take(&mut dbc.messages);
        let index = Index::new(text, &dbc, &raw_messages);
        let mut messages = Vec::with_capacity(dbc.messages.len());
        let mut notes = Vec::new();
        let mut names: HashMap<&str, usize> = HashMap::with_capacity(dbc.messages.len());
        for (k, m) in raw_messages.into_iter().enumerate() {
            if m.name == INDEPENDENT_SIGNALS_MESSAGE {
                notes.push(format!(
                    "message {INDEPENDENT_SIGNALS_MESSAGE} (CANdb++'s placeholder for {} signals in no message) is not a frame: ignored",
                    m.signals.len()
                ));
                continue;
            }
            let mut def = message_def(&index, k, &m, &mut notes)?;
            def.index = messages.len();
            messages.push(def);
        }
        for m in &messages {
            if let Some(first) = names.insert(m.name.as_str(), m.line) {
                return Err(at(
                    m.line,
                    1,
                    format!(
                        "message name {} is defined twice (first on line {first}): frames would decode under the wrong message",
                        quote(&m.name)
                    ),
                ));
            }
        }
        drop(names);
        let mut standard = vec![0u32; 0x800];
        let mut extended = HashMap::new();
        for (i, m) in messages.iter().enumerate() {
            let dup = if m.extended {
                extended.insert(m.id, i).is_some()
            } else {
                let slot = &mut standard[m.id as usize];
                let dup = *slot != 0;
                // At most one message per 10 bytes of text: fits in u32.
                *slot = u32::try_from(i + 1).unwrap_or(u32::MAX);
                dup
            };
            if dup {
                return Err(at(
                    m.line,
                    1,
                    format!("message id {} ({}) is defined twice", m.id, m.name),
                ));
            }
        }
        let baudrate = match dbc.attribute_values_database.iter().find(|a| a.name == "Baudrate") {
            None => None,
            Some(a) => match attr_u64(&a.value) {
                Some(b) if (1..=u32::MAX as u64).contains(&b) => Some(b),
                _ => {
                    let line = text
                        .lines()
                        .position(|l| l.trim_start().starts_with("BA_ \"Baudrate\""))
                        .map_or(1, |i| i + 1);
                    let column = 1;
                    return Err(at(
                        line,
                        column,
                        format!(
                            "attribute Baudrate {}: must be a whole number of bit/s from 1 to {}",
                            attr_shown(&a.value),
                            u32::MAX
                        ),
                    ));
                }
            },
        };
        Ok(Database {
            messages,
            standard,
            extended,
            baudrate,
            notes,
        })
    }

    /// One database of the messages of `self` and then `other`, for a bus
    /// that carries several protocols (`srxcan decode --dbc A --dbc B`).
    /// An id (or name) both define is refused: the frame would be ambiguous.
    /// The baud rate is `self`'s, else `other`'s.
    pub fn merge(mut self, other: Database) -> Result<Self, MergeError> {
        for m in other.messages {
            if let Some(first) = self.message(m.id, m.extended) {
                return Err(MergeError::SameId {
                    id: m.id,
                    first: first.name.clone(),
                    second: m.name,
                });
            }
            if let Some(first) = self.message_by_name(&m.name) {
                return Err(MergeError::SameName {
                    name: m.name,
                    first_id: first.id,
                    second_id: m.id,
                });
            }
            let i = self.messages.len();
            let mut m = m;
            m.index = i;
            if m.extended {
                self.extended.insert(m.id, i);
            } else if let Some(slot) = self.standard.get_mut(m.id as usize) {
                *slot = u32::try_from(i + 1).unwrap_or(u32::MAX);
            }
            self.messages.push(m);
        }
        self.baudrate = self.baudrate.or(other.baudrate);
        self.notes.extend(other.notes);
        Ok(self)
    }

    /// What the loader accepted but a user should know, one line each: a
    /// `VECTOR__INDEPENDENT_SIG_MSG` placeholder ignored, a message length
    /// that is no CAN frame length. Tools print them to stderr.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// All messages in DBC order.
    pub fn messages(&self) -> &[MessageDef] {
        &self.messages
    }

    /// The message with this id, if the DBC defines it.
    #[inline]
    pub fn message(&self, id: u32, extended: bool) -> Option<&MessageDef> {
        if extended {
            self.extended.get(&id).map(|&i| &self.messages[i])
        } else {
            match self.standard.get(id as usize) {
                Some(&i) if i != 0 => self.messages.get(i as usize - 1),
                _ => None,
            }
        }
    }

    /// A message by name.
    pub fn message_by_name(&self, name: &str) -> Option<&MessageDef> {
        self.messages.iter().find(|m| m.name == name)
    }

    /// Matches a frame to its message and checks its length. An unknown id is
    /// [`Lookup::Unknown`], a wrong length a [`FrameDecodeError::WrongLength`].
    #[inline]
    pub fn decode<'db, 'd>(&'db self, frame: &'d Frame) -> Result<Lookup<'db, 'd>, FrameDecodeError> {
        if !frame.is_data() {
            return Err(FrameDecodeError::NotData { id: frame.id });
        }
        self.decode_data(frame.id, frame.extended, frame.data())
    }

    /// Like [`decode`](Self::decode), from id and payload.
    #[inline]
    pub fn decode_data<'db, 'd>(
        &'db self,
        id: u32,
        extended: bool,
        data: &'d [u8],
    ) -> Result<Lookup<'db, 'd>, FrameDecodeError> {
        let Some(message) = self.message(id, extended) else {
            return Ok(Lookup::Unknown);
        };
        // Longer frames decode (ECUs pad to 8 bytes; the DBC's length is
        // what the signals need); shorter ones would lose signals.
        if data.len() < message.size {
            return Err(FrameDecodeError::WrongLength {
                id,
                name: message.name.clone(),
                expected: message.size,
                got: data.len(),
            });
        }
        Ok(Lookup::Known(Decoded {
            message,
            data: &data[..message.size],
        }))
    }
}

fn at(line: usize, column: usize, message: String) -> DbcError {
    DbcError::At {
        path: None,
        line,
        column,
        message,
    }
}

/// Windows-1252 to UTF-8 (each byte maps to one char).
fn cp1252(bytes: &[u8]) -> String {
    can_dbc::decode_cp1252(bytes)
        .map(|c| c.into_owned())
        .unwrap_or_else(|| bytes.iter().map(|&b| b as char).collect())
}

/// Line and column (1-based) of byte offset `pos` in `text`.
pub fn line_col_of_offset(text: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = &text.as_bytes()[..pos];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
    let column = String::from_utf8_lossy(&before[line_start..]).chars().count() + 1;
    (line, column)
}

/// Line and column of the part of `text` that a parser left unconsumed
/// (`remaining` must be a suffix of `text`).
pub fn line_col_of_remaining(text: &str, remaining: &str) -> (usize, usize) {
    line_col_of_offset(text, text.len().saturating_sub(remaining.len()))
}

/// The size of the pieces [`parse_in_chunks`] gives the parser \[bytes\]
/// (a piece ends at the first statement boundary after this many bytes).
const CHUNK_BYTES: usize = 256 << 10;

/// Statements that start a piece when they open a line at column 1 (outside
/// a quoted string): every top-level keyword but `SG_` (which continues its
/// `BO_`) and the bare words `NS_` lists.
const STATEMENT_STARTS: [&str; 14] = [
    "BO_ ",
    "CM_ ",
    "BA_ ",
    "BA_DEF_ ",
    "BA_DEF_DEF_ ",
    "BA_DEF_REL_ ",
    "BA_REL_ ",
    "VAL_ ",
    "VAL_TABLE_ ",
    "SG_MUL_VAL_ ",
    "SIG_VALTYPE_ ",
    "SIG_GROUP_ ",
    "BO_TX_BU_ ",
    "EV_ ",
];

/// Byte offsets where the text may be cut into pieces that parse on their
/// own: line starts beginning a statement, outside quoted strings (which may
/// span lines, with `\"` escaping a quote) and `//` comments.
fn statement_cuts(text: &str) -> Vec<usize> {
    let b = text.as_bytes();
    let mut cuts = Vec::new();
    let mut last = 0usize;
    let mut in_str = false;
    let mut line_start = true;
    let mut i = 0;
    while i < b.len() {
        if line_start && !in_str && i - last >= CHUNK_BYTES {
            let rest = &b[i..];
            if STATEMENT_STARTS.iter().any(|k| rest.starts_with(k.as_bytes())) {
                cuts.push(i);
                last = i;
            }
        }
        line_start = false;
        match b[i] {
            b'\\' if in_str => i += 1,
            b'"' => in_str = !in_str,
            b'/' if !in_str && b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            b'\n' => line_start = true,
            _ => {}
        }
        i += 1;
    }
    cuts
}

/// can-dbc's parse of the whole text, made piece by piece: the parser's
/// token queue for a whole file takes some 35 times the file's size (a
/// 50 MB DBC took 1.8 GB), for a piece of [`CHUNK_BYTES`] it is a few MB,
/// so memory stays a small multiple of the file. The grammar is a list of
/// independent statements, so the pieces' results concatenate to the
/// whole's.
fn parse_in_chunks(text: &str) -> Result<can_dbc::Dbc, DbcError> {
    let mut acc: Option<can_dbc::Dbc> = None;
    let mut start = 0;
    let mut cuts = statement_cuts(text);
    cuts.push(text.len());
    for end in cuts {
        let piece = &text[start..end];
        let part = can_dbc::Dbc::try_from(piece).map_err(|e| parse_error(text, start, piece, &e))?;
        match &mut acc {
            None => acc = Some(part),
            Some(a) => merge(a, part),
        }
        start = end;
    }
    acc.ok_or_else(|| at(1, 1, "empty DBC".into()))
}

/// Appends the statements of a later piece of the text to `acc`.
fn merge(acc: &mut can_dbc::Dbc, part: can_dbc::Dbc) {
    let can_dbc::Dbc {
        version,
        new_symbols,
        bit_timing,
        nodes,
        value_tables,
        messages,
        message_transmitters,
        environment_variables,
        environment_variable_data,
        signal_types,
        comments,
        attribute_definitions,
        relation_attribute_definitions,
        attribute_defaults,
        relation_attribute_defaults,
        relation_attribute_values,
        attribute_values_database,
        attribute_values_node,
        attribute_values_message,
        attribute_values_signal,
        attribute_values_env,
        value_descriptions,
        signal_type_refs,
        signal_groups,
        signal_extended_value_type_list,
        extended_multiplex,
    } = part;
    if acc.version == can_dbc::Version::default() {
        acc.version = version;
    }
    acc.new_symbols.extend(new_symbols);
    if acc.bit_timing.is_none() {
        acc.bit_timing = bit_timing;
    }
    acc.nodes.extend(nodes);
    acc.value_tables.extend(value_tables);
    acc.messages.extend(messages);
    acc.message_transmitters.extend(message_transmitters);
    acc.environment_variables.extend(environment_variables);
    acc.environment_variable_data.extend(environment_variable_data);
    acc.signal_types.extend(signal_types);
    acc.comments.extend(comments);
    acc.attribute_definitions.extend(attribute_definitions);
    acc.relation_attribute_definitions
        .extend(relation_attribute_definitions);
    acc.attribute_defaults.extend(attribute_defaults);
    acc.relation_attribute_defaults.extend(relation_attribute_defaults);
    acc.relation_attribute_values.extend(relation_attribute_values);
    acc.attribute_values_database.extend(attribute_values_database);
    acc.attribute_values_node.extend(attribute_values_node);
    acc.attribute_values_message.extend(attribute_values_message);
    acc.attribute_values_signal.extend(attribute_values_signal);
    acc.attribute_values_env.extend(attribute_values_env);
    acc.value_descriptions.extend(value_descriptions);
    acc.signal_type_refs.extend(signal_type_refs);
    acc.signal_groups.extend(signal_groups);
    acc.signal_extended_value_type_list
        .extend(signal_extended_value_type_list);
    acc.extended_multiplex.extend(extended_multiplex);
}

/// The most messages a DBC may define (CANdb++'s whole-vehicle databases
/// hold a few thousand).
pub const MAX_MESSAGES: usize = 100_000;
/// The most signals a DBC may define, over all its messages.
pub const MAX_SIGNALS: usize = 1_000_000;
/// The most signals one message may have (512 bits of payload; more only
/// through multiplexing).
pub const MAX_SIGNALS_PER_MESSAGE: usize = 2048;
/// The most value-table entries (`VAL_` and `VAL_TABLE_`) a DBC may define, in all.
pub const MAX_VALUE_LABELS: usize = 1_000_000;
/// The most value ranges one signal's `SG_MUL_VAL_` may list.
pub const MAX_MUX_RANGES: usize = 256;
/// The longest comment (`CM_`) or value label a DBC may hold \[bytes\].
pub const MAX_COMMENT_BYTES: usize = 64 << 10;

/// The limits above, each refused in one line naming the limit.
fn check_counts(text: &str, dbc: &can_dbc::Dbc) -> Result<(), DbcError> {
    let over = |what: &str, n: usize, limit: usize, line: usize| {
        at(
            line,
            1,
            format!("the DBC defines {n} {what}, more than the {limit} a DBC may have"),
        )
    };
    let line_of = |needle: &str| {
        text.find(needle)
            .map_or(1, |p| text.as_bytes()[..p].iter().filter(|&&b| b == b'\n').count() + 1)
    };
    if dbc.messages.len() > MAX_MESSAGES {
        return Err(over("messages", dbc.messages.len(), MAX_MESSAGES, 1));
    }
    let signals: usize = dbc.messages.iter().map(|m| m.signals.len()).sum();
    if signals > MAX_SIGNALS {
        return Err(over("signals", signals, MAX_SIGNALS, 1));
    }
    if let Some(m) = dbc.messages.iter().find(|m| m.signals.len() > MAX_SIGNALS_PER_MESSAGE) {
        return Err(at(
            line_of(&format!(" {}:", m.name)),
            1,
            format!(
                "message {} has {} signals, more than the {MAX_SIGNALS_PER_MESSAGE} a message may have",
                quote(&m.name),
                m.signals.len()
            ),
        ));
    }
    let labels: usize = dbc
        .value_descriptions
        .iter()
        .map(|v| match v {
            can_dbc::ValueDescription::Signal { value_descriptions, .. }
            | can_dbc::ValueDescription::EnvironmentVariable { value_descriptions, .. } => value_descriptions.len(),
        })
        .sum::<usize>()
        + dbc.value_tables.iter().map(|t| t.descriptions.len()).sum::<usize>();
    if labels > MAX_VALUE_LABELS {
        return Err(over("value labels", labels, MAX_VALUE_LABELS, 1));
    }
    if let Some(x) = dbc
        .extended_multiplex
        .iter()
        .find(|x| x.mappings.len() > MAX_MUX_RANGES)
    {
        return Err(at(
            line_of(&format!(" {} {}", x.signal_name, x.multiplexor_signal_name)),
            1,
            format!(
                "SG_MUL_VAL_ of signal {} lists {} ranges, more than the {MAX_MUX_RANGES} a signal may have",
                quote(&x.signal_name),
                x.mappings.len()
            ),
        ));
    }
    for c in &dbc.comments {
        let body = match c {
            can_dbc::Comment::Node { comment, .. }
            | can_dbc::Comment::Message { comment, .. }
            | can_dbc::Comment::Signal { comment, .. }
            | can_dbc::Comment::EnvVar { comment, .. }
            | can_dbc::Comment::Plain { comment } => comment,
        };
        if body.len() > MAX_COMMENT_BYTES {
            return Err(at(
                line_of(&body[..body.len().min(60)]),
                1,
                format!(
                    "a comment of {} bytes, longer than the {MAX_COMMENT_BYTES} a DBC comment may be",
                    body.len()
                ),
            ));
        }
    }
    Ok(())
}

/// `e`, an error of can-dbc in the piece of `text` that starts at byte `start`.
fn parse_error(text: &str, start: usize, piece: &str, e: &can_dbc::DbcError) -> DbcError {
    match e {
        can_dbc::DbcError::Pest(pe) => {
            let pos = start
                + match pe.location {
                    pest::error::InputLocation::Pos(p) => p,
                    pest::error::InputLocation::Span((p, _)) => p,
                };
            let (line, column) = line_col_of_offset(text, pos);
            let got = text[pos.min(text.len())..].lines().next().unwrap_or("").trim();
            let expected = match &pe.variant {
                pest::error::ErrorVariant::ParsingError { positives, .. } if !positives.is_empty() => {
                    let names: Vec<String> = positives.iter().take(6).map(|r| format!("{r:?}")).collect();
                    format!(" (expected {})", names.join(", "))
                }
                pest::error::ErrorVariant::CustomError { message } => format!(" ({message})"),
                _ => String::new(),
            };
            at(
                line,
                column,
                format!("DBC syntax error at '{}'{expected}", quote_cut(got, 40)),
            )
        }
        other => {
            // can-dbc's conversion errors carry the offending text: find it.
            let needle = match other {
                can_dbc::DbcError::InvalidFloat(s)
                | can_dbc::DbcError::InvalidInt(s)
                | can_dbc::DbcError::InvalidUint(s)
                | can_dbc::DbcError::InvalidNumericValue(s)
                | can_dbc::DbcError::UnknownMultiplexIndicator(s) => Some(s.clone()),
                can_dbc::DbcError::MessageIdOutOfRange(v) => Some(v.to_string()),
                _ => None,
            };
            let (line, column) = needle
                .and_then(|n| piece.find(&n))
                .map_or((1, 1), |p| line_col_of_offset(text, start + p));
            at(line, column, format!("DBC not accepted: {other}"))
        }
    }
}

/// Whether a line of DBC text starts a `BO_` definition.
fn is_bo_line(line: &str) -> bool {
    line.trim_start()
        .strip_prefix("BO_")
        .is_some_and(|r| r.starts_with([' ', '\t']))
}

/// Everything the loader looks up, indexed once, so that loading is linear
/// in the size of the DBC. (can-dbc's own lookups, `resolved_message_attribute`,
/// `signal_comment` and the like, scan their whole lists on every call, and
/// finding a `BO_` line by searching the text from its start for each
/// message was quadratic too: 8,000 messages took seconds.)
struct Index<'a> {
    /// Every line of the text (with its end) and its byte offset.
    lines: Vec<(usize, &'a str)>,
    /// The `BO_` lines in text order: index into `lines`, and the id as written.
    bo: Vec<(usize, Option<u64>)>,
    /// Line index of the first `BO_` line by its id as written (a fallback
    /// when the order of the text and of can-dbc's messages disagree).
    bo_by_raw: HashMap<u64, usize>,
    cycle: HashMap<can_dbc::MessageId, &'a can_dbc::AttributeValue>,
    cycle_default: Option<&'a can_dbc::AttributeValue>,
    /// `VFrameFormat` and `CANFD_BRS` by message, their defaults, and the
    /// enum values of their definitions (an index value names one of them).
    frame_format: HashMap<can_dbc::MessageId, &'a can_dbc::AttributeValue>,
    frame_format_default: Option<&'a can_dbc::AttributeValue>,
    frame_format_names: Option<&'a [String]>,
    brs: HashMap<can_dbc::MessageId, &'a can_dbc::AttributeValue>,
    brs_default: Option<&'a can_dbc::AttributeValue>,
    brs_names: Option<&'a [String]>,
    msg_comment: HashMap<can_dbc::MessageId, &'a str>,
    sig_comment: HashMap<(can_dbc::MessageId, &'a str), &'a str>,
    values: HashMap<(can_dbc::MessageId, &'a str), &'a [can_dbc::ValDescription]>,
    ext_types: HashMap<(can_dbc::MessageId, &'a str), &'a can_dbc::SignalExtendedValueType>,
    /// `SG_MUL_VAL_` lines by message.
    ext_mux: HashMap<can_dbc::MessageId, Vec<&'a can_dbc::ExtendedMultiplex>>,
    /// `SystemMessageLongSymbol` by message.
    msg_long: HashMap<can_dbc::MessageId, &'a str>,
    /// `SystemSignalLongSymbol` by message and signal name as written.
    sig_long: HashMap<(can_dbc::MessageId, &'a str), &'a str>,
    same_order: bool,
}

impl<'a> Index<'a> {
    fn new(text: &'a str, dbc: &'a can_dbc::Dbc, messages: &[can_dbc::Message]) -> Self {
        let mut lines = Vec::new();
        let mut off = 0;
        for l in text.split_inclusive('\n') {
            lines.push((off, l));
            off += l.len();
        }
        let mut bo = Vec::new();
        let mut bo_by_raw = HashMap::new();
        for (i, (_, l)) in lines.iter().enumerate() {
            if is_bo_line(l) {
                let raw = l.trim_start()[3..]
                    .split_whitespace()
                    .next()
                    .and_then(|t| t.parse::<u64>().ok());
                if let Some(r) = raw {
                    bo_by_raw.entry(r).or_insert(i);
                }
                bo.push((i, raw));
            }
        }
        // can-dbc keeps the messages in text order; check it (a `BO_ ` at
        // the start of a line inside a multi-line comment would shift it).
        let same_order = bo.len() == messages.len()
            && bo
                .iter()
                .zip(messages)
                .all(|((_, raw), m)| raw.is_some_and(|r| masked(r) == Some(m.id)));
        let mut idx = Index {
            lines,
            bo,
            bo_by_raw,
            cycle: HashMap::new(),
            cycle_default: dbc
                .attribute_defaults
                .iter()
                .find(|d| d.name == "GenMsgCycleTime")
                .map(|d| &d.value),
            frame_format: HashMap::new(),
            frame_format_default: attr_default(dbc, "VFrameFormat"),
            frame_format_names: enum_names(dbc, "VFrameFormat"),
            brs: HashMap::new(),
            brs_default: attr_default(dbc, "CANFD_BRS"),
            brs_names: enum_names(dbc, "CANFD_BRS"),
            msg_comment: HashMap::new(),
            sig_comment: HashMap::new(),
            values: HashMap::new(),
            ext_types: HashMap::new(),
            ext_mux: HashMap::new(),
            msg_long: HashMap::new(),
            sig_long: HashMap::new(),
            same_order,
        };
        for x in &dbc.extended_multiplex {
            idx.ext_mux.entry(x.message_id).or_default().push(x);
        }
        for a in &dbc.attribute_values_signal {
            if a.name == "SystemSignalLongSymbol"
                && let can_dbc::AttributeValue::String(long) = &a.value
                && !long.is_empty()
            {
                idx.sig_long
                    .entry((a.message_id, a.signal_name.as_str()))
                    .or_insert(long.as_str());
            }
        }
        // The first of several wins, as in can-dbc's lookups.
        for a in &dbc.attribute_values_message {
            if a.name == "GenMsgCycleTime" {
                idx.cycle.entry(a.message_id).or_insert(&a.value);
            }
            if a.name == "VFrameFormat" {
                idx.frame_format.entry(a.message_id).or_insert(&a.value);
            }
            if a.name == "CANFD_BRS" {
                idx.brs.entry(a.message_id).or_insert(&a.value);
            }
            if a.name == "SystemMessageLongSymbol"
                && let can_dbc::AttributeValue::String(long) = &a.value
                && !long.is_empty()
            {
                idx.msg_long.entry(a.message_id).or_insert(long.as_str());
            }
        }
        for c in &dbc.comments {
            match c {
                can_dbc::Comment::Message { id, comment } => {
                    idx.msg_comment.entry(*id).or_insert(comment.as_str());
                }
                can_dbc::Comment::Signal {
                    message_id,
                    name,
                    comment,
                } => {
                    idx.sig_comment
                        .entry((*message_id, name.as_str()))
                        .or_insert(comment.as_str());
                }
                _ => {}
            }
        }
        for v in &dbc.value_descriptions {
            if let can_dbc::ValueDescription::Signal {
                message_id,
                name,
                value_descriptions,
            } = v
            {
                idx.values
                    .entry((*message_id, name.as_str()))
                    .or_insert(value_descriptions.as_slice());
            }
        }
        for t in &dbc.signal_extended_value_type_list {
            idx.ext_types
                .entry((t.message_id, t.signal_name.as_str()))
                .or_insert(&t.signal_extended_value_type);
        }
        idx
    }

    /// The `BO_` line (index into `lines`) of the `k`-th message, and its id as written.
    fn message_line(&self, k: usize, id: can_dbc::MessageId) -> Option<(usize, Option<u64>)> {
        if self.same_order {
            return self.bo.get(k).copied();
        }
        self.bo_by_raw
            .get(&(id.raw() as u64))
            .map(|&i| (i, Some(id.raw() as u64)))
    }

    /// Line and column (1-based) of byte `col_byte` of line `i`.
    fn place(&self, i: usize, col_byte: usize) -> (usize, usize) {
        let l = self.lines[i].1;
        let col = l.get(..col_byte.min(l.len())).map_or(1, |p| p.chars().count() + 1);
        (i + 1, col)
    }

    /// Line and column of each `SG_ <name>` of the message whose `BO_` is line `bo`.
    fn signal_places(&self, bo: Option<usize>) -> HashMap<&'a str, (usize, usize)> {
        let mut out = HashMap::new();
        let Some(bo) = bo else { return out };
        for i in bo + 1..self.lines.len() {
            let line = self.lines[i].1;
            if is_bo_line(line) {
                break;
            }
            let t = line.trim_start();
            if let Some(rest) = t.strip_prefix("SG_") {
                let r = rest.trim_start();
                if let Some(name) = r.split([' ', ':', '\t']).next() {
                    let name_at = line.len() - r.len();
                    out.entry(name).or_insert(self.place(i, name_at));
                }
            }
        }
        out
    }
}

/// The `MessageId` can-dbc makes of an id as written, or `None` for one
/// beyond 32 bits. Bit 31 marks an extended id; can-dbc masks the rest to
/// 29 bits (and a standard one to 16), which [`message_def`] refuses.
fn masked(raw: u64) -> Option<can_dbc::MessageId> {
    let r = u32::try_from(raw).ok()?;
    Some(if r & 0x8000_0000 != 0 {
        can_dbc::MessageId::Extended(r & 0x1FFF_FFFF)
    } else {
        can_dbc::MessageId::Standard(r as u16)
    })
}

/// The payload lengths a CAN (FD) frame can have \[bytes\].
pub const FRAME_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// An attribute value as the DBC wrote it, for messages.
fn attr_shown(v: &can_dbc::AttributeValue) -> String {
    match v {
        can_dbc::AttributeValue::Uint(u) => u.to_string(),
        can_dbc::AttributeValue::Int(i) => i.to_string(),
        can_dbc::AttributeValue::Double(d) => d.to_string(),
        can_dbc::AttributeValue::String(s) => format!("\"{}\"", quote(s)),
    }
}

fn numeric(v: &can_dbc::NumericValue) -> f64 {
    match *v {
        can_dbc::NumericValue::Uint(u) => u as f64,
        can_dbc::NumericValue::Int(i) => i as f64,
        can_dbc::NumericValue::Double(d) => d,
    }
}

fn attr_u64(v: &can_dbc::AttributeValue) -> Option<u64> {
    match *v {
        can_dbc::AttributeValue::Uint(u) => Some(u),
        can_dbc::AttributeValue::Int(i) => u64::try_from(i).ok(),
        can_dbc::AttributeValue::Double(d) if d >= 0.0 && d.fract() == 0.0 => Some(d as u64),
        _ => None,
    }
}

fn attr_default<'a>(dbc: &'a can_dbc::Dbc, name: &str) -> Option<&'a can_dbc::AttributeValue> {
    dbc.attribute_defaults.iter().find(|d| d.name == name).map(|d| &d.value)
}

/// The values of the message attribute `name` when it is defined as an enum.
fn enum_names<'a>(dbc: &'a can_dbc::Dbc, name: &str) -> Option<&'a [String]> {
    dbc.attribute_definitions.iter().find_map(|d| match d {
        can_dbc::AttributeDefinition::Message(n, can_dbc::AttributeValueType::Enum(v)) if n == name => {
            Some(v.as_slice())
        }
        _ => None,
    })
}

/// The values of `VFrameFormat` as Vector's tools and cantools define it; an
/// index names one of these when the DBC has no definition of its own.
pub const VFRAME_FORMATS: [&str; 16] = [
    "StandardCAN",
    "ExtendedCAN",
    "reserved",
    "J1939PG",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "StandardCAN_FD",
    "ExtendedCAN_FD",
];

/// An enum attribute's value as its name: a string as written, an index
/// into the definition's values (or into `standard` without a definition).
fn enum_value<'a>(
    v: &'a can_dbc::AttributeValue,
    defined: Option<&'a [String]>,
    standard: &[&'a str],
) -> Option<&'a str> {
    if let can_dbc::AttributeValue::String(s) = v {
        return Some(s.as_str());
    }
    let i = usize::try_from(attr_u64(v)?).ok()?;
    match defined {
        Some(names) => names.get(i).map(String::as_str),
        None => standard.get(i).copied(),
    }
}

/// The name CANdb++ gives the placeholder message (id 0xC0000000) that holds
/// the signals which are in no message.
pub const INDEPENDENT_SIGNALS_MESSAGE: &str = "VECTOR__INDEPENDENT_SIG_MSG";

/// The largest physical value a signal may reach (`f32::MAX`, 3.4e38): a
/// factor or offset that scales beyond it gives numbers no output format
/// writes usefully (1e300 printed as 301 digits, or `null`).
pub const MAX_PHYSICAL: f64 = f32::MAX as f64;

fn message_def(
    ix: &Index<'_>,
    k: usize,
    m: &can_dbc::Message,
    notes: &mut Vec<String>,
) -> Result<MessageDef, DbcError> {
    let (id, extended) = match m.id {
        can_dbc::MessageId::Standard(i) => (i as u32, false),
        can_dbc::MessageId::Extended(i) => (i, true),
    };
    let found = ix.message_line(k, m.id);
    let bo_line = found.map(|(i, _)| i);
    let line = bo_line.map_or(1, |i| i + 1);
    let long_name = ix.msg_long.get(&m.id).copied();
    let shown_name = long_name.unwrap_or(&m.name);
    let name = quote(shown_name);
    // The id as written: can-dbc masks an extended one to 29 bits and a
    // standard one to 16, so `BO_ 4294967295` would silently become 0x1FFFFFFF.
    if let Some((_, Some(raw))) = found {
        let fits = if raw & 0x8000_0000 != 0 {
            raw <= 0x9FFF_FFFF
        } else {
            raw <= 0x7FF
        };
        if !fits {
            return Err(at(
                line,
                1,
                format!(
                    "message {name} has id {raw}, which is no CAN id: a standard id is 0..=2047, an extended one 0..=0x1FFFFFFF written with bit 31 set (2147483648 + id)"
                ),
            ));
        }
    }
    if !extended && id > 0x7FF {
        return Err(at(
            line,
            1,
            format!("message {name} has id {id}, more than 11 bits; extended ids are written with bit 31 set"),
        ));
    }
    let max_len = FRAME_LENGTHS[FRAME_LENGTHS.len() - 1];
    if m.size as usize > max_len {
        return Err(at(
            line,
            1,
            format!(
                "message {name} has length {} bytes, more than any CAN frame carries ({max_len} bytes)",
                m.size
            ),
        ));
    }
    let size = m.size as usize;
    if !FRAME_LENGTHS.contains(&size) {
        // cantools loads these too, even strict: the signals fit in `size`
        // bytes, and frames of the next frame length decode.
        notes.push(format!(
            "line {line}: message {name} has length {size} bytes, no CAN frame length (0..=8, 12, 16, 20, 24, 32, 48, 64): its frames decode from their first {size} bytes"
        ));
    }
    let format = ix.frame_format.get(&m.id).copied().or(ix.frame_format_default);
    let format_name = format.map(|v| (v, enum_value(v, ix.frame_format_names, &VFRAME_FORMATS)));
    let fd = match format_name {
        None => size > 8,
        Some((_, Some(n))) if n.ends_with("_FD") => true,
        Some((_, Some(n))) if VFRAME_FORMATS.contains(&n) => {
            if size > 8 {
                notes.push(format!(
                    "line {line}: message {name} has VFrameFormat {n} but {size} bytes, more than a classic frame carries: read as CAN FD"
                ));
            }
            size > 8
        }
        Some((v, _)) => {
            notes.push(format!(
                "line {line}: message {name} has VFrameFormat {}, none of StandardCAN, ExtendedCAN, J1939PG, StandardCAN_FD, ExtendedCAN_FD: read as {}",
                attr_shown(v),
                if size > 8 { "CAN FD (more than 8 bytes)" } else { "classic CAN" }
            ));
            size > 8
        }
    };
    let brs = match ix.brs.get(&m.id).copied().or(ix.brs_default) {
        // Vector's definition: enum "0","1" with the default "1".
        None => fd,
        Some(v) => match enum_value(v, ix.brs_names, &["0", "1"]) {
            Some("1") => fd,
            Some("0") => false,
            _ => {
                notes.push(format!(
                    "line {line}: message {name} has CANFD_BRS {}, neither 0 nor 1: read as 1 (Vector's default)",
                    attr_shown(v)
                ));
                fd
            }
        },
    };
    let cycle_time_ms = match ix.cycle.get(&m.id).copied().or(ix.cycle_default) {
        None => None,
        Some(v) => match attr_u64(v) {
            // 0: not cyclic (an event message), as Vector tools write it.
            Some(0) => None,
            Some(c) if c <= u32::MAX as u64 => Some(c as u32),
            _ => {
                return Err(at(
                    line,
                    1,
                    format!(
                        "message {name}: GenMsgCycleTime {} is not a whole number of milliseconds (0 or absent: not cyclic)",
                        attr_shown(v)
                    ),
                ));
            }
        },
    };
    let places = ix.signal_places(bo_line);
    let mut signals: Vec<SignalDef> = Vec::with_capacity(m.signals.len());
    let mut bits: Vec<[u64; 8]> = Vec::with_capacity(m.signals.len());
    let mut seen: HashMap<&str, ()> = HashMap::with_capacity(m.signals.len());
    for s in &m.signals {
        let (sline, scol) = places.get(s.name.as_str()).copied().unwrap_or((line, 1));
        let err = |msg: String| {
            at(
                sline,
                scol,
                format!("signal {}.{}: {msg}", quote(&m.name), quote(&s.name)),
            )
        };
        if seen.insert(s.name.as_str(), ()).is_some() {
            return Err(err("defined twice in the message".into()));
        }
        if s.size == 0 || s.size > 64 {
            return Err(err(format!("length {} is not in 1..=64", s.size)));
        }
        if s.start_bit >= 512 {
            return Err(err(format!("start bit {} is past any CAN payload", s.start_bit)));
        }
        if s.factor == 0.0 || !s.factor.is_finite() || !s.offset.is_finite() {
            return Err(err(format!("factor {} / offset {} is not usable", s.factor, s.offset)));
        }
        let value_type = match ix.ext_types.get(&(m.id, s.name.as_str())).copied() {
            Some(can_dbc::SignalExtendedValueType::IEEEfloat32Bit) => ValueType::Float32,
            Some(can_dbc::SignalExtendedValueType::IEEEdouble64bit) => ValueType::Float64,
            _ => match s.value_type {
                can_dbc::ValueType::Signed => ValueType::Signed,
                can_dbc::ValueType::Unsigned => ValueType::Unsigned,
            },
        };
        // The physical range must be representable: |factor| × the largest
        // raw magnitude + |offset| (for float signals, factor and offset
        // themselves) at most MAX_PHYSICAL.
        let largest_raw = match value_type {
            ValueType::Float32 | ValueType::Float64 => 1.0,
            ValueType::Unsigned => 2f64.powi(s.size as i32),
            ValueType::Signed => 2f64.powi(s.size as i32 - 1),
        };
        let reach = s.factor.abs() * largest_raw + s.offset.abs();
        if reach.is_nan() || reach > MAX_PHYSICAL {
            return Err(err(format!(
                "factor {:e} / offset {:e} scale its values to about {reach:.2e}, beyond the {MAX_PHYSICAL:.2e} a physical value may reach",
                s.factor, s.offset
            )));
        }
        let spec = SignalSpec {
            start_bit: s.start_bit as u16,
            len: s.size as u8,
            order: match s.byte_order {
                can_dbc::ByteOrder::LittleEndian => ByteOrder::LittleEndian,
                can_dbc::ByteOrder::BigEndian => ByteOrder::BigEndian,
            },
            value_type,
            factor: s.factor,
            offset: s.offset,
            min: numeric(&s.min),
            max: numeric(&s.max),
        };
        spec.check_layout(size).map_err(|e| err(e.to_string()))?;
        if spec.min > spec.max {
            return Err(err(format!("minimum {} is above maximum {}", spec.min, spec.max)));
        }
        let multiplex = match s.multiplexer_indicator {
            can_dbc::MultiplexIndicator::Multiplexor => Multiplex::Multiplexor,
            can_dbc::MultiplexIndicator::MultiplexedSignal(v) => Multiplex::Multiplexed(v),
            can_dbc::MultiplexIndicator::MultiplexorAndMultiplexedSignal(v) => Multiplex::Multiplexed(v),
            can_dbc::MultiplexIndicator::Plain => Multiplex::Plain,
        };
        let mut mine = [0u64; 8];
        {
            let mut probe = [0u8; 64];
            spec.insert(&mut probe, u64::MAX);
            for (i, b) in probe.iter().enumerate() {
                mine[i / 8] |= (*b as u64) << (8 * (i % 8));
            }
        }
        let mut values: Vec<(i64, String)> = ix
            .values
            .get(&(m.id, s.name.as_str()))
            .copied()
            .unwrap_or(&[])
            .iter()
            .map(|v| (v.id, v.description.clone()))
            .collect();
        values.sort_by_key(|(v, _)| *v);
        values.dedup_by_key(|(v, _)| *v);
        bits.push(mine);
        signals.push(SignalDef {
            name: s.name.clone(),
            spec,
            unit: s.unit.clone(),
            values,
            multiplex,
            mux_switch: None,
            mux_ranges: Vec::new(),
            receivers: s.receivers.clone(),
            comment: ix.sig_comment.get(&(m.id, s.name.as_str())).map(|c| c.to_string()),
            decimals: match value_type {
                ValueType::Float32 | ValueType::Float64 => None,
                _ => decimals(s.factor).zip(decimals(s.offset)).map(|(a, b)| a.max(b)),
            },
            line: sline,
        });
    }
    resolve_multiplexing(ix, m, &mut signals, notes)?;
    // Overlap: two signals may share bits only if they are never present
    // together: some switch selects them with disjoint values.
    let chains: Vec<MuxChain<'_>> = (0..signals.len()).map(|i| mux_chain(&signals, i)).collect();
    for i in 0..signals.len() {
        for j in 0..i {
            if !bits[i].iter().zip(&bits[j]).any(|(a, b)| a & b != 0) {
                continue;
            }
            let exclusive = chains[i].iter().any(|(x, ra)| {
                chains[j]
                    .iter()
                    .any(|(y, rb)| x == y && ra.iter().all(|a| rb.iter().all(|b| a.1 < b.0 || b.1 < a.0)))
            });
            if !exclusive {
                let (o, s) = (&signals[j], &signals[i]);
                return Err(at(
                    s.line,
                    places.get(m.signals[i].name.as_str()).map_or(1, |p| p.1),
                    format!(
                        "signal {}.{}: shares bits with signal {}, and no multiplexor value separates them",
                        quote(&m.name),
                        quote(&m.signals[i].name),
                        quote(&o.name)
                    ),
                ));
            }
        }
    }
    // Long names last: every table above is keyed by the names as written.
    for (def, s) in signals.iter_mut().zip(&m.signals) {
        if let Some(long) = ix.sig_long.get(&(m.id, s.name.as_str())) {
            def.name = long.to_string();
        }
    }
    let mut long_seen: HashMap<&str, ()> = HashMap::with_capacity(signals.len());
    for s in &signals {
        if long_seen.insert(s.name.as_str(), ()).is_some() {
            return Err(at(
                s.line,
                1,
                format!(
                    "signal {name}.{}: its SystemSignalLongSymbol is the name of another signal of the message",
                    quote(&s.name)
                ),
            ));
        }
    }
    drop(long_seen);
    Ok(MessageDef {
        id,
        extended,
        name: shown_name.to_string(),
        size,
        fd,
        brs,
        transmitter: m.transmitter.clone(),
        cycle_time_ms,
        multiplexor: signals
            .iter()
            .position(|s| s.multiplex == Multiplex::Multiplexor && s.mux_switch.is_none()),
        signals,
        comment: ix.msg_comment.get(&m.id).map(|c| c.to_string()),
        line,
        index: 0,
    })
}

/// Switches up a signal's chain, each with the ranges that select the one below.
type MuxChain<'a> = Vec<(usize, &'a [(u64, u64)])>;

/// The switches up from signal `i`: each (switch, the ranges it selects
/// the signal below it with), nearest first.
fn mux_chain(signals: &[SignalDef], i: usize) -> MuxChain<'_> {
    let mut out = Vec::new();
    let mut cur = i;
    while let Some(x) = signals[cur].mux_switch {
        if out.len() > signals.len() {
            break;
        }
        out.push((x, signals[cur].mux_ranges.as_slice()));
        cur = x;
    }
    out
}

/// Sets each signal's switch and selecting values, as the DBC format
/// defines them: an `SG_MUL_VAL_ <id> <signal> <switch> a-b, c-d;` line
/// (extended multiplexing) says it for its signal, whatever the `SG_` line's
/// indicator (cantools writes nested switches as `M` signals and says their
/// selection only there); otherwise `mN` (or `mNM`) means "when the
/// message's multiplexor is N". Refuses a signal `mN` with no switch to
/// select it, and switches that select each other in a cycle.
fn resolve_multiplexing(
    ix: &Index<'_>,
    m: &can_dbc::Message,
    signals: &mut [SignalDef],
    notes: &mut Vec<String>,
) -> Result<(), DbcError> {
    let pos: HashMap<&str, usize> = m
        .signals
        .iter()
        .enumerate()
        .map(|(i, s)| (s.name.as_str(), i))
        .collect();
    let mut extended = vec![false; signals.len()];
    if let Some(lines) = ix.ext_mux.get(&m.id) {
        for x in lines {
            let (Some(&i), Some(&sw)) = (
                pos.get(x.signal_name.as_str()),
                pos.get(x.multiplexor_signal_name.as_str()),
            ) else {
                notes.push(format!(
                    "SG_MUL_VAL_ {} {} {}: message {} has no such signal: ignored",
                    m.id.raw(),
                    quote(&x.signal_name),
                    quote(&x.multiplexor_signal_name),
                    quote(&m.name)
                ));
                continue;
            };
            let s = &mut signals[i];
            if sw == i || (s.mux_switch.is_some() && s.mux_switch != Some(sw)) {
                return Err(at(
                    s.line,
                    1,
                    format!(
                        "signal {}.{}: SG_MUL_VAL_ names {} as its multiplexor, {}",
                        quote(&m.name),
                        quote(&x.signal_name),
                        quote(&x.multiplexor_signal_name),
                        if sw == i {
                            "itself".to_string()
                        } else {
                            format!(
                                "and another line names {}",
                                quote(&m.signals[s.mux_switch.unwrap_or(0)].name)
                            )
                        }
                    ),
                ));
            }
            s.mux_switch = Some(sw);
            s.mux_ranges.extend(
                x.mappings
                    .iter()
                    .map(|r| (r.min_value.min(r.max_value), r.max_value.max(r.min_value))),
            );
            if s.multiplex == Multiplex::Plain {
                s.multiplex = Multiplex::Multiplexed(s.mux_ranges.first().map_or(0, |r| r.0));
            }
            extended[i] = true;
        }
    }
    let roots: Vec<usize> = (0..signals.len())
        .filter(|&i| signals[i].multiplex == Multiplex::Multiplexor && !extended[i])
        .collect();
    for i in 0..signals.len() {
        let Multiplex::Multiplexed(v) = signals[i].multiplex else {
            continue;
        };
        if extended[i] {
            continue;
        }
        // `mN` without SG_MUL_VAL_: the multiplexor is the message's `M`
        // (several `M` and no SG_MUL_VAL_ line to choose is ambiguous).
        let root = match roots.as_slice() {
            [r] => *r,
            [] => {
                return Err(at(
                    signals[i].line,
                    1,
                    format!(
                        "signal {}.{}: multiplexed (m{v}) but the message has no multiplexor (M)",
                        quote(&m.name),
                        quote(&m.signals[i].name)
                    ),
                ));
            }
            several => {
                let names: Vec<String> = several.iter().map(|&r| quote(&m.signals[r].name)).collect();
                return Err(at(
                    signals[i].line,
                    1,
                    format!(
                        "signal {}.{}: multiplexed (m{v}), the message has several multiplexors ({}) and no SG_MUL_VAL_ line says which selects it",
                        quote(&m.name),
                        quote(&m.signals[i].name),
                        names.join(", ")
                    ),
                ));
            }
        };
        if root == i {
            continue;
        }
        signals[i].mux_switch = Some(root);
        signals[i].mux_ranges = vec![(v, v)];
    }
    for s in signals.iter_mut() {
        s.mux_ranges.sort_unstable();
        s.mux_ranges.dedup();
    }
    // Cycles: a chain longer than the message has signals loops.
    for i in 0..signals.len() {
        let mut cur = i;
        let mut steps = 0;
        while let Some(x) = signals[cur].mux_switch {
            steps += 1;
            if steps > signals.len() {
                return Err(at(
                    signals[i].line,
                    1,
                    format!(
                        "signal {}.{}: its multiplexors select each other in a cycle (SG_MUL_VAL_)",
                        quote(&m.name),
                        quote(&m.signals[i].name)
                    ),
                ));
            }
            cur = x;
        }
    }
    Ok(())
}

/// Number of decimal places of `x` in its shortest round-trip form, if at most 9.
fn decimals(x: f64) -> Option<u8> {
    let s = format!("{x}");
    match s.split_once('.') {
        None => Some(0),
        Some((_, frac)) if frac.len() <= 9 => Some(frac.len() as u8),
        _ => None,
    }
}

impl fmt::Display for MessageDef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (0x{:X}, {} bytes)", self.name, self.id, self.size)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dbc_of_more_than_65534_messages_decodes_each_frame_as_its_own_message() {
        // Regression: the standard-id index was stored as u16, so a standard
        // message after the 65,535th message pointed at another one.
        let mut text = String::from("VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n");
        for i in 0..65_600u32 {
            text.push_str(&format!("BO_ {} E{i}: 1 ECU\n\n", 0x8000_0000u32 | i));
        }
        text.push_str("BO_ 256 Late: 2 ECU\n SG_ A : 0|16@1+ (1,0) [0|65535] \"\" ECU\n");
        let db = Database::parse(&text).unwrap();
        assert_eq!(db.messages().len(), 65_601);
        assert_eq!(db.message(256, false).map(|m| m.name.as_str()), Some("Late"));
        assert_eq!(db.message(65_599, true).map(|m| m.name.as_str()), Some("E65599"));
    }

    #[test]
    fn an_id_as_written_beyond_29_bits_is_refused_not_masked() {
        let text = "VERSION \"\"\n\nBU_: ECU\n\nBO_ 4294967295 M: 8 ECU\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" ECU\n";
        let e = Database::parse(text).unwrap_err().to_string();
        assert!(e.starts_with("5:1:") && e.contains("4294967295"), "{e}");
    }

    #[test]
    fn loads_the_protocol() {
        let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
        let m = db.message(68, false).unwrap();
        assert_eq!(m.name, "TorqueCmd");
        assert_eq!(m.cycle_time_ms, Some(2));
        assert_eq!(db.message(16, false).unwrap().cycle_time_ms, None);
        assert!(db.message(68, true).is_none());
        assert!(db.message(5000, false).is_none());
        assert_eq!(db.baudrate, Some(1_000_000));
    }

    #[test]
    fn syntax_error_has_line_and_column() {
        let bad = srx_protocol::SRX4CH_DBC.replacen(" SG_ Sequence : 16|8@1+", " SG_ Sequence : 16|8@1x", 1);
        let e = Database::parse(&bad).unwrap_err();
        let (line, _col) = e.line_col().unwrap();
        let want = bad.lines().position(|l| l.contains("SG_ Sequence")).unwrap() + 1;
        assert_eq!(line, want, "{e}");
    }

    #[test]
    fn layout_error_names_signal_line() {
        let bad = srx_protocol::SRX4CH_DBC.replacen(" SG_ Sequence : 16|8@1+", " SG_ Sequence : 12|8@1+", 1);
        let e = Database::parse(&bad).unwrap_err();
        let want = bad.lines().position(|l| l.contains("SG_ Sequence")).unwrap() + 1;
        assert_eq!(e.line_col().unwrap(), (want, 6), "{e}");
        assert!(e.to_string().contains("ControllerCmd.Sequence"), "{e}");
    }

    #[test]
    fn line_col_counts_from_one() {
        assert_eq!(line_col_of_offset("ab\ncd", 0), (1, 1));
        assert_eq!(line_col_of_offset("ab\ncd", 4), (2, 2));
        assert_eq!(line_col_of_remaining("ab\ncd", "d"), (2, 2));
    }
}
