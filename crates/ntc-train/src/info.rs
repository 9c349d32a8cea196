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
    let t = &material.texture_set;
    let mut s = String::new();
    let c = t.channels.len();
    let bppc = ntc_format::bppc(file_bytes, t.width, t.height, c);
    // Writing to a String cannot fail.
    let _ = writeln!(
        s,
        "texture set   {} x {}, {} mips, {c} channels, {:?} addressing",
        t.width, t.height, t.mip_count, t.addressing
    );
    let _ = writeln!(
        s,
        "size          {file_bytes} bytes, {bppc:.3} bits per pixel per channel"
    );
    let _ = writeln!(s, "channels");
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
        let _ = writeln!(
            s,
            "  {i:>2} {:<14} {:<12} {:<8} from {source}",
            ch.name,
            format!("{:?}", ch.semantic).to_lowercase(),
            format!("{:?}", ch.color_space).to_lowercase(),
        );
    }
    let _ = writeln!(s, "feature levels ({:?})", material.latents.layout);
    let mut latent_bits = 0u64;
    for (j, l) in material.latents.levels.iter().enumerate() {
        let bits = |g: &ntc_format::Grid| g.len() * u64::from(g.bits);
        latent_bits += bits(&l.g0) + bits(&l.g1);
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
    let _ = writeln!(
        s,
        "network       {:?} {}, {:?} weights ({params} parameters, {macs} multiply-adds per texel)",
        n.architecture,
        shape.join(" -> "),
        n.precision,
    );
    let _ = writeln!(
        s,
        "latents       {} bytes of {} total",
        latent_bits / 8,
        file_bytes
    );
    for (k, v) in &material.metadata {
        let _ = writeln!(s, "meta          {k} = {v}");
    }
    Ok(s)
}
