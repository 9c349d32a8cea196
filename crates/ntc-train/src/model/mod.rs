//! The trainable model: continuous latent grids and an f32 MLP, with a batched forward pass
//! and its manual backward pass over tiles of texels.
//!
//! The forward pass computes exactly what `ntc_format::ReferenceDecoder` computes (same
//! input layout, same summation order), using the format crate's own convention functions
//! (`grid_axis`, `positional_encoding`, `lod_input`); a test checks they agree.
//!
//! - [`params`]: the parameters (latent grids, layers) and the model's shape;
//! - `gather`: a tile's network inputs, with simulated-quantization noise when training;
//! - `forward`: the layers over a tile, and the batched decode of a whole mip;
//! - `backward`: the loss gradient through the layers into the weights and the latents;
//! - `convert`: to and from a `.ntc` material;
//! - [`decode`]: the one CPU decode entry point, the batched forward pass on an FP32 kernel;
//! - `channels`: latent channels taken out of a trained model (rate control);
//! - `shape`: a model's [`Shape`] and where its feature levels sit in the mip chain.
//!
//! The products run in [`crate::kernels`] with the model's [`Kernel`]; the loops around
//! them are compiled once per instruction set (`instantiate!`) and picked by the same
//! kernel (`dispatch!`).

mod backward;
mod channels;
mod convert;
pub mod decode;
mod forward;
#[cfg(target_arch = "x86_64")]
mod fused;
mod gather;
pub mod params;
mod shape;

pub use crate::kernels::Kernel;
pub use channels::Grid;
pub use convert::{material_from_model, texture_set_of};
pub use params::{Dense, LatentGrid, Model, ModelLevel, Quant};
pub use shape::{LevelLayout, Shape, level_layout};

/// Asks for the cache lines of `values` ahead of use (a hint: no effect on results).
#[inline(always)]
pub(crate) fn prefetch(values: &[f32]) {
    gather::prefetch(values, false);
}

use ntc_format::{Activation, Addressing, OutputMapping, input_len};

use crate::kernels::{PackedW, padded};
use crate::rng::Rng;

/// Texels processed together through all layers, so activations stay in L1/L2.
pub const TILE: usize = 64;

/// The sampling of one texel: where its inputs came from, for the backward scatter.
#[derive(Clone, Copy, Debug, Default)]
struct TexelTaps {
    g0: [usize; 4],
    g1: [usize; 4],
    g1_frac: [f32; 2],
}

/// Scratch buffers for one tile.
#[derive(Clone, Debug)]
pub struct TileWork {
    /// `acts[0]` is the input (`TILE x K`); `acts[l + 1]` the output of layer `l`.
    acts: Vec<Vec<f32>>,
    /// Pre-activations of each layer.
    zs: Vec<Vec<f32>>,
    /// Gradients w.r.t. `acts`.
    grads: Vec<Vec<f32>>,
    taps: Vec<TexelTaps>,
    /// One texel's four G1 corners side by side, for the noisy gather.
    g1_corners: Vec<f32>,
    /// The fused AMX pass's buffers (made on its first use).
    #[cfg(target_arch = "x86_64")]
    fused: Option<Box<fused::FusedWork>>,
}

/// Gradient of one latent grid.
#[derive(Clone, Debug, Default)]
pub struct LatentGrad {
    /// Gradient per value (allocated on first use).
    pub values: Vec<f32>,
    /// Cells scattered into since the last update, one bit per cell (bit `k % 64` of word
    /// `k / 64`), for the sparse update.
    pub touched: Vec<u64>,
}

impl LatentGrad {
    /// Allocates the gradient for `grid` if it is not yet.
    pub fn ensure(&mut self, grid: &LatentGrid) {
        if self.values.len() != grid.values.len() {
            self.values = crate::mem::zeros(grid.values.len());
        }
        let words = grid.cells().div_ceil(64);
        if self.touched.len() != words {
            self.touched = crate::mem::zeros(words);
        }
    }

    /// Marks `cell` as scattered into.
    #[inline(always)]
    pub fn touch(&mut self, cell: usize) {
        self.touched[cell / 64] |= 1 << (cell % 64);
    }
}

/// How much each texel's squared error counts in a training pass's loss: `scale`, times
/// the texel's weight when there are weights (one per texel of the pass; error-driven
/// sampling's importance weights, [`crate::train::TrainConfig::error_sampling`]).
#[derive(Clone, Copy, Debug)]
pub struct LossWeights<'a> {
    /// The factor of every texel.
    pub scale: f32,
    /// Per texel, in the pass's order.
    pub per_texel: Option<&'a [f32]>,
}

impl<'a> LossWeights<'a> {
    /// Every texel counts `scale`.
    pub fn uniform(scale: f32) -> LossWeights<'a> {
        LossWeights {
            scale,
            per_texel: None,
        }
    }

    /// The factor of texel `t`.
    #[inline]
    pub fn of(&self, t: usize) -> f32 {
        self.per_texel.map_or(self.scale, |w| self.scale * w[t])
    }

    /// The weights of texels `start..start + n`.
    #[inline]
    pub fn block(&self, start: usize, n: usize) -> LossWeights<'a> {
        LossWeights {
            scale: self.scale,
            per_texel: self.per_texel.map(|w| &w[start..start + n]),
        }
    }
}

/// One training pass's inputs: `texels` of `mip`, their targets (`texels.len() x
/// channels`, channel-interleaved) and how each counts in the loss. `noise` holds one
/// generator per texel when the latents train with simulated quantization;
/// `train_latents` scatters into the level's latent gradients.
#[derive(Clone, Copy, Debug)]
pub struct TrainPass<'a> {
    /// The mip trained on.
    pub mip: u32,
    /// Its texels, `(x, y)`.
    pub texels: &'a [(u32, u32)],
    /// Their target values.
    pub target: &'a [f32],
    /// Per texel, the quantization noise's stream (`None`: rounded or frozen reads).
    pub noise: Option<&'a [Rng]>,
    /// Whether the latents' gradients are computed.
    pub train_latents: bool,
    /// Every texel's factor in the loss.
    pub loss: LossWeights<'a>,
}

/// Gradient accumulators for the MLP and one level's grids.
#[derive(Clone, Debug)]
pub struct Grads {
    /// Per layer, `outputs x inputs`.
    pub w: Vec<Vec<f32>>,
    /// Per layer.
    pub b: Vec<Vec<f32>>,
    /// Per level, G0 gradient.
    pub g0: Vec<LatentGrad>,
    /// Per level, G1 gradient.
    pub g1: Vec<LatentGrad>,
}

// The tile loops with instruction-set features enabled.
impl Model {
    instantiate!(method forward_impl => forward_avx512, forward_avx2 (
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        work: &mut TileWork,
        out: &mut [f32],
    ));
    instantiate!(method train_pass_impl => train_pass_avx512, train_pass_avx2 (
        &self,
        pass: &TrainPass<'_>,
        work: &mut TileWork,
        grads: &mut Grads,
    ) -> f64);
}

impl Model {
    /// A fresh model with the given levels and hidden layer widths, initialised from `rng`.
    pub fn new(
        width: u32,
        height: u32,
        mip_count: u32,
        levels: Vec<ModelLevel>,
        hidden: &[usize],
        channels: usize,
        rng: &mut Rng,
    ) -> Model {
        let k = input_len(levels[0].g0.channels, levels[0].g1.channels) as usize;
        let mut sizes = vec![k];
        sizes.extend_from_slice(hidden);
        sizes.push(channels);
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(l, io)| {
                let (inputs, outputs) = (io[0], io[1]);
                // PyTorch's default Linear initialisation: U(-1/sqrt(in), 1/sqrt(in)).
                let bound = 1.0 / (inputs as f32).sqrt();
                let w: Vec<f32> = (0..inputs * outputs)
                    .map(|_| rng.uniform(-bound, bound))
                    .collect();
                let b: Vec<f32> = (0..outputs).map(|_| rng.uniform(-bound, bound)).collect();
                let activation = if l + 2 < sizes.len() {
                    Activation::HardGelu
                } else {
                    Activation::Identity
                };
                Dense::from_rows(inputs, outputs, activation, &w, &b)
            })
            .collect();
        let mut model = Model {
            width,
            height,
            mip_count,
            addressing: Addressing::Wrap,
            levels,
            layers,
            mapping: vec![OutputMapping::default(); channels],
            derived: Vec::new(),
            kernel: Kernel::detect(),
            rounded_reads: false,
        };
        model.sync_transposed();
        model
    }

    /// The kernel the tile loops run.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Runs the tile loops with `kernel`; `false` (and no change) if this CPU lacks it.
    pub fn set_kernel(&mut self, kernel: Kernel) -> bool {
        let ok = kernel.is_supported();
        if ok {
            self.kernel = kernel;
            self.sync_transposed();
        }
        ok
    }

    /// Number of output channels.
    pub fn channels(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Network input length.
    pub fn input_len(&self) -> usize {
        self.layers[0].inputs
    }

    /// Index of the level predicting `mip`.
    pub fn level_of(&self, mip: u32) -> usize {
        self.levels
            .iter()
            .position(|l| (l.first_mip..=l.last_mip).contains(&mip))
            .expect("every mip has a level")
    }

    /// Size of `mip`.
    pub fn mip_size(&self, mip: u32) -> (u32, u32) {
        ntc_format::mip_size(self.width, self.height, mip)
    }

    /// Rebuilds every layer's transposed weights after an update, and for a bf16 kernel
    /// the packed forms of both (packed once per step, not once per tile).
    pub fn sync_transposed(&mut self) {
        let bf16 = self.kernel.is_bf16();
        for l in &mut self.layers {
            let (ip, op) = (l.in_stride(), l.out_stride());
            // Quantization-aware training: the forward pass sees each row rounded to int8.
            let rows: std::borrow::Cow<'_, [f32]> = if let Some((_, _, n_int)) = l.simulated_int8()
            {
                let mut rounded = l.w.clone();
                for (o, row) in l.w.chunks_exact(ip).take(l.outputs).enumerate() {
                    let (step, ints) = ntc_format::quantize_row_int8(&row[..n_int]);
                    for (r, q) in rounded[o * ip..].iter_mut().zip(ints) {
                        *r = q * step;
                    }
                }
                rounded.into()
            } else {
                (&l.w[..]).into()
            };
            for o in 0..l.outputs {
                for i in 0..l.inputs {
                    l.wt[i * op + o] = rows[o * ip + i];
                }
            }
            l.packed = bf16.then(|| {
                Box::new((
                    PackedW::new(&l.wt, op, l.inputs, op),
                    PackedW::new(&rows, ip, l.outputs, ip),
                ))
            });
        }
    }

    /// Multiply-adds of one forward evaluation.
    pub fn multiply_adds(&self) -> u64 {
        self.layers
            .iter()
            .map(|l| (l.inputs * l.outputs) as u64)
            .sum()
    }

    /// Scratch buffers for this model's tiles (rows padded like the weights).
    pub fn tile_work(&self) -> TileWork {
        let mut acts = vec![vec![0.0; TILE * padded(self.input_len())]];
        let mut zs = Vec::new();
        for l in &self.layers {
            acts.push(vec![0.0; TILE * l.out_stride()]);
            zs.push(vec![0.0; TILE * l.out_stride()]);
        }
        let grads = acts.clone();
        TileWork {
            acts,
            zs,
            grads,
            taps: vec![TexelTaps::default(); TILE],
            g1_corners: vec![
                0.0;
                4 * self
                    .levels
                    .iter()
                    .map(|l| l.g1.channels as usize)
                    .max()
                    .unwrap_or(0)
            ],
            #[cfg(target_arch = "x86_64")]
            fused: None,
        }
    }

    /// Zeroed gradient accumulators (latent ones are allocated lazily per level).
    pub fn grads(&self) -> Grads {
        Grads {
            w: self.layers.iter().map(|l| vec![0.0; l.w.len()]).collect(),
            b: self.layers.iter().map(|l| vec![0.0; l.b.len()]).collect(),
            g0: vec![LatentGrad::default(); self.levels.len()],
            g1: vec![LatentGrad::default(); self.levels.len()],
        }
    }

    /// Network outputs (before the channel mapping) for `texels` of `mip`, into `out`
    /// (`texels.len() x channels`). `work` must come from [`Model::tile_work`].
    pub fn forward(&self, mip: u32, texels: &[(u32, u32)], work: &mut TileWork, out: &mut [f32]) {
        dispatch!(
            self.kernel,
            self.forward_impl / forward_avx512 / forward_avx2(mip, texels, work, out)
        )
    }

    /// One training pass (see [`TrainPass`]): accumulates the gradient of
    /// `sum over texels t of (y - target)^2 * loss.of(t)` into `grads` and returns the
    /// (unweighted) sum of squared errors. `work` must come from [`Model::tile_work`].
    ///
    /// # Panics
    /// Per-texel loss weights that are not one per texel.
    pub fn train_pass(&self, pass: &TrainPass<'_>, work: &mut TileWork, grads: &mut Grads) -> f64 {
        assert!(
            pass.loss
                .per_texel
                .is_none_or(|w| w.len() == pass.texels.len()),
            "one loss weight per texel"
        );
        #[cfg(target_arch = "x86_64")]
        if self.kernel == Kernel::Amx {
            // SAFETY: a model's kernel is one this CPU supports.
            let fused = unsafe { self.train_pass_fused(pass, work, grads) };
            if let Some(sse) = fused {
                return sse;
            }
        }
        dispatch!(
            self.kernel,
            self.train_pass_impl / train_pass_avx512 / train_pass_avx2(pass, work, grads)
        )
    }
}
