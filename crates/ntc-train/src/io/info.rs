//! `ntc info`: a human-readable description of a material.

use std::fmt::Write as _;

use ntc_format::{Material, Result};

/// Describes `material`, whose encoded file is `file_bytes` long: dimensions, channels with
/// semantics, feature levels, network, size and BPPC.
///
/// # Errors
/// Never for a material read from a file; an invalid in-memory material gives the
/// validation error.
pub fn describe(material: &Material, file_bytes: u64) -> Result<String> {
    ntc_format::validate(material, &ntc_format::Limits::none())?;
    let mut s = String::new();
    texture_set(&mut s, material, file_bytes);
    channels(&mut s, material);
    let latent_bytes = levels(&mut s, material);
    network(&mut s, material);
    let (latent_bits, packed, stored) = latent_bytes;
    // Writing to a String cannot fail.
    let _ = writeln!(
        s,
        "latents       {latent_bits} bits: {packed} bytes packed, {stored} bytes as stored \
         (each grid padded to 4 bytes), of {file_bytes} total"
    );
    for (k, v) in &material.metadata {
        let _ = writeln!(s, "meta          {k} = {v}");
        if k == "profile" {
            let _ = writeln!(
                s,
                "              (the ntc profile trained with: its latent bits per texel over 9 \
                 channels, the paper's sets; not this file's BPPC)"
            );
        }
    }
    Ok(s)
}

/// The format version, the texture set's size and the file's, and its source maps.
fn texture_set(s: &mut String, material: &Material, file_bytes: u64) {
    let t = &material.texture_set;
    let c = t.channels.len();
    let bppc = ntc_format::bppc(file_bytes, t.width, t.height, c);
    let _ = writeln!(
        s,
        "format        .ntc {}.{} (the oldest version that holds it)",
        ntc_format::VERSION_MAJOR,
        material.minor_version()
    );
    let _ = writeln!(
        s,
        "texture set   {} x {}, {} mips, {c} channels, {:?} addressing",
        t.width, t.height, t.mip_count, t.addressing
    );
    let _ = writeln!(
        s,
        "size          {file_bytes} bytes, {bppc:.3} bits per pixel per channel"
    );
    let _ = writeln!(s, "sources       (the files a decompressor writes back)");
    for (i, src) in t.sources.iter().enumerate() {
        let _ = writeln!(
            s,
            "  {i:>2} {:<24} {} components, {}, inverted {}",
            src.name,
            src.components,
            sample_format(src.sample_format),
            component_mask(src.inverted),
        );
    }
}

/// Every channel: semantic, colour space, source, output mapping, derivation.
fn channels(s: &mut String, material: &Material) {
    let t = &material.texture_set;
    let _ = writeln!(
        s,
        "channels      (stored value = clamp(scale * y + offset, 0, 1))"
    );
    for (i, ch) in t.channels.iter().enumerate() {
        let source = match ch.source {
            Some(src) => {
                let src = &t.sources[usize::from(src)];
                format!(
                    "{}[{}]",
                    src.name,
                    ["r", "g", "b", "a"][usize::from(ch.component)]
                )
            }
            None => "-".to_string(),
        };
        // A derived channel's y is computed from other channels, not a network output.
        let derived = match ch.derived {
            Some(d @ ntc_format::Derivation::NormalZ { .. }) => {
                let [x, y] = d.inputs();
                format!("   y = unit-normal z of channels {x}, {y} (derived, 1.2)")
            }
            Some(d) => format!("   derived (kind {})", d.code()),
            None => String::new(),
        };
        let _ = writeln!(
            s,
            "  {i:>2} {:<14} {:<12} {:<8} from {source:<24} scale {} offset {}{derived}",
            ch.name,
            format!("{:?}", ch.semantic).to_lowercase(),
            format!("{:?}", ch.color_space).to_lowercase(),
            ch.mapping.scale,
            ch.mapping.offset,
        );
    }
}

/// The feature levels; returns the latents' bits, packed bytes and stored bytes.
fn levels(s: &mut String, material: &Material) -> (u64, u64, u64) {
    let _ = writeln!(s, "feature levels ({:?})", material.latents.layout);
    // Per grid: bits of the codes, the bytes they pack into, and the bytes stored in the
    // file once each grid is padded to 4 bytes (docs/FORMAT.md §3).
    let (mut latent_bits, mut packed, mut stored) = (0u64, 0u64, 0u64);
    for (j, l) in material.latents.levels.iter().enumerate() {
        for g in [&l.g0, &l.g1] {
            let bits = g.len() * u64::from(g.bits);
            latent_bits += bits;
            packed += bits.div_ceil(8);
            stored += bits.div_ceil(32) * 4;
        }
        let _ = writeln!(
            s,
            "  F{j}  mips {}-{}  G0 {}x{} x {} ch x {} bit   G1 {}x{} x {} ch x {} bit",
            l.first_mip,
            l.last_mip,
            l.g0.width,
            l.g0.height,
            l.g0.channels,
            l.g0.bits,
            l.g1.width,
            l.g1.height,
            l.g1.channels,
            l.g1.bits
        );
    }
    (latent_bits, packed, stored)
}

/// The network's shape, precision, size and activations.
fn network(s: &mut String, material: &Material) {
    let n = &material.network;
    let shape: Vec<String> = std::iter::once(n.layers[0].inputs)
        .chain(n.layers.iter().map(|l| l.outputs))
        .map(|v| v.to_string())
        .collect();
    let params: u64 = n
        .layers
        .iter()
        .map(|l| u64::from(l.inputs + 1) * u64::from(l.outputs))
        .sum();
    let macs: u64 = n
        .layers
        .iter()
        .map(|l| u64::from(l.inputs) * u64::from(l.outputs))
        .sum();
    let activations: Vec<&str> = n
        .layers
        .iter()
        .map(|l| match l.activation {
            ntc_format::Activation::Identity => "identity",
            ntc_format::Activation::HardGelu => "hardgelu",
            _ => "unknown",
        })
        .collect();
    let _ = writeln!(
        s,
        "network       {:?} {}, {:?} weights ({params} parameters, {macs} multiply-adds per texel)",
        n.architecture,
        shape.join(" -> "),
        n.precision,
    );
    let _ = writeln!(s, "activations   {}", activations.join(", "));
}

/// `u8`, `u16`, `f16`, `f32`, or the unknown code.
fn sample_format(f: ntc_format::SampleFormat) -> String {
    use ntc_format::SampleFormat as F;
    match f {
        F::U8 => "u8".into(),
        F::U16 => "u16".into(),
        F::F16 => "f16".into(),
        F::F32 => "f32".into(),
        F::Unknown(code) => format!("unknown sample format {code}"),
        _ => format!("sample format {}", f.code()),
    }
}

/// The components whose bits are set in `mask` (`rgba` letters), or `-`.
fn component_mask(mask: u8) -> String {
    let set: String = (0..4)
        .filter(|c| mask >> c & 1 == 1)
        .map(|c| ['r', 'g', 'b', 'a'][c])
        .collect();
    if set.is_empty() { "-".into() } else { set }
}
