// ntc_bc_error.wgsl: bc-high-adaptive's measure (ntc-wgpu's transcode.rs). For one
// three-channel normal map at mip 0: the summed squared error of its BC7 encode and of its
// BC5 (x, y) + BC4 (z) encode against the rgba8unorm texels the encoder read, in 8-bit
// steps, one pair of sums per workgroup (the runtime adds them up and ntc_format's
// bc::prefer_split decides). Follows ntc_decode_pass.wgsl: ntc_pass.p0, p1 are the mip's
// width and height, p2 the dispatch's workgroups along x.

@group(1) @binding(1) var ntc_error_source: texture_2d<f32>;
@group(1) @binding(2) var ntc_error_bc7: texture_2d<f32>;
@group(1) @binding(3) var ntc_error_bc5: texture_2d<f32>;
@group(1) @binding(4) var ntc_error_bc4: texture_2d<f32>;
// Per workgroup: BC7's sum, then the pair's.
@group(1) @binding(5) var<storage, read_write> ntc_error_sums: array<u32>;

// At most 64 texels x 3 x 255^2 = 12 484 800 a workgroup: no overflow.
var<workgroup> ntc_error_group: array<atomic<u32>, 2>;

fn ntc_steps(v: vec3<f32>) -> vec3<i32> {
    return vec3<i32>(round(clamp(v, vec3<f32>(0.0), vec3<f32>(1.0)) * 255.0));
}

@compute @workgroup_size(8, 8, 1)
fn ntc_bc_error(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
    @builtin(workgroup_id) group: vec3<u32>,
) {
    if local == 0u {
        atomicStore(&ntc_error_group[0], 0u);
        atomicStore(&ntc_error_group[1], 0u);
    }
    workgroupBarrier();
    if id.x < ntc_pass.p0 && id.y < ntc_pass.p1 {
        let p = vec2<i32>(id.xy);
        let source = ntc_steps(textureLoad(ntc_error_source, p, 0).rgb);
        let bc7 = ntc_steps(textureLoad(ntc_error_bc7, p, 0).rgb) - source;
        let pair = ntc_steps(vec3<f32>(
            textureLoad(ntc_error_bc5, p, 0).rg,
            textureLoad(ntc_error_bc4, p, 0).r,
        )) - source;
        atomicAdd(&ntc_error_group[0], u32(dot(bc7, bc7)));
        atomicAdd(&ntc_error_group[1], u32(dot(pair, pair)));
    }
    workgroupBarrier();
    if local == 0u {
        let g = group.y * ntc_pass.p2 + group.x;
        ntc_error_sums[2u * g] = atomicLoad(&ntc_error_group[0]);
        ntc_error_sums[2u * g + 1u] = atomicLoad(&ntc_error_group[1]);
    }
}
