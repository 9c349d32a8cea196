//! `ntc decompress`: decode on all cores, rebuild the source maps, write them.

use anyhow::{Context as _, Result};
use ntc_train::decompress;

use super::{read_material, with_threads};
use crate::args::DecompressArgs;

pub fn run(args: &DecompressArgs) -> Result<()> {
    let (material, _) = read_material(&args.file)?;
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create output folder {}", args.output.display()))?;
    let (decoded, s) = with_threads(args.threads, || {
        decompress::decode(&material, args.all_mips)
    })?;
    println!(
        "decoded {} texels ({} mips) in {:.2} s: {:.2} M texels/s, {:?} kernel, {} threads",
        s.texels,
        s.mips,
        s.seconds,
        s.texels as f64 / s.seconds.max(1e-9) / 1e6,
        s.kernel,
        s.threads
    );
    let images = decompress::images(&material, &decoded, &args.output, args.format)?;
    decompress::write_images(&images, &args.file, args.force)?;
    for image in &images {
        println!("wrote {}", image.path.display());
    }
    Ok(())
}
