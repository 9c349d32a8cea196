//! `ntc decompress`: decode on all cores, rebuild the source maps, write them.

use anyhow::{Context as _, Result, bail};
use ntc_train::io::decompress::{self, OutputFormat};
use ntc_train::tools::baseline::{BcProfile, bcfile};
use ntc_train::{Decoded, Mips};

use super::{read_material, with_threads};
use crate::args::DecompressArgs;

pub fn run(args: &DecompressArgs) -> Result<()> {
    let block_compressed = args.format.is_block_compressed();
    if args.bc.is_some() && !block_compressed {
        bail!("--bc chooses the block format of ktx2 and dds files: add --format ktx2 or dds");
    }
    if args.zstd.is_some() && args.format != OutputFormat::Ktx2 {
        bail!("--zstd supercompresses ktx2 files: add --format ktx2");
    }
    if args.all_mips && block_compressed {
        bail!(
            "--all-mips is for png and exr: {} files always hold every mip",
            args.format
        );
    }
    let (material, file_bytes) = read_material(&args.file)?;
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create output folder {}", args.output.display()))?;
    let mips = if args.all_mips || block_compressed {
        Mips::All
    } else {
        Mips::Base
    };
    let Decoded {
        mips: decoded,
        stats: s,
    } = with_threads(args.threads, || ntc_train::decode(&material, mips))?;
    println!(
        "decoded {} texels ({} mips) in {:.2} s: {:.2} M texels/s, {:?} kernel, {} threads",
        s.texels,
        s.mips,
        s.seconds,
        s.texels as f64 / s.seconds.max(1e-9) / 1e6,
        s.kernel,
        s.threads
    );
    if block_compressed {
        return write_bc(args, &material, file_bytes, decoded);
    }
    let images = decompress::images(&material, &decoded, &args.output, args.format)?;
    decompress::write_images(&images, &args.file, args.force)?;
    for image in &images {
        println!("wrote {}", image.path.display());
    }
    Ok(())
}

/// `--format ktx2|dds`: every mip encoded to BC on the CPU, one file per BC texture.
fn write_bc(
    args: &DecompressArgs,
    material: &ntc_format::Material,
    file_bytes: u64,
    decoded: Vec<Vec<f32>>,
) -> Result<()> {
    let profile = args.bc.unwrap_or(BcProfile::High);
    let supercompression = match args.format {
        OutputFormat::Ktx2 => args.zstd.unwrap_or_default(),
        _ => bcfile::Supercompression::None,
    };
    let start = std::time::Instant::now();
    let (files, encoded) = with_threads(args.threads, || {
        bcfile::bc_files(
            material,
            &decoded,
            &args.output,
            args.format,
            profile,
            supercompression,
        )
    })??;
    let seconds = start.elapsed().as_secs_f64();
    decompress::write_images(&files, &args.file, args.force)?;
    let t = &material.texture_set;
    for (file, texture) in files.iter().zip(&encoded.textures) {
        println!(
            "wrote {}: {}{} {}x{}, {} mips, {} bytes of blocks, {} in the file",
            file.path.display(),
            texture.format.name(),
            if texture.srgb { " sRGB" } else { "" },
            t.width,
            t.height,
            texture.mips.len(),
            texture.bytes(),
            file.bytes.len()
        );
    }
    let bc_bytes = encoded.bytes();
    let disk: u64 = files.iter().map(|f| f.bytes.len() as u64).sum();
    let bppc = |b: u64| ntc_format::bppc(b, t.width, t.height, t.channels.len());
    println!(
        "{profile}: {bc_bytes} bytes of blocks ({:.2} BPPC) from a {file_bytes}-byte .ntc ({:.2}x), \
         encoded in {seconds:.2} s; {disk} bytes in the files ({:.2} BPPC, {supercompression}: \
         {:.3} of the blocks)",
        bppc(bc_bytes),
        bc_bytes as f64 / file_bytes.max(1) as f64,
        bppc(disk),
        disk as f64 / bc_bytes.max(1) as f64
    );
    Ok(())
}
