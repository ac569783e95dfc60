//! `swarm`: the command-line front of the CIRBA swarm tools.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    match cli::Cli::parse().run() {
        Ok(code) => code,
        Err(e) => {
            // one line, whatever RUST_BACKTRACE says
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
