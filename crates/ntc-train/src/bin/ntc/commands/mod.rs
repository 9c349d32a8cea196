//! One module per command, each a few lines over `ntc_train` calls; what they share.

mod batch;
mod bench_train;
mod compress;
mod decompress;
mod eval;
mod report;
mod shader;

use std::path::Path;

use anyhow::{Context as _, Result};
use ntc_format::{Limits, Material};

use crate::args::{Cli, Command};

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    // A misspelt NTC_KERNEL is an error, not a silent fallback.
    ntc_train::Kernel::from_env().map_err(anyhow::Error::msg)?;
    match cli.command {
        Command::Compress(args) => compress::run(&args),
        Command::Report(args) => report::run(&args),
        Command::BenchTrain(args) => bench_train::run(&args),
        Command::Info { file } => {
            let (material, bytes) = read_material(&file)?;
            print!("{}", ntc_train::io::info::describe(&material, bytes)?);
            Ok(())
        }
        Command::Decompress(args) => decompress::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Batch(args) => batch::run(&args),
        Command::Shader(args) => shader::run(&args),
    }
}

/// Reads and validates a `.ntc` file within the default limits; also its size in bytes.
fn read_material(file: &Path) -> Result<(Material, u64)> {
    let limits = Limits::default();
    let bytes = ntc_format::read_bounded(file, limits.max_file_size)?;
    let material = Material::from_bytes(&bytes, &limits)
        .with_context(|| format!("{} is not a valid .ntc file", file.display()))?;
    Ok((material, bytes.len() as u64))
}

/// Runs `f` on a rayon pool of `threads` threads (default: all cores).
fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        builder = builder.num_threads(t);
    }
    Ok(builder.build()?.install(f))
}
