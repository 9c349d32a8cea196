//! The scalar reference decoder: the executable specification of what a texel decodes to.
//!
//! Every step follows `docs/FORMAT.md` §6, in the same order and with the
//! same integer arithmetic for addresses. The trainer's forward pass, the SIMD decoders and
//! the WGSL decoder are tested against this code. It favours being obviously right over
//! being fast.

use crate::codec::{MAX_LAYER_WIDTH, input_len, validate};
use crate::error::{Error, Result};
use crate::limits::Limits;
use crate::model::*;

/// Where one axis of a texel centre falls on a grid: the two cells either side of it and the
/// bilinear weight of the second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisSample {
    /// The cell at or before the sample point (after addressing).
    pub i0: u32,
    /// The cell after it (after addressing).
    pub i1: u32,
    /// Weight of `i1` in bilinear interpolation, in `[0, 1)`; `i0` gets `1 - frac`.
    pub frac: f32,
}

/// Maps texel `x` of a mip `mip_extent` texels wide onto a grid `grid_extent` cells wide.
///
/// Texel `x` has its centre at `(x + 0.5) / mip_extent` in normalised coordinates, and grid
/// cell `i` its centre at `(i + 0.5) / grid_extent`. In cell units the sample point is
/// `s = (2x + 1) * grid_extent / (2 * mip_extent) - 0.5`; `i0 = floor(s)`, `i1 = i0 + 1`,
/// `frac = s - i0`, computed exactly with integers (`t = (2x+1) g`, `d = 2 w`, `q = t / d`,
/// `r = t % d`: if `2r >= d` then `i0 = q`, `frac = (2r - d) / 2d`, else `i0 = q - 1`,
/// `frac = (2r + d) / 2d`). Then `i0` and `i1` are wrapped modulo `grid_extent` or clamped
/// to `0..grid_extent`.
///
/// ```
/// use ntc_format::{Addressing, AxisSample, grid_axis};
/// // Texel 0 of an 8-texel mip on a 2-cell grid sits 3/8 of a cell before cell 0's centre.
/// let s = grid_axis(0, 8, 2, Addressing::Wrap);
/// assert_eq!(s, AxisSample { i0: 1, i1: 0, frac: 0.625 });
/// let s = grid_axis(0, 8, 2, Addressing::Clamp);
/// assert_eq!((s.i0, s.i1), (0, 0));
/// ```
///
/// # Panics
/// If `x >= mip_extent`, or an extent is 0 or above [`crate::MAX_DIMENSION`].
#[inline]
pub fn grid_axis(x: u32, mip_extent: u32, grid_extent: u32, addressing: Addressing) -> AxisSample {
    assert!(x < mip_extent && mip_extent <= crate::MAX_DIMENSION);
    assert!((1..=crate::MAX_DIMENSION).contains(&grid_extent));
    // Fits in u32: (2x + 1) <= 65535 and grid_extent <= 32768.
    let t = (2 * x + 1) * grid_extent;
    let d = 2 * mip_extent;
    let (q, r) = (t / d, t % d);
    let (i0, num) = if 2 * r >= d {
        (i64::from(q), 2 * r - d)
    } else {
        (i64::from(q) - 1, 2 * r + d)
    };
    let frac = num as f32 / (2 * d) as f32;
    let g = i64::from(grid_extent);
    let (i0, i1) = match addressing {
        Addressing::Wrap => (i0.rem_euclid(g), (i0 + 1).rem_euclid(g)),
        Addressing::Clamp => (i0.clamp(0, g - 1), (i0 + 1).clamp(0, g - 1)),
    };
    AxisSample {
        i0: i0 as u32,
        i1: i1 as u32,
        frac,
    }
}

/// The triangle wave of period 1 used by the positional encoding: `|4 frac(s) - 2| - 1`,
/// which is 1 at `s = 0`, 0 at 1/4, -1 at 1/2 and 0 at 3/4.
#[inline]
pub fn triangle_wave(s: f32) -> f32 {
    (4.0 * (s - s.floor()) - 2.0).abs() - 1.0
}

/// The 12 positional-encoding inputs of texel `(x, y)` of any mip.
///
/// For each axis (x first, then y), for each octave `o = 0, 1, 2` with period
/// `P = 8 >> o` texels, with `s = ((p mod P) + 0.5) / P`: `triangle_wave(s)` then
/// `triangle_wave(s + 0.25)`. The pattern tiles every 8x8 texels. (At `P = 2` the first
/// phase is 0 at every texel centre, as in the paper's Figure 5 where one value per axis is
/// constant.)
///
/// ```
/// let pe = ntc_format::positional_encoding(0, 0);
/// assert_eq!(pe[0], 0.75);   // x, octave 0, s = 1/16
/// assert_eq!(pe[4], 0.0);    // x, octave 2, first phase
/// ```
#[inline]
pub fn positional_encoding(x: u32, y: u32) -> [f32; 12] {
    let mut out = [0.0; 12];
    for (axis, p) in [x, y].into_iter().enumerate() {
        for octave in 0..3 {
            let period = 8u32 >> octave;
            let s = ((p % period) as f32 + 0.5) / period as f32;
            out[axis * 6 + octave * 2] = triangle_wave(s);
            out[axis * 6 + octave * 2 + 1] = triangle_wave(s + 0.25);
        }
    }
    out
}

/// The normalised LOD input for `mip` of a chain of `mip_count` mips:
/// `mip / (mip_count - 1)`, or 0 when there is one mip.
///
/// ```
/// assert_eq!(ntc_format::lod_input(0, 11), 0.0);
/// assert_eq!(ntc_format::lod_input(10, 11), 1.0);
/// assert_eq!(ntc_format::lod_input(0, 1), 0.0);
/// ```
#[inline]
pub fn lod_input(mip: u32, mip_count: u32) -> f32 {
    if mip_count <= 1 {
        0.0
    } else {
        mip as f32 / (mip_count - 1) as f32
    }
}

/// One decoded mip: `width * height` texels of `channels` stored values each, row-major,
/// channels interleaved.
#[derive(Clone, Debug, PartialEq)]
pub struct MipImage {
    /// Texels across.
    pub width: u32,
    /// Texels down.
    pub height: u32,
    /// Values per texel.
    pub channels: u32,
    /// `width * height * channels` values in `[0, 1]`.
    pub data: Vec<f32>,
}

impl MipImage {
    /// The values of texel `(x, y)`.
    ///
    /// # Panics
    /// If `(x, y)` is outside the image.
    pub fn texel(&self, x: u32, y: u32) -> &[f32] {
        assert!(x < self.width && y < self.height, "texel out of range");
        let c = self.channels as usize;
        let i = (y as usize * self.width as usize + x as usize) * c;
        &self.data[i..i + c]
    }
}

/// The scalar reference decoder for one material.
///
/// ```
/// # fn demo(bytes: &[u8]) -> Result<(), ntc_format::Error> {
/// use ntc_format::{Limits, Material, ReferenceDecoder};
/// let material = Material::from_bytes(bytes, &Limits::default())?;
/// let decoder = ReferenceDecoder::new(&material)?;
/// let mut texel = vec![0.0; decoder.channel_count()];
/// decoder.decode_texel(0, 0, 0, &mut texel);
/// let mip1 = decoder.decode_mip(1.min(material.texture_set.mip_count - 1), &Limits::default())?;
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct ReferenceDecoder<'m> {
    material: &'m Material,
    /// For each mip, the index of the feature level that predicts it.
    level_of_mip: Vec<usize>,
}

impl<'m> ReferenceDecoder<'m> {
    /// A decoder for `material`.
    ///
    /// # Errors
    /// If the material breaks a rule of the format (only possible for one built in memory;
    /// a material from [`Material::from_bytes`] is always valid).
    pub fn new(material: &'m Material) -> Result<Self> {
        validate(material, &Limits::none())?;
        let mut level_of_mip = Vec::new();
        for (j, level) in material.latents.levels.iter().enumerate() {
            for _ in level.first_mip..=level.last_mip {
                level_of_mip.push(j);
            }
        }
        Ok(ReferenceDecoder {
            material,
            level_of_mip,
        })
    }

    /// The material being decoded.
    pub fn material(&self) -> &'m Material {
        self.material
    }

    /// Channels per texel.
    pub fn channel_count(&self) -> usize {
        self.material.texture_set.channels.len()
    }

    /// Outputs of the network: the channels that are not derived (the first ones).
    pub fn output_count(&self) -> usize {
        self.material.texture_set.network_channels()
    }

    /// Length of the network input vector, `4*C0 + C1 + 13`.
    pub fn input_len(&self) -> usize {
        let l0 = &self.material.latents.levels[0];
        input_len(l0.g0.channels, l0.g1.channels) as usize
    }

    /// The feature level that predicts `mip`.
    ///
    /// # Panics
    /// If `mip >= mip_count`.
    fn level(&self, mip: u32) -> &'m FeatureLevel {
        &self.material.latents.levels[self.level_of_mip[mip as usize]]
    }

    /// Writes the network input of texel `(x, y)` of `mip` into `out`: the four G0 cells
    /// around the texel centre in the order (i0, j0), (i1, j0), (i0, j1), (i1, j1), each with
    /// its `C0` values; the bilinear interpolation of G1's `C1` values; the 12 values of
    /// [`positional_encoding`]; and [`lod_input`].
    ///
    /// # Panics
    /// If `mip`, `x` or `y` is out of range, or `out.len() != self.input_len()`.
    pub fn network_input(&self, mip: u32, x: u32, y: u32, out: &mut [f32]) {
        let t = &self.material.texture_set;
        let (w, h) = t.mip_size(mip);
        assert!(
            x < w && y < h,
            "texel ({x}, {y}) outside mip {mip} ({w}x{h})"
        );
        assert_eq!(out.len(), self.input_len());
        let level = self.level(mip);
        let mut o = 0;

        let g0 = &level.g0;
        let sx = grid_axis(x, w, g0.width, t.addressing);
        let sy = grid_axis(y, h, g0.height, t.addressing);
        for (cx, cy) in [
            (sx.i0, sy.i0),
            (sx.i1, sy.i0),
            (sx.i0, sy.i1),
            (sx.i1, sy.i1),
        ] {
            for &code in cell(g0, cx, cy) {
                out[o] = g0.value(code);
                o += 1;
            }
        }

        let g1 = &level.g1;
        let sx = grid_axis(x, w, g1.width, t.addressing);
        let sy = grid_axis(y, h, g1.height, t.addressing);
        let (c00, c10) = (cell(g1, sx.i0, sy.i0), cell(g1, sx.i1, sy.i0));
        let (c01, c11) = (cell(g1, sx.i0, sy.i1), cell(g1, sx.i1, sy.i1));
        for c in 0..g1.channels as usize {
            let top = g1.value(c00[c]) * (1.0 - sx.frac) + g1.value(c10[c]) * sx.frac;
            let bottom = g1.value(c01[c]) * (1.0 - sx.frac) + g1.value(c11[c]) * sx.frac;
            out[o] = top * (1.0 - sy.frac) + bottom * sy.frac;
            o += 1;
        }

        for v in positional_encoding(x, y) {
            out[o] = v;
            o += 1;
        }
        out[o] = lod_input(mip, t.mip_count);
    }

    /// Runs the network on `input` and writes its raw outputs (before the channel mapping).
    ///
    /// A float layer (f16, f32) computes, in f32, `act(bias[o] + sum over i ascending of
    /// w[o][i] * in[i])`, accumulating from the bias with one fused multiply-add per input.
    /// An int8 layer quantizes its integer inputs ([`crate::quantize_input`]), sums the
    /// products of its integer weights and `q - offset` exactly, sums its float inputs onto
    /// the bias with fused multiply-adds (`t`), and computes `act(f32(sum) * row_scale[o] +
    /// t)`, a product then a sum (`docs/FORMAT.md` §6.4).
    ///
    /// # Panics
    /// If `input.len() != self.input_len()` or `out.len() != self.output_count()`.
    pub fn evaluate_network(&self, input: &[f32], out: &mut [f32]) {
        assert_eq!(input.len(), self.input_len());
        assert_eq!(out.len(), self.output_count());
        let mut a = [0.0f32; MAX_LAYER_WIDTH as usize];
        let mut b = [0.0f32; MAX_LAYER_WIDTH as usize];
        let mut q = [0i32; MAX_LAYER_WIDTH as usize];
        a[..input.len()].copy_from_slice(input);
        let mut width = input.len();
        for layer in &self.material.network.layers {
            let n_in = layer.inputs as usize;
            debug_assert_eq!(n_in, width);
            let rows = layer.weights.chunks_exact(n_in).zip(&layer.biases);
            match &layer.int8 {
                None => {
                    for (o, (row, &bias)) in rows.enumerate() {
                        // docs/FORMAT.md §6.4: from the bias, ascending inputs, one fused
                        // multiply-add (a single rounding) per input.
                        let mut acc = bias;
                        for (w, x) in row.iter().zip(&a[..n_in]) {
                            acc = w.mul_add(*x, acc);
                        }
                        b[o] = layer.activation.apply(acc);
                    }
                }
                Some(scales) => {
                    let (scale, offset) = (scales.input_scale, scales.input_offset);
                    let n_int = n_in - scales.float_inputs as usize;
                    for (qi, &x) in q.iter_mut().zip(&a[..n_int]) {
                        *qi = crate::quantize_input(x, scale, offset) - offset;
                    }
                    for (o, ((row, &bias), &scale)) in rows.zip(&scales.row_scales).enumerate() {
                        // Exact: |sum| <= 512 * 127 * 254 < 2^24, so the f32 is exact too.
                        let sum: i32 = row[..n_int]
                            .iter()
                            .zip(&q[..n_int])
                            .map(|(&w, &q)| w as i32 * q)
                            .sum();
                        // The float inputs onto the bias, as a float layer sums.
                        let mut t = bias;
                        for (w, x) in row[n_int..].iter().zip(&a[n_int..n_in]) {
                            t = w.mul_add(*x, t);
                        }
                        b[o] = layer.activation.apply(sum as f32 * scale + t);
                    }
                }
            }
            width = layer.outputs as usize;
            std::mem::swap(&mut a, &mut b);
        }
        out.copy_from_slice(&a[..width]);
    }

    /// Decodes texel `(x, y)` of `mip`: the stored value of every channel, in `[0, 1]`.
    ///
    /// # Panics
    /// If `mip`, `x` or `y` is out of range, or `out.len() != self.channel_count()`.
    pub fn decode_texel(&self, mip: u32, x: u32, y: u32, out: &mut [f32]) {
        let mut input = [0.0f32; MAX_LAYER_WIDTH as usize];
        let input = &mut input[..self.input_len()];
        self.network_input(mip, x, y, input);
        let t = &self.material.texture_set;
        let n = t.network_channels();
        self.evaluate_network(input, &mut out[..n]);
        for (v, ch) in out.iter_mut().zip(&t.channels[..n]) {
            *v = ch.mapping.apply(*v);
        }
        t.derive(out);
    }

    /// Decodes every texel of `mip`.
    ///
    /// # Errors
    /// [`Error::InvalidValue`] if `mip` is not below the mip count;
    /// [`Error::LimitExceeded`] if the image would take more than `limits.max_alloc` bytes.
    pub fn decode_mip(&self, mip: u32, limits: &Limits) -> Result<MipImage> {
        let t = &self.material.texture_set;
        if mip >= t.mip_count {
            return Err(Error::invalid(
                "mip",
                mip,
                format!("below the mip count {}", t.mip_count),
            ));
        }
        let (w, h) = t.mip_size(mip);
        let c = self.channel_count();
        let values = u64::from(w) * u64::from(h) * c as u64;
        let bytes = values * 4;
        if bytes > limits.max_alloc {
            return Err(Error::LimitExceeded {
                what: format!("decoded mip {mip} ({w}x{h}x{c})"),
                requested: bytes,
                limit: limits.max_alloc,
            });
        }
        let mut data = vec![0.0f32; values as usize];
        for (i, texel) in data.chunks_exact_mut(c).enumerate() {
            let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
            self.decode_texel(mip, x, y, texel);
        }
        Ok(MipImage {
            width: w,
            height: h,
            channels: c as u32,
            data,
        })
    }
}

fn cell(g: &Grid, x: u32, y: u32) -> &[u8] {
    let c = g.channels as usize;
    let i = (y as usize * g.width as usize + x as usize) * c;
    &g.codes[i..i + c]
}
