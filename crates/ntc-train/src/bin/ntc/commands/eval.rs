//! `ntc eval`: a .ntc file against its maps, or a BC baseline of the maps.

use anyhow::{Result, bail};
use ntc_train::eval;
use ntc_train::io::load::{self, LoadOptions};
use ntc_train::tools::baseline::{self, Baseline, BasisMode, basis};

use super::{read_material, with_threads};
use crate::args::EvalArgs;

pub fn run(args: &EvalArgs) -> Result<()> {
    let label = args.file.display().to_string();
    if args.baseline.is_none() && (args.uastc_rdo.is_some() || args.etc1s_quality.is_some()) {
        bail!("--uastc-rdo and --etc1s-quality go with --baseline basis-uastc|basis-etc1s");
    }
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
            let settings = basis_settings(args, b)?;
            let options = LoadOptions::default();
            let data = load::load(&load::discover(&args.file, &options)?, &options)?;
            let name = format!("{b} {label}");
            with_threads(args.threads, || match (b, settings) {
                (Baseline::Basis(mode), Some(s)) => basis::measure_with(name, &data, mode, &s),
                _ => baseline::measure_baseline(name, &data, b),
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

/// The Basis settings `--uastc-rdo` and `--etc1s-quality` ask for, `None` without them; an
/// error for one that does not go with `baseline`.
fn basis_settings(args: &EvalArgs, baseline: Baseline) -> Result<Option<basis::BasisSettings>> {
    let mut s = basis::BasisSettings::default();
    if let Some(rdo) = args.uastc_rdo {
        if baseline != Baseline::Basis(BasisMode::Uastc) {
            bail!("--uastc-rdo goes with --baseline basis-uastc");
        }
        s.uastc_rdo = rdo.0;
    }
    if let Some(q) = args.etc1s_quality {
        if baseline != Baseline::Basis(BasisMode::Etc1s) {
            bail!("--etc1s-quality goes with --baseline basis-etc1s");
        }
        s.etc1s_quality = q;
    }
    Ok((args.uastc_rdo.is_some() || args.etc1s_quality.is_some()).then_some(s))
}
