// ntc_decode_to_bc.wgsl: the first half of transcode on load (ntc-wgpu's transcode.rs):
// one mip decoded into the rgba8unorm textures a BC encoder reads, one per BC texture,
// padded to whole 4x4 blocks by repeating the mip's last column and row (BC encoders read
// whole blocks; the padding is what a sampler clamps to). Follows
// ntc_decode_to_textures.wgsl and its generated prelude (the channel table, the bindings,
// ntc_store_outputs); the pass uniform's p0, p1 are the padded width and height.

@compute @workgroup_size(8, 8, 1)
fn ntc_decode_to_bc(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= ntc_pass.p0 || id.y >= ntc_pass.p1 {
        return;
    }
    let size = ntc_mip_size(ntc_pass.mip);
    let t = ntc_decode_texel(ntc_pass.mip, min(id.xy, size - vec2<u32>(1u)));
    ntc_store_outputs(id.xy, t);
}
