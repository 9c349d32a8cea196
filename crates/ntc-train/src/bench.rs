//! Training throughput against the machine's own FMA peak, measured in one run
//! (`ntc bench-train`, and the criterion benchmarks in `benches/`).

use std::time::Instant;

use anyhow::Result;

use crate::kernels::{Isa, peak_gflops};
use crate::load::{ChannelInfo, Mip, TextureSetData, mip_chain};
use crate::model::{Kernel, Model};
use crate::profile::Shape;
use crate::train::{TrainConfig, init_model, train};

/// A smooth synthetic `size x size` set of `channels` channels (sums of sines per channel),
/// for benchmarks: training cost depends on the shape, not the content.
pub fn synthetic_set(size: u32, channels: usize) -> TextureSetData {
    let mut data = Vec::with_capacity(size as usize * size as usize * channels);
    for y in 0..size {
        for x in 0..size {
            for c in 0..channels {
                let (u, v) = (x as f32 / size as f32, y as f32 / size as f32);
                let k = c as f32 + 1.0;
                data.push(
                    0.5 + 0.4 * (std::f32::consts::TAU * (k * u + v * (3.0 - k * 0.2))).sin(),
                );
            }
        }
    }
    TextureSetData {
        width: size,
        height: size,
        channels: (0..channels)
            .map(|c| ChannelInfo {
                name: format!("c{c}"),
                semantic: ntc_format::Semantic::Other,
                color_space: ntc_format::ColorSpace::Linear,
                source: 0,
                component: c as u8,
            })
            .collect(),
        sources: vec![],
        mips: mip_chain(
            Mip {
                width: size,
                height: size,
                data,
            },
            channels,
        ),
    }
}

/// FLOPs of the MLP per texel-sample in training, counting a multiply-add as 2: the forward
/// pass, the weight gradients, and the input gradients of every layer (the first layer's
/// feed the latents).
pub fn training_flops_per_sample(model: &Model) -> f64 {
    3.0 * 2.0 * model.multiply_adds() as f64
}

/// One throughput measurement.
#[derive(Clone, Copy, Debug)]
pub struct Throughput {
    /// Texel-samples per second.
    pub samples_per_second: f64,
    /// MLP GFLOP/s (multiply-add = 2 FLOPs).
    pub gflops: f64,
}

/// Trains `steps` steps of `batch` texels on `set` at `shape` with `kernel` on `threads`
/// threads, after a short warm-up, and reports the throughput.
///
/// # Errors
/// If training fails to start (thread pool).
pub fn measure_training(
    set: &TextureSetData,
    shape: &Shape,
    kernel: Kernel,
    threads: usize,
    steps: u32,
    batch: usize,
) -> Result<Throughput> {
    let mut model = init_model(set, shape, 1);
    anyhow::ensure!(
        model.set_kernel(kernel),
        "{kernel:?} is not supported on this CPU"
    );
    let config = TrainConfig {
        steps: 10,
        batch,
        threads,
        // Only mip 0 would be representative; uniform draws are what the trainer does.
        ..TrainConfig::default()
    };
    train(&mut model, set, &config, |_| {})?;
    let config = TrainConfig { steps, ..config };
    let start = Instant::now();
    let report = train(&mut model, set, &config, |_| {})?;
    let secs = start.elapsed().as_secs_f64();
    let samples = report.texel_samples as f64 / secs;
    Ok(Throughput {
        samples_per_second: samples,
        gflops: samples * training_flops_per_sample(&model) / 1e9,
    })
}

/// The peak to compare a kernel with: the FMA peak of its instruction set (AVX-512 or
/// AVX2), or of the best one this CPU has for the scalar and portable paths.
pub fn peak_for(kernel: Kernel, threads: usize) -> Option<f64> {
    let isa = match kernel {
        Kernel::Avx512 => Isa::Avx512,
        Kernel::Avx2 => Isa::Avx2,
        _ if Isa::Avx512.is_supported() => Isa::Avx512,
        _ if Isa::Avx2.is_supported() => Isa::Avx2,
        _ => return None,
    };
    peak_gflops(isa, threads, 0.5)
}
