//! Files from strangers: truncated, bit-flipped, forged with valid checksums, absurd sizes.
//! Each must give `Err` with a message, never a panic, and never allocate beyond `Limits`.

use crate::alloc_counter::peak_allocation;
use ntc_format::{Error, Limits, Material};
use ntc_tests::{
    GOLDEN_PATH, RawSection, SplitMix64, build_container, fix_checksums, golden_material,
    split_sections,
};

/// A tight budget for hostile input, and the slack allowed on top of it for the reader's own
/// bookkeeping (section list, error messages).
const BUDGET: u64 = 256 << 10;
const SLACK: usize = 64 << 10;

fn limits() -> Limits {
    Limits {
        max_alloc: BUDGET,
        ..Limits::default()
    }
}

fn golden() -> Vec<u8> {
    std::fs::read(GOLDEN_PATH).expect("golden file")
}

/// Reads `bytes` under the tight budget, asserting it stays within it, and returns the result.
fn read_bounded(bytes: &[u8]) -> Result<Material, Error> {
    let (result, peak) = peak_allocation(|| Material::from_bytes(bytes, &limits()));
    assert!(
        peak as u64 <= BUDGET + SLACK as u64,
        "reading allocated {peak} bytes, over the {BUDGET}-byte budget (+{SLACK} slack)"
    );
    result
}

fn expect_err(bytes: &[u8], what: &str) -> Error {
    match read_bounded(bytes) {
        Ok(_) => panic!("{what}: accepted"),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.len() > 10, "{what}: uninformative message {msg:?}");
            e
        }
    }
}

/// A copy of the golden file with one section's payload changed and checksums fixed, so the
/// change reaches the section parser.
fn with_payload(edit: impl FnOnce(&mut Vec<u8>), tag: &[u8; 4]) -> Vec<u8> {
    let (major, minor, mut sections) = split_sections(&golden());
    let s = sections.iter_mut().find(|s| &s.tag == tag).unwrap();
    edit(&mut s.payload);
    build_container(major, minor, &sections)
}

#[test]
fn the_golden_file_itself_is_accepted_within_the_budget() {
    read_bounded(&golden()).expect("golden file reads under a 256 KiB budget");
}

#[test]
fn every_prefix_is_an_error() {
    let bytes = golden();
    for n in 0..bytes.len() {
        let err = expect_err(&bytes[..n], &format!("prefix of {n} bytes"));
        if n >= 8 {
            assert!(
                matches!(err, Error::Truncated { .. }),
                "prefix of {n} bytes: expected Truncated, got {err}"
            );
        }
    }
}

#[test]
fn random_bit_flips_are_errors() {
    let bytes = golden();
    let mut rng = SplitMix64(7);
    for round in 0..3000 {
        let mut damaged = bytes.clone();
        let flips = 1 + rng.below(8);
        for _ in 0..flips {
            let bit = rng.below(damaged.len() as u64 * 8) as usize;
            damaged[bit / 8] ^= 1 << (bit % 8);
        }
        if damaged == bytes {
            continue; // two flips of the same bit
        }
        expect_err(&damaged, &format!("round {round}: {flips} bit flips"));
    }
}

/// Damage with checksums repaired: the parser and validator themselves must hold. Any
/// outcome but a panic or an over-budget allocation is fine (a flip in a value such as a
/// weight gives a different, valid file).
#[test]
fn forged_damage_with_valid_checksums_never_panics() {
    let bytes = golden();
    let mut rng = SplitMix64(11);
    let (mut ok, mut err) = (0, 0);
    for _ in 0..4000 {
        let mut damaged = bytes.clone();
        match rng.below(3) {
            0 => {
                let bit = rng.below(damaged.len() as u64 * 8) as usize;
                damaged[bit / 8] ^= 1 << (bit % 8);
            }
            1 => {
                let at = rng.below(damaged.len() as u64) as usize;
                damaged[at] = [0, 0xff, 0x7f, 0x80, 1][rng.below(5) as usize];
            }
            _ => {
                let at = rng.below(damaged.len() as u64 - 3) as usize;
                let v = [u32::MAX, 0x8000_0000, 0x7fff_ffff, 65536, 0][rng.below(5) as usize];
                damaged[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
        fix_checksums(&mut damaged);
        match read_bounded(&damaged) {
            Ok(_) => ok += 1,
            Err(e) => {
                assert!(!e.to_string().is_empty());
                err += 1;
            }
        }
    }
    // Most of the golden file is weights, where a changed value is still a valid file; the
    // structural fields must still catch a good share.
    eprintln!("forged damage: {ok} accepted, {err} refused");
    assert!(
        err > 400,
        "forged damage was mostly accepted ({ok} ok, {err} errors)"
    );
}

#[test]
fn two_billion_texels_are_refused() {
    // 65536 x 32768 = 2^31 texels.
    let bytes = with_payload(
        |p| {
            p[0..4].copy_from_slice(&65536u32.to_le_bytes());
            p[4..8].copy_from_slice(&32768u32.to_le_bytes());
        },
        b"TSET",
    );
    let err = expect_err(&bytes, "2^31 texels");
    assert!(
        matches!(
            err,
            Error::LimitExceeded {
                requested: 65536,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn zero_and_seventeen_channels_are_refused() {
    for count in [0u8, 17] {
        let bytes = with_payload(|p| p[10] = count, b"TSET");
        let err = expect_err(&bytes, &format!("{count} channels"));
        assert!(
            matches!(&err, Error::InvalidValue { field, value, .. }
                if field == "channel count" && *value == i64::from(count)),
            "{count} channels: {err}"
        );
    }
}

#[test]
fn a_huge_grid_is_refused_before_allocating() {
    // Level 0 G0 declared as 32768 x 32768 x 64 channels at 8 bits: 64 GiB of codes.
    let bytes = with_payload(
        |p| {
            let g0 = 4 + 4; // after the section header and the level's first 4 bytes
            p[g0..g0 + 4].copy_from_slice(&32768u32.to_le_bytes());
            p[g0 + 4..g0 + 8].copy_from_slice(&32768u32.to_le_bytes());
            p[g0 + 8] = 64;
            p[g0 + 9] = 8;
        },
        b"LATN",
    );
    let err = expect_err(&bytes, "64 GiB grid");
    assert!(matches!(err, Error::Inconsistent(_)), "{err}");
}

#[test]
fn lengths_past_the_end_are_errors() {
    let bytes = golden();
    // The first section's length field is at 20 + 8.
    for len in [u32::MAX, 0x8000_0000, bytes.len() as u32] {
        let mut forged = bytes.clone();
        forged[28..32].copy_from_slice(&len.to_le_bytes());
        fix_checksums(&mut forged);
        let err = expect_err(&forged, &format!("section length {len}"));
        assert!(
            matches!(err, Error::Truncated { .. }),
            "length {len}: {err}"
        );
    }
    // A string length pointing past its section.
    let forged = with_payload(
        |p| {
            let name = 12; // first source map's name length
            p[name..name + 2].copy_from_slice(&1000u16.to_le_bytes());
        },
        b"TSET",
    );
    let err = expect_err(&forged, "string length past the section");
    assert!(matches!(err, Error::Truncated { .. }), "{err}");
    // A metadata count far beyond the bytes present.
    let forged = with_payload(
        |p| p[0..4].copy_from_slice(&u32::MAX.to_le_bytes()),
        b"META",
    );
    let err = expect_err(&forged, "metadata count");
    assert!(matches!(err, Error::Truncated { .. }), "{err}");
}

#[test]
fn too_many_sections_and_trailing_bytes_are_errors() {
    let mut bytes = golden();
    bytes.push(0);
    let err = expect_err(&bytes, "trailing byte");
    assert!(
        matches!(err, Error::TrailingBytes { count: 1, .. }),
        "{err}"
    );

    let mut bytes = golden();
    bytes[12..16].copy_from_slice(&1_000_000u32.to_le_bytes());
    fix_checksums(&mut bytes);
    expect_err(&bytes, "a million sections");
}

#[test]
fn a_newer_major_version_is_refused_with_a_clear_message() {
    let (_, minor, sections) = split_sections(&golden());
    let err = expect_err(&build_container(2, minor, &sections), "version 2");
    assert!(
        matches!(err, Error::UnsupportedVersion { major: 2, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("newer"), "{err}");
}

#[test]
fn a_newer_minor_version_is_read() {
    let (major, _, sections) = split_sections(&golden());
    let m = read_bounded(&build_container(major, 7, &sections)).expect("minor 7 reads");
    assert_eq!(m, golden_material());
}

#[test]
fn unknown_optional_sections_are_skipped_and_unknown_required_ones_refused() {
    let (major, minor, mut sections) = split_sections(&golden());
    let extra = RawSection {
        tag: *b"XTRA",
        flags: 0,
        payload: vec![1, 2, 3],
    };
    sections.insert(1, extra.clone());
    let m = read_bounded(&build_container(major, minor, &sections)).expect("optional skipped");
    assert_eq!(m, golden_material());

    sections[1].flags = 1;
    let err = expect_err(&build_container(major, minor, &sections), "required XTRA");
    assert!(
        matches!(err, Error::UnknownRequiredSection { tag, .. } if tag.0 == *b"XTRA"),
        "{err}"
    );
    assert!(err.to_string().contains("XTRA"), "{err}");
}

#[test]
fn missing_and_duplicate_sections_are_errors() {
    let (major, minor, sections) = split_sections(&golden());
    for drop in [b"TSET", b"LATN", b"MLPW"] {
        let kept: Vec<_> = sections
            .iter()
            .filter(|s| &s.tag != drop)
            .cloned()
            .collect();
        let err = expect_err(&build_container(major, minor, &kept), "missing section");
        assert!(matches!(err, Error::MissingSection { .. }), "{err}");
    }
    let mut doubled = sections.clone();
    doubled.push(sections[0].clone());
    let err = expect_err(&build_container(major, minor, &doubled), "duplicate");
    assert!(matches!(err, Error::DuplicateSection { .. }), "{err}");
}

#[test]
fn unsupported_values_are_named() {
    // A weight precision from the future; the message lists the known ones.
    let bytes = with_payload(|p| p[1] = 4, b"MLPW");
    let err = expect_err(&bytes, "precision 4");
    assert!(matches!(err, Error::Unsupported { value: 4, .. }), "{err}");
    assert!(err.to_string().contains("int8"), "{err}");
    // A latent layout from the future.
    let bytes = with_payload(|p| p[0] = 2, b"LATN");
    let err = expect_err(&bytes, "layout 2");
    assert!(matches!(err, Error::Unsupported { value: 2, .. }), "{err}");
    // A bit depth of 3.
    let bytes = with_payload(|p| p[4 + 4 + 9] = 3, b"LATN");
    let err = expect_err(&bytes, "3-bit grid");
    assert!(matches!(err, Error::Unsupported { value: 3, .. }), "{err}");
}

#[test]
fn a_material_over_the_budget_is_refused_and_stays_under_it() {
    // A real, valid file whose latents alone need more than a tiny budget.
    let mut m = golden_material();
    let g0 = &mut m.latents.levels[0].g0;
    (g0.width, g0.height) = (512, 512);
    g0.codes = vec![1; 512 * 512 * 4];
    let bytes = m.to_bytes().unwrap();
    assert!(Material::from_bytes(&bytes, &Limits::default()).is_ok());
    let err = expect_err(&bytes, "1 MiB of codes under a 256 KiB budget");
    assert!(matches!(err, Error::LimitExceeded { .. }), "{err}");
}

#[test]
fn non_finite_weights_are_refused() {
    let (major, minor, mut sections) = split_sections(&golden());
    let mlp = sections.iter_mut().find(|s| &s.tag == b"MLPW").unwrap();
    let first_weight = 4 + 8 * 3;
    mlp.payload[first_weight..first_weight + 2].copy_from_slice(&0x7c00u16.to_le_bytes()); // +inf
    let err = expect_err(&build_container(major, minor, &sections), "inf weight");
    assert!(matches!(err, Error::NonFinite { .. }), "{err}");
}

#[test]
fn reading_from_a_path_enforces_the_file_size_limit() {
    let dir = std::env::temp_dir().join(format!("ntc-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("golden.ntc");
    std::fs::write(&path, golden()).unwrap();
    let small = Limits {
        max_file_size: 100,
        ..Limits::default()
    };
    let err = Material::read_from_path(&path, &small).unwrap_err();
    assert!(
        matches!(err, Error::LimitExceeded { limit: 100, .. }),
        "{err}"
    );
    let err = Material::read_from_path(dir.join("absent.ntc"), &Limits::default()).unwrap_err();
    assert!(err.to_string().contains("absent.ntc"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn regression_files_are_clean_errors() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/data/regressions");
    let mut count = 0;
    for entry in std::fs::read_dir(dir).expect("tests/data/regressions") {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "ntc") {
            let bytes = std::fs::read(&path).unwrap();
            expect_err(&bytes, &path.display().to_string());
            count += 1;
        }
    }
    assert!(count >= 2, "only {count} regression files found in {dir}");
}

#[test]
fn source_names_must_be_plain_distinct_file_names() {
    for bad in ["", ".", "..", "maps/color.png", "..\\color.png", "a\nb.png"] {
        let mut m = golden_material();
        m.texture_set.sources[0].name = bad.into();
        let err = m.to_bytes().expect_err(bad);
        assert!(matches!(err, Error::BadName { .. }), "{bad:?}: {err}");
    }
    let mut m = golden_material();
    m.texture_set.sources[1].name = m.texture_set.sources[0].name.clone();
    let err = m.to_bytes().expect_err("duplicate");
    assert!(matches!(err, Error::BadName { .. }), "{err}");
    // The reader refuses the same in a file: `golden_color.png` -> `golden/color.png`.
    let bytes = with_payload(
        |p| {
            let at = p
                .windows(16)
                .position(|w| w == b"golden_color.png")
                .unwrap();
            p[at + 6] = b'/';
        },
        b"TSET",
    );
    let err = expect_err(&bytes, "a path as a source name");
    assert!(matches!(err, Error::BadName { .. }), "{err}");
}

#[test]
fn any_number_of_channels_may_have_no_source() {
    let mut m = golden_material();
    for ch in &mut m.texture_set.channels[..3] {
        ch.source = None;
        ch.component = 0;
    }
    let bytes = m.to_bytes().expect("three channels without a source");
    assert_eq!(Material::from_bytes(&bytes, &limits()).unwrap(), m);
}

#[test]
fn the_required_flag_of_a_known_section_is_ignored_and_any_tag_bytes_are_a_tag() {
    let (major, minor, mut sections) = split_sections(&golden());
    for s in &mut sections {
        s.flags ^= 1; // TSET, LATN, MLPW clear; META set
    }
    // An optional section whose tag is not ASCII is skipped like any unknown tag.
    sections.insert(
        1,
        RawSection {
            tag: [0xFF, b'T', b'R', 0],
            flags: 0,
            payload: vec![1, 2, 3],
        },
    );
    let bytes = build_container(major, minor, &sections);
    let read = read_bounded(&bytes).expect("flags of known sections carry no meaning");
    assert_eq!(read, golden_material());
    sections[1].flags = 1;
    let err = expect_err(
        &build_container(major, minor, &sections),
        "required FF 54 52 00",
    );
    assert!(matches!(err, Error::UnknownRequiredSection { .. }), "{err}");
}

#[test]
fn section_counts_below_three_lack_a_required_section() {
    let (major, minor, sections) = split_sections(&golden());
    for n in 0..3 {
        let err = expect_err(
            &build_container(major, minor, &sections[..n]),
            "few sections",
        );
        assert!(matches!(err, Error::MissingSection { .. }), "{n}: {err}");
    }
}

#[test]
fn the_header_crc_is_checked_before_the_version() {
    let mut bytes = golden();
    bytes[8] = 2; // major 2, header CRC now wrong
    let err = expect_err(&bytes, "major 2 with a bad CRC");
    assert!(matches!(err, Error::Checksum { .. }), "{err}");
    fix_checksums(&mut bytes);
    let err = expect_err(&bytes, "major 2");
    assert!(matches!(err, Error::UnsupportedVersion { .. }), "{err}");
}

#[test]
fn nonzero_padding_and_invalid_utf8_metadata_are_refused() {
    // The golden file's last grid (level 1 G1: 3 codes of 1 bit) ends the LATN payload
    // with 5 unused bits and 3 padding bytes.
    for (byte, bit) in [(4, 0x80), (1, 0x01)] {
        let bytes = with_payload(
            |p| {
                let at = p.len() - byte;
                p[at] |= bit;
            },
            b"LATN",
        );
        expect_err(&bytes, "nonzero padding");
    }
    let bytes = with_payload(
        |p| {
            let last = p.len() - 1;
            p[last] = 0xFF;
        },
        b"META",
    );
    let err = expect_err(&bytes, "invalid UTF-8 in META");
    assert!(matches!(err, Error::BadString { .. }), "{err}");
}

/// The golden material with int8 weights, as bytes, and the offset of its `MLPW` payload's
/// first layer (after the 4-byte header and 3 layer descriptors).
fn int8_golden() -> (Vec<u8>, usize) {
    let m = ntc_tests::to_int8(&golden_material());
    (m.to_bytes().unwrap(), 4 + 8 * 3)
}

/// `bytes` (a valid file) with its `MLPW` payload edited and checksums fixed.
fn edit_mlpw(bytes: &[u8], edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let (major, minor, mut sections) = split_sections(bytes);
    let s = sections.iter_mut().find(|s| &s.tag == b"MLPW").unwrap();
    edit(&mut s.payload);
    build_container(major, minor, &sections)
}

/// A change made to a file's bytes.
type Corruption<'a> = Box<dyn Fn(&mut Vec<u8>) + 'a>;

#[test]
fn int8_networks_with_bad_values_are_refused() {
    let (bytes, layer0) = int8_golden();
    read_bounded(&bytes).expect("the int8 golden material reads");
    let l0 = &golden_material().network.layers[0];
    // Layer 0's last input stays f32 (`ntc_tests::to_int8`): its integer weights, then its
    // float weights, then its row scales.
    let weights = ((l0.inputs - 1) * l0.outputs + 4 * l0.outputs) as usize;
    // Layer 0: input scale (4), offset (1) + reserved (3), then its weights.
    let cases: Vec<(&str, Corruption<'_>, &str)> = vec![
        (
            "input scale 0",
            Box::new(|p| p[layer0..layer0 + 4].copy_from_slice(&0f32.to_le_bytes())),
            "input scale",
        ),
        (
            "input scale -1",
            Box::new(|p| p[layer0..layer0 + 4].copy_from_slice(&(-1f32).to_le_bytes())),
            "input scale",
        ),
        (
            "input scale NaN",
            Box::new(|p| p[layer0..layer0 + 4].copy_from_slice(&f32::NAN.to_le_bytes())),
            "input scale",
        ),
        (
            "input offset -128",
            Box::new(|p| p[layer0 + 4] = 0x80),
            "input offset",
        ),
        (
            "a reserved byte",
            Box::new(|p| p[layer0 + 5] = 1),
            "reserved",
        ),
        ("weight -128", Box::new(|p| p[layer0 + 8] = 0x80), "weight"),
        (
            "an infinite row scale",
            Box::new(move |p| {
                let at = layer0 + 8 + weights; // the first row scale follows the weights
                p[at..at + 4].copy_from_slice(&f32::INFINITY.to_le_bytes())
            }),
            "row scale",
        ),
        (
            "a missing byte",
            Box::new(|p| {
                p.pop();
            }),
            "declare",
        ),
        // Layer 0's descriptor (after the 4-byte header): float inputs past its inputs.
        (
            "float inputs 255",
            Box::new(|p| p[4 + 5] = 255),
            "float inputs",
        ),
    ];
    for (what, edit, names) in cases {
        let err = expect_err(&edit_mlpw(&bytes, edit), what);
        assert!(err.to_string().contains(names), "{what}: {err}");
    }
}

#[test]
fn int8_layers_wider_than_512_inputs_are_refused() {
    // Layer 0 widened to 513 outputs, so layer 1 takes 513 inputs: valid in f16, not in int8.
    let mut m = golden_material();
    let (l0, l1) = m.network.layers.split_at_mut(1);
    let (a, b) = (&mut l0[0], &mut l1[0]);
    a.outputs = 513;
    a.weights = vec![0.01; a.inputs as usize * 513];
    a.biases = vec![0.0; 513];
    b.inputs = 513;
    b.weights = vec![0.01; 513 * b.outputs as usize];
    assert!(m.to_bytes().is_ok(), "valid with float weights");
    let err = ntc_tests::to_int8(&m).to_bytes().unwrap_err();
    assert!(
        err.to_string().contains("integer inputs of int8 layer 1"),
        "{err}"
    );
}

/// `golden_derived.ntc` (format 1.2) with its `DERV` payload edited, or the section
/// dropped, and checksums fixed.
fn edit_derv(edit: impl FnOnce(&mut Vec<RawSection>)) -> Vec<u8> {
    let bytes = std::fs::read(ntc_tests::GOLDEN_DERIVED_PATH).expect("golden derived file");
    let (major, minor, mut sections) = split_sections(&bytes);
    edit(&mut sections);
    build_container(major, minor, &sections)
}

#[test]
fn derived_channel_sections_with_bad_values_are_refused() {
    let payload = |edit: fn(&mut Vec<u8>)| {
        edit_derv(move |s| edit(&mut s.iter_mut().find(|s| &s.tag == b"DERV").unwrap().payload))
    };
    read_bounded(&payload(|_| {})).expect("the derived golden material reads");
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("count 0", payload(|p| p[0] = 0), "derived channel count"),
        // All 7 channels derived: no network channel is left.
        ("count 7", payload(|p| p[0] = 7), "derived channel count"),
        // Two derivations declared, one present.
        ("count 2", payload(|p| p[0] = 2), "derivation"),
        ("a reserved byte", payload(|p| p[1] = 1), "reserved"),
        ("kind 2", payload(|p| p[4] = 2), "derivation kind"),
        ("kind 0", payload(|p| p[4] = 0), "derivation kind"),
        // Channel 6 is the derived one itself, past the 6 network channels.
        ("input x 6", payload(|p| p[5] = 6), "derivation input x"),
        ("input y 200", payload(|p| p[6] = 200), "derivation input y"),
        ("x equal to y", payload(|p| p[6] = 3), "x and y must differ"),
        ("the last reserved byte", payload(|p| p[7] = 1), "reserved"),
        ("a byte more", payload(|p| p.push(0)), "unused bytes"),
        (
            "a byte less",
            payload(|p| {
                p.pop();
            }),
            "truncated",
        ),
        // Without DERV the 7 channels are all network outputs, and the network has 6.
        (
            "no DERV section",
            edit_derv(|s| s.retain(|s| &s.tag != b"DERV")),
            "6 outputs",
        ),
    ];
    for (what, bytes, names) in cases {
        let err = expect_err(&bytes, what);
        assert!(err.to_string().contains(names), "{what}: {err}");
    }
    // Derived channels must come last, whatever the file says (validate on a material).
    let mut m = ntc_tests::golden_derived_material();
    m.texture_set.channels.swap(5, 6);
    let err = m.to_bytes().unwrap_err().to_string();
    assert!(err.contains("derived channels come last"), "{err}");
}

#[test]
fn a_reader_without_derived_channels_refuses_them_by_name() {
    // What a 1.1 reader sees: DERV is a section with the required flag that it does not
    // know. Renaming the tag gives this reader the same view.
    let bytes = edit_derv(|s| {
        s.iter_mut().find(|s| &s.tag == b"DERV").unwrap().tag = *b"DERX";
    });
    let err = expect_err(&bytes, "unknown required DERX");
    assert!(
        matches!(err, Error::UnknownRequiredSection { .. }) && err.to_string().contains("DERX"),
        "{err}"
    );
}
