//! Write/read round trips, writer validation and atomic file output.

use ntc_format::*;
use ntc_tests::golden_material;

#[test]
fn golden_material_round_trips_bit_exactly() {
    let m = golden_material();
    let bytes = m.to_bytes().unwrap();
    let back = Material::from_bytes(&bytes, &Limits::default()).unwrap();
    assert_eq!(back, m);
    assert_eq!(back.to_bytes().unwrap(), bytes);
}

#[test]
fn f32_weights_and_unknown_codes_round_trip() {
    let mut m = golden_material();
    m.network.precision = WeightPrecision::F32;
    m.network.layers[0].weights[0] = 0.1; // not representable in f16
    m.texture_set.channels[5].semantic = Semantic::Unknown(200);
    m.texture_set.channels[5].color_space = ColorSpace::Unknown(9);
    m.texture_set.sources[2].sample_format = SampleFormat::Unknown(42);
    m.texture_set.addressing = Addressing::Clamp;
    let back = Material::from_bytes(&m.to_bytes().unwrap(), &Limits::default()).unwrap();
    assert_eq!(back, m);
    assert_eq!(back.network.layers[0].weights[0], 0.1);
}

#[test]
fn int8_weights_round_trip_as_format_1_1() {
    let f16 = golden_material();
    let m = ntc_tests::to_int8(&f16);
    let bytes = m.to_bytes().unwrap();
    let back = Material::from_bytes(&bytes, &Limits::default()).unwrap();
    assert_eq!(back, m);
    assert_eq!(back.to_bytes().unwrap(), bytes);
    // The minor version says what the file needs: 1.1 for int8, 1.0 otherwise.
    assert_eq!(u16::from_le_bytes([bytes[10], bytes[11]]), 1);
    let f16_bytes = f16.to_bytes().unwrap();
    assert_eq!(u16::from_le_bytes([f16_bytes[10], f16_bytes[11]]), 0);
    // Integers in -127..=127, one scale per output, and the payload the layers declare.
    for (l, (f, q)) in f16
        .network
        .layers
        .iter()
        .zip(&back.network.layers)
        .enumerate()
    {
        let scales = q.int8.as_ref().unwrap();
        assert_eq!(scales.row_scales.len(), q.outputs as usize);
        // Layer 0 keeps its last input (the LOD) in f32, the others none.
        let floats = scales.float_inputs as usize;
        assert_eq!(floats, usize::from(l == 0));
        let n_int = q.inputs as usize - floats;
        // Dequantized, each integer weight is within half a step of the float one, and the
        // float inputs' weights are the float ones.
        for ((frow, qrow), &rs) in f
            .weights
            .chunks(f.inputs as usize)
            .zip(q.weights.chunks(q.inputs as usize))
            .zip(&scales.row_scales)
        {
            let ints = &qrow[..n_int];
            assert!(ints.iter().all(|w| w.fract() == 0.0 && w.abs() <= 127.0));
            assert!(
                ints.iter().any(|w| w.abs() == 127.0),
                "each row's largest is 127"
            );
            let step = rs * scales.input_scale;
            for (&a, &b) in frow.iter().zip(ints) {
                assert!(
                    (a - b * step).abs() <= 0.5 * step * (1.0 + 1e-5),
                    "{a} vs {b} x {step}"
                );
            }
            assert_eq!(&frow[n_int..], &qrow[n_int..]);
        }
    }
    let mlpw: u64 = back
        .network
        .layers
        .iter()
        .map(|l| {
            let f = l.int8.as_ref().unwrap().float_inputs;
            WeightPrecision::Int8.layer_bytes(l.inputs, l.outputs, f)
        })
        .sum();
    let (_, _, sections) = ntc_tests::split_sections(&bytes);
    let payload = sections
        .iter()
        .find(|s| &s.tag == b"MLPW")
        .unwrap()
        .payload
        .len() as u64;
    assert_eq!(
        payload,
        4 + 8 * back.network.layers.len() as u64 + mlpw,
        "§4.1's length"
    );
    let f16_mlpw: u64 = f16
        .network
        .layers
        .iter()
        .map(|l| WeightPrecision::F16.layer_bytes(l.inputs, l.outputs, 0))
        .sum();
    assert!(mlpw < f16_mlpw, "int8 {mlpw} bytes, f16 {f16_mlpw}");
}

#[test]
fn the_writer_refuses_int8_values_it_cannot_store() {
    let m = ntc_tests::to_int8(&golden_material());
    let mut bad = m.clone();
    bad.network.layers[0].weights[0] = 0.5;
    assert!(
        bad.to_bytes()
            .unwrap_err()
            .to_string()
            .contains("not an integer")
    );
    let mut bad = m.clone();
    bad.network.layers[0].weights[0] = -128.0;
    assert!(
        bad.to_bytes()
            .unwrap_err()
            .to_string()
            .contains("-127..=127")
    );
    let mut bad = m.clone();
    bad.network.layers[1].int8 = None;
    assert!(
        bad.to_bytes()
            .unwrap_err()
            .to_string()
            .contains("no int8 scales")
    );
    let mut bad = golden_material();
    bad.network.layers[0].int8 = m.network.layers[0].int8.clone();
    assert!(
        bad.to_bytes()
            .unwrap_err()
            .to_string()
            .contains("int8 scales")
    );
}

#[test]
fn f16_storage_rounds_to_nearest() {
    let mut m = golden_material();
    m.network.layers[0].weights[0] = 0.1;
    let back = Material::from_bytes(&m.to_bytes().unwrap(), &Limits::default()).unwrap();
    let w = back.network.layers[0].weights[0];
    assert_eq!(w, half::f16::from_f32(0.1).to_f32());
    assert!((w - 0.1).abs() < 1e-4);
}

#[test]
fn one_texel_material_round_trips_and_decodes() {
    let mut m = golden_material();
    m.texture_set.width = 1;
    m.texture_set.height = 1;
    m.texture_set.mip_count = 1;
    m.latents.levels.truncate(1);
    m.latents.levels[0].last_mip = 0;
    let back = Material::from_bytes(&m.to_bytes().unwrap(), &Limits::default()).unwrap();
    assert_eq!(back, m);
    let image = ReferenceDecoder::new(&back)
        .unwrap()
        .decode_mip(0, &Limits::default())
        .unwrap();
    assert_eq!((image.width, image.height, image.data.len()), (1, 1, 6));
    assert!(image.data.iter().all(|v| (0.0..=1.0).contains(v)));
}

#[test]
fn the_writer_refuses_inconsistent_materials() {
    type Edit = Box<dyn Fn(&mut Material)>;
    let cases: Vec<(&str, Edit)> = vec![
        (
            "layer inputs",
            Box::new(|m| m.network.layers[0].inputs += 1),
        ),
        (
            "network outputs",
            Box::new(|m| m.texture_set.channels.pop().map(drop).unwrap()),
        ),
        (
            "mip coverage",
            Box::new(|m| m.latents.levels[1].last_mip = 2),
        ),
        ("mip count", Box::new(|m| m.texture_set.mip_count = 5)),
        (
            "code range",
            Box::new(|m| m.latents.levels[0].g0.codes[0] = 4),
        ),
        (
            "code count",
            Box::new(|m| m.latents.levels[0].g1.codes.push(0)),
        ),
        (
            "channel source",
            Box::new(|m| m.texture_set.channels[0].source = Some(9)),
        ),
        (
            "channel component",
            Box::new(|m| m.texture_set.channels[5].component = 1),
        ),
        (
            "shared component",
            Box::new(|m| m.texture_set.channels[1].component = 0),
        ),
        (
            "grid channels",
            Box::new(|m| {
                let g = &mut m.latents.levels[1].g0;
                g.channels = 5;
                g.codes = vec![0; 10];
            }),
        ),
        (
            "nan weight",
            Box::new(|m| m.network.layers[1].biases[0] = f32::NAN),
        ),
        (
            "f16 overflow",
            Box::new(|m| m.network.layers[1].biases[0] = 1e6),
        ),
        (
            "nan mapping",
            Box::new(|m| m.texture_set.channels[0].mapping.scale = f32::INFINITY),
        ),
        (
            "long name",
            Box::new(|m| m.texture_set.channels[0].name = "x".repeat(2000)),
        ),
        (
            "inverted mask",
            Box::new(|m| m.texture_set.sources[2].inverted = 0b10),
        ),
    ];
    for (what, edit) in cases {
        let mut m = golden_material();
        edit(&mut m);
        let err = m.to_bytes().expect_err(what);
        assert!(!err.to_string().is_empty(), "{what}");
        assert!(
            ReferenceDecoder::new(&m).is_err(),
            "{what}: decoder accepted it"
        );
    }
}

#[test]
fn files_are_written_atomically() {
    let dir = std::env::temp_dir().join(format!("ntc-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.ntc");
    let m = golden_material();
    m.write_to_path(&path).unwrap();
    assert_eq!(
        Material::read_from_path(&path, &Limits::default()).unwrap(),
        m
    );

    // A failed write (an invalid material) leaves the existing file as it was.
    let before = std::fs::read(&path).unwrap();
    let mut bad = golden_material();
    bad.network.layers[0].inputs = 1;
    assert!(bad.write_to_path(&path).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);

    // Overwriting replaces the whole file, and no temporary files are left behind.
    let mut other = golden_material();
    other.metadata.clear();
    other.write_to_path(&path).unwrap();
    assert_eq!(
        Material::read_from_path(&path, &Limits::default()).unwrap(),
        other
    );
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("m.ntc")]);

    // Writing into a folder that does not exist names the file.
    let err = m.write_to_path(dir.join("no/such/dir/m.ntc")).unwrap_err();
    assert!(err.to_string().contains("no/such/dir"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bppc_counts_every_byte() {
    let m = golden_material();
    let bytes = m.to_bytes().unwrap();
    let expected = bytes.len() as f64 * 8.0 / (13.0 * 7.0 * 6.0);
    assert!((m.bppc().unwrap() - expected).abs() < 1e-12);
}

#[test]
fn decode_mip_respects_limits_and_range() {
    let m = golden_material();
    let d = ReferenceDecoder::new(&m).unwrap();
    let tiny = Limits {
        max_alloc: 100,
        ..Limits::default()
    };
    assert!(matches!(
        d.decode_mip(0, &tiny),
        Err(Error::LimitExceeded { .. })
    ));
    assert!(matches!(
        d.decode_mip(4, &Limits::default()),
        Err(Error::InvalidValue { .. })
    ));
}

/// `encoded_len` (a shape's size before there is a material, what a trainer aiming at a rate
/// uses) is the length the writer writes: every precision, with and without metadata,
/// grids whose codes end mid-byte and mid-word, and the stored test files.
#[test]
fn encoded_len_is_what_the_writer_writes() {
    let golden = golden_material();
    let mut variants = vec![golden.clone(), ntc_tests::to_int8(&golden)];
    let mut f32s = golden.clone();
    f32s.network.precision = WeightPrecision::F32;
    variants.push(f32s);
    let mut bare = golden.clone();
    bare.metadata.clear();
    variants.push(bare);
    let mut odd = golden.clone();
    odd.metadata
        .push(("a key".to_string(), "a longer value, é".to_string()));
    variants.push(odd);
    for name in ["golden.ntc", "golden_clamp.ntc", "golden_int8.ntc"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("data")
            .join(name);
        let bytes = std::fs::read(&path).unwrap();
        let m = Material::from_bytes(&bytes, &Limits::default()).unwrap();
        assert_eq!(m.encoded_len(), bytes.len() as u64, "{name}");
        variants.push(m);
    }
    for m in &variants {
        assert_eq!(m.encoded_len(), m.to_bytes().unwrap().len() as u64);
    }
    // Padding: codes of 1 to 8 bits on grids whose sizes end anywhere in a word.
    for (w, h, c, b) in [
        (1, 1, 1, 1),
        (3, 1, 1, 2),
        (5, 3, 3, 4),
        (7, 7, 1, 8),
        (2, 2, 2, 1),
    ] {
        let g = GridShape {
            width: w,
            height: h,
            channels: c,
            bits: b,
        };
        let bytes = (u64::from(w * h * c) * u64::from(b)).div_ceil(8);
        assert_eq!(g.padded_len() % 4, 0);
        assert!(g.padded_len() >= bytes && g.padded_len() < bytes + 4);
    }
}

/// What decode on sample keeps resident: every grid's packed codes (each padded to a
/// word) and every layer's weights and biases at the stored precision; no headers, names
/// or metadata.
#[test]
fn resident_len_is_the_codes_and_the_weights() {
    let golden = golden_material();
    let mut f32s = golden.clone();
    f32s.network.precision = WeightPrecision::F32;
    for m in [golden.clone(), ntc_tests::to_int8(&golden), f32s.clone()] {
        let codes: u64 = m
            .latents
            .levels
            .iter()
            .flat_map(|l| [&l.g0, &l.g1])
            .map(|g| (g.packed().len() as u64).div_ceil(4) * 4)
            .sum();
        let weights: u64 = m
            .network
            .layers
            .iter()
            .map(|l| {
                let floats = l.int8.as_ref().map_or(0, |q| q.float_inputs);
                m.network.precision.layer_bytes(l.inputs, l.outputs, floats)
            })
            .sum();
        assert_eq!(m.resident_len(), codes + weights);
        assert!(m.resident_len() < m.encoded_len());
        let mut bare = m.clone();
        bare.metadata.clear();
        bare.texture_set.channels[0].name = "a much longer channel name".to_string();
        assert_eq!(bare.resident_len(), m.resident_len());
    }
    // f32 weights take two bytes more than f16 per weight and bias.
    let values: u64 = golden
        .network
        .layers
        .iter()
        .map(|l| u64::from(l.inputs * l.outputs + l.outputs))
        .sum();
    assert_eq!(f32s.resident_len() - golden.resident_len(), 2 * values);
}
