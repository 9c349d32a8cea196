//! Loading a material's texture set: a folder of `<Set>_<map>.<ext>` files or a TOML
//! manifest, into stored values in `[0, 1]` and their 2x2 box-filtered mip chain.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail, ensure};
use ntc_format::{ColorSpace, Derivation, SampleFormat, Semantic, SourceMap};

/// What a map of a material is, as recognised from its file name or declared in a manifest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MapKind {
    /// Base colour, 3 sRGB channels.
    Color,
    /// Tangent-space normal, 3 linear channels.
    Normal,
    /// Roughness, 1 channel.
    Roughness,
    /// Ambient occlusion, 1 channel.
    Ao,
    /// Height / displacement, 1 channel.
    Height,
    /// Metalness, 1 channel.
    Metalness,
    /// Opacity, 1 channel.
    Opacity,
    /// Emissive colour, 3 sRGB channels.
    Emissive,
    /// Specular level, 1 channel.
    Specular,
    /// A mask, 1 channel.
    Mask,
    /// Glossiness (kept as-is, not converted to roughness), 1 channel.
    Gloss,
}

impl MapKind {
    /// All kinds, in the order channels are laid out.
    pub const ALL: [MapKind; 11] = [
        MapKind::Color,
        MapKind::Normal,
        MapKind::Roughness,
        MapKind::Ao,
        MapKind::Height,
        MapKind::Metalness,
        MapKind::Opacity,
        MapKind::Emissive,
        MapKind::Specular,
        MapKind::Mask,
        MapKind::Gloss,
    ];

    /// The kind a lowercase file-name token or manifest word stands for.
    pub fn from_word(word: &str) -> Option<MapKind> {
        Some(match word {
            "color" | "colour" | "albedo" | "basecolor" | "base_color" | "diffuse" | "diff"
            | "col" => MapKind::Color,
            "normal" | "normalgl" | "normal_gl" | "normaldx" | "normal_dx" | "nrm" | "nor"
            | "norm" => MapKind::Normal,
            "roughness" | "rough" | "rgh" => MapKind::Roughness,
            "ao" | "occlusion" | "ambientocclusion" | "ambient_occlusion" => MapKind::Ao,
            "height" | "displacement" | "disp" | "bump" => MapKind::Height,
            "metalness" | "metallic" | "metal" => MapKind::Metalness,
            "opacity" | "alpha" | "transparency" => MapKind::Opacity,
            "emissive" | "emission" | "emit" => MapKind::Emissive,
            "specular" | "spec" => MapKind::Specular,
            "mask" => MapKind::Mask,
            "gloss" | "glossiness" => MapKind::Gloss,
            _ => return None,
        })
    }

    /// Short lowercase name used in channel names (`color.r`, `roughness`).
    pub fn name(self) -> &'static str {
        match self {
            MapKind::Color => "color",
            MapKind::Normal => "normal",
            MapKind::Roughness => "roughness",
            MapKind::Ao => "ao",
            MapKind::Height => "height",
            MapKind::Metalness => "metalness",
            MapKind::Opacity => "opacity",
            MapKind::Emissive => "emissive",
            MapKind::Specular => "specular",
            MapKind::Mask => "mask",
            MapKind::Gloss => "gloss",
        }
    }

    /// The semantic written to the file.
    pub fn semantic(self) -> Semantic {
        match self {
            MapKind::Color => Semantic::Albedo,
            MapKind::Normal => Semantic::Normal,
            MapKind::Roughness => Semantic::Roughness,
            MapKind::Ao => Semantic::Ao,
            MapKind::Height => Semantic::Height,
            MapKind::Metalness => Semantic::Metalness,
            MapKind::Opacity => Semantic::Opacity,
            MapKind::Emissive => Semantic::Emissive,
            MapKind::Specular => Semantic::Specular,
            MapKind::Mask => Semantic::Mask,
            MapKind::Gloss => Semantic::Other,
        }
    }

    /// Channels the map contributes by default: a property of its meaning, not of the file.
    pub fn default_channels(self) -> usize {
        match self {
            MapKind::Color | MapKind::Normal | MapKind::Emissive => 3,
            _ => 1,
        }
    }

    /// Only colour maps are sRGB-encoded; everything else is linear data.
    pub fn default_color_space(self) -> ColorSpace {
        match self {
            MapKind::Color | MapKind::Emissive => ColorSpace::Srgb,
            _ => ColorSpace::Linear,
        }
    }
}

/// Options of the loader that the user sets.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Normal maps are DirectX convention (green = -Y): flip them to the OpenGL convention
    /// stored in the file (the file records the flip so `decompress` restores it).
    pub normal_y_down: bool,
    /// Resample maps of other sizes to the largest one instead of failing.
    pub resize: bool,
    /// Downsample the set (Lanczos 3, aspect kept) so that its longer side is at most this.
    pub max_size: Option<u32>,
    /// Whether a normal map's z is a network channel or derived from its x and y.
    pub normal_z: NormalZ,
}

/// Whether the z of a three-component normal map is trained as a channel or derived from x
/// and y by the decoder (`sqrt(1 - x^2 - y^2)`, format 1.2). Either way z stays a channel of
/// the texture set: BPPC counts it and `eval` scores it.
///
/// Stored is the default because it scores higher: at equal training time, deriving z lost
/// 0.01-0.6 dB on every shared set tried, even with normals made unit length, since the
/// box-filtered mips that `eval` scores hold shorter normals whose z a unit vector misses
/// (`docs/TRAINING.md`, "Derived normal z").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum NormalZ {
    /// A network channel, trained like any other.
    #[default]
    Stored,
    /// Derived by the decoder from the decoded x and y, as engines do with two-channel
    /// (BC5) normal maps; the network has one output fewer (an error for a set without a
    /// three-component normal map).
    Derived,
}

/// The PSNR of z derived from x and y against z itself, for channels `x`, `y`, `z` of
/// `data` (stored values `n * 0.5 + 0.5`), pooled over the mips `eval` scores: what a
/// derived z costs at best (with x and y exact), that is how far from unit length the
/// set's normals and their mips are.
pub fn derived_z_psnr(data: &TextureSetData, x: usize, y: usize, z: usize) -> f64 {
    let c = data.channel_count();
    let d = Derivation::NormalZ {
        x: x as u8,
        y: y as u8,
    };
    let (mut sum, mut n) = (0.0f64, 0u64);
    for (m, mip) in data.mips.iter().enumerate() {
        if !crate::eval::counts_for_psnr(m, mip) {
            continue;
        }
        for t in mip.data.chunks_exact(c) {
            let v = (d.value(t) * 0.5 + 0.5).clamp(0.0, 1.0);
            sum += f64::from(v - t[z]).powi(2);
            n += 1;
        }
    }
    crate::eval::psnr(sum / n.max(1) as f64)
}

/// With [`NormalZ::Derived`], marks the z of each three-component normal map of `specs` as
/// derived and moves it after the other channels (derived channels come last in the
/// format).
fn derive_normal_z(data: &mut TextureSetData, specs: &[MapSpec], mode: NormalZ) -> Result<()> {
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

/// One map to load: where it is and how to read it.
#[derive(Clone, Debug, PartialEq)]
pub struct MapSpec {
    /// The image file.
    pub path: PathBuf,
    /// What it is.
    pub kind: MapKind,
    /// Channels to take from it (1..=4).
    pub channels: usize,
    /// Colour space of its values.
    pub color_space: ColorSpace,
    /// Bit `c` set: the file stores `1 - v` for component `c` (bit 1 for a DirectX normal
    /// map, whose green is flipped to the OpenGL convention on load).
    pub inverted: u8,
}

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
    /// normal's z from x and y: [`NormalZ`]); derived channels come last, and the network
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
fn select_channels(mips: &[Mip], stride: usize, columns: &[usize]) -> Vec<Mip> {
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

/// Image decoding limits: generous for real textures, bounded for hostile files.
fn image_limits() -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(ntc_format::MAX_DIMENSION);
    limits.max_image_height = Some(ntc_format::MAX_DIMENSION);
    // Under the fuzzer, small enough that the f32 copy fits libFuzzer's memory limit.
    limits.max_alloc = Some(if cfg!(fuzzing) { 4 << 20 } else { 4 << 30 });
    limits
}

struct Decoded {
    width: u32,
    height: u32,
    /// RGBA f32 in [0, 1], row-major.
    rgba: Vec<f32>,
    sample_format: SampleFormat,
}

fn decode_image(path: &Path) -> Result<Decoded> {
    let mut reader = image::ImageReader::open(path)
        .with_context(|| format!("cannot open {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read {}", path.display()))?;
    reader.limits(image_limits());
    let img = reader
        .decode()
        .with_context(|| format!("cannot decode image {}", path.display()))?;
    let color = img.color();
    let sample_format = match color.bytes_per_pixel() / color.channel_count() {
        1 => SampleFormat::U8,
        2 => SampleFormat::U16,
        _ => SampleFormat::F32,
    };
    let (width, height) = (img.width(), img.height());
    let rgba = img.into_rgba32f().into_raw();
    Ok(Decoded {
        width,
        height,
        rgba,
        sample_format,
    })
}

/// Loads the maps into a texture set with its full mip chain.
///
/// # Errors
/// Unreadable or undecodable images, maps of different sizes (unless `options.resize`), or
/// more than 16 channels in all.
pub fn load(specs: &[MapSpec], options: &LoadOptions) -> Result<TextureSetData> {
    let mut decoded = Vec::with_capacity(specs.len());
    for spec in specs {
        decoded.push(decode_image(&spec.path)?);
    }
    let (mut width, mut height) = decoded
        .iter()
        .map(|d| (d.width, d.height))
        .max_by_key(|&(w, h)| u64::from(w) * u64::from(h))
        .context("no maps to load")?;
    let mut downsample = false;
    if let Some(max) = options.max_size {
        ensure!(max >= 1, "the maximum size must be at least 1");
        let longest = width.max(height);
        if longest > max {
            let scale =
                |v: u32| ((u64::from(v) * u64::from(max)) / u64::from(longest)).max(1) as u32;
            (width, height) = (scale(width), scale(height));
            downsample = true;
        }
    }
    let sizes: Vec<String> = specs
        .iter()
        .zip(&decoded)
        .map(|(s, d)| format!("{} is {}x{}", s.path.display(), d.width, d.height))
        .collect();
    for (spec, d) in specs.iter().zip(decoded.iter_mut()) {
        if (d.width, d.height) == (width, height) {
            continue;
        }
        if !options.resize && !downsample {
            bail!(
                "the maps have different sizes ({}); pass --resize to resample them to {width}x{height}",
                sizes.join(", ")
            );
        }
        let buffer = image::Rgba32FImage::from_raw(d.width, d.height, std::mem::take(&mut d.rgba))
            .with_context(|| format!("bad image buffer for {}", spec.path.display()))?;
        let resized = image::imageops::resize(
            &buffer,
            width,
            height,
            image::imageops::FilterType::Lanczos3,
        );
        // Lanczos rings: keep values in the stored range.
        d.rgba = resized
            .into_raw()
            .into_iter()
            .map(|v| v.clamp(0.0, 1.0))
            .collect();
        d.width = width;
        d.height = height;
    }
    let channel_count: usize = specs.iter().map(|s| s.channels).sum();
    ensure!(
        channel_count <= ntc_format::MAX_CHANNELS,
        "the maps have {channel_count} channels in all, at most {} fit one material",
        ntc_format::MAX_CHANNELS
    );

    let mut channels = Vec::new();
    let mut sources = Vec::new();
    for (s, (spec, d)) in specs.iter().zip(&decoded).enumerate() {
        let file_name = spec
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // The decompressed file gets the components the map means (a grey map stored as
        // RGBA comes back grey), keeping the source's sample format.
        sources.push(SourceMap {
            name: file_name,
            components: spec.channels as u8,
            sample_format: d.sample_format,
            inverted: spec.inverted,
        });
        for c in 0..spec.channels {
            let name = if spec.channels == 1 {
                spec.kind.name().to_string()
            } else {
                let suffix = match spec.kind {
                    MapKind::Normal => ["x", "y", "z", "w"][c],
                    _ => ["r", "g", "b", "a"][c],
                };
                format!("{}.{suffix}", spec.kind.name())
            };
            channels.push(ChannelInfo {
                name,
                semantic: spec.kind.semantic(),
                color_space: spec.color_space,
                source: s,
                component: c as u8,
                derived: None,
            });
        }
    }

    let texels = width as usize * height as usize;
    let mut data = vec![0.0f32; texels * channel_count];
    let mut offset = 0;
    for (spec, d) in specs.iter().zip(&decoded) {
        for (t, texel) in data.chunks_exact_mut(channel_count).enumerate() {
            let px = &d.rgba[t * 4..t * 4 + 4];
            for c in 0..spec.channels {
                // A float file may hold NaN: stored as 0, as a decoder stores a NaN output.
                let mut v = if px[c].is_nan() {
                    0.0
                } else {
                    px[c].clamp(0.0, 1.0)
                };
                if spec.inverted >> c & 1 == 1 {
                    v = 1.0 - v;
                }
                texel[offset + c] = v;
            }
        }
        offset += spec.channels;
    }
    let mips = mip_chain(
        Mip {
            width,
            height,
            data,
        },
        channel_count,
    );
    let mut set = TextureSetData {
        width,
        height,
        channels,
        sources,
        mips,
    };
    derive_normal_z(&mut set, specs, options.normal_z)?;
    Ok(set)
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
