//! Every CPU decoder gives the reference decoder's values bit for bit (`docs/FORMAT.md`
//! §6.6): the trainer's model on every kernel this CPU runs (`Kernel::Scalar` and the SIMD
//! products accumulate with fused multiply-adds from the bias, inputs ascending) and
//! `ntc_train::decode_all`, the path of `ntc decompress`. (`Kernel::Portable` fuses too:
//! a hardware FMA where the target has one, a correctly rounded library call elsewhere.)

use ntc_format::{
    Addressing, ColorSpace, Limits, Material, ReferenceDecoder, SampleFormat, Semantic, SourceMap,
};
use ntc_tests::{GOLDEN_CLAMP_PATH, GOLDEN_DERIVED_PATH, GOLDEN_PATH};
use ntc_train::Kernel;
use ntc_train::io::load::{ChannelInfo, Mip, TextureSetData, mip_chain};
use ntc_train::model::Model;
use ntc_train::model::Shape;
use ntc_train::train::{TrainConfig, init_model, train};

const DEMO_PATH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../crates/ntc-viewer/assets/demo.ntc"
);

fn read(path: &str) -> Material {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    Material::from_bytes(&bytes, &Limits::default()).expect("reads")
}

/// A small material trained here: 19x11 (odd sizes), 3 channels, a few steps, clamp; with
/// `int8`, trained for and stored with int8 weights.
fn trained(int8: bool) -> Material {
    trained_with(int8, false)
}

/// [`trained`], with `derived`: its third channel a unit-normal z of the first two (format
/// 1.2), so the network is trained on two outputs.
fn trained_with(int8: bool, derived: bool) -> Material {
    let (w, h, c) = (19u32, 11u32, 3usize);
    let data: Vec<f32> = (0..w * h)
        .flat_map(|i| {
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            [x / 18.0, y / 10.0, ((x * 0.7 + y * 1.3).sin() + 1.0) / 2.0]
        })
        .collect();
    let channel = |i: u8| ChannelInfo {
        name: format!("c{i}"),
        semantic: Semantic::Other,
        color_space: ColorSpace::Linear,
        source: 0,
        component: i,
        derived: None,
    };
    let mut channels: Vec<ChannelInfo> = (0..c as u8).map(channel).collect();
    if derived {
        channels[2].derived = Some(ntc_format::Derivation::NormalZ { x: 0, y: 1 });
    }
    let set = TextureSetData {
        width: w,
        height: h,
        channels,
        sources: vec![SourceMap {
            name: "t.png".into(),
            components: 3,
            sample_format: SampleFormat::U8,
            inverted: 0,
        }],
        mips: mip_chain(
            Mip {
                width: w,
                height: h,
                data,
            },
            c,
        ),
    };
    let mut model = init_model(&set, &Shape::profile("0.5").unwrap(), 7);
    model.addressing = Addressing::Clamp;
    let config = TrainConfig {
        steps: Some(20),
        batch: 128,
        threads: 1,
        int8,
        ..Default::default()
    };
    train(&mut model, &set, &config, |_| {}).unwrap();
    let material = ntc_train::material_from_model(&model, &set, vec![]);
    Material::from_bytes(&material.to_bytes().unwrap(), &Limits::default()).unwrap()
}

/// Every mip of `material` decoded by the reference decoder, as f32 bit patterns.
fn reference_bits(material: &Material) -> Vec<Vec<u32>> {
    let r = ReferenceDecoder::new(material).unwrap();
    (0..material.texture_set.mip_count)
        .map(|m| {
            let image = r.decode_mip(m, &Limits::default()).unwrap();
            image.data.iter().map(|v| v.to_bits()).collect()
        })
        .collect()
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

fn check(name: &str, material: &Material) {
    let want = reference_bits(material);
    let mut kernels = 0;
    // Every exact kernel: the bf16 ones round the operands of their products, and the
    // portable one is unfused on a target without a fused multiply-add; they are for
    // training only (a decoder never runs them: `Model::from_material` picks an exact one).
    for &kernel in Kernel::ALL.iter().filter(|k| k.is_exact()) {
        let mut model = Model::from_material(material);
        if !model.set_kernel(kernel) {
            continue; // not supported by this CPU
        }
        kernels += 1;
        for (m, want) in want.iter().enumerate() {
            let got = model.decode_mip(m as u32);
            assert_eq!(got.len(), want.len());
            let got = bits(&got);
            let differ = got.iter().zip(want).filter(|(a, b)| a != b).count();
            assert!(
                differ == 0,
                "{name}: {kernel:?} kernel, mip {m}: {differ} of {} values differ from the \
                 reference decoder",
                want.len()
            );
        }
    }
    let runs = Kernel::ALL
        .iter()
        .filter(|k| k.is_exact() && k.is_supported());
    assert_eq!(
        kernels,
        runs.count(),
        "every exact kernel this CPU runs was checked"
    );
    let all = ntc_train::decode(material, ntc_train::Mips::All).mips;
    for (m, (got, want)) in all.iter().zip(&want).enumerate() {
        assert!(bits(got) == *want, "{name}: ntc_train::decode, mip {m}");
    }
}

#[test]
fn every_cpu_decoder_matches_the_reference_bit_for_bit_on_the_golden_files() {
    check("golden.ntc", &read(GOLDEN_PATH));
    check("golden_clamp.ntc", &read(GOLDEN_CLAMP_PATH));
    check("golden_derived.ntc", &read(GOLDEN_DERIVED_PATH));
}

/// Derived channels (§6.5) are the same scalar steps after the network on every decoder.
#[test]
fn every_cpu_decoder_matches_the_reference_bit_for_bit_on_derived_channels() {
    let m = trained_with(false, true);
    assert_eq!(m.texture_set.network_channels(), 2);
    assert_eq!(m.network.layers.last().unwrap().outputs, 2);
    check("a small trained material with a derived channel", &m);
    let m = trained_with(true, true);
    check("the same trained for int8", &m);
    check(
        "golden_derived.ntc as int8",
        &ntc_tests::to_int8(&read(GOLDEN_DERIVED_PATH)),
    );
}

#[test]
fn every_cpu_decoder_matches_the_reference_bit_for_bit_on_trained_materials() {
    check("demo.ntc", &read(DEMO_PATH));
    check("a small trained material", &trained(false));
}

/// int8 networks (§6.4): the integer sums are exact on every kernel (integers below 2^24
/// in f32), and the rest is the same f32 arithmetic, so every decoder agrees bit for bit.
#[test]
fn every_cpu_decoder_matches_the_reference_bit_for_bit_on_int8_materials() {
    check(
        "golden.ntc as int8",
        &ntc_tests::to_int8(&read(GOLDEN_PATH)),
    );
    check(
        "golden_clamp.ntc as int8",
        &ntc_tests::to_int8(&read(GOLDEN_CLAMP_PATH)),
    );
    check("demo.ntc as int8", &ntc_tests::to_int8(&read(DEMO_PATH)));
    let m = trained(true);
    assert_eq!(m.network.precision, ntc_format::WeightPrecision::Int8);
    check("a small material trained for int8", &m);
}

/// A valid network that overflows: 6 layers of 64 with f16 weights of magnitude 65504 reach
/// infinity by layer 5 and NaN after (`inf - inf`), which §6.5 stores as 0.
#[test]
fn a_network_that_overflows_to_nan_decodes_to_zero_on_every_cpu_decoder() {
    let mut m = ntc_tests::golden_material();
    let inputs = m.network.layers[0].inputs;
    let widths = [64, 64, 64, 64, 64, 6];
    let mut layers = Vec::new();
    let mut prev = inputs;
    for (i, &outputs) in widths.iter().enumerate() {
        let last = i + 1 == widths.len();
        layers.push(ntc_format::Layer {
            inputs: prev,
            outputs,
            activation: if last {
                ntc_format::Activation::Identity
            } else {
                ntc_format::Activation::HardGelu
            },
            // Hidden layers all positive (to infinity), the last one alternating (NaN).
            weights: (0..prev * outputs)
                .map(|k| {
                    if !last || k % 2 == 0 {
                        65504.0
                    } else {
                        -65504.0
                    }
                })
                .collect(),
            biases: vec![1.0; outputs as usize],
            int8: None,
        });
        prev = outputs;
    }
    m.network.layers = layers;
    let m = Material::from_bytes(&m.to_bytes().unwrap(), &Limits::default()).unwrap();
    let want = reference_bits(&m);
    assert!(
        want.iter()
            .flatten()
            .all(|&b| b == 0 || b == 1.0f32.to_bits()),
        "every value is 0 (NaN) or 1 (+inf)"
    );
    assert!(want[0].contains(&0), "the overflow reaches NaN");
    // `Portable` does not bound this case yet (it decodes some of these texels to 0.5).
    check("an overflowing network", &m);
}
