//! Materials for the GPU tests: trained on small synthetic sets (real weight statistics),
//! and the golden file's hand-made one (every bit depth).

use ntc_format::{Addressing, ColorSpace, Material, SampleFormat, Semantic, SourceMap};
use ntc_train::io::load::synthetic_set;
use ntc_train::model::Shape;
use ntc_train::train::{TrainConfig, init_model, train};

/// A material trained for `steps` on a `w x h` synthetic set of `c` channels.
pub fn trained(w: u32, h: u32, c: usize, profile: &str, steps: u32) -> Material {
    trained_with(w, h, c, profile, steps, false, false)
}

/// [`trained`] with level 0's grids resampled to sizes no profile's layout has before it
/// trains (rate control's step finer than a channel, `Model::resize_grid`).
pub fn trained_resized(w: u32, h: u32, c: usize, profile: &str, steps: u32) -> Material {
    trained_with(w, h, c, profile, steps, false, true)
}

/// A material trained for int8 weights (`TrainConfig::int8`), labelled as a PBR set.
pub fn trained_int8() -> Material {
    label_pbr(trained_with(40, 24, 7, "0.5", 60, true, false))
}

fn trained_with(
    w: u32,
    h: u32,
    c: usize,
    profile: &str,
    steps: u32,
    int8: bool,
    resized: bool,
) -> Material {
    let data = synthetic_set(w, h, c);
    let mut model = init_model(&data, &Shape::profile(profile).unwrap(), 3);
    if resized {
        use ntc_train::model::Grid;
        let l = &model.levels[0];
        let (g0, g1) = ((l.g0.width, l.g0.height), (l.g1.width, l.g1.height));
        model.resize_grid(0, Grid::G0, g0.0 - 1, g0.1 - 3);
        model.resize_grid(0, Grid::G1, g1.0 - 1, g1.1 - 2);
    }
    let config = TrainConfig {
        steps: Some(steps),
        batch: 1024,
        threads: 2,
        int8,
        ..Default::default()
    };
    train(&mut model, &data, &config, |_| {}).unwrap();
    let mut m = ntc_train::material_from_model(&model, &data, vec![]);
    // The synthetic set has one source of `c` components; files hold at most four.
    let t = &mut m.texture_set;
    t.sources = (0..c.div_ceil(4))
        .map(|i| SourceMap {
            name: format!("synthetic{i}.png"),
            components: (c - 4 * i).min(4) as u8,
            sample_format: SampleFormat::U8,
            inverted: 0,
        })
        .collect();
    for (i, ch) in t.channels.iter_mut().enumerate() {
        ch.source = Some((i / 4) as u8);
        ch.component = (i % 4) as u8;
    }
    m
}

/// Labels the channels of a 7-channel material as a PBR set: sRGB albedo (0-2), an 8-bit
/// normal (3-4), 8-bit roughness (5) and a 16-bit height (6).
pub fn label_pbr(mut m: Material) -> Material {
    let t = &mut m.texture_set;
    assert_eq!(t.channels.len(), 7);
    t.sources = vec![
        SourceMap {
            name: "color.png".into(),
            components: 3,
            sample_format: SampleFormat::U8,
            inverted: 0,
        },
        SourceMap {
            name: "normal.png".into(),
            components: 3,
            sample_format: SampleFormat::U8,
            inverted: 0,
        },
        SourceMap {
            name: "roughness.png".into(),
            components: 1,
            sample_format: SampleFormat::U8,
            inverted: 0,
        },
        SourceMap {
            name: "height.png".into(),
            components: 1,
            sample_format: SampleFormat::U16,
            inverted: 0,
        },
    ];
    let labels = [
        (Semantic::Albedo, ColorSpace::Srgb, 0, 0),
        (Semantic::Albedo, ColorSpace::Srgb, 0, 1),
        (Semantic::Albedo, ColorSpace::Srgb, 0, 2),
        (Semantic::Normal, ColorSpace::Linear, 1, 0),
        (Semantic::Normal, ColorSpace::Linear, 1, 1),
        (Semantic::Roughness, ColorSpace::Linear, 2, 0),
        (Semantic::Height, ColorSpace::Linear, 3, 0),
    ];
    for (ch, (semantic, color_space, source, component)) in t.channels.iter_mut().zip(labels) {
        ch.semantic = semantic;
        ch.color_space = color_space;
        ch.source = Some(source);
        ch.component = component;
    }
    m
}

/// The materials every decode test runs on, named.
pub fn all() -> Vec<(&'static str, Material)> {
    let golden = ntc_tests::golden_material();
    let mut golden_clamp = golden.clone();
    golden_clamp.texture_set.addressing = Addressing::Clamp;
    let mut p1 = trained(37, 64, 9, "1.0", 40);
    p1.texture_set.addressing = Addressing::Clamp;
    vec![
        (
            "trained 40x24 profile 0.5, 7 channels",
            label_pbr(trained(40, 24, 7, "0.5", 60)),
        ),
        ("trained 37x64 profile 1.0, 9 channels, clamp", p1),
        (
            "trained 37x64 profile 1.0, level 0 grids resized, 9 channels",
            trained_resized(37, 64, 9, "1.0", 40),
        ),
        ("golden 13x7 (bits 1/2/4/8), wrap", golden),
        ("golden 13x7, clamp", golden_clamp),
        (
            "golden 13x7 with a derived normal z (1.2)",
            ntc_tests::golden_derived_material(),
        ),
    ]
}
