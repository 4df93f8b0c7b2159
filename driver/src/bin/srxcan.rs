//! `srxcan`: tools for the SRX-4CH bus (decode, busload, ...).
use clap::Parser;

/// Tools for the SRX-4CH CAN protocol.
#[derive(Parser)]
#[command(version, about)]
struct Cli {}

fn main() {
    let _ = Cli::parse();
}
