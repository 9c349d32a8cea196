//! KTX2 and DDS files read back by independent readers (`ktx2`, `ddsfile`, `zstd`).

use super::*;
use crate::tools::baseline::encode_mips as encode;
use ntc_format::{
    Addressing, Channel, ColorSpace, Derivation, OutputMapping, SampleFormat, Semantic, SourceMap,
    TextureSet,
};

/// A 20x12 set (mips 10x6, 5x3, 2x1, 1x1: padding on every mip but the first): sRGB
/// colour, a normal map (z derived when `derived`) and a mask.
fn set(derived: bool) -> (TextureSet, Vec<Vec<f32>>) {
    let channel = |name: &str, semantic, srgb: bool, source: u8, component: u8| Channel {
        name: name.into(),
        semantic,
        color_space: if srgb {
            ColorSpace::Srgb
        } else {
            ColorSpace::Linear
        },
        source: Some(source),
        component,
        mapping: OutputMapping::default(),
        derived: None,
    };
    let mut channels = vec![
        channel("color.r", Semantic::Albedo, true, 0, 0),
        channel("color.g", Semantic::Albedo, true, 0, 1),
        channel("color.b", Semantic::Albedo, true, 0, 2),
        channel("normal.x", Semantic::Normal, false, 1, 0),
        channel("normal.y", Semantic::Normal, false, 1, 1),
        channel("mask", Semantic::Mask, false, 2, 0),
        channel("normal.z", Semantic::Normal, false, 1, 2),
    ];
    if derived {
        channels[6].derived = Some(Derivation::NormalZ { x: 3, y: 4 });
        channels[6].mapping = OutputMapping {
            scale: 0.5,
            offset: 0.5,
        };
    }
    let source = |name: &str, components| SourceMap {
        name: name.into(),
        components,
        sample_format: SampleFormat::U8,
        inverted: 0,
    };
    let t = TextureSet {
        width: 20,
        height: 12,
        mip_count: 5,
        addressing: Addressing::Wrap,
        channels,
        sources: vec![
            source("m_color.png", 3),
            source("m_normal.png", 3),
            source("m_mask.png", 1),
        ],
    };
    let mips = (0..5)
        .map(|m| {
            let (w, h) = t.mip_size(m);
            let mut data = Vec::new();
            for y in 0..h {
                for x in 0..w {
                    let f = |k: u32| ((x * 7 + y * 13 + k * 31 + m) % 17) as f32 / 16.0;
                    let mut texel = [f(0), f(1), f(2), 0.3 + 0.4 * f(3), 0.5, f(5), 0.0];
                    texel[6] = 0.9;
                    t.derive(&mut texel);
                    data.extend(texel);
                }
            }
            data
        })
        .collect();
    (t, mips)
}

#[test]
fn ktx2_files_read_back_with_their_format_size_and_every_mip() {
    for (profile, derived) in [
        (BcProfile::Medium, false),
        (BcProfile::High, true),
        (BcProfile::HighNormals, false),
    ] {
        let (t, mips) = set(derived);
        let e = encode(&t, &mips, profile);
        let expect: &[(BcFormat, bool)] = match profile {
            BcProfile::Medium => &[
                (BcFormat::Bc1, true),
                (BcFormat::Bc7, false),
                (BcFormat::Bc4, false),
            ],
            BcProfile::High => &[
                (BcFormat::Bc7, true),
                (BcFormat::Bc5, false),
                (BcFormat::Bc4, false),
            ],
            BcProfile::HighNormals => &[
                (BcFormat::Bc7, true),
                (BcFormat::Bc5, false),
                (BcFormat::Bc4, false),
                (BcFormat::Bc4, false),
            ],
            BcProfile::HighAdaptive => unreachable!("not in the list above"),
        };
        assert_eq!(e.textures.len(), expect.len());
        for (texture, &(format, srgb)) in e.textures.iter().zip(expect) {
            assert_eq!(
                (texture.format, texture.srgb),
                (format, srgb),
                "{}",
                texture.name
            );
            let bytes = Container::Ktx2(Supercompression::None)
                .bytes(texture, 20, 12)
                .unwrap();
            let r = ktx2::Reader::new(&bytes[..]).expect("a valid KTX2 file");
            let h = r.header();
            assert_eq!(h.format.map(|f| f.value()), Some(format.vk_format(srgb)));
            assert_eq!((h.pixel_width, h.pixel_height, h.level_count), (20, 12, 5));
            assert_eq!((h.pixel_depth, h.layer_count, h.face_count), (0, 0, 1));
            assert!(h.supercompression_scheme.is_none());
            let model = match format {
                BcFormat::Bc1 => ktx2::ColorModel::BC1A,
                BcFormat::Bc3 => ktx2::ColorModel::BC3,
                BcFormat::Bc4 => ktx2::ColorModel::BC4,
                BcFormat::Bc5 => ktx2::ColorModel::BC5,
                BcFormat::Bc7 => ktx2::ColorModel::BC7,
            };
            assert_eq!(r.color_model(), Some(model));
            let tf = if srgb {
                ktx2::TransferFunction::SRGB
            } else {
                ktx2::TransferFunction::Linear
            };
            assert_eq!(r.transfer_function(), Some(tf));
            assert!(r.writer().is_some_and(|w| w.starts_with("ntc-rs")));
            let levels: Vec<&[u8]> = r.levels().map(|l| l.data).collect();
            assert_eq!(levels.len(), 5);
            for (m, level) in levels.iter().enumerate() {
                assert_eq!(*level, &texture.mips[m][..], "{} mip {m}", texture.name);
                let (w, h) = t.mip_size(m as u32);
                assert_eq!(level.len() as u64, format.image_bytes(w, h));
            }
            // Smallest mip first in the file, each at a multiple of the block size.
            let offset = |l: &[u8]| l.as_ptr() as usize - bytes.as_ptr() as usize;
            for m in 1..5 {
                assert!(offset(levels[m]) < offset(levels[m - 1]));
            }
            assert!(levels.iter().all(|l| offset(l) % format.block_bytes() == 0));
            assert_eq!(offset(levels[0]) + levels[0].len(), bytes.len());
        }
    }
}

/// Zstandard-supercompressed KTX2: each level inflates to the uncompressed file's blocks,
/// with the lengths and the unsized DFD the specification asks for.
#[test]
fn zstd_ktx2_levels_inflate_to_the_uncompressed_files_blocks() {
    let (t, mips) = set(true);
    let e = encode(&t, &mips, BcProfile::High);
    for texture in &e.textures {
        let plain = Container::Ktx2(Supercompression::None);
        let plain = plain.bytes(texture, 20, 12).unwrap();
        let plain = ktx2::Reader::new(&plain[..]).unwrap();
        for level in [0, 3, 19] {
            let sc = Supercompression::Zstd(level);
            let bytes = Container::Ktx2(sc).bytes(texture, 20, 12).unwrap();
            let r = ktx2::Reader::new(&bytes[..]).expect("a valid KTX2 file");
            let h = r.header();
            let zstd = Some(ktx2::SupercompressionScheme::Zstandard);
            assert_eq!(h.supercompression_scheme, zstd);
            assert_eq!(h.format, plain.header().format);
            assert_eq!(r.basic_dfd().unwrap().bytes_planes, [0; 8]);
            assert_eq!(r.color_model(), plain.color_model());
            assert_eq!(r.transfer_function(), plain.transfer_function());
            assert_eq!(r.levels().len(), plain.levels().len());
            for (m, (z, p)) in r.levels().zip(plain.levels()).enumerate() {
                assert_eq!(z.uncompressed_byte_length, p.data.len() as u64);
                let inflated = zstd::decode_all(z.data).unwrap();
                assert_eq!(inflated, p.data, "{} mip {m}", texture.name);
            }
        }
    }
}

#[test]
fn supercompression_parses_levels_and_none() {
    assert_eq!("none".parse(), Ok(Supercompression::None));
    assert_eq!("0".parse(), Ok(Supercompression::Zstd(0)));
    assert_eq!("22".parse(), Ok(Supercompression::Zstd(22)));
    for bad in ["23", "fast", ""] {
        let e = bad.parse::<Supercompression>().unwrap_err();
        assert!(e.contains("not a zstd level"), "{e}");
    }
}

#[test]
fn dds_files_read_back_with_their_format_size_and_every_mip() {
    let (t, mips) = set(false);
    for profile in BcProfile::ALL {
        let e = encode(&t, &mips, profile);
        for texture in &e.textures {
            let bytes = Container::Dds.bytes(texture, 20, 12).unwrap();
            let dds = ddsfile::Dds::read(&bytes[..]).expect("a valid DDS file");
            let format = dds.get_dxgi_format().expect("a DX10 header");
            assert_eq!(format as u32, texture.format.dxgi_format(texture.srgb));
            assert_eq!((dds.get_width(), dds.get_height()), (20, 12));
            assert_eq!(dds.get_num_mipmap_levels(), 5);
            assert_eq!(dds.get_data(0).unwrap(), &texture.mips.concat()[..]);
        }
    }
}

#[test]
fn wrong_mip_sizes_are_refused() {
    let (t, mips) = set(false);
    let mut e = encode(&t, &mips, BcProfile::High);
    let texture = &mut e.textures[0];
    texture.mips[2].pop();
    for c in [Container::Ktx2(Supercompression::DEFAULT), Container::Dds] {
        let err = c.bytes(texture, 20, 12).unwrap_err().to_string();
        assert!(err.contains("mip 2 (5x3)"), "{err}");
    }
    texture.mips.clear();
    assert!(
        Container::Ktx2(Supercompression::None)
            .bytes(texture, 20, 12)
            .is_err()
    );
}
