//! `relief`: the command-line tool over the `relief` library.
//!
//! A thin binary: flags are parsed by clap, validated once into
//! `relief::Options`, and every error reaches the user as one line.

/// `println!` that hands a closed pipe (`relief bench speed | head -1`) to
/// the caller as an error, which `main` takes as the reader being done,
/// instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*)?
    }};
}

mod bench;
mod cli;
mod progress;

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
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, never a backtrace; a cause whose
/// text the line already holds (an I/O error quoted by its wrapper) is not
/// repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
    }
    line
}
