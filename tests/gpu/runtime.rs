//! The runtime's API contract: feature and argument errors, memory accounting.

use libtest_mimic::Failed;
use ntc_format::{Activation, Layer};
use ntc_wgpu::{Error, Precision, Runtime, RuntimeOptions};
use pollster::block_on;

use crate::{gpu, materials, open};

pub const TESTS: &[(&str, crate::Test)] = &[
    (
        "runtime_checks_features_and_arguments",
        features_and_arguments,
    ),
    ("gpu_memory_is_the_compressed_size", memory),
];

fn features_and_arguments() -> Result<(), Failed> {
    // A device created without SHADER_F16 refuses f16 with a clear error, and defaults to f32.
    let plain = open(wgpu::Features::empty())?;
    let err = block_on(Runtime::new(
        &plain.device,
        &plain.queue,
        &RuntimeOptions {
            precision: Some(Precision::F16),
        },
    ))
    .unwrap_err();
    assert!(
        matches!(err, Error::MissingFeature { feature, .. } if feature == wgpu::Features::SHADER_F16),
        "{err}"
    );
    assert!(err.to_string().contains("SHADER_F16"), "{err}");
    let rt = block_on(Runtime::new(
        &plain.device,
        &plain.queue,
        &RuntimeOptions::default(),
    ))?;
    assert_eq!(rt.precision(), Precision::F32);

    let g = gpu();
    let rt = block_on(Runtime::new(
        &g.device,
        &g.queue,
        &RuntimeOptions::default(),
    ))?;
    let expected = if g.device.features().contains(wgpu::Features::SHADER_F16) {
        Precision::F16
    } else {
        Precision::F32
    };
    assert_eq!(rt.precision(), expected);

    // A valid material the GPU decoder does not run: a hidden layer 300 wide.
    let mut m = materials::trained(16, 16, 2, "0.2", 2);
    let last = m.network.layers.pop().unwrap();
    m.network.layers.push(Layer {
        inputs: 64,
        outputs: 300,
        activation: Activation::HardGelu,
        weights: vec![0.0; 64 * 300],
        biases: vec![0.0; 300],
        int8: None,
    });
    m.network.layers.push(Layer {
        inputs: 300,
        weights: vec![0.0; 300 * last.outputs as usize],
        ..last
    });
    let err = block_on(rt.upload(&m)).unwrap_err();
    assert!(matches!(err, Error::Unsupported(_)), "{err}");
    assert!(err.to_string().contains("64x300"), "{err}");

    // An invalid material built in memory is refused by the format's validation.
    let mut bad = materials::trained(16, 16, 2, "0.2", 2);
    bad.latents.levels[0].g0.codes.pop();
    assert!(matches!(
        block_on(rt.upload(&bad)).unwrap_err(),
        Error::Format(_)
    ));

    // Arguments out of range.
    let good = materials::trained(16, 16, 2, "0.2", 2);
    let gm = block_on(rt.upload(&good))?;
    let err = block_on(rt.read_mip(&gm, 99)).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument(_)), "{err}");

    // A material uploaded at one precision cannot be decoded by a runtime of the other.
    let other = if rt.precision() == Precision::F16 {
        Precision::F32
    } else {
        Precision::F16
    };
    if let Ok(rt2) = block_on(Runtime::new(
        &g.device,
        &g.queue,
        &RuntimeOptions {
            precision: Some(other),
        },
    )) {
        let err = block_on(rt2.decode_to_textures(&gm)).unwrap_err();
        assert!(matches!(err, Error::InvalidArgument(_)), "{err}");
    }
    Ok(())
}

fn memory() -> Result<(), Failed> {
    let g = gpu();
    for precision in [Precision::F32, Precision::F16] {
        let Ok(rt) = block_on(Runtime::new(
            &g.device,
            &g.queue,
            &RuntimeOptions {
                precision: Some(precision),
            },
        )) else {
            continue;
        };
        let m = materials::label_pbr(materials::trained(64, 64, 7, "0.5", 2));
        let gm = block_on(rt.upload(&m))?;
        // Latents at their stored bit depth: each grid's packed bytes, rounded up to words.
        let latents: u64 = m
            .latents
            .levels
            .iter()
            .flat_map(|l| [&l.g0, &l.g1])
            .map(|g| (g.len() * u64::from(g.bits)).div_ceil(32) * 4)
            .sum();
        assert_eq!(gm.latent_bytes(), latents);
        // Weights: rows padded to 4 inputs, outputs to 4 rows, biases; f16 or f32.
        let weights: u64 = m
            .network
            .layers
            .iter()
            .map(|l| {
                let (i4, o4) = (
                    u64::from(l.inputs.div_ceil(4)),
                    u64::from(l.outputs.div_ceil(4)),
                );
                (16 * o4 * i4 + 4 * o4) * precision.weight_size()
            })
            .sum();
        assert_eq!(
            gm.memory_bytes(),
            ntc_wgpu::low_level::MATERIAL_UNIFORM_SIZE + latents + weights
        );
        let decoded = block_on(rt.decode_to_textures(&gm))?;
        eprintln!(
            "{precision:?}: 64x64x7 profile 0.5 on the GPU: {} bytes compressed ({} latents), {} bytes decoded",
            gm.memory_bytes(),
            latents,
            decoded.memory_bytes()
        );
        assert!(gm.memory_bytes() < decoded.memory_bytes());
    }
    Ok(())
}
