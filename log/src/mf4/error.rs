//! [`MdfError`]: what is wrong with an MDF file, each naming the file offset.

use std::io;

/// Errors reading an MDF file; each names the file offset.
#[derive(Debug, thiserror::Error)]
pub enum MdfError {
    /// Reading the file failed.
    #[error("reading MDF at offset {offset}: {source}")]
    Io {
        /// File offset \[bytes\] of the read.
        offset: u64,
        /// What the OS said.
        source: io::Error,
    },
    /// The identification or header block is not that of an MDF 4 file.
    #[error("not an MDF 4 file (offset {offset}): {what}")]
    BadHeader {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A block of the file's structure (data group, channel group, channel,
    /// text, conversion, source) is malformed.
    #[error("malformed MDF block at offset {offset}: {what}")]
    BadBlock {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A data block (DT, DZ, DL, HL) is malformed or cannot be decompressed.
    #[error("damaged MDF data block at offset {offset}: {what}")]
    BadData {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A record whose fields make no frame (skipped in lenient mode).
    #[error("MDF record {record} of the {group} group at offset {cg}, in the data block at offset {block}: {what}")]
    BadRecord {
        /// `CAN_DataFrame`, `CAN_RemoteFrame` or `CAN_ErrorFrame`.
        group: &'static str,
        /// File offset \[bytes\] of its channel group block.
        cg: u64,
        /// File offset \[bytes\] of the data block the record starts in.
        block: u64,
        /// Index of the record in its channel group.
        record: u64,
        /// What is wrong.
        what: String,
    },
    /// Something the standard allows that this reader does not read.
    #[error("MDF block at offset {offset}: {what}")]
    Unsupported {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// What it is.
        what: String,
    },
    /// The file ends inside a block (strict mode).
    #[error(
        "the MDF file ends early, inside (or before) the block at offset {offset} (file length {file_len}): what lies before it was read"
    )]
    Truncated {
        /// File offset \[bytes\] of the block.
        offset: u64,
        /// Length of the file \[bytes\].
        file_len: u64,
    },
}

pub(super) fn bad_block(offset: u64, what: impl Into<String>) -> MdfError {
    MdfError::BadBlock {
        offset,
        what: what.into(),
    }
}

pub(super) fn bad_data(offset: u64, what: impl Into<String>) -> MdfError {
    MdfError::BadData {
        offset,
        what: what.into(),
    }
}
