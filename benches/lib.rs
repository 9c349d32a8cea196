//! Shared helpers for the benchmarks: synthetic materials of a given shape and the name of
//! the machine measured on.

use ntc_format::*;

/// A material of the trainer's shape (feature levels at W/4 then quarter resolution per
/// level, `input -> 64 -> 64 -> channels` hardGELU MLP) with deterministic pseudo-random
/// latents and weights.
pub fn synthetic_material(width: u32, height: u32, channels: u32, c0: u32, c1: u32) -> Material {
    let mut state = 0x5eed_u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u32 << 24) as f32
    };
    let mip_count = full_mip_count(width, height);
    let mut levels = Vec::new();
    let (mut gw, mut gh) = ((width / 4).max(1), (height / 4).max(1));
    let mut first = 0;
    while first < mip_count {
        let last = if first == 0 {
            3.min(mip_count - 1)
        } else {
            (first + 1).min(mip_count - 1)
        };
        let mut grid = |w: u32, h: u32, ch: u32, bits: u8| Grid {
            width: w,
            height: h,
            channels: ch,
            bits,
            codes: (0..w * h * ch)
                .map(|_| (next() * 16.0) as u8 % (1 << bits))
                .collect(),
        };
        levels.push(FeatureLevel {
            first_mip: first,
            last_mip: last,
            g0: grid(gw, gh, c0, 4),
            g1: grid((gw / 2).max(1), (gh / 2).max(1), c1, 4),
        });
        first = last + 1;
        gw = (gw / 4).max(1);
        gh = (gh / 4).max(1);
    }
    let sizes = [(input_len(c0, c1), 64), (64, 64), (64, channels)];
    let layers = sizes
        .iter()
        .enumerate()
        .map(|(i, &(inputs, outputs))| Layer {
            inputs,
            outputs,
            activation: if i < 2 {
                Activation::HardGelu
            } else {
                Activation::Identity
            },
            weights: (0..inputs * outputs)
                .map(|_| (next() - 0.5) * 0.3)
                .collect(),
            biases: (0..outputs).map(|_| next() - 0.5).collect(),
            int8: None,
        })
        .collect();
    let channels = (0..channels)
        .map(|i| Channel {
            name: format!("c{i}"),
            semantic: Semantic::Other,
            color_space: ColorSpace::Linear,
            source: None,
            component: 0,
            mapping: OutputMapping::default(),
            derived: None,
        })
        .collect();
    Material {
        texture_set: TextureSet {
            width,
            height,
            mip_count,
            addressing: Addressing::Wrap,
            channels,
            sources: vec![],
        },
        latents: Latents {
            layout: LatentLayout::TwoGridPyramid,
            levels,
        },
        network: Network {
            architecture: Architecture::Mlp,
            precision: WeightPrecision::F16,
            layers,
        },
        metadata: vec![],
    }
}

/// `network` with int8 weights at input scales of the trainer's kind (layer 0 at 128, the
/// hidden layers over `[-0.7, 5.7]`): the cost of an int8 decode does not depend on them.
pub fn int8_network(network: &ntc_format::Network) -> ntc_format::Network {
    network.to_int8(&[(128.0, 0), (40.0, -100)])
}

/// Multiply-adds the network does per decoded texel.
pub fn multiply_adds_per_texel(m: &Material) -> u64 {
    m.network
        .layers
        .iter()
        .map(|l| u64::from(l.inputs) * u64::from(l.outputs))
        .sum()
}

pub use ntc_train::kernels::cpu_name;
