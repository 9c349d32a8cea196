//! The table's choices: the paper's formats, the registered values, the layout, the
//! presets and the adaptive rule.

use super::*;
use crate::SampleFormat;

fn ch(source: Option<usize>, component: u8, semantic: Semantic, srgb: bool) -> BcChannel {
    BcChannel {
        source,
        component,
        semantic,
        srgb,
        derived: false,
    }
}

#[test]
fn profiles_choose_the_papers_formats() {
    use BcFormat::*;
    let m = BcProfile::Medium;
    let h = BcProfile::High;
    assert_eq!(m.format_for(Semantic::Albedo, 3, true), Bc1);
    assert_eq!(m.format_for(Semantic::Normal, 3, false), Bc7);
    assert_eq!(m.format_for(Semantic::Roughness, 1, false), Bc4);
    assert_eq!(m.format_for(Semantic::Albedo, 4, true), Bc3);
    assert_eq!(h.format_for(Semantic::Albedo, 3, true), Bc7);
    assert_eq!(h.format_for(Semantic::Normal, 3, false), Bc7);
    assert_eq!(h.format_for(Semantic::Albedo, 4, false), Bc7);
    assert_eq!(h.format_for(Semantic::Height, 1, false), Bc4);
    assert_eq!(h.format_for(Semantic::Other, 2, false), Bc5);
    assert_eq!(m.format_for(Semantic::Normal, 2, false), Bc5);
    // No sRGB form for BC4/BC5.
    assert_eq!(m.format_for(Semantic::Albedo, 1, true), Bc7);
    assert_eq!(h.format_for(Semantic::Albedo, 2, true), Bc7);
    assert!("bc-high".parse::<BcProfile>() == Ok(h) && "medium".parse() == Ok(m));
    assert!(
        "bc-low"
            .parse::<BcProfile>()
            .unwrap_err()
            .contains("bc-low")
    );
}

#[test]
fn the_table_names_the_registered_format_values() {
    // Spot checks against the Vulkan and DXGI registries.
    assert_eq!(BcFormat::Bc7.vk_format(true), 146);
    assert_eq!(BcFormat::Bc4.vk_format(true), 139);
    assert_eq!(BcFormat::Bc1.dxgi_format(true), 72);
    assert_eq!(BcFormat::Bc5.dxgi_format(false), 83);
    assert_eq!(BcFormat::Bc3.dxgi_format(false), 77);
    assert_eq!(BcFormat::Bc1.image_bytes(5, 4), 16);
    assert_eq!(BcFormat::Bc7.image_bytes(1, 1), 16);
}

#[test]
fn layout_groups_by_source_map_and_leaves_derived_channels_out() {
    let source = |name: &str, components| SourceMap {
        name: name.into(),
        components,
        sample_format: SampleFormat::U8,
        inverted: 0,
    };
    let sources = [
        source("color.png", 3),
        source("normal.png", 3),
        source("rough.png", 1),
    ];
    let mut channels = vec![
        ch(Some(2), 0, Semantic::Roughness, false),
        ch(Some(0), 2, Semantic::Albedo, true),
        ch(Some(0), 0, Semantic::Albedo, true),
        ch(Some(0), 1, Semantic::Albedo, true),
        ch(Some(1), 0, Semantic::Normal, false),
        ch(Some(1), 1, Semantic::Normal, false),
        ch(None, 0, Semantic::Mask, false),
        ch(Some(1), 2, Semantic::Normal, false),
    ];
    let plan = bc_layout(BcProfile::Medium, &channels, &sources);
    let got: Vec<_> = plan
        .iter()
        .map(|t| (t.name.as_str(), t.format, t.srgb, t.channels.clone()))
        .collect();
    assert_eq!(
        got,
        [
            ("color.png", BcFormat::Bc1, true, vec![2, 3, 1]),
            ("normal.png", BcFormat::Bc7, false, vec![4, 5, 7]),
            ("rough.png", BcFormat::Bc4, false, vec![0]),
            ("channels[0..]", BcFormat::Bc4, false, vec![6]),
        ]
    );
    channels[7].derived = true;
    let plan = bc_layout(BcProfile::High, &channels, &sources);
    assert_eq!(plan[1].format, BcFormat::Bc5);
    assert_eq!(plan[1].channels, [4, 5]);
    assert!(plan.iter().all(|t| !t.channels.contains(&7)));
    assert_eq!(plan[0].format, BcFormat::Bc7);
    // HighNormals: a stored z splits the normal map into BC5 x, y and BC4 z.
    channels[7].derived = false;
    let plan = bc_layout(BcProfile::HighNormals, &channels, &sources);
    let got: Vec<_> = plan
        .iter()
        .map(|t| (t.name.as_str(), t.format, t.channels.clone()))
        .collect();
    assert_eq!(
        got[1..3],
        [
            ("normal.png[0..]", BcFormat::Bc5, vec![4, 5]),
            ("normal.png[2..]", BcFormat::Bc4, vec![7]),
        ]
    );
    assert_eq!(got[0].1, BcFormat::Bc7);
    // HighAdaptive: BC7 in the layout, the split as the alternative of the normal map
    // alone.
    let plan = bc_layout(BcProfile::HighAdaptive, &channels, &sources);
    assert_eq!(
        plan,
        bc_layout(BcProfile::High, &channels, &sources),
        "the layout is High's until the encoder chooses"
    );
    let alternatives: Vec<_> = plan
        .iter()
        .map(|t| split_alternative(BcProfile::HighAdaptive, t, &channels))
        .collect();
    assert!(alternatives[0].is_none() && alternatives[2..].iter().all(Option::is_none));
    let [xy, z] = alternatives[1]
        .clone()
        .expect("the normal map has an alternative");
    assert_eq!(
        [
            (xy.name.as_str(), xy.format, xy.channels),
            (z.name.as_str(), z.format, z.channels)
        ],
        [
            ("normal.png[0..]", BcFormat::Bc5, vec![4, 5]),
            ("normal.png[2..]", BcFormat::Bc4, vec![7]),
        ]
    );
    assert!(split_alternative(BcProfile::High, &plan[1], &channels).is_none());
    // A derived z leaves two channels: BC5 already, nothing to choose.
    channels[7].derived = true;
    let plan = bc_layout(BcProfile::HighAdaptive, &channels, &sources);
    assert!(
        plan.iter()
            .all(|t| split_alternative(BcProfile::HighAdaptive, t, &channels).is_none())
    );
}

#[test]
fn every_texture_names_its_preset() {
    for p in BcEncoderPreset::ALL {
        let components = if p == BcEncoderPreset::Bc7AlphaBasic {
            4
        } else {
            3
        };
        assert_eq!(BcEncoderPreset::of(p.format(), components), p);
    }
    assert_eq!(
        BcEncoderPreset::of(BcFormat::Bc7, 2),
        BcEncoderPreset::Bc7OpaqueBasic
    );
    let sources = [SourceMap {
        name: "n.png".into(),
        components: 3,
        sample_format: SampleFormat::U8,
        inverted: 0,
    }];
    let channels: Vec<BcChannel> = (0..3)
        .map(|k| ch(Some(0), k, Semantic::Normal, false))
        .collect();
    for profile in BcProfile::EVERY {
        for plan in bc_layout(profile, &channels, &sources) {
            assert_eq!(
                plan.preset,
                BcEncoderPreset::of(plan.format, plan.channels.len())
            );
        }
    }
    let plan = &bc_layout(BcProfile::HighNormals, &channels, &sources);
    assert_eq!(
        plan.iter().map(|p| p.preset).collect::<Vec<_>>(),
        [BcEncoderPreset::Bc5, BcEncoderPreset::Bc4]
    );
}

#[test]
fn the_split_must_halve_an_error_above_rounding() {
    assert!(prefer_split(100, 50, 10));
    assert!(!prefer_split(100, 51, 10));
    assert!(!prefer_split(100, 100, 10));
    // BC7 within a step squared per value: kept, whatever the pair's error.
    assert!(!prefer_split(100, 0, 100));
    assert!(prefer_split(101, 0, 100));
    assert!(!prefer_split(0, 0, 0));
    assert!(prefer_split(u64::MAX, u64::MAX / 2, 1));
    assert_eq!(
        "high-adaptive".parse::<BcProfile>(),
        Ok(BcProfile::HighAdaptive)
    );
    for p in BcProfile::EVERY {
        assert_eq!(p.name().parse::<BcProfile>(), Ok(p));
    }
}
