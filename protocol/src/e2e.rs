//! End-to-end protection of the SRX-4CH control frames (contract B).
//!
//! Every frame that carries control data (TorqueCmd, JointState,
//! JointVelocity, ForceSensor, PsdCamera) has:
//!
//! - byte 0: `Crc` = CRC-8 SAE J1850 ([`crc8_j1850`]) over the 11-bit id as
//!   two bytes little-endian (`[id & 0xFF, id >> 8]`) followed by payload bytes
//!   `1..DLC` ([`e2e_crc`]);
//! - low nibble of byte 1: `AliveCounter` = cycle number mod 16.
//!
//! [`E2eSlot`] classifies the received frames of one id (`no_std`, no
//! allocation); [`E2eChecker`] (feature `alloc`) keeps a slot per id and
//! allocates once, in `E2eChecker::new` (and once per extended id seen for the
//! first time), never per frame.

/// CRC-8 SAE J1850 lookup table (poly 0x1D, MSB first).
const TABLE: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u8;
        let mut b = 0;
        while b < 8 {
            c = if c & 0x80 != 0 { (c << 1) ^ 0x1D } else { c << 1 };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// Slicing-by-8 tables: `SLICE[k][x]` is the CRC register after feeding byte
/// `x` and then `k` zero bytes into a zero register. Eight bytes are then eight
/// independent lookups instead of a chain of eight dependent ones.
const SLICE: [[u8; 256]; 8] = {
    let mut t = [[0u8; 256]; 8];
    t[0] = TABLE;
    let mut k = 1;
    while k < 8 {
        let mut x = 0;
        while x < 256 {
            t[k][x] = TABLE[t[k - 1][x] as usize];
            x += 1;
        }
        k += 1;
    }
    t
};

#[inline(always)]
fn update(mut crc: u8, data: &[u8]) -> u8 {
    let mut chunks = data.chunks_exact(8);
    for c in &mut chunks {
        crc = SLICE[7][(crc ^ c[0]) as usize]
            ^ SLICE[6][c[1] as usize]
            ^ SLICE[5][c[2] as usize]
            ^ SLICE[4][c[3] as usize]
            ^ SLICE[3][c[4] as usize]
            ^ SLICE[2][c[5] as usize]
            ^ SLICE[1][c[6] as usize]
            ^ SLICE[0][c[7] as usize];
    }
    for &b in chunks.remainder() {
        crc = TABLE[(crc ^ b) as usize];
    }
    crc
}

/// CRC-8 SAE J1850: poly 0x1D, init 0xFF, no reflection, xorout 0xFF.
/// Check value: `crc8_j1850(b"123456789") == 0x4B`.
#[inline]
pub fn crc8_j1850(data: &[u8]) -> u8 {
    update(0xFF, data) ^ 0xFF
}

/// The E2E CRC of a frame: CRC-8 SAE J1850 over `[id & 0xFF, id >> 8]` then
/// `payload[1..]` (byte 0 is where the CRC goes and is not covered).
#[inline]
pub fn e2e_crc(id: u32, payload: &[u8]) -> u8 {
    let rest = payload.get(1..).unwrap_or(&[]);
    if rest.len() <= 6 {
        // Classic frames: id and payload fit one 8-byte slice.
        let mut buf = [0u8; 8];
        buf[0] = (id & 0xFF) as u8;
        buf[1] = ((id >> 8) & 0xFF) as u8;
        buf[2..2 + rest.len()].copy_from_slice(rest);
        return update(0xFF, &buf[..2 + rest.len()]) ^ 0xFF;
    }
    let crc = update(0xFF, &[(id & 0xFF) as u8, ((id >> 8) & 0xFF) as u8]);
    update(crc, rest) ^ 0xFF
}

/// The alive counter of a protected payload (low nibble of byte 1).
#[inline]
pub fn alive_counter(payload: &[u8]) -> Option<u8> {
    payload.get(1).map(|b| b & 0x0F)
}

/// What a receiver makes of one protected frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum E2eStatus {
    /// CRC right, counter the one expected.
    Ok,
    /// The CRC does not match (or the payload is too short to carry one):
    /// the frame must be ignored.
    CrcError,
    /// Same counter as the frame accepted before: a repetition.
    Repeated,
    /// The counter moved ahead by more than one: `lost` frames are missing
    /// (with [`E2eSlot::check_for_cycle`]: the frame is `lost` cycles ahead
    /// of the cycle the receiver expects).
    CounterJump {
        /// Frames (or cycles) missing between the last accepted frame and this one.
        lost: u8,
    },
    /// The frame belongs to a cycle before the one the receiver expects.
    Stale,
}

impl E2eStatus {
    /// Whether the data may be used (Ok or after a counter jump).
    pub fn is_usable(self) -> bool {
        matches!(self, E2eStatus::Ok | E2eStatus::CounterJump { .. })
    }
}

const NO_COUNTER: u8 = 0xFF;
const NO_CYCLE: u64 = u64::MAX;

/// The receiver state of one id: the counter of the last accepted frame and
/// the cycle it was accepted for. `no_std`, no allocation: an ECU keeps one per
/// command it receives; [`E2eChecker`] (feature `alloc`) keeps one per id.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct E2eSlot {
    /// Counter of the last accepted frame, `NO_COUNTER` before the first.
    counter: u8,
    /// Cycle of the last frame accepted by `check_for_cycle`.
    cycle: u64,
}

impl Default for E2eSlot {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl E2eSlot {
    /// A slot that has seen nothing yet.
    pub const EMPTY: E2eSlot = E2eSlot {
        counter: NO_COUNTER,
        cycle: NO_CYCLE,
    };

    /// Forget the last accepted frame (e.g. after the sender restarted).
    pub fn reset(&mut self) {
        *self = Self::EMPTY;
    }

    /// Checks a frame of `id` against the previous accepted frame of the same
    /// id: CRC, then counter: the first frame is `Ok`; +1 is `Ok`; the same
    /// counter is `Repeated`; +n (n > 1) is `CounterJump { lost: n - 1 }`.
    /// (A counter one behind cannot be told from a jump of 14; use
    /// [`check_for_cycle`](Self::check_for_cycle) where the cycle is known.)
    pub fn check(&mut self, id: u32, payload: &[u8]) -> E2eStatus {
        let Some(counter) = crc_checked_counter(id, payload) else {
            return E2eStatus::CrcError;
        };
        let prev = self.counter;
        if prev == NO_COUNTER {
            self.counter = counter;
            return E2eStatus::Ok;
        }
        let d = counter.wrapping_sub(prev) & 0x0F;
        match d {
            0 => E2eStatus::Repeated,
            1 => {
                self.counter = counter;
                E2eStatus::Ok
            }
            n => {
                self.counter = counter;
                E2eStatus::CounterJump { lost: n - 1 }
            }
        }
    }

    /// Checks a frame of `id` against the cycle the receiver expects it for:
    /// CRC, then `AliveCounter` against `cycle % 16`:
    /// equal is `Ok` (or `Repeated` if a frame of this id was already accepted
    /// for this cycle, `Stale` if one for a later cycle was); up to 7 ahead is `CounterJump { lost }` (the receiver is
    /// behind the sender); behind (1..=8 cycles) is `Stale`.
    pub fn check_for_cycle(&mut self, id: u32, payload: &[u8], cycle: u64) -> E2eStatus {
        let Some(counter) = crc_checked_counter(id, payload) else {
            return E2eStatus::CrcError;
        };
        let expected = (cycle % 16) as u8;
        let ahead = counter.wrapping_sub(expected) & 0x0F;
        match ahead {
            0 => {
                if self.cycle == cycle {
                    E2eStatus::Repeated
                } else if self.cycle != NO_CYCLE && self.cycle > cycle {
                    // A frame for a later cycle was already accepted.
                    E2eStatus::Stale
                } else {
                    self.cycle = cycle;
                    self.counter = counter;
                    E2eStatus::Ok
                }
            }
            1..=7 => {
                self.cycle = cycle.saturating_add(ahead as u64);
                self.counter = counter;
                E2eStatus::CounterJump { lost: ahead }
            }
            _ => E2eStatus::Stale,
        }
    }
}

/// Receiver-side E2E state: the last accepted alive counter of every id
/// (feature `alloc`; without it, keep an [`E2eSlot`] per id yourself).
#[cfg(feature = "alloc")]
#[derive(Clone, Debug)]
pub struct E2eChecker {
    standard: alloc::boxed::Box<[E2eSlot]>,
    extended: alloc::vec::Vec<(u32, E2eSlot)>,
}

#[cfg(feature = "alloc")]
impl Default for E2eChecker {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(feature = "alloc")]
impl E2eChecker {
    /// A checker that has seen nothing yet.
    pub fn new() -> Self {
        E2eChecker {
            standard: alloc::vec![E2eSlot::EMPTY; 0x800].into_boxed_slice(),
            extended: alloc::vec::Vec::new(),
        }
    }

    /// Forget everything (e.g. after the sender restarted).
    pub fn reset(&mut self) {
        self.standard.fill(E2eSlot::EMPTY);
        self.extended.clear();
    }

    fn slot(&mut self, id: u32) -> &mut E2eSlot {
        if (id as usize) < self.standard.len() {
            return &mut self.standard[id as usize];
        }
        let pos = match self.extended.iter().position(|(i, _)| *i == id) {
            Some(p) => p,
            None => {
                self.extended.push((id, E2eSlot::EMPTY));
                self.extended.len() - 1
            }
        };
        &mut self.extended[pos].1
    }

    /// [`E2eSlot::check`] on the slot of `id`.
    pub fn check(&mut self, id: u32, payload: &[u8]) -> E2eStatus {
        self.slot(id).check(id, payload)
    }

    /// [`E2eSlot::check_for_cycle`] on the slot of `id`.
    pub fn check_for_cycle(&mut self, id: u32, payload: &[u8], cycle: u64) -> E2eStatus {
        self.slot(id).check_for_cycle(id, payload, cycle)
    }
}

/// The alive counter if the CRC is right.
#[inline]
fn crc_checked_counter(id: u32, payload: &[u8]) -> Option<u8> {
    let (&crc, rest) = payload.split_first()?;
    let counter = rest.first()? & 0x0F;
    (e2e_crc(id, payload) == crc).then_some(counter)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::{vec, vec::Vec};

    fn sealed(id: u32, counter: u8) -> [u8; 4] {
        let mut p = [0u8, counter, 0x12, 0x34];
        p[0] = e2e_crc(id, &p);
        p
    }

    #[test]
    fn published_check_values() {
        // CRC-8/SAE-J1850 in the CRC catalogue: check 0x4B, residue 0xC4.
        assert_eq!(crc8_j1850(b"123456789"), 0x4B);
        // AUTOSAR E2E profile 1/2 test vectors of Crc_CalculateCRC8.
        assert_eq!(crc8_j1850(&[0x00, 0x00, 0x00, 0x00]), 0x59);
        assert_eq!(crc8_j1850(&[0xF2, 0x01, 0x83]), 0x37);
        assert_eq!(crc8_j1850(&[0x0F, 0xAA, 0x00, 0x55]), 0x79);
        assert_eq!(crc8_j1850(&[0x00, 0xFF, 0x55, 0x11]), 0xB8);
        assert_eq!(
            crc8_j1850(&[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF]),
            0xCB
        );
        assert_eq!(crc8_j1850(&[0x92, 0x6B, 0x55]), 0x8C);
        assert_eq!(crc8_j1850(&[0xFF, 0xFF, 0xFF, 0xFF]), 0x74);
    }

    #[test]
    fn sliced_crc_equals_bytewise_crc() {
        let mut x = 0x1234_5678u32;
        for len in 0..40 {
            let data: Vec<u8> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x as u8
                })
                .collect();
            let bytewise = data.iter().fold(0xFFu8, |c, &b| TABLE[(c ^ b) as usize]) ^ 0xFF;
            assert_eq!(crc8_j1850(&data), bytewise, "len {len}");
            let mut with_id = vec![0x44, 0x00];
            with_id.extend(data.iter().skip(1));
            assert_eq!(e2e_crc(0x44, &data), crc8_j1850(&with_id), "len {len}");
        }
    }

    #[test]
    fn e2e_crc_covers_id_and_payload_after_byte0() {
        let p = [0xAAu8, 1, 2, 3];
        assert_eq!(e2e_crc(0x44, &p), crc8_j1850(&[0x44, 0x00, 1, 2, 3]));
        let q = [0x55u8, 1, 2, 3];
        assert_eq!(e2e_crc(0x44, &p), e2e_crc(0x44, &q));
        assert_ne!(e2e_crc(0x44, &p), e2e_crc(0x45, &p));
    }

    #[test]
    fn check_classifies_sequence() {
        let mut c = E2eChecker::new();
        assert_eq!(c.check(0x80, &sealed(0x80, 14)), E2eStatus::Ok);
        assert_eq!(c.check(0x80, &sealed(0x80, 15)), E2eStatus::Ok);
        assert_eq!(c.check(0x80, &sealed(0x80, 0)), E2eStatus::Ok);
        assert_eq!(c.check(0x80, &sealed(0x80, 0)), E2eStatus::Repeated);
        assert_eq!(c.check(0x80, &sealed(0x80, 3)), E2eStatus::CounterJump { lost: 2 });
        let mut bad = sealed(0x80, 4);
        bad[3] ^= 1;
        assert_eq!(c.check(0x80, &bad), E2eStatus::CrcError);
        assert_eq!(c.check(0x80, &[]), E2eStatus::CrcError);
        // Ids are independent.
        assert_eq!(c.check(0x81, &sealed(0x81, 9)), E2eStatus::Ok);
        assert_eq!(c.check(0x80, &sealed(0x80, 4)), E2eStatus::Ok);
        // Extended ids work too.
        assert_eq!(c.check(0x1234_5678, &sealed(0x1234_5678, 1)), E2eStatus::Ok);
        assert_eq!(c.check(0x1234_5678, &sealed(0x1234_5678, 1)), E2eStatus::Repeated);
    }

    #[test]
    fn check_for_cycle_classifies() {
        let mut c = E2eChecker::new();
        assert_eq!(c.check_for_cycle(0x44, &sealed(0x44, 5), 21), E2eStatus::Ok);
        assert_eq!(c.check_for_cycle(0x44, &sealed(0x44, 5), 21), E2eStatus::Repeated);
        assert_eq!(c.check_for_cycle(0x44, &sealed(0x44, 5), 22), E2eStatus::Stale);
        assert_eq!(
            c.check_for_cycle(0x44, &sealed(0x44, 8), 22),
            E2eStatus::CounterJump { lost: 2 }
        );
        assert_eq!(c.check_for_cycle(0x44, &sealed(0x44, 7), 23), E2eStatus::Stale);
        assert_eq!(c.check_for_cycle(0x44, &sealed(0x44, 0), 32), E2eStatus::Ok);
    }
}
