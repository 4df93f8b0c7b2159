//! Worst-case bus load of a DBC's cyclic traffic, computed the way can-utils'
//! `canbusload` does by default.
//!
//! `canbusload` counts, for every received frame, `can_frame_length(frame,
//! CFL_WORSTCASE, mtu)` bits (can-utils `canframelen.c`; `CFL_WORSTCASE` is its
//! default mode, `-i` ignores stuffing, `-e` counts stuff bits exactly). For a
//! classic CAN frame with `n` data bytes that is
//!
//! ```text
//! SFF (11-bit id): 55 + 10 n  =  (34 + 8n - 1)/4  +  34 + 8n  +  13
//! EFF (29-bit id): 80 + 10 n  =  (54 + 8n - 1)/4  +  54 + 8n  +  13
//! ```
//!
//! i.e. the bits covered by stuffing (SOF, arbitration, control, data, CRC:
//! 34 + 8n for SFF, 54 + 8n for EFF), plus worst-case stuff bits over them
//! (one per four after the first, Davis et al., "Controller Area Network (CAN)
//! schedulability analysis: refuted, revisited and revised", Real-Time Systems
//! 35, 2007), plus 13 unstuffed bits (CRC delimiter, ACK slot, ACK delimiter,
//! 7 EOF bits, 3 bits of inter-frame space). Without stuffing (`-i`) it is
//! 47 + 8n (SFF) / 67 + 8n (EFF). Older can-utils releases used Tindell's
//! (269 + 48n)/5 (SFF) and (389 + 48n)/5 (EFF) for the same mode; that is a
//! few percent lower and is available as [`Stuffing::Tindell`].
//! `canbusload` then prints `bits * 100 / bitrate` per second.
//!
//! Here the same per-frame bits are multiplied by each message's frame rate:
//! `1000 / GenMsgCycleTime` frames/s, or a rate given for the control-cycle
//! messages (see [`bus_load`]). Event messages (no cycle time) count zero.

use crate::load::Database;

/// How stuff bits are counted (canbusload's modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Stuffing {
    /// `CFL_WORSTCASE`, canbusload's default: 55 + 10n / 80 + 10n.
    #[default]
    WorstCase,
    /// `CFL_NO_BITSTUFFING` (`canbusload -i`): 47 + 8n / 67 + 8n.
    None,
    /// Tindell's estimate of older can-utils: (269 + 48n)/5 / (389 + 48n)/5.
    Tindell,
}

/// Bits one classic CAN data frame with `len` data bytes occupies on the wire,
/// including the inter-frame space, as can-utils' `can_frame_length` counts them.
pub fn frame_bits(len: usize, extended: bool, stuffing: Stuffing) -> u32 {
    let n = len.min(8) as u32;
    match (stuffing, extended) {
        (Stuffing::WorstCase, false) => 55 + 10 * n,
        (Stuffing::WorstCase, true) => 80 + 10 * n,
        (Stuffing::None, false) => 47 + 8 * n,
        (Stuffing::None, true) => 67 + 8 * n,
        (Stuffing::Tindell, false) => (269 + 48 * n) / 5,
        (Stuffing::Tindell, true) => (389 + 48 * n) / 5,
    }
}

/// The load one message puts on the bus.
#[derive(Clone, Debug, PartialEq)]
pub struct MessageLoad {
    /// CAN id.
    pub id: u32,
    /// Message name.
    pub name: String,
    /// Data bytes.
    pub dlc: usize,
    /// Bits per frame on the wire (see [`frame_bits`]).
    pub bits_per_frame: u32,
    /// Frames per second (0 for event messages).
    pub frames_per_s: f64,
    /// Where the rate came from.
    pub rate_from: RateSource,
    /// Share of the bit rate, percent.
    pub load_percent: f64,
}

/// Where a message's frame rate comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RateSource {
    /// `GenMsgCycleTime` of the DBC.
    CycleTime,
    /// The rate given for the control cycle.
    Given,
    /// No cycle time: an event message, counted as zero.
    Event,
}

/// The load of a whole database.
#[derive(Clone, Debug, PartialEq)]
pub struct BusLoad {
    /// Bit rate, bit/s.
    pub bitrate: u32,
    /// Per message, in DBC order.
    pub messages: Vec<MessageLoad>,
    /// Sum of all messages, bit/s.
    pub total_bits_per_s: f64,
    /// Sum of all messages, percent of the bit rate.
    pub total_percent: f64,
}

/// A bus-load question that has no answer.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BusLoadError {
    /// Bit rate zero.
    #[error("bit rate must be more than 0 bit/s")]
    ZeroBitrate,
    /// A given rate that is not a positive number up to [`MAX_RATE_HZ`].
    #[error("rate {0:?} Hz is not a positive number up to {MAX_RATE_HZ} Hz")]
    BadRate(f64),
    /// The DBC defines no message.
    #[error("the DBC defines no message: there is no load to compute")]
    NoMessages,
    /// A CAN FD message: these formulas count classic CAN frames only.
    #[error(
        "message {name} (0x{id:X}) has {size} data bytes, a CAN FD frame: the load here counts classic CAN frames (at most 8 bytes) only"
    )]
    CanFd {
        /// The message's name.
        name: String,
        /// Its id.
        id: u32,
        /// Its payload length \[bytes\].
        size: usize,
    },
}

/// The largest `rate_hz` [`bus_load`] takes \[Hz\]: no bus carries more frames
/// than a 1 Mbit/s bus of the shortest frames (47 bits: ~21,000 frames/s).
pub const MAX_RATE_HZ: f64 = 100_000.0;

/// The worst-case load of `db`'s cyclic messages at `bitrate`.
///
/// Without `rate_hz`, every message runs at `1000 / GenMsgCycleTime` frames/s.
/// With `rate_hz`, the control-cycle messages (those with the shortest cycle
/// time in the DBC: Sync, TorqueCmd and the sensor frames of srx4ch) run at
/// `rate_hz` instead, and slower messages (EcuStatus, 100 ms) keep their own
/// rate: the question answered is "can the control loop run at this rate".
pub fn bus_load(
    db: &Database,
    bitrate: u32,
    rate_hz: Option<f64>,
    stuffing: Stuffing,
) -> Result<BusLoad, BusLoadError> {
    if bitrate == 0 {
        return Err(BusLoadError::ZeroBitrate);
    }
    if let Some(r) = rate_hz
        && !(r.is_finite() && r > 0.0 && r <= MAX_RATE_HZ)
    {
        return Err(BusLoadError::BadRate(r));
    }
    if db.messages().is_empty() {
        return Err(BusLoadError::NoMessages);
    }
    if let Some(m) = db.messages().iter().find(|m| m.size > 8) {
        return Err(BusLoadError::CanFd {
            name: m.name.clone(),
            id: m.id,
            size: m.size,
        });
    }
    let fastest = db.messages().iter().filter_map(|m| m.cycle_time_ms).min();
    let mut messages = Vec::with_capacity(db.messages().len());
    let mut total = 0.0;
    for m in db.messages() {
        let bits = frame_bits(m.size, m.extended, stuffing);
        let (fps, rate_from) = match (m.cycle_time_ms, rate_hz) {
            (None, _) => (0.0, RateSource::Event),
            (Some(c), Some(r)) if Some(c) == fastest => (r, RateSource::Given),
            (Some(c), _) => (1000.0 / c as f64, RateSource::CycleTime),
        };
        let bps = bits as f64 * fps;
        total += bps;
        messages.push(MessageLoad {
            id: m.id,
            name: m.name.clone(),
            dlc: m.size,
            bits_per_frame: bits,
            frames_per_s: fps,
            rate_from,
            load_percent: bps * 100.0 / bitrate as f64,
        });
    }
    Ok(BusLoad {
        bitrate,
        messages,
        total_bits_per_s: total,
        total_percent: total * 100.0 / bitrate as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn db() -> Database {
        Database::parse(srx_protocol::SRX4CH_DBC).unwrap()
    }

    #[test]
    fn canframelen_worst_case_values() {
        assert_eq!(frame_bits(0, false, Stuffing::WorstCase), 55);
        assert_eq!(frame_bits(8, false, Stuffing::WorstCase), 135);
        assert_eq!(frame_bits(8, true, Stuffing::WorstCase), 160);
        assert_eq!(frame_bits(8, false, Stuffing::None), 111);
        assert_eq!(frame_bits(8, false, Stuffing::Tindell), 130);
    }

    /// Issue #15's budget: at most 40 % of 1 Mbit/s at 500 Hz, 75 % at 1 kHz,
    /// worst case as canbusload counts, with TorqueCmd carrying its MAC.
    #[test]
    fn protocol_fits_the_budget_40_percent_at_500_hz_and_75_percent_at_1_khz() {
        let l = bus_load(&db(), 1_000_000, None, Stuffing::WorstCase).unwrap();
        assert!(
            l.total_percent <= 40.0,
            "{:.2} % at the DBC's 2 ms cycle",
            l.total_percent
        );
        let l = bus_load(&db(), 1_000_000, Some(500.0), Stuffing::WorstCase).unwrap();
        assert!(l.total_percent <= 40.0, "{:.2} % at 500 Hz", l.total_percent);
        // Sync 95 + 3 x 135 (8-byte TorqueCmd with its MAC, JointState and
        // JointVelocity with the torque echo) + 115 (ForceSensor) + 125
        // (PsdCamera) bits per cycle, plus EcuStatus 135 bits x 10/s.
        assert!((l.total_bits_per_s - (740.0 * 500.0 + 1350.0)).abs() < 1e-6);
        let l = bus_load(&db(), 1_000_000, Some(1000.0), Stuffing::WorstCase).unwrap();
        assert!(l.total_percent <= 75.0, "{:.2} % at 1 kHz", l.total_percent);
        let ecu = l.messages.iter().find(|m| m.name == "EcuStatus").unwrap();
        assert_eq!(ecu.frames_per_s, 10.0);
        let cmd = l.messages.iter().find(|m| m.name == "ControllerCmd").unwrap();
        assert_eq!(cmd.rate_from, RateSource::Event);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(bus_load(&db(), 0, None, Stuffing::WorstCase).is_err());
        assert!(bus_load(&db(), 1_000_000, Some(-1.0), Stuffing::WorstCase).is_err());
        assert!(bus_load(&db(), 1_000_000, Some(f64::NAN), Stuffing::WorstCase).is_err());
    }
}
