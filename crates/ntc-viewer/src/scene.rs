//! What is drawn: camera, light, filter and view, and the uniform they become.

use glam::{Mat4, Vec3};
use ntc_wgpu::format::{ColorSpace, Semantic};

/// How the material is sampled in the fragment shader.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(not(target_arch = "wasm32"), derive(clap::ValueEnum))]
pub enum Filter {
    /// The nearest texel of mip floor(lod): one decode, no jitter (aliases).
    Nearest,
    /// Stochastic filtering, uniform one-texel jitter and LOD jitter: one decode.
    Stochastic,
    /// Stochastic filtering with a Gaussian jitter (sigma half a texel): one decode.
    Gaussian,
    /// Software trilinear filtering: eight decodes per pixel.
    Trilinear,
    /// Decode on load into textures, sampled with the hardware trilinear sampler.
    Textures,
    /// Decode on load transcoded to BC textures on the GPU (`Runtime::transcode_to_bc`),
    /// sampled with the hardware trilinear sampler; derived channels computed after
    /// filtering. Needs a material loaded with a BC profile.
    Transcoded,
}

impl Filter {
    /// Every filter, in menu order.
    pub const ALL: [Filter; 6] = [
        Filter::Stochastic,
        Filter::Gaussian,
        Filter::Nearest,
        Filter::Trilinear,
        Filter::Textures,
        Filter::Transcoded,
    ];

    /// The name shown in the window.
    pub fn label(self) -> &'static str {
        match self {
            Filter::Nearest => "nearest (1 decode)",
            Filter::Stochastic => "stochastic box (1 decode)",
            Filter::Gaussian => "stochastic Gaussian (1 decode)",
            Filter::Trilinear => "software trilinear (8 decodes)",
            Filter::Textures => "decode on load + hardware trilinear",
            Filter::Transcoded => "transcoded BC + hardware trilinear",
        }
    }

    /// Whether a frame depends on the noise (and so benefits from accumulation).
    pub fn is_stochastic(self) -> bool {
        matches!(self, Filter::Stochastic | Filter::Gaussian)
    }
}

/// What the pixels show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum View {
    /// The lit material.
    Lit,
    /// One semantic's channels as colour.
    Semantic(Semantic),
    /// One raw channel as grey.
    Channel(u32),
    /// The mip level the filter picked, as a colour ramp.
    Mip,
}

impl View {
    /// Parses `lit`, `mip`, `albedo`, `normal`, `roughness`, `ao`, `metalness`, `height` or
    /// `channel:N`.
    pub fn parse(s: &str) -> Result<View, String> {
        Ok(match s {
            "lit" => View::Lit,
            "mip" => View::Mip,
            "albedo" => View::Semantic(Semantic::Albedo),
            "normal" => View::Semantic(Semantic::Normal),
            "roughness" => View::Semantic(Semantic::Roughness),
            "ao" => View::Semantic(Semantic::Ao),
            "metalness" => View::Semantic(Semantic::Metalness),
            "height" => View::Semantic(Semantic::Height),
            _ => match s.strip_prefix("channel:").map(str::parse) {
                Some(Ok(c)) => View::Channel(c),
                _ => {
                    return Err(format!(
                        "unknown view {s:?}: lit, mip, albedo, normal, roughness, ao, metalness, height or channel:N"
                    ));
                }
            },
        })
    }
}

/// An orbiting camera around a target on the quad's plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Degrees around the vertical axis.
    pub yaw: f32,
    /// Degrees above the plane (5..=89).
    pub pitch: f32,
    /// Distance to the target (0.02..=60: close enough to magnify texels, far enough to
    /// reach the small mips).
    pub distance: f32,
    /// The point looked at, on the plane.
    pub target: Vec3,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            yaw: 20.0,
            pitch: 35.0,
            distance: 2.6,
            target: Vec3::ZERO,
        }
    }
}

impl Camera {
    /// Clamps the angles and distance to the usable range.
    pub fn clamped(mut self) -> Self {
        self.pitch = self.pitch.clamp(5.0, 89.0);
        self.distance = self.distance.clamp(0.02, 60.0);
        self.yaw = self.yaw.rem_euclid(360.0);
        self
    }

    /// The eye position.
    pub fn eye(&self) -> Vec3 {
        let (y, p) = (self.yaw.to_radians(), self.pitch.to_radians());
        self.target + self.distance * Vec3::new(p.cos() * y.sin(), p.sin(), p.cos() * y.cos())
    }

    /// View-projection for an aspect ratio (wgpu clip space).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let view = glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y);
        let near = (self.distance * 0.01).max(1e-4);
        let proj = glam::camera::rh::proj::directx::perspective(
            45f32.to_radians(),
            aspect,
            near,
            near * 1e4,
        );
        proj * view
    }
}

/// A directional light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Degrees around the vertical axis.
    pub azimuth: f32,
    /// Degrees above the horizon.
    pub elevation: f32,
    /// Radiance scale.
    pub intensity: f32,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            azimuth: 60.0,
            elevation: 40.0,
            intensity: 3.0,
        }
    }
}

impl Light {
    /// Unit vector towards the light.
    pub fn direction(&self) -> Vec3 {
        let (a, e) = (self.azimuth.to_radians(), self.elevation.to_radians());
        Vec3::new(e.cos() * a.sin(), e.sin(), e.cos() * a.cos())
    }
}

/// Everything that decides a frame's picture (a change restarts accumulation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scene {
    /// The camera.
    pub camera: Camera,
    /// The light.
    pub light: Light,
    /// The filter.
    pub filter: Filter,
    /// What to show.
    pub view: View,
    /// Left of this fraction of the width shows the reference textures (if loaded); `None`
    /// shows the material everywhere.
    pub split: Option<f32>,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            camera: Camera::default(),
            light: Light::default(),
            filter: Filter::Stochastic,
            view: View::Lit,
            split: None,
        }
    }
}

/// Which channel holds each PBR input, `u32::MAX` where the material has none.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChannelMap {
    /// Albedo R, G, B (a single albedo channel repeats).
    pub albedo: [u32; 3],
    /// Whether albedo is sRGB-encoded.
    pub albedo_srgb: bool,
    /// Normal X, Y, Z (Z is rebuilt when absent).
    pub normal: [u32; 3],
    /// Roughness.
    pub roughness: u32,
    /// Ambient occlusion.
    pub ao: u32,
    /// Metalness.
    pub metalness: u32,
    /// Height.
    pub height: u32,
}

/// No channel.
pub const NONE: u32 = u32::MAX;

impl ChannelMap {
    /// The map for channels with these semantics and colour spaces.
    pub fn new(channels: &[(Semantic, ColorSpace)]) -> Self {
        let find = |s: Semantic, k: usize| {
            channels
                .iter()
                .enumerate()
                .filter(|(_, c)| c.0 == s)
                .nth(k)
                .map_or(NONE, |(i, _)| i as u32)
        };
        let mut albedo = [
            find(Semantic::Albedo, 0),
            find(Semantic::Albedo, 1),
            find(Semantic::Albedo, 2),
        ];
        if albedo[1] == NONE {
            albedo = [albedo[0]; 3];
        }
        ChannelMap {
            albedo,
            albedo_srgb: channels
                .iter()
                .any(|c| c.0 == Semantic::Albedo && c.1 == ColorSpace::Srgb),
            normal: [
                find(Semantic::Normal, 0),
                find(Semantic::Normal, 1),
                find(Semantic::Normal, 2),
            ],
            roughness: find(Semantic::Roughness, 0),
            ao: find(Semantic::Ao, 0),
            metalness: find(Semantic::Metalness, 0),
            height: find(Semantic::Height, 0),
        }
    }
}

/// The scene uniform (`Scene` in `shaders/viewer_scene.wgsl`; a unit test compares the
/// layouts).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SceneUniform {
    /// View-projection, column-major.
    pub view_proj: [f32; 16],
    /// The eye position, 1.
    pub eye: [f32; 4],
    /// Direction towards the light, intensity.
    pub light: [f32; 4],
    /// Split position in pixels (left of it shows the reference) or -1; 0, 0, 0.
    pub split: [f32; 4],
    /// Frame index, view (0 lit, 1 albedo, 2 normal, 3 one channel, 4 mip), channel, 0.
    pub state: [u32; 4],
    /// Albedo R, G, B, roughness channels.
    pub map0: [u32; 4],
    /// Normal X, Y, Z, AO channels.
    pub map1: [u32; 4],
    /// Metalness, height channels, albedo is sRGB, 0.
    pub map2: [u32; 4],
}

/// Size of [`SceneUniform`] in bytes.
pub const SCENE_UNIFORM_SIZE: u64 = size_of::<SceneUniform>() as u64;

impl SceneUniform {
    /// The uniform for a frame of `scene` at `size`.
    pub fn new(scene: &Scene, map: &ChannelMap, size: (u32, u32), frame: u32) -> Self {
        let eye = scene.camera.eye();
        let l = scene.light.direction();
        let split = scene.split.map_or(-1.0, |s| s * size.0 as f32);
        let (view, channel) = match scene.view {
            View::Lit => (0, 0),
            View::Semantic(Semantic::Albedo) => (1, 0),
            View::Semantic(Semantic::Normal) => (2, 0),
            View::Semantic(Semantic::Roughness) => (3, map.roughness),
            View::Semantic(Semantic::Ao) => (3, map.ao),
            View::Semantic(Semantic::Metalness) => (3, map.metalness),
            View::Semantic(Semantic::Height) => (3, map.height),
            View::Semantic(_) => (3, NONE),
            View::Channel(c) => (3, c),
            View::Mip => (4, 0),
        };
        SceneUniform {
            view_proj: scene
                .camera
                .view_proj(size.0 as f32 / size.1.max(1) as f32)
                .to_cols_array(),
            eye: [eye.x, eye.y, eye.z, 1.0],
            light: [l.x, l.y, l.z, scene.light.intensity],
            split: [split, 0.0, 0.0, 0.0],
            state: [frame, view, channel, 0],
            map0: [map.albedo[0], map.albedo[1], map.albedo[2], map.roughness],
            map1: [map.normal[0], map.normal[1], map.normal[2], map.ao],
            map2: [map.metalness, map.height, u32::from(map.albedo_srgb), 0],
        }
    }
}

#[cfg(test)]
mod tests {
    use std::mem::offset_of;

    use super::SceneUniform;

    /// `SceneUniform` and `Scene` in `shaders/viewer_scene.wgsl`: the same size and every
    /// member at the same offset with the same size, as naga lays the WGSL out.
    #[test]
    fn scene_uniform_matches_its_wgsl_twin() {
        let source = crate::render::SCENE_WGSL;
        let module = naga::front::wgsl::parse_str(source).expect("viewer_scene.wgsl parses");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let (handle, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Scene"))
            .expect("struct Scene");
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            panic!("Scene is not a struct")
        };
        let wgsl: Vec<(String, u32, u32)> = members
            .iter()
            .map(|m| {
                (
                    m.name.clone().unwrap_or_default(),
                    m.offset,
                    layouter[m.ty].size,
                )
            })
            .collect();
        let zero = <SceneUniform as bytemuck::Zeroable>::zeroed();
        macro_rules! fields {
            ($($f:ident),*) => {
                vec![$((
                    stringify!($f).to_string(),
                    offset_of!(SceneUniform, $f) as u32,
                    size_of_val(&zero.$f) as u32,
                )),*]
            };
        }
        let rust = fields!(view_proj, eye, light, split, state, map0, map1, map2);
        assert_eq!(wgsl, rust);
        assert_eq!(layouter[handle].size as usize, size_of::<SceneUniform>());
    }
}
