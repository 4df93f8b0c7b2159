//! `srx-sim-ecu`: the simulated arm ECU process.
use clap::Parser;

/// A simulated SRX-4CH arm ECU on a CAN bus.
#[derive(Parser)]
#[command(version, about)]
struct Cli {}

fn main() {
    let _ = Cli::parse();
}
