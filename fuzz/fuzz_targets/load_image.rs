//! Hostile image bytes (PNG, JPEG, TGA, EXR: the format is guessed from the bytes, as
//! `ntc compress` does) through the trainer's loading path, `ntc_train::io::load::load`: it must
//! return, never panic, and stay within its decoding limit (lowered under `cfg(fuzzing)`).
//! Whatever it accepts must be a texture set of stored values in `[0, 1]` with its full
//! mip chain.
#![no_main]

use std::path::PathBuf;

use libfuzzer_sys::fuzz_target;
use ntc_format::ColorSpace;
use ntc_train::io::load::{LoadOptions, MapKind, MapSpec, NormalZ, load};

fuzz_target!(|data: &[u8]| {
    // The first byte picks how the map is read; the rest is the file. Bits 0-1: channels
    // taken, 2: sRGB, 3: DirectX normal (inverted green), 4-5: the file's extension (the
    // format is guessed from the bytes first, the extension only decides for TGA, which has
    // no signature), 6: the kind of map, 7: downsample (Lanczos) to at most 5 texels.
    let Some((&how, image)) = data.split_first() else {
        return;
    };
    let ext = ["png", "jpg", "tga", "exr"][usize::from(how >> 4 & 3)];
    let path = PathBuf::from(format!("/dev/shm/ntc-fuzz-{}.{ext}", std::process::id()));
    std::fs::write(&path, image).expect("a temporary file");
    let spec = MapSpec {
        path: path.clone(),
        kind: if how & 0x40 != 0 { MapKind::Normal } else { MapKind::Roughness },
        channels: usize::from(how & 3) + 1,
        color_space: if how & 4 != 0 { ColorSpace::Srgb } else { ColorSpace::Linear },
        inverted: if how & 8 != 0 { 0b010 } else { 0 },
    };
    let options = LoadOptions {
        normal_y_down: how & 8 != 0,
        resize: false,
        max_size: (how & 0x80 != 0).then_some(5),
        // A three-channel normal map gets its z derived (and moved last) under this bit.
        normal_z: if how & 0x10 != 0 { NormalZ::Derived } else { NormalZ::Stored },
    };
    if let Ok(set) = load(&[spec.clone()], &options) {
        assert_eq!(set.channel_count(), spec.channels);
        assert_eq!(
            set.mips.len() as u32,
            ntc_format::full_mip_count(set.width, set.height)
        );
        for mip in &set.mips {
            let texels = mip.width as usize * mip.height as usize;
            assert_eq!(mip.data.len(), texels * spec.channels);
            assert!(mip.data.iter().all(|v| (0.0..=1.0).contains(v)), "stored values");
        }
    }
});
