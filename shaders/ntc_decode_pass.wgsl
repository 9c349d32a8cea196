// ntc_decode_pass.wgsl: the per-pass uniform of ntc-wgpu's decode-on-load kernels
// (ntc_decode_to_textures.wgsl, ntc_decode_to_buffer.wgsl). ntc-wgpu puts it after the
// decode library (bindings at group 0) and before the kernel. Laid out by
// ntc_wgpu's PassUniform (a unit test compares the two layouts).

// Which mip this dispatch decodes; p0..p2 pad to the 16 bytes a uniform binding needs.
struct NtcPass {
    mip: u32,
    p0: u32,
    p1: u32,
    p2: u32,
}
@group(1) @binding(0) var<uniform> ntc_pass: NtcPass;
