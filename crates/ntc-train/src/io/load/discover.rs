//! Which files a material is made of: the maps of a folder, recognised by their names
//! (`<Set>_<map>.<ext>`), or those a TOML manifest lists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail, ensure};
use ntc_format::ColorSpace;

use super::maps::{LoadOptions, MapKind, MapSpec};

/// The maps of a material folder (`<Set>_<map>.<ext>`) or manifest (`*.toml`).
///
/// # Errors
/// A path that is neither, an unreadable manifest, a folder with no recognised maps, or two
/// files for the same map.
pub fn discover(input: &Path, options: &LoadOptions) -> Result<Vec<MapSpec>> {
    let meta = std::fs::metadata(input)
        .with_context(|| format!("cannot read material {}", input.display()))?;
    if meta.is_dir() {
        discover_folder(input, options)
    } else if input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
    {
        read_manifest(input, options)
    } else {
        bail!(
            "{} is neither a material folder nor a .toml manifest",
            input.display()
        )
    }
}

const IMAGE_EXTENSIONS: [&str; 5] = ["png", "jpg", "jpeg", "tga", "exr"];

fn discover_folder(dir: &Path, options: &LoadOptions) -> Result<Vec<MapSpec>> {
    let mut found: BTreeMap<MapKind, (PathBuf, bool)> = BTreeMap::new();
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for path in entries {
        let Some(ext) = path.extension().and_then(|e| e.to_str()) else {
            continue;
        };
        if !IMAGE_EXTENSIONS.contains(&ext.to_ascii_lowercase().as_str()) || !path.is_file() {
            continue;
        }
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_ascii_lowercase();
        // The map name is the last token (`Set_normal`), or the last two (`Set_normal_gl`).
        let tokens: Vec<&str> = stem.split(['_', '-', ' ', '.']).collect();
        let last = tokens.last().copied().unwrap_or_default();
        let last_two = if tokens.len() >= 2 {
            format!("{}_{}", tokens[tokens.len() - 2], last)
        } else {
            String::new()
        };
        let (kind, word) = match MapKind::from_word(&last_two) {
            Some(k) => (k, last_two.as_str()),
            None => match MapKind::from_word(last) {
                Some(k) => (k, last),
                None => continue, // previews, readme images...: not a map
            },
        };
        let dx = word.contains("dx");
        let gl = word.contains("gl");
        if let Some((other, other_dx)) = found.get(&kind) {
            // ambientCG-style folders ship both conventions: prefer OpenGL, ignore DirectX.
            if kind == MapKind::Normal && (gl && *other_dx) {
                found.insert(kind, (path.clone(), false));
                continue;
            }
            if kind == MapKind::Normal && (dx && !*other_dx) {
                continue;
            }
            bail!(
                "two files for the {} map in {}: {} and {}; keep one or list them in a manifest",
                kind.name(),
                dir.display(),
                other.display(),
                path.display()
            );
        }
        found.insert(kind, (path, dx));
    }
    ensure!(
        !found.is_empty(),
        "no material maps found in {} (expected files named <Set>_<map>.<png|jpg|tga|exr> with \
         map one of color, normal, roughness, ao, height, metalness, opacity, ...)",
        dir.display()
    );
    Ok(found
        .into_iter()
        .map(|(kind, (path, dx))| MapSpec {
            path,
            kind,
            channels: kind.default_channels(),
            color_space: kind.default_color_space(),
            inverted: y_down_mask(kind == MapKind::Normal && (dx || options.normal_y_down)),
        })
        .collect())
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    #[serde(default)]
    normal_y_down: Option<bool>,
    #[serde(rename = "map")]
    maps: Vec<ManifestMap>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestMap {
    file: PathBuf,
    semantic: String,
    channels: Option<usize>,
    color_space: Option<String>,
    normal_y_down: Option<bool>,
}

fn read_manifest(path: &Path, options: &LoadOptions) -> Result<Vec<MapSpec>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read manifest {}", path.display()))?;
    let manifest: Manifest =
        toml::from_str(&text).with_context(|| format!("invalid manifest {}", path.display()))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut specs: Vec<MapSpec> = Vec::new();
    for (i, m) in manifest.maps.iter().enumerate() {
        let kind = MapKind::from_word(&m.semantic.to_ascii_lowercase()).with_context(|| {
            format!(
                "{}: map {i} ({}): unknown semantic {:?}",
                path.display(),
                m.file.display(),
                m.semantic
            )
        })?;
        let channels = m.channels.unwrap_or(kind.default_channels());
        ensure!(
            (1..=4).contains(&channels),
            "{}: map {i} ({}): channels must be 1..=4, not {channels}",
            path.display(),
            m.file.display()
        );
        let color_space = match m.color_space.as_deref().map(str::to_ascii_lowercase) {
            None => kind.default_color_space(),
            Some(s) if s == "srgb" => ColorSpace::Srgb,
            Some(s) if s == "linear" => ColorSpace::Linear,
            Some(s) => bail!(
                "{}: map {i} ({}): colour space must be \"srgb\" or \"linear\", not {s:?}",
                path.display(),
                m.file.display()
            ),
        };
        if let Some(other) = specs.iter().find(|s| s.kind == kind) {
            bail!(
                "{}: two maps with semantic {}: {} and {}",
                path.display(),
                kind.name(),
                other.path.display(),
                m.file.display()
            );
        }
        let y_down = m
            .normal_y_down
            .or(manifest.normal_y_down)
            .unwrap_or(options.normal_y_down);
        specs.push(MapSpec {
            path: base.join(&m.file),
            kind,
            channels,
            color_space,
            inverted: y_down_mask(kind == MapKind::Normal && y_down),
        });
    }
    ensure!(
        !specs.is_empty(),
        "{}: the manifest lists no maps",
        path.display()
    );
    Ok(specs)
}

fn y_down_mask(y_down: bool) -> u8 {
    if y_down { 0b010 } else { 0 }
}
