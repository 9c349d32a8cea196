//! `ntc shader`: the decode library for a material's network, in the shading language an
//! engine writes (`ntc_wgpu::shader_library_for`, naga's backends over `shaders/`).

use anyhow::{Context as _, Result, bail};
use ntc_wgpu::{Bindings, Lang, NetworkShape, Precision};

use super::read_material;
use crate::args::{ShaderArgs, ShaderPrecision};

pub fn run(args: &ShaderArgs) -> Result<()> {
    let (material, _) = read_material(&args.material)?;
    let shape = NetworkShape::of(&material)?;
    let preferred = match args.precision {
        ShaderPrecision::F32 => Precision::F32,
        ShaderPrecision::F16 => Precision::F16,
    };
    let precision = Precision::of(&material, preferred);
    let lang: Lang = args.lang.parse()?;
    let bindings = parse_bindings(args.group, args.bindings.as_deref())?;
    // SPIR-V holds whole shaders only: the kernel.
    let kernel = args.kernel || lang == Lang::SpirV;
    let code = match kernel {
        true => ntc_wgpu::decode_kernel_for(&shape, precision, lang, &bindings)?,
        false => ntc_wgpu::shader_library_for(&shape, precision, lang, &bindings)?,
    };
    let bytes = code.to_bytes();
    ntc_format::write_atomic(&args.output, &bytes)
        .with_context(|| format!("cannot write {}", args.output.display()))?;
    println!(
        "wrote {} ({} bytes): the {} in {lang}, {precision:?} weights, {} inputs, {} layers, \
         {} channels; bindings {bindings:?}",
        args.output.display(),
        bytes.len(),
        if kernel {
            "decode kernel ntc_decode_to_buffer"
        } else {
            "decode library"
        },
        shape.inputs(),
        material.network.layers.len(),
        shape.channels(),
    );
    Ok(())
}

/// `material=0,latents=1,...` over the defaults, in `group`.
fn parse_bindings(group: u32, list: Option<&str>) -> Result<Bindings> {
    let mut b = Bindings {
        group,
        ..Bindings::default()
    };
    for item in list
        .unwrap_or("")
        .split(',')
        .filter(|s| !s.trim().is_empty())
    {
        let (name, value) = item
            .split_once('=')
            .with_context(|| format!("--bindings item {item:?} is not NAME=NUMBER"))?;
        let value: u32 = value
            .trim()
            .parse()
            .with_context(|| format!("--bindings {name}: {value:?} is not a number"))?;
        let slot = match name.trim() {
            "material" => &mut b.material,
            "latents" => &mut b.latents,
            "weights" => &mut b.weights,
            "pass" => &mut b.pass,
            "output" => &mut b.output,
            "sizes" => &mut b.sizes,
            other => bail!(
                "--bindings: unknown resource {other:?} (material, latents, weights, pass, \
                 output, sizes)"
            ),
        };
        *slot = value;
    }
    Ok(b)
}
