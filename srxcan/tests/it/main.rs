//! The integration tests of `srxcan`, one test binary: each module runs the
//! built binary (`support::BIN`) as a user would and checks what it prints,
//! writes and exits with.
//!
//! - [`bad_input`]: every refusal is one line and exit 1, a usage error one
//!   line and exit 2, never a panic or a destroyed input.
//! - [`fed_fuzz_inputs`]: the fuzz targets' seeds (or a fuzz corpus, with
//!   `SRX_FEED_CORPUS`) through decode, stats and busload.
//! - [`replay`]: decode, convert, stats and play on logs of our writers.
//! - [`decode_jobs`]: `decode --jobs N` prints what one thread prints.
//! - [`log_formats`]: MF4 files and stdin through every command, unknown
//!   formats named; python-can's and asammdf's MF4 (a peer check).
//! - [`monitor`]: the live table in a real terminal (tmux), `stats -` on a pipe.
//! - [`record_cli`]: what `record` refuses without a bus; [`record_vcan`]:
//!   captures of a real vcan0 against candump (ignored here; the VM harness,
//!   `tests/vm/run-tests.sh`, runs them as `srxcan --test it record_vcan::`).
//! - [`parquet_archive`]: `convert --to parquet` read back with the parquet
//!   crate; [`parquet_duckdb_peer`]: DuckDB's answers over the archives.
//! - [`foreign_logs_peer`]: python-can's logs read, and ours read by python-can.
//! - [`fd_peer`]: CAN FD messages: the bus load with a data bitrate, and a
//!   DBC of FD messages against cantools and python-can (a peer check).
//! - [`mixed_bus`]: `--dbc` given twice: SRX-4CH sensor nodes beside MIT-mode
//!   drives, an id in two DBCs refused, the decoding against cantools (a peer check).
//!
//! The peer checks need the project's `.venv` (`scripts/peers.sh`); without
//! it they say so and pass unless `SRX_REQUIRE_PEERS` is set.

mod bad_input;
mod cli_defects;
mod dbc_peer;
mod decode_jobs;
mod fd_peer;
mod fed_fuzz_inputs;
mod foreign_logs_peer;
mod log_formats;
mod mixed_bus;
mod monitor;
mod parquet_archive;
mod parquet_duckdb_peer;
mod record_cli;
mod record_vcan;
mod replay;
mod support;
