//! SecOC-style authentication of the commands (issue #15): a 128-bit key,
//! AES-128-CMAC (RFC 4493) message authentication codes truncated into the
//! frame, and the freshness rules that make a replayed frame fail.
//!
//! What is authenticated (AUTOSAR SecOC's "data to authenticate", with the
//! 11-bit id as the data id):
//!
//! ```text
//! CMAC_K( id & 0xFF, id >> 8,  payload[0..DLC] with Crc and Mac zeroed,  freshness as 4 bytes big-endian )
//! ```
//!
//! The first [`MacField::len`] bytes of the 16-byte CMAC go, in that order,
//! into the frame's byte-aligned `Mac` signal; the E2E CRC (byte 0) is then
//! computed over the whole payload, the MAC included. [`TORQUE_CMD`] carries
//! 24 MAC bits, [`CONTROLLER_CMD`] 32.
//!
//! Freshness:
//! - `TorqueCmd`: the 32-bit cycle number of the Sync it answers (its low 4
//!   bits are also the frame's AliveCounter). The receiver verifies the MAC
//!   against the cycle of the last Sync it saw, not against a value rebuilt
//!   from the frame's AliveCounter, so a frame captured in an earlier cycle
//!   fails the MAC whatever its counter says (`docs/ecu-contract.md` 2.2).
//! - `ControllerCmd`: a 32-bit message counter, one up per command sent; its
//!   low 8 bits are the frame's `Sequence`. The receiver keeps the last
//!   accepted value ([`CounterWindow`]) and accepts only a larger one, at most
//!   255 ahead; it reconstructs the high bits from the last accepted value.
//!
//! Keys come from a regular file of 32 hex digits (`Key::load`, feature `std`; a FIFO or
//! device is refused before any read, a key of one repeated byte as weak), which must not be
//! readable by group or others. A [`Key`] never prints its bytes (its `Debug`
//! says `Key(..)`), and nothing here logs.

use aes::Aes128;
use cmac::{Cmac, Mac};
use core::fmt;
#[cfg(feature = "std")]
use std::{
    borrow::ToOwned,
    path::{Path, PathBuf},
    vec::Vec,
};

use crate::codec::SignalSpec;
use crate::e2e::e2e_crc;
use crate::frame::Frame;
use crate::messages;

/// A 128-bit AES key. `Debug` never shows the bytes.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Key([u8; 16]);

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Key(..)")
    }
}

/// Why a key file is not usable (feature `std`).
#[cfg(feature = "std")]
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// The file cannot be read.
    #[error("key file {path}: cannot read it: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Group or others may read (or write) the file.
    #[error(
        "key file {path}: mode {mode:03o} lets group or others at the key; make it private with `chmod 600 {path}`"
    )]
    Permissions {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// Not a regular file (a FIFO, device, socket or directory), refused before any read so
    /// that a FIFO cannot block the program.
    #[error("key file {path}: is {kind}, not a regular file; give the path of a file holding the key")]
    NotAFile {
        /// The file.
        path: PathBuf,
        /// What it is instead ("a FIFO", "a character device", ...).
        kind: &'static str,
    },
    /// All 16 bytes are the same value (all zero, for one): a placeholder, not a secret.
    #[error(
        "key file {path}: the key is one byte value repeated 16 times, which anyone can guess; generate a random key (e.g. `openssl rand -hex 16`)"
    )]
    Weak {
        /// The file.
        path: PathBuf,
    },
    /// The content is not 32 hex digits.
    #[error("key file {path}: {reason}; it must hold the 16-byte key as 32 hex digits (a trailing newline is allowed)")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong (never the content itself).
        reason: KeyFormatError,
    },
}

/// What is wrong with a key's text (never quotes it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KeyFormatError {
    /// Not 32 characters (after an optional trailing newline).
    #[error("{0} characters where 32 hex digits belong")]
    Length(usize),
    /// A character that is not a hex digit, at this 0-based position.
    #[error("character {0} is not a hex digit")]
    NotHex(usize),
}

/// Longest key file read: 32 digits, a CR LF, a little slack.
#[cfg(feature = "std")]
const KEY_FILE_MAX: u64 = 64;

impl Key {
    /// A key from its 16 bytes.
    pub const fn from_bytes(bytes: [u8; 16]) -> Self {
        Key(bytes)
    }

    /// A key from 32 hex digits, optionally followed by `\n` or `\r\n`.
    pub fn from_hex(text: &str) -> Result<Self, KeyFormatError> {
        let t = text
            .strip_suffix("\r\n")
            .or_else(|| text.strip_suffix('\n'))
            .unwrap_or(text);
        let b = t.as_bytes();
        if b.len() != 32 {
            return Err(KeyFormatError::Length(t.chars().count()));
        }
        let mut key = [0u8; 16];
        for (i, k) in key.iter_mut().enumerate() {
            let hi = hex_val(b[2 * i]).ok_or(KeyFormatError::NotHex(2 * i))?;
            let lo = hex_val(b[2 * i + 1]).ok_or(KeyFormatError::NotHex(2 * i + 1))?;
            *k = (hi << 4) | lo;
        }
        Ok(Key(key))
    }

    /// Whether all 16 bytes are one value (all zero, all 0xFF, ...): a guessable key.
    pub fn is_weak(&self) -> bool {
        self.0.iter().all(|&b| b == self.0[0])
    }

    /// Reads a key file (feature `std`): refused if it is not a regular file (checked before
    /// it is opened, so a FIFO cannot hang the reader), if group or others have any access to
    /// it (`st_mode & 0o077 != 0`, on unix), if it does not hold 32 hex digits, or if the key
    /// is one byte value repeated ([`Key::is_weak`]).
    #[cfg(feature = "std")]
    pub fn load(path: &Path) -> Result<Self, KeyError> {
        use std::io::Read;
        let read_err = |source| KeyError::Read {
            path: path.to_owned(),
            source,
        };
        let not_a_file = |meta: &std::fs::Metadata| KeyError::NotAFile {
            path: path.to_owned(),
            kind: file_kind(meta.file_type()),
        };
        let meta = std::fs::metadata(path).map_err(read_err)?;
        if !meta.is_file() {
            return Err(not_a_file(&meta));
        }
        let file = std::fs::File::open(path).map_err(read_err)?;
        // The path may have been replaced between the check and the open: check what was opened.
        let meta = file.metadata().map_err(read_err)?;
        if !meta.is_file() {
            return Err(not_a_file(&meta));
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = file.metadata().map_err(read_err)?.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(KeyError::Permissions {
                    path: path.to_owned(),
                    mode,
                });
            }
        }
        let mut bytes = Vec::with_capacity(KEY_FILE_MAX as usize);
        file.take(KEY_FILE_MAX + 1).read_to_end(&mut bytes).map_err(read_err)?;
        let malformed = |reason| KeyError::Malformed {
            path: path.to_owned(),
            reason,
        };
        let text = std::str::from_utf8(&bytes).map_err(|e| malformed(KeyFormatError::NotHex(e.valid_up_to())))?;
        let key = Key::from_hex(text).map_err(malformed)?;
        if key.is_weak() {
            return Err(KeyError::Weak { path: path.to_owned() });
        }
        Ok(key)
    }
}

/// What a file that is not a regular file is, in words for an error line.
#[cfg(feature = "std")]
fn file_kind(t: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
    }
    if t.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

fn hex_val(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// Where a secured message keeps its MAC: a byte-aligned run of payload bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MacField {
    /// The message's CAN id (the data id of the MAC).
    pub id: u32,
    /// The message's DLC.
    pub dlc: usize,
    /// First payload byte of the MAC.
    pub offset: usize,
    /// MAC bytes in the frame (the truncation: 3 = 24 bits, 4 = 32 bits).
    pub len: usize,
}

impl MacField {
    const fn of(id: u32, dlc: usize, mac: SignalSpec) -> Self {
        MacField {
            id,
            dlc,
            offset: mac.start_bit as usize / 8,
            len: mac.len as usize / 8,
        }
    }
}

/// `TorqueCmd`'s MAC: 24 bits in bytes 5..7; freshness = the Sync cycle.
pub const TORQUE_CMD: MacField = MacField::of(
    messages::TorqueCmd::ID,
    messages::TorqueCmd::DLC,
    messages::TorqueCmd::MAC,
);
/// `ControllerCmd`'s MAC: 32 bits in bytes 4..7; freshness = the command counter.
pub const CONTROLLER_CMD: MacField = MacField::of(
    messages::ControllerCmd::ID,
    messages::ControllerCmd::DLC,
    messages::ControllerCmd::MAC,
);

/// Why a frame does not authenticate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AuthError {
    /// The payload is not the message's DLC.
    #[error("payload of {got} bytes where the secured message has {expected}")]
    Length {
        /// Bytes given.
        got: usize,
        /// The DLC.
        expected: usize,
    },
    /// The MAC does not match id, payload and freshness.
    #[error("MAC does not match")]
    Mac,
    /// The freshness value is not newer than the last accepted one, or too far ahead.
    #[error("stale or out-of-window freshness value")]
    Freshness,
}

/// Computes and checks MACs with one key. Cheap to clone; no allocation per frame.
#[derive(Clone)]
pub struct Authenticator {
    cmac: Cmac<Aes128>,
}

impl fmt::Debug for Authenticator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Authenticator(..)")
    }
}

impl Authenticator {
    /// An authenticator for `key` (derives the CMAC subkeys once).
    pub fn new(key: &Key) -> Self {
        Authenticator {
            cmac: <Cmac<Aes128> as cmac::digest::KeyInit>::new(&key.0.into()),
        }
    }

    /// The full 16-byte AES-CMAC of `message` (RFC 4493).
    pub fn cmac(&self, message: &[u8]) -> [u8; 16] {
        let mut m = self.cmac.clone();
        m.update(message);
        m.finalize().into_bytes().into()
    }

    /// The full CMAC of a secured frame: over `id` (2 bytes LE), `payload`
    /// with byte 0 (Crc) and the MAC bytes zeroed, and `freshness` (4 bytes BE).
    pub fn frame_cmac(&self, field: &MacField, payload: &[u8], freshness: u32) -> Result<[u8; 16], AuthError> {
        if payload.len() != field.dlc {
            return Err(AuthError::Length {
                got: payload.len(),
                expected: field.dlc,
            });
        }
        let mut buf = [0u8; 2 + 8 + 4];
        buf[0] = (field.id & 0xFF) as u8;
        buf[1] = (field.id >> 8) as u8;
        buf[2..2 + field.dlc].copy_from_slice(payload);
        buf[2] = 0;
        buf[2 + field.offset..2 + field.offset + field.len].fill(0);
        buf[2 + field.dlc..2 + field.dlc + 4].copy_from_slice(&freshness.to_be_bytes());
        Ok(self.cmac(&buf[..2 + field.dlc + 4]))
    }

    /// Writes the truncated MAC into `payload`'s MAC bytes. The caller
    /// computes the CRC afterwards (it covers the MAC).
    pub fn sign(&self, field: &MacField, payload: &mut [u8], freshness: u32) -> Result<(), AuthError> {
        let mac = self.frame_cmac(field, payload, freshness)?;
        payload[field.offset..field.offset + field.len].copy_from_slice(&mac[..field.len]);
        Ok(())
    }

    /// Signs a sealed frame of `field`'s message in place: writes the MAC for
    /// `freshness`, then the E2E CRC (byte 0) again, since it covers the MAC.
    pub fn sign_frame(&self, field: &MacField, frame: &mut Frame, freshness: u32) -> Result<(), AuthError> {
        let payload = frame.data_mut();
        self.sign(field, payload, freshness)?;
        payload[0] = e2e_crc(field.id, payload);
        Ok(())
    }

    /// Checks `payload`'s MAC bytes against id, payload and `freshness`
    /// (compared without an early exit).
    pub fn verify(&self, field: &MacField, payload: &[u8], freshness: u32) -> Result<(), AuthError> {
        let mac = self.frame_cmac(field, payload, freshness)?;
        let got = &payload[field.offset..field.offset + field.len];
        let diff = got.iter().zip(&mac[..field.len]).fold(0u8, |acc, (a, b)| acc | (a ^ b));
        if diff == 0 { Ok(()) } else { Err(AuthError::Mac) }
    }
}

/// The receiver's side of a 32-bit message counter sent as its low 8 bits
/// (`ControllerCmd`: `Sequence`): accepts only a value above the last
/// accepted one and at most [`CounterWindow::WINDOW`] ahead.
///
/// Before the first accepted command (after a power-up or restart) the high
/// 24 bits are taken as 0: the first command of a session must have a counter
/// below 256. A sender whose counter is past that (an ECU restarted during a
/// controller's run) is refused until the controller starts a new run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CounterWindow {
    last: Option<u32>,
}

impl CounterWindow {
    /// Largest step ahead of the last accepted value.
    pub const WINDOW: u32 = 255;

    /// A window that has accepted nothing.
    pub fn new() -> Self {
        CounterWindow { last: None }
    }

    /// The last accepted counter.
    pub fn last(&self) -> Option<u32> {
        self.last
    }

    /// The full counter a frame with low bits `low` stands for: the next
    /// value above the last accepted one with these low 8 bits, or `low`
    /// itself before the first. `None` when that is no newer value (a repeat
    /// of the last accepted) or would wrap past 2^32.
    pub fn candidate(&self, low: u8) -> Option<u32> {
        match self.last {
            None => Some(u32::from(low)),
            Some(last) => {
                let step = u32::from(low.wrapping_sub(last as u8));
                if step == 0 { None } else { last.checked_add(step) }
            }
        }
    }

    /// Marks `counter` accepted (call after the MAC checked out with it).
    /// Refuses a value that is not newer or is out of the window.
    pub fn accept(&mut self, counter: u32) -> Result<(), AuthError> {
        if let Some(last) = self.last
            && !(counter > last && counter - last <= Self::WINDOW)
        {
            return Err(AuthError::Freshness);
        }
        self.last = Some(counter);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::{format, string::ToString, vec::Vec};

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    /// RFC 4493 section 4, the four examples with K = 2b7e1516...
    #[test]
    fn rfc4493_aes_cmac_test_vectors() {
        let key = Key::from_hex("2b7e151628aed2a6abf7158809cf4f3c").unwrap();
        let a = Authenticator::new(&key);
        let m = hex(concat!(
            "6bc1bee22e409f96e93d7e117393172a",
            "ae2d8a571e03ac9c9eb76fac45af8e51",
            "30c81c46a35ce411e5fbc1191a0a52ef",
            "f69f2445df4f9b17ad2b417be66c3710"
        ));
        assert_eq!(a.cmac(&[]).to_vec(), hex("bb1d6929e95937287fa37d129b756746"));
        assert_eq!(a.cmac(&m[..16]).to_vec(), hex("070a16b46b4d4144f79bdd9dd04a287c"));
        assert_eq!(a.cmac(&m[..40]).to_vec(), hex("dfa66747de9ae63030ca32611497c827"));
        assert_eq!(a.cmac(&m).to_vec(), hex("51f0bebf7e3b9d92fc49741779363cfe"));
    }

    #[test]
    fn the_mac_fields_are_byte_aligned_and_at_least_24_bits() {
        for f in [TORQUE_CMD, CONTROLLER_CMD] {
            assert!(f.len >= 3 && f.offset >= 1 && f.offset + f.len <= f.dlc, "{f:?}");
        }
        assert_eq!(messages::TorqueCmd::MAC.start_bit % 8, 0);
        assert_eq!(messages::TorqueCmd::MAC.len, 24);
        assert_eq!(messages::ControllerCmd::MAC.start_bit % 8, 0);
        assert_eq!(messages::ControllerCmd::MAC.len, 32);
    }

    #[test]
    fn key_text_must_be_32_hex_digits() {
        assert!(Key::from_hex("000102030405060708090a0b0c0d0e0f\n").is_ok());
        assert!(Key::from_hex("000102030405060708090A0B0C0D0E0F\r\n").is_ok());
        assert_eq!(Key::from_hex("0001").unwrap_err(), KeyFormatError::Length(4));
        assert_eq!(
            Key::from_hex("000102030405060708090a0b0c0d0e0g").unwrap_err(),
            KeyFormatError::NotHex(31)
        );
        assert_eq!(format!("{:?}", Key::from_bytes([7; 16])), "Key(..)");
    }

    #[cfg(all(unix, feature = "std"))]
    #[test]
    fn a_key_file_readable_by_others_is_refused_naming_chmod_600() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("srx-secoc-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("k.hex");
        std::fs::write(&p, "2b7e151628aed2a6abf7158809cf4f3c\n").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = Key::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("chmod 600") && e.contains("k.hex") && e.contains("644"),
            "{e}"
        );
        assert!(!e.contains("2b7e"), "the key leaked: {e}");
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert!(Key::load(&p).is_ok());
        std::fs::write(&p, "not a key at all, no no no no no\n").unwrap();
        let e = Key::load(&p).unwrap_err().to_string();
        assert!(e.contains("hex digit") && !e.contains("no no"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(all(unix, feature = "std"))]
    #[test]
    fn a_key_path_that_is_a_fifo_a_device_or_a_directory_is_refused_at_once_naming_what_it_is() {
        let dir = std::env::temp_dir().join(format!("srx-secoc-fifo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("k.fifo");
        let made = std::process::Command::new("mkfifo")
            .args(["-m", "600"])
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        // Reading a FIFO nobody writes blocks forever; the check must come before the open.
        let e = Key::load(&fifo).unwrap_err().to_string();
        assert!(e.contains("k.fifo") && e.contains("a FIFO"), "{e}");
        let e = Key::load(Path::new("/dev/null")).unwrap_err().to_string();
        assert!(e.contains("/dev/null") && e.contains("a character device"), "{e}");
        let e = Key::load(&dir).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(all(unix, feature = "std"))]
    #[test]
    fn a_key_of_one_repeated_byte_is_refused_as_weak_without_quoting_it() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("srx-secoc-weak-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("k.hex");
        for weak in [
            "00000000000000000000000000000000\n",
            "ffffffffffffffffffffffffffffffff",
            "5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a",
        ] {
            std::fs::write(&p, weak).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
            let e = Key::load(&p).unwrap_err().to_string();
            assert!(
                e.contains("k.hex") && e.contains("guess") && !e.contains(&weak[..8]),
                "{e}"
            );
            assert_eq!(e.lines().count(), 1, "{e}");
        }
        std::fs::write(&p, "5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5b").unwrap();
        assert!(Key::load(&p).is_ok(), "one differing byte is not a repeated byte");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn counter_window_takes_only_newer_values_within_255() {
        let mut w = CounterWindow::new();
        assert_eq!(w.candidate(0), Some(0));
        w.accept(0).unwrap();
        assert_eq!(w.candidate(0), None, "a repeat is stale");
        assert_eq!(w.candidate(1), Some(1));
        w.accept(1).unwrap();
        assert_eq!(w.candidate(0), Some(256), "wraps the low byte forward");
        assert_eq!(w.accept(1), Err(AuthError::Freshness));
        assert_eq!(w.accept(300), Err(AuthError::Freshness), "out of the window");
        w.accept(256).unwrap();
        assert_eq!(w.last(), Some(256));
    }

    fn signed(a: &Authenticator, f: &MacField, payload: &[u8], fresh: u32) -> Vec<u8> {
        let mut p = payload.to_vec();
        a.sign(f, &mut p, fresh).unwrap();
        p
    }

    proptest! {
        /// Any one bit flipped in the payload outside Crc (the MAC bytes
        /// included), in the freshness value or in the id is rejected.
        #[test]
        fn any_bit_flip_in_id_payload_or_freshness_is_rejected(
            key in any::<[u8; 16]>(),
            payload in proptest::collection::vec(any::<u8>(), 8),
            fresh in any::<u32>(),
            bit in 0usize..64,
            fbit in 0u32..32,
            idbit in 0u32..11,
        ) {
            let a = Authenticator::new(&Key::from_bytes(key));
            for f in [TORQUE_CMD, CONTROLLER_CMD] {
                let p = signed(&a, &f, &payload[..f.dlc], fresh);
                prop_assert!(a.verify(&f, &p, fresh).is_ok());
                let b = 8 + bit % (8 * (f.dlc - 1));
                let mut q = p.clone();
                q[b / 8] ^= 1 << (b % 8);
                prop_assert_eq!(a.verify(&f, &q, fresh), Err(AuthError::Mac));
                prop_assert_eq!(a.verify(&f, &p, fresh ^ (1 << fbit)), Err(AuthError::Mac));
                let other = MacField { id: f.id ^ (1 << idbit), ..f };
                prop_assert_eq!(a.verify(&other, &p, fresh), Err(AuthError::Mac));
            }
        }

        /// A TorqueCmd captured in cycle j and replayed in a later cycle k
        /// fails the MAC; a ControllerCmd replayed after its counter was
        /// accepted is stale.
        #[test]
        fn a_replayed_frame_is_rejected(
            key in any::<[u8; 16]>(),
            payload in proptest::collection::vec(any::<u8>(), 8),
            j in any::<u32>(),
            later in 1u32..10_000,
            counter in 0u32..200,
        ) {
            let a = Authenticator::new(&Key::from_bytes(key));
            let k = j.wrapping_add(later);
            let p = signed(&a, &TORQUE_CMD, &payload, j);
            prop_assert_eq!(a.verify(&TORQUE_CMD, &p, k), Err(AuthError::Mac));

            let mut w = CounterWindow::new();
            let mut c = payload.clone();
            c[2] = counter as u8; // Sequence = counter mod 256
            let c = signed(&a, &CONTROLLER_CMD, &c, counter);
            let fresh = w.candidate(c[2]).unwrap();
            prop_assert!(a.verify(&CONTROLLER_CMD, &c, fresh).is_ok());
            w.accept(fresh).unwrap();
            prop_assert_eq!(w.candidate(c[2]), None);
        }

        /// A different key never verifies (a node without the key).
        #[test]
        fn another_key_does_not_verify(k1 in any::<[u8; 16]>(), k2 in any::<[u8; 16]>(), payload in proptest::collection::vec(any::<u8>(), 8), fresh in any::<u32>()) {
            prop_assume!(k1 != k2);
            let a = Authenticator::new(&Key::from_bytes(k1));
            let b = Authenticator::new(&Key::from_bytes(k2));
            let p = signed(&a, &TORQUE_CMD, &payload, fresh);
            // 2^-24 chance of a collision per case: fine for 256 cases.
            prop_assert_eq!(b.verify(&TORQUE_CMD, &p, fresh), Err(AuthError::Mac));
        }
    }
}
