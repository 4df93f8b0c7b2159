//! Vector BLF (binary logging format): a streaming reader and a writer of
//! the CAN objects in it.
//!
//! A BLF file is a file header (signature `LOGG`, 144 bytes as written by
//! Vector's tools and python-can) followed by objects, each starting with the
//! signature `LOBJ`. Almost all are `LOG_CONTAINER` objects (type 10) whose
//! payload, zlib-compressed or stored, is a stream of further objects; an
//! inner object may start in one container and end in the next. No
//! specification is published; the layout here follows python-can's
//! `can/io/blf.py` and Toby Lorenz' `vector_blf` library, which it cites.
//!
//! # Reading
//!
//! [`BlfReader`] yields the CAN objects as [`BlfFrame`]s and skips every
//! other object type:
//!
//! | object | type | becomes |
//! |---|---|---|
//! | `CAN_MESSAGE`, `CAN_MESSAGE2` | 1, 86 | classic data or remote frame (a DLC 9..=15 is kept as [`Frame::len8_dlc`]) |
//! | `CAN_ERROR_EXT` | 73 | an error frame whose class bits are the object's id field, as python-can maps it |
//! | `CAN_FD_MESSAGE`, `CAN_FD_MESSAGE_64` | 100, 101 | an FD frame (BRS, ESI kept), or a classic frame when the EDL bit is clear |
//!
//! The id's bit 31 marks a 29-bit id; the direction flag (Tx) becomes
//! [`FrameDir::Tx`], its absence [`FrameDir::Rx`]. The object's channel
//! (1-based) is [`BlfFrame::channel`]; the [one log reader](crate::read)
//! names channel `c` interface `can{c-1}` ([`channel_iface`]), the name
//! python-can gives the same frame when it converts a BLF to a candump log.
//!
//! Times: the file header's measurement start (a Windows `SYSTEMTIME`, read
//! as UTC, to the millisecond) plus the object's timestamp, in units of
//! 10 µs when the object's flags are exactly 1 and of 1 ns otherwise (as
//! python-can reads them). A file whose start time is zero or not a valid
//! date after 1970 gives times relative to the measurement start.
//!
//! Memory is constant whatever the file says: one 256 KiB buffer of
//! decompressed data, filled from the current container as parsing needs it
//! (a container is never held whole, so its size fields allocate nothing).
//! Sizes are still capped, to catch damage early: a container object may be
//! at most [`MAX_CONTAINER`] bytes, a container's data
//! [`MAX_UNCOMPRESSED`], any inner object [`MAX_OBJECT`] and a CAN object
//! [`MAX_CAN_OBJECT`]. Every error names the byte offset: the file offset
//! for the file header and the top-level objects, the container's file
//! offset and the offset in its decompressed data for an inner object.
//!
//! In lenient mode damage is skipped and counted ([`BlfReader::skipped`]):
//! a CAN object whose fields make no frame is dropped; after a damaged
//! inner object reading resumes at the next `LOBJ` signature in the
//! decompressed stream; a container whose zlib data is damaged, or a top-level object
//! without its signature, is skipped by scanning the file for the next
//! `LOBJ`. A file that ends inside an object (a crashed recording) is not an
//! error in lenient mode: every object before the tear is read and
//! [`BlfReader::end`] says where it stopped. In strict mode (the default)
//! the first damage is an error, and a truncated file an error after the last
//! complete object's frame. Frames are given as their container is
//! decompressed, so those before a damaged spot in a container (or a wrong
//! zlib checksum at its end) have been given when the damage is found.
//!
//! # The modules
//!
//! `object` has the object layout (header, log container, CAN object types
//! and flags) and parses a CAN object into a frame; `reader` streams the
//! containers and their objects; `writer` writes them; `systemtime` converts
//! the header's start and stop times (through `crate::civil_time`);
//! `channel` maps channels to interface names. The little-endian fields are
//! read with the crate's bounds-checked `le_bytes`.
//!
//! # Writing
//!
//! [`BlfWriter`] writes what python-can's `BLFWriter` writes: a 144-byte
//! header (rewritten at the end with the sizes, the object count and the
//! start and stop times), and zlib-compressed containers of 128 KiB of
//! objects each (the last one shorter), objects spanning containers.
//! Classic frames become `CAN_MESSAGE`, FD frames `CAN_FD_MESSAGE`, error
//! frames `CAN_ERROR_EXT` (class bits in the id field), every object with a
//! nanosecond timestamp relative to the first frame's time truncated to the
//! millisecond (the header's start time). Interfaces become channels by
//! [`iface_channel`]: a name ending in a number `N` (`can0`, `vcan1`) is
//! channel `N + 1`, any other name the first channel no numbered name took.
//!
//! ```
//! use srx_protocol::frame::{Frame, Timestamp};
//! use srx_log::blf::{BlfReader, BlfWriter};
//! use srx_log::mcap::FrameDir;
//! let t = Timestamp(1_765_000_000_123_456_000);
//! let mut w = BlfWriter::new(std::io::Cursor::new(Vec::new()))?;
//! w.write(t, "can1", &Frame::new(0x123, &[1, 2, 3])?, Some(FrameDir::Tx))?;
//! let (file, _) = w.finish()?;
//! let mut r = BlfReader::new(std::io::Cursor::new(file.into_inner()), false)?;
//! let f = r.next_frame().expect("one frame")?;
//! assert_eq!((f.t, f.channel, f.frame.id, f.dir), (t, 2, 0x123, FrameDir::Tx));
//! assert!(r.next_frame().is_none());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`Frame::len8_dlc`]: srx_protocol::frame::Frame::len8_dlc
//! [`FrameDir::Tx`]: crate::mcap::FrameDir::Tx
//! [`FrameDir::Rx`]: crate::mcap::FrameDir::Rx

mod channel;
mod object;
mod reader;
mod systemtime;
#[cfg(test)]
mod tests;
mod writer;

pub use channel::{channel_iface, iface_channel};
pub use object::{BLF_MAGIC, CONTAINER_LEN, MAX_CAN_OBJECT, MAX_CONTAINER, MAX_OBJECT, MAX_UNCOMPRESSED};
pub use reader::{BlfError, BlfFrame, BlfReader, ReadEnd};
pub use writer::{BlfStats, BlfWriteError, BlfWriter};
