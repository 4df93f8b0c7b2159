//! The code generator: `dbc/srx4ch.dbc` -> `protocol/src/messages_gen.rs`, one
//! struct per message, value-table enums, the `Message` enum and the `decode`
//! dispatcher, all calling srx-protocol's one codec.
//!
//! The generated file is checked in (a firmware author reads it, and no build
//! script compiles the loader a second time); the test
//! `generated_messages_match_the_dbc` regenerates it and fails on any
//! difference. After editing the DBC, regenerate with
//! `SRX_REGENERATE=1 cargo test -p srx-dbc generated_messages_match_the_dbc`.
//!
//! Classic messages keep their payload in 8 bytes and read and write
//! signals as one 64-bit word (`extract8`, `insert8`). A CAN FD message
//! ([`MessageDef::fd`]) keeps its payload in an array of its length (up to
//! 64 bytes), goes through the codec's general `extract` / `insert`, and
//! builds its frame with `Frame::fd` (its BRS flag from the DBC, checked
//! when the generated code compiles); it also gets the constants `FD` and
//! `BRS`. Its length must be a CAN FD length (0..=8, 12, 16, 20, 24, 32,
//! 48, 64).

use crate::load::{Database, MessageDef, Multiplex, SignalDef};
use srx_protocol::codec::{ByteOrder, SignalSpec, ValueType};
use std::fmt::Write as _;

/// What the generator does not support in a DBC (the line is the DBC's).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {what}")]
pub struct CodegenError {
    /// 1-based line of the message or signal in the DBC file.
    pub line: usize,
    /// What is not supported, and where.
    pub what: String,
}

fn unsupported(line: usize, what: String) -> CodegenError {
    CodegenError { line, what }
}

/// `AliveCounter` -> `alive_counter`, `Qd1` -> `qd1`, `PSDValue` -> `psd_value`.
fn snake(name: &str) -> String {
    let chars: Vec<char> = name.chars().collect();
    let mut s = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if c.is_ascii_uppercase() {
            let prev = if i > 0 { Some(chars[i - 1]) } else { None };
            let next = chars.get(i + 1).copied();
            let boundary = match prev {
                Some(p) if p.is_ascii_lowercase() || p.is_ascii_digit() => true,
                Some(p) if p.is_ascii_uppercase() => next.is_some_and(|n| n.is_ascii_lowercase()),
                _ => false,
            };
            if boundary && !s.ends_with('_') {
                s.push('_');
            }
            s.push(c.to_ascii_lowercase());
        } else if c.is_ascii_alphanumeric() {
            s.push(c);
        } else if !s.ends_with('_') {
            s.push('_');
        }
    }
    if s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    match s.as_str() {
        "type" | "fn" | "match" | "loop" | "move" | "ref" | "self" | "super" | "crate" | "impl" | "mod" | "use"
        | "where" | "async" | "await" | "dyn" | "box" | "new" | "payload" | "seal" | "to_frame" | "crc_ok" => {
            s.push('_');
            s
        }
        _ => s,
    }
}

/// A value-table label as a CamelCase variant name.
fn camel(label: &str) -> String {
    let mut s = String::new();
    for part in label.split(|c: char| !c.is_ascii_alphanumeric()) {
        let mut it = part.chars();
        if let Some(f) = it.next() {
            s.push(f.to_ascii_uppercase());
            s.extend(it);
        }
    }
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, 'V');
    }
    if s == "Other" || s == "Self" {
        s.push('_');
    }
    s
}

fn f64_lit(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn spec_lit(s: &SignalSpec) -> String {
    format!(
        "SignalSpec {{ start_bit: {}, len: {}, order: ByteOrder::{:?}, value_type: ValueType::{:?}, factor: {}, offset: {}, min: {}, max: {} }}",
        s.start_bit,
        s.len,
        s.order,
        s.value_type,
        f64_lit(s.factor),
        f64_lit(s.offset),
        f64_lit(s.min),
        f64_lit(s.max)
    )
}

fn doc(out: &mut String, indent: &str, text: &str) {
    for line in text.lines() {
        let _ = writeln!(out, "{indent}#[doc = {:?}]", format!(" {line}"));
    }
}

struct Sig<'a> {
    def: &'a SignalDef,
    fname: String,
    cname: String,
    /// Enum type name if the signal has a value table.
    enum_name: Option<String>,
    signed_raw: bool,
}

fn is_e2e(m: &MessageDef) -> Result<bool, CodegenError> {
    let crc = m.signal("Crc");
    let ac = m.signal("AliveCounter");
    match (crc, ac) {
        (None, None) => Ok(false),
        (Some(c), Some(a)) => {
            let ok_c = c.spec.start_bit == 0
                && c.spec.len == 8
                && c.spec.value_type == ValueType::Unsigned
                && c.spec.order == ByteOrder::LittleEndian;
            let ok_a = a.spec.start_bit == 8
                && a.spec.len == 4
                && a.spec.value_type == ValueType::Unsigned
                && a.spec.order == ByteOrder::LittleEndian;
            if ok_c && ok_a {
                Ok(true)
            } else {
                Err(unsupported(
                    m.line,
                    format!("message {}: E2E needs Crc at 0|8@1+ and AliveCounter at 8|4@1+", m.name),
                ))
            }
        }
        _ => Err(unsupported(
            m.line,
            format!("message {} has only one of Crc / AliveCounter; E2E needs both", m.name),
        )),
    }
}

/// The Rust source of `protocol/src/messages_gen.rs` for a database: one
/// struct per message, value-table enums, `Message` and `decode`.
pub fn generate(db: &Database) -> Result<String, CodegenError> {
    generate_from(
        db,
        "dbc/srx4ch.dbc",
        "SRX_REGENERATE=1 cargo test -p srx-dbc generated_messages_match_the_dbc",
    )
}

/// [`generate`] for the DBC at `source` (named in the file's header, with
/// the command that regenerates it).
pub fn generate_from(db: &Database, source: &str, regenerate: &str) -> Result<String, CodegenError> {
    let mut o = String::new();
    let _ = write!(
        o,
        "// Generated by srx-dbc (dbc-tool/src/codegen.rs) from {source}. Do not edit:\n// regenerate with `{regenerate}`.\n\n"
    );
    o.push_str("use crate::codec::{ByteOrder, SignalSpec, ValueType};\nuse crate::frame::Frame;\n\n");
    let mut names = Vec::new();
    for m in db.messages() {
        if m.extended || m.id > 0x7FF {
            return Err(unsupported(
                m.line,
                format!("message {}: the generated types support 11-bit ids only", m.name),
            ));
        }
        if m.size > 8 && !m.fd {
            return Err(unsupported(
                m.line,
                format!("message {}: DLC {} > 8 on a classic CAN message", m.name, m.size),
            ));
        }
        if m.fd && !srx_protocol::frame::is_valid_fd_len(m.size) {
            return Err(unsupported(
                m.line,
                format!(
                    "message {}: length {} is no CAN FD length (0-8, 12, 16, 20, 24, 32, 48, 64)",
                    m.name, m.size
                ),
            ));
        }
        if m.signals.iter().any(|s| s.multiplex != Multiplex::Plain) {
            return Err(unsupported(
                m.line,
                format!(
                    "message {}: multiplexed signals are not supported by the generator",
                    m.name
                ),
            ));
        }
        if !m.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(unsupported(
                m.line,
                format!("message name {} is not an identifier", m.name),
            ));
        }
        let e2e = is_e2e(m)?;
        let sigs: Vec<Sig> = m
            .signals
            .iter()
            .map(|def| {
                let fname = snake(&def.name);
                Sig {
                    def,
                    cname: fname.trim_end_matches('_').to_uppercase(),
                    fname,
                    enum_name: (!def.values.is_empty()).then(|| format!("{}{}", m.name, def.name)),
                    signed_raw: def.spec.value_type == ValueType::Signed,
                }
            })
            .collect();
        for s in &sigs {
            if s.enum_name.is_some() && s.signed_raw {
                return Err(unsupported(
                    s.def.line,
                    format!(
                        "signal {}.{}: value tables on signed signals are not supported",
                        m.name, s.def.name
                    ),
                ));
            }
            if s.def.values.iter().any(|(v, _)| *v < 0) {
                return Err(unsupported(
                    s.def.line,
                    format!(
                        "signal {}.{}: negative value-table entry on an unsigned signal",
                        m.name, s.def.name
                    ),
                ));
            }
        }
        for (i, a) in sigs.iter().enumerate() {
            if sigs[..i].iter().any(|b| b.fname == a.fname) {
                return Err(unsupported(
                    a.def.line,
                    format!(
                        "signal {}.{}: its Rust name {} clashes with another signal",
                        m.name, a.def.name, a.fname
                    ),
                ));
            }
        }
        for s in &sigs {
            if let Some(en) = &s.enum_name {
                gen_enum(&mut o, en, m, s.def);
            }
        }
        gen_struct(&mut o, m, &sigs, e2e);
        names.push(m.name.clone());
    }

    // The Message enum and the dispatcher.
    o.push_str("/// Any message of the protocol, decoded by [`decode`].\n");
    o.push_str("#[derive(Clone, Copy, Debug, PartialEq)]\npub enum Message {\n");
    for m in db.messages() {
        let _ = writeln!(o, "    /// [`{0}`] (id {1}).\n    {0}({0}),", m.name, m.id);
    }
    o.push_str("}\n\n");
    o.push_str("impl Message {\n");
    for (fname, ret, body) in [
        ("id", "u32", "{m}::ID"),
        ("name", "&'static str", "{m}::NAME"),
        ("is_e2e", "bool", "{m}::E2E"),
    ] {
        let _ = writeln!(
            o,
            "    /// The message's `{}`.\n    pub fn {fname}(&self) -> {ret} {{\n        match self {{",
            fname.to_uppercase()
        );
        for m in db.messages() {
            let _ = writeln!(
                o,
                "            Message::{0}(_) => {1},",
                m.name,
                body.replace("{m}", &m.name)
            );
        }
        o.push_str("        }\n    }\n");
    }
    o.push_str("    /// The payload bytes.\n    pub fn payload(&self) -> &[u8] {\n        match self {\n");
    for m in db.messages() {
        let _ = writeln!(o, "            Message::{}(x) => x.payload(),", m.name);
    }
    o.push_str("        }\n    }\n");
    o.push_str("    /// The frame to send.\n    pub fn to_frame(&self) -> Frame {\n        match self {\n");
    for m in db.messages() {
        let _ = writeln!(o, "            Message::{}(x) => x.to_frame(),", m.name);
    }
    o.push_str("        }\n    }\n}\n\n");
    for m in db.messages() {
        let _ = writeln!(
            o,
            "impl From<{0}> for Message {{\n    fn from(x: {0}) -> Self {{\n        Message::{0}(x)\n    }}\n}}\n",
            m.name
        );
    }
    let _ = writeln!(
        o,
        "/// Every message id of the protocol, in DBC order.\npub const IDS: [u32; {}] = [{}];\n",
        db.messages().len(),
        db.messages()
            .iter()
            .map(|m| m.id.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    o.push_str(
        "/// Decodes a payload by id: the typed message, [`DecodeError::UnknownId`] for an id\n\
         /// the protocol does not define, [`DecodeError::WrongLength`] for a payload whose\n\
         /// length is not the DBC's DLC.\n",
    );
    o.push_str("#[inline]\npub fn decode(id: u32, data: &[u8]) -> Result<Message, DecodeError> {\n    match id {\n");
    for m in db.messages() {
        let _ = writeln!(
            o,
            "        {1} => {0}::from_payload(data).map(Message::{0}),",
            m.name, m.id
        );
    }
    o.push_str("        _ => Err(DecodeError::UnknownId { id }),\n    }\n}\n\n");
    o.push_str(
        "/// Decodes a frame: like [`decode`], and refuses remote/error frames and 29-bit ids\n\
         /// (the protocol uses 11-bit ids only).\n\
         #[inline]\npub fn decode_frame(f: &Frame) -> Result<Message, DecodeError> {\n\
         \x20   if !f.is_data() {\n        return Err(DecodeError::NotData { id: f.id });\n    }\n\
         \x20   if f.extended {\n        return Err(DecodeError::UnknownId { id: f.id });\n    }\n\
         \x20   decode(f.id, f.data())\n}\n",
    );
    let _ = names;
    Ok(o)
}

fn gen_enum(o: &mut String, en: &str, m: &MessageDef, s: &SignalDef) {
    let mut variants: Vec<(String, u64, &str)> = Vec::new();
    for (v, label) in &s.values {
        let mut name = camel(label);
        if variants.iter().any(|(n, _, _)| *n == name) {
            name = format!("{name}{v}");
        }
        variants.push((name, *v as u64, label));
    }
    let _ = writeln!(
        o,
        "/// Value table of [`{}::{}`](struct@{}) (`VAL_ {} {}`).",
        m.name,
        snake(&s.name),
        m.name,
        m.id,
        s.name
    );
    o.push_str("#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]\n");
    let _ = writeln!(o, "pub enum {en} {{");
    for (n, v, label) in &variants {
        let _ = writeln!(o, "    /// {v}: \"{}\"", label.replace('"', "'"));
        let _ = writeln!(o, "    {n},");
    }
    o.push_str("    /// A raw value the table does not name.\n    Other(u64),\n}\n\n");
    let _ = writeln!(o, "impl {en} {{");
    o.push_str("    /// From the raw signal value.\n    #[inline]\n    pub const fn from_raw(raw: u64) -> Self {\n        match raw {\n");
    for (n, v, _) in &variants {
        let _ = writeln!(o, "            {v} => Self::{n},");
    }
    o.push_str("            r => Self::Other(r),\n        }\n    }\n");
    o.push_str(
        "    /// The raw signal value.\n    #[inline]\n    pub const fn to_raw(self) -> u64 {\n        match self {\n",
    );
    for (n, v, _) in &variants {
        let _ = writeln!(o, "            Self::{n} => {v},");
    }
    o.push_str("            Self::Other(r) => r,\n        }\n    }\n");
    o.push_str("    /// The DBC's label (`None` for `Other`).\n    pub const fn label(self) -> Option<&'static str> {\n        match self {\n");
    for (n, _, label) in &variants {
        let _ = writeln!(o, "            Self::{n} => Some({label:?}),");
    }
    o.push_str("            Self::Other(_) => None,\n        }\n    }\n}\n\n");
}

fn gen_struct(o: &mut String, m: &MessageDef, sigs: &[Sig], e2e: bool) {
    let name = &m.name;
    let mut header = m.comment.clone().unwrap_or_default();
    if !header.is_empty() {
        header.push_str("\n\n");
    }
    let _ = write!(
        header,
        "`BO_ {} {}: {}`{}{}.",
        m.id,
        name,
        m.size,
        m.transmitter
            .as_deref()
            .map(|t| format!(" sent by {t}"))
            .unwrap_or_default(),
        m.cycle_time_ms.map(|c| format!(", every {c} ms")).unwrap_or_default()
    );
    if e2e {
        header
            .push_str(" E2E protected: use [`seal`](Self::seal) before sending, [`crc_ok`](Self::crc_ok) on receipt.");
    }
    if m.fd {
        let _ = write!(
            header,
            " CAN FD{}.",
            if m.brs {
                ", with the bit rate switch"
            } else {
                ", without the bit rate switch"
            }
        );
    }
    doc(o, "", &header);
    o.push_str("#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]\n");
    // The payload array: 8 bytes for a classic message (one 64-bit word),
    // the message's length for an FD one.
    let n = if m.fd { m.size } else { 8 };
    if m.fd {
        let _ = writeln!(
            o,
            "pub struct {name} {{\n    /// The payload (CAN FD, {n} bytes).\n    data: [u8; {n}],\n}}\n"
        );
    } else {
        let _ = writeln!(
            o,
            "pub struct {name} {{\n    /// The payload in the first DLC bytes; the rest stay zero. Eight bytes, so\n    /// that signals are read and written as one 64-bit word.\n    data: [u8; 8],\n}}\n"
        );
    }
    let _ = writeln!(o, "impl {name} {{");
    let _ = writeln!(o, "    /// CAN id (11-bit).\n    pub const ID: u32 = {};", m.id);
    let _ = writeln!(
        o,
        "    /// Name in the DBC.\n    pub const NAME: &'static str = {:?};",
        name
    );
    let _ = writeln!(
        o,
        "    /// Payload length in bytes.\n    pub const DLC: usize = {};",
        m.size
    );
    let _ = writeln!(
        o,
        "    /// `GenMsgCycleTime`, if the message is cyclic.\n    pub const CYCLE_TIME_MS: Option<u32> = {};",
        m.cycle_time_ms
            .map(|c| format!("Some({c})"))
            .unwrap_or_else(|| "None".into())
    );
    let _ = writeln!(
        o,
        "    /// Whether the message carries Crc and AliveCounter.\n    pub const E2E: bool = {e2e};"
    );
    if m.fd {
        let _ = writeln!(
            o,
            "    /// A CAN FD message.\n    pub const FD: bool = true;\n    /// Sent with the bit rate switch (`CANFD_BRS`).\n    pub const BRS: bool = {};",
            m.brs
        );
    }
    for s in sigs {
        let _ = writeln!(
            o,
            "    /// Layout of `{}`.\n    pub const {}: SignalSpec = {};",
            s.def.name,
            s.cname,
            spec_lit(&s.def.spec)
        );
    }
    let _ = writeln!(
        o,
        "    /// Every signal: DBC name and layout, in DBC order.\n    pub const SIGNALS: [(&'static str, SignalSpec); {}] = [{}];\n",
        sigs.len(),
        sigs.iter()
            .map(|s| format!("({:?}, Self::{})", s.def.name, s.cname))
            .collect::<Vec<_>>()
            .join(", ")
    );

    // new()
    let args: Vec<&Sig> = sigs
        .iter()
        .filter(|s| !(e2e && (s.def.name == "Crc" || s.def.name == "AliveCounter")) && s.def.name != "Mac")
        .collect();
    let has_mac = sigs.iter().any(|s| s.def.name == "Mac");
    let _ = writeln!(
        o,
        "    /// A message with these signal values (physical units{}).",
        match (e2e, has_mac) {
            (true, true) =>
                "; Crc, AliveCounter and Mac are zero until signed (`crate::secoc`) and [`seal`](Self::seal)ed",
            (true, false) => "; Crc and AliveCounter are zero until [`seal`](Self::seal)",
            _ => "",
        }
    );
    if args.len() > 7 {
        o.push_str("    #[allow(clippy::too_many_arguments)]\n");
    }
    let params: Vec<String> = args
        .iter()
        .map(|s| format!("{}: {}", s.fname, s.enum_name.as_deref().unwrap_or("f64")))
        .collect();
    let _ = writeln!(
        o,
        "    #[inline]\n    pub fn new({}) -> Result<Self, EncodeError> {{",
        params.join(", ")
    );
    let _ = writeln!(
        o,
        "        let {}m = Self {{ data: [0; {n}] }};",
        if args.is_empty() { "" } else { "mut " }
    );
    for s in &args {
        let _ = writeln!(o, "        m.set_{0}({0})?;", s.fname);
    }
    o.push_str("        Ok(m)\n    }\n\n");

    let _ = writeln!(
        o,
        "    /// From payload bytes; the length must be {0}.\n    #[inline]\n    pub fn from_payload(data: &[u8]) -> Result<Self, DecodeError> {{\n        if data.len() != {0} {{\n            return Err(DecodeError::WrongLength {{ id: Self::ID, expected: Self::DLC, got: data.len() }});\n        }}\n        let mut d = [0u8; {1}];\n        d[..{0}].copy_from_slice(data);\n        Ok(Self {{ data: d }})\n    }}\n",
        m.size, n
    );
    let _ = write!(
        o,
        "    /// A payload of zeros (every raw signal 0), to set signals on.\n    #[inline]\n    pub const fn zeroed() -> Self {{\n        Self {{ data: [0u8; {n}] }}\n    }}\n\n",
    );
    o.push_str(
        "    /// From a received frame: checks that it is a data frame with this 11-bit id and length.\n    #[inline]\n    pub fn from_frame(f: &Frame) -> Result<Self, DecodeError> {\n        if !f.is_data() {\n            return Err(DecodeError::NotData { id: f.id });\n        }\n        if f.id != Self::ID || f.extended {\n            return Err(DecodeError::WrongId { expected: Self::ID, got: f.id, extended: f.extended });\n        }\n        Self::from_payload(f.data())\n    }\n\n",
    );
    o.push_str("    /// The payload bytes.\n    #[inline]\n    pub fn payload(&self) -> &[u8] {\n        &self.data[..Self::DLC]\n    }\n\n");
    // Id and DLC are literals here, so `Frame::classic` checks them when the
    // crate compiles (generate checked them above too) and the frame is built
    // in place: no `Result`, no copy of a run-time length.
    if m.fd {
        let _ = writeln!(
            o,
            "    /// The frame to send (CAN FD, 11-bit id{}).\n    #[inline]\n    pub fn to_frame(&self) -> Frame {{\n        Frame::fd::<{}, {}, {}, {n}>(&self.data)\n    }}\n",
            if m.brs { ", bit rate switch" } else { "" },
            m.id,
            m.size,
            if m.brs { "{ crate::frame::FD_BRS }" } else { "0" }
        );
    } else {
        let _ = writeln!(
            o,
            "    /// The frame to send (classic CAN, 11-bit id).\n    #[inline]\n    pub fn to_frame(&self) -> Frame {{\n        Frame::classic::<{}, {}>(&self.data)\n    }}\n",
            m.id, m.size
        );
    }
    // The codec's calls: the 64-bit word ones for an 8-byte payload, the
    // general ones for an FD payload.
    let w = if m.fd { "" } else { "8" };
    if e2e {
        let _ = write!(
            o,
            "    /// Sets `AliveCounter = cycle % 16`, then `Crc` over id and payload bytes 1.. (contract B).\n    #[inline]\n    pub fn seal(&mut self, cycle: u64) {{\n        Self::ALIVE_COUNTER.insert{w}(&mut self.data, cycle % 16);\n        let crc = crate::e2e::e2e_crc(Self::ID, self.payload());\n        Self::CRC.insert{w}(&mut self.data, crc as u64);\n    }}\n\n",
        );
        o.push_str(
            "    /// [`seal`](Self::seal) by value.\n    #[inline]\n    #[must_use]\n    pub fn sealed(mut self, cycle: u64) -> Self {\n        self.seal(cycle);\n        self\n    }\n\n",
        );
        let _ = write!(
            o,
            "    /// Whether `Crc` matches id and payload.\n    #[inline]\n    pub fn crc_ok(&self) -> bool {{\n        crate::e2e::e2e_crc(Self::ID, self.payload()) as u64 == Self::CRC.extract{w}(&self.data)\n    }}\n\n",
        );
    }
    for s in sigs {
        gen_signal(o, m, s, w);
    }
    o.push_str("}\n\n");
}

/// The accessors of one signal; `w` is `"8"` for the codec's 64-bit word
/// calls (classic messages), `""` for its general ones (FD).
fn gen_signal(o: &mut String, m: &MessageDef, s: &Sig, w: &str) {
    let d = s.def;
    let sp = &d.spec;
    let mut text = d.comment.clone().unwrap_or_else(|| format!("Signal {}.", d.name));
    let unit = if d.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", d.unit)
    };
    let _ = write!(
        text,
        "\n\n`{}`: {}|{}@{}{} ({},{}) [{}|{}]{unit}.",
        d.name,
        sp.start_bit,
        sp.len,
        if sp.order == ByteOrder::LittleEndian { 1 } else { 0 },
        if sp.value_type == ValueType::Signed { "-" } else { "+" },
        sp.factor,
        sp.offset,
        sp.min,
        sp.max
    );
    let f = &s.fname;
    let c = &s.cname;
    let err = format!(
        "|error| EncodeError {{ message: Self::NAME, signal: {:?}, error }}",
        d.name
    );
    let (raw_ty, raw_get, raw_conv) = if s.signed_raw {
        (
            "i64",
            format!("Self::{c}.raw_to_i64(Self::{c}.extract{w}(&self.data))"),
            "raw as i128",
        )
    } else {
        ("u64", format!("Self::{c}.extract{w}(&self.data)"), "raw as i128")
    };
    if let Some(en) = &s.enum_name {
        doc(o, "    ", &text);
        let _ = writeln!(
            o,
            "    #[inline]\n    pub fn {f}(&self) -> {en} {{\n        {en}::from_raw(self.{f}_raw())\n    }}\n"
        );
        let _ = writeln!(
            o,
            "    /// Sets `{}` from its value table (an `Other` value must fit the bits).\n    #[inline]\n    pub fn set_{f}(&mut self, v: {en}) -> Result<(), EncodeError> {{\n        self.set_{f}_raw(v.to_raw())\n    }}\n",
            d.name
        );
    } else {
        doc(o, "    ", &format!("{text}\n\nPhysical value{unit}."));
        let _ = writeln!(
            o,
            "    #[inline]\n    pub fn {f}(&self) -> f64 {{\n        Self::{c}.decode{w}(&self.data)\n    }}\n"
        );
        let _ = writeln!(
            o,
            "    /// Sets `{}` (physical{unit}), rounded to the nearest raw value; outside the DBC range is an error, the payload is then unchanged.\n    #[inline]\n    pub fn set_{f}(&mut self, v: f64) -> Result<(), EncodeError> {{\n        Self::{c}.encode{w}(&mut self.data, v).map_err({err})\n    }}\n",
            d.name
        );
    }
    let _ = writeln!(
        o,
        "    /// Raw value of `{}`.\n    #[inline]\n    pub fn {f}_raw(&self) -> {raw_ty} {{\n        {raw_get}\n    }}\n",
        d.name
    );
    let _ = writeln!(
        o,
        "    /// Sets the raw value of `{}`; it must fit the signal's bits (the DBC range is not checked).\n    #[inline]\n    pub fn set_{f}_raw(&mut self, raw: {raw_ty}) -> Result<(), EncodeError> {{\n        let r = Self::{c}.int_to_raw({raw_conv}).map_err({err})?;\n        Self::{c}.insert{w}(&mut self.data, r);\n        Ok(())\n    }}\n",
        d.name
    );
    let _ = m;
}
