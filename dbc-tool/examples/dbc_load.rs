//! Loads a DBC file and prints what it holds, or the one-line reason it does
//! not load: the measure of the loader's time and memory on big DBCs
//! (`/usr/bin/time -v target/release/examples/dbc_load FILE.dbc`).

use srx_dbc::Database;

fn main() {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: dbc_load FILE.dbc");
        std::process::exit(2);
    };
    match Database::from_file(&path) {
        Ok(db) => {
            let signals: usize = db.messages().iter().map(|m| m.signals.len()).sum();
            println!("{} messages, {signals} signals", db.messages().len());
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
