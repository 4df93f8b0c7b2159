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
    /// Name as in the DBC.
    pub name: String,
    /// Bit layout, scaling and range, for [`crate::codec`].
    pub spec: SignalSpec,
    /// Unit string (may be empty).
    pub unit: String,
    /// Value table (`VAL_`), sorted by raw value.
    pub values: Vec<(i64, String)>,
    /// Multiplexing role.
    pub multiplex: Multiplex,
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
    /// Name as in the DBC.
    pub name: String,
    /// Payload length in bytes (the DBC's DLC).
    pub size: usize,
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
    /// Index of the multiplexer switch signal, if the message is multiplexed.
    pub multiplexor: Option<usize>,
}

impl MessageDef {
    /// A signal by name.
    pub fn signal(&self, name: &str) -> Option<&SignalDef> {
        self.signals.iter().find(|s| s.name == name)
    }
}

/// The largest DBC file [`Database::from_file`] reads \[bytes\]: 64 MiB. The
/// largest DBCs of whole vehicles are a few megabytes; a larger file is the
/// wrong one (`/dev/zero`), refused after reading at most one byte more.
/// Loading is linear in the file's size (every lookup is indexed once).
pub const MAX_DBC_BYTES: u64 = 64 << 20;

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
    /// The frame's length differs from the DBC's DLC for its id.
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
    /// The payload (length already checked).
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
        let switch = self
            .message
            .multiplexor
            .and_then(|i| self.message.signals.get(i))
            .map(|s| extract(&s.spec));
        self.message.signals.iter().enumerate().filter_map(move |(index, def)| {
            if let Multiplex::Multiplexed(v) = def.multiplex
                && switch != Some(v)
            {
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
        let dbc = can_dbc::Dbc::try_from(text).map_err(|e| parse_error(text, &e))?;
        let index = Index::new(text, &dbc);
        let mut messages = Vec::with_capacity(dbc.messages.len());
        for (k, m) in dbc.messages.iter().enumerate() {
            let mut def = message_def(&index, k, m)?;
            def.index = messages.len();
            messages.push(def);
        }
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
        Ok(self)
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
        if data.len() != message.size {
            return Err(FrameDecodeError::WrongLength {
                id,
                name: message.name.clone(),
                expected: message.size,
                got: data.len(),
            });
        }
        Ok(Lookup::Known(Decoded { message, data }))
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

fn parse_error(text: &str, e: &can_dbc::DbcError) -> DbcError {
    match e {
        can_dbc::DbcError::Pest(pe) => {
            let pos = match pe.location {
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
                .and_then(|n| text.find(&n))
                .map_or((1, 1), |p| line_col_of_offset(text, p));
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
    msg_comment: HashMap<can_dbc::MessageId, &'a str>,
    sig_comment: HashMap<(can_dbc::MessageId, &'a str), &'a str>,
    values: HashMap<(can_dbc::MessageId, &'a str), &'a [can_dbc::ValDescription]>,
    ext_types: HashMap<(can_dbc::MessageId, &'a str), &'a can_dbc::SignalExtendedValueType>,
    same_order: bool,
}

impl<'a> Index<'a> {
    fn new(text: &'a str, dbc: &'a can_dbc::Dbc) -> Self {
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
        let same_order = bo.len() == dbc.messages.len()
            && bo
                .iter()
                .zip(&dbc.messages)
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
            msg_comment: HashMap::new(),
            sig_comment: HashMap::new(),
            values: HashMap::new(),
            ext_types: HashMap::new(),
            same_order,
        };
        // The first of several wins, as in can-dbc's lookups.
        for a in &dbc.attribute_values_message {
            if a.name == "GenMsgCycleTime" {
                idx.cycle.entry(a.message_id).or_insert(&a.value);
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

fn message_def(ix: &Index<'_>, k: usize, m: &can_dbc::Message) -> Result<MessageDef, DbcError> {
    let (id, extended) = match m.id {
        can_dbc::MessageId::Standard(i) => (i as u32, false),
        can_dbc::MessageId::Extended(i) => (i, true),
    };
    let found = ix.message_line(k, m.id);
    let bo_line = found.map(|(i, _)| i);
    let line = bo_line.map_or(1, |i| i + 1);
    let name = quote(&m.name);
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
    if !FRAME_LENGTHS.contains(&(m.size as usize)) {
        return Err(at(
            line,
            1,
            format!(
                "message {name} has DLC {}, not a CAN frame length (0..=8, or for CAN FD 12, 16, 20, 24, 32, 48, 64 bytes)",
                m.size
            ),
        ));
    }
    let size = m.size as usize;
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
    for s in &m.signals {
        let (sline, scol) = places.get(s.name.as_str()).copied().unwrap_or((line, 1));
        let err = |msg: String| at(sline, scol, format!("signal {}.{}: {msg}", m.name, s.name));
        if signals.iter().any(|o| o.name == s.name) {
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
        // Overlap: two signals may share bits only if both are multiplexed
        // and selected by different switch values.
        let mut mine = [0u64; 8];
        {
            let mut probe = [0u8; 64];
            spec.insert(&mut probe, u64::MAX);
            for (i, b) in probe.iter().enumerate() {
                mine[i / 8] |= (*b as u64) << (8 * (i % 8));
            }
        }
        for (o, ob) in signals.iter().zip(&bits) {
            let exclusive = matches!((o.multiplex, multiplex),
                (Multiplex::Multiplexed(a), Multiplex::Multiplexed(b)) if a != b);
            if !exclusive && mine.iter().zip(ob).any(|(a, b)| a & b != 0) {
                return Err(err(format!("shares bits with signal {}", o.name)));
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
            receivers: s.receivers.clone(),
            comment: ix.sig_comment.get(&(m.id, s.name.as_str())).map(|c| c.to_string()),
            decimals: match value_type {
                ValueType::Float32 | ValueType::Float64 => None,
                _ => decimals(s.factor).zip(decimals(s.offset)).map(|(a, b)| a.max(b)),
            },
            line: sline,
        });
    }
    Ok(MessageDef {
        id,
        extended,
        name: m.name.clone(),
        size,
        transmitter: m.transmitter.clone(),
        cycle_time_ms,
        multiplexor: signals.iter().position(|s| s.multiplex == Multiplex::Multiplexor),
        signals,
        comment: ix.msg_comment.get(&m.id).map(|c| c.to_string()),
        line,
        index: 0,
    })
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
