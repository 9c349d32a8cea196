//! The trainer's model against the specification: finite-difference gradient checks for
//! every parameter kind, its forward pass against `ReferenceDecoder`, and short training
//! runs that must learn.

use std::time::Duration;

use ntc_format::{Limits, Material, ReferenceDecoder};
use ntc_train::io::load::TextureSetData;
use ntc_train::io::load::synthetic_set;
use ntc_train::model::Shape;
use ntc_train::model::{Kernel, LossWeights, Model, TrainPass};
use ntc_train::rng::Rng;
use ntc_train::train::{TrainConfig, init_model, train};

/// The pooled quality of `material` decoded (every mip) against `data`.
fn material_quality(material: &Material, data: &TextureSetData) -> ntc_train::eval::Quality {
    ntc_train::eval::quality(
        data,
        &ntc_train::decode(material, ntc_train::Mips::All).mips,
    )
}

/// The pooled PSNR of `model` packed as a material, decoded, against `data`.
fn packed_psnr(model: &Model, data: &TextureSetData) -> f64 {
    let material = ntc_train::material_from_model(model, data, vec![]);
    material_quality(&material, data).psnr
}

fn small_shape() -> Shape {
    Shape {
        g0_shift: 2,
        c0: 3,
        b0: 4,
        c1: 2,
        b1: 4,
        hidden: vec![12, 10],
    }
}

/// Sum of squared errors of `model` on `texels` of `mip` (no noise), and its gradients.
fn sse_and_grads(
    model: &Model,
    data: &TextureSetData,
    mip: u32,
    texels: &[(u32, u32)],
) -> (f64, ntc_train::model::Grads) {
    sse_and_grads_noisy(model, data, mip, texels, None)
}

/// As [`sse_and_grads`], with simulated-quantization noise from one stream per texel.
fn sse_and_grads_noisy(
    model: &Model,
    data: &TextureSetData,
    mip: u32,
    texels: &[(u32, u32)],
    noise: Option<&[Rng]>,
) -> (f64, ntc_train::model::Grads) {
    let c = model.channels();
    let m = &data.mips[mip as usize];
    let target: Vec<f32> = texels
        .iter()
        .flat_map(|&(x, y)| {
            let at = (y * m.width + x) as usize * c;
            m.data[at..at + c].to_vec()
        })
        .collect();
    let mut work = model.tile_work();
    let mut grads = model.grads();
    let pass = TrainPass {
        mip,
        texels,
        target: &target,
        noise,
        train_latents: true,
        loss: LossWeights::uniform(1.0),
    };
    let sse = model.train_pass(&pass, &mut work, &mut grads);
    (sse, grads)
}

/// Agreement of a central finite difference (step 1e-3, of the f32 loss: an FP32 kernel)
/// with an analytic gradient: `|analytic - numeric| <= tolerance x the kind's largest
/// gradient + 5e-4`, the tolerance 2% for an FP32 kernel's gradient and 10% for a bf16
/// kernel's (its products round their operands to bf16; a wrong derivation is off by far
/// more). The absolute term covers f32 rounding of the loss divided by the step (~1e-4
/// here) and the rare hardGELU kink inside the step.
const GRAD_TOLERANCE: f64 = 2e-2;
const GRAD_TOLERANCE_BF16: f64 = 1e-1;
const GRAD_ABSOLUTE: f64 = 5e-4;

fn check(kind: &str, analytic: f32, numeric: f64, scale: f64, tolerance: f64) {
    let err = ((f64::from(analytic) - numeric).abs() - GRAD_ABSOLUTE).max(0.0) / scale;
    assert!(
        err <= tolerance,
        "{kind}: analytic {analytic:e}, finite difference {numeric:e}, error {err:e} (scale {scale:e})"
    );
}

/// On the default kernel (the one training runs: AMX where the CPU has it) and on its exact
/// counterpart.
#[test]
fn gradients_match_finite_differences_for_every_parameter_kind() {
    let default = Kernel::detect();
    for kernel in [default, default.exact()] {
        eprintln!("{kernel:?} gradients against finite differences");
        gradients_match_finite_differences(kernel);
        if kernel.is_exact() {
            break;
        }
    }
}

fn gradients_match_finite_differences(kernel: Kernel) {
    let tolerance = if kernel.is_bf16() {
        GRAD_TOLERANCE_BF16
    } else {
        GRAD_TOLERANCE
    };
    let data = synthetic_set(24, 20, 3);
    let mut model = init_model(&data, &small_shape(), 3);
    assert!(model.set_kernel(kernel));
    // Move off the initial point so hidden units are active in all regimes.
    let config = TrainConfig {
        steps: Some(20),
        batch: 256,
        threads: 1,
        seed: 5,
        ..Default::default()
    };
    train(&mut model, &data, &config, |_| {}).unwrap();
    // Back to continuous latents (training ended by rounding them).
    let mut rng = Rng::new(9);
    for l in &mut model.levels {
        for v in l.g0.values.iter_mut().chain(l.g1.values.iter_mut()) {
            *v += rng.uniform(-0.02, 0.02);
        }
    }
    // The finite differences on an FP32 copy: the loss itself, not its bf16 rounding.
    let analytic = model.clone();
    assert!(model.set_kernel(kernel.exact()));
    for mip in [0u32, 1, 3] {
        let (w, h) = model.mip_size(mip);
        let texels: Vec<(u32, u32)> = (0..40).map(|_| (rng.below(w), rng.below(h))).collect();
        let (base, grads) = sse_and_grads(&analytic, &data, mip, &texels);
        assert!(base > 0.0);
        let eps = 1e-3f32;
        let numeric = |model: &mut Model, set: &dyn Fn(&mut Model, f32)| -> f64 {
            set(model, eps);
            model.sync_transposed();
            let plus = sse_and_grads(model, &data, mip, &texels).0;
            set(model, -2.0 * eps);
            model.sync_transposed();
            let minus = sse_and_grads(model, &data, mip, &texels).0;
            set(model, eps);
            model.sync_transposed();
            (plus - minus) / (2.0 * f64::from(eps))
        };
        // Scale for relative errors: the largest gradient of the kind (tiny gradients are
        // compared with it, as finite differences cannot resolve them better).
        for l in 0..model.layers.len() {
            let scale_w = grads.w[l]
                .iter()
                .fold(1e-3f64, |a, &g| a.max(f64::from(g.abs())));
            for i in (0..model.layers[l].w.len()).step_by(7).take(25) {
                let num = numeric(&mut model, &|m, d| m.layers[l].w[i] += d);
                check(
                    &format!("mip {mip} layer {l} weight {i}"),
                    grads.w[l][i],
                    num,
                    scale_w,
                    tolerance,
                );
            }
            let scale_b = grads.b[l]
                .iter()
                .fold(1e-3f64, |a, &g| a.max(f64::from(g.abs())));
            for i in 0..model.layers[l].b.len() {
                let num = numeric(&mut model, &|m, d| m.layers[l].b[i] += d);
                check(
                    &format!("mip {mip} layer {l} bias {i}"),
                    grads.b[l][i],
                    num,
                    scale_b,
                    tolerance,
                );
            }
        }
        let j = model.level_of(mip);
        for (grid, g) in [(0, &grads.g0[j].values), (1, &grads.g1[j].values)] {
            let scale = g.iter().fold(1e-3f64, |a, &v| a.max(f64::from(v.abs())));
            // The touched latents, and a few untouched ones (gradient 0).
            let touched: Vec<usize> = (0..g.len()).filter(|&i| g[i] != 0.0).collect();
            assert!(!touched.is_empty(), "mip {mip} G{grid}: no latent gradient");
            for &i in touched.iter().step_by(touched.len().div_ceil(30)).chain(
                (0..g.len())
                    .filter(|&i| g[i] == 0.0)
                    .take(3)
                    .collect::<Vec<_>>()
                    .iter(),
            ) {
                let num = numeric(&mut model, &|m, d| {
                    let lv = &mut m.levels[j];
                    if grid == 0 {
                        lv.g0.values[i] += d
                    } else {
                        lv.g1.values[i] += d
                    }
                });
                check(
                    &format!("mip {mip} level {j} G{grid} latent {i}"),
                    g[i],
                    num,
                    scale,
                    tolerance,
                );
            }
        }
    }
}

#[test]
fn trainer_forward_equals_the_reference_decoder_on_the_written_file() {
    let data = synthetic_set(19, 11, 4);
    let model = init_model(&data, &Shape::profile("0.5").unwrap(), 1);
    forward_equals_the_reference_after_training(&data, model);
}

/// The same at level 0 grid sizes no profile's layout has (rate control's resize): the
/// trainer's sample positions and gradients at any grid size are the format's.
#[test]
fn trainer_forward_equals_the_reference_decoder_with_resized_grids() {
    use ntc_train::model::Grid;
    let data = synthetic_set(37, 29, 4);
    let mut model = init_model(&data, &Shape::profile("1.0").unwrap(), 1);
    let l = &model.levels[0];
    let (g0, g1) = ((l.g0.width, l.g0.height), (l.g1.width, l.g1.height));
    model.resize_grid(0, Grid::G0, g0.0 - 2, g0.1 - 1);
    model.resize_grid(0, Grid::G1, g1.0 - 1, g1.1);
    forward_equals_the_reference_after_training(&data, model);
}

fn forward_equals_the_reference_after_training(data: &TextureSetData, mut model: Model) {
    let config = TrainConfig {
        steps: Some(30),
        batch: 128,
        threads: 2,
        ..Default::default()
    };
    train(&mut model, data, &config, |_| {}).unwrap();
    let material = ntc_train::material_from_model(&model, data, vec![]);
    let bytes = material.to_bytes().unwrap();
    let read = Material::from_bytes(&bytes, &Limits::default()).unwrap();
    let reference = ReferenceDecoder::new(&read).unwrap();
    // The trained latents are exactly the stored codes.
    let fast = Model::from_material(&read);
    for (a, b) in model.levels.iter().zip(&fast.levels) {
        assert_eq!(a.g0.values, b.g0.values);
        assert_eq!(a.g1.values, b.g1.values);
    }
    let mut scalar = fast.clone();
    assert!(scalar.set_kernel(Kernel::Scalar));
    // Same operations in the same order: the scalar path agrees bit for bit.
    assert_eq!(worst_difference(&scalar, &reference), 0.0);
    // The dispatched SIMD path (fused multiply-adds) within 1e-5 of the stored values.
    let worst = worst_difference(&fast, &reference);
    eprintln!(
        "{:?} kernel vs reference: max |diff| {worst:e}",
        fast.kernel()
    );
    assert!(
        worst <= 1e-5,
        "{:?} kernel differs from the reference by {worst:e}",
        fast.kernel()
    );
}

fn worst_difference(fast: &Model, reference: &ReferenceDecoder<'_>) -> f32 {
    let read = reference.material();
    let mut worst = 0.0f32;
    let mut texel = vec![0.0; 4];
    for mip in 0..read.texture_set.mip_count {
        let decoded = fast.decode_mip(mip);
        let (w, h) = read.texture_set.mip_size(mip);
        for y in 0..h {
            for x in 0..w {
                reference.decode_texel(mip, x, y, &mut texel);
                let at = (y * w + x) as usize * 4;
                for (a, b) in texel.iter().zip(&decoded[at..at + 4]) {
                    worst = worst.max((a - b).abs());
                }
            }
        }
    }
    worst
}

#[test]
fn a_short_run_learns_a_smooth_set() {
    let data = synthetic_set(64, 64, 3);
    let mut shape = Shape::profile("2.25").unwrap();
    shape.hidden = vec![32, 32];
    let mut model = init_model(&data, &shape, 7);
    let mut losses = Vec::new();
    let config = TrainConfig {
        steps: Some(400),
        batch: 512,
        threads: 2,
        seed: 7,
        ..Default::default()
    };
    let report = train(&mut model, &data, &config, |p| losses.push(p.loss)).unwrap();
    assert_eq!(report.steps, 400);
    assert_eq!(losses.len(), 400);
    let material = ntc_train::material_from_model(&model, &data, vec![]);
    let q = material_quality(&material, &data);
    eprintln!(
        "short run: loss {:.3e} -> {:.3e}, PSNR {:.2} dB",
        losses[10], losses[399], q.psnr
    );
    assert!(
        losses[399] < losses[10] / 4.0,
        "loss {} -> {}",
        losses[10],
        losses[399]
    );
    assert!(q.psnr > 30.0, "PSNR after 400 steps: {:.2} dB", q.psnr);
}

#[test]
fn training_is_deterministic_for_a_seed_and_thread_count() {
    let data = synthetic_set(32, 16, 2);
    let run = |threads| {
        let mut model = init_model(&data, &small_shape(), 11);
        let config = TrainConfig {
            steps: Some(25),
            batch: 300,
            threads,
            seed: 11,
            ..Default::default()
        };
        train(&mut model, &data, &config, |_| {}).unwrap();
        ntc_train::material_from_model(&model, &data, vec![])
            .to_bytes()
            .unwrap()
    };
    assert_eq!(run(2), run(2));
    assert_eq!(run(1), run(1));
    // And for each kernel: a seed, thread count and kernel give the same file.
    let with = |kernel: Kernel| {
        let mut model = init_model(&data, &small_shape(), 11);
        if !model.set_kernel(kernel) {
            return None;
        }
        let config = TrainConfig {
            steps: Some(25),
            batch: 300,
            threads: 2,
            seed: 11,
            ..Default::default()
        };
        train(&mut model, &data, &config, |_| {}).unwrap();
        Some(
            ntc_train::material_from_model(&model, &data, vec![])
                .to_bytes()
                .unwrap(),
        )
    };
    for kernel in Kernel::ALL {
        let first = with(kernel);
        if first.is_none() {
            eprintln!("{kernel:?}: not supported on this CPU, not checked");
        }
        assert_eq!(first, with(kernel), "{kernel:?}");
    }
}

/// Largest `|a - b|` over two gradient sets, relative to the largest magnitude in `b`.
fn grads_distance(a: &ntc_train::model::Grads, b: &ntc_train::model::Grads) -> f64 {
    let pairs =
        a.w.iter()
            .zip(&b.w)
            .chain(a.b.iter().zip(&b.b))
            .chain(a.g0.iter().zip(&b.g0).map(|(x, y)| (&x.values, &y.values)))
            .chain(a.g1.iter().zip(&b.g1).map(|(x, y)| (&x.values, &y.values)));
    let mut worst = 0.0f64;
    for (x, y) in pairs {
        assert_eq!(x.len(), y.len());
        let scale = y.iter().fold(1e-6f64, |m, &v| m.max(f64::from(v.abs())));
        for (p, q) in x.iter().zip(y) {
            worst = worst.max(f64::from((p - q).abs()) / scale);
        }
    }
    worst
}

/// Every dispatched kernel (those this CPU has) against the scalar reference-order path, on
/// random inputs. FP32 kernels: outputs within 1e-5 absolute, gradients within 1e-4 of each
/// tensor's largest value, the loss within 1e-5 relative. bf16 kernels (AVX512-BF16, AMX),
/// whose products round their operands to bf16 (relative 2^-8 each): outputs within 2e-2,
/// gradients within 1e-1 of each tensor's largest value (measured: up to 5e-2 at mip 2,
/// where a tensor's largest values are few), the loss within 2e-2 relative.
#[test]
fn every_kernel_agrees_with_the_scalar_path() {
    let data = synthetic_set(40, 24, 5);
    let mut rng = Rng::new(21);
    for profile in ["0.2", "1.0"] {
        let mut scalar = init_model(&data, &Shape::profile(profile).unwrap(), 2);
        // Random weights of realistic size, so every hardGELU regime is exercised.
        for l in &mut scalar.layers {
            let ip = l.in_stride();
            for o in 0..l.outputs {
                for i in 0..l.inputs {
                    l.w[o * ip + i] = rng.uniform(-0.3, 0.3);
                }
                l.b[o] = rng.uniform(-1.0, 1.0);
            }
        }
        scalar.sync_transposed();
        assert!(scalar.set_kernel(Kernel::Scalar));
        for mip in [0u32, 2] {
            let (w, h) = scalar.mip_size(mip);
            let texels: Vec<(u32, u32)> = (0..150).map(|_| (rng.below(w), rng.below(h))).collect();
            // With the simulated-quantization noise of training, too: the gather runs in
            // each instantiation.
            let noise: Vec<Rng> = (0..texels.len())
                .map(|j| Rng::stream(5, 6, j as u64))
                .collect();
            let (sse, grads) = sse_and_grads(&scalar, &data, mip, &texels);
            let (sse_n, grads_n) = sse_and_grads_noisy(&scalar, &data, mip, &texels, Some(&noise));
            assert!(sse_n != sse, "noise changes the loss");
            let mut out_ref = vec![0.0; texels.len() * 5];
            scalar.forward(mip, &texels, &mut scalar.tile_work(), &mut out_ref);
            for kernel in Kernel::ALL {
                let mut m = scalar.clone();
                if !m.set_kernel(kernel) {
                    eprintln!("{kernel:?}: not supported on this CPU, not compared");
                    continue;
                }
                let (sse_k, grads_k) = sse_and_grads(&m, &data, mip, &texels);
                let (sse_kn, grads_kn) = sse_and_grads_noisy(&m, &data, mip, &texels, Some(&noise));
                let (out_tol, grad_tol, loss_tol) = if kernel.is_bf16() {
                    (2e-2, 1e-1, 2e-2)
                } else {
                    (1e-5, 1e-4, 1e-5)
                };
                let noisy_err = grads_distance(&grads_kn, &grads_n);
                assert!(
                    noisy_err <= grad_tol && ((sse_kn - sse_n) / sse_n).abs() <= loss_tol,
                    "{kernel:?} with noise: gradients {noisy_err:e}, loss {sse_kn} vs {sse_n}"
                );
                let mut out = vec![0.0; texels.len() * 5];
                m.forward(mip, &texels, &mut m.tile_work(), &mut out);
                let out_err = out
                    .iter()
                    .zip(&out_ref)
                    .fold(0.0f32, |a, (x, y)| a.max((x - y).abs()));
                let grad_err = grads_distance(&grads_k, &grads);
                eprintln!(
                    "profile {profile} mip {mip} {kernel:?}: outputs {out_err:e}, gradients {grad_err:e} (noisy {noisy_err:e}), loss {:e}",
                    ((sse_k - sse) / sse).abs()
                );
                assert!(
                    out_err <= out_tol,
                    "{kernel:?} outputs differ by {out_err:e}"
                );
                assert!(
                    grad_err <= grad_tol,
                    "{kernel:?} gradients differ by {grad_err:e}"
                );
                assert!(
                    ((sse_k - sse) / sse).abs() <= loss_tol,
                    "{kernel:?} loss {sse_k} vs {sse}"
                );
            }
        }
    }
}

/// Per-texel loss weights (error-driven sampling's importance weights), in every kernel
/// this CPU has: a weight of 0 leaves a texel out of the gradients, 1 keeps it as the
/// unweighted pass has it, and 3 on every texel is the scale 3; the returned loss is the
/// unweighted sum of squared errors.
#[test]
fn per_texel_loss_weights_scale_each_texels_gradient() {
    let data = synthetic_set(40, 24, 5);
    let mut rng = Rng::new(4);
    let base = init_model(&data, &Shape::profile("1.0").unwrap(), 2);
    let texels: Vec<(u32, u32)> = (0..90).map(|_| (rng.below(40), rng.below(24))).collect();
    let c = base.channels();
    let target: Vec<f32> = texels
        .iter()
        .flat_map(|&(x, y)| {
            let at = (y * 40 + x) as usize * c;
            data.mips[0].data[at..at + c].to_vec()
        })
        .collect();
    let pass = |m: &Model, texels: &[(u32, u32)], target: &[f32], loss: LossWeights<'_>| {
        let mut grads = m.grads();
        let pass = TrainPass {
            mip: 0,
            texels,
            target,
            noise: None,
            train_latents: true,
            loss,
        };
        let sse = m.train_pass(&pass, &mut m.tile_work(), &mut grads);
        (sse, grads)
    };
    // The first 50 texels count, the other 40 do not (spanning a tile boundary).
    let keep: Vec<f32> = (0..90).map(|t| if t < 50 { 1.0 } else { 0.0 }).collect();
    for kernel in Kernel::ALL {
        let mut m = base.clone();
        if !m.set_kernel(kernel) {
            eprintln!("{kernel:?}: not supported on this CPU, not checked");
            continue;
        }
        let (sse_all, all) = pass(&m, &texels, &target, LossWeights::uniform(1.0));
        let (sse_kept, kept) = pass(
            &m,
            &texels,
            &target,
            LossWeights {
                scale: 1.0,
                per_texel: Some(&keep),
            },
        );
        let (_, first) = pass(
            &m,
            &texels[..50],
            &target[..50 * c],
            LossWeights::uniform(1.0),
        );
        assert_eq!(sse_kept, sse_all, "{kernel:?}: the loss is unweighted");
        let d = grads_distance(&kept, &first);
        assert!(d <= 1e-5, "{kernel:?}: weight 0 leaves a texel out ({d:e})");
        assert!(
            grads_distance(&all, &first) > 1e-2,
            "{kernel:?}: the 40 texels matter"
        );
        let three = vec![3.0f32; 90];
        let (_, tripled) = pass(
            &m,
            &texels,
            &target,
            LossWeights {
                scale: 1.0,
                per_texel: Some(&three),
            },
        );
        let (_, scaled) = pass(&m, &texels, &target, LossWeights::uniform(3.0));
        let d = grads_distance(&tripled, &scaled);
        assert!(d <= 1e-5, "{kernel:?}: weight 3 is scale 3 ({d:e})");
    }
}

/// Error-driven sampling (`TrainConfig::error_sampling`) trains as well as uniform
/// sampling on a small generated set (within 0.5 dB: its weights keep the loss the plain
/// mean), is a function of the seed, and a share outside 0 to 0.9 is refused by name.
#[test]
fn error_driven_sampling_trains_and_is_deterministic() {
    let data = synthetic_set(128, 128, 4);
    let psnr = |share: f32| {
        let mut model = init_model(&data, &small_shape(), 3);
        let config = TrainConfig {
            steps: Some(600),
            batch: 256,
            threads: 2,
            seed: 3,
            error_sampling: share,
            ..Default::default()
        };
        train(&mut model, &data, &config, |_| {}).unwrap();
        packed_psnr(&model, &data)
    };
    let (uniform, driven) = (psnr(0.0), psnr(0.5));
    eprintln!("uniform {uniform:.3} dB, error-driven {driven:.3} dB");
    assert!(driven != uniform, "the share changes the draws");
    assert!(
        driven >= uniform - 0.5,
        "{driven:.3} dB against {uniform:.3}"
    );
    assert_eq!(psnr(0.5), driven);
    let mut model = init_model(&data, &small_shape(), 3);
    for bad in [0.95, -0.1] {
        let config = TrainConfig {
            steps: Some(2),
            error_sampling: bad,
            ..Default::default()
        };
        let e = train(&mut model, &data, &config, |_| {}).unwrap_err();
        assert!(e.to_string().contains("error-driven"), "{e}");
    }
}

/// `TrainConfig::latent_lr_level_ratio`: at a ratio near 0 only level 0's latents move
/// (the others round back to their starting codes), at 1 every level's do; a ratio of 0 is
/// refused by name.
#[test]
fn the_latent_rate_falls_by_the_ratio_per_level() {
    let data = synthetic_set(128, 128, 4);
    let start = init_model(&data, &small_shape(), 3);
    assert!(start.levels.len() >= 3);
    let mut rounded = start.clone();
    rounded.quantize_latents();
    let moved = |ratio: f32| {
        let mut model = start.clone();
        let config = TrainConfig {
            steps: Some(300),
            batch: 256,
            threads: 2,
            seed: 3,
            latent_interval: 1,
            uniform_lod_fraction: 0.5,
            latent_lr_level_ratio: ratio,
            ..Default::default()
        };
        train(&mut model, &data, &config, |_| {}).unwrap();
        model
            .levels
            .iter()
            .zip(&rounded.levels)
            .map(|(a, b)| {
                a.g0.values
                    .iter()
                    .zip(&b.g0.values)
                    .filter(|(x, y)| x != y)
                    .count()
            })
            .collect::<Vec<usize>>()
    };
    let (still, all) = (moved(1e-6), moved(1.0));
    eprintln!("latents moved per level: ratio 1e-6 {still:?}, ratio 1 {all:?}");
    assert!(
        still[0] > 0 && all.iter().all(|&n| n > 0),
        "{still:?} {all:?}"
    );
    assert!(still[1..].iter().all(|&n| n == 0), "{still:?}");
    let mut model = start.clone();
    let config = TrainConfig {
        steps: Some(2),
        latent_lr_level_ratio: 0.0,
        ..Default::default()
    };
    let e = train(&mut model, &data, &config, |_| {}).unwrap_err();
    assert!(e.to_string().contains("ratio"), "{e}");
}

/// The quality guard of the bf16 kernels: at equal steps, a material trained with bf16
/// products (AMX, else AVX512-BF16) scores within 0.1 dB of one trained with the FP32
/// kernel, on a small generated set at profiles 0.5 and 1.0 (both decoded exactly, by the
/// FP32 path). Skipped, and said so, on a CPU without either.
#[test]
fn bf16_training_is_within_a_tenth_of_a_db_of_fp32() {
    let Some(bf16) = [Kernel::Amx, Kernel::Avx512Bf16]
        .into_iter()
        .find(|k| k.is_supported())
    else {
        eprintln!("no bf16 kernel on this CPU: the guard is not checked here");
        return;
    };
    let data = synthetic_set(96, 96, 5);
    for profile in ["0.5", "1.0"] {
        let psnr = |kernel: Kernel| {
            let mut model = init_model(&data, &Shape::profile(profile).unwrap(), 4);
            assert!(model.set_kernel(kernel));
            let config = TrainConfig {
                steps: Some(600),
                batch: 2048,
                threads: 2,
                seed: 4,
                ..Default::default()
            };
            train(&mut model, &data, &config, |_| {}).unwrap();
            packed_psnr(&model, &data)
        };
        let (exact, rounded) = (psnr(bf16.exact()), psnr(bf16));
        eprintln!("profile {profile}: FP32 {exact:.3} dB, {bf16:?} {rounded:.3} dB");
        assert!(
            rounded >= exact - 0.1,
            "profile {profile}: {bf16:?} {rounded:.3} dB against FP32 {exact:.3} dB"
        );
    }
}

/// `latent_interval`: a level's latents take their Adam step once per that many of its
/// steps (on the summed gradients), the network every step, and grids large for the batch
/// space them out further (`latent_values_per_texel`); 0 is refused by name.
#[test]
fn latents_update_once_per_interval() {
    let data = synthetic_set(32, 32, 3);
    let run_spaced = |interval: u32, per_texel: u32, batch: usize, steps: u32| {
        let mut model = init_model(&data, &small_shape(), 7);
        let mut start = model.clone();
        for l in &mut start.levels {
            l.g0.quantize_in_place();
            l.g1.quantize_in_place();
        }
        let config = TrainConfig {
            steps: Some(steps),
            batch,
            threads: 1,
            seed: 7,
            finetune_fraction: 0.0,
            uniform_lod_fraction: 0.0,
            latent_interval: interval,
            latent_values_per_texel: per_texel,
            ..Default::default()
        };
        train(&mut model, &data, &config, |_| {}).unwrap();
        let latents_moved = model.levels != start.levels;
        let finest_moved = model.levels[0] != start.levels[0];
        let network_moved = model
            .layers
            .iter()
            .zip(&start.layers)
            .any(|(a, b)| a.w != b.w);
        (latents_moved, finest_moved, network_moved)
    };
    let run = |interval, steps| {
        let (latents, _, network) = run_spaced(interval, 0, 256, steps);
        (latents, network)
    };
    // One step: the latents move only when they update every step.
    assert_eq!(run(1, 1), (true, true));
    assert_eq!(run(2, 1), (false, true));
    // Enough steps for every level drawn to reach its interval.
    assert_eq!(run(2, 40), (true, true));
    // The default spacing leaves this small set's levels at the interval...
    let per_texel = TrainConfig::default().latent_values_per_texel;
    assert_eq!(run_spaced(1, per_texel, 256, 1), run_spaced(1, 0, 256, 1));
    // ...and at one value per texel of a 64-texel batch the finest level's grids are large
    // for it: their updates come once per 4 or more of its steps, so 3 steps leave them
    // where they started, which 3 steps at the interval alone do not.
    let model = init_model(&data, &small_shape(), 7);
    let values = model.levels[0].latent_count();
    let spaced = TrainConfig {
        batch: 64,
        latent_interval: 1,
        latent_values_per_texel: 1,
        ..Default::default()
    };
    let spacing = ntc_train::train::level_latent_interval(&spaced, values);
    assert!(spacing >= 4, "{values} values: every {spacing} steps");
    assert!(run_spaced(1, 0, 64, 3).1);
    let (_, finest_moved, network_moved) = run_spaced(1, 1, 64, 3);
    assert!(!finest_moved && network_moved);
    let mut model = init_model(&data, &small_shape(), 7);
    let config = TrainConfig {
        latent_interval: 0,
        ..Default::default()
    };
    let err = train(&mut model, &data, &config, |_| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("latent update interval"), "{err}");
}

/// The sparse latent update (touched cells, the rest caught up) trains as well as the dense
/// pass at equal steps: within 0.1 dB, on a set whose batch touches a fraction of G0's cells
/// each step (64 texels of 128^2, 32^2 cells), so the catch-up is what is tested.
#[test]
fn sparse_latent_update_trains_like_the_dense_pass() {
    let data = synthetic_set(128, 128, 4);
    let psnr = |sparse: bool| {
        let mut model = init_model(&data, &small_shape(), 3);
        let config = TrainConfig {
            steps: Some(800),
            batch: 64,
            threads: 2,
            seed: 3,
            latent_interval: 1,
            latent_values_per_texel: 0,
            sparse_latents: sparse,
            ..Default::default()
        };
        train(&mut model, &data, &config, |_| {}).unwrap();
        packed_psnr(&model, &data)
    };
    let (dense, sparse) = (psnr(false), psnr(true));
    eprintln!("dense {dense:.3} dB, sparse {sparse:.3} dB");
    assert!(
        (sparse - dense).abs() <= 0.1,
        "sparse {sparse:.3} dB, dense {dense:.3} dB"
    );
}

/// Training for int8 (`TrainConfig::int8`): the material stores int8 weights, and the
/// quantization-aware steps keep it close to the f16 material of the same run. Every kernel
/// family takes part: the fused AMX pass where the CPU has it, the product path elsewhere.
#[test]
fn int8_training_stays_close_to_f16() {
    let data = synthetic_set(64, 64, 4);
    let run = |int8: bool| {
        let mut model = init_model(&data, &small_shape(), 5);
        let config = TrainConfig {
            steps: Some(600),
            batch: 256,
            threads: 2,
            seed: 5,
            int8,
            ..Default::default()
        };
        train(&mut model, &data, &config, |_| {}).unwrap();
        let material = ntc_train::material_from_model(&model, &data, vec![]);
        let back = Material::from_bytes(&material.to_bytes().unwrap(), &Limits::default()).unwrap();
        let psnr = material_quality(&back, &data).psnr;
        (back, psnr)
    };
    let (_, f16_psnr) = run(false);
    let (int8, int8_psnr) = run(true);
    assert_eq!(int8.network.precision, ntc_format::WeightPrecision::Int8);
    let hidden = int8.network.layers[1].int8.as_ref().unwrap();
    assert!(
        hidden.input_offset < 0,
        "hardGELU's outputs are mostly positive: {hidden:?}"
    );
    eprintln!("f16 {f16_psnr:.3} dB, int8 {int8_psnr:.3} dB");
    assert!(
        int8_psnr > f16_psnr - 0.2,
        "int8 {int8_psnr:.3} dB, f16 {f16_psnr:.3} dB"
    );
}

/// A time budget alone sets a run's length and its schedule: the run ends once the budget
/// is spent (not at some default step count), and its rounded tail (straight-through, then
/// any finetune) takes the budget's last share; `steps` given beside a budget caps the run.
#[test]
fn a_time_budget_alone_sets_the_length_and_the_schedule() {
    let data = synthetic_set(32, 32, 3);
    let budget = Duration::from_millis(1500);
    let run = |steps: Option<u32>, budget: Duration| {
        let mut model = init_model(&data, &small_shape(), 7);
        let config = TrainConfig {
            steps,
            time_budget: Some(budget),
            batch: 256,
            threads: 1,
            ..Default::default()
        };
        let mut first_rounded = None;
        let mut last = None;
        let report = train(&mut model, &data, &config, |p| {
            if p.rounded && first_rounded.is_none() {
                first_rounded = Some(p.elapsed);
            }
            last = Some(*p);
        })
        .unwrap();
        (report, first_rounded, last.expect("progress was reported"))
    };
    let (report, rounded, last) = run(None, budget);
    assert!(
        report.elapsed >= budget,
        "ended early: {:?}",
        report.elapsed
    );
    // One step of this set takes milliseconds; the bound is generous for a loaded machine.
    assert!(
        report.elapsed < budget + Duration::from_secs(5),
        "overran: {:?}",
        report.elapsed
    );
    assert_eq!(
        (last.step, last.steps, last.done),
        (report.steps, report.steps, 1.0)
    );
    let rounded = rounded.expect("the run reached its rounded tail");
    let defaults = TrainConfig::default();
    let share = 1.0 - defaults.finetune_fraction - defaults.straight_through_fraction;
    assert!(
        rounded.as_secs_f64() >= f64::from(share) * budget.as_secs_f64(),
        "the rounded tail began at {rounded:?} of {budget:?}"
    );
    // A cap of steps ends a long budget early, with the whole schedule.
    let (report, rounded, last) = run(Some(30), Duration::from_secs(600));
    assert_eq!(report.steps, 30);
    assert!(
        report.elapsed < Duration::from_secs(60),
        "{:?}",
        report.elapsed
    );
    assert!(rounded.is_some() && last.done == 1.0, "{last:?}");
}

/// With neither steps nor a budget, a run trains for the default budget of its set's size:
/// 5 minutes at 1024^2 and above, in proportion below (at least 30 s).
#[test]
fn the_default_budget_follows_the_set_size() {
    use ntc_train::train::default_time_budget;
    assert_eq!(default_time_budget(1024, 1024), Duration::from_secs(300));
    assert_eq!(default_time_budget(4096, 2048), Duration::from_secs(300));
    assert_eq!(default_time_budget(1024, 512), Duration::from_secs(150));
    assert_eq!(default_time_budget(64, 64), Duration::from_secs(30));
}

#[test]
fn auto_init_starts_runs_short_for_their_grids_from_the_data() {
    use ntc_train::train::{LatentInit, PCA_SAMPLES_PER_VALUE, starts_from_data};
    let data = synthetic_set(32, 32, 3);
    let model = init_model(&data, &small_shape(), 7);
    let values = model.levels[0].latent_count() as f64;
    let batch = 64;
    // The steps that give each first-level value `samples` texel-samples.
    let steps_for = |samples: f64| (samples * values / batch as f64).round() as u32;
    let decide = |init: LatentInit, steps: Option<u32>, budget: Option<Duration>| {
        let config = TrainConfig {
            steps,
            time_budget: budget,
            batch,
            threads: 1,
            seed: 7,
            latent_init: init,
            ..Default::default()
        };
        starts_from_data(&model, &data, &config).unwrap()
    };
    let (short, long) = (
        steps_for(PCA_SAMPLES_PER_VALUE / 2.0),
        steps_for(PCA_SAMPLES_PER_VALUE * 2.0),
    );
    assert!(short >= 1 && long > short);
    // A step run: decided by its steps alone, with no probe.
    assert_eq!(
        decide(LatentInit::Auto, Some(short), None),
        (true, Duration::ZERO)
    );
    assert_eq!(
        decide(LatentInit::Auto, Some(long), None),
        (false, Duration::ZERO)
    );
    // An explicit choice is kept whatever the run's length.
    assert!(!decide(LatentInit::Uniform, Some(short), None).0);
    assert!(decide(LatentInit::Pca, Some(long), None).0);
    // A budgeted run times a probe: an hour on a 32^2 set is thousands of samples a value,
    // a microsecond none (a step cap shortens a long budget).
    let (from_data, probe) = decide(LatentInit::Auto, None, Some(Duration::from_secs(3600)));
    assert!(!from_data && probe > Duration::ZERO);
    assert!(decide(LatentInit::Auto, None, Some(Duration::from_micros(1))).0);
    assert!(
        decide(
            LatentInit::Auto,
            Some(short),
            Some(Duration::from_secs(3600))
        )
        .0
    );
}
