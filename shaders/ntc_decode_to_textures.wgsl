// ntc_decode_to_textures.wgsl: decode on load, one mip of a group of textures per dispatch.
// Follows the decode library and ntc_decode_pass.wgsl. ntc-wgpu generates, for the textures
// of one pass (see TexturePlan), a prelude of:
//
//   const NTC_OUTPUT_CHANNELS = array<vec4<u32>, N>(...);  the channel in each texture's
//                                                          R, G, B, A, or NTC_NO_CHANNEL
//   @group(1) @binding(1 + k) var ntc_out{k}: texture_storage_2d<FORMAT, write>;
//   fn ntc_store_outputs(xy: vec2<u32>, t: NtcTexel)      one line per texture:
//       textureStore(ntc_out{k}, xy, ntc_output_value(t, k));
//
// (WGSL cannot index storage textures, so the one textureStore per binding is generated.)

const NTC_NO_CHANNEL: u32 = 0xffffffffu;

// Channel `c` of `t`, or `missing` when the texture has no channel in that component.
fn ntc_output_component(t: NtcTexel, c: u32, missing: f32) -> f32 {
    if c == NTC_NO_CHANNEL {
        return missing;
    }
    return ntc_channel(t, c);
}

// Texture `k`'s four components: its channels, missing ones 0 (alpha 1).
fn ntc_output_value(t: NtcTexel, k: u32) -> vec4<f32> {
    let c = NTC_OUTPUT_CHANNELS[k];
    return vec4<f32>(
        ntc_output_component(t, c.x, 0.0),
        ntc_output_component(t, c.y, 0.0),
        ntc_output_component(t, c.z, 0.0),
        ntc_output_component(t, c.w, 1.0),
    );
}

@compute @workgroup_size(8, 8, 1)
fn ntc_decode_to_textures(@builtin(global_invocation_id) id: vec3<u32>) {
    let size = ntc_mip_size(ntc_pass.mip);
    if id.x >= size.x || id.y >= size.y {
        return;
    }
    let t = ntc_decode_texel(ntc_pass.mip, id.xy);
    ntc_store_outputs(id.xy, t);
}
