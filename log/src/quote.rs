//! File content made safe to print in a one-line error: what every reader
//! of outside bytes uses before it names them in a message. One definition
//! for the whole driver, in srx-dbc (whose DBC loader quotes too; this crate
//! depends on it, not the other way round), re-exported here.

pub use srx_dbc::quote::{QUOTE_MAX_CHARS, push_escaped, quote};
