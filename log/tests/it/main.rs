//! srx-log's integration tests, one binary (a module per concern): the
//! formats read and written (candump, MCAP, BLF, MF4, ASC, TRC, CSV), the
//! peers' files, replay and play. The damaged-file tests that bound the
//! largest allocation with a global allocator of their own are binaries of
//! their own beside it (`tests/*_damage.rs`).

mod asc_canoe;
mod mcap_peer;
mod mcap_roundtrip;
mod mf4_build;
mod mf4_logs;
mod replay_logs;
mod replay_play;
mod text_logs;
