//! The texture set's sections: `TSET` (size, mips, addressing, source files, channels) and
//! `DERV` (version 1.2: which channels are derived, and how).

use super::cursor::Cursor;
use crate::codec::validate::{check_channel_count, check_source_count, check_texture_size};
use crate::error::{Error, Result};
use crate::limits::{Budget, Limits};
use crate::model::*;

/// `TSET`: the texture set, its channels not derived yet (`DERV` marks them).
pub(super) fn read_texture_set(
    c: &mut Cursor<'_>,
    limits: &Limits,
    budget: &mut Budget,
) -> Result<TextureSet> {
    let width = c.u32("width")?;
    let height = c.u32("height")?;
    check_texture_size(width, height, limits)?;
    let mip_count = u32::from(c.u8("mip count")?);
    let addressing_code = c.u8("addressing")?;
    let addressing = Addressing::from_code(addressing_code).ok_or(Error::Unsupported {
        feature: "addressing mode",
        value: addressing_code.into(),
    })?;
    let channel_count = usize::from(c.u8("channel count")?);
    let source_count = usize::from(c.u8("source count")?);
    check_channel_count(channel_count)?;
    check_source_count(source_count)?;
    let mut sources = Vec::with_capacity(source_count);
    for i in 0..source_count {
        let name = c.string(&format!("name of source {i}"), budget)?;
        let components = c.u8("source components")?;
        let sample_format = SampleFormat::from_code(c.u8("source sample format")?);
        let inverted = c.u8("source inverted mask")?;
        c.reserved(1, "source reserved byte")?;
        sources.push(SourceMap {
            name,
            components,
            sample_format,
            inverted,
        });
    }
    let mut channels = Vec::with_capacity(channel_count);
    for i in 0..channel_count {
        let name = c.string(&format!("name of channel {i}"), budget)?;
        let semantic = Semantic::from_code(c.u8("channel semantic")?);
        let color_space = ColorSpace::from_code(c.u8("channel colour space")?);
        let source = match c.u8("channel source")? {
            255 => None,
            s => Some(s),
        };
        let component = c.u8("channel component")?;
        let scale = c.f32("channel scale")?;
        let offset = c.f32("channel offset")?;
        channels.push(Channel {
            name,
            semantic,
            color_space,
            source,
            component,
            mapping: OutputMapping { scale, offset },
            derived: None,
        });
    }
    c.finish()?;
    Ok(TextureSet {
        width,
        height,
        mip_count,
        addressing,
        channels,
        sources,
    })
}

/// `DERV` (version 1.2): marks the last `D` channels of `channels` as derived.
pub(super) fn read_derived(c: &mut Cursor<'_>, channels: &mut [Channel]) -> Result<()> {
    let count = usize::from(c.u8("derived channel count")?);
    c.reserved(3, "derived section reserved bytes")?;
    if !(1..channels.len()).contains(&count) {
        return Err(Error::invalid(
            "derived channel count",
            count,
            format!(
                "1..={} (fewer than the {} channels)",
                channels.len() - 1,
                channels.len()
            ),
        ));
    }
    let first = channels.len() - count;
    for ch in &mut channels[first..] {
        let kind = c.u8("derivation kind")?;
        let x = c.u8("derivation input x")?;
        let y = c.u8("derivation input y")?;
        c.reserved(1, "derivation reserved byte")?;
        ch.derived = Some(match kind {
            1 => Derivation::NormalZ { x, y },
            other => {
                return Err(Error::Unsupported {
                    feature: "derivation kind",
                    value: other.into(),
                });
            }
        });
    }
    c.finish()
}
