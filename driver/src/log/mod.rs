//! Bus logs: [`candump`] (the `candump -L` text format of can-utils) and
//! [`mcap`] (Foxglove-readable recordings), each as a streaming reader and
//! writer, and [`decoded`]: the layout of the decoded messages in an MCAP file.

pub mod candump;
pub mod decoded;
pub mod mcap;
