//! The baseline's encodes: sizes, decoded values, splits and the adaptive choice.

use super::*;
use crate::eval;
use crate::io::load::synthetic_set;
use crate::io::load::{ChannelInfo, Mip, mip_chain};
use ntc_format::{ColorSpace, SampleFormat, Semantic, SourceMap};

/// A `w x h` set like a real material: correlated colour (3), the normal map of a
/// smooth height field (3), and roughness (1).
pub(super) fn material(w: u32, h: u32) -> TextureSetData {
    use std::f32::consts::TAU;
    let mut data = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
            let f = 0.5 + 0.3 * (TAU * (u + 0.5 * v)).sin() * (TAU * v).cos();
            let (dx, dy) = ((TAU * u).cos() * 0.4, (TAU * 2.0 * v).sin() * 0.4);
            let n = (dx * dx + dy * dy + 1.0).sqrt();
            data.extend([f, 0.8 * f + 0.1, 0.6 * f + 0.2]);
            data.extend([0.5 + 0.5 * dx / n, 0.5 + 0.5 * dy / n, 0.5 + 0.5 / n]);
            data.push(0.3 + 0.4 * (TAU * (2.0 * u - v)).sin().abs());
        }
    }
    let base = TextureSetData {
        width: w,
        height: h,
        channels: vec![],
        sources: vec![],
        mips: mip_chain(
            Mip {
                width: w,
                height: h,
                data,
            },
            7,
        ),
    };
    let kinds = [
        (Semantic::Albedo, 0, 0),
        (Semantic::Albedo, 0, 1),
        (Semantic::Albedo, 0, 2),
        (Semantic::Normal, 1, 0),
        (Semantic::Normal, 1, 1),
        (Semantic::Normal, 1, 2),
        (Semantic::Roughness, 2, 0),
    ];
    let channels = kinds
        .iter()
        .enumerate()
        .map(|(i, &(semantic, source, component))| ChannelInfo {
            name: format!("c{i}"),
            semantic,
            color_space: ColorSpace::Linear,
            source,
            component,
            derived: None,
        })
        .collect();
    let source = |name: &str, components| SourceMap {
        name: name.into(),
        components,
        sample_format: SampleFormat::U8,
        inverted: 0,
    };
    TextureSetData {
        channels,
        sources: vec![
            source("t_color.png", 3),
            source("t_normal.png", 3),
            source("t_roughness.png", 1),
        ],
        ..base
    }
}

fn blocks(w: u32, h: u32) -> u64 {
    u64::from(w.div_ceil(4) * h.div_ceil(4))
}

#[test]
fn sizes_count_every_block_of_every_mip() {
    let set = material(16, 8);
    for profile in BcProfile::ALL {
        let e = encode(&set, profile);
        assert_eq!(e.textures.len(), 3);
        let per_texel: u64 = e
            .textures
            .iter()
            .map(|t| t.format.block_bytes() as u64)
            .sum();
        let blocks_all: u64 = set.mips.iter().map(|m| blocks(m.width, m.height)).sum();
        // 16x8, 8x4, 4x2, 2x1, 1x1: 8 + 2 + 1 + 1 + 1 blocks.
        assert_eq!(blocks_all, 13);
        assert_eq!(e.bytes(), per_texel * blocks_all);
        let bppc = e.bytes() as f64 * 8.0 / (16.0 * 8.0 * 7.0);
        assert_eq!(e.bppc(&set), bppc);
    }
    // Medium: BC1 + BC7 + BC4 = 8 + 16 + 8 bytes a block; high: 16 + 16 + 8.
    assert_eq!(encode(&set, BcProfile::Medium).bytes(), 32 * 13);
    assert_eq!(encode(&set, BcProfile::High).bytes(), 40 * 13);
}

#[test]
fn decoded_values_are_close_and_padding_is_cropped() {
    // Odd sizes: every mip but 1x1 needs padding on some side.
    let set = material(37, 21);
    for profile in BcProfile::ALL {
        let e = encode(&set, profile);
        assert_eq!(e.decoded.len(), set.mips.len());
        for (mip, d) in set.mips.iter().zip(&e.decoded) {
            assert_eq!(mip.data.len(), d.len());
        }
        let q = eval::quality(&set, &e.decoded);
        // Smooth content: every format is well above 35 dB, and none is lossless.
        assert!(
            q.psnr > 35.0 && q.psnr.is_finite(),
            "{profile:?}: {}",
            q.psnr
        );
        for (i, p) in q.psnr_per_channel.iter().enumerate() {
            assert!(*p > 33.0 && p.is_finite(), "{profile:?} channel {i}: {p}");
        }
    }
    let medium = eval::quality(&set, &encode(&set, BcProfile::Medium).decoded);
    let high = eval::quality(&set, &encode(&set, BcProfile::High).decoded);
    // BC7 colour beats BC1 colour; the other maps have the same formats.
    let colour = |q: &eval::Quality| q.psnr_per_channel[..3].iter().sum::<f64>() / 3.0;
    assert!(colour(&high) > colour(&medium) + 1.0, "{high:?} {medium:?}");
    assert_eq!(high.psnr_per_channel[3..], medium.psnr_per_channel[3..]);
}

#[test]
fn flat_maps_decode_exactly() {
    // A constant 8-bit value is representable by BC1 endpoints only if it is on the
    // 5:6:5 grid; BC4 and BC7 hold any 8-bit constant.
    let (w, h) = (12, 8);
    let value = 100.0 / 255.0;
    let data = vec![value; (w * h) as usize];
    let set = TextureSetData {
        width: w,
        height: h,
        channels: vec![ChannelInfo {
            name: "mask".into(),
            semantic: Semantic::Mask,
            color_space: ColorSpace::Linear,
            source: 0,
            component: 0,
            derived: None,
        }],
        sources: vec![],
        mips: mip_chain(
            Mip {
                width: w,
                height: h,
                data,
            },
            1,
        ),
    };
    let e = encode(&set, BcProfile::High);
    assert_eq!(e.textures[0].format, BcFormat::Bc4);
    assert_eq!(e.textures[0].name, "source 0");
    for d in &e.decoded {
        for v in d {
            assert!((v - value).abs() < 1e-6, "{v}");
        }
    }
}

#[test]
fn maps_of_more_than_four_channels_are_split() {
    let set = synthetic_set(8, 8, 9);
    let e = encode(&set, BcProfile::Medium);
    let layout: Vec<(usize, BcFormat)> = e
        .textures
        .iter()
        .map(|t| (t.channels.len(), t.format))
        .collect();
    assert_eq!(
        layout,
        [(4, BcFormat::Bc3), (4, BcFormat::Bc3), (1, BcFormat::Bc4)]
    );
    assert_eq!(e.textures[1].name, "synthetic.png[4..]");
}

#[test]
fn adaptive_keeps_bc7_for_steep_gradients_and_splits_noise() {
    // Steep, smooth normals: x, y and z move together through 16 values in every 4x4
    // block, which BC7's 4-bit indices along one line hold and BC4's 3-bit ones do not.
    let mut steep = material(32, 16);
    for (i, texel) in steep.mips[0].data.chunks_exact_mut(7).enumerate() {
        let (x, y) = (i % 32, i / 32);
        let ramp = ((x % 4) + 4 * (y % 4)) as f32 / 15.0;
        texel[3..6].copy_from_slice(&[0.2 + 0.6 * ramp, 0.7 - 0.4 * ramp, 0.6 + 0.3 * ramp]);
    }
    steep.mips = mip_chain(steep.mips[0].clone(), 7);
    // Independent noise in x, y and z: what BC7's shared endpoints hold worst.
    let mut noisy = material(32, 16);
    let mut seed = 0x9e37_79b9_u32;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        (seed >> 8) as f32 / (1u32 << 24) as f32
    };
    for texel in noisy.mips[0].data.chunks_exact_mut(7) {
        for v in &mut texel[3..6] {
            *v = (*v + 0.25 * (next() - 0.5)).clamp(0.0, 1.0);
        }
    }
    noisy.mips = mip_chain(noisy.mips[0].clone(), 7);
    for (set, split) in [(&steep, false), (&noisy, true)] {
        let adaptive = encode(set, BcProfile::HighAdaptive);
        let like = if split {
            BcProfile::HighNormals
        } else {
            BcProfile::High
        };
        let expected = encode(set, like);
        let formats = |e: &BcEncoded| -> Vec<(String, BcFormat, Vec<usize>)> {
            e.textures
                .iter()
                .map(|t| (t.name.clone(), t.format, t.channels.clone()))
                .collect()
        };
        // The rule, checked from the outside: the normal map's error at mip 0 both
        // ways.
        let normal_error = |e: &BcEncoded| {
            let (w, c) = (set.width as usize, 7);
            set.mips[0]
                .data
                .chunks_exact(c)
                .zip(e.decoded[0].chunks_exact(c))
                .take(w * set.height as usize)
                .map(|(a, b)| {
                    (3..6)
                        .map(|k| {
                            let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as i64;
                            (q(a[k]) - q(b[k])).pow(2) as u64
                        })
                        .sum::<u64>()
                })
                .sum::<u64>()
        };
        let bc7 = normal_error(&encode(set, BcProfile::High));
        let pair = normal_error(&encode(set, BcProfile::HighNormals));
        assert_eq!(
            ntc_format::bc::prefer_split(bc7, pair, u64::from(set.width * set.height) * 3),
            split,
            "BC7 {bc7}, BC5 + BC4 {pair}"
        );
        assert_eq!(formats(&adaptive), formats(&expected), "split {split}");
        assert_eq!(adaptive.decoded, expected.decoded);
        assert_eq!(adaptive.profile, BcProfile::HighAdaptive);
    }
}
