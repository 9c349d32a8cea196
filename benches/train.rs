//! Training-step throughput: `cargo bench -p ntc-benches --bench train`.
//!
//! For profiles 0.2, 0.5, 1.0 and 2.25 on a synthetic 9-channel 512^2 set, with each kernel
//! this CPU has, criterion times `train_step` in texel-samples per second (`Throughput` is
//! the batch). After each kernel the peak of the unit its products run on (AMX tile loop,
//! AVX512-BF16 dot products, FP32 FMA) is measured on the spot, and the achieved GFLOP/s
//! and fraction of that peak are printed beside the result.

use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ntc_train::io::load::synthetic_set;
use ntc_train::model::Kernel;
use ntc_train::model::Shape;
use ntc_train::tools::bench::{peak_for, peak_unit, training_flops_per_sample};
use ntc_train::train::{TrainConfig, init_model, train};

const BATCH: usize = 8192;

fn train_step(c: &mut Criterion) {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let set = synthetic_set(512, 512, 9);
    eprintln!(
        "train_step on {} ({threads} threads)",
        ntc_benches::cpu_name()
    );
    for profile in ["0.2", "0.5", "1.0", "2.25"] {
        let shape = Shape::profile(profile).expect("known profile");
        let mut group = c.benchmark_group(format!("train_step/profile{profile}"));
        group.throughput(Throughput::Elements(BATCH as u64));
        group.sample_size(10);
        group.measurement_time(Duration::from_secs(8));
        for kernel in Kernel::ALL
            .into_iter()
            .filter(|k| k.is_supported() && *k != Kernel::Scalar)
        {
            let mut model = init_model(&set, &shape, 1);
            model.set_kernel(kernel);
            let flops = training_flops_per_sample(&model);
            let mut samples = 0u64;
            let mut busy = Duration::ZERO;
            group.bench_function(format!("{kernel:?}"), |b| {
                b.iter_custom(|iters| {
                    let config = TrainConfig {
                        steps: Some(iters as u32),
                        batch: BATCH,
                        threads,
                        ..TrainConfig::default()
                    };
                    let start = Instant::now();
                    let report = train(&mut model, &set, &config, |_| {}).expect("train");
                    let elapsed = start.elapsed();
                    samples += report.texel_samples;
                    busy += elapsed;
                    // Criterion divides by iterations; report time per full batch.
                    elapsed.mul_f64(iters as f64 * BATCH as f64 / report.texel_samples as f64)
                })
            });
            if samples == 0 {
                continue; // filtered out on the command line
            }
            let gflops = samples as f64 * flops / busy.as_secs_f64() / 1e9;
            match peak_for(kernel, threads) {
                Some(peak) => eprintln!(
                    "  {kernel:?}: {:.2} M texel-samples/s, {gflops:.1} GFLOP/s = {:.1}% of the {peak:.0} GFLOP/s {} peak measured now",
                    samples as f64 / busy.as_secs_f64() / 1e6,
                    100.0 * gflops / peak,
                    peak_unit(kernel)
                ),
                None => eprintln!("  {kernel:?}: {gflops:.1} GFLOP/s"),
            }
        }
        group.finish();
    }
}

criterion_group!(benches, train_step);
criterion_main!(benches);
