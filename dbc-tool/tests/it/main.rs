//! srx-dbc's integration tests, one binary: the generated messages against
//! the DBC and the run-time decoder, the codec's properties, and the
//! checked-in generated file against the generator.

mod codec_props;
mod fd_dbcs;
mod foreign_dbcs;
mod generated;
mod messages;
