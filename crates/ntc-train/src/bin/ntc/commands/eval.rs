//! `ntc eval`: a .ntc file against its maps, or a BC baseline of the maps.

use anyhow::{Result, bail};
use ntc_train::eval;
use ntc_train::io::load::{self, LoadOptions};
use ntc_train::tools::baseline;

use super::{read_material, with_threads};
use crate::args::EvalArgs;

pub fn run(args: &EvalArgs) -> Result<()> {
    let label = args.file.display().to_string();
    if let Some(profile) = args.transcode {
        let (Some(dir), None) = (&args.material, args.baseline) else {
            bail!(
                "--transcode measures a .ntc file: ntc eval FILE.ntc MATERIAL --transcode bc-high"
            );
        };
        let (material, bytes) = read_material(&args.file)?;
        let (ntc, bc) = with_threads(args.threads, || {
            baseline::measure_transcoded(&label, &material, bytes, dir, profile)
        })??;
        if args.json {
            println!("[{},\n{}]", ntc.to_json(), bc.to_json());
        } else {
            print!("{ntc}{bc}");
            println!(
                "second lossy step: {:+.2} dB pooled, {:.2}x the .ntc's bytes",
                bc.psnr - ntc.psnr,
                bc.bytes as f64 / ntc.bytes.max(1) as f64
            );
        }
        return Ok(());
    }
    let measured = match (args.baseline, &args.material) {
        (Some(b), None) => {
            let options = LoadOptions::default();
            let data = load::load(&load::discover(&args.file, &options)?, &options)?;
            with_threads(args.threads, || {
                baseline::measure_baseline(format!("{b} {label}"), &data, b)
            })??
        }
        (Some(_), Some(_)) => bail!(
            "--baseline measures a material folder or manifest: give only MATERIAL, not a .ntc file too"
        ),
        (None, None) => bail!(
            "missing MATERIAL: ntc eval FILE.ntc MATERIAL (or ntc eval --baseline bc-medium MATERIAL)"
        ),
        (None, Some(dir)) => {
            let (material, bytes) = read_material(&args.file)?;
            with_threads(args.threads, || {
                eval::measure_material(label, &material, bytes, dir)
            })??
        }
    };
    if args.json {
        println!("{}", measured.to_json());
    } else {
        print!("{measured}");
    }
    Ok(())
}
