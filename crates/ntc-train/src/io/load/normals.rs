//! A normal map's z derived from x and y ([`super::NormalZ::Derived`]): the channel marked
//! derived and moved after the stored ones.

use anyhow::{Result, bail};
use ntc_format::Derivation;

use super::maps::{MapKind, MapSpec, NormalZ};
use super::set::{ChannelInfo, TextureSetData, select_channels};

/// With [`NormalZ::Derived`], marks the z of each three-component normal map of `specs` as
/// derived and moves it after the other channels (derived channels come last in the
/// format).
pub(super) fn derive_normal_z(
    data: &mut TextureSetData,
    specs: &[MapSpec],
    mode: NormalZ,
) -> Result<()> {
    if mode != NormalZ::Derived {
        return Ok(());
    }
    let find = |s: usize, component: u8| {
        data.channels
            .iter()
            .position(|ch| ch.source == s && ch.component == component)
    };
    let mut derived = Vec::new();
    for (s, spec) in specs.iter().enumerate() {
        if spec.kind != MapKind::Normal || spec.channels < 3 {
            continue;
        }
        if let (Some(x), Some(y), Some(z)) = (find(s, 0), find(s, 1), find(s, 2)) {
            derived.push((x, y, z));
        }
    }
    if derived.is_empty() {
        bail!("a derived normal z needs a normal map with three components, and the set has none");
    }
    // The new order: every stored channel as it was, then the derived z's.
    let c = data.channel_count();
    let is_z = |i: usize| derived.iter().any(|&(_, _, z)| z == i);
    let order: Vec<usize> = (0..c)
        .filter(|&i| !is_z(i))
        .chain(derived.iter().map(|d| d.2))
        .collect();
    let new_index = |old: usize| order.iter().position(|&i| i == old).unwrap_or(old) as u8;
    let mut channels: Vec<ChannelInfo> = order.iter().map(|&i| data.channels[i].clone()).collect();
    for (k, &(x, y, _)) in derived.iter().enumerate() {
        channels[c - derived.len() + k].derived = Some(Derivation::NormalZ {
            x: new_index(x),
            y: new_index(y),
        });
    }
    data.channels = channels;
    data.mips = select_channels(&data.mips, c, &order);
    Ok(())
}
