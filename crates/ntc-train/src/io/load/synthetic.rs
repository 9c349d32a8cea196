//! A synthetic texture set, for tests and benchmarks: made in memory, no files.

use super::set::{ChannelInfo, Mip, TextureSetData, mip_chain};

/// A smooth, non-trivial `w x h` set of `c` channels (sums of sines) with its mip chain and
/// one source map, for tests and benchmarks (training cost depends on the shape only).
pub fn synthetic_set(w: u32, h: u32, c: usize) -> TextureSetData {
    let mut data = Vec::with_capacity(w as usize * h as usize * c);
    for y in 0..h {
        for x in 0..w {
            for ch in 0..c {
                let (fx, fy) = (x as f32 / w as f32, y as f32 / h as f32);
                let k = ch as f32 + 1.0;
                let v = 0.5
                    + 0.25 * (std::f32::consts::TAU * (k * fx + 0.5 * fy)).sin()
                    + 0.15 * (std::f32::consts::TAU * (2.0 * fy - k * 0.3 * fx)).cos();
                data.push(v.clamp(0.0, 1.0));
            }
        }
    }
    let channels = (0..c)
        .map(|i| ChannelInfo {
            name: format!("c{i}"),
            semantic: ntc_format::Semantic::Other,
            color_space: ntc_format::ColorSpace::Linear,
            source: 0,
            component: i as u8,
            derived: None,
        })
        .collect();
    TextureSetData {
        width: w,
        height: h,
        channels,
        sources: vec![ntc_format::SourceMap {
            name: "synthetic.png".into(),
            components: c as u8,
            sample_format: ntc_format::SampleFormat::U8,
            inverted: 0,
        }],
        mips: mip_chain(
            Mip {
                width: w,
                height: h,
                data,
            },
            c,
        ),
    }
}
