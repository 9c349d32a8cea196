//! A tile's network inputs: the four G0 cells around each texel, the bilinear blend of G1,
//! the positional encoding and the LOD, in `ntc_format::ReferenceDecoder`'s layout; with
//! uniform noise of one quantization step on every latent value read while training, or
//! (the run's straight-through tail) each value rounded to its code.

use ntc_format::{grid_axis, lod_input, positional_encoding};

use super::{Model, TexelTaps, TileWork};
use crate::kernels::padded;
use crate::rng::Rng;

/// `out[c]` = the bilinear blend of the four corners' `c`-th values (corner order and
/// arithmetic of `ntc_format::ReferenceDecoder`).
#[inline(always)]
fn bilerp(out: &mut [f32], corners: [&[f32]; 4], fx: f32, fy: f32) {
    let [v0, v1, v2, v3] = corners;
    let rows = out.iter_mut().zip(v0).zip(v1).zip(v2).zip(v3);
    for ((((o, &a), &b), &c), &d) in rows {
        let top = a * (1.0 - fx) + b * fx;
        let bottom = c * (1.0 - fx) + d * fx;
        *o = top * (1.0 - fy) + bottom * fy;
    }
}

/// Asks for the cache lines of `values` (a few floats) ahead of use; no effect on results.
#[inline(always)]
pub(super) fn prefetch(values: &[f32], far: bool) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_MM_HINT_T0, _MM_HINT_T1, _mm_prefetch};
        let (first, last) = (
            values.as_ptr(),
            values.as_ptr().wrapping_add(values.len() - 1),
        );
        // SAFETY: a prefetch is a hint: it never faults and changes no state but caches.
        unsafe {
            if far {
                _mm_prefetch::<_MM_HINT_T1>(first.cast());
                _mm_prefetch::<_MM_HINT_T1>(last.cast());
            } else {
                _mm_prefetch::<_MM_HINT_T0>(first.cast());
                _mm_prefetch::<_MM_HINT_T0>(last.cast());
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (values, far);
}

/// Quantization noise for value `i` of a texel whose stream key is `key`: uniform in
/// `[-half, half)`. A counter-based 32-bit hash (Wellons' lowbias32 of `key + i * golden`),
/// so the values of one texel are independent draws and the loops over them vectorise.
#[inline(always)]
pub(super) fn noise(key: u32, i: u32, half: f32) -> f32 {
    let mut x = key.wrapping_add(i.wrapping_mul(0x9E37_79B9));
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846C_A68B);
    x ^= x >> 16;
    ((x >> 8) as f32 * (1.0 / (1u32 << 23) as f32) - 1.0) * half
}

/// The noise key of a texel's random stream.
#[inline(always)]
pub(super) fn noise_key(rng: &Rng) -> u32 {
    let s = rng.clone().next_u64();
    (s ^ (s >> 32)) as u32
}

// What a read of a latent value sees: the value itself (decoding), the value with uniform
// noise of one quantization step (simulated quantization) or the value rounded to its
// grid's nearest code (straight-through: the backward pass treats the rounding as the
// identity, so it needs no change).
const PLAIN: u8 = 0;
const NOISY: u8 = 1;
const ROUNDED: u8 = 2;

/// `ntc_format::dequantize(ntc_format::quantize(v, bits), bits)` in a form that vectorises
/// (ties to even where `quantize` rounds them away from zero: the two differ only on a value
/// exactly halfway between two codes, where both codes are as near).
#[derive(Clone, Copy)]
struct Rounding {
    n: f32,
    q: f32,
    lo: f32,
    hi: f32,
}

impl Rounding {
    fn of(bits: u8) -> Rounding {
        let n = (1u32 << bits) as f32;
        Rounding {
            n,
            q: 1.0 / n,
            lo: -(n / 2.0 - 1.0),
            hi: n / 2.0,
        }
    }

    #[inline(always)]
    fn apply(self, v: f32) -> f32 {
        (v * self.n).round_ties_even().clamp(self.lo, self.hi) * self.q
    }
}

impl Model {
    /// Fills the tile's inputs for `texels` (at most [`TILE`]) of `mip`. With `noise`, each
    /// latent value read gets uniform noise of one quantization step's width (simulated
    /// quantization), drawn from the per-texel generators, or, once the model's
    /// `rounded_reads` is set, is rounded to its code instead.
    #[inline(always)]
    pub(super) fn gather(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        noise: Option<&[Rng]>,
        work: &mut TileWork,
    ) {
        match noise {
            Some(_) if self.rounded_reads => {
                self.gather_with::<ROUNDED, false>(mip, texels, &[], work)
            }
            Some(n) => self.gather_with::<NOISY, false>(mip, texels, &n[..texels.len()], work),
            None => self.gather_with::<PLAIN, false>(mip, texels, &[], work),
        }
    }

    /// [`Model::gather`] with `work.taps` already computed by [`Model::locate`] (and their
    /// cache lines requested a tile ahead).
    #[inline(always)]
    pub(super) fn gather_located(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        noise: Option<&[Rng]>,
        work: &mut TileWork,
    ) {
        match noise {
            Some(_) if self.rounded_reads => {
                self.gather_with::<ROUNDED, true>(mip, texels, &[], work)
            }
            Some(n) => self.gather_with::<NOISY, true>(mip, texels, &n[..texels.len()], work),
            None => self.gather_with::<PLAIN, true>(mip, texels, &[], work),
        }
    }

    /// Where each of `texels` of `mip` reads its latents (into `taps`), with those cache
    /// lines requested, so that the (mostly missing) reads overlap.
    #[inline(always)]
    pub(super) fn locate(&self, mip: u32, texels: &[(u32, u32)], taps: &mut [TexelTaps]) {
        let (w, h) = self.mip_size(mip);
        let level = &self.levels[self.level_of(mip)];
        let (g0, g1) = (&level.g0, &level.g1);
        let (c0, c1) = (g0.channels as usize, g1.channels as usize);
        for (taps, &(x, y)) in taps.iter_mut().zip(texels) {
            let sx = grid_axis(x, w, g0.width, self.addressing);
            let sy = grid_axis(y, h, g0.height, self.addressing);
            let cells = [
                (sx.i0, sy.i0),
                (sx.i1, sy.i0),
                (sx.i0, sy.i1),
                (sx.i1, sy.i1),
            ];
            for (n, &(cx, cy)) in cells.iter().enumerate() {
                taps.g0[n] = (cy as usize * g0.width as usize + cx as usize) * c0;
                prefetch(&g0.values[taps.g0[n]..taps.g0[n] + c0], false);
            }
            let sx = grid_axis(x, w, g1.width, self.addressing);
            let sy = grid_axis(y, h, g1.height, self.addressing);
            let cells = [
                (sx.i0, sy.i0),
                (sx.i1, sy.i0),
                (sx.i0, sy.i1),
                (sx.i1, sy.i1),
            ];
            for (n, &(cx, cy)) in cells.iter().enumerate() {
                taps.g1[n] = (cy as usize * g1.width as usize + cx as usize) * c1;
                prefetch(&g1.values[taps.g1[n]..taps.g1[n] + c1], false);
            }
            taps.g1_frac = [sx.frac, sy.frac];
        }
    }

    #[inline(always)]
    fn gather_with<const READ: u8, const LOCATED: bool>(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        rngs: &[Rng],
        work: &mut TileWork,
    ) {
        let level = &self.levels[self.level_of(mip)];
        let (g0, g1) = (&level.g0, &level.g1);
        let (c0, c1) = (g0.channels as usize, g1.channels as usize);
        let k = self.input_len();
        let kp = padded(k);
        let lod = lod_input(mip, self.mip_count);
        let (h0, h1) = (0.5 * g0.step(), 0.5 * g1.step());
        let (r0, r1) = (Rounding::of(g0.bits), Rounding::of(g1.bits));
        let noisy = READ == NOISY;
        if !LOCATED {
            self.locate(mip, texels, &mut work.taps);
        }
        for (t, &(x, y)) in texels.iter().enumerate() {
            let key = if noisy { noise_key(&rngs[t]) } else { 0 };
            let row = &mut work.acts[0][t * kp..t * kp + k];
            let taps = &work.taps[t];
            for (n, &base) in taps.g0.iter().enumerate() {
                // Element loops rather than copy_from_slice: these rows are a few floats,
                // where a memcpy call costs more than the copy.
                for (o, &v) in row[n * c0..(n + 1) * c0].iter_mut().zip(&g0.values[base..]) {
                    *o = v;
                }
            }
            if noisy {
                // One loop over the four cells' values, which lie side by side in the row.
                for (i, o) in row[..4 * c0].iter_mut().enumerate() {
                    *o += noise(key, i as u32, h0);
                }
            } else if READ == ROUNDED {
                for o in &mut row[..4 * c0] {
                    *o = r0.apply(*o);
                }
            }
            let [fx, fy] = taps.g1_frac;
            let out = &mut row[4 * c0..4 * c0 + c1];
            if READ != PLAIN {
                // The four corners side by side, each value with its own noise (or rounded),
                // then the bilinear blend of the corners.
                let corners = &mut work.g1_corners[..4 * c1];
                for (n, &base) in taps.g1.iter().enumerate() {
                    let dst = &mut corners[n * c1..(n + 1) * c1];
                    for (o, &v) in dst.iter_mut().zip(&g1.values[base..]) {
                        *o = v;
                    }
                }
                if noisy {
                    let first = (4 * c0) as u32;
                    for (i, o) in corners.iter_mut().enumerate() {
                        *o += noise(key, first + i as u32, h1);
                    }
                } else {
                    for o in corners.iter_mut() {
                        *o = r1.apply(*o);
                    }
                }
                let (v0, rest) = corners.split_at(c1);
                let (v1, rest) = rest.split_at(c1);
                let (v2, v3) = rest.split_at(c1);
                bilerp(out, [v0, v1, v2, v3], fx, fy);
            } else {
                let cell = |n: usize| &g1.values[taps.g1[n]..taps.g1[n] + c1];
                bilerp(out, [cell(0), cell(1), cell(2), cell(3)], fx, fy);
            }
            let pe = positional_encoding(x, y);
            row[4 * c0 + c1..4 * c0 + c1 + 12].copy_from_slice(&pe);
            row[k - 1] = lod;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantization_noise_is_uniform_and_independent() {
        // 64 keys x 128 values, as a training tile draws them.
        let half = 0.25f32;
        let draws: Vec<Vec<f64>> = (0..64u32)
            .map(|k| {
                let key = noise_key(&Rng::stream(3, 4, u64::from(k)));
                (0..128).map(|i| f64::from(noise(key, i, half))).collect()
            })
            .collect();
        let all: Vec<f64> = draws.iter().flatten().copied().collect();
        let n = all.len() as f64;
        assert!(all.iter().all(|&v| (-0.25..0.25).contains(&v)));
        let mean = all.iter().sum::<f64>() / n;
        let var = all.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        // Uniform on [-h, h): mean 0 (standard error h / sqrt(3n)), variance h^2 / 3.
        let se = 0.25 / (3.0 * n).sqrt();
        assert!(mean.abs() < 5.0 * se, "mean {mean}");
        assert!((var / (0.0625 / 3.0) - 1.0).abs() < 0.05, "variance {var}");
        // Neighbouring values of a texel, and the same value of neighbouring texels, are
        // uncorrelated.
        let corr = |pairs: Vec<(f64, f64)>| {
            let m = pairs.len() as f64;
            pairs.iter().map(|(a, b)| a * b).sum::<f64>() / m / var
        };
        let within: Vec<(f64, f64)> = draws
            .iter()
            .flat_map(|d| d.windows(2).map(|w| (w[0], w[1])).collect::<Vec<_>>())
            .collect();
        let across: Vec<(f64, f64)> = draws
            .windows(2)
            .flat_map(|d| {
                d[0].iter()
                    .copied()
                    .zip(d[1].iter().copied())
                    .collect::<Vec<_>>()
            })
            .collect();
        for (what, c) in [("within", corr(within)), ("across", corr(across))] {
            assert!(c.abs() < 0.05, "{what} texels: correlation {c}");
        }
    }

    /// A training pass with rounded reads is exactly a pass without noise over the model whose
    /// latents are rounded to their codes, gradients included (the straight-through
    /// estimator: the rounding passes the gradient on unchanged), on every kernel this CPU
    /// runs; and it differs from a pass over the unrounded latents, so the reads do round.
    #[test]
    fn rounded_reads_train_as_the_rounded_model() {
        let data = crate::io::load::synthetic_set(40, 24, 5);
        let mut rng = Rng::new(9);
        for profile in [
            crate::pipeline::profile::Profile::ALL[0],
            crate::pipeline::profile::Profile::ALL[2],
        ] {
            let mut model = crate::train::init_model(&data, &profile.shape(), 7);
            for level in &mut model.levels {
                for g in [&mut level.g0, &mut level.g1] {
                    let (lo, hi) = g.range();
                    for v in &mut g.values {
                        *v = rng.uniform(lo, hi);
                    }
                }
            }
            let mut rounded = model.clone();
            rounded.rounded_reads = true;
            let mut quantized = model.clone();
            quantized.quantize_latents();
            for kernel in crate::kernels::Kernel::ALL
                .into_iter()
                .filter(|k| k.is_supported())
            {
                let run = |m: &Model, mip: u32, noisy: bool| {
                    let mut m = m.clone();
                    assert!(m.set_kernel(kernel));
                    let (w, h) = m.mip_size(mip);
                    let mut rng = Rng::new(u64::from(mip) + 100);
                    let texels: Vec<(u32, u32)> =
                        (0..70).map(|_| (rng.below(w), rng.below(h))).collect();
                    let noise: Vec<Rng> = (0..70).map(|j| Rng::stream(1, 2, j)).collect();
                    let target = vec![0.5f32; texels.len() * m.channels()];
                    let mut work = m.tile_work();
                    let mut grads = m.grads();
                    let pass = crate::model::TrainPass {
                        mip,
                        texels: &texels,
                        target: &target,
                        noise: noisy.then_some(&noise[..]),
                        train_latents: true,
                        loss: crate::model::LossWeights::uniform(1.0),
                    };
                    let sse = m.train_pass(&pass, &mut work, &mut grads);
                    (sse, grads)
                };
                for mip in [0u32, 3] {
                    let seeded = |m, noisy| run(m, mip, noisy);
                    let (sse_r, g_r) = seeded(&rounded, true);
                    let (sse_q, g_q) = seeded(&quantized, false);
                    let (sse_u, _) = seeded(&model, false);
                    assert_eq!(sse_r, sse_q, "{profile} {kernel:?} mip {mip}: loss");
                    assert_eq!(g_r.w, g_q.w, "{profile} {kernel:?} mip {mip}: weights");
                    assert_eq!(g_r.b, g_q.b, "{profile} {kernel:?} mip {mip}: biases");
                    let latents = |g: &crate::model::Grads| {
                        let all = g.g0.iter().chain(&g.g1);
                        all.map(|l| l.values.clone()).collect::<Vec<_>>()
                    };
                    assert_eq!(latents(&g_r), latents(&g_q), "{profile} {kernel:?} latents");
                    assert_ne!(sse_r, sse_u, "{profile} {kernel:?} mip {mip}: not rounded");
                }
            }
        }
    }
}
