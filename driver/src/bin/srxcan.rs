//! `srxcan`: tools for the SRX-4CH bus.
//!
//! - `srxcan decode [--dbc FILE] [LOG|-] [--format jsonl|csv|text]`: decode a
//!   `candump -L` log with any DBC (default: the built-in protocol), streaming,
//!   in constant memory.
//! - `srxcan busload [--dbc FILE] --bitrate 1000000 [--rate-hz N]`: worst-case
//!   bus load as can-utils' canbusload computes it; last line `total: NN.N %`.
//!
//! A hidden `peer-encode` subcommand prints frames encoded by our codec with
//! the values put in, for the cantools cross-check (`scripts/peers.sh`).

use clap::{Parser, Subcommand, ValueEnum};
use rand::{Rng, SeedableRng};
use srx_driver::busload::{RateSource, Stuffing, bus_load};
use srx_driver::dbc::{Database, FrameDecodeError, Lookup, MessageDef, SignalDef, SignalValue};
use srx_driver::frame::{Frame, FrameKind, Timestamp};
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};
use std::process::ExitCode;

/// Tools for the SRX-4CH CAN protocol.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Decode a candump log (`candump -L` format) to JSON lines, CSV or text.
    Decode {
        /// DBC file; default: the built-in SRX-4CH protocol.
        #[arg(long)]
        dbc: Option<String>,
        /// The log file, or `-` (default) for standard input.
        #[arg(default_value = "-")]
        log: String,
        /// Output format.
        #[arg(long, value_enum, default_value_t = Format::Jsonl)]
        format: Format,
        /// Skip lines that are not candump records (counted on stderr) instead of stopping.
        #[arg(long)]
        lenient: bool,
    },
    /// Worst-case bus load of the DBC's cyclic messages (canbusload's default estimate).
    Busload {
        /// DBC file; default: the built-in SRX-4CH protocol.
        #[arg(long)]
        dbc: Option<String>,
        /// Bus bit rate in bit/s.
        #[arg(long)]
        bitrate: u32,
        /// Control-cycle rate in Hz for the fastest cyclic messages (default: GenMsgCycleTime).
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Stuff-bit estimate: worst-case (canbusload default), none (canbusload -i), tindell (older can-utils).
        #[arg(long, value_enum, default_value_t = StuffArg::WorstCase)]
        stuffing: StuffArg,
    },
    /// Print random frames encoded by our codec with their values (peer cross-check).
    #[command(hide = true)]
    PeerEncode {
        #[arg(long)]
        dbc: Option<String>,
        #[arg(long, default_value_t = 1000)]
        count: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Format {
    Jsonl,
    Csv,
    Text,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum StuffArg {
    WorstCase,
    None,
    Tindell,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Decode {
            dbc,
            log,
            format,
            lenient,
        } => decode_cmd(dbc.as_deref(), &log, format, lenient),
        Cmd::Busload {
            dbc,
            bitrate,
            rate_hz,
            stuffing,
        } => busload_cmd(dbc.as_deref(), bitrate, rate_hz, stuffing),
        Cmd::PeerEncode { dbc, count, seed } => peer_encode_cmd(dbc.as_deref(), count, seed),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("srxcan: {e}");
            ExitCode::FAILURE
        }
    }
}

fn load_db(path: Option<&str>) -> Result<Database, String> {
    match path {
        Some(p) => Database::from_file(p).map_err(|e| format!("{e} (fix the DBC file or leave out --dbc)")),
        None => Database::parse(srx_driver::SRX4CH_DBC).map_err(|e| format!("built-in DBC: {e}")),
    }
}

/// Maps an output error: a closed pipe (`| head`) ends the run quietly.
fn out_err(e: io::Error) -> String {
    if e.kind() == io::ErrorKind::BrokenPipe {
        String::new()
    } else {
        format!("writing the output: {e}")
    }
}

// ---------------------------------------------------------------- decode

fn decode_cmd(dbc: Option<&str>, log: &str, format: Format, lenient: bool) -> Result<(), String> {
    let db = load_db(dbc)?;
    let input: Box<dyn Read> = if log == "-" {
        Box::new(io::stdin().lock())
    } else {
        Box::new(std::fs::File::open(log).map_err(|e| format!("{log}: cannot open the log: {e}"))?)
    };
    let reader = BufReader::with_capacity(1 << 20, input);
    let mut out = BufWriter::with_capacity(1 << 20, io::stdout().lock());
    let mut enc = Encoder::new(&db, format);
    let shown = if log == "-" { "<stdin>" } else { log };
    let r = (|| {
        if format == Format::Csv {
            enc.out
                .extend_from_slice(b"t,iface,id,name,signal,value,unit,label,data\n");
        }
        let read = for_each_candump_record(reader, shown, lenient, |t, iface, frame| {
            enc.record(t, iface, frame);
            if enc.out.len() >= CHUNK {
                out.write_all(&enc.out)?;
                enc.out.clear();
            }
            Ok(())
        });
        // What was decoded before a bad line is still written out.
        out.write_all(&enc.out).map_err(|e| ReadError::Output(out_err(e)))?;
        out.flush().map_err(|e| ReadError::Output(out_err(e)))?;
        let skipped = read?;
        out.flush().map_err(|e| ReadError::Output(out_err(e)))?;
        if skipped > 0 {
            eprintln!("srxcan: {shown}: skipped {skipped} lines that are not candump records");
        }
        Ok::<(), ReadError>(())
    })();
    match r {
        Ok(()) => Ok(()),
        Err(ReadError::Output(e)) if e.is_empty() => Ok(()),
        Err(ReadError::Output(e)) | Err(ReadError::Input(e)) => Err(e),
    }
}

/// Formatted records are collected up to this size, then handed to the
/// `BufWriter` in one write.
const CHUNK: usize = 64 * 1024;

enum ReadError {
    Input(String),
    Output(String),
}

/// Reads `candump -L` records from `r` and hands each to `f`, in constant
/// memory (lines are parsed in place in the reader's buffer).
///
/// This is the one place where the log is parsed: when the shared
/// `srx_driver::log::candump::CandumpReader` (contract D) lands, its loop
/// replaces the body of this function and nothing else changes. Until then a
/// small private parser ([`parse_candump_line`]) does the work. Returns the
/// number of lines skipped in lenient mode.
fn for_each_candump_record<R: BufRead>(
    mut r: R,
    name: &str,
    lenient: bool,
    mut f: impl FnMut(Timestamp, &str, &Frame) -> io::Result<()>,
) -> Result<u64, ReadError> {
    let mut line_no = 0u64;
    let mut skipped = 0u64;
    // A line that straddles two fills of the reader's buffer.
    let mut carry: Vec<u8> = Vec::new();
    let mut one = |line: &[u8], line_no: u64, skipped: &mut u64| -> Result<(), ReadError> {
        match parse_candump_line(line) {
            Ok(Some((t, iface, frame))) => f(t, iface, &frame).map_err(|e| ReadError::Output(out_err(e))),
            Ok(None) => Ok(()),
            Err(_) if lenient => {
                *skipped += 1;
                Ok(())
            }
            Err(why) => Err(ReadError::Input(format!(
                "{name}:{line_no}: not a candump -L record ({why}); expected '(SECONDS.MICROS) IFACE ID#DATA', or use --lenient to skip such lines"
            ))),
        }
    };
    loop {
        let buf = match r.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(ReadError::Input(format!("{name}: reading line {}: {e}", line_no + 1))),
        };
        if buf.is_empty() {
            if !carry.is_empty() {
                line_no += 1;
                one(&carry, line_no, &mut skipped)?;
            }
            return Ok(skipped);
        }
        let mut pos = 0;
        if !carry.is_empty() {
            match memchr::memchr(b'\n', buf) {
                Some(p) => {
                    carry.extend_from_slice(&buf[..=p]);
                    line_no += 1;
                    one(&carry, line_no, &mut skipped)?;
                    carry.clear();
                    pos = p + 1;
                }
                None => {
                    carry.extend_from_slice(buf);
                    let n = buf.len();
                    r.consume(n);
                    continue;
                }
            }
        }
        while let Some(p) = memchr::memchr(b'\n', &buf[pos..]) {
            line_no += 1;
            one(&buf[pos..pos + p + 1], line_no, &mut skipped)?;
            pos += p + 1;
        }
        carry.extend_from_slice(&buf[pos..]);
        let n = buf.len();
        r.consume(n);
    }
}

/// Hex digit values; 0xFF for anything else.
const HEX: [u8; 256] = {
    let mut t = [0xFFu8; 256];
    let mut i = 0;
    while i < 10 {
        t[b'0' as usize + i] = i as u8;
        i += 1;
    }
    let mut i = 0;
    while i < 6 {
        t[b'a' as usize + i] = 10 + i as u8;
        t[b'A' as usize + i] = 10 + i as u8;
        i += 1;
    }
    t
};

#[inline]
fn hex_val(c: u8) -> Option<u8> {
    let v = HEX[c as usize];
    (v != 0xFF).then_some(v)
}

/// Parses one `candump -L` line: `(1436509052.249713) vcan0 044#0102`,
/// `123#R`, `123##1AABB` (CAN FD, flags nibble), error frames (id with
/// `CAN_ERR_FLAG` 0x20000000). Blank lines are `Ok(None)`.
fn parse_candump_line(line: &[u8]) -> Result<Option<(Timestamp, &str, Frame)>, &'static str> {
    let line = line.trim_ascii();
    if line.is_empty() {
        return Ok(None);
    }
    let rest = line.strip_prefix(b"(").ok_or("no '(' timestamp")?;
    let close = rest
        .iter()
        .position(|&b| b == b')')
        .ok_or("no ')' after the timestamp")?;
    let (ts, rest) = (&rest[..close], &rest[close + 1..]);
    let (secs, frac) = match ts.iter().position(|&b| b == b'.') {
        Some(p) => (&ts[..p], &ts[p + 1..]),
        None => (ts, &b""[..]),
    };
    if secs.is_empty() || secs.len() > 19 || frac.len() > 9 {
        return Err("bad timestamp");
    }
    let mut s: u64 = 0;
    for &c in secs {
        if !c.is_ascii_digit() {
            return Err("bad timestamp");
        }
        s = s * 10 + (c - b'0') as u64;
    }
    let mut ns: u64 = 0;
    for &c in frac {
        if !c.is_ascii_digit() {
            return Err("bad timestamp");
        }
        ns = ns * 10 + (c - b'0') as u64;
    }
    ns *= POW10U[9 - frac.len()];
    let t = s
        .checked_mul(1_000_000_000)
        .and_then(|x| x.checked_add(ns))
        .ok_or("bad timestamp")?;
    let rest = rest.trim_ascii_start();
    let sp = rest
        .iter()
        .position(|b| b.is_ascii_whitespace())
        .ok_or("no frame after the interface")?;
    let iface = std::str::from_utf8(&rest[..sp]).map_err(|_| "interface name is not UTF-8")?;
    // The frame is the third field; anything after it (python-can writes an
    // ` R` / ` T` direction flag) is ignored.
    let tok = rest[sp..].trim_ascii_start();
    let tok = &tok[..tok.iter().position(|b| b.is_ascii_whitespace()).unwrap_or(tok.len())];
    let hash = tok.iter().position(|&b| b == b'#').ok_or("no '#' in the frame")?;
    let (idh, body) = (&tok[..hash], &tok[hash + 1..]);
    if idh.is_empty() || idh.len() > 8 {
        return Err("bad CAN id");
    }
    let mut id: u32 = 0;
    for &c in idh {
        id = (id << 4) | hex_val(c).ok_or("bad CAN id")? as u32;
    }
    let extended = idh.len() > 3;
    let mut data = [0u8; 64];
    let frame = if let Some(fd) = body.strip_prefix(b"#") {
        let (&flags, hexd) = fd.split_first().ok_or("CAN FD frame without flags")?;
        let flags = hex_val(flags).ok_or("bad CAN FD flags")?;
        let n = parse_hex_data(hexd, &mut data)?;
        Frame::new_fd(id & 0x1FFF_FFFF, extended, flags, &data[..n]).map_err(|_| "bad CAN FD frame")?
    } else if let Some(r) = body.strip_prefix(b"R").or_else(|| body.strip_prefix(b"r")) {
        let dlc = match r.first() {
            Some(&c) => hex_val(c).ok_or("bad remote DLC")? as usize,
            None => 0,
        };
        Frame::new_remote(id & 0x1FFF_FFFF, extended, dlc).map_err(|_| "bad remote frame")?
    } else {
        // Classic data; an optional `_X` suffix carries a len8_dlc > 8, ignored
        // (parse_hex_data stops at '_').
        let n = parse_hex_data(body, &mut data)?;
        if extended && id & 0x2000_0000 != 0 {
            Frame::new_error(id & 0x1FFF_FFFF, &data[..n]).map_err(|_| "bad error frame")?
        } else if extended {
            Frame::new_extended(id, &data[..n]).map_err(|_| "bad CAN id or too much data")?
        } else {
            Frame::new(id, &data[..n]).map_err(|_| "bad CAN id or too much data")?
        }
    };
    Ok(Some((Timestamp(t), iface, frame)))
}

#[inline]
fn parse_hex_data(h: &[u8], out: &mut [u8; 64]) -> Result<usize, &'static str> {
    // Fast path: up to 8 bytes of plain hex, gathered in a register and stored
    // once (byte-wise stores followed by the frame's wide copy stall).
    let plain = h.iter().position(|&c| c == b'_').map_or(h, |p| &h[..p]);
    if plain.len() <= 16 && plain.len() % 2 == 0 {
        let mut acc = 0u64;
        let mut bad = 0u8;
        for (k, pair) in plain.chunks_exact(2).enumerate() {
            let hi = HEX[pair[0] as usize];
            let lo = HEX[pair[1] as usize];
            bad |= (hi | lo) & 0xF0;
            acc |= (((hi << 4) | (lo & 0x0F)) as u64) << (8 * k);
        }
        if bad == 0 {
            out[..8].copy_from_slice(&acc.to_le_bytes());
            return Ok(plain.len() / 2);
        }
    }
    let mut n = 0;
    let mut i = 0;
    while i < h.len() {
        if h[i] == b'.' {
            i += 1;
            continue;
        }
        if h[i] == b'_' {
            break;
        }
        if i + 1 >= h.len() || n >= out.len() {
            return Err("bad data bytes");
        }
        let hi = HEX[h[i] as usize];
        let lo = HEX[h[i + 1] as usize];
        if (hi | lo) & 0xF0 != 0 {
            return Err("bad data bytes");
        }
        out[n] = (hi << 4) | lo;
        n += 1;
        i += 2;
    }
    Ok(n)
}

/// A signal's value printed from its raw integer with integer arithmetic:
/// `raw * factor + offset` scaled by `10^decimals` is an exact integer.
#[derive(Clone, Copy)]
struct Exact {
    factor: i64,
    offset: i64,
    decimals: u8,
}

impl Exact {
    fn of(s: &SignalDef) -> Option<Exact> {
        use srx_driver::codec::ValueType;
        let d = s.decimals?;
        if matches!(s.spec.value_type, ValueType::Float32 | ValueType::Float64)
            || (s.spec.value_type == ValueType::Unsigned && s.spec.len >= 63)
        {
            return None;
        }
        let int = |x: f64| {
            let y = x * POW10[d as usize];
            let r = y.round();
            ((y - r).abs() <= 1e-9 * r.abs().max(1.0) && r.abs() < 9.0e15).then_some(r as i64)
        };
        Some(Exact {
            factor: int(s.spec.factor)?,
            offset: int(s.spec.offset)?,
            decimals: d,
        })
    }
}

/// A short byte string stored padded, appended with one fixed-size copy.
struct Piece {
    bytes: Vec<u8>,
    len: usize,
}

impl Piece {
    const PAD: usize = 64;

    fn new(s: &[u8]) -> Self {
        let mut bytes = s.to_vec();
        bytes.resize(s.len().max(Self::PAD), 0);
        Piece { bytes, len: s.len() }
    }

    #[inline(always)]
    fn put(&self, b: &mut Vec<u8>) {
        match <&[u8; Self::PAD]>::try_from(&self.bytes[..]) {
            Ok(fixed) => {
                let start = b.len();
                b.extend_from_slice(fixed);
                b.truncate(start + self.len);
            }
            Err(_) => b.extend_from_slice(&self.bytes[..self.len]),
        }
    }
}

/// Per-signal output pieces, built once.
struct SigFmt {
    /// `"Tau1": `
    json_key: Vec<u8>,
    /// `, "Tau1": ` (or the key alone for the first signal).
    json_gap: Piece,
    exact: Option<Exact>,
}

/// Per-message output pieces, built once.
struct MsgFmt {
    /// `, "id": 68, "name": "TorqueCmd", "signals": {`
    json_head: Piece,
    signals: Vec<SigFmt>,
    /// Whether any signal has a value table.
    has_labels: bool,
}

/// Formats decoded frames into `out` (the caller drains it).
struct Encoder<'db> {
    db: &'db Database,
    format: Format,
    msgs: Vec<MsgFmt>,
    out: Vec<u8>,
    labels: Vec<u8>,
    /// `{"t": SECS.` of the last record's second, and that second.
    t_prefix: (u64, Piece),
    /// `, "iface": "vcan0"` of the last record's interface.
    iface_piece: (String, Piece),
}

impl<'db> Encoder<'db> {
    fn new(db: &'db Database, format: Format) -> Self {
        let msgs = db
            .messages()
            .iter()
            .map(|m| {
                let mut json_head = Vec::new();
                json_head.extend_from_slice(b", \"id\": ");
                push_u64(&mut json_head, m.id as u64);
                if m.extended {
                    json_head.extend_from_slice(b", \"extended\": true");
                }
                json_head.extend_from_slice(b", \"name\": ");
                push_json_str(&mut json_head, &m.name);
                json_head.extend_from_slice(b", \"signals\": {");
                let signals = m
                    .signals
                    .iter()
                    .enumerate()
                    .map(|(i, s)| {
                        let mut k = Vec::new();
                        push_json_str(&mut k, &s.name);
                        k.extend_from_slice(b": ");
                        let gap = if i == 0 { k.clone() } else { [&b", "[..], &k].concat() };
                        SigFmt {
                            json_key: k,
                            json_gap: Piece::new(&gap),
                            exact: Exact::of(s),
                        }
                    })
                    .collect();
                MsgFmt {
                    json_head: Piece::new(&json_head),
                    signals,
                    has_labels: m.signals.iter().any(|s| !s.values.is_empty()),
                }
            })
            .collect();
        Encoder {
            db,
            format,
            msgs,
            out: Vec::with_capacity(CHUNK + 4096),
            labels: Vec::with_capacity(256),
            t_prefix: (u64::MAX, Piece::new(b"")),
            iface_piece: (String::new(), Piece::new(b", \"iface\": \"\"")),
        }
    }

    /// Appends one record to `out`.
    #[inline]
    fn record(&mut self, t: Timestamp, iface: &str, frame: &Frame) {
        let r = self.db.decode(frame);
        match self.format {
            Format::Jsonl => self.jsonl(t, iface, frame, r),
            Format::Csv => self.csv(t, iface, frame, r),
            Format::Text => self.text(t, iface, frame, r),
        }
    }

    #[inline]
    fn jsonl(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.out;
        // Seconds and interface change rarely between records: reuse their text.
        let us = t.as_micros();
        let secs = us / 1_000_000;
        if self.t_prefix.0 != secs {
            let mut p = b"{\"t\": ".to_vec();
            push_u64(&mut p, secs);
            p.push(b'.');
            self.t_prefix = (secs, Piece::new(&p));
        }
        self.t_prefix.1.put(b);
        push_micros6(b, us % 1_000_000);
        if self.iface_piece.0 != iface {
            let mut p = b", \"iface\": ".to_vec();
            push_json_str(&mut p, iface);
            self.iface_piece = (iface.to_string(), Piece::new(&p));
        }
        self.iface_piece.1.put(b);
        match r {
            Ok(Lookup::Known(d)) => {
                let k = &self.msgs[d.message.index];
                k.json_head.put(b);
                let labels = &mut self.labels;
                labels.clear();
                let mut first = true;
                for s in d.signals() {
                    let f = &k.signals[s.index];
                    if first && s.index > 0 {
                        // A multiplexed first signal that is not selected: no separator.
                        b.extend_from_slice(&f.json_key);
                    } else {
                        f.json_gap.put(b);
                    }
                    first = false;
                    push_value(b, &s, f.exact);
                    if let Some(l) = s.label {
                        if !labels.is_empty() {
                            labels.extend_from_slice(b", ");
                        }
                        labels.extend_from_slice(&f.json_key);
                        push_json_str(labels, l);
                    }
                }
                b.push(b'}');
                if k.has_labels {
                    b.extend_from_slice(b", \"labels\": {");
                    b.extend_from_slice(labels);
                    b.push(b'}');
                }
                b.extend_from_slice(b"}\n");
            }
            other => {
                b.extend_from_slice(b", \"id\": ");
                push_u64(b, frame.id as u64);
                if frame.extended {
                    b.extend_from_slice(b", \"extended\": true");
                }
                match &other {
                    Err(FrameDecodeError::WrongLength { name, .. }) => {
                        b.extend_from_slice(b", \"name\": ");
                        push_json_str(b, name);
                    }
                    _ => b.extend_from_slice(b", \"name\": null"),
                }
                if frame.kind != FrameKind::Data {
                    b.extend_from_slice(b", \"kind\": ");
                    push_json_str(b, kind_name(frame.kind));
                }
                b.extend_from_slice(b", \"data\": \"");
                push_hex(b, frame.data());
                b.push(b'"');
                if let Err(e @ FrameDecodeError::WrongLength { .. }) = &other {
                    b.extend_from_slice(b", \"error\": ");
                    push_json_str(b, &e.to_string());
                }
                b.extend_from_slice(b"}\n");
            }
        }
    }

    fn csv(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.out;
        let head = |b: &mut Vec<u8>, name: &str| {
            push_time(b, t);
            b.push(b',');
            push_csv(b, iface);
            b.push(b',');
            push_u64(b, frame.id as u64);
            b.push(b',');
            push_csv(b, name);
            b.push(b',');
        };
        match r {
            Ok(Lookup::Known(d)) => {
                let k = &self.msgs[d.message.index];
                for s in d.signals() {
                    head(b, &d.message.name);
                    push_csv(b, &s.def.name);
                    b.push(b',');
                    push_value(b, &s, k.signals[s.index].exact);
                    b.push(b',');
                    push_csv(b, &s.def.unit);
                    b.push(b',');
                    if let Some(l) = s.label {
                        push_csv(b, l);
                    }
                    b.extend_from_slice(b",\n");
                }
            }
            other => {
                let name = match &other {
                    Err(FrameDecodeError::WrongLength { name, .. }) => name.as_str(),
                    _ => "",
                };
                head(b, name);
                b.extend_from_slice(b",,,,");
                push_hex(b, frame.data());
                b.push(b'\n');
            }
        }
    }

    fn text(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.out;
        b.push(b'(');
        push_time(b, t);
        b.extend_from_slice(b") ");
        b.extend_from_slice(iface.as_bytes());
        b.push(b' ');
        let w = if frame.extended { 8 } else { 3 };
        let _ = write!(b, "{:0w$X}", frame.id);
        match r {
            Ok(Lookup::Known(d)) => {
                let k = &self.msgs[d.message.index];
                b.push(b' ');
                b.extend_from_slice(d.message.name.as_bytes());
                b.push(b'(');
                for (i, s) in d.signals().enumerate() {
                    if i > 0 {
                        b.extend_from_slice(b", ");
                    }
                    b.extend_from_slice(s.def.name.as_bytes());
                    b.extend_from_slice(b": ");
                    match s.label {
                        Some(l) => b.extend_from_slice(l.as_bytes()),
                        None => {
                            push_value(b, &s, k.signals[s.index].exact);
                            if !s.def.unit.is_empty() {
                                b.push(b' ');
                                b.extend_from_slice(s.def.unit.as_bytes());
                            }
                        }
                    }
                }
                b.extend_from_slice(b")\n");
            }
            Ok(Lookup::Unknown) => {
                if frame.kind != FrameKind::Data {
                    b.push(b' ');
                    b.extend_from_slice(kind_name(frame.kind).as_bytes());
                }
                b.extend_from_slice(b" ? [");
                push_hex(b, frame.data());
                b.extend_from_slice(b"]\n");
            }
            Err(e) => {
                let _ = write!(b, " ! {e} [");
                push_hex(b, frame.data());
                b.extend_from_slice(b"]\n");
            }
        }
    }
}

fn kind_name(k: FrameKind) -> &'static str {
    match k {
        FrameKind::Remote => "remote",
        FrameKind::Error => "error",
        FrameKind::Fd => "fd",
        FrameKind::Data => "data",
    }
}

/// A signal's physical value: exact integer arithmetic from the raw value when
/// the scaling allows it, else [`push_number`].
#[inline]
fn push_value(b: &mut Vec<u8>, s: &SignalValue, exact: Option<Exact>) {
    if let Some(e) = exact {
        let raw = s.def.spec.raw_to_i64(s.raw);
        if let Some(v) = raw.checked_mul(e.factor).and_then(|v| v.checked_add(e.offset)) {
            push_fixed(b, v, e.decimals as usize);
            return;
        }
    }
    push_number(b, s.value, s.def.decimals);
}

const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
const POW10U: [u64; 10] = [
    1,
    10,
    100,
    1000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
];

/// "00" "01" .. "99".
const DIGITS2: [u8; 200] = {
    let mut t = [0u8; 200];
    let mut i = 0;
    while i < 100 {
        t[2 * i] = b'0' + (i / 10) as u8;
        t[2 * i + 1] = b'0' + (i % 10) as u8;
        i += 1;
    }
    t
};

/// Reserves `N` bytes at the end of `b`, lets `f` write into them directly and
/// keeps the first `n` it reports. Writing digits in place (rather than into a
/// stack buffer that is then copied) avoids store-to-load forwarding stalls,
/// which dominated the profile.
#[inline(always)]
fn put_with<const N: usize>(b: &mut Vec<u8>, f: impl FnOnce(&mut [u8; N]) -> usize) {
    let start = b.len();
    b.extend_from_slice(&[0u8; N]);
    let n = match <&mut [u8; N]>::try_from(&mut b[start..]) {
        Ok(dst) => f(dst),
        Err(_) => 0,
    };
    b.truncate(start + n.min(N));
}

/// Writes the decimal digits of `v` at `tmp[at..]`; returns their count.
#[inline(always)]
fn digits_into(tmp: &mut [u8], at: usize, mut v: u64) -> usize {
    let mut n = 1;
    let mut x = v;
    while x >= 10 {
        x /= 10;
        n += 1;
    }
    let mut i = at + n;
    while v >= 100 {
        let r = (v % 100) as usize;
        v /= 100;
        i -= 2;
        tmp[i] = DIGITS2[2 * r];
        tmp[i + 1] = DIGITS2[2 * r + 1];
    }
    if v >= 10 {
        i -= 2;
        tmp[i] = DIGITS2[2 * v as usize];
        tmp[i + 1] = DIGITS2[2 * v as usize + 1];
    } else {
        i -= 1;
        tmp[i] = b'0' + v as u8;
    }
    n
}

#[inline]
fn push_u64(b: &mut Vec<u8>, v: u64) {
    put_with::<20>(b, |dst| digits_into(dst, 0, v));
}

/// `v / 10^d` as a short decimal (`-1.5`, `0.0005`, `3`).
#[inline]
fn push_fixed(b: &mut Vec<u8>, v: i64, d: usize) {
    put_with::<32>(b, |tmp| {
        let mut n = 0;
        if v < 0 {
            tmp[0] = b'-';
            n = 1;
        }
        let a = v.unsigned_abs();
        // Division by a constant compiles to a multiplication; by a run-time
        // power of ten it is a ~40-cycle divide, twice per value.
        let (int, mut frac) = match d {
            0 => (a, 0),
            1 => (a / 10, a % 10),
            2 => (a / 100, a % 100),
            3 => (a / 1000, a % 1000),
            4 => (a / 10_000, a % 10_000),
            5 => (a / 100_000, a % 100_000),
            6 => (a / 1_000_000, a % 1_000_000),
            7 => (a / 10_000_000, a % 10_000_000),
            8 => (a / 100_000_000, a % 100_000_000),
            _ => (a / 1_000_000_000, a % 1_000_000_000),
        };
        let d = d.min(9);
        n += digits_into(tmp, n, int);
        if frac != 0 {
            let mut digits = d;
            while frac % 10 == 0 {
                frac /= 10;
                digits -= 1;
            }
            tmp[n] = b'.';
            let mut i = n + 1 + digits;
            while i > n + 1 {
                i -= 1;
                tmp[i] = b'0' + (frac % 10) as u8;
                frac /= 10;
            }
            n += 1 + digits;
        }
        n
    });
}

/// A JSON number: exact short decimal when the signal's scaling allows it,
/// else the shortest round-trip form; `null` for NaN and infinities.
#[inline]
fn push_number(b: &mut Vec<u8>, v: f64, decimals: Option<u8>) {
    if !v.is_finite() {
        b.extend_from_slice(b"null");
        return;
    }
    if let Some(d) = decimals {
        let scaled = (v * POW10[d as usize]).round();
        if scaled.abs() < 9.0e15 {
            push_fixed(b, scaled as i64, d as usize);
            return;
        }
    }
    let _ = write!(b, "{v}");
}

/// Six digits of microseconds.
#[inline]
fn push_micros6(b: &mut Vec<u8>, f: u64) {
    let f = f as usize % 1_000_000;
    put_with::<6>(b, |d| {
        let (hi, mid, lo) = (f / 10_000, f / 100 % 100, f % 100);
        d[0] = DIGITS2[2 * hi];
        d[1] = DIGITS2[2 * hi + 1];
        d[2] = DIGITS2[2 * mid];
        d[3] = DIGITS2[2 * mid + 1];
        d[4] = DIGITS2[2 * lo];
        d[5] = DIGITS2[2 * lo + 1];
        6
    });
}

/// `secs.micros` (candump's resolution).
#[inline]
fn push_time(b: &mut Vec<u8>, t: Timestamp) {
    let us = t.as_micros();
    push_u64(b, us / 1_000_000);
    b.push(b'.');
    push_micros6(b, us % 1_000_000);
}

#[inline]
fn push_hex(b: &mut Vec<u8>, data: &[u8]) {
    const H: &[u8; 16] = b"0123456789ABCDEF";
    for &x in data {
        b.extend_from_slice(&[H[(x >> 4) as usize], H[(x & 15) as usize]]);
    }
}

#[inline]
fn push_json_str(b: &mut Vec<u8>, s: &str) {
    b.push(b'"');
    if s.bytes().all(|c| c >= 0x20 && c != b'"' && c != b'\\') {
        b.extend_from_slice(s.as_bytes());
    } else {
        for c in s.chars() {
            match c {
                '"' => b.extend_from_slice(b"\\\""),
                '\\' => b.extend_from_slice(b"\\\\"),
                '\n' => b.extend_from_slice(b"\\n"),
                '\r' => b.extend_from_slice(b"\\r"),
                '\t' => b.extend_from_slice(b"\\t"),
                c if (c as u32) < 0x20 => {
                    let _ = write!(b, "\\u{:04x}", c as u32);
                }
                c => {
                    let mut tmp = [0u8; 4];
                    b.extend_from_slice(c.encode_utf8(&mut tmp).as_bytes());
                }
            }
        }
    }
    b.push(b'"');
}

fn push_csv(b: &mut Vec<u8>, s: &str) {
    if s.contains([',', '"', '\n', '\r']) {
        b.push(b'"');
        b.extend_from_slice(s.replace('"', "\"\"").as_bytes());
        b.push(b'"');
    } else {
        b.extend_from_slice(s.as_bytes());
    }
}

// ---------------------------------------------------------------- busload

fn busload_cmd(dbc: Option<&str>, bitrate: u32, rate_hz: Option<f64>, stuffing: StuffArg) -> Result<(), String> {
    let db = load_db(dbc)?;
    let stuffing = match stuffing {
        StuffArg::WorstCase => Stuffing::WorstCase,
        StuffArg::None => Stuffing::None,
        StuffArg::Tindell => Stuffing::Tindell,
    };
    let l = bus_load(&db, bitrate, rate_hz, stuffing).map_err(|e| format!("busload: {e}"))?;
    let mut out = BufWriter::new(io::stdout().lock());
    let r = (|| -> io::Result<()> {
        writeln!(out, "bitrate: {} bit/s, stuffing: {stuffing:?}", l.bitrate)?;
        writeln!(
            out,
            "{:>5}  {:<16} {:>3} {:>9} {:>10}  {:>7}",
            "id", "name", "dlc", "bits/frm", "frames/s", "load"
        )?;
        for m in &l.messages {
            let src = match m.rate_from {
                RateSource::CycleTime => "",
                RateSource::Given => " (given rate)",
                RateSource::Event => " (event, not counted)",
            };
            writeln!(
                out,
                "{:>5}  {:<16} {:>3} {:>9} {:>10.1}  {:>5.2} %{src}",
                m.id, m.name, m.dlc, m.bits_per_frame, m.frames_per_s, m.load_percent
            )?;
        }
        writeln!(out, "total: {:.1} %", l.total_percent)?;
        out.flush()
    })();
    r.map_err(out_err)
        .or_else(|e| if e.is_empty() { Ok(()) } else { Err(e) })
}

// ---------------------------------------------------------------- peer-encode

/// Random frames for every non-multiplexed message, values rounded through our
/// codec: `{"id": .., "extended": .., "data": "HEX", "signals": {..}}` per line.
/// E2E messages (Crc at 0|8, AliveCounter at 8|4) are sealed with the CRC.
fn peer_encode_cmd(dbc: Option<&str>, count: usize, seed: u64) -> Result<(), String> {
    let db = load_db(dbc)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let msgs: Vec<&MessageDef> = db
        .messages()
        .iter()
        .filter(|m| {
            m.signals
                .iter()
                .all(|s| s.multiplex == srx_driver::dbc::Multiplex::Plain)
        })
        .collect();
    if msgs.is_empty() {
        return Err("peer-encode: the DBC has no non-multiplexed message".into());
    }
    let mut out = BufWriter::new(io::stdout().lock());
    let mut line = Vec::new();
    for i in 0..count {
        let m = msgs[i % msgs.len()];
        let mut data = vec![0u8; m.size];
        for s in &m.signals {
            let r = match random_value(&mut rng, &s.spec) {
                PeerValue::Physical(v) => s.spec.encode(&mut data, v).map_err(|e| (v.to_string(), e)),
                PeerValue::Raw(raw) => s
                    .spec
                    .int_to_raw(raw)
                    .map(|r| s.spec.insert(&mut data, r))
                    .map_err(|e| (raw.to_string(), e)),
            };
            r.map_err(|(v, e)| format!("peer-encode: {}.{} = {v}: {e}", m.name, s.name))?;
        }
        let e2e = matches!(m.signal("Crc"), Some(c) if c.spec.start_bit == 0 && c.spec.len == 8)
            && matches!(m.signal("AliveCounter"), Some(a) if a.spec.start_bit == 8 && a.spec.len == 4);
        if e2e && let Some(c) = m.signal("Crc") {
            let crc = srx_driver::e2e::e2e_crc(m.id, &data);
            c.spec.insert(&mut data, crc as u64);
        }
        line.clear();
        line.extend_from_slice(b"{\"id\": ");
        push_u64(&mut line, m.id as u64);
        let _ = write!(line, ", \"extended\": {}, \"name\": ", m.extended);
        push_json_str(&mut line, &m.name);
        line.extend_from_slice(b", \"data\": \"");
        push_hex(&mut line, &data);
        line.extend_from_slice(b"\", \"signals\": {");
        for (k, s) in m.signals.iter().enumerate() {
            if k > 0 {
                line.extend_from_slice(b", ");
            }
            push_json_str(&mut line, &s.name);
            line.extend_from_slice(b": ");
            // Full precision here: the checker compares with tolerance.
            let v = s.spec.decode(&data);
            let _ = write!(line, "{v:?}");
        }
        line.extend_from_slice(b"}}\n");
        out.write_all(&line).map_err(out_err)?;
    }
    out.flush().map_err(out_err)
}

/// A value for one signal in peer-encode.
enum PeerValue {
    /// A physical value, encoded through the rounding path.
    Physical(f64),
    /// A raw integer too large for an f64 to carry exactly (beyond 2^53).
    Raw(i128),
}

/// A random value inside the signal's range (and its bits). Integer signals
/// get a sub-step jitter so that encoding has to round.
fn random_value(rng: &mut impl Rng, spec: &srx_driver::codec::SignalSpec) -> PeerValue {
    use srx_driver::codec::ValueType;
    let (lo, hi) = if spec.has_range() {
        (spec.min, spec.max)
    } else {
        match spec.value_type {
            ValueType::Float32 | ValueType::Float64 => (-1.0e6, 1.0e6),
            _ => {
                let (a, b) = spec.raw_limits();
                let p = |r: i128| r as f64 * spec.factor + spec.offset;
                (p(a).min(p(b)), p(a).max(p(b)))
            }
        }
    };
    match spec.value_type {
        ValueType::Float32 | ValueType::Float64 => PeerValue::Physical(rng.random_range(lo..=hi)),
        _ => {
            // A raw value whose physical value lies in [lo, hi].
            let (rmin, rmax) = spec.raw_limits();
            let a = ((lo - spec.offset) / spec.factor).ceil();
            let b = ((hi - spec.offset) / spec.factor).floor();
            let (a, b) = (a.min(b), a.max(b));
            let a = (a as i128).max(rmin);
            let b = (b as i128).min(rmax);
            if a > b {
                return PeerValue::Physical(lo);
            }
            let raw = a + (rng.random::<u64>() as i128).rem_euclid(b - a + 1);
            if raw.abs() >= 1 << 53 {
                return PeerValue::Raw(raw);
            }
            let v = raw as f64 * spec.factor + spec.offset;
            let j = v + rng.random_range(-0.4..0.4) * spec.factor.abs();
            PeerValue::Physical(if j >= lo && j <= hi { j } else { v })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_candump_lines() {
        let (t, i, f) = parse_candump_line(b"(1436509052.249713) vcan0 044#0102030405060708\n")
            .unwrap()
            .unwrap();
        assert_eq!(t, Timestamp(1_436_509_052_249_713_000));
        assert_eq!(i, "vcan0");
        assert_eq!(
            (f.id, f.extended, f.data()),
            (0x44, false, &[1u8, 2, 3, 4, 5, 6, 7, 8][..])
        );
        let (_, _, f) = parse_candump_line(b"(1.5) can0 12345678#").unwrap().unwrap();
        assert!(f.extended && f.is_empty());
        let (_, _, f) = parse_candump_line(b"(1.5) can0 123#R").unwrap().unwrap();
        assert_eq!(f.kind, FrameKind::Remote);
        let (_, _, f) = parse_candump_line(b"(1.5) can0 123##1AABB").unwrap().unwrap();
        assert_eq!((f.kind, f.fd_flags, f.data()), (FrameKind::Fd, 1, &[0xAA, 0xBB][..]));
        let (_, _, f) = parse_candump_line(b"(1.5) can0 20000004#0000000000000000")
            .unwrap()
            .unwrap();
        assert_eq!(f.kind, FrameKind::Error);
        assert_eq!(parse_candump_line(b"  \n").unwrap(), None);
        // python-can's writer appends a direction flag.
        let (_, _, f) = parse_candump_line(b"(1.500000) vcan0 044#0102 R\n").unwrap().unwrap();
        assert_eq!(f.data(), &[1, 2]);
        assert!(parse_candump_line(b"garbage").is_err());
        assert!(parse_candump_line(b"(1.5) can0 123#ABC").is_err());
        assert!(parse_candump_line(b"(1.5) can0 123#001122334455667788").is_err());
    }

    #[test]
    fn numbers_are_short_and_exact() {
        let mut b = Vec::new();
        for (v, d, s) in [
            (1.5, Some(3), "1.5"),
            (-0.0005, Some(4), "-0.0005"),
            (0.1 + 0.2, Some(1), "0.3"),
            (0.0, Some(5), "0"),
            (262.143, Some(3), "262.143"),
            (4294967295.0, Some(0), "4294967295"),
            (f64::NAN, None, "null"),
            (1.25, None, "1.25"),
        ] {
            b.clear();
            push_number(&mut b, v, d);
            assert_eq!(std::str::from_utf8(&b).unwrap(), s);
        }
    }

    #[test]
    fn jsonl_for_known_unknown_and_wrong_length() {
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut e = Encoder::new(&db, Format::Jsonl);
        let cmd = srx_driver::messages::TorqueCmd::new(srx_driver::messages::TorqueCmdEnable::On, 1.5, -0.25)
            .unwrap()
            .sealed(3);
        let t = Timestamp(1_436_509_052_249_713_000);
        e.record(t, "vcan0", &cmd.to_frame());
        e.record(t, "vcan0", &Frame::new(0x7FF, &[0xAB]).unwrap());
        e.record(t, "vcan0", &Frame::new(68, &[1, 2]).unwrap());
        let text = String::from_utf8(e.out.clone()).unwrap();
        let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines[0]["t"].as_f64().unwrap(), 1436509052.249713);
        assert_eq!(lines[0]["name"], "TorqueCmd");
        assert_eq!(lines[0]["signals"]["Tau1"], 1.5);
        assert_eq!(lines[0]["signals"]["Tau2"], -0.25);
        assert_eq!(lines[0]["signals"]["AliveCounter"], 3);
        assert_eq!(lines[0]["labels"]["Enable"], "On");
        assert!(lines[1]["name"].is_null());
        assert_eq!(lines[1]["data"], "AB");
        assert_eq!(lines[2]["name"], "TorqueCmd");
        assert!(lines[2]["error"].as_str().unwrap().contains("2 data bytes"));
    }

    #[test]
    fn exact_printing_matches_float_printing() {
        // On every signal of both DBCs and random payloads, the integer path and
        // the float path print the same number.
        let test_dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/motorola_float.dbc");
        for db in [
            Database::parse(srx_driver::SRX4CH_DBC).unwrap(),
            Database::from_file(test_dbc).unwrap(),
        ] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
            for m in db.messages() {
                for _ in 0..2000 {
                    let data: Vec<u8> = (0..m.size).map(|_| rng.random()).collect();
                    let Ok(Lookup::Known(d)) = db.decode_data(m.id, m.extended, &data) else {
                        panic!()
                    };
                    for s in d.signals() {
                        let (mut a, mut b) = (Vec::new(), Vec::new());
                        push_value(&mut a, &s, Exact::of(s.def));
                        push_number(&mut b, s.value, s.def.decimals);
                        assert_eq!(a, b, "{}.{} raw {}", m.name, s.def.name, s.raw);
                    }
                }
            }
        }
    }

    #[test]
    fn lines_across_buffer_refills_and_last_line_without_newline() {
        let log = b"(1.000001) vcan0 044#00\n\n(2.5) vcan0 7FF#AABB\n(3.25) can1 12345678#01";
        for cap in [1, 3, 7, 64] {
            let r = BufReader::with_capacity(cap, &log[..]);
            let mut got = Vec::new();
            let skipped = for_each_candump_record(r, "x", false, |t, i, f| {
                got.push((t, i.to_string(), f.id, f.data().to_vec()));
                Ok(())
            });
            assert!(matches!(skipped, Ok(0)));
            assert_eq!(got.len(), 3, "capacity {cap}");
            assert_eq!(got[0], (Timestamp(1_000_001_000), "vcan0".into(), 0x44, vec![0]));
            assert_eq!(got[2].2, 0x1234_5678);
        }
        let bad = b"(1.0) vcan0 044#00\nnot a record\n";
        let r = for_each_candump_record(&bad[..], "log", false, |_, _, _| Ok(()));
        assert!(matches!(r, Err(ReadError::Input(e)) if e.starts_with("log:2:")));
        let r = for_each_candump_record(&bad[..], "log", true, |_, _, _| Ok(()));
        assert!(matches!(r, Ok(1)));
    }
}
