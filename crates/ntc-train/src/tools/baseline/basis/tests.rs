//! The Basis Universal baselines: layouts, transcoded sizes, the channels each texture's
//! transcode carries, and the two rates.

use super::*;
use crate::io::load::{Mip, mip_chain};
use crate::tools::baseline::tests::material;
use ntc_format::ColorSpace;

/// `material`'s channels `keep` only, as a set whose maps are the same source maps (so a
/// normal map of two channels is a two-component map).
fn subset(keep: &[usize], sources: &[(&str, u8)]) -> TextureSetData {
    let full = material(64, 48);
    let c = full.channel_count();
    let data: Vec<f32> = full.mips[0]
        .data
        .chunks_exact(c)
        .flat_map(|t| keep.iter().map(move |&i| t[i]))
        .collect();
    let mut channels: Vec<_> = keep.iter().map(|&i| full.channels[i].clone()).collect();
    // Sources renumbered in order of first use.
    let mut order: Vec<usize> = Vec::new();
    for ch in &mut channels {
        if !order.contains(&ch.source) {
            order.push(ch.source);
        }
        ch.source = order.iter().position(|&s| s == ch.source).unwrap();
    }
    let sources = sources
        .iter()
        .map(|&(name, components)| ntc_format::SourceMap {
            name: name.into(),
            components,
            sample_format: ntc_format::SampleFormat::U8,
            inverted: 0,
        })
        .collect();
    TextureSetData {
        width: full.width,
        height: full.height,
        mips: mip_chain(
            Mip {
                width: full.width,
                height: full.height,
                data,
            },
            keep.len(),
        ),
        channels,
        sources,
    }
}

#[test]
fn each_mode_transcodes_to_its_profiles_formats_with_every_channel_in_place() {
    let mut set = material(64, 48);
    for ch in &mut set.channels[..3] {
        ch.color_space = ColorSpace::Srgb;
    }
    for (mode, formats) in [
        (BasisMode::Uastc, ["BC7", "BC7", "BC4"]),
        (BasisMode::Etc1s, ["BC1", "BC7", "BC4"]),
    ] {
        let e = encode(&set, mode).unwrap();
        let got: Vec<&str> = e.textures.iter().map(|t| t.bc.format.name()).collect();
        assert_eq!(got, formats, "{mode:?}");
        assert!(e.textures[0].bc.srgb, "sRGB colour is flagged sRGB");
        // Each texture: a valid .basis file of every mip, and blocks of every mip's size;
        // the same bytes in memory as the BC profile it follows.
        let bc = crate::tools::baseline::encode(&set, mode.layout());
        for (t, b) in e.textures.iter().zip(&bc.textures) {
            let transcoder = Transcoder::new();
            assert!(
                transcoder.validate_header(&t.file),
                "{mode:?} {}",
                t.bc.name
            );
            assert_eq!(
                transcoder.image_level_count(&t.file, 0),
                set.mips.len() as u32
            );
            assert_eq!(t.bc.mips.len(), set.mips.len());
            for (m, (ours, theirs)) in t.bc.mips.iter().zip(&b.mips).enumerate() {
                assert_eq!(ours.len(), theirs.len(), "{mode:?} {} mip {m}", t.bc.name);
            }
        }
        // Every channel comes back where it belongs (a swapped or lost component would be
        // far below this on these smooth maps).
        let q = eval::quality(&set, &e.decoded);
        for (c, p) in q.psnr_per_channel.iter().enumerate() {
            assert!(*p > 28.0, "{mode:?} channel {c}: {p:.2} dB");
        }
    }
}

#[test]
fn two_channel_maps_are_bc5_x_and_y() {
    // Normal x, y as one two-component map, and roughness.
    let set = subset(&[3, 4, 6], &[("t_normal.png", 2), ("t_roughness.png", 1)]);
    for mode in BasisMode::ALL {
        let e = encode(&set, mode).unwrap();
        let got: Vec<&str> = e.textures.iter().map(|t| t.bc.format.name()).collect();
        assert_eq!(got, ["BC5", "BC4"], "{mode:?}");
        let q = eval::quality(&set, &e.decoded);
        for (c, p) in q.psnr_per_channel.iter().enumerate() {
            assert!(*p > 28.0, "{mode:?} channel {c}: {p:.2} dB");
        }
    }
}

#[test]
fn the_rates_are_the_shipped_files_and_the_blocks() {
    let set = material(64, 48);
    for mode in BasisMode::ALL {
        let m = measure("m", &set, mode).unwrap();
        let e = encode(&set, mode).unwrap();
        let files: u64 = e.textures.iter().map(|t| t.file.len() as u64).sum();
        let blocks: u64 = e.textures.iter().map(|t| t.bc.bytes()).sum();
        assert_eq!(m.memory_bytes, blocks);
        assert_eq!(m.bytes, m.disk_bytes);
        match mode {
            // UASTC ships zstd'd: smaller than its files (RDO makes them compressible).
            BasisMode::Uastc => assert!(m.disk_bytes < files, "{} of {files}", m.disk_bytes),
            BasisMode::Etc1s => assert_eq!(m.disk_bytes, files),
        }
        assert!(m.seconds.is_some());
        assert_eq!(m.codec.label(), format!("Basis {}", source_format(mode)));
        assert!(
            m.textures
                .iter()
                .all(|t| t.format.starts_with(source_format(mode)))
        );
    }
}

#[test]
fn a_set_basisu_cannot_encode_is_an_error_that_says_why() {
    let set = material(16385, 4);
    for mode in BasisMode::ALL {
        let e = measure("wide", &set, mode).unwrap_err().to_string();
        assert!(e.contains("16384") && e.contains("16385x4"), "{e}");
    }
}
