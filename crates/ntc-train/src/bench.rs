//! Training throughput against the machine's own FMA peak, measured in one run
//! (`ntc bench-train`, and the criterion benchmarks in `benches/`).

use std::time::Instant;

use anyhow::Result;

use crate::kernels::{Kernel, Simd};
use crate::load::{ChannelInfo, Mip, TextureSetData, mip_chain};
use crate::model::Model;
use crate::profile::Shape;
use crate::train::{TrainConfig, init_model, train};

/// The CPU model, from `/proc/cpuinfo` where there is one, else the architecture.
pub fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// A smooth, non-trivial `w x h` set of `c` channels (sums of sines) with its mip chain and
/// one source map, for tests and benchmarks (training cost depends on the shape only).
pub fn synthetic_set(w: u32, h: u32, c: usize) -> TextureSetData {
    let mut data = Vec::with_capacity(w as usize * h as usize * c);
    for y in 0..h {
        for x in 0..w {
            for ch in 0..c {
                let (fx, fy) = (x as f32 / w as f32, y as f32 / h as f32);
                let k = ch as f32 + 1.0;
                let v = 0.5
                    + 0.25 * (std::f32::consts::TAU * (k * fx + 0.5 * fy)).sin()
                    + 0.15 * (std::f32::consts::TAU * (2.0 * fy - k * 0.3 * fx)).cos();
                data.push(v.clamp(0.0, 1.0));
            }
        }
    }
    let channels = (0..c)
        .map(|i| ChannelInfo {
            name: format!("c{i}"),
            semantic: ntc_format::Semantic::Other,
            color_space: ntc_format::ColorSpace::Linear,
            source: 0,
            component: i as u8,
        })
        .collect();
    TextureSetData {
        width: w,
        height: h,
        channels,
        sources: vec![ntc_format::SourceMap {
            name: "synthetic.png".into(),
            components: c as u8,
            sample_format: ntc_format::SampleFormat::U8,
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

/// The peak to compare a kernel with: the FMA peak of its instruction set (AVX-512 or
/// AVX2), or of the best one this CPU has for the scalar and portable paths.
pub fn peak_for(kernel: Kernel, threads: usize) -> Option<f64> {
    let simd = match kernel {
        Kernel::Avx512 | Kernel::Avx2 => kernel,
        _ => Kernel::fastest(),
    };
    peak_gflops(simd, threads, 0.5)
}

/// FLOPs of `iterations` rounds of the peak loop: 24 independent chains of `lanes`-wide
/// fused multiply-adds, 2 FLOPs each.
fn peak_flops(iterations: u64, lanes: u64) -> f64 {
    (iterations * 24 * lanes * 2) as f64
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

/// The FP32 fused-multiply-add peak of `kernel`'s instruction set on `threads` threads,
/// measured for about `seconds`: GFLOP/s of 24 independent FMA chains per thread, the
/// machine's ceiling for the blocked kernels. `None` for the scalar and portable paths,
/// which have no FMA instruction to measure.
///
/// # Panics
/// If this CPU does not support `kernel`.
pub fn peak_gflops(kernel: Kernel, threads: usize, seconds: f64) -> Option<f64> {
    assert!(
        kernel.is_supported(),
        "{kernel:?} is not supported on this CPU"
    );
    let run: fn(u64) -> f32 = match kernel {
        // SAFETY: support was just checked.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => |n| unsafe { peak_avx512(n) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => |n| unsafe { peak_avx2(n) },
        _ => return None,
    };
    let lanes = if kernel == Kernel::Avx512 { 16 } else { 8 };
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
    Some(peak_flops(iterations, lanes) * threads as f64 / start.elapsed().as_secs_f64() / 1e9)
}
