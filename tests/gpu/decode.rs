//! Every mip decoded on the GPU against the scalar reference decoder, both precisions, both
//! paths (decode to f32 buffers, and decode on load into textures).

use libtest_mimic::Failed;
use ntc_format::{Limits, MipImage, ReferenceDecoder};
use ntc_wgpu::{Precision, Runtime, RuntimeOptions, TextureEncoding};
use pollster::block_on;

use crate::{gpu, materials, read_texture_bytes};

pub const TESTS: &[(&str, crate::Test)] = &[
    ("decode_f32_matches_the_reference_on_every_mip", decode_f32),
    ("decode_f16_matches_the_reference_on_every_mip", decode_f16),
    (
        "decode_int8_matches_the_reference_on_every_mip",
        decode_int8,
    ),
    (
        "decode_on_load_textures_match_the_reference",
        decode_on_load,
    ),
];

/// Stated tolerances, |GPU - reference| over every channel of every texel of every mip.
/// f32: the same operations in another order (4-wide dot products, fused multiply-adds);
/// measured on lavapipe: max 6e-7, mean 9e-8.
pub(crate) const F32_MAX: f32 = 5e-6;
pub(crate) const F32_MEAN: f64 = 5e-7;
/// f16: activations, weights and dot products in binary16 (11-bit significands); measured
/// on lavapipe: max 9.6e-4, mean 1.6e-4.
pub(crate) const F16_MAX: f32 = 4e-3;
pub(crate) const F16_MEAN: f64 = 5e-4;

/// int8: the integer sums are exact on the GPU as on the CPU; what differs is the f32
/// arithmetic around them (the G1 bilinear blend, `sum * scale + bias` possibly fused,
/// hardGELU), and a difference that moves an input across a rounding boundary of the next
/// layer's quantization changes that integer by one; measured on lavapipe: bit-exact (max
/// 0, mean 0: llvmpipe neither fuses nor reorders these).
const INT8_MAX: f32 = 4e-3;
const INT8_MEAN: f64 = 5e-5;

/// A derived channel (format 1.2, `docs/FORMAT.md` §6.6): the error `e` of its inputs,
/// through the square root, whose slope grows without bound as `z` goes to 0, plus 1e-6
/// for the GPU's square root itself. `stored` is the reference's stored value.
pub(crate) fn derived_bound(e: f32, stored: f32) -> f32 {
    let z = 2.0 * stored - 1.0;
    let d = 8.0 * e;
    e + 0.5 * d.sqrt().min(d / z.max(1e-12)) + 1e-6
}

fn runtime(precision: Precision) -> Runtime {
    let g = gpu();
    block_on(Runtime::new(
        &g.device,
        &g.queue,
        &RuntimeOptions {
            precision: Some(precision),
        },
    ))
    .expect("runtime")
}

fn reference_mips(m: &ntc_format::Material) -> Vec<MipImage> {
    let r = ReferenceDecoder::new(m).unwrap();
    (0..m.texture_set.mip_count)
        .map(|mip| r.decode_mip(mip, &Limits::default()).unwrap())
        .collect()
}

fn compare(precision: Precision, max_bound: f32, mean_bound: f64) -> Result<(), Failed> {
    compare_on(&runtime(precision), materials::all(), max_bound, mean_bound)
}

fn compare_on(
    rt: &Runtime,
    materials: Vec<(&'static str, ntc_format::Material)>,
    max_bound: f32,
    mean_bound: f64,
) -> Result<(), Failed> {
    for (name, m) in materials {
        let precision = match m.network.precision {
            ntc_format::WeightPrecision::Int8 => Precision::Int8,
            _ => rt.precision(),
        };
        let gpu_material = block_on(rt.upload(&m))?;
        assert_eq!(gpu_material.precision(), precision);
        let mut worst = 0f32;
        let (mut sum, mut n) = (0f64, 0usize);
        // Derived channels (the last ones) have their own bound and are reported apart.
        let (channels, network) = (
            m.texture_set.channels.len(),
            m.texture_set.network_channels(),
        );
        let mut worst_derived = 0f32;
        for (mip, want) in reference_mips(&m).iter().enumerate() {
            let got = block_on(rt.read_mip(&gpu_material, mip as u32))?;
            assert_eq!(
                (got.width, got.height, got.channels),
                (want.width, want.height, want.channels)
            );
            for (i, (a, b)) in got.data.iter().zip(&want.data).enumerate() {
                let d = (a - b).abs();
                if i % channels >= network {
                    assert!(
                        d <= derived_bound(max_bound, *b),
                        "{name}, {precision:?}: mip {mip} derived value {i} is {a}, reference {b}"
                    );
                    worst_derived = worst_derived.max(d);
                    continue;
                }
                assert!(
                    d <= max_bound,
                    "{name}, {precision:?}: mip {mip} value {i} is {a}, reference {b}"
                );
                worst = worst.max(d);
                sum += f64::from(d);
                n += 1;
            }
        }
        let mean = sum / n as f64;
        let derived = if network < channels {
            format!("; derived channels max {worst_derived:.3e}")
        } else {
            String::new()
        };
        eprintln!(
            "{precision:?} on {}, {name}: max |gpu - reference| {worst:.3e}, mean {mean:.3e} over {n} values{derived}",
            gpu().name
        );
        assert!(mean <= mean_bound, "{name}: mean error {mean:e}");
    }
    Ok(())
}

fn decode_f32() -> Result<(), Failed> {
    compare(Precision::F32, F32_MAX, F32_MEAN)
}

fn decode_f16() -> Result<(), Failed> {
    if !gpu().device.features().contains(wgpu::Features::SHADER_F16) {
        return Err(format!("{} has no SHADER_F16", gpu().name).into());
    }
    compare(Precision::F16, F16_MAX, F16_MEAN)
}

/// int8 materials decode at `Precision::Int8` on a runtime of either float precision.
fn decode_int8() -> Result<(), Failed> {
    let materials = materials::all()
        .into_iter()
        .map(|(name, m)| (name, ntc_tests::to_int8(&m)))
        .chain([(
            "trained 40x24 profile 0.5 for int8, 7 channels",
            materials::trained_int8(),
        )])
        .collect();
    compare_on(&runtime(Precision::F32), materials, INT8_MAX, INT8_MEAN)
}

/// Reads back mip `mip` of a decoded texture as f32 RGBA.
fn read_texture(
    rt: &Runtime,
    texture: &wgpu::Texture,
    encoding: TextureEncoding,
    mip: u32,
) -> Vec<[f32; 4]> {
    let texel = match encoding {
        TextureEncoding::Float16 => 8,
        _ => 4,
    };
    let bytes = read_texture_bytes(rt.device(), rt.queue(), texture, mip);
    bytes
        .chunks_exact(texel)
        .map(|t| match encoding {
            TextureEncoding::Float16 => {
                let h: [half::f16; 4] = bytemuck::pod_read_unaligned(t);
                h.map(half::f16::to_f32)
            }
            _ => [0, 1, 2, 3].map(|i| f32::from(t[i]) / 255.0),
        })
        .collect()
}

fn decode_on_load() -> Result<(), Failed> {
    let rt = runtime(Precision::F32);
    for (name, m) in materials::all() {
        let gpu_material = block_on(rt.upload(&m))?;
        let decoded = block_on(rt.decode_to_textures(&gpu_material))?;
        let reference = reference_mips(&m);
        // Every channel lands exactly once, four or fewer to a texture.
        let mut seen = vec![0; m.texture_set.channels.len()];
        for (k, t) in decoded.textures.iter().enumerate() {
            assert!(!t.channels.is_empty() && t.channels.len() <= 4);
            for (component, &c) in t.channels.iter().enumerate() {
                seen[c] += 1;
                assert_eq!(decoded.location(c).texture, k);
                assert_eq!(decoded.location(c).component, component);
                assert_eq!(
                    t.encoding,
                    TextureEncoding::for_channel(
                        &m.texture_set.channels[c],
                        &m.texture_set.sources
                    )
                );
            }
            assert_eq!(t.texture.mip_level_count(), m.texture_set.mip_count);
            assert_eq!(t.view.texture().format(), t.encoding.storage_format());
        }
        assert!(seen.iter().all(|&s| s == 1), "{name}: {seen:?}");
        let mut worst = 0f32;
        for t in &decoded.textures {
            // 8-bit: rounding to 1/255 (half a step) plus the f32 path's error; 16-bit float:
            // one ulp of binary16 below 1 (2^-11: Vulkan lets the conversion truncate).
            let bound = match t.encoding {
                TextureEncoding::Float16 => 1.0 / 2048.0 + 1e-4,
                _ => 0.5 / 255.0 + 1e-4,
            };
            for (mip, want) in reference.iter().enumerate() {
                let got = read_texture(&rt, &t.texture, t.encoding, mip as u32);
                for (i, texel) in got.iter().enumerate() {
                    for (component, &v) in texel.iter().enumerate() {
                        let expected = match t.channels.get(component) {
                            Some(&c) => want.data[i * want.channels as usize + c],
                            None if component == 3 => 1.0,
                            None => 0.0,
                        };
                        let d = (v - expected).abs();
                        worst = worst.max(d / bound);
                        assert!(
                            d <= bound,
                            "{name}: {:?} texture, mip {mip}, texel {i}, component {component}: {v} vs {expected}",
                            t.encoding
                        );
                    }
                }
            }
        }
        eprintln!(
            "{name}: {} textures ({}), {} bytes decoded vs {} compressed; worst error {:.2} of its bound",
            decoded.textures.len(),
            decoded
                .textures
                .iter()
                .map(|t| format!("{:?}", t.encoding))
                .collect::<Vec<_>>()
                .join(", "),
            decoded.memory_bytes(),
            gpu_material.memory_bytes(),
            worst
        );
    }
    Ok(())
}
