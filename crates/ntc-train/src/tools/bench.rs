//! Training throughput against the machine's own FMA peak, measured in one run
//! (`ntc bench-train`, and the criterion benchmarks in `benches/`).

use std::time::Instant;

use anyhow::{Context as _, Result, ensure};

use crate::io::load::TextureSetData;
use crate::kernels::{Kernel, Simd};
use crate::model::Model;
use crate::model::Shape;
use crate::pipeline::Options;
use crate::train::{TrainConfig, init_model, train};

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
        steps: Some(10),
        batch,
        threads,
        // Only mip 0 would be representative; uniform draws are what the trainer does.
        ..TrainConfig::default()
    };
    train(&mut model, set, &config, |_| {})?;
    let config = TrainConfig {
        steps: Some(steps),
        ..config
    };
    let start = Instant::now();
    let report = train(&mut model, set, &config, |_| {})?;
    let secs = start.elapsed().as_secs_f64();
    let samples = report.texel_samples as f64 / secs;
    Ok(Throughput {
        samples_per_second: samples,
        gflops: samples * training_flops_per_sample(&model) / 1e9,
    })
}

/// A real set's training throughput on the path `ntc compress` runs: the shape fitted to
/// `options`' rate for `data`, the latents started from the data, the trainer's schedule
/// (batch growth, importance sampling, the latent passes, the rounded tail), with
/// `kernel`.
#[derive(Clone, Copy, Debug)]
pub struct SetThroughput {
    /// Texel-samples per second and GFLOP/s.
    pub throughput: Throughput,
    /// The fitted model's MLP multiply-adds per texel (its FLOPs differ from a synthetic
    /// run's at the same profile, as its layer widths do).
    pub multiply_adds: u64,
}

/// Trains `data` as [`crate::pipeline::compress_set`] does for `options` (their `steps` are
/// the steps timed), on fresh models, twice: for a fifth of the steps (at least 10), and
/// for that many more. The throughput is the difference of the two runs' texel-samples
/// over the difference of their loop times, so the one-time costs (threads, first touches
/// of the gradient and optimiser buffers) cancel, as the synthetic figure's warm-up
/// excludes them; loading, the shape fit, initialisation and packing are outside both.
///
/// # Errors
/// Options without `steps`, a kernel this CPU lacks, or a run that fails.
pub fn measure_set(
    data: &TextureSetData,
    options: &Options,
    kernel: Kernel,
) -> Result<SetThroughput> {
    let steps = options.train.steps.context("the steps to time")?;
    let warm = (steps / 5).max(10);
    let chosen = options.choose_shape(data)?;
    let fit = data.network_view();
    let run = |steps: u32| -> Result<(crate::train::TrainReport, Model)> {
        let mut model = crate::pipeline::run::fresh_model(data, options, &chosen.shape);
        ensure!(
            model.set_kernel(kernel),
            "{kernel:?} is not supported on this CPU"
        );
        let config = TrainConfig {
            steps: Some(steps),
            time_budget: None,
            ..options.train.clone()
        };
        Ok((train(&mut model, &fit, &config, |_| {})?, model))
    };
    let (short, _) = run(warm)?;
    let (long, model) = run(warm + steps)?;
    let dt = (long.elapsed.as_secs_f64() - short.elapsed.as_secs_f64())
        .max(1e-3 * long.elapsed.as_secs_f64());
    let samples = (long.texel_samples - short.texel_samples) as f64 / dt;
    Ok(SetThroughput {
        throughput: Throughput {
            samples_per_second: samples,
            gflops: samples * training_flops_per_sample(&model) / 1e9,
        },
        multiply_adds: model.multiply_adds(),
    })
}

/// Training throughput and the FMA peak beside it, each the best of `repeats` interleaved
/// measurements: on a shared machine other work only ever slows a run down, so the best
/// of several is the closest to what the code does, and interleaving exposes both to the
/// same conditions.
///
/// # Errors
/// As [`measure_training`].
#[allow(clippy::too_many_arguments)]
pub fn measure_against_peak(
    set: &TextureSetData,
    shape: &Shape,
    kernel: Kernel,
    threads: usize,
    steps: u32,
    batch: usize,
    repeats: u32,
) -> Result<(Throughput, Option<f64>)> {
    let mut best: Option<Throughput> = None;
    let mut peak: Option<f64> = None;
    for _ in 0..repeats.max(1) {
        if let Some(p) = peak_for(kernel, threads) {
            peak = Some(peak.map_or(p, |q| q.max(p)));
        }
        let m = measure_training(set, shape, kernel, threads, steps, batch)?;
        if best.is_none_or(|b| m.samples_per_second > b.samples_per_second) {
            best = Some(m);
        }
    }
    Ok((best.expect("at least one repeat"), peak))
}

/// The peak to compare a kernel with: the peak of the unit its products run on (the AMX
/// tile loop, the AVX512-BF16 dot-product loop, the AVX-512 or AVX2 FMA loop), or the FMA
/// peak of the best FP32 instruction set this CPU has for the scalar and portable paths.
pub fn peak_for(kernel: Kernel, threads: usize) -> Option<f64> {
    let unit = match kernel {
        Kernel::Scalar | Kernel::Portable => crate::kernels::fastest_exact(),
        k => k,
    };
    peak_gflops(unit, threads, 0.5)
}

/// What [`peak_for`] measures for `kernel`: `AMX bf16`, `AVX512-BF16`, `FMA`.
pub fn peak_unit(kernel: Kernel) -> &'static str {
    match kernel {
        Kernel::Amx => "AMX bf16",
        Kernel::Avx512Bf16 => "AVX512-BF16",
        _ => "FP32 FMA",
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
fn peak_avx512bf16(iterations: u64) -> f32 {
    use std::arch::x86_64::*;
    let mut acc = [_mm512_setzero_ps(); 24];
    let a: __m512bh = _mm512_cvtne2ps_pbh(_mm512_set1_ps(0.5), _mm512_set1_ps(0.25));
    let b: __m512bh = _mm512_cvtne2ps_pbh(_mm512_set1_ps(1e-3), _mm512_set1_ps(2e-3));
    for _ in 0..iterations {
        for x in acc.iter_mut() {
            *x = _mm512_dpbf16_ps(*x, a, b);
        }
    }
    acc.iter().map(|&x| _mm512_reduce_add_ps(x)).sum()
}

#[inline(always)]
unsafe fn peak_loop<S: Simd>(iterations: u64) -> f32 {
    // SAFETY: the caller runs with `S`'s instruction set.
    unsafe {
        let mut acc = [S::zero(); 24];
        let (a, b) = (S::splat(0.999_999), S::splat(1e-7));
        for _ in 0..iterations {
            for x in acc.iter_mut() {
                *x = S::fma(*x, a, b);
            }
        }
        // Read every chain, so none can be optimised away.
        let mut sum = 0.0f32;
        let mut out = [0.0f32; 16];
        for x in acc {
            S::store(out.as_mut_ptr(), x);
            sum += out[0];
        }
        sum
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
fn peak_avx512(iterations: u64) -> f32 {
    // SAFETY: this function only runs where AVX-512F was detected.
    unsafe { peak_loop::<crate::kernels::x86::Avx512>(iterations) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn peak_avx2(iterations: u64) -> f32 {
    // SAFETY: this function only runs where AVX2 and FMA were detected.
    unsafe { peak_loop::<crate::kernels::x86::Avx2>(iterations) }
}

/// The peak of the unit `kernel`'s products run on, on `threads` threads, measured for about
/// `seconds`: GFLOP/s of 24 independent FMA (or bf16 dot-product) chains per thread, or of
/// four independent AMX tile products per thread. `None` for the scalar and portable
/// paths, which have no instruction of their own to measure.
///
/// # Panics
/// If this CPU does not support `kernel`.
pub fn peak_gflops(kernel: Kernel, threads: usize, seconds: f64) -> Option<f64> {
    assert!(
        kernel.is_supported(),
        "{kernel:?} is not supported on this CPU"
    );
    // Each loop with the FLOPs of one iteration: 24 chains of 16- or 8-lane FMAs, 24 chains
    // of 16-lane two-pair dot products, 4 tile products of 16 x 16 x 32.
    let (run, flops): (fn(u64) -> f32, f64) = match kernel {
        // SAFETY: support was just checked.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => (|n| unsafe { peak_avx512(n) }, 24.0 * 16.0 * 2.0),
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => (|n| unsafe { peak_avx2(n) }, 24.0 * 8.0 * 2.0),
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512Bf16 => (|n| unsafe { peak_avx512bf16(n) }, 24.0 * 16.0 * 4.0),
        // SAFETY: as above (support includes the OS permission).
        #[cfg(target_arch = "x86_64")]
        Kernel::Amx => (
            |n| {
                unsafe { crate::kernels::amx::peak_loop(n) };
                0.0
            },
            4.0 * crate::kernels::amx::TILE_FLOPS,
        ),
        _ => return None,
    };
    // Calibrate on one thread, then run all threads together for the duration.
    let mut iterations = 1u64 << 16;
    loop {
        let t = Instant::now();
        std::hint::black_box(run(std::hint::black_box(iterations)));
        let e = t.elapsed().as_secs_f64();
        if e > 0.05 {
            iterations = ((iterations as f64) * seconds / e).max(1.0) as u64;
            break;
        }
        iterations *= 4;
    }
    let start = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| std::hint::black_box(run(std::hint::black_box(iterations))));
        }
    });
    Some(iterations as f64 * flops * threads as f64 / start.elapsed().as_secs_f64() / 1e9)
}
