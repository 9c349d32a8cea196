// viewer.wgsl: the ntc-viewer's shading, accumulation and resolve. ntc-viewer puts in front
// of it the decode library (bindings at group 1) and viewer_scene.wgsl (group 0), and after
// it a generated prelude for the material's ordinary textures (group 2):
//
//   @group(2) @binding(0) var viewer_sampler: sampler;
//   @group(2) @binding(1 + k) var decoded_{k}: texture_2d<f32>;       k < N (decode on load)
//   @group(2) @binding(1 + N + k) var reference_{k}: texture_2d<f32>;
//   @group(2) @binding(1 + 2N + k) var bc_{k}: texture_2d<f32>;       k < M (transcoded BC)
//   fn viewer_sample_textures(uv, ddx, ddy) -> NtcTexel, viewer_sample_reference and
//   viewer_sample_transcoded: one line per texture,
//       t = viewer_put(t, vec4<u32>(channel of R, G, B, A or NONE), srgb, textureSampleGrad(...));
//   (viewer_sample_transcoded ends with ntc_derive: BC textures do not store derived channels)
//
// (WGSL cannot index textures, so the one sampling line per binding is generated.)

const NONE: u32 = 0xffffffffu;
const PI: f32 = 3.14159265;

// The filter, set per pipeline (crates/ntc-viewer/src/render/pipelines.rs, filter_id).
override VIEWER_FILTER: u32 = 1u;
const FILTER_NEAREST: u32 = 0u;
const FILTER_STOCHASTIC: u32 = 1u;
const FILTER_GAUSSIAN: u32 = 2u;
const FILTER_TRILINEAR: u32 = 3u;
const FILTER_TEXTURES: u32 = 4u;
const FILTER_TRANSCODED: u32 = 5u;

// The material at uv with the pipeline's filter.
fn viewer_sample(uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>, noise: vec4<f32>) -> NtcTexel {
    var t: NtcTexel;
    switch VIEWER_FILTER {
        case FILTER_NEAREST: {
            let loc = ntc_stochastic_location(uv, ddx, ddy, vec2<f32>(0.0), 1.0);
            t = ntc_decode_texel(loc.mip, loc.texel);
        }
        case FILTER_GAUSSIAN: {
            t = ntc_sample_stochastic_gaussian(uv, ddx, ddy, noise, 0.5);
        }
        case FILTER_TRILINEAR: {
            t = ntc_sample_trilinear(uv, ddx, ddy);
        }
        case FILTER_TEXTURES: {
            t = viewer_sample_textures(uv, ddx, ddy);
        }
        case FILTER_TRANSCODED: {
            t = viewer_sample_transcoded(uv, ddx, ddy);
        }
        default: {
            t = ntc_sample_stochastic(uv, ddx, ddy, noise);
        }
    }
    return t;
}

// `t` with a texture's sample `s` stored into the channels its components hold (`channels`,
// NONE for an unused component); `srgb`: the sample came through an sRGB view.
fn viewer_put(t: NtcTexel, channels: vec4<u32>, srgb: bool, s: vec4<f32>) -> NtcTexel {
    var out = t;
    for (var i = 0u; i < 4u; i++) {
        let c = channels[i];
        if c != NONE {
            // sRGB views return linear values; NtcTexel holds stored (encoded) ones.
            out.v[c / 4u][c % 4u] = select(s[i], linear_to_srgb1(s[i]), srgb);
        }
    }
    return out;
}

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) world: vec3<f32>,
}

// A 2x2 quad on the y = 0 plane; the material tiles twice across it.
@vertex
fn vs_main(@builtin(vertex_index) v: u32) -> VertexOut {
    let corners = array<vec2<f32>, 6>(
        vec2(-1.0, -1.0), vec2(1.0, 1.0), vec2(1.0, -1.0),
        vec2(-1.0, -1.0), vec2(-1.0, 1.0), vec2(1.0, 1.0));
    let c = corners[v];
    var out: VertexOut;
    out.world = vec3<f32>(c.x, 0.0, c.y);
    out.position = scene.view_proj * vec4<f32>(out.world, 1.0);
    out.uv = vec2<f32>(c.x + 1.0, c.y + 1.0);
    return out;
}

fn channel_or(t: NtcTexel, c: u32, fallback: f32) -> f32 {
    if c == NONE || c >= NTC_CHANNELS {
        return fallback;
    }
    return ntc_channel(t, c);
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    return select(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, c <= vec3(0.04045));
}

fn linear_to_srgb1(c: f32) -> f32 {
    return select(1.055 * pow(c, 1.0 / 2.4) - 0.055, c * 12.92, c <= 0.0031308);
}

// GGX: Trowbridge-Reitz distribution, height-correlated Smith visibility, Schlick Fresnel;
// tangent-space normal mapping on the quad (u along +x, v along +z, normal +y).
fn shade(t: NtcTexel, world: vec3<f32>) -> vec3<f32> {
    var albedo = vec3(channel_or(t, scene.map0.x, 0.6), channel_or(t, scene.map0.y, 0.6), channel_or(t, scene.map0.z, 0.6));
    if scene.map2.z == 1u {
        albedo = srgb_to_linear(albedo);
    }
    let nx = channel_or(t, scene.map1.x, 0.5) * 2.0 - 1.0;
    let ny = channel_or(t, scene.map1.y, 0.5) * 2.0 - 1.0;
    var nz = sqrt(max(1.0 - nx * nx - ny * ny, 0.0));
    if scene.map1.z != NONE {
        nz = max(channel_or(t, scene.map1.z, 1.0) * 2.0 - 1.0, 0.0);
    }
    // Texture +y (up in the image, OpenGL convention) runs along -v = -z.
    let n = normalize(vec3(nx, 0.0, 0.0) + vec3(0.0, 0.0, -ny) + vec3(0.0, max(nz, 1e-3), 0.0));
    let roughness = clamp(channel_or(t, scene.map0.w, 0.5), 0.03, 1.0);
    let ao = channel_or(t, scene.map1.w, 1.0);
    let metal = channel_or(t, scene.map2.x, 0.0);

    let v = normalize(scene.eye.xyz - world);
    let l = normalize(scene.light.xyz);
    let h = normalize(v + l);
    let nl = max(dot(n, l), 0.0);
    let nv = max(dot(n, v), 1e-4);
    let nh = max(dot(n, h), 0.0);
    let a = roughness * roughness;
    let a2 = a * a;
    let dd = nh * nh * (a2 - 1.0) + 1.0;
    let d = a2 / (PI * dd * dd);
    let vis = 0.5 / (nl * sqrt(nv * nv * (1.0 - a2) + a2) + nv * sqrt(nl * nl * (1.0 - a2) + a2) + 1e-6);
    let f0 = mix(vec3(0.04), albedo, metal);
    let f = f0 + (1.0 - f0) * pow(1.0 - max(dot(h, v), 0.0), 5.0);
    let direct = ((1.0 - f) * (1.0 - metal) * albedo / PI + d * vis * f) * nl * scene.light.w;
    // Sky and ground ambient, occluded.
    let sky = mix(vec3(0.05, 0.045, 0.04), vec3(0.25, 0.32, 0.45), n.y * 0.5 + 0.5);
    let ambient = sky * ao * (albedo * (1.0 - metal) + f0 * 0.5);
    return direct + ambient;
}

fn mip_colour(mip: f32) -> vec3<f32> {
    let t = clamp(mip / 10.0, 0.0, 1.0);
    return vec3(t, 1.0 - abs(2.0 * t - 1.0), 1.0 - t);
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    // Derivatives first, in uniform control flow.
    let ddx_uv = dpdx(in.uv);
    let ddy_uv = dpdy(in.uv);
    let noise = ntc_noise(vec2<u32>(in.position.xy), scene.state.x, 0u);
    var t: NtcTexel;
    if scene.split.x >= 0.0 && in.position.x < scene.split.x {
        t = viewer_sample_reference(in.uv, ddx_uv, ddy_uv);
    } else {
        t = viewer_sample(in.uv, ddx_uv, ddy_uv, noise);
    }
    var colour: vec3<f32>;
    switch scene.state.y {
        case 1u: {
            colour = vec3(channel_or(t, scene.map0.x, 0.0), channel_or(t, scene.map0.y, 0.0), channel_or(t, scene.map0.z, 0.0));
        }
        case 2u: {
            colour = vec3(channel_or(t, scene.map1.x, 0.5), channel_or(t, scene.map1.y, 0.5), channel_or(t, scene.map1.z, 1.0));
        }
        case 3u: {
            colour = vec3(channel_or(t, scene.state.z, 0.0));
        }
        case 4u: {
            colour = mip_colour(f32(ntc_stochastic_location(in.uv, ddx_uv, ddy_uv, noise.xy - 0.5, noise.z).mip));
        }
        default: {
            colour = shade(t, in.world);
        }
    }
    return vec4<f32>(colour, 1.0);
}

// The resolve pass: the accumulated frame, tone mapped (lit view) and sRGB-encoded.
@group(0) @binding(1) var accumulated: texture_2d<f32>;

@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let p = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(p * 2.0 - 1.0, 0.0, 1.0);
}

fn aces(x: vec3<f32>) -> vec3<f32> {
    return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), vec3(0.0), vec3(1.0));
}

@fragment
fn fs_resolve(@builtin(position) p: vec4<f32>) -> @location(0) vec4<f32> {
    let c = textureLoad(accumulated, vec2<i32>(p.xy), 0).rgb;
    if scene.state.y == 0u {
        let m = aces(c);
        return vec4(linear_to_srgb1(m.r), linear_to_srgb1(m.g), linear_to_srgb1(m.b), 1.0);
    }
    // Data views show the stored values as they are.
    return vec4(clamp(c, vec3(0.0), vec3(1.0)), 1.0);
}
