//! Converting a bus log to an MCAP file that Foxglove opens and plots: every
//! frame on [`CAN_RAW_TOPIC`](crate::mcap::CAN_RAW_TOPIC), and every
//! frame the DBC knows decoded on `/can/decoded/<Message>`, in the layout of
//! [`crate::decoded`] (the controller's recorder writes the same).
//!
//! [`Converter`] streams: it holds one reused output buffer and adds a
//! channel the first time a message appears. The JSON number and string
//! writers it uses are [`crate::json`]'s (re-exported here).

use crate::decoded::DecodedChannels;
pub use crate::json::{push_6_digits, push_fixed, push_json_str, push_number, push_secs, push_signal, push_u64};
use crate::mcap::{McapError, McapStats, McapWriter};
use srx_dbc::{Database, FrameDecodeError, Lookup};
use srx_protocol::frame::{Frame, Timestamp};
use std::io::Seek;

/// What a conversion wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ConvertStats {
    /// Frames written to `/can/raw`.
    pub frames: u64,
    /// Frames also written decoded.
    pub decoded: u64,
    /// Frames of ids the DBC does not define.
    pub unknown: u64,
    /// Frames of known ids with the wrong length (raw only).
    pub wrong_length: u64,
    /// Remote and error frames (raw only).
    pub not_data: u64,
}

/// Writes frames raw and decoded to an MCAP writer.
pub struct Converter<'db, W: std::io::Write + Seek> {
    db: &'db Database,
    writer: McapWriter<W>,
    decoded: DecodedChannels,
    stats: ConvertStats,
}

impl<'db, W: std::io::Write + Seek> Converter<'db, W> {
    /// A converter decoding with `db` into `writer`.
    pub fn new(db: &'db Database, writer: McapWriter<W>) -> Self {
        Converter {
            db,
            writer,
            decoded: DecodedChannels::new(db),
            stats: ConvertStats::default(),
        }
    }

    /// Writes one frame.
    pub fn add(&mut self, t: Timestamp, iface: &str, frame: &Frame) -> Result<(), McapError> {
        self.add_with_dir(t, iface, frame, None)
    }

    /// Writes one frame with its direction on `/can/raw` (`None`: not known).
    pub fn add_with_dir(
        &mut self,
        t: Timestamp,
        iface: &str,
        frame: &Frame,
        dir: Option<crate::mcap::FrameDir>,
    ) -> Result<(), McapError> {
        self.writer.write_frame(t, frame, dir)?;
        self.stats.frames += 1;
        match self.db.decode(frame) {
            Ok(Lookup::Known(d)) => {
                self.decoded.write(&mut self.writer, t, iface, &d)?;
                self.stats.decoded += 1;
            }
            Ok(Lookup::Unknown) => self.stats.unknown += 1,
            Err(FrameDecodeError::WrongLength { .. }) => self.stats.wrong_length += 1,
            Err(FrameDecodeError::NotData { .. }) => self.stats.not_data += 1,
        }
        Ok(())
    }

    /// Counts so far.
    pub fn stats(&self) -> ConvertStats {
        self.stats
    }

    /// Finishes the MCAP file.
    pub fn finish(self) -> Result<(McapStats, ConvertStats), McapError> {
        let s = self.stats;
        Ok((self.writer.finish()?, s))
    }
}
