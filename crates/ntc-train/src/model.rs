//! The trainable model: continuous latent grids and an f32 MLP, with a batched forward pass
//! and its manual backward pass over tiles of texels.
//!
//! The forward pass computes exactly what `ntc_format::ReferenceDecoder` computes (same
//! input layout, same summation order), using the format crate's own convention functions
//! (`grid_axis`, `positional_encoding`, `lod_input`); a test checks they agree.

use ntc_format::{
    Activation, Addressing, Architecture, FeatureLevel, Grid as FileGrid, LatentLayout, Latents,
    Layer, Material, Network, OutputMapping, WeightPrecision, dequantize, grid_axis, input_len,
    lod_input, positional_encoding, quantize,
};

use crate::kernels::{Init, Isa, Product, padded, product};
use crate::rng::Rng;

/// Texels processed together through all layers, so activations stay in L1/L2.
pub const TILE: usize = 64;

/// The kernels the tile loops run, chosen at run time.
///
/// `Scalar` computes exactly what `ntc_format::ReferenceDecoder` computes (same operations
/// in the same order, no fused multiply-add): it is the executable check of the others.
/// The rest run the register-blocked products of [`crate::kernels`], which sum in another
/// order and with fused multiply-adds; tests bound their distance to `Scalar`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Reference-order loops.
    Scalar,
    /// Blocked kernels in portable Rust.
    Portable,
    /// Blocked kernels, AVX2 + FMA.
    Avx2,
    /// Blocked kernels, AVX-512 + FMA.
    Avx512,
}

impl Kernel {
    /// Every kernel, slowest first.
    pub const ALL: [Kernel; 4] = [
        Kernel::Scalar,
        Kernel::Portable,
        Kernel::Avx2,
        Kernel::Avx512,
    ];

    pub(crate) fn isa(self) -> Option<Isa> {
        match self {
            Kernel::Scalar => None,
            Kernel::Portable => Some(Isa::Portable),
            Kernel::Avx2 => Some(Isa::Avx2),
            Kernel::Avx512 => Some(Isa::Avx512),
        }
    }

    /// Whether this CPU can run the kernel.
    pub fn is_supported(self) -> bool {
        self.isa().is_none_or(Isa::is_supported)
    }

    /// The fastest kernel this CPU runs, unless `NTC_KERNEL` (`scalar`, `portable`, `avx2`,
    /// `avx512`) names a supported other one.
    pub fn detect() -> Kernel {
        let wanted = match std::env::var("NTC_KERNEL").as_deref() {
            Ok("scalar") => Some(Kernel::Scalar),
            Ok("portable") => Some(Kernel::Portable),
            Ok("avx2") => Some(Kernel::Avx2),
            Ok("avx512") => Some(Kernel::Avx512),
            _ => None,
        };
        if let Some(k) = wanted.filter(|k| k.is_supported()) {
            return k;
        }
        [Kernel::Avx512, Kernel::Avx2]
            .into_iter()
            .find(|k| k.is_supported())
            .unwrap_or(Kernel::Portable)
    }
}

/// A latent grid with continuous values during training.
#[derive(Clone, Debug, PartialEq)]
pub struct LatentGrid {
    /// Cells across.
    pub width: u32,
    /// Cells down.
    pub height: u32,
    /// Values per cell.
    pub channels: u32,
    /// Quantization bits.
    pub bits: u8,
    /// `width * height * channels` values, cell-major as in the file.
    pub values: Vec<f32>,
}

impl LatentGrid {
    /// Quantization step `1 / 2^bits`.
    pub fn step(&self) -> f32 {
        1.0 / (1u32 << self.bits) as f32
    }

    /// The training clamp range `[-(N-1)/2 Q, N/2 Q]`.
    pub fn range(&self) -> (f32, f32) {
        let n = (1u32 << self.bits) as f32;
        (-(n - 1.0) / 2.0 / n, 0.5)
    }

    /// Rounds every value to its quantization level (the values the file will store).
    pub fn quantize_in_place(&mut self) {
        let bits = self.bits;
        for v in &mut self.values {
            *v = dequantize(quantize(*v, bits), bits);
        }
    }
}

/// A feature level of the model.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelLevel {
    /// First mip predicted.
    pub first_mip: u32,
    /// Last mip predicted.
    pub last_mip: u32,
    /// High-resolution grid.
    pub g0: LatentGrid,
    /// Low-resolution grid.
    pub g1: LatentGrid,
}

/// A fully connected layer in f32, stored with rows padded to a multiple of 16 floats
/// (padding is zero and stays zero: it has no gradient).
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// Activation.
    pub activation: Activation,
    /// Weights, `outputs x padded(inputs)`: weight `(o, i)` at `o * padded(inputs) + i`.
    pub w: Vec<f32>,
    /// Biases, `padded(outputs)`.
    pub b: Vec<f32>,
    /// Weights transposed for the forward pass, `inputs x padded(outputs)`; rebuilt by
    /// [`Model::sync_transposed`].
    pub wt: Vec<f32>,
}

impl Dense {
    /// Padded input stride.
    pub fn in_stride(&self) -> usize {
        padded(self.inputs)
    }

    /// Padded output stride.
    pub fn out_stride(&self) -> usize {
        padded(self.outputs)
    }

    /// Weight `(o, i)`.
    pub fn weight(&self, o: usize, i: usize) -> f32 {
        self.w[o * self.in_stride() + i]
    }

    fn from_rows(
        inputs: usize,
        outputs: usize,
        activation: Activation,
        w: &[f32],
        b: &[f32],
    ) -> Dense {
        let (ip, op) = (padded(inputs), padded(outputs));
        let mut wp = vec![0.0; outputs * ip];
        for o in 0..outputs {
            wp[o * ip..o * ip + inputs].copy_from_slice(&w[o * inputs..(o + 1) * inputs]);
        }
        let mut bp = vec![0.0; op];
        bp[..outputs].copy_from_slice(b);
        Dense {
            inputs,
            outputs,
            activation,
            w: wp,
            b: bp,
            wt: vec![0.0; inputs * op],
        }
    }

    /// Weights without padding, `outputs x inputs`.
    pub fn weights_unpadded(&self) -> Vec<f32> {
        let ip = self.in_stride();
        (0..self.outputs)
            .flat_map(|o| self.w[o * ip..o * ip + self.inputs].iter().copied())
            .collect()
    }
}

/// The whole model.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// Width of mip 0.
    pub width: u32,
    /// Height of mip 0.
    pub height: u32,
    /// Mips.
    pub mip_count: u32,
    /// Addressing.
    pub addressing: Addressing,
    /// Feature levels.
    pub levels: Vec<ModelLevel>,
    /// The MLP.
    pub layers: Vec<Dense>,
    /// Per-channel output mapping (identity while training).
    pub mapping: Vec<OutputMapping>,
    kernel: Kernel,
}

/// The sampling of one texel: where its inputs came from, for the backward scatter.
#[derive(Clone, Copy, Debug, Default)]
struct TexelTaps {
    g0: [usize; 4],
    g1: [usize; 4],
    g1_frac: [f32; 2],
}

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
fn prefetch(values: &[f32], far: bool) {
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
}

/// Gradient of one latent grid.
#[derive(Clone, Debug, Default)]
pub struct LatentGrad {
    /// Gradient per value (allocated on first use).
    pub values: Vec<f32>,
}

impl LatentGrad {
    /// Allocates the gradient for `grid` if it is not yet.
    pub fn ensure(&mut self, grid: &LatentGrid) {
        if self.values.len() != grid.values.len() {
            self.values = vec![0.0; grid.values.len()];
        }
    }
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

/// Quantization noise for value `i` of a texel whose stream key is `key`: uniform in
/// `[-half, half)`. A counter-based 32-bit hash (Wellons' lowbias32 of `key + i * golden`),
/// so the values of one texel are independent draws and the loops over them vectorise.
#[inline(always)]
fn noise(key: u32, i: u32, half: f32) -> f32 {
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
fn noise_key(rng: &Rng) -> u32 {
    let s = rng.clone().next_u64();
    (s ^ (s >> 32)) as u32
}

/// hardGELU, written with selects so loops over it vectorise; the same value as
/// `ntc_format::hard_gelu` (same expression).
#[inline(always)]
fn hard_gelu_select(x: f32) -> f32 {
    let mid = x / 3.0 * (x + 1.5);
    let y = if x > 1.5 { x } else { mid };
    if x < -1.5 { 0.0 } else { y }
}

#[inline(always)]
fn activation_grad(act: Activation, z: f32) -> f32 {
    match act {
        Activation::HardGelu => {
            let mid = (2.0 * z + 1.5) / 3.0;
            let d = if z > 1.5 { 1.0 } else { mid };
            if z < -1.5 { 0.0 } else { d }
        }
        _ => 1.0,
    }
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
        mip: u32,
        texels: &[(u32, u32)],
        target: &[f32],
        noise: Option<&[Rng]>,
        train_latents: bool,
        loss_scale: f32,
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
            kernel: Kernel::detect(),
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

    /// Rebuilds every layer's transposed weights after an update.
    pub fn sync_transposed(&mut self) {
        for l in &mut self.layers {
            let (ip, op) = (l.in_stride(), l.out_stride());
            for o in 0..l.outputs {
                for i in 0..l.inputs {
                    l.wt[i * op + o] = l.w[o * ip + i];
                }
            }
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

    /// Fills the tile's inputs for `texels` (at most [`TILE`]) of `mip`. With `noise`, each
    /// latent value read gets uniform noise of one quantization step's width (simulated
    /// quantization), drawn from the per-texel generators.
    #[inline(always)]
    fn gather(&self, mip: u32, texels: &[(u32, u32)], noise: Option<&[Rng]>, work: &mut TileWork) {
        match noise {
            Some(n) => self.gather_with::<true>(mip, texels, &n[..texels.len()], work),
            None => self.gather_with::<false>(mip, texels, &[], work),
        }
    }

    #[inline(always)]
    fn gather_with<const NOISE: bool>(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        rngs: &[Rng],
        work: &mut TileWork,
    ) {
        let (w, h) = self.mip_size(mip);
        let level = &self.levels[self.level_of(mip)];
        let (g0, g1) = (&level.g0, &level.g1);
        let (c0, c1) = (g0.channels as usize, g1.channels as usize);
        let k = self.input_len();
        let kp = padded(k);
        let lod = lod_input(mip, self.mip_count);
        let (h0, h1) = (0.5 * g0.step(), 0.5 * g1.step());
        // First where every texel reads, with its cache lines requested, so the (mostly
        // missing) reads of the whole tile overlap; then the reads.
        for (taps, &(x, y)) in work.taps.iter_mut().zip(texels) {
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
        for (t, &(x, y)) in texels.iter().enumerate() {
            let key = if NOISE { noise_key(&rngs[t]) } else { 0 };
            let row = &mut work.acts[0][t * kp..t * kp + k];
            let taps = &work.taps[t];
            for (n, &base) in taps.g0.iter().enumerate() {
                // Element loops rather than copy_from_slice: these rows are a few floats,
                // where a memcpy call costs more than the copy.
                for (o, &v) in row[n * c0..(n + 1) * c0].iter_mut().zip(&g0.values[base..]) {
                    *o = v;
                }
            }
            if NOISE {
                // One loop over the four cells' values, which lie side by side in the row.
                for (i, o) in row[..4 * c0].iter_mut().enumerate() {
                    *o += noise(key, i as u32, h0);
                }
            }
            let [fx, fy] = taps.g1_frac;
            let out = &mut row[4 * c0..4 * c0 + c1];
            if NOISE {
                // The four corners side by side, each value with its own noise, then the
                // bilinear blend of the noisy corners.
                let corners = &mut work.g1_corners[..4 * c1];
                for (n, &base) in taps.g1.iter().enumerate() {
                    let dst = &mut corners[n * c1..(n + 1) * c1];
                    for (o, &v) in dst.iter_mut().zip(&g1.values[base..]) {
                        *o = v;
                    }
                }
                let first = (4 * c0) as u32;
                for (i, o) in corners.iter_mut().enumerate() {
                    *o += noise(key, first + i as u32, h1);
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

    /// Runs the layers on the first `n` rows of the tile.
    #[inline(always)]
    fn forward_tile(&self, n: usize, work: &mut TileWork) {
        for (l, layer) in self.layers.iter().enumerate() {
            let (before, after) = work.acts.split_at_mut(l + 1);
            let input = &before[l];
            let output = &mut after[0];
            let z = &mut work.zs[l];
            let (ni, no) = (layer.inputs, layer.outputs);
            let (ip, op) = (layer.in_stride(), layer.out_stride());
            match self.kernel.isa() {
                Some(isa) => product(
                    isa,
                    &mut Product {
                        a: input,
                        a_row: ip,
                        a_k: 1,
                        w: &layer.wt,
                        w_row: op,
                        out: z,
                        out_row: op,
                        rows: n,
                        cols: op,
                        depth: ni,
                        init: Init::Bias(&layer.b),
                    },
                ),
                None => {
                    // The reference decoder's order: bias, then inputs ascending.
                    for t in 0..n {
                        let zrow = &mut z[t * op..(t + 1) * op];
                        zrow.copy_from_slice(&layer.b);
                        for (i, &x) in input[t * ip..t * ip + ni].iter().enumerate() {
                            let wrow = &layer.wt[i * op..i * op + no];
                            for (zo, &wo) in zrow.iter_mut().zip(wrow) {
                                *zo += x * wo;
                            }
                        }
                    }
                }
            }
            match layer.activation {
                Activation::HardGelu => {
                    for (o, &zv) in output[..n * op].iter_mut().zip(&z[..n * op]) {
                        *o = hard_gelu_select(zv);
                    }
                }
                act => {
                    for (o, &zv) in output[..n * op].iter_mut().zip(&z[..n * op]) {
                        *o = act.apply(zv);
                    }
                }
            }
        }
    }

    /// Backpropagates the output gradient already in `work.grads[last]` through the first
    /// `n` rows, accumulating into `grads`; with `level`, scatters the input gradient into
    /// that level's latent gradients.
    #[inline(always)]
    fn backward_tile(
        &self,
        n: usize,
        work: &mut TileWork,
        grads: &mut Grads,
        level: Option<usize>,
    ) {
        let last = self.layers.len();
        for l in (0..last).rev() {
            let layer = &self.layers[l];
            let (ni, no) = (layer.inputs, layer.outputs);
            let (ip, op) = (layer.in_stride(), layer.out_stride());
            let (gb, ga) = work.grads.split_at_mut(l + 1);
            let dz = &mut ga[0];
            let din = &mut gb[l];
            // Columns of dA needed: all of a hidden layer's; of the network's input only the
            // latent ones (the first 4 C0 + C1), and none when the latents are not trained.
            let din_cols = match (l, level) {
                (0, None) => None,
                (0, Some(j)) => {
                    let lv = &self.levels[j];
                    Some(padded(4 * lv.g0.channels as usize + lv.g1.channels as usize).min(ip))
                }
                _ => Some(ip),
            };
            let need_din = din_cols.is_some();
            let input = &work.acts[l];
            // dZ = dA * act'(Z), in place.
            if layer.activation == Activation::HardGelu {
                for (d, &zv) in dz[..n * op].iter_mut().zip(&work.zs[l][..n * op]) {
                    *d *= activation_grad(Activation::HardGelu, zv);
                }
            }
            let (dw, db) = (&mut grads.w[l], &mut grads.b[l]);
            for t in 0..n {
                for (b, &g) in db.iter_mut().zip(&dz[t * op..t * op + no]) {
                    *b += g;
                }
            }
            match self.kernel.isa() {
                Some(isa) => {
                    // dW += dZ^T A
                    product(
                        isa,
                        &mut Product {
                            a: dz,
                            a_row: 1,
                            a_k: op,
                            w: input,
                            w_row: ip,
                            out: dw,
                            out_row: ip,
                            rows: no,
                            cols: ip,
                            depth: n,
                            init: Init::Accumulate,
                        },
                    );
                    // dA = dZ W
                    if let Some(cols) = din_cols {
                        product(
                            isa,
                            &mut Product {
                                a: dz,
                                a_row: op,
                                a_k: 1,
                                w: &layer.w,
                                w_row: ip,
                                out: din,
                                out_row: ip,
                                rows: n,
                                cols,
                                depth: no,
                                init: Init::Zero,
                            },
                        );
                    }
                }
                None => {
                    if need_din {
                        din[..n * ip].fill(0.0);
                    }
                    for t in 0..n {
                        let arow = &input[t * ip..t * ip + ni];
                        for o in 0..no {
                            let g = dz[t * op + o];
                            if g == 0.0 {
                                continue;
                            }
                            let dwrow = &mut dw[o * ip..o * ip + ni];
                            for (d, &a) in dwrow.iter_mut().zip(arow) {
                                *d += g * a;
                            }
                            if need_din {
                                let wrow = &layer.w[o * ip..o * ip + ni];
                                let drow = &mut din[t * ip..t * ip + ni];
                                for (d, &w) in drow.iter_mut().zip(wrow) {
                                    *d += g * w;
                                }
                            }
                        }
                    }
                }
            }
        }
        if let Some(j) = level {
            let lv = &self.levels[j];
            let (c0, c1) = (lv.g0.channels as usize, lv.g1.channels as usize);
            let (g0, g1) = (&mut grads.g0[j], &mut grads.g1[j]);
            g0.ensure(&lv.g0);
            g1.ensure(&lv.g1);
            let kp = padded(self.input_len());
            for t in 0..n {
                let d = &work.grads[0][t * kp..(t + 1) * kp];
                let taps = &work.taps[t];
                for (corner, &base) in taps.g0.iter().enumerate() {
                    let dst = &mut g0.values[base..base + c0];
                    for (g, &v) in dst.iter_mut().zip(&d[corner * c0..(corner + 1) * c0]) {
                        *g += v;
                    }
                }
                let [fx, fy] = taps.g1_frac;
                let weights = [
                    (1.0 - fx) * (1.0 - fy),
                    fx * (1.0 - fy),
                    (1.0 - fx) * fy,
                    fx * fy,
                ];
                for (&base, &wgt) in taps.g1.iter().zip(&weights) {
                    let dst = &mut g1.values[base..base + c1];
                    for (g, &v) in dst.iter_mut().zip(&d[4 * c0..4 * c0 + c1]) {
                        *g += wgt * v;
                    }
                }
            }
        }
    }

    /// Network outputs (before the channel mapping) for `texels` of `mip`, into `out`
    /// (`texels.len() x channels`). `work` must come from [`Model::tile_work`].
    pub fn forward(&self, mip: u32, texels: &[(u32, u32)], work: &mut TileWork, out: &mut [f32]) {
        dispatch!(
            self.kernel.isa(),
            self.forward_impl / forward_avx512 / forward_avx2(mip, texels, work, out)
        )
    }

    /// One training pass over `texels` of `mip` with targets `target`
    /// (`texels.len() x channels`): accumulates the gradient of
    /// `sum (y - target)^2 * loss_scale` into `grads` and returns the sum of squared errors.
    /// `noise` holds one generator per texel when latents are trained with simulated
    /// quantization; `train_latents` scatters into the level's latent gradients.
    #[allow(clippy::too_many_arguments)]
    pub fn train_pass(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        target: &[f32],
        noise: Option<&[Rng]>,
        train_latents: bool,
        loss_scale: f32,
        work: &mut TileWork,
        grads: &mut Grads,
    ) -> f64 {
        dispatch!(
            self.kernel.isa(),
            self.train_pass_impl
                / train_pass_avx512
                / train_pass_avx2(
                    mip,
                    texels,
                    target,
                    noise,
                    train_latents,
                    loss_scale,
                    work,
                    grads
                )
        )
    }

    #[inline(always)]
    fn forward_impl(&self, mip: u32, texels: &[(u32, u32)], work: &mut TileWork, out: &mut [f32]) {
        let c = self.channels();
        for (chunk, out) in texels.chunks(TILE).zip(out.chunks_mut(TILE * c)) {
            self.gather(mip, chunk, None, work);
            self.forward_tile(chunk.len(), work);
            let y = &work.acts[self.layers.len()];
            let op = padded(c);
            for (t, o) in out[..chunk.len() * c].chunks_exact_mut(c).enumerate() {
                o.copy_from_slice(&y[t * op..t * op + c]);
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn train_pass_impl(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        target: &[f32],
        noise: Option<&[Rng]>,
        train_latents: bool,
        loss_scale: f32,
        work: &mut TileWork,
        grads: &mut Grads,
    ) -> f64 {
        let c = self.channels();
        let last = self.layers.len();
        let level = train_latents.then(|| self.level_of(mip));
        let mut sse = 0.0f64;
        for (i, chunk) in texels.chunks(TILE).enumerate() {
            let n = chunk.len();
            let noise = noise.map(|r| &r[i * TILE..i * TILE + n]);
            self.gather(mip, chunk, noise, work);
            if let Some(j) = level {
                // The latent gradients this tile will scatter into, fetched while the
                // layers run.
                let lv = &self.levels[j];
                let (c0, c1) = (lv.g0.channels as usize, lv.g1.channels as usize);
                let (g0, g1) = (&mut grads.g0[j], &mut grads.g1[j]);
                g0.ensure(&lv.g0);
                g1.ensure(&lv.g1);
                for taps in &work.taps[..n] {
                    for &b in &taps.g0 {
                        prefetch(&g0.values[b..b + c0], true);
                    }
                    for &b in &taps.g1 {
                        prefetch(&g1.values[b..b + c1], true);
                    }
                }
            }
            self.forward_tile(n, work);
            let y = &work.acts[last];
            let tgt = &target[i * TILE * c..(i * TILE + n) * c];
            let dy = &mut work.grads[last];
            let op = padded(c);
            for t in 0..n {
                let rows = dy[t * op..t * op + c]
                    .iter_mut()
                    .zip(&y[t * op..t * op + c])
                    .zip(&tgt[t * c..(t + 1) * c]);
                for ((d, &yv), &tv) in rows {
                    let e = yv - tv;
                    sse += f64::from(e * e);
                    *d = 2.0 * e * loss_scale;
                }
            }
            self.backward_tile(n, work, grads, level);
        }
        sse
    }

    /// Rounds all latents to their quantization levels.
    pub fn quantize_latents(&mut self) {
        for l in &mut self.levels {
            l.g0.quantize_in_place();
            l.g1.quantize_in_place();
        }
    }

    /// The model as a `.ntc` material's latents and network (weights stored in f16).
    pub fn to_parts(&self) -> (Latents, Network) {
        let grid = |g: &LatentGrid| FileGrid {
            width: g.width,
            height: g.height,
            channels: g.channels,
            bits: g.bits,
            codes: g.values.iter().map(|&v| quantize(v, g.bits)).collect(),
        };
        let latents = Latents {
            layout: LatentLayout::TwoGridPyramid,
            levels: self
                .levels
                .iter()
                .map(|l| FeatureLevel {
                    first_mip: l.first_mip,
                    last_mip: l.last_mip,
                    g0: grid(&l.g0),
                    g1: grid(&l.g1),
                })
                .collect(),
        };
        let network = Network {
            architecture: Architecture::Mlp,
            precision: WeightPrecision::F16,
            layers: self
                .layers
                .iter()
                .map(|l| Layer {
                    inputs: l.inputs as u32,
                    outputs: l.outputs as u32,
                    activation: l.activation,
                    weights: l
                        .weights_unpadded()
                        .iter()
                        .map(|&v| WeightPrecision::F16.round(v))
                        .collect(),
                    biases: l.b[..l.outputs]
                        .iter()
                        .map(|&v| WeightPrecision::F16.round(v))
                        .collect(),
                })
                .collect(),
        };
        (latents, network)
    }

    /// The model that decodes `material` (dequantized latents, weights as stored), for the
    /// fast batched decode of `eval` and `decompress`.
    pub fn from_material(material: &Material) -> Model {
        let t = &material.texture_set;
        let grid = |g: &FileGrid| LatentGrid {
            width: g.width,
            height: g.height,
            channels: g.channels,
            bits: g.bits,
            values: g.codes.iter().map(|&c| dequantize(c, g.bits)).collect(),
        };
        let mut model = Model {
            width: t.width,
            height: t.height,
            mip_count: t.mip_count,
            addressing: t.addressing,
            levels: material
                .latents
                .levels
                .iter()
                .map(|l| ModelLevel {
                    first_mip: l.first_mip,
                    last_mip: l.last_mip,
                    g0: grid(&l.g0),
                    g1: grid(&l.g1),
                })
                .collect(),
            layers: material
                .network
                .layers
                .iter()
                .map(|l| {
                    Dense::from_rows(
                        l.inputs as usize,
                        l.outputs as usize,
                        l.activation,
                        &l.weights,
                        &l.biases,
                    )
                })
                .collect(),
            mapping: t.channels.iter().map(|c| c.mapping).collect(),
            kernel: Kernel::detect(),
        };
        model.sync_transposed();
        model
    }

    /// Decodes every texel of `mip` (stored values, mapped and clamped), on all threads of
    /// the current rayon pool.
    pub fn decode_mip(&self, mip: u32) -> Vec<f32> {
        use rayon::prelude::*;
        let (w, h) = self.mip_size(mip);
        let c = self.channels();
        let mut out = vec![0.0f32; w as usize * h as usize * c];
        out.par_chunks_mut(w as usize * c)
            .enumerate()
            .for_each_init(
                || (self.tile_work(), Vec::with_capacity(w as usize)),
                |(work, texels), (y, row)| {
                    texels.clear();
                    texels.extend((0..w).map(|x| (x, y as u32)));
                    self.forward(mip, texels, work, row);
                    for texel in row.chunks_exact_mut(c) {
                        for (v, m) in texel.iter_mut().zip(&self.mapping) {
                            *v = m.apply(*v);
                        }
                    }
                },
            );
        out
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
}
