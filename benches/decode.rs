//! Decode benchmarks: the scalar reference decoder's throughput in texels per second.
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

criterion_group!(benches, reference_decoder);
criterion_main!(benches);
