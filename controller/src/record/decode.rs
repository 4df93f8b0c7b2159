//! [`DbcDecoder`]: raw frames decoded with the run-time DBC decoder
//! ([`srx_driver::dbc`]) on the recorder's thread, written to
//! `/can/decoded/<Message>` in the driver's decoded layout
//! ([`srx_driver::log::decoded`]): the topics, schemas and JSON objects
//! `srxcan convert` writes for the same frames.

use std::io::{Seek, Write};

use srx_driver::dbc::{Database, DbcError, Lookup};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::decoded::DecodedChannels;
use srx_driver::log::mcap::{McapError, McapWriter};

/// Decodes every frame the DBC defines; frames of unknown ids, with a length
/// the DBC does not give, or that are not data frames stay raw only.
#[derive(Debug)]
pub struct DbcDecoder {
    db: Database,
    channels: DecodedChannels,
}

impl DbcDecoder {
    /// With the protocol this crate was built with (`dbc/srx4ch.dbc`).
    pub fn srx4ch() -> Result<Self, DbcError> {
        Database::parse(srx_driver::SRX4CH_DBC).map(Self::new)
    }

    /// With any DBC.
    pub fn new(db: Database) -> Self {
        let channels = DecodedChannels::new(&db);
        DbcDecoder { db, channels }
    }

    /// Writes `frame`, seen at `t` on `iface`, decoded to its channel of `w`
    /// (added the first time its message appears). `Ok(false)`: a frame the
    /// DBC does not decode, nothing written.
    pub fn write<W: Write + Seek>(
        &mut self,
        w: &mut McapWriter<W>,
        t: Timestamp,
        iface: &str,
        frame: &Frame,
    ) -> Result<bool, McapError> {
        let Ok(Lookup::Known(d)) = self.db.decode(frame) else {
            return Ok(false);
        };
        self.channels.write(w, t, iface, &d).map(|()| true)
    }
}
