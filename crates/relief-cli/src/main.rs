//! `relief`: the command-line tool over the `relief` library.
//!
//! A thin binary: flags are parsed by clap, validated once into
//! `relief::Options`, and every error reaches the user as one line.

mod bench;
mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the context chain on one line, never a backtrace.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
