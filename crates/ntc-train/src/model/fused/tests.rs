//! The fused pass against the product path, and its helpers' layouts (on AMX only).

use std::arch::x86_64::*;

use super::simd::{bf16_pairs, bf16x16, transpose16};
use super::*;
use crate::kernels::Kernel;
use crate::pipeline::profile::Profile;
use crate::rng::Rng;

/// The fused pass against the product path on the same kernel: both round the same
/// operands to bf16, so they differ only by f32 summation order and hardGELU's `/ 3` as
/// `* 1/3`, which can flip an activation's bf16 rounding (2^-8 relative) here and there:
/// measured up to 1.1e-3 of a tensor's largest value. A wrong layout, stride or padding
/// is off by the size of the values, so the bound is 1e-2. Shapes
/// of every profile (inputs 57 to 89: one to three reductions of 32; 9 outputs), a
/// partial last tile, with noise and latents, at mips of two levels.
#[test]
fn fused_pass_matches_the_product_path() {
    if !Kernel::Amx.is_supported() {
        eprintln!("no AMX here: the fused pass is not checked");
        return;
    }
    let data = crate::io::load::synthetic_set(64, 48, 9);
    let mut rng = Rng::new(5);
    for profile in Profile::ALL {
        let mut model = crate::train::init_model(&data, &profile.shape(), 3);
        assert!(model.set_kernel(Kernel::Amx));
        for l in &mut model.layers {
            let ip = l.in_stride();
            for o in 0..l.outputs {
                for i in 0..l.inputs {
                    l.w[o * ip + i] = rng.uniform(-0.3, 0.3);
                }
            }
        }
        model.sync_transposed();
        for mip in [0u32, 2] {
            let (w, h) = model.mip_size(mip);
            let texels: Vec<(u32, u32)> = (0..150).map(|_| (rng.below(w), rng.below(h))).collect();
            let noise: Vec<Rng> = (0..150).map(|j| Rng::stream(1, 2, j)).collect();
            let m = &data.mips[mip as usize];
            let target: Vec<f32> = texels
                .iter()
                .flat_map(|&(x, y)| {
                    let at = (y * m.width + x) as usize * 9;
                    m.data[at..at + 9].to_vec()
                })
                .collect();
            let run = |fused: bool| {
                let mut work = model.tile_work();
                let mut grads = model.grads();
                let pass = TrainPass {
                    mip,
                    texels: &texels,
                    target: &target,
                    noise: Some(&noise),
                    train_latents: true,
                    loss: LossWeights::uniform(1.0),
                };
                // SAFETY: AMX (and so AVX-512) is supported, checked above.
                let sse = unsafe {
                    if fused {
                        model
                            .train_pass_fused(&pass, &mut work, &mut grads)
                            .expect("packed layers")
                    } else {
                        model.train_pass_avx512(&pass, &mut work, &mut grads)
                    }
                };
                (sse, grads)
            };
            let ((sse_f, gf), (sse_p, gp)) = (run(true), run(false));
            assert!(((sse_f - sse_p) / sse_p).abs() < 1e-5, "{profile} loss");
            let pairs = gf.w.iter().zip(&gp.w).chain(gf.b.iter().zip(&gp.b)).chain(
                gf.g0
                    .iter()
                    .zip(&gp.g0)
                    .chain(gf.g1.iter().zip(&gp.g1))
                    .map(|(a, b)| (&a.values, &b.values)),
            );
            for (k, (a, b)) in pairs.enumerate() {
                assert_eq!(a.len(), b.len());
                let scale = b.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
                let worst = a
                    .iter()
                    .zip(b)
                    .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
                assert!(
                    worst <= 1e-2 * scale,
                    "profile {profile} mip {mip} tensor {k}: {worst:e} of {scale:e}"
                );
            }
        }
    }
}

#[test]
fn transpose_and_bf16_layouts() {
    if !crate::kernels::Kernel::Amx.is_supported() {
        eprintln!("no AMX here: the fused pass's helpers are not checked");
        return;
    }
    let m: Vec<f32> = (0..256).map(|i| i as f32 * 0.37 - 11.0).collect();
    // SAFETY: AVX-512 is present (AMX implies it here).
    unsafe {
        let mut r = [_mm512_setzero_ps(); 16];
        for (k, row) in r.iter_mut().enumerate() {
            *row = _mm512_loadu_ps(m.as_ptr().add(16 * k));
        }
        transpose16(&mut r);
        let mut out = [0.0f32; 256];
        for (k, row) in r.iter().enumerate() {
            _mm512_storeu_ps(out.as_mut_ptr().add(16 * k), *row);
        }
        for i in 0..16 {
            for j in 0..16 {
                assert_eq!(out[16 * j + i], m[16 * i + j], "({i}, {j})");
            }
        }
        let lo = _mm512_loadu_ps(m.as_ptr());
        let hi = _mm512_loadu_ps(m.as_ptr().add(16));
        let mut pairs = [0u16; 32];
        _mm512_storeu_si512(pairs.as_mut_ptr().cast(), bf16_pairs(lo, hi));
        let mut rows = [0u16; 16];
        _mm256_storeu_si256(rows.as_mut_ptr().cast(), bf16x16(lo));
        for i in 0..16 {
            assert_eq!(pairs[2 * i], crate::kernels::bf16_bits(m[i]));
            assert_eq!(pairs[2 * i + 1], crate::kernels::bf16_bits(m[16 + i]));
            assert_eq!(rows[i], crate::kernels::bf16_bits(m[i]));
        }
    }
}
