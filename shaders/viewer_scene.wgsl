// viewer_scene.wgsl: the ntc-viewer's scene uniform, shared by the frame and resolve passes.
// Laid out by ntc_viewer::scene::SceneUniform (a unit test compares the two layouts); it
// parses on its own so that the test needs no GPU.

struct Scene {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // Direction towards the light, intensity.
    light: vec4<f32>,
    // x: split position in pixels (left of it shows the reference), or negative for none.
    split: vec4<f32>,
    // frame index, view (0 lit, 1 albedo, 2 normal, 3 one channel, 4 mip), channel, 0
    state: vec4<u32>,
    // albedo r, g, b, roughness
    map0: vec4<u32>,
    // normal x, y, z, ao
    map1: vec4<u32>,
    // metalness, height, albedo is sRGB, 0
    map2: vec4<u32>,
}
@group(0) @binding(0) var<uniform> scene: Scene;
