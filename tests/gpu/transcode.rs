//! Transcode on load (`Runtime::transcode_to_bc`): every mip decoded and BC-encoded on the
//! GPU, against the CPU encoder (`ntc_train::tools::baseline`, the same ISPC-derived algorithm)
//! run on the same decoded texels.
//!
//! Building the encoder's pipelines (BC7's above all) takes minutes on llvmpipe, so every
//! test shares one runtime, and so one encoder.

use std::sync::OnceLock;

use block_compression::decode::decompress_blocks_as_rgba8;
use libtest_mimic::Failed;
use ntc_format::bc::{BcEncoderPreset, BcFormat, BcProfile};
use ntc_train::tools::baseline::encoder_variant;
use ntc_wgpu::{Error, Runtime, RuntimeOptions};
use pollster::block_on;

use crate::{gpu, materials, open, read_texture_bytes};

pub const TESTS: &[(&str, crate::Test)] = &[
    (
        "transcode_to_bc_matches_the_cpu_encoder_at_every_mip",
        every_mip_matches_the_cpu_encoder,
    ),
    (BC7_TESTS[0], bc7_matches_the_cpu_encoder),
    (BC7_TESTS[1], adaptive_chooses_as_the_cpu_does),
    ("transcode_to_bc_refuses_what_it_cannot_do", refusals),
];

/// BC7 on llvmpipe takes minutes a dispatch (an 8x8 material's four mips: 300 s here, after
/// 45-60 s building the pipelines), so on CPU adapters these tests are reported as ignored
/// unless `NTC_GPU_BC7=1`; on hardware they always run.
pub const BC7_TESTS: [&str; 2] = [
    "transcode_to_bc7_matches_the_cpu_encoder",
    "transcode_to_bc_high_adaptive_chooses_as_the_cpu_does",
];

fn runtime() -> &'static Runtime {
    static RT: OnceLock<Runtime> = OnceLock::new();
    RT.get_or_init(|| {
        let g = gpu();
        let rt = block_on(Runtime::new(
            &g.device,
            &g.queue,
            &RuntimeOptions::default(),
        ))
        .expect("runtime");
        let start = std::time::Instant::now();
        block_on(rt.prepare_bc_encoder()).expect("BC encoder");
        eprintln!(
            "BC encoder pipelines built in {:.1} s on {}",
            start.elapsed().as_secs_f64(),
            g.name
        );
        rt
    })
}

/// The `w x h` texels (RGBA8, padding cropped) that `blocks` decode to.
fn decode_blocks(format: BcFormat, components: usize, blocks: &[u8], w: u32, h: u32) -> Vec<u8> {
    let (pw, ph) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
    let mut rgba = vec![0u8; (pw * ph * 4) as usize];
    decompress_blocks_as_rgba8(
        encoder_variant(BcEncoderPreset::of(format, components)),
        pw,
        ph,
        blocks,
        &mut rgba,
    );
    (0..h)
        .flat_map(|y| rgba[(y * pw * 4) as usize..][..(w * 4) as usize].to_vec())
        .collect()
}

/// PSNR (8-bit peak) of the first `n` components of RGBA8 `a` against f32 `reference`
/// (channels `channels` of a `c`-channel texel array).
fn psnr(a: &[u8], reference: &[f32], c: usize, channels: &[usize]) -> f64 {
    let mut se = 0.0;
    let mut n = 0usize;
    for (px, texel) in a.chunks_exact(4).zip(reference.chunks_exact(c)) {
        for (k, &ch) in channels.iter().enumerate() {
            let d = f64::from(px[k]) / 255.0 - f64::from(texel[ch].clamp(0.0, 1.0));
            se += d * d;
            n += 1;
        }
    }
    -10.0 * (se / n as f64).max(1e-12).log10()
}

/// bc-medium without BC7: BC1 colour, BC5 normal (x, y), BC4 roughness and height on a
/// 40x24 PBR set (mips 20x12, 10x6, 5x3, 2x1 and 1x1, most padded to whole blocks); BC3,
/// BC3, BC4 on a 36x20 set of 9 channels in files of 4, 4 and 1.
fn every_mip_matches_the_cpu_encoder() -> Result<(), Failed> {
    let pbr = materials::label_pbr(materials::trained(40, 24, 7, "0.5", 60));
    check_against_cpu(
        &pbr,
        BcProfile::Medium,
        &[BcFormat::Bc1, BcFormat::Bc5, BcFormat::Bc4, BcFormat::Bc4],
    )?;
    let nine = materials::trained(36, 20, 9, "0.5", 40);
    check_against_cpu(
        &nine,
        BcProfile::Medium,
        &[BcFormat::Bc3, BcFormat::Bc3, BcFormat::Bc4],
    )
}

/// bc-high on an 8x8 PBR set (BC7 colour in its sRGB form), every mip.
fn bc7_matches_the_cpu_encoder() -> Result<(), Failed> {
    let pbr = materials::label_pbr(materials::trained(8, 8, 7, "0.5", 60));
    check_against_cpu(
        &pbr,
        BcProfile::High,
        &[BcFormat::Bc7, BcFormat::Bc5, BcFormat::Bc4, BcFormat::Bc4],
    )
}

/// bc-high-adaptive on an 8x8 set whose first three channels are a normal map: the GPU's
/// trial (BC7 and BC5 + BC4 of mip 0, errors summed on the GPU) picks the layout the CPU
/// encoder's rule picks from its own encodes, and every mip matches.
fn adaptive_chooses_as_the_cpu_does() -> Result<(), Failed> {
    let m = normal_first(materials::trained(8, 8, 7, "0.5", 60));
    let rt = runtime();
    let gpu_m = block_on(rt.upload(&m))?;
    let t = &m.texture_set;
    let decoded: Vec<Vec<f32>> = (0..t.mip_count)
        .map(|mip| block_on(rt.read_mip(&gpu_m, mip)).map(|i| i.data))
        .collect::<Result<_, _>>()?;
    let cpu = ntc_train::tools::baseline::encode_mips(t, &decoded, BcProfile::HighAdaptive);
    let formats: Vec<BcFormat> = cpu.textures.iter().map(|t| t.format).collect();
    eprintln!(
        "bc-high-adaptive: the CPU rule stores the normal map as {}",
        if formats[0] == BcFormat::Bc7 {
            "BC7"
        } else {
            "BC5 + BC4"
        }
    );
    check_against_cpu(&m, BcProfile::HighAdaptive, &formats)
}

/// Labels a 7-channel material's channels 0-2 as a three-channel normal map and 3-6 as
/// four single-channel maps.
fn normal_first(mut m: ntc_format::Material) -> ntc_format::Material {
    use ntc_format::{ColorSpace, SampleFormat, Semantic, SourceMap};
    let t = &mut m.texture_set;
    let source = |name: &str, components| SourceMap {
        name: name.into(),
        components,
        sample_format: SampleFormat::U8,
        inverted: 0,
    };
    t.sources = vec![source("normal.png", 3)];
    t.sources
        .extend((0..4).map(|k| source(&format!("map{k}.png"), 1)));
    for (i, ch) in t.channels.iter_mut().enumerate() {
        ch.semantic = if i < 3 {
            Semantic::Normal
        } else {
            Semantic::Other
        };
        ch.color_space = ColorSpace::Linear;
        ch.source = Some(if i < 3 { 0 } else { i as u8 - 2 });
        ch.component = if i < 3 { i as u8 } else { 0 };
        ch.derived = None;
    }
    m
}

fn check_against_cpu(
    m: &ntc_format::Material,
    profile: BcProfile,
    formats: &[BcFormat],
) -> Result<(), Failed> {
    let rt = runtime();
    let gpu_m = block_on(rt.upload(m))?;
    let t = &m.texture_set;
    let c = t.channels.len();
    // The texels the GPU decodes, the input of both encoders.
    let decoded: Vec<Vec<f32>> = (0..t.mip_count)
        .map(|mip| block_on(rt.read_mip(&gpu_m, mip)).map(|i| i.data))
        .collect::<Result<_, _>>()?;
    let start = std::time::Instant::now();
    let bc = block_on(rt.transcode_to_bc(&gpu_m, profile))?;
    let got: Vec<BcFormat> = bc.textures.iter().map(|t| t.format).collect();
    assert_eq!(got, formats, "{profile}");
    let cpu = ntc_train::tools::baseline::encode_mips(t, &decoded, profile);
    assert_eq!(bc.textures.len(), cpu.textures.len());
    assert_eq!(bc.memory_bytes(), cpu.bytes(), "{profile}");
    let mut worst = (f64::INFINITY, String::new());
    for (g, k) in bc.textures.iter().zip(&cpu.textures) {
        assert_eq!(
            (g.name.as_str(), g.format, g.srgb, &g.channels),
            (k.name.as_str(), k.format, k.srgb, &k.channels)
        );
        assert_eq!(g.texture.mip_level_count(), t.mip_count);
        assert_eq!(g.texture.format(), g.wgpu_format());
        for (mip, cpu_blocks) in k.mips.iter().enumerate() {
            let gpu_blocks = read_texture_bytes(rt.device(), rt.queue(), &g.texture, mip as u32);
            assert_eq!(gpu_blocks.len(), cpu_blocks.len(), "{} mip {mip}", g.name);
            let (w, h) = t.mip_size(mip as u32);
            let n = g.channels.len();
            let a = decode_blocks(g.format, n, &gpu_blocks, w, h);
            let b = decode_blocks(k.format, n, cpu_blocks, w, h);
            let (pa, pb) = (
                psnr(&a, &decoded[mip], c, &g.channels),
                psnr(&b, &decoded[mip], c, &g.channels),
            );
            // Not bit-exact: the GPU rounds f32 to 8 bits in a storage write and runs
            // the encoder's float search in its own order. Stated bound: within 0.25 dB
            // of the CPU encode of the same texels (and not garbage: the synthetic set
            // is noise-like: BC1 keeps 16-25 dB of it). On a mip smaller than one block
            // the search ranks a handful of values, and a near-tie between two endpoint
            // pairs settled the other way moves a value by a few codes, a dB or more of
            // PSNR (seen: a 2x1 mip of BC3, one of its eight values 2 codes apart, 0.23 of
            // a code of RMS error): there the bound is the RMS errors within one 8-bit code.
            let rms_codes = |psnr: f64| 255.0 * 10f64.powf(-psnr / 20.0);
            let close = if w * h < 16 {
                (rms_codes(pa) - rms_codes(pb)).abs() < 1.0
            } else {
                (pa - pb).abs() < 0.25
            };
            assert!(
                close && pa > 10.0,
                "{profile} {} mip {mip} ({w}x{h}): GPU {pa:.2} dB, CPU {pb:.2} dB \
                 (RMS {:.2} and {:.2} codes)",
                g.name,
                rms_codes(pa),
                rms_codes(pb)
            );
            if pa - pb < worst.0 {
                worst = (pa - pb, format!("{} mip {mip}", g.name));
            }
        }
    }
    for (ch, channel) in t.channels.iter().enumerate() {
        assert_eq!(bc.location(ch).is_none(), channel.derived.is_some());
    }
    eprintln!(
        "{profile}: transcoded in {:.2} s; worst GPU - CPU {:+.3} dB ({})",
        start.elapsed().as_secs_f64(),
        worst.0,
        worst.1
    );
    Ok(())
}

fn refusals() -> Result<(), Failed> {
    // Without TEXTURE_COMPRESSION_BC: the runtime's missing-feature error, naming it.
    let plain = open(wgpu::Features::empty())?;
    let rt = block_on(Runtime::new(
        &plain.device,
        &plain.queue,
        &RuntimeOptions::default(),
    ))?;
    let m = materials::trained(16, 16, 2, "0.2", 2);
    let gpu_m = block_on(rt.upload(&m))?;
    let err = block_on(rt.transcode_to_bc(&gpu_m, BcProfile::High)).unwrap_err();
    assert!(
        matches!(err, Error::MissingFeature { feature, .. } if feature == wgpu::Features::TEXTURE_COMPRESSION_BC),
        "{err}"
    );
    assert!(err.to_string().contains("TEXTURE_COMPRESSION_BC"), "{err}");
    // Sides that are not multiples of 4: BC textures cannot hold mip 0.
    let rt = runtime();
    let m = materials::trained(18, 12, 2, "0.2", 2);
    let gpu_m = block_on(rt.upload(&m))?;
    let err = block_on(rt.transcode_to_bc(&gpu_m, BcProfile::Medium)).unwrap_err();
    assert!(
        matches!(&err, Error::Unsupported(s) if s.contains("18x12") && s.contains("multiples of 4")),
        "{err}"
    );
    Ok(())
}
