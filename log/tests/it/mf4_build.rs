//! A minimal writer of MDF 4.10 bus-logging files for the tests and the
//! bench (the reader is checked against files of python-can and asammdf in
//! tests/mf4_logs.rs and tests/peers/mf4_write.py; this makes the layouts
//! those tools do not write, and files of any size). Blocks as in ASAM MDF
//! 4.1: the identification block, `HD`, then per data group `DG` -> `CG` ->
//! `CN` (a time master and a composed `CAN_*Frame` channel with its
//! members), `SI` (bus type CAN), `TX` names, and the data as `DT` or
//! (transposed) `DZ` blocks, in a `DL` (under an `HL` when compressed) when
//! there is more than one.
#![allow(dead_code)]

use flate2::Compression;
use flate2::write::ZlibEncoder;
use srx_log::mcap::FrameDir;
use srx_protocol::frame::{Frame, FrameKind};
use std::io::Write;

/// How the data is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Store {
    /// `DT` blocks.
    Plain,
    /// `DZ` blocks, deflate.
    Deflate,
    /// `DZ` blocks, transposed deflate (python-can's default).
    Transposed,
}

/// What to write.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// How the data is stored.
    pub store: Store,
    /// Bytes of records per data block (more records: a list of blocks).
    pub fragment: usize,
    /// One data group with record ids holding every group (and a group of
    /// another channel, interleaved), instead of one sorted group each.
    pub unsorted: bool,
    /// Times as integer microseconds with a linear conversion, instead of
    /// float seconds.
    pub int_time: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            store: Store::Plain,
            fragment: 4 << 20,
            unsorted: false,
            int_time: false,
        }
    }
}

/// The measurement start written \[ns since the Unix epoch, UTC\].
pub const START_NS: u64 = 1_765_000_000_000_000_000;

struct W {
    b: Vec<u8>,
}

impl W {
    /// Appends a block; its offset.
    fn block(&mut self, id: &[u8; 2], links: &[u64], data: &[u8]) -> u64 {
        while self.b.len() % 8 != 0 {
            self.b.push(0);
        }
        let at = self.b.len() as u64;
        let len = 24 + 8 * links.len() + data.len();
        self.b.extend_from_slice(b"##");
        self.b.extend_from_slice(id);
        self.b.extend_from_slice(&[0; 4]);
        self.b.extend_from_slice(&(len as u64).to_le_bytes());
        self.b.extend_from_slice(&(links.len() as u64).to_le_bytes());
        for l in links {
            self.b.extend_from_slice(&l.to_le_bytes());
        }
        self.b.extend_from_slice(data);
        at
    }

    fn set_link(&mut self, block: u64, i: usize, to: u64) {
        let p = block as usize + 24 + 8 * i;
        self.b[p..p + 8].copy_from_slice(&to.to_le_bytes());
    }

    fn text(&mut self, s: &str) -> u64 {
        let mut d = s.as_bytes().to_vec();
        d.push(0);
        while d.len() % 8 != 0 {
            d.push(0);
        }
        self.block(b"TX", &[], &d)
    }

    /// A channel: (cn_type, sync, data type, bit offset, byte offset, bits).
    fn cn(&mut self, name: &str, kind: (u8, u8, u8, u8, u32, u32), comp: u64, cc: u64) -> u64 {
        let tx = self.text(name);
        let mut d = vec![kind.0, kind.1, kind.2, kind.3];
        d.extend_from_slice(&kind.4.to_le_bytes());
        d.extend_from_slice(&kind.5.to_le_bytes());
        d.extend_from_slice(&[0; 4]); // flags
        d.extend_from_slice(&[0; 4]); // invalidation bit
        d.extend_from_slice(&[0, 0, 0, 0]); // precision, reserved, attachments
        d.extend_from_slice(&[0; 48]); // ranges and limits
        self.block(b"CN", &[0, comp, tx, 0, cc, 0, 0, 0], &d)
    }
}

/// The fields of a group: (name, byte offset, bits) after the 8-byte time.
fn fields(kind: FrameKind) -> (&'static str, Vec<(&'static str, u32, u32)>, u32) {
    match kind {
        FrameKind::Remote => (
            "CAN_RemoteFrame",
            vec![
                ("BusChannel", 8, 8),
                ("ID", 9, 32),
                ("IDE", 13, 8),
                ("DLC", 14, 8),
                ("DataLength", 15, 8),
                ("Dir", 16, 8),
            ],
            17,
        ),
        k => (
            if k == FrameKind::Error {
                "CAN_ErrorFrame"
            } else {
                "CAN_DataFrame"
            },
            vec![
                ("BusChannel", 8, 8),
                ("ID", 9, 32),
                ("IDE", 13, 8),
                ("DLC", 14, 8),
                ("DataLength", 15, 8),
                ("DataBytes", 16, 512),
                ("Dir", 80, 8),
                ("EDL", 81, 8),
                ("BRS", 82, 8),
                ("ESI", 83, 8),
            ],
            84,
        ),
    }
}

fn group_of(f: &Frame) -> usize {
    match f.kind {
        FrameKind::Remote => 2,
        FrameKind::Error => 1,
        _ => 0,
    }
}

const KINDS: [FrameKind; 3] = [FrameKind::Data, FrameKind::Error, FrameKind::Remote];

/// The record (after any record id) of a frame at `rel_ns` after the start.
fn record(rel_ns: u64, channel: u8, f: &Frame, dir: Option<FrameDir>, int_time: bool) -> Vec<u8> {
    let (_, _, len) = fields(f.kind);
    let mut r = vec![0u8; len as usize];
    if int_time {
        r[..8].copy_from_slice(&(rel_ns / 1000).to_le_bytes());
    } else {
        r[..8].copy_from_slice(&(rel_ns as f64 / 1e9).to_le_bytes());
    }
    r[8] = channel;
    r[9..13].copy_from_slice(&f.id.to_le_bytes());
    r[13] = f.extended as u8;
    let n = f.len();
    let dlc = f.len8_dlc().unwrap_or(match n {
        0..=8 => n as u8,
        12 => 9,
        16 => 10,
        20 => 11,
        24 => 12,
        32 => 13,
        48 => 14,
        _ => 15,
    });
    r[14] = dlc;
    r[15] = n as u8;
    if f.kind == FrameKind::Remote {
        r[16] = (dir == Some(FrameDir::Tx)) as u8;
    } else {
        r[16..16 + f.data().len()].copy_from_slice(f.data());
        r[80] = (dir == Some(FrameDir::Tx)) as u8;
        r[81] = (f.kind == FrameKind::Fd) as u8;
        r[82] = f.fd_flags & 1;
        r[83] = (f.fd_flags >> 1) & 1;
    }
    r
}

fn compress(data: &[u8], transposed: bool, cols: usize) -> Vec<u8> {
    let src = if transposed && cols > 1 && data.len() / cols > 1 {
        let rows = data.len() / cols;
        let mut t = Vec::with_capacity(data.len());
        for c in 0..cols {
            for r in 0..rows {
                t.push(data[r * cols + c]);
            }
        }
        t.extend_from_slice(&data[rows * cols..]);
        t
    } else {
        data.to_vec()
    };
    let mut z = ZlibEncoder::new(Vec::new(), Compression::new(6));
    z.write_all(&src).expect("compress in memory");
    z.finish().expect("compress in memory")
}

/// The data blocks of `data` (records of `rec` bytes): one block, or a list.
fn data_blocks(w: &mut W, data: &[u8], rec: usize, o: &Options) -> u64 {
    let per = (o.fragment / rec.max(1)).max(1) * rec.max(1);
    let chunks: Vec<&[u8]> = if data.is_empty() {
        vec![]
    } else {
        data.chunks(per).collect()
    };
    let mut blocks = Vec::new();
    for c in &chunks {
        let b = match o.store {
            Store::Plain => w.block(b"DT", &[], c),
            Store::Deflate | Store::Transposed => {
                let t = o.store == Store::Transposed;
                let z = compress(c, t, rec);
                let mut d = b"DT".to_vec();
                d.push(t as u8);
                d.push(0);
                d.extend_from_slice(&(if t { rec as u32 } else { 0 }).to_le_bytes());
                d.extend_from_slice(&(c.len() as u64).to_le_bytes());
                d.extend_from_slice(&(z.len() as u64).to_le_bytes());
                d.extend_from_slice(&z);
                w.block(b"DZ", &[], &d)
            }
        };
        blocks.push(b);
    }
    match blocks.len() {
        0 => 0,
        1 => blocks[0],
        n => {
            let mut links = vec![0u64];
            links.extend_from_slice(&blocks);
            let mut d = vec![1u8, 0, 0, 0];
            d.extend_from_slice(&(n as u32).to_le_bytes());
            d.extend_from_slice(&(per as u64).to_le_bytes());
            let dl = w.block(b"DL", &links, &d);
            if o.store == Store::Plain {
                dl
            } else {
                w.block(b"HL", &[dl], &[1, 0, 0, 0, 0, 0, 0, 0])
            }
        }
    }
}

/// A channel group of `kind` with record id `rid`: its CG offset.
fn channel_group(w: &mut W, kind: FrameKind, rid: u64, cycles: u64, si: u64, int_time: bool) -> u64 {
    let (name, fs, len) = fields(kind);
    let mut children = Vec::new();
    for (f, byte, bits) in &fs {
        let dtype = if *f == "DataBytes" { 10 } else { 0 };
        children.push(w.cn(&format!("{name}.{f}"), (0, 0, dtype, 0, *byte, *bits), 0, 0));
    }
    for i in 0..children.len() - 1 {
        w.set_link(children[i], 0, children[i + 1]);
    }
    let frame = w.cn(name, (0, 0, 10, 0, 8, 8 * (len - 8)), children[0], 0);
    let (cc, dtype) = if int_time {
        let mut d = vec![1u8, 0, 0, 0, 0, 0, 2, 0];
        d.extend_from_slice(&[0; 16]);
        d.extend_from_slice(&0f64.to_le_bytes());
        d.extend_from_slice(&1e-6f64.to_le_bytes());
        (w.block(b"CC", &[0, 0, 0, 0], &d), 0)
    } else {
        (0, 4)
    };
    let time = w.cn("time", (2, 1, dtype, 0, 0, 64), 0, cc);
    w.set_link(time, 0, frame);
    let acq = w.text("CAN");
    let mut d = Vec::new();
    d.extend_from_slice(&rid.to_le_bytes());
    d.extend_from_slice(&cycles.to_le_bytes());
    d.extend_from_slice(&6u16.to_le_bytes()); // bus event, plain bus event
    d.extend_from_slice(&0u16.to_le_bytes());
    d.extend_from_slice(&[0; 4]);
    d.extend_from_slice(&len.to_le_bytes());
    d.extend_from_slice(&0u32.to_le_bytes());
    w.block(b"CG", &[0, time, acq, si, 0, 0], &d)
}

/// A group of another (non-CAN) channel: 6-byte records, id `rid`.
fn other_group(w: &mut W, rid: u64, cycles: u64) -> u64 {
    let time = w.cn("t", (2, 1, 4, 0, 0, 64), 0, 0);
    let mut d = Vec::new();
    d.extend_from_slice(&rid.to_le_bytes());
    d.extend_from_slice(&cycles.to_le_bytes());
    d.extend_from_slice(&[0; 8]);
    d.extend_from_slice(&6u32.to_le_bytes());
    d.extend_from_slice(&0u32.to_le_bytes());
    let _ = time;
    w.block(b"CG", &[0, 0, 0, 0, 0, 0], &d)
}

/// An MDF 4.10 file of `frames` (time \[ns after [`START_NS`]\], bus channel,
/// frame, direction): metadata first, then the data.
pub fn build(frames: &[(u64, u8, Frame, Option<FrameDir>)], o: &Options) -> Vec<u8> {
    let mut w = W { b: Vec::new() };
    let mut id = b"MDF     4.10    srxtest".to_vec();
    id.resize(28, 0);
    id.extend_from_slice(&410u16.to_le_bytes());
    id.resize(64, 0);
    w.b.extend_from_slice(&id);
    let mut hd = Vec::new();
    hd.extend_from_slice(&START_NS.to_le_bytes());
    hd.extend_from_slice(&[0, 0, 0, 0, 2, 0, 0, 0]); // tz, dst, flags: offsets valid (UTC)
    hd.extend_from_slice(&[0; 16]);
    let hd_at = w.block(b"HD", &[0, 0, 0, 0, 0, 0], &hd);
    let si_name = w.text("CAN");
    let si = w.block(b"SI", &[si_name, 0, 0], &[2, 2, 0, 0, 0, 0, 0, 0]);
    let mut dgs = Vec::new();
    if o.unsorted {
        let mut cgs = Vec::new();
        for (k, kind) in KINDS.iter().enumerate() {
            let n = frames.iter().filter(|f| group_of(&f.2) == k).count() as u64;
            cgs.push(channel_group(&mut w, *kind, k as u64 + 1, n, si, o.int_time));
        }
        let others = frames.len().div_ceil(7) as u64;
        cgs.push(other_group(&mut w, 9, others));
        for i in 0..cgs.len() - 1 {
            w.set_link(cgs[i], 0, cgs[i + 1]);
        }
        let dg = w.block(b"DG", &[0, cgs[0], 0, 0], &[1, 0, 0, 0, 0, 0, 0, 0]);
        let mut data = Vec::new();
        for (i, (t, ch, f, dir)) in frames.iter().enumerate() {
            if i % 7 == 3 {
                data.push(9);
                data.extend_from_slice(&[0xEE; 6]);
            }
            data.push(group_of(f) as u8 + 1);
            data.extend_from_slice(&record(*t, *ch, f, *dir, o.int_time));
        }
        // The other group's remaining records at the end.
        let written = (0..frames.len()).filter(|i| i % 7 == 3).count() as u64;
        for _ in written..others {
            data.push(9);
            data.extend_from_slice(&[0xEE; 6]);
        }
        let blocks = data_blocks(&mut w, &data, 1, o);
        w.set_link(dg, 2, blocks);
        dgs.push(dg);
    } else {
        let mut pending = Vec::new();
        for (k, kind) in KINDS.iter().enumerate() {
            let recs: Vec<u8> = frames
                .iter()
                .filter(|f| group_of(&f.2) == k)
                .flat_map(|(t, ch, f, dir)| record(*t, *ch, f, *dir, o.int_time))
                .collect();
            let len = fields(*kind).2 as usize;
            let cg = channel_group(&mut w, *kind, 0, (recs.len() / len) as u64, si, o.int_time);
            let dg = w.block(b"DG", &[0, cg, 0, 0], &[0, 0, 0, 0, 0, 0, 0, 0]);
            pending.push((dg, recs, len));
        }
        for (dg, recs, len) in pending {
            let blocks = data_blocks(&mut w, &recs, len, o);
            w.set_link(dg, 2, blocks);
            dgs.push(dg);
        }
    }
    for i in 0..dgs.len() - 1 {
        w.set_link(dgs[i], 0, dgs[i + 1]);
    }
    w.set_link(hd_at, 0, dgs[0]);
    w.b
}
