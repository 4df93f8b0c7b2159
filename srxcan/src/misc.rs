//! `srxcan busload` and the hidden `peer-encode`.

use crate::error::{Error, Result};
use crate::{StuffArg, load_db};
use rand::{Rng, SeedableRng};
use srx_driver::busload::{RateSource, Stuffing, bus_load_fd};
use srx_driver::convert::{push_json_str, push_u64};
use srx_driver::dbc::MessageDef;
use std::io::{self, BufWriter, Write};

pub fn busload_cmd(
    dbc: &[String],
    bitrate: u32,
    data_bitrate: Option<u32>,
    rate_hz: Option<f64>,
    stuffing: StuffArg,
) -> Result<()> {
    let db = load_db(dbc)?;
    let stuffing = match stuffing {
        StuffArg::WorstCase => Stuffing::WorstCase,
        StuffArg::None => Stuffing::None,
        StuffArg::Tindell => Stuffing::Tindell,
    };
    let l = bus_load_fd(&db, bitrate, data_bitrate, rate_hz, stuffing)
        .map_err(|e| Error::Failed(format!("busload: {e}")))?;
    if l.total_percent > 100.0 {
        // Not a figure: no bus at this bit rate carries these messages at all.
        let rates = match l.data_bitrate {
            None => format!("--bitrate {} bit/s", l.bitrate),
            Some(d) => format!("--bitrate {} bit/s with --data-bitrate {d} bit/s", l.bitrate),
        };
        return Err(Error::Failed(format!(
            "busload: the messages need more bus time than {rates} carries; \
             no bus at this bit rate can run them (give the bus's real bit rate)"
        )));
    }
    let events = l.messages.iter().filter(|m| m.rate_from == RateSource::Event).count();
    if events == l.messages.len() {
        srx_driver::cli::errln(&format!(
            "srxcan: busload: none of the DBC's {events} messages has a GenMsgCycleTime: the total counts none of them"
        ));
    }
    let mut out = BufWriter::new(io::stdout().lock());
    let r = (|| -> io::Result<()> {
        match l.data_bitrate {
            None => writeln!(out, "bitrate: {} bit/s, stuffing: {stuffing:?}", l.bitrate)?,
            Some(d) => writeln!(
                out,
                "bitrate: {} bit/s, data bitrate: {d} bit/s, stuffing: {stuffing:?}",
                l.bitrate
            )?,
        }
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
            let fd = match (m.fd, m.data_bits_per_frame) {
                (false, _) => String::new(),
                (true, 0) => " (FD)".to_string(),
                (true, d) => format!(" (FD, {d} bits at the data bitrate)"),
            };
            writeln!(
                out,
                "{:>5}  {:<16} {:>3} {:>9} {:>10.1}  {:>5.2} %{src}{fd}",
                m.id, m.name, m.dlc, m.bits_per_frame, m.frames_per_s, m.load_percent
            )?;
        }
        writeln!(out, "total: {:.1} %", l.total_percent)?;
        out.flush()
    })();
    match r.map_err(Error::stdout) {
        Err(Error::OutputClosed) => Ok(()),
        r => r,
    }
}

// ---------------------------------------------------------------- peer-encode

/// Random frames for every non-multiplexed message, values rounded through our
/// codec: `{"id": .., "extended": .., "fd": .., "brs": .., "dlc": .., "data": "HEX",
/// "signals": {..}}` per line, the frame as [`MessageDef::frame`] builds it.
/// E2E messages (Crc at 0|8, AliveCounter at 8|4) are sealed with the CRC.
/// `srxcan peer-mac`: `count` frames, alternately TorqueCmd and
/// ControllerCmd, each with a random test key, random signals and a random
/// freshness value, signed and sealed by `srx_driver::secoc`. One JSON line
/// each: the key, id, freshness, the frame's payload and the full 16-byte
/// CMAC, all hex.
pub fn peer_mac_cmd(count: usize, seed: u64) -> Result<()> {
    use srx_driver::secoc::{self, Authenticator, Key};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = BufWriter::new(io::stdout().lock());
    let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
    for i in 0..count {
        let key: [u8; 16] = rng.random();
        let a = Authenticator::new(&Key::from_bytes(key));
        let freshness: u32 = rng.random();
        let field = if i % 2 == 0 {
            secoc::TORQUE_CMD
        } else {
            secoc::CONTROLLER_CMD
        };
        let mut payload = vec![0u8; field.dlc];
        rng.fill(&mut payload[1..field.offset]);
        let mut f =
            srx_driver::frame::Frame::new(field.id, &payload).map_err(|e| Error::Failed(format!("peer-mac: {e}")))?;
        a.sign_frame(&field, &mut f, freshness)
            .map_err(|e| Error::Failed(format!("peer-mac: {e}")))?;
        let full = a
            .frame_cmac(&field, f.data(), freshness)
            .map_err(|e| Error::Failed(format!("peer-mac: {e}")))?;
        let r = writeln!(
            out,
            "{{\"key\": \"{}\", \"id\": {}, \"freshness\": {freshness}, \"mac_offset\": {}, \"mac_len\": {}, \"payload\": \"{}\", \"cmac\": \"{}\"}}",
            hex(&key),
            field.id,
            field.offset,
            field.len,
            hex(f.data()),
            hex(&full)
        );
        r.map_err(Error::stdout)?;
    }
    out.flush().map_err(Error::stdout)
}

pub fn peer_encode_cmd(dbc: &[String], count: usize, seed: u64) -> Result<()> {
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
        // The frame we would send: FD or classic, its flags, an FD payload
        // padded to its frame length.
        let frame = m.frame(&data).map_err(|e| format!("peer-encode: {}: {e}", m.name))?;
        line.clear();
        line.extend_from_slice(b"{\"id\": ");
        push_u64(&mut line, m.id as u64);
        let _ = write!(
            line,
            ", \"extended\": {}, \"fd\": {}, \"brs\": {}, \"dlc\": {}, \"name\": ",
            m.extended,
            frame.is_fd(),
            frame.brs(),
            frame.dlc()
        );
        push_json_str(&mut line, &m.name);
        line.extend_from_slice(b", \"data\": \"");
        for b in frame.data() {
            let _ = write!(line, "{b:02X}");
        }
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
        out.write_all(&line).map_err(Error::stdout)?;
    }
    out.flush().map_err(Error::stdout)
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
