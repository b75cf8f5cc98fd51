//! `relief`: the command-line tool over the `relief` library.
//!
//! A thin binary: flags are parsed by clap, validated once into
//! `relief::Options`, and every error reaches the user as one line.

mod bench;
mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Ctrl-C: drop any half-written temporary file; targets are only ever
    // replaced by a complete file, so nothing partial remains.
    let _ = ctrlc::set_handler(|| {
        relief::io::remove_temporary_files();
        eprintln!("error: interrupted");
        std::process::exit(130);
    });
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`relief man | head`) is the reader's choice, not a failure.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            // `{:#}` prints the context chain on one line, never a backtrace.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
