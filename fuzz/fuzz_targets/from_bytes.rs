//! Any bytes: `Material::from_bytes` must return, never panic, and stay within its limits;
//! whatever it accepts must write back and decode.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ntc_format::{Limits, Material, ReferenceDecoder};

fuzz_target!(|data: &[u8]| {
    let limits = Limits {
        max_alloc: 64 << 20,
        ..Limits::default()
    };
    if let Ok(material) = Material::from_bytes(data, &limits) {
        let bytes = material.to_bytes().expect("an accepted material writes");
        let again = Material::from_bytes(&bytes, &limits).expect("and reads back");
        assert_eq!(again, material);
        let decoder = ReferenceDecoder::new(&material).expect("and decodes");
        let mut texel = vec![0.0; decoder.channel_count()];
        let t = &material.texture_set;
        let last = t.mip_count - 1;
        let (w, h) = t.mip_size(last);
        decoder.decode_texel(last, w - 1, h - 1, &mut texel);
        decoder.decode_texel(0, 0, 0, &mut texel);
        assert!(texel.iter().all(|v| (0.0..=1.0).contains(v)));
    }
});
