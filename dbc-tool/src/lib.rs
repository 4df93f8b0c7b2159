//! # srx-dbc: DBC tooling for the SRX-4CH protocol
//!
//! What reads a DBC file, at run time or to generate code; none of it goes to
//! a board (that is srx-protocol). Start here:
//!
//! - [`Database`] (module [`load`]): load any DBC file, look messages up by id,
//!   decode frames into named signal values and labels lazily.
//! - [`busload`]: worst-case bus load of a DBC's cyclic traffic, as can-utils'
//!   `canbusload` computes it.
//! - [`codegen`]: the generator of `protocol/src/messages_gen.rs`, the typed
//!   messages of `dbc/srx4ch.dbc` (checked in; a test regenerates and diffs it).
//! - [`quote`]: file content made safe for a one-line error (srx-log's
//!   readers use it too).

#![warn(missing_docs)]

pub mod busload;
pub mod codegen;
pub mod load;
pub mod quote;

pub use load::*;
