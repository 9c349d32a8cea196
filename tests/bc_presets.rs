//! The BC table (`ntc_format::bc`) names one encoder preset per texture; the trainer's CPU
//! baseline and `ntc-wgpu`'s transcode on load each turn it into `block_compression`
//! settings. They must pick the same, or the baseline would measure another encoder than
//! the one engines get.

use ntc_format::bc::{BcEncoderPreset, BcFormat};
use ntc_train::tools::baseline::encoder_variant as baseline_variant;
use ntc_wgpu::low_level::encoder_variant as transcode_variant;

#[test]
fn baseline_and_transcode_pick_the_same_encoder_settings() {
    for preset in BcEncoderPreset::ALL {
        // `CompressionVariant` has no `PartialEq`; its `Debug` shows every setting.
        let baseline = format!("{:?}", baseline_variant(preset));
        let transcode = format!("{:?}", transcode_variant(preset));
        assert_eq!(baseline, transcode, "{preset:?}");
    }
}

#[test]
fn every_format_and_channel_count_has_a_preset_of_that_format() {
    let formats = [
        BcFormat::Bc1,
        BcFormat::Bc3,
        BcFormat::Bc4,
        BcFormat::Bc5,
        BcFormat::Bc7,
    ];
    for format in formats {
        for components in 1..=4 {
            assert_eq!(BcEncoderPreset::of(format, components).format(), format);
        }
    }
    // BC7 keeps an alpha channel only when the texture stores four.
    assert_eq!(
        BcEncoderPreset::of(BcFormat::Bc7, 4),
        BcEncoderPreset::Bc7AlphaBasic
    );
    assert_eq!(
        BcEncoderPreset::of(BcFormat::Bc7, 3),
        BcEncoderPreset::Bc7OpaqueBasic
    );
}
