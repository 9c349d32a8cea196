// ntc_decode_to_buffer.wgsl: decodes every texel of one mip to f32 values, row-major with
// channels interleaved (the layout of ntc_format::MipImage). Follows the decode library and
// ntc_decode_pass.wgsl; the workgroup size is ntc-wgpu's WORKGROUP (checked by a test).

@group(1) @binding(1) var<storage, read_write> ntc_out: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn ntc_decode_to_buffer(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = ntc_mip_size(ntc_pass.mip);
    if id.x >= size.x || id.y >= size.y {
        return;
    }
    var t = ntc_decode_texel(ntc_pass.mip, id.xy);
    let base = (id.y * size.x + id.x) * NTC_CHANNELS;
    for (var c = 0u; c < NTC_CHANNELS; c++) {
        ntc_out[base + c] = t.v[c / 4u][c % 4u];
    }
}
