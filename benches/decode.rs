//! CPU decode benchmarks: the scalar reference decoder, and the fast batched SIMD path
//! (`ntc decompress`, `ntc eval`) with f16 and int8 weights against the FMA peak, in texels
//! per second.
//!
//! `cargo bench -p ntc-benches --bench decode`. The material is synthetic (random latents
//! and weights) with the shape of profile 0.5 on a 9-channel 256x256 set: decode cost does
//! not depend on the values, only on the shape (4*12 + 20 + 13 = 81 inputs -> 64 -> 64 -> 9,
//! about 10k multiply-adds per texel).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ntc_format::{Limits, ReferenceDecoder};
use std::hint::black_box;

fn reference_decoder(c: &mut Criterion) {
    let material = ntc_benches::synthetic_material(256, 256, 9, 12, 20);
    let decoder = ReferenceDecoder::new(&material).expect("valid material");
    let (w, h) = material.texture_set.mip_size(2);
    let macs = ntc_benches::multiply_adds_per_texel(&material);
    eprintln!(
        "reference decoder: {} multiply-adds per texel, cpu: {}",
        macs,
        ntc_benches::cpu_name()
    );
    let mut group = c.benchmark_group("reference_decoder");
    group.throughput(Throughput::Elements(u64::from(w * h)));
    group.sample_size(10);
    group.bench_function("decode_mip_64x64_profile0.5_9ch", |b| {
        b.iter(|| {
            decoder
                .decode_mip(black_box(2), &Limits::default())
                .expect("decode")
        })
    });
    group.finish();
}

/// The trainer's batched SIMD forward pass, used by `ntc decompress` and `ntc eval`, on all
/// threads, with each kernel this CPU has; GFLOP/s and the fraction of the FMA peak measured
/// just before are printed beside the result.
fn fast_decoder(c: &mut Criterion) {
    use ntc_train::model::{Kernel, Model};
    use ntc_train::tools::bench::peak_for;
    let float = ntc_benches::synthetic_material(256, 256, 9, 12, 20);
    let mut int8 = float.clone();
    int8.network = ntc_benches::int8_network(&float.network);
    let macs = ntc_benches::multiply_adds_per_texel(&float);
    let texels = u64::from(float.texture_set.width * float.texture_set.height);
    let threads = rayon::current_num_threads();
    let mut group = c.benchmark_group("fast_decoder");
    group.throughput(Throughput::Elements(texels));
    group.sample_size(10);
    // Decoding runs the exact kernels only (the bf16 ones, and the portable one where it is
    // unfused, are for training); int8 networks run their exact integer sums on the same
    // FP32 products.
    let kernels = Kernel::ALL
        .into_iter()
        .filter(|k| k.is_supported() && k.is_exact());
    for (kernel, material) in kernels.flat_map(|k| [(k, &float), (k, &int8)]) {
        let weights = material.network.precision;
        let mut model = Model::from_material(material);
        if !model.set_kernel(kernel) {
            continue;
        }
        // The best of five timed decodes for the printed ratio (the first pays for page
        // faults and waking the pool), then criterion's samples.
        let seconds = (0..5)
            .map(|_| {
                let start = std::time::Instant::now();
                black_box(model.decode_mip(0));
                start.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min);
        let gflops = texels as f64 * 2.0 * macs as f64 / seconds / 1e9;
        match peak_for(kernel, threads) {
            Some(peak) => eprintln!(
                "fast decoder {kernel:?}, {weights:?} weights, {threads} threads: {:.2} M texels/s, {gflops:.1} GFLOP/s = {:.1}% of the {peak:.0} GFLOP/s FMA peak measured now (cpu: {})",
                texels as f64 / seconds / 1e6,
                100.0 * gflops / peak,
                ntc_benches::cpu_name()
            ),
            None => eprintln!("fast decoder {kernel:?}, {weights:?} weights: {gflops:.1} GFLOP/s"),
        }
        group.bench_function(
            format!("{kernel:?}_{weights:?}_mip0_256x256_profile0.5_9ch"),
            |b| b.iter(|| black_box(model.decode_mip(black_box(0)))),
        );
    }
    group.finish();
}

criterion_group!(benches, reference_decoder, fast_decoder);
criterion_main!(benches);
