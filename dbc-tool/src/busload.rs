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
//! A CAN FD frame (Linux `include/linux/can/length.h`, which can-utils'
//! CAN FD count follows) has 22 (SFF) / 41 (EFF) header bits, `8n` data bits,
//! stuff bits over both (worst case one per four after the first), a CRC
//! field of 28 bits (CRC-17, up to 16 bytes) or 33 (CRC-21, 20..64 bytes)
//! with its fixed stuff bits, 9 footer bits and 3 of intermission:
//!
//! ```text
//! SFF: stuffed(22 + 8n) + 28 | 33 + 12     EFF: stuffed(41 + 8n) + 28 | 33 + 12
//! ```
//!
//! With the bit rate switch, ESI, DLC, data and CRC field (and their share
//! of the stuff bits) run at the data bitrate; SOF through BRS (17 / 36
//! bits and their stuff bits) and ACK, EOF, intermission at the nominal one
//! ([`fd_frame_bits`]). Without a data bitrate, or without BRS, every bit
//! runs at the nominal bitrate. Tindell's estimate is for classic frames:
//! FD frames are then counted worst case.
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

/// Bits of one CAN FD frame: those at the nominal (arbitration) bitrate and
/// those at the data bitrate when the bit rate switch is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FdBits {
    /// SOF through BRS, ACK, EOF and intermission, with their stuff bits.
    pub nominal: u32,
    /// ESI, DLC, data and CRC field, with their stuff bits.
    pub data: u32,
}

/// Bits one CAN FD data frame with `len` data bytes occupies, split by
/// bitrate phase (see the [module docs](self)); `len` counts as the FD
/// length that holds it.
pub fn fd_frame_bits(len: usize, extended: bool, stuffing: Stuffing) -> FdBits {
    let n = srx_protocol::frame::fd_padded_len(len).unwrap_or(64) as u32;
    // Header bits at the nominal rate (SOF .. BRS) and all of it (.. DLC).
    let (nominal_head, head) = if extended { (36, 41) } else { (17, 22) };
    let crc_field = if n <= 16 { 28 } else { 33 };
    let stuffed = |bits: u32| match stuffing {
        Stuffing::None => 0,
        Stuffing::WorstCase | Stuffing::Tindell => (bits - 1) / 4,
    };
    let total_stuff = stuffed(head + 8 * n);
    let nominal_stuff = stuffed(nominal_head);
    // Footer (ACK slot, ACK delimiter, 7 EOF) and 3 bits of intermission.
    let tail = 9 + 3;
    FdBits {
        nominal: nominal_head + nominal_stuff + tail,
        data: head - nominal_head + 8 * n + (total_stuff - nominal_stuff) + crc_field,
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
    /// Bits per frame on the wire (see [`frame_bits`], [`fd_frame_bits`]).
    pub bits_per_frame: u32,
    /// Of those, the bits at the data bitrate (an FD message with BRS on a
    /// bus with a data bitrate; 0 otherwise).
    pub data_bits_per_frame: u32,
    /// A CAN FD message.
    pub fd: bool,
    /// Frames per second (0 for event messages).
    pub frames_per_s: f64,
    /// Where the rate came from.
    pub rate_from: RateSource,
    /// Share of the bus's time, percent (its bits at their bitrates).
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
    /// Bit rate, bit/s (CAN FD's nominal, arbitration bitrate).
    pub bitrate: u32,
    /// CAN FD data bitrate, bit/s, if given.
    pub data_bitrate: Option<u32>,
    /// Per message, in DBC order.
    pub messages: Vec<MessageLoad>,
    /// Sum of all messages, bit/s.
    pub total_bits_per_s: f64,
    /// Sum of all messages, percent of the bus's time.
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
    /// A data bitrate below the nominal one.
    #[error(
        "data bitrate {data} bit/s is below the nominal bitrate {nominal} bit/s: CAN FD switches to a faster rate, not a slower one"
    )]
    SlowDataBitrate {
        /// The nominal bitrate, bit/s.
        nominal: u32,
        /// The data bitrate given, bit/s.
        data: u32,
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
    bus_load_fd(db, bitrate, None, rate_hz, stuffing)
}

/// [`bus_load`] on a CAN FD bus whose data phase runs at `data_bitrate`
/// (`None`: every bit at `bitrate`); classic messages are unchanged by it.
pub fn bus_load_fd(
    db: &Database,
    bitrate: u32,
    data_bitrate: Option<u32>,
    rate_hz: Option<f64>,
    stuffing: Stuffing,
) -> Result<BusLoad, BusLoadError> {
    if bitrate == 0 || data_bitrate == Some(0) {
        return Err(BusLoadError::ZeroBitrate);
    }
    if let Some(d) = data_bitrate
        && d < bitrate
    {
        return Err(BusLoadError::SlowDataBitrate {
            nominal: bitrate,
            data: d,
        });
    }
    if let Some(r) = rate_hz
        && !(r.is_finite() && r > 0.0 && r <= MAX_RATE_HZ)
    {
        return Err(BusLoadError::BadRate(r));
    }
    if db.messages().is_empty() {
        return Err(BusLoadError::NoMessages);
    }
    let fastest = db.messages().iter().filter_map(|m| m.cycle_time_ms).min();
    let mut messages = Vec::with_capacity(db.messages().len());
    let mut total = 0.0;
    let mut total_percent = 0.0;
    for m in db.messages() {
        let (nominal, data) = if m.fd {
            let b = fd_frame_bits(m.size, m.extended, stuffing);
            match data_bitrate {
                Some(_) if m.brs => (b.nominal, b.data),
                _ => (b.nominal + b.data, 0),
            }
        } else {
            (frame_bits(m.size, m.extended, stuffing), 0)
        };
        let bits = nominal + data;
        // Seconds of bus time per frame.
        let secs = nominal as f64 / bitrate as f64 + data_bitrate.map_or(0.0, |d| data as f64 / d as f64);
        let (fps, rate_from) = match (m.cycle_time_ms, rate_hz) {
            (None, _) => (0.0, RateSource::Event),
            (Some(c), Some(r)) if Some(c) == fastest => (r, RateSource::Given),
            (Some(c), _) => (1000.0 / c as f64, RateSource::CycleTime),
        };
        total += bits as f64 * fps;
        let share = secs * fps * 100.0;
        total_percent += share;
        messages.push(MessageLoad {
            id: m.id,
            name: m.name.clone(),
            dlc: m.size,
            bits_per_frame: bits,
            data_bits_per_frame: data,
            fd: m.fd,
            frames_per_s: fps,
            rate_from,
            load_percent: share,
        });
    }
    Ok(BusLoad {
        bitrate,
        data_bitrate,
        messages,
        total_bits_per_s: total,
        total_percent,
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

    /// Linux's `can_frame_bits` (include/linux/can/length.h) for CAN FD, worst
    /// case and without stuffing: 0, 8, 12 (CRC-17), 20 and 64 bytes (CRC-21).
    #[test]
    fn fd_frame_bits_are_linux_can_frame_bits() {
        let total = |n, ext, st| {
            let b = fd_frame_bits(n, ext, st);
            b.nominal + b.data
        };
        // stuffed(22 + 8n) + 28 | 33 + 12.
        assert_eq!(total(0, false, Stuffing::WorstCase), 22 + 5 + 28 + 12);
        assert_eq!(total(8, false, Stuffing::WorstCase), 86 + 21 + 28 + 12);
        assert_eq!(total(12, false, Stuffing::WorstCase), 118 + 29 + 28 + 12);
        assert_eq!(total(20, false, Stuffing::WorstCase), 182 + 45 + 33 + 12);
        assert_eq!(total(64, false, Stuffing::WorstCase), 534 + 133 + 33 + 12);
        assert_eq!(total(64, true, Stuffing::WorstCase), 553 + 138 + 33 + 12);
        assert_eq!(total(64, false, Stuffing::None), 534 + 33 + 12);
        // A length between FD lengths counts as the next one.
        assert_eq!(total(10, false, Stuffing::None), total(12, false, Stuffing::None));
        // The nominal phase: SOF..BRS (17 bits, 4 stuff bits), ACK..intermission (12).
        assert_eq!(fd_frame_bits(64, false, Stuffing::WorstCase).nominal, 17 + 4 + 12);
        assert_eq!(fd_frame_bits(64, true, Stuffing::None).nominal, 36 + 12);
    }

    /// A data bitrate shortens only the data phase of FD messages with BRS;
    /// without one (or on classic messages) nothing changes.
    #[test]
    fn a_data_bitrate_shortens_the_data_phase_of_brs_messages() {
        let text = "VERSION \"\"\n\nBS_:\n\nBU_: ECU\n\n\
                    BO_ 16 Fd: 64 ECU\n SG_ A : 0|8@1+ (1,0) [0|0] \"\" ECU\n\n\
                    BO_ 17 Classic: 8 ECU\n SG_ A : 0|8@1+ (1,0) [0|0] \"\" ECU\n\n\
                    BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n\
                    BA_ \"GenMsgCycleTime\" BO_ 16 1;\nBA_ \"GenMsgCycleTime\" BO_ 17 1;\n";
        let db = Database::parse(text).unwrap();
        let slow = bus_load_fd(&db, 1_000_000, None, None, Stuffing::WorstCase).unwrap();
        let fast = bus_load_fd(&db, 1_000_000, Some(5_000_000), None, Stuffing::WorstCase).unwrap();
        let (fd, classic) = (&fast.messages[0], &fast.messages[1]);
        let b = fd_frame_bits(64, false, Stuffing::WorstCase);
        // 1000 frames/s: nominal bits at 1 Mbit/s, data bits at 5 Mbit/s.
        let expected = (b.nominal as f64 / 1e6 + b.data as f64 / 5e6) * 1000.0 * 100.0;
        assert!(
            (fd.load_percent - expected).abs() < 1e-9,
            "{} vs {expected}",
            fd.load_percent
        );
        assert_eq!(
            (fd.data_bits_per_frame, fd.bits_per_frame),
            (b.data, b.nominal + b.data)
        );
        assert_eq!(
            slow.messages[0].load_percent,
            (b.nominal + b.data) as f64 * 1000.0 * 100.0 / 1e6
        );
        assert_eq!(classic.load_percent, slow.messages[1].load_percent);
        assert_eq!(classic.load_percent, 135.0 * 1000.0 * 100.0 / 1e6);
        assert!(fast.total_percent < slow.total_percent);
        assert!(matches!(
            bus_load_fd(&db, 1_000_000, Some(500_000), None, Stuffing::WorstCase),
            Err(BusLoadError::SlowDataBitrate { .. })
        ));
        // BRS off: the data bitrate does not apply.
        let no_brs = format!("{text}BA_DEF_ BO_ \"CANFD_BRS\" ENUM \"0\",\"1\";\nBA_ \"CANFD_BRS\" BO_ 16 0;\n");
        let db = Database::parse(&no_brs).unwrap();
        let l = bus_load_fd(&db, 1_000_000, Some(5_000_000), None, Stuffing::WorstCase).unwrap();
        assert_eq!(l.messages[0].load_percent, slow.messages[0].load_percent);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(bus_load(&db(), 0, None, Stuffing::WorstCase).is_err());
        assert!(bus_load(&db(), 1_000_000, Some(-1.0), Stuffing::WorstCase).is_err());
        assert!(bus_load(&db(), 1_000_000, Some(f64::NAN), Stuffing::WorstCase).is_err());
    }
}
