//! Bus logs: [`candump`] (the `candump -L` text format of can-utils) and
//! [`mcap`] (Foxglove-readable recordings), each as a streaming reader and writer.

pub mod candump;
pub mod mcap;
