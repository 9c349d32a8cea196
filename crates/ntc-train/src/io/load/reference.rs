//! The reference a `.ntc` file is measured against (`ntc eval`): the source maps it names,
//! loaded in its channel order.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, ensure};
use ntc_format::ColorSpace;

use super::discover::discover;
use super::maps::{LoadOptions, MapKind, MapSpec};
use super::read::load;
use super::set::{ChannelInfo, TextureSetData, select_channels};

/// Loads the reference values of the channels of `material` from the files in `input` (a
/// folder, or the folder of a manifest) that its source maps name, for `ntc eval`: with the
/// conventions the file records (inverted components), in the material's channel order.
///
/// # Errors
/// A source map that is missing, a channel without a source, or files that do not match
/// the material's size.
pub fn load_reference(material: &ntc_format::Material, input: &Path) -> Result<TextureSetData> {
    let dir = if input.is_dir() {
        input.to_path_buf()
    } else {
        input.parent().unwrap_or(Path::new(".")).to_path_buf()
    };
    // A manifest may name files in other folders: find sources by file name among its maps.
    let listed: Vec<PathBuf> = if input.is_dir() {
        Vec::new()
    } else {
        discover(input, &LoadOptions::default())?
            .into_iter()
            .map(|m| m.path)
            .collect()
    };
    let t = &material.texture_set;
    let mut specs = Vec::new();
    for source in &t.sources {
        let path = listed
            .iter()
            .find(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy() == source.name)
            })
            .cloned()
            .unwrap_or_else(|| dir.join(&source.name));
        ensure!(
            path.is_file(),
            "the material's source map {} is not in {}",
            source.name,
            input.display()
        );
        specs.push(MapSpec {
            path,
            kind: MapKind::Mask,
            channels: usize::from(source.components),
            color_space: ColorSpace::Linear,
            inverted: source.inverted,
        });
    }
    let loaded = load(&specs, &LoadOptions::default())?;
    ensure!(
        (loaded.width, loaded.height) == (t.width, t.height),
        "the maps in {} are {}x{}, the material is {}x{}",
        dir.display(),
        loaded.width,
        loaded.height,
        t.width,
        t.height
    );
    // Column of each material channel in the loaded data.
    let mut columns = Vec::new();
    for ch in &t.channels {
        let s =
            usize::from(ch.source.with_context(|| {
                format!("channel {} has no source map to compare with", ch.name)
            })?);
        columns
            .push(specs[..s].iter().map(|m| m.channels).sum::<usize>() + usize::from(ch.component));
    }
    let mips = select_channels(&loaded.mips, loaded.channel_count(), &columns);
    let channels = t
        .channels
        .iter()
        .map(|ch| ChannelInfo {
            name: ch.name.clone(),
            semantic: ch.semantic,
            color_space: ch.color_space,
            source: usize::from(ch.source.unwrap_or(0)),
            component: ch.component,
            derived: ch.derived,
        })
        .collect();
    Ok(TextureSetData {
        width: t.width,
        height: t.height,
        channels,
        sources: t.sources.clone(),
        mips,
    })
}
