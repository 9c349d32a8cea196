//! `ntc eval`: a .ntc file against its maps, or a BC baseline of the maps.

use anyhow::{Result, bail};
use ntc_train::load::{self, LoadOptions};
use ntc_train::{baseline, eval};

use super::{read_material, with_threads};
use crate::args::EvalArgs;

pub fn run(args: &EvalArgs) -> Result<()> {
    let label = args.file.display().to_string();
    let measured = match (args.baseline, &args.material) {
        (Some(profile), None) => {
            let options = LoadOptions::default();
            let data = load::load(&load::discover(&args.file, &options)?, &options)?;
            with_threads(args.threads, || {
                baseline::measure(format!("{profile} {label}"), &data, profile)
            })?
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
