// ntc_decode.wgsl: per-texel decoding of an NTC material inside any WGSL shader.
//
// This file is plain WGSL. It is not a module on its own: `ntc_wgpu::shader_library` puts a
// generated prelude in front of it that declares, for one network shape and one bind-group
// index chosen by the engine,
//
//   alias NtcFloat = f32;            (or f16, after `enable f16;`)
//   const NTC_C0, NTC_C1, NTC_CHANNELS, NTC_CHANNELS4, NTC_MAX4, NTC_LAYERS: u32;
//   const NTC_LAYER_IN4, NTC_LAYER_OUT4, NTC_LAYER_WEIGHTS, NTC_LAYER_BIASES,
//         NTC_LAYER_ACTIVATION: array<u32, NTC_LAYERS>;
//         (int8: NTC_LAYER_IN16, NTC_LAYER_SCALES and NTC_MAX16 in place of IN4 and BIASES)
//   @group(G) @binding(0) var<uniform> ntc_material: NtcMaterial;
//   @group(G) @binding(1) var<storage, read> ntc_latents: array<u32>;
//   @group(G) @binding(2) var<storage, read> ntc_weights: array<vec4<NtcFloat>>;
//                                      (array<vec4<u32>> for int8 weights)
//
// and after it the network, `ntc_mlp`, for the material's weight precision:
// shaders/ntc_mlp_float.wgsl (f32, f16) or shaders/ntc_mlp_int8.wgsl.
//
// Every step follows the "Decoding" section of docs/FORMAT.md and the scalar reference
// decoder in crates/ntc-format/src/decode.rs, which is the specification; the tests in
// tests/gpu compare the two. Names starting `ntc_` / `Ntc` are the library's; the public
// entry points are ntc_decode_texel, ntc_sample_stochastic, ntc_sample_stochastic_gaussian,
// ntc_sample_trilinear, ntc_lod, ntc_stochastic_location, ntc_channel and ntc_noise.

// One feature level. For each grid: (width, height, log2(bits), first u32 word in
// ntc_latents). `mips` is (first mip, last mip, 0, 0).
struct NtcLevel {
    g0: vec4<u32>,
    g1: vec4<u32>,
    mips: vec4<u32>,
}

// What differs between materials of one shape. Laid out by ntc_wgpu::MaterialUniform.
struct NtcMaterial {
    // (width, height, mip count, addressing: 0 wrap, 1 clamp)
    size: vec4<u32>,
    // (feature level count, channel count, network channel count = first derived channel, 0)
    counts: vec4<u32>,
    // The feature level of mip m is level_of_mip[m / 4][m % 4].
    level_of_mip: array<vec4<u32>, 4>,
    levels: array<NtcLevel, 16>,
    // (scale, offset, derivation kind, x + 16 y) of each channel: the output mapping, and for
    // a derived channel (format 1.2; kind 1 = unit-normal z) the channels it is computed
    // from. Zero past the channel count.
    mapping: array<vec4<f32>, 16>,
}

// All channels of one texel, four per vec4, in the material's channel order: channel c is
// v[c / 4][c % 4]. Values are stored values in [0, 1] (sRGB-encoded where the channel is).
struct NtcTexel {
    v: array<vec4<f32>, NTC_CHANNELS4>,
}

// A texel of one mip, as chosen by stochastic filtering.
struct NtcLocation {
    mip: u32,
    texel: vec2<u32>,
}

struct NtcAxis {
    i0: u32,
    i1: u32,
    frac: f32,
}

fn ntc_mip_count() -> u32 {
    return ntc_material.size.z;
}

fn ntc_clamps() -> bool {
    return ntc_material.size.w == 1u;
}

// Texels across and down mip `mip`: max(1, size >> mip).
fn ntc_mip_size(mip: u32) -> vec2<u32> {
    return max(ntc_material.size.xy >> vec2<u32>(mip), vec2<u32>(1u));
}

// Channel `c` of a decoded texel.
fn ntc_channel(t: NtcTexel, c: u32) -> f32 {
    var copy = t;
    return copy.v[c / 4u][c % 4u];
}

// Where texel `x` of a mip `mip_extent` wide falls on a grid `grid_extent` wide; the same
// integer formula as ntc_format::grid_axis.
fn ntc_grid_axis(x: u32, mip_extent: u32, grid_extent: u32, clamps: bool) -> NtcAxis {
    let t = (2u * x + 1u) * grid_extent;
    let d = 2u * mip_extent;
    let q = t / d;
    let r = t % d;
    var i0: i32;
    var num: u32;
    if 2u * r >= d {
        i0 = i32(q);
        num = 2u * r - d;
    } else {
        i0 = i32(q) - 1;
        num = 2u * r + d;
    }
    let frac = f32(num) / f32(2u * d);
    let g = i32(grid_extent);
    var a: NtcAxis;
    if clamps {
        a.i0 = u32(clamp(i0, 0, g - 1));
        a.i1 = u32(clamp(i0 + 1, 0, g - 1));
    } else {
        a.i0 = u32(((i0 % g) + g) % g);
        a.i1 = u32((i0 + 1) % g);
    }
    a.frac = frac;
    return a;
}

// The feature value of value `index` of a grid (see ntc_format::dequantize), taken from
// `word`, the u32 of the latent buffer that holds it. Codes are packed LSB first, 32 / bits
// to a word; bits is 1, 2, 4 or 8 so no code straddles words.
fn ntc_code_value(grid: vec4<u32>, index: u32, word: u32) -> f32 {
    let log_bits = grid.z;
    let per_word_log = 5u - log_bits;
    let shift = (index & ((1u << per_word_log) - 1u)) << log_bits;
    let bits = 1u << log_bits;
    let code = (word >> shift) & ((1u << bits) - 1u);
    let n = 1u << bits;
    return f32(i32(code) - i32(n / 2u) + 1) / f32(n);
}

// Reads consecutive values of one grid, loading each u32 word of the latent buffer once
// (a cell's values share words: 12 values of 2 bits are one or two words, not twelve).
struct NtcReader {
    word_index: u32,
    word: u32,
}

fn ntc_reader() -> NtcReader {
    return NtcReader(0xffffffffu, 0u);
}

fn ntc_read(grid: vec4<u32>, index: u32, r: ptr<function, NtcReader>) -> f32 {
    let w = grid.w + (index >> (5u - grid.z));
    if w != (*r).word_index {
        (*r).word = ntc_latents[w];
        (*r).word_index = w;
    }
    return ntc_code_value(grid, index, (*r).word);
}

fn ntc_triangle_wave(s: f32) -> f32 {
    return abs(4.0 * (s - floor(s)) - 2.0) - 1.0;
}

fn ntc_hard_gelu4(x: vec4<NtcFloat>) -> vec4<NtcFloat> {
    let mid = x / NtcFloat(3.0) * (x + NtcFloat(1.5));
    let low = vec4<NtcFloat>(NtcFloat(0.0));
    return select(select(mid, x, x > vec4<NtcFloat>(NtcFloat(1.5))), low, x < vec4<NtcFloat>(NtcFloat(-1.5)));
}

fn ntc_set_input(x: ptr<function, array<vec4<NtcFloat>, NTC_MAX4>>, i: u32, v: f32) {
    (*x)[i / 4u][i % 4u] = NtcFloat(v);
}

// Decodes texel `xy` of mip `mip`: every channel's stored value. `mip` must be below the mip
// count and `xy` inside the mip (see ntc_mip_size); out-of-range values are clamped.
fn ntc_decode_texel(mip_in: u32, xy_in: vec2<u32>) -> NtcTexel {
    let mip = min(mip_in, ntc_mip_count() - 1u);
    let size = ntc_mip_size(mip);
    let xy = min(xy_in, size - 1u);
    let level = ntc_material.levels[ntc_material.level_of_mip[mip / 4u][mip % 4u]];
    let clamps = ntc_clamps();
    var x: array<vec4<NtcFloat>, NTC_MAX4>;
    var o = 0u;

    // G0: the four cells around the texel centre, (i0,j0) (i1,j0) (i0,j1) (i1,j1).
    let ax = ntc_grid_axis(xy.x, size.x, level.g0.x, clamps);
    let ay = ntc_grid_axis(xy.y, size.y, level.g0.y, clamps);
    let w0 = level.g0.x;
    let cells = array<u32, 4>(ay.i0 * w0 + ax.i0, ay.i0 * w0 + ax.i1, ay.i1 * w0 + ax.i0, ay.i1 * w0 + ax.i1);
    for (var k = 0u; k < 4u; k++) {
        var r = ntc_reader();
        for (var c = 0u; c < NTC_C0; c++) {
            ntc_set_input(&x, o, ntc_read(level.g0, cells[k] * NTC_C0 + c, &r));
            o++;
        }
    }

    // G1: bilinear.
    let bx = ntc_grid_axis(xy.x, size.x, level.g1.x, clamps);
    let by = ntc_grid_axis(xy.y, size.y, level.g1.y, clamps);
    let w1 = level.g1.x;
    let c00 = (by.i0 * w1 + bx.i0) * NTC_C1;
    let c10 = (by.i0 * w1 + bx.i1) * NTC_C1;
    let c01 = (by.i1 * w1 + bx.i0) * NTC_C1;
    let c11 = (by.i1 * w1 + bx.i1) * NTC_C1;
    var r00 = ntc_reader();
    var r10 = ntc_reader();
    var r01 = ntc_reader();
    var r11 = ntc_reader();
    for (var c = 0u; c < NTC_C1; c++) {
        let top = ntc_read(level.g1, c00 + c, &r00) * (1.0 - bx.frac) + ntc_read(level.g1, c10 + c, &r10) * bx.frac;
        let bottom = ntc_read(level.g1, c01 + c, &r01) * (1.0 - bx.frac) + ntc_read(level.g1, c11 + c, &r11) * bx.frac;
        ntc_set_input(&x, o, top * (1.0 - by.frac) + bottom * by.frac);
        o++;
    }

    // Positional encoding: x then y, octaves of period 8, 4, 2 texels, two phases each.
    for (var axis = 0u; axis < 2u; axis++) {
        let p = xy[axis];
        for (var octave = 0u; octave < 3u; octave++) {
            let period = 8u >> octave;
            let s = (f32(p % period) + 0.5) / f32(period);
            ntc_set_input(&x, o, ntc_triangle_wave(s));
            ntc_set_input(&x, o + 1u, ntc_triangle_wave(s + 0.25));
            o += 2u;
        }
    }

    // Normalised LOD.
    var lod = 0.0;
    if ntc_mip_count() > 1u {
        lod = f32(mip) / f32(ntc_mip_count() - 1u);
    }
    ntc_set_input(&x, o, lod);

    ntc_mlp(&x);

    var t: NtcTexel;
    for (var c4 = 0u; c4 < NTC_CHANNELS4; c4++) {
        for (var r = 0u; r < 4u; r++) {
            let m = ntc_material.mapping[c4 * 4u + r];
            t.v[c4][r] = clamp(f32(x[c4][r]) * m.x + m.y, 0.0, 1.0);
        }
    }
    // Derived channels come after the network's (the loop above filled them with unused
    // values).
    return ntc_derive(t);
}

// `t` with its derived channels (format 1.2) computed from the channels they derive from,
// which must hold stored values: a unit normal's z from its x and y, docs/FORMAT.md section
// 6.5. ntc_decode_texel calls it; a renderer that samples the material's channels from
// other textures (transcoded BC, where a derived z is not stored) calls it after filtering.
fn ntc_derive(texel: NtcTexel) -> NtcTexel {
    var t = texel;
    for (var c = ntc_material.counts.z; c < NTC_CHANNELS; c++) {
        let m = ntc_material.mapping[c];
        let inputs = u32(m.w);
        let cx = inputs % 16u;
        let cy = inputs / 16u;
        let u = t.v[cx / 4u][cx % 4u] * 2.0 - 1.0;
        let w = t.v[cy / 4u][cy % 4u] * 2.0 - 1.0;
        let z = sqrt(max(1.0 - (u * u + w * w), 0.0));
        t.v[c / 4u][c % 4u] = clamp(z * m.x + m.y, 0.0, 1.0);
    }
    return t;
}

// The level of detail a hardware sampler would pick for these UV derivatives (isotropic:
// log2 of the longer screen-space footprint axis, in mip-0 texels). Unclamped.
fn ntc_lod(ddx_uv: vec2<f32>, ddy_uv: vec2<f32>) -> f32 {
    let size = vec2<f32>(ntc_material.size.xy);
    let dx = ddx_uv * size;
    let dy = ddy_uv * size;
    return 0.5 * log2(max(max(dot(dx, dx), dot(dy, dy)), 1e-20));
}

// Texel `p` (in texel units of a mip `size` big) after the material's addressing mode.
fn ntc_address(p: vec2<f32>, size: vec2<u32>) -> vec2<u32> {
    let i = vec2<i32>(floor(p));
    let s = vec2<i32>(size);
    if ntc_clamps() {
        return vec2<u32>(clamp(i, vec2<i32>(0), s - 1));
    }
    return vec2<u32>(((i % s) + s) % s);
}

// The texel stochastic filtering decodes for one sample: the LOD from the derivatives,
// clamped to the mip chain, then mip floor(lod) + 1 with probability fract(lod) (noise.z
// decides), and the texel under `uv` moved by `offset_texels` (in that mip's texels).
fn ntc_stochastic_location(uv: vec2<f32>, ddx_uv: vec2<f32>, ddy_uv: vec2<f32>, offset_texels: vec2<f32>, lod_noise: f32) -> NtcLocation {
    let max_mip = ntc_mip_count() - 1u;
    let lod = clamp(ntc_lod(ddx_uv, ddy_uv), 0.0, f32(max_mip));
    var mip = u32(floor(lod));
    if lod_noise < fract(lod) {
        mip += 1u;
    }
    mip = min(mip, max_mip);
    let size = ntc_mip_size(mip);
    var loc: NtcLocation;
    loc.mip = mip;
    loc.texel = ntc_address(uv * vec2<f32>(size) + offset_texels, size);
    return loc;
}

// Stochastic filtering with a uniform jitter of one texel: the expected value over
// `noise` uniform in [0, 1)^4 is exactly the trilinear filter of the decoded texels.
// noise.xy jitter the position, noise.z the LOD; noise.w is unused. One decode.
fn ntc_sample_stochastic(uv: vec2<f32>, ddx_uv: vec2<f32>, ddy_uv: vec2<f32>, noise: vec4<f32>) -> NtcTexel {
    let loc = ntc_stochastic_location(uv, ddx_uv, ddy_uv, noise.xy - 0.5, noise.z);
    return ntc_decode_texel(loc.mip, loc.texel);
}

// Stochastic filtering with a Gaussian jitter of standard deviation `sigma_texels` (0.5 is
// a good default), drawn from noise.xy by the Box-Muller transform; noise.z picks the mip.
fn ntc_sample_stochastic_gaussian(uv: vec2<f32>, ddx_uv: vec2<f32>, ddy_uv: vec2<f32>, noise: vec4<f32>, sigma_texels: f32) -> NtcTexel {
    let r = sigma_texels * sqrt(-2.0 * log(max(1.0 - noise.x, 1e-7)));
    let a = 6.2831853 * noise.y;
    let loc = ntc_stochastic_location(uv, ddx_uv, ddy_uv, r * vec2<f32>(cos(a), sin(a)), noise.z);
    return ntc_decode_texel(loc.mip, loc.texel);
}

fn ntc_mix(a: NtcTexel, b: NtcTexel, t: f32) -> NtcTexel {
    var r: NtcTexel;
    for (var c4 = 0u; c4 < NTC_CHANNELS4; c4++) {
        r.v[c4] = mix(a.v[c4], b.v[c4], t);
    }
    return r;
}

fn ntc_sample_bilinear_mip(uv: vec2<f32>, mip: u32) -> NtcTexel {
    let size = ntc_mip_size(mip);
    let p = uv * vec2<f32>(size) - 0.5;
    let f = fract(p);
    let base = floor(p);
    let t00 = ntc_decode_texel(mip, ntc_address(base + vec2<f32>(0.5, 0.5), size));
    let t10 = ntc_decode_texel(mip, ntc_address(base + vec2<f32>(1.5, 0.5), size));
    let t01 = ntc_decode_texel(mip, ntc_address(base + vec2<f32>(0.5, 1.5), size));
    let t11 = ntc_decode_texel(mip, ntc_address(base + vec2<f32>(1.5, 1.5), size));
    return ntc_mix(ntc_mix(t00, t10, f.x), ntc_mix(t01, t11, f.x), f.y);
}

// Software trilinear filtering for comparisons: eight decodes (four when the LOD sits on
// the last mip or below mip 0).
fn ntc_sample_trilinear(uv: vec2<f32>, ddx_uv: vec2<f32>, ddy_uv: vec2<f32>) -> NtcTexel {
    let max_mip = ntc_mip_count() - 1u;
    let lod = clamp(ntc_lod(ddx_uv, ddy_uv), 0.0, f32(max_mip));
    let m0 = u32(floor(lod));
    let a = ntc_sample_bilinear_mip(uv, m0);
    if m0 >= max_mip || fract(lod) == 0.0 {
        return a;
    }
    return ntc_mix(a, ntc_sample_bilinear_mip(uv, m0 + 1u), fract(lod));
}

// Four uniform random numbers in [0, 1) from a pixel, a frame index and a salt (PCG4D hash,
// Jarzynski and Olano 2020). Any noise source works with the samplers; this one is cheap
// and decorrelated enough for temporal accumulation.
fn ntc_noise(pixel: vec2<u32>, frame: u32, salt: u32) -> vec4<f32> {
    var v = vec4<u32>(pixel, frame, salt) * 1664525u + 1013904223u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    v ^= v >> vec4<u32>(16u);
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    return vec4<f32>(v >> vec4<u32>(8u)) * (1.0 / 16777216.0);
}
