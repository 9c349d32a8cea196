//! `ntc`: compress, inspect and evaluate neural-texture-compressed materials.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use ntc_format::{Limits, Material};

#[derive(Parser, Debug)]
#[command(
    name = "ntc",
    version,
    about = "Neural texture compression for material texture sets"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Describe a .ntc file: dimensions, channels, feature levels, network, size and BPPC.
    Info {
        /// The .ntc file.
        file: PathBuf,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info { file } => {
            let limits = Limits::default();
            let bytes = ntc_format::read_bounded(&file, limits.max_file_size)?;
            let material = Material::from_bytes(&bytes, &limits)
                .with_context(|| format!("{} is not a valid .ntc file", file.display()))?;
            print!(
                "{}",
                ntc_train::info::describe(&material, bytes.len() as u64)?
            );
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ntc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
