//! A loaded texture set ([`TextureSetData`]): stored values in `[0, 1]`, channel by
//! channel, and their 2x2 box-filtered mip chain.

use ntc_format::{ColorSpace, Derivation, Semantic, SourceMap};

/// One level of the reference mip chain: `width * height` texels of `channels` interleaved
/// stored values.
#[derive(Clone, Debug, PartialEq)]
pub struct Mip {
    /// Texels across.
    pub width: u32,
    /// Texels down.
    pub height: u32,
    /// `width * height * channels` values in `[0, 1]`.
    pub data: Vec<f32>,
}

/// Description of one channel of the loaded set.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    /// `color.r`, `normal.x`, `roughness`...
    pub name: String,
    /// Semantic written to the file.
    pub semantic: Semantic,
    /// Colour space.
    pub color_space: ColorSpace,
    /// Index of its source map.
    pub source: usize,
    /// Component of that source map.
    pub component: u8,
    /// `Some` for a channel the material computes from others instead of storing (a
    /// normal's z from x and y: [`super::NormalZ`]); derived channels come last, and the network
    /// is trained on the others only.
    pub derived: Option<Derivation>,
}

/// A loaded texture set with its mip chain.
#[derive(Clone, Debug)]
pub struct TextureSetData {
    /// Width of mip 0.
    pub width: u32,
    /// Height of mip 0.
    pub height: u32,
    /// The channels, in order.
    pub channels: Vec<ChannelInfo>,
    /// The source maps, as the file records them.
    pub sources: Vec<SourceMap>,
    /// Mip 0 first, down to 1x1.
    pub mips: Vec<Mip>,
}

impl TextureSetData {
    /// Number of channels, derived ones included (what BPPC and PSNR count).
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    /// Channels the network outputs: those not derived, which come first.
    pub fn network_channels(&self) -> usize {
        self.channels.iter().filter(|c| c.derived.is_none()).count()
    }

    /// The set of the network's channels only: `self` where no channel is derived, else a
    /// copy without the derived channels (what the trainer fits).
    pub fn network_view(&self) -> std::borrow::Cow<'_, TextureSetData> {
        let (n, c) = (self.network_channels(), self.channel_count());
        if n == c {
            return std::borrow::Cow::Borrowed(self);
        }
        std::borrow::Cow::Owned(TextureSetData {
            width: self.width,
            height: self.height,
            channels: self.channels[..n].to_vec(),
            sources: self.sources.clone(),
            mips: select_channels(&self.mips, c, &(0..n).collect::<Vec<_>>()),
        })
    }
}

/// `mips` (texels of `stride` channels) with only the channels `columns` of each texel, in
/// that order.
pub(super) fn select_channels(mips: &[Mip], stride: usize, columns: &[usize]) -> Vec<Mip> {
    mips.iter()
        .map(|m| Mip {
            width: m.width,
            height: m.height,
            data: m
                .data
                .chunks_exact(stride)
                .flat_map(|texel| columns.iter().map(move |&c| texel[c]))
                .collect(),
        })
        .collect()
}

/// The full mip chain of `base` down to 1x1 by the 2x2 box filter of `docs/FORMAT.md` §2:
/// texel `(x, y)` of mip `m + 1` averages `(2x + dx, 2y + dy)` of mip `m`, clamped.
pub fn mip_chain(base: Mip, channels: usize) -> Vec<Mip> {
    let count = ntc_format::full_mip_count(base.width, base.height);
    let mut mips = vec![base];
    for _ in 1..count {
        let prev = mips.last().expect("at least one mip");
        let (w, h) = ((prev.width / 2).max(1), (prev.height / 2).max(1));
        let mut data = vec![0.0f32; w as usize * h as usize * channels];
        for y in 0..h {
            for x in 0..w {
                let out = &mut data[(y * w + x) as usize * channels..][..channels];
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let sx = (2 * x + dx).min(prev.width - 1);
                    let sy = (2 * y + dy).min(prev.height - 1);
                    let src = &prev.data[(sy * prev.width + sx) as usize * channels..][..channels];
                    for (o, s) in out.iter_mut().zip(src) {
                        *o += 0.25 * s;
                    }
                }
            }
        }
        mips.push(Mip {
            width: w,
            height: h,
            data,
        });
    }
    mips
}
