//! `srx-controller`: the controller process.
use clap::Parser;

/// The human-guided manipulation controller for the SRX-4CH arm over CAN.
#[derive(Parser)]
#[command(version, about)]
struct Cli {}

fn main() {
    let _ = Cli::parse();
}
