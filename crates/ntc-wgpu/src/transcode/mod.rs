//! Transcode on load: a material decoded on the GPU and encoded to BCn there, in the same
//! submission, into ordinary block-compressed textures with every mip.
//!
//! The formats are the table of [`ntc_format::bc`] (the one the trainer's BC baseline and
//! `ntc decompress --format ktx2|dds` use); the encoder is `block_compression`'s compute
//! port of Intel's ISPC texture compressor (BC7 at its "basic" quality), which reads whole
//! 4x4 blocks of an `rgba8unorm` texture: each mip is first decoded into such a texture,
//! padded to whole blocks by repeating its last column and row
//! (`shaders/ntc_decode_to_bc.wgsl`), then encoded into a buffer and copied into the mip of
//! the BC texture.
//!
//! `textures` holds what it returns, `record` records a transcode into a command encoder
//! (with the runtime's BC encoder, `crate::bc_encoder`), and `adaptive` makes
//! [`BcProfile::HighAdaptive`]'s choice for normal maps; this file checks the device and the
//! material and puts the steps together.

pub(crate) mod adaptive;
mod record;
mod textures;

use block_compression::GpuBlockCompressor;
use ntc_format::bc::{BcChannel, BcProfile, bc_layout};

pub use textures::{BcMaterial, BcTexture, wgpu_format};

use crate::error::{Error, Result, scoped};
use crate::material::GpuMaterial;
use crate::runtime::Runtime;

impl Runtime {
    fn check_bc(&self) -> Result<()> {
        if !self
            .device
            .features()
            .contains(wgpu::Features::TEXTURE_COMPRESSION_BC)
        {
            return Err(Error::MissingFeature {
                feature: wgpu::Features::TEXTURE_COMPRESSION_BC,
                needed_for: "transcoding to BC textures",
            });
        }
        Ok(())
    }

    /// Builds the BC encoder's pipelines now, rather than in the first
    /// [`Runtime::transcode_to_bc`]: every format's at once (BC7's is large: seconds on
    /// some drivers, minutes on CPU rasterisers such as llvmpipe). Later calls return at
    /// once; clones of the runtime share the encoder.
    ///
    /// # Errors
    /// [`Error::MissingFeature`] if the device was created without
    /// [`wgpu::Features::TEXTURE_COMPRESSION_BC`]; [`Error::Gpu`] if creating the pipelines
    /// fails.
    pub async fn prepare_bc_encoder(&self) -> Result<()> {
        self.check_bc()?;
        if self.bc_encoder.is_ready() {
            return Ok(());
        }
        let (device, queue) = (self.device.clone(), self.queue.clone());
        let made = scoped(&self.device, "building the BC encoder", || {
            GpuBlockCompressor::new(device, queue)
        })
        .await?;
        self.bc_encoder.lock().get_or_insert(made);
        Ok(())
    }

    /// Transcodes every mip of `material` to the BC textures `profile` chooses (decode and
    /// encode on the GPU, no CPU round trip) and submits the work on the runtime's queue.
    /// The textures are ready for any later submission.
    ///
    /// At [`BcProfile::HighAdaptive`], a material with a three-channel normal map first
    /// submits a trial of that map's mip 0 (BC7 and BC5 + BC4, and the error of each) and
    /// waits for its error sums (8 bytes per 8x8 texels read back) to choose the layout
    /// ([`prefer_split`](ntc_format::bc::prefer_split)).
    ///
    /// ```no_run
    /// # async fn demo(runtime: &ntc_wgpu::Runtime, gpu: &ntc_wgpu::GpuMaterial) -> ntc_wgpu::Result<()> {
    /// use ntc_wgpu::format::bc::BcProfile;
    /// let bc = runtime.transcode_to_bc(gpu, BcProfile::High).await?;
    /// for t in &bc.textures {
    ///     println!("{}: {:?}, channels {:?}", t.name, t.wgpu_format(), t.channels);
    /// }
    /// println!("{} bytes", bc.memory_bytes());
    /// # Ok(()) }
    /// ```
    ///
    /// # Errors
    /// [`Error::MissingFeature`] without [`wgpu::Features::TEXTURE_COMPRESSION_BC`];
    /// [`Error::Unsupported`] if the material's sides are not multiples of 4 (BC textures
    /// need whole blocks at mip 0; decode it to textures instead); [`Error::Limit`] if the
    /// device cannot hold or write the textures; otherwise as [`Runtime::prepare_bc_encoder`].
    pub async fn transcode_to_bc(
        &self,
        material: &GpuMaterial,
        profile: BcProfile,
    ) -> Result<BcMaterial> {
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("ntc transcode to BC"),
            });
        let bc = self
            .encode_transcode_to_bc(&mut encoder, material, profile)
            .await?;
        self.queue.submit([encoder.finish()]);
        Ok(bc)
    }

    /// Records [`Runtime::transcode_to_bc`] into `encoder`: creates the textures, a decode
    /// pass per mip, the encoder's pass and the copies into the textures. At
    /// [`BcProfile::HighAdaptive`] the trial that chooses a normal map's layout is submitted
    /// and awaited here, before anything is recorded into `encoder`.
    ///
    /// # Errors
    /// As [`Runtime::transcode_to_bc`].
    pub async fn encode_transcode_to_bc(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
        profile: BcProfile,
    ) -> Result<BcMaterial> {
        self.check_same_precision(material)?;
        self.check_bc()?;
        let (w, h) = material.size();
        if w % 4 != 0 || h % 4 != 0 {
            return Err(Error::Unsupported(format!(
                "BC textures need mip 0 sides that are multiples of 4, and this material is \
                 {w}x{h}: decode it to textures instead"
            )));
        }
        self.check_texture_size(w, h, || format!("transcoding a {w}x{h} material"))?;
        let per_pass = self.storage_textures_per_pass("transcode on load")?;
        self.prepare_bc_encoder().await?;
        let channels: Vec<BcChannel> = material.channels.iter().map(BcChannel::from).collect();
        let mut plan = bc_layout(profile, &channels, &material.sources);
        if profile == BcProfile::HighAdaptive {
            plan = self
                .choose_splits(material, plan, &channels, per_pass)
                .await?;
        }
        let (textures, _) = self
            .record_bc(encoder, material, &plan, material.mip_count, per_pass)
            .await?;
        Ok(BcMaterial::new(profile, textures, &material.channels))
    }
}
