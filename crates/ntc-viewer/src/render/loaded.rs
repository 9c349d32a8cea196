//! Loading a material for the renderer: [`prepare`] uploads and decodes it (the async half,
//! which a web page awaits), and [`LoadedMaterial::new`] binds what that made for drawing.

use anyhow::{Context as _, Result};
use ntc_wgpu::format::Material;
use ntc_wgpu::format::bc::BcProfile;
use ntc_wgpu::{BcMaterial, DecodedMaterial, GpuMaterial, Runtime, wgpu};

use super::textures::TextureGroup;
use crate::reference::Reference;
use crate::scene::ChannelMap;

/// A material ready to draw: compressed on the GPU, decoded into textures (for the
/// hardware-filtered comparison), transcoded to BC if asked, and the reference textures if
/// any.
#[derive(Debug)]
pub struct LoadedMaterial {
    /// The material as read.
    pub material: Material,
    /// The compressed GPU copy.
    pub gpu: GpuMaterial,
    /// Decode on load's textures.
    pub decoded: DecodedMaterial,
    /// The material transcoded to BC textures on the GPU, if loaded with a BC profile.
    pub bc: Option<BcMaterial>,
    /// The original textures, laid out like `decoded`, if a reference folder was given.
    pub reference: Option<Reference>,
    /// Which channel is what.
    pub map: ChannelMap,
    /// Size of the file in bytes (0 if not from a file).
    pub file_bytes: u64,
    pub(super) textures: TextureGroup,
}

/// A material uploaded and decoded on the GPU by [`prepare`], not yet bound for drawing.
#[derive(Debug)]
pub struct Prepared {
    material: Material,
    gpu: GpuMaterial,
    decoded: DecodedMaterial,
    bc: Option<BcMaterial>,
}

impl Prepared {
    /// The material as read.
    pub fn material(&self) -> &Material {
        &self.material
    }

    /// Its decode on load's textures.
    pub fn decoded(&self) -> &DecodedMaterial {
        &self.decoded
    }
}

/// Uploads and decodes `material` on `runtime`, and transcodes it to BC textures with
/// `bc`'s formats if given (the async half of loading, which a web page awaits;
/// [`Renderer::finish_load`](super::Renderer::finish_load) does the rest).
///
/// # Errors
/// What the runtime refuses (limits, missing features such as BC textures, GPU errors).
pub async fn prepare(
    runtime: Runtime,
    material: Material,
    bc: Option<BcProfile>,
) -> Result<Prepared> {
    let gpu = runtime.upload(&material).await?;
    let decoded = runtime.decode_to_textures(&gpu).await?;
    let bc = match bc {
        Some(profile) => Some(
            runtime
                .transcode_to_bc(&gpu, profile)
                .await
                .with_context(|| format!("transcoding to {profile}"))?,
        ),
        None => None,
    };
    Ok(Prepared {
        material,
        gpu,
        decoded,
        bc,
    })
}

impl LoadedMaterial {
    /// The material that [`prepare`] uploaded and decoded, bound for drawing on `device` with
    /// the `reference` textures if any.
    pub(super) fn new(
        device: &wgpu::Device,
        prepared: Prepared,
        file_bytes: u64,
        reference: Option<Reference>,
    ) -> Self {
        let Prepared {
            material,
            gpu,
            decoded,
            bc,
        } = prepared;
        let textures = TextureGroup::new(
            device,
            &decoded,
            reference.as_ref().map(|r| r.views.as_slice()),
            bc.as_ref(),
            material.texture_set.addressing,
        );
        let t = &material.texture_set;
        let map = ChannelMap::new(
            &t.channels
                .iter()
                .map(|c| (c.semantic, c.color_space))
                .collect::<Vec<_>>(),
        );
        LoadedMaterial {
            material,
            gpu,
            decoded,
            bc,
            reference,
            map,
            file_bytes,
            textures,
        }
    }
}
