//! ASAM MDF 4 (MF4) bus logging: a streaming reader of the CAN frames in it.
//!
//! An MDF 4 file is a 64-byte identification block (`MDF     ` and the
//! version `4.xx`, or `UnFinMF ` for a file its writer did not finish) and
//! blocks that link to each other by file offset: the header block (`HD`,
//! at offset 64) links the data groups (`DG`), each data group its channel
//! groups (`CG`) and its data, each channel group its channels (`CN`). The
//! data of a data group is one stream of records, held in a data block
//! (`DT`), a zlib-compressed one (`DZ`, optionally transposed), or a list of
//! them (`DL`, under an `HL` for compressed lists). The layout here follows
//! the ASAM MDF 4.1 standard and its bus-logging association standard, as
//! asammdf and python-can (which writes through asammdf) write them.
//!
//! # What is read
//!
//! A channel group is read when it has a channel named `CAN_DataFrame`,
//! `CAN_RemoteFrame` or `CAN_ErrorFrame` whose members (composed child
//! channels, or channels of the group) are named `<that>.<field>`:
//!
//! | field | becomes |
//! |---|---|
//! | `ID` | the id (bit 31 also marks a 29-bit id, as some writers store it) |
//! | `IDE` | a 29-bit id (without it: ids above 0x7FF are 29-bit) |
//! | `DLC`, `DataLength` | the length (a classic DLC 9..=15 is kept as [`Frame::len8_dlc`]; a remote frame's length is its DLC) |
//! | `DataBytes` | the data, `DataLength` bytes of it |
//! | `Dir` | [`FrameDir::Rx`] (0, or the text `Rx`) or [`FrameDir::Tx`] (1, `Tx`) |
//! | `EDL`, `BRS`, `ESI` | an FD frame and its flags |
//! | `BusChannel` | [`MdfFrame::channel`]; the [one log reader](crate::read) names bus channel `n` interface `can{n}`, the name python-can gives it |
//!
//! Every field is found by name and read where its `CN` block says (byte
//! offset, bit offset, bit count, data type), never at a fixed offset of one
//! writer's records. Error frames become [`Frame::new_error`] frames with
//! the `ID` field as the class bits and up to 8 data bytes, as python-can
//! writes a SocketCAN error frame. Channel groups of other buses (the
//! source's bus type is not CAN) or without those channels are skipped.
//!
//! Times: each group's time master channel (a float of seconds, or an
//! integer with a linear conversion) plus the header's start time. A start
//! time flagged as local time (what asammdf writes for a naive `datetime`,
//! as python-can gives it) is read in the machine's time zone, as python-can
//! reads it; otherwise it is UTC. Frames of all groups are given in time
//! order (each group's records are; the groups are merged).
//!
//! A sorted data group (no record ids) is read for the records its channel
//! group counts; an unsorted one (record ids) to the end of its data, the
//! records of other channel groups (fixed-length or VLSD) skipped. An
//! unfinished file (`UnFinMF `, a logger that stopped before finishing it)
//! is read to the end of its data, whatever counts its writer left.
//!
//! Not read: variable-length data bytes (`DataBytes` stored as VLSD), MDF
//! 4.3's zstd and LZ4 compression, MDF 3 files: each is refused with an error
//! that says so (in lenient mode the block or group is skipped and counted).
//!
//! # The modules
//!
//! `block` reads the file at offsets: a block's header, links, data section
//! and text, each checked against the file's length. `group` resolves a
//! bus-logging channel group's channels to fields and parses a record into a
//! frame. `data` turns a data group's `DT`, `DZ`, `DL` and `HL` blocks into
//! one stream of records. `reader` walks the data groups and merges their
//! frames in time order; `error` has [`MdfError`]. Numbers are read with the
//! crate's bounds-checked `le_bytes`.
//!
//! # Memory and damage
//!
//! The file is read through [`Read`] + [`Seek`], one block at a time: per
//! data group one window of a `DT` block (256 KiB, less beyond 16 groups),
//! or one decompressed `DZ` block (at most [`MAX_DZ`] bytes; asammdf writes
//! 4 MiB), for at most [`MAX_CAN_GROUPS`] bus-logging data groups. Nothing is
//! allocated from a length field before the bytes it claims have been read,
//! and lengths are capped: a record may be at most [`MAX_RECORD`] bytes, a
//! file at most [`MAX_GROUPS`] data groups and channel groups and
//! [`MAX_CHANNELS`] channels per group, a list at most [`MAX_LIST`] blocks.
//! Every error names the file offset of the block that is wrong.
//!
//! In lenient mode damage is skipped and counted ([`MdfReader::skipped`]): a
//! record whose fields make no frame is dropped; a damaged data block is
//! skipped (reading resumes at the next record boundary of the next block
//! of a sorted group; the rest of an unsorted group's data is dropped); a
//! damaged data group or channel group is dropped with what it links to
//! after it. A file that ends inside a block (a crashed recording, a copy
//! cut short) is not an error in lenient mode: what lies before the end is
//! read and [`MdfReader::end`] says where it stopped. In strict mode (the
//! default) the first damage is an error, and a truncated file an error
//! after the frames before the tear.
//!
//! ```no_run
//! use srx_log::mf4::MdfReader;
//! let file = std::fs::File::open("bus.mf4")?;
//! let mut r = MdfReader::new(std::io::BufReader::new(file), false)?;
//! while let Some(f) = r.next_frame() {
//!     let f = f?;
//!     println!("{} {:?} {:X}", f.t.as_nanos(), f.channel, f.frame.id);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`Frame::len8_dlc`]: srx_protocol::frame::Frame::len8_dlc
//! [`Frame::new_error`]: srx_protocol::frame::Frame::new_error
//! [`FrameDir::Tx`]: crate::mcap::FrameDir::Tx
//! [`FrameDir::Rx`]: crate::mcap::FrameDir::Rx
//! [`Read`]: std::io::Read
//! [`Seek`]: std::io::Seek

mod block;
mod data;
mod error;
mod group;
mod reader;

pub use data::{MAX_DZ, MAX_LIST};
pub use error::MdfError;
pub use group::{MAX_CAN_GROUPS, MAX_CHANNELS, MAX_GROUPS, MAX_RECORD};
pub use reader::{MDF_MAGIC, MdfFrame, MdfReader, ReadEnd, UNFINISHED_MAGIC, mdf_iface};
