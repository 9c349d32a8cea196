//! The render targets: the `Rgba16Float` accumulation target that frames are averaged into
//! and the `Rgba8Unorm` image the resolve pass tone maps into, and reading that image back.

use anyhow::{Context as _, Result};
use ntc_wgpu::wgpu;

/// The accumulation target's format (linear HDR).
pub(super) const ACCUMULATION: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// The resolved image's format: sRGB-encoded values in an `Rgba8Unorm` texture (also
/// viewable as `Rgba8UnormSrgb`, which is how the window shows it).
pub const OUTPUT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Both targets at one size.
#[derive(Debug)]
pub(super) struct Targets {
    pub(super) size: (u32, u32),
    pub(super) accumulation: wgpu::Texture,
    pub(super) output: wgpu::Texture,
}

impl Targets {
    pub(super) fn new(device: &wgpu::Device, size: (u32, u32)) -> Self {
        let make = |format, usage, view_formats: &[wgpu::TextureFormat]| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("viewer target"),
                size: wgpu::Extent3d {
                    width: size.0,
                    height: size.1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats,
            })
        };
        Targets {
            size,
            accumulation: make(
                ACCUMULATION,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                &[],
            ),
            output: make(
                OUTPUT,
                wgpu::TextureUsages::RENDER_ATTACHMENT
                    | wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_SRC,
                &[wgpu::TextureFormat::Rgba8UnormSrgb],
            ),
        }
    }

    /// Copies the output image back: the future gives its size and tightly packed RGBA8 rows.
    pub(super) fn read_output(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> impl Future<Output = Result<(u32, u32, Vec<u8>)>> + 'static {
        let texture = &self.output;
        let (w, h) = self.size;
        let row = (w * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer readback"),
            size: u64::from(row) * u64::from(h),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: None,
                },
            },
            texture.size(),
        );
        queue.submit([encoder.finish()]);
        let device = device.clone();
        async move {
            let bytes = ntc_wgpu::low_level::read_buffer(&device, &buffer)
                .await
                .context("reading the image back")?;
            let rgba = bytes
                .chunks_exact(row as usize)
                .flat_map(|r| &r[..4 * w as usize])
                .copied()
                .collect();
            Ok((w, h, rgba))
        }
    }
}
