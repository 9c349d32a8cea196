//! `ntc`: compress, inspect, decompress and evaluate neural-texture-compressed materials.
//!
//! A thin layer over the `ntc_train` library: [`args`] holds the command line's types, and
//! each command is a module under [`commands`] of a few lines over library calls.

// Output that a closed pipe (`ntc ... | head`) cannot turn into a panic: the work goes on
// and the files are still written; only the text is lost.
macro_rules! println {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}
macro_rules! print {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}
macro_rules! eprintln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

mod args;
mod commands;

use std::process::ExitCode;

use clap::Parser as _;

fn main() -> ExitCode {
    match commands::run(args::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ntc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
