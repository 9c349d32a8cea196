//! The `LATN` section: the feature levels' headers, then every grid's packed codes.

use super::cursor::Cursor;
use crate::codec::validate::{check_grid_shape, check_level_count};
use crate::error::{Error, Result};
use crate::limits::{Budget, Limits};
use crate::model::*;

/// Bytes of one packed grid in the file, padding to 4 bytes included; `None` on overflow.
fn packed_grid_len(width: u32, height: u32, channels: u32, bits: u8) -> Option<u64> {
    let values = u64::from(width)
        .checked_mul(height.into())?
        .checked_mul(channels.into())?;
    let bytes = values.checked_mul(bits.into())?.div_ceil(8);
    Some(bytes.div_ceil(4) * 4)
}

struct GridHeader {
    width: u32,
    height: u32,
    channels: u32,
    bits: u8,
}

/// A feature level's header: its first and last mip, and its two grids' headers.
struct LevelHeader {
    first_mip: u32,
    last_mip: u32,
    grids: Vec<GridHeader>,
}

/// `LATN`: the latents of a file whose texture set fits `limits`.
pub(super) fn read_latents(
    c: &mut Cursor<'_>,
    limits: &Limits,
    budget: &mut Budget,
) -> Result<Latents> {
    let layout_code = c.u8("latent layout")?;
    if layout_code != LatentLayout::TwoGridPyramid.code() {
        return Err(Error::Unsupported {
            feature: "latent layout",
            value: layout_code.into(),
        });
    }
    let level_count = usize::from(c.u8("level count")?);
    c.reserved(2, "latent reserved bytes")?;
    check_level_count(level_count)?;
    let headers = read_level_headers(c, level_count, limits)?;
    let mut levels = Vec::with_capacity(level_count);
    for (j, header) in headers.into_iter().enumerate() {
        let mut read = header
            .grids
            .into_iter()
            .enumerate()
            .map(|(k, g)| read_grid(c, budget, &format!("codes of level {j} grid G{k}"), g));
        let g0 = read.next().expect("two grids per level")?;
        let g1 = read.next().expect("two grids per level")?;
        levels.push(FeatureLevel {
            first_mip: header.first_mip,
            last_mip: header.last_mip,
            g0,
            g1,
        });
    }
    c.finish()?;
    Ok(Latents {
        layout: LatentLayout::TwoGridPyramid,
        levels,
    })
}

/// The headers of `level_count` levels, each grid's shape checked as soon as it is read;
/// the grids they declare must fill the rest of the section exactly.
fn read_level_headers(
    c: &mut Cursor<'_>,
    level_count: usize,
    limits: &Limits,
) -> Result<Vec<LevelHeader>> {
    let mut headers = Vec::with_capacity(level_count);
    let mut total: u64 = 0;
    for j in 0..level_count {
        let first = u32::from(c.u8("level first mip")?);
        let last = u32::from(c.u8("level last mip")?);
        c.reserved(2, "level reserved bytes")?;
        let mut grids = Vec::with_capacity(2);
        for k in 0..2 {
            let name = format!("level {j} grid G{k}");
            let width = c.u32("grid width")?;
            let height = c.u32("grid height")?;
            let channels = u32::from(c.u8("grid channels")?);
            let bits = c.u8("grid bits")?;
            c.reserved(2, "grid reserved bytes")?;
            check_grid_shape(&name, width, height, channels, bits, limits)?;
            // Dimensions are at most 2^15 and channels at most 2^6: no overflow in u64.
            total = total
                .saturating_add(packed_grid_len(width, height, channels, bits).unwrap_or(u64::MAX));
            grids.push(GridHeader {
                width,
                height,
                channels,
                bits,
            });
        }
        headers.push(LevelHeader {
            first_mip: first,
            last_mip: last,
            grids,
        });
    }
    // The declared grids must fill the rest of the section exactly: checked before any
    // allocation, so a header cannot ask for more than the file holds.
    let remaining = c.remaining();
    if total != remaining {
        return Err(Error::Inconsistent(format!(
            "the latent grids declare {total} bytes of packed data, section {} holds {remaining}",
            c.section
        )));
    }
    Ok(headers)
}

/// The grid of header `g`, `name`d in errors: its codes unpacked, the bits and bytes that
/// pad them checked to be zero.
fn read_grid(c: &mut Cursor<'_>, budget: &mut Budget, name: &str, g: GridHeader) -> Result<Grid> {
    let count = u64::from(g.width) * u64::from(g.height) * u64::from(g.channels);
    let count = budget.take(name, count, 1)?;
    let len = packed_grid_len(g.width, g.height, g.channels, g.bits).unwrap_or(u64::MAX);
    let packed = c.bytes(len as usize, name)?;
    let bits = usize::from(g.bits);
    let per_byte = 8 / bits;
    let mask = ((1u16 << bits) - 1) as u8;
    let mut codes = Vec::with_capacity(count);
    codes.extend((0..count).map(|i| (packed[i / per_byte] >> ((i % per_byte) * bits)) & mask));
    // Bits after the last code, and the padding bytes, must be zero.
    let used_bits = count * bits;
    let tail_bits = used_bits % 8;
    let first_pad = used_bits / 8 + usize::from(tail_bits != 0);
    if (tail_bits != 0 && packed[used_bits / 8] >> tail_bits != 0)
        || packed[first_pad..].iter().any(|&b| b != 0)
    {
        return Err(Error::invalid(
            format!("padding after {name}"),
            1,
            "zero bits",
        ));
    }
    Ok(Grid {
        width: g.width,
        height: g.height,
        channels: g.channels,
        bits: g.bits,
        codes,
    })
}
