//! How `srxcan decode` writes a decoded frame: [`Format`] (JSON lines, CSV,
//! text) and the [`Encoder`] that formats frames into one reused buffer,
//! with the per-message pieces (keys, scalings, straight-line plans) built
//! once. Both the frame-by-frame path (`decode`) and the worker threads
//! (`decode_jobs`) format through it; it knows neither.

use srx_driver::cli::push_escaped;
use srx_driver::convert::{push_6_digits, push_fixed, push_json_str, push_signal, push_u64};
use srx_driver::dbc::{Database, FrameDecodeError, Lookup};
use srx_driver::frame::{Frame, FrameKind, Timestamp};
use std::io::{self, Write};

/// The output format of `srxcan decode`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Jsonl,
    Csv,
    Text,
}

impl Format {
    /// The first line of the output, when the format has one (CSV's column names).
    pub fn header(self) -> Option<&'static [u8]> {
        (self == Format::Csv).then_some(b"t,iface,id,name,signal,value,unit,label,data\n")
    }
}

/// Per-message output pieces, built once.
struct MsgKeys {
    /// `, "id": 68, "name": "TorqueCmd", "signals": {`
    json_head: Snip<64>,
    /// `"Tau1": ` per signal.
    json_keys: Vec<Vec<u8>>,
    /// `"Tau1": ` and `, "Tau1": ` as blocks.
    key_first: Vec<Snip<32>>,
    key_next: Vec<Snip<32>>,
    /// Whether any signal has a value table.
    has_labels: bool,
    /// Per signal: the value as the integer `raw * k + o` with `d` decimals,
    /// when the scaling allows it (no floating point on the hot path).
    fixed: Vec<Option<Fixed>>,
    /// The straight-line form of a message of at most 8 bytes, not
    /// multiplexed, whose every signal has a `Fixed` scaling: each signal is
    /// a shift of one payload word (see [`Encoder::jsonl_plan`]).
    plan: Option<Vec<PlanSignal>>,
}

/// One signal of a [`MsgKeys::plan`].
#[derive(Clone, Copy)]
struct PlanSignal {
    spec: srx_driver::codec::SignalSpec,
    field: srx_driver::codec::WordField,
    fixed: Fixed,
    decimals: Option<u8>,
    /// Whether it has a value table (labels).
    labelled: bool,
}

impl PlanSignal {
    fn plan(m: &srx_driver::dbc::MessageDef) -> Option<Vec<PlanSignal>> {
        if m.size > 8 || m.multiplexor.is_some() {
            return None;
        }
        m.signals
            .iter()
            .map(|s| {
                Some(PlanSignal {
                    spec: s.spec,
                    field: s.spec.word_field(),
                    fixed: Fixed::of(s)?,
                    decimals: s.decimals,
                    labelled: !s.values.is_empty(),
                })
            })
            .collect()
    }
}

/// What a planned message wrote last, per signal and for its labels: a
/// signal's text (its key and its number) depends on its raw value alone,
/// and the labels on the labelled signals' raw values, so a value that has
/// not changed since the message's last frame (status bits, modes, slowly
/// moving or constant signals) is copied instead of formatted again.
#[derive(Clone, Default)]
struct PlanCache {
    signals: Vec<SignalText>,
    /// The labelled signals' raw values the labels text was made for.
    label_raws: Vec<u64>,
    /// `, "labels": {...}` for them (empty: not made yet).
    labels: Vec<u8>,
}

/// One signal's last raw value and the text written for it (`, "Key": 1.5`).
#[derive(Clone, Copy)]
struct SignalText {
    raw: u64,
    len: u8,
    text: [u8; SignalText::CAP],
}

impl SignalText {
    const CAP: usize = 64;
    /// Nothing cached yet (no text has length 0).
    const EMPTY: SignalText = SignalText {
        raw: 0,
        len: 0,
        text: [0; SignalText::CAP],
    };
}

/// At most this many labelled signals in a message for its labels to be cached.
const MAX_CACHED_LABELS: usize = 16;

/// A short byte string appended as one fixed-size block and cut back to its
/// length: the compiler copies a constant size inline, where a slice of
/// run-time length costs a `memcpy` call (a fifth of the decode time).
#[derive(Clone)]
struct Snip<const N: usize> {
    buf: [u8; N],
    len: usize,
    long: Vec<u8>,
}

impl<const N: usize> Snip<N> {
    fn new(s: &[u8]) -> Self {
        let mut buf = [0u8; N];
        if s.len() <= N {
            buf[..s.len()].copy_from_slice(s);
            Snip {
                buf,
                len: s.len(),
                long: Vec::new(),
            }
        } else {
            Snip {
                buf,
                len: 0,
                long: s.to_vec(),
            }
        }
    }

    #[inline(always)]
    fn put(&self, b: &mut Vec<u8>) {
        if self.long.is_empty() {
            let at = b.len();
            b.extend_from_slice(&self.buf);
            b.truncate(at + self.len);
        } else {
            b.extend_from_slice(&self.long);
        }
    }
}

/// `physical * 10^d = raw * k + o`, all integers.
#[derive(Clone, Copy)]
struct Fixed {
    k: i64,
    o: i64,
    d: u8,
}

impl Fixed {
    fn of(s: &srx_driver::dbc::SignalDef) -> Option<Fixed> {
        use srx_driver::codec::ValueType;
        let d = s.decimals?;
        if d > 9 || s.spec.len > 62 || matches!(s.spec.value_type, ValueType::Float32 | ValueType::Float64) {
            return None;
        }
        let p = 10f64.powi(d as i32);
        let (k, o) = ((s.spec.factor * p).round(), (s.spec.offset * p).round());
        let exact = (s.spec.factor * p - k).abs() < 1e-6 && (s.spec.offset * p - o).abs() < 1e-6;
        (exact && k.abs() < 1e9 && o.abs() < 1e15).then_some(Fixed {
            k: k as i64,
            o: o as i64,
            d,
        })
    }
}

/// The formatted `seconds.` of the last timestamp and the JSON of the last
/// interface name: both change rarely, so they are formatted once.
struct Cache {
    sec: u64,
    sec_text: Snip<32>,
    iface: String,
    iface_json: Snip<32>,
}

impl Cache {
    #[inline]
    fn time(&mut self, b: &mut Vec<u8>, t: Timestamp) {
        let us = t.as_micros();
        let sec = us / 1_000_000;
        if sec != self.sec || self.sec_text.len == 0 {
            self.sec = sec;
            let mut t = Vec::with_capacity(24);
            push_u64(&mut t, sec);
            t.push(b'.');
            self.sec_text = Snip::new(&t);
        }
        self.sec_text.put(b);
        push_6_digits(b, (us % 1_000_000) as u32);
    }

    #[inline]
    fn iface(&mut self, b: &mut Vec<u8>, iface: &str) {
        if iface != self.iface || (self.iface_json.len == 0 && self.iface_json.long.is_empty()) {
            self.iface.clear();
            self.iface.push_str(iface);
            let mut j = Vec::new();
            push_json_str(&mut j, iface);
            self.iface_json = Snip::new(&j);
        }
        self.iface_json.put(b);
    }
}

/// Formats decoded frames; reuses one line buffer.
pub struct Encoder<'db> {
    db: &'db Database,
    format: Format,
    keys: Vec<MsgKeys>,
    /// Per message (with a plan): its last texts.
    plan_cache: Vec<PlanCache>,
    line: Vec<u8>,
    cache: Cache,
}

impl<'db> Encoder<'db> {
    pub fn new(db: &'db Database, format: Format) -> Self {
        let keys = db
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
                let json_keys: Vec<Vec<u8>> = m
                    .signals
                    .iter()
                    .map(|s| {
                        let mut k = b", ".to_vec();
                        push_json_str(&mut k, &s.name);
                        k.extend_from_slice(b": ");
                        k
                    })
                    .collect();
                MsgKeys {
                    json_head: Snip::new(&json_head),
                    key_first: json_keys.iter().map(|k: &Vec<u8>| Snip::new(&k[2..])).collect(),
                    key_next: json_keys.iter().map(|k: &Vec<u8>| Snip::new(k)).collect(),
                    json_keys,
                    has_labels: m.signals.iter().any(|s| !s.values.is_empty()),
                    fixed: m.signals.iter().map(Fixed::of).collect(),
                    plan: PlanSignal::plan(m),
                }
            })
            .collect::<Vec<MsgKeys>>();
        let plan_cache = keys
            .iter()
            .map(|k| PlanCache {
                signals: vec![SignalText::EMPTY; k.plan.as_ref().map_or(0, Vec::len)],
                label_raws: Vec::with_capacity(MAX_CACHED_LABELS),
                labels: Vec::new(),
            })
            .collect();
        Encoder {
            db,
            format,
            keys,
            plan_cache,
            line: Vec::with_capacity(1024),
            cache: Cache {
                sec: 0,
                sec_text: Snip::new(b""),
                iface: String::new(),
                iface_json: Snip::new(b""),
            },
        }
    }

    /// Appends the output of one frame to the internal buffer; see [`Self::drain_to`].
    #[inline]
    pub fn append(&mut self, t: Timestamp, iface: &str, frame: &Frame) {
        let r = self.db.decode(frame);
        match self.format {
            Format::Jsonl => self.jsonl(t, iface, frame, r),
            Format::Csv => self.csv(t, iface, frame, r),
            Format::Text => self.text(t, iface, frame, r),
        }
    }

    /// The output so far; the internal buffer starts again empty (with
    /// the same capacity).
    pub fn take_output(&mut self) -> Vec<u8> {
        let cap = self.line.capacity();
        std::mem::replace(&mut self.line, Vec::with_capacity(cap))
    }

    /// Bytes waiting in the internal buffer.
    pub fn pending(&self) -> usize {
        self.line.len()
    }

    /// Writes the internal buffer to `out` and empties it.
    pub fn drain_to<W: Write>(&mut self, out: &mut W) -> io::Result<()> {
        let r = out.write_all(&self.line);
        self.line.clear();
        r
    }

    #[cfg(test)]
    pub fn record<W: Write>(&mut self, out: &mut W, t: Timestamp, iface: &str, frame: &Frame) -> io::Result<()> {
        self.line.clear();
        self.append(t, iface, frame);
        out.write_all(&self.line)
    }

    fn jsonl(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.line;
        b.extend_from_slice(b"{\"t\": ");
        self.cache.time(b, t);
        b.extend_from_slice(b", \"iface\": ");
        self.cache.iface(b, iface);
        match r {
            Ok(Lookup::Known(d)) if self.keys[d.message.index].plan.is_some() => {
                let ix = d.message.index;
                Self::jsonl_plan(b, &self.keys[ix], &mut self.plan_cache[ix], d.message, d.data);
            }
            Ok(Lookup::Known(d)) => {
                let k = &self.keys[d.message.index];
                k.json_head.put(b);
                // Labels are collected on the way, so the payload is decoded once.
                let mut labels: [(usize, &str); 16] = [(0, ""); 16];
                let mut nl = 0;
                let mut overflow = false;
                let mut first = true;
                for s in d.signals() {
                    // `"Tau1": ` for the first signal, `, "Tau2": ` after it.
                    if first {
                        k.key_first[s.index].put(b);
                    } else {
                        k.key_next[s.index].put(b);
                    }
                    first = false;
                    match k.fixed[s.index] {
                        Some(f) => match s
                            .def
                            .spec
                            .raw_to_i64(s.raw)
                            .checked_mul(f.k)
                            .and_then(|x| x.checked_add(f.o))
                        {
                            Some(v) => push_fixed(b, v, f.d),
                            None => push_signal(b, &s.def.spec, s.raw, s.value, s.def.decimals),
                        },
                        None => push_signal(b, &s.def.spec, s.raw, s.value, s.def.decimals),
                    }
                    if let Some(l) = s.label {
                        if nl < labels.len() {
                            labels[nl] = (s.index, l);
                            nl += 1;
                        } else {
                            overflow = true;
                        }
                    }
                }
                b.push(b'}');
                if k.has_labels {
                    b.extend_from_slice(b", \"labels\": {");
                    if overflow {
                        nl = 0;
                        for s in d.signals() {
                            if let Some(l) = s.label {
                                push_label(b, &k.json_keys[s.index], nl == 0, l);
                                nl += 1;
                            }
                        }
                    } else {
                        for (i, &(ix, l)) in labels[..nl].iter().enumerate() {
                            push_label(b, &k.json_keys[ix], i == 0, l);
                        }
                    }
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
                    push_json_str(
                        b,
                        match frame.kind {
                            FrameKind::Remote => "remote",
                            FrameKind::Error => "error",
                            FrameKind::Fd => "fd",
                            FrameKind::Data => "data",
                        },
                    );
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

    /// The JSON of a known frame whose message has a plan: the output of
    /// the general path in [`Self::jsonl`] (the same keys, numbers and labels
    /// in the same order), with the payload loaded once as a word and no
    /// per-signal iterator, floating point or table lookups but the labels'.
    /// A signal whose raw value is the one of the message's last frame, and
    /// labels whose values are, are copied from `cache` ([`PlanCache`]).
    #[inline]
    fn jsonl_plan(b: &mut Vec<u8>, k: &MsgKeys, cache: &mut PlanCache, m: &srx_driver::dbc::MessageDef, data: &[u8]) {
        let plan = k.plan.as_deref().unwrap_or_default();
        let mut word = [0u8; 8];
        let n = data.len().min(8);
        word[..n].copy_from_slice(&data[..n]);
        let (le, be) = (u64::from_le_bytes(word), u64::from_be_bytes(word));
        k.json_head.put(b);
        let mut label_raws = [0u64; MAX_CACHED_LABELS];
        let mut nl = 0;
        for (i, (p, c)) in plan.iter().zip(cache.signals.iter_mut()).enumerate() {
            let raw = p.field.raw(le, be);
            if p.labelled {
                if nl < MAX_CACHED_LABELS {
                    label_raws[nl] = raw;
                }
                nl += 1;
            }
            if c.len != 0 && c.raw == raw {
                let at = b.len();
                b.extend_from_slice(&c.text);
                b.truncate(at + c.len as usize);
                continue;
            }
            let at = b.len();
            if i == 0 {
                k.key_first[i].put(b);
            } else {
                k.key_next[i].put(b);
            }
            let int = p.field.signed(raw);
            match int.checked_mul(p.fixed.k).and_then(|x| x.checked_add(p.fixed.o)) {
                Some(v) => push_fixed(b, v, p.fixed.d),
                None => push_signal(b, &p.spec, raw, p.spec.raw_to_physical(raw), p.decimals),
            }
            let text = &b[at..];
            if text.len() < SignalText::CAP {
                c.raw = raw;
                c.len = text.len() as u8;
                c.text[..text.len()].copy_from_slice(text);
            } else {
                c.len = 0;
            }
        }
        b.push(b'}');
        if !k.has_labels {
            b.extend_from_slice(b"}\n");
            return;
        }
        let cacheable = nl <= MAX_CACHED_LABELS;
        if cacheable
            && !cache.labels.is_empty()
            && cache.label_raws.len() == nl
            && cache.label_raws.iter().zip(&label_raws).all(|(a, b)| a == b)
        {
            b.extend_from_slice(&cache.labels);
            b.extend_from_slice(b"}\n");
            return;
        }
        let at = b.len();
        b.extend_from_slice(b", \"labels\": {");
        let mut first = true;
        for (i, (p, s)) in plan.iter().zip(&m.signals).enumerate() {
            if !p.labelled {
                continue;
            }
            if let Some(l) = s.label(p.field.signed(p.field.raw(le, be))) {
                push_label(b, &k.json_keys[i], first, l);
                first = false;
            }
        }
        b.push(b'}');
        if cacheable {
            cache.label_raws.clear();
            cache.label_raws.extend_from_slice(&label_raws[..nl]);
            cache.labels.clear();
            cache.labels.extend_from_slice(&b[at..]);
        }
        b.extend_from_slice(b"}\n");
    }

    fn csv(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.line;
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
                for s in d.signals() {
                    head(b, &d.message.name);
                    push_csv(b, &s.def.name);
                    b.push(b',');
                    push_signal(b, &s.def.spec, s.raw, s.value, s.def.decimals);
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

    /// One line per frame for a person: the log's interface name and the DBC's labels and
    /// units are escaped ([`push_escaped`]), so a file cannot drive the terminal.
    fn text(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.line;
        b.push(b'(');
        push_time(b, t);
        b.extend_from_slice(b") ");
        push_escaped(b, iface);
        b.push(b' ');
        let w = if frame.extended { 8 } else { 3 };
        let _ = write!(b, "{:0w$X}", frame.id);
        match r {
            Ok(Lookup::Known(d)) => {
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
                        Some(l) => push_escaped(b, l),
                        None => {
                            push_signal(b, &s.def.spec, s.raw, s.value, s.def.decimals);
                            if !s.def.unit.is_empty() {
                                b.push(b' ');
                                push_escaped(b, &s.def.unit);
                            }
                        }
                    }
                }
                b.extend_from_slice(b")\n");
            }
            Ok(Lookup::Unknown) => {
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

/// `secs.micros` (candump's resolution).
#[inline]
fn push_time(b: &mut Vec<u8>, t: Timestamp) {
    let us = t.as_micros();
    push_u64(b, us / 1_000_000);
    b.push(b'.');
    push_6_digits(b, (us % 1_000_000) as u32);
}

#[inline]
fn push_hex(b: &mut Vec<u8>, data: &[u8]) {
    const H: &[u8; 16] = b"0123456789ABCDEF";
    for &x in data {
        b.push(H[(x >> 4) as usize]);
        b.push(H[(x & 15) as usize]);
    }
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

/// Appends one `"Signal": "label"` member of a `labels` object: `key` is the
/// signal's precomputed `, "Signal": `, whose leading `, ` the first member
/// leaves out.
#[inline]
fn push_label(b: &mut Vec<u8>, key: &[u8], first: bool, label: &str) {
    b.extend_from_slice(if first { &key[2..] } else { key });
    push_json_str(b, label);
}

#[cfg(test)]
mod tests {
    use super::*;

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
            srx_driver::convert::push_number(&mut b, v, d);
            assert_eq!(std::str::from_utf8(&b).unwrap(), s);
        }
    }

    /// The straight-line form of a message gives byte for byte what the
    /// general path gives, for every message of the protocol with a plan and
    /// random payloads (signed, labelled, fractional signals among them).
    #[test]
    fn planned_messages_format_as_the_general_path_does() {
        use rand::{Rng, SeedableRng};
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut planned = Encoder::new(&db, Format::Jsonl);
        let mut general = Encoder::new(&db, Format::Jsonl);
        general.keys.iter_mut().for_each(|k| k.plan = None);
        assert!(planned.keys.iter().filter(|k| k.plan.is_some()).count() >= 5);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let t = Timestamp(1_700_000_000_123_456_000);
        for m in db.messages().iter().filter(|m| m.size <= 8) {
            for _ in 0..2000 {
                let mut data = vec![0u8; m.size];
                rng.fill(&mut data[..]);
                let f = if m.extended {
                    Frame::new_extended(m.id, &data)
                } else {
                    Frame::new(m.id, &data)
                }
                .unwrap();
                let (mut a, mut b) = (Vec::new(), Vec::new());
                planned.record(&mut a, t, "can0", &f).unwrap();
                general.record(&mut b, t, "can0", &f).unwrap();
                assert_eq!(
                    String::from_utf8(a).unwrap(),
                    String::from_utf8(b).unwrap(),
                    "{}",
                    m.name
                );
            }
        }
    }

    /// The texts a planned message copies from its last frame
    /// ([`PlanCache`]) are the ones the general path formats: over the
    /// protocol's synthetic cycles (counters and CRCs change every frame,
    /// status and mode signals seldom) and over payloads in which each byte
    /// repeats, changes to a value seen before or to a new one, so that
    /// signals and labels hit and miss the cache in every order.
    #[test]
    fn cached_signal_and_label_texts_equal_the_general_path() {
        use rand::{Rng, SeedableRng};
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut planned = Encoder::new(&db, Format::Jsonl);
        let mut general = Encoder::new(&db, Format::Jsonl);
        general.keys.iter_mut().for_each(|k| k.plan = None);
        let t = Timestamp(1_700_000_000_000_011_000);
        let mut frames = Vec::new();
        for k in 0..3000 {
            let cycle = srx_driver::log::synthetic::cycle_frames(k, (0.1, -0.1)).unwrap();
            frames.extend(cycle.into_iter().flatten());
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for m in db.messages().iter().filter(|m| m.size <= 8) {
            let mut data = vec![0u8; m.size];
            for _ in 0..3000 {
                for b in data.iter_mut() {
                    *b = match rng.random_range(0..4) {
                        0 | 1 => *b,
                        2 => [0x00, 0x01, 0xFF][rng.random_range(0..3)],
                        _ => rng.random(),
                    };
                }
                frames.push(if m.extended {
                    Frame::new_extended(m.id, &data).unwrap()
                } else {
                    Frame::new(m.id, &data).unwrap()
                });
            }
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for f in &frames {
            a.clear();
            b.clear();
            planned.record(&mut a, t, "can0", f).unwrap();
            general.record(&mut b, t, "can0", f).unwrap();
            assert_eq!(String::from_utf8_lossy(&a), String::from_utf8_lossy(&b));
        }
        // The cache was used: a signal and a labels text were kept.
        assert!(planned.plan_cache.iter().any(|c| c.signals.iter().any(|s| s.len > 0)));
        assert!(planned.plan_cache.iter().any(|c| !c.labels.is_empty()));
    }

    #[test]
    fn jsonl_for_known_unknown_and_wrong_length() {
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut e = Encoder::new(&db, Format::Jsonl);
        let mut out = Vec::new();
        let cmd = srx_driver::messages::TorqueCmd::new(srx_driver::messages::TorqueCmdEnable::On, 1.5, -0.24)
            .unwrap()
            .sealed(3);
        let t = Timestamp(1_436_509_052_249_713_000);
        e.record(&mut out, t, "vcan0", &cmd.to_frame()).unwrap();
        e.record(&mut out, t, "vcan0", &Frame::new(0x7FF, &[0xAB]).unwrap())
            .unwrap();
        e.record(&mut out, t, "vcan0", &Frame::new(68, &[1, 2]).unwrap())
            .unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines[0]["t"].as_f64().unwrap(), 1436509052.249713);
        assert_eq!(lines[0]["name"], "TorqueCmd");
        assert_eq!(lines[0]["signals"]["Tau1"], 1.5);
        assert_eq!(lines[0]["signals"]["Tau2"], -0.24);
        assert_eq!(lines[0]["signals"]["AliveCounter"], 3);
        assert_eq!(lines[0]["labels"]["Enable"], "On");
        assert!(lines[1]["name"].is_null());
        assert_eq!(lines[1]["data"], "AB");
        assert_eq!(lines[2]["name"], "TorqueCmd");
        assert!(lines[2]["error"].as_str().unwrap().contains("2 data bytes"));
    }
}
