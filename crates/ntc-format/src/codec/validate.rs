//! Every rule of `docs/FORMAT.md` on field values, each written once.
//!
//! [`validate`] checks a whole [`Material`]: the reader runs it on what it parsed, the writer
//! before writing, the reference decoder on materials built in memory. The per-field checks
//! below it (`check_*`) are also called by the reader while it parses, on each count and
//! size as soon as it is read: those values bound what the reader allocates, so a hostile
//! file must be refused before it gets that far, and with the same error.
//!
//! Rules about the bytes themselves (magic, checksums, reserved bytes, codes the in-memory
//! types cannot represent, padding, lengths against the data) are the reader's alone.

use super::{
    MAX_CHANNELS, MAX_GRID_CHANNELS, MAX_LAYER_WIDTH, MAX_LAYERS, MAX_LEVELS, MAX_NAME_LEN,
    MAX_SOURCES, input_len,
};
use crate::error::{Error, Result};
use crate::limits::Limits;
use crate::model::*;

/// Checks every rule of `docs/FORMAT.md` that spans fields; shared by reader and writer.
///
/// # Errors
/// The first rule broken.
pub fn validate(m: &Material, limits: &Limits) -> Result<()> {
    let t = &m.texture_set;
    validate_texture_set(t, limits)?;
    validate_latents(&m.latents, t.mip_count, limits)?;
    let levels = &m.latents.levels;
    validate_network(
        &m.network,
        input_len(levels[0].g0.channels, levels[0].g1.channels),
        t.network_channels(),
    )?;
    validate_metadata(&m.metadata)
}

fn validate_texture_set(t: &TextureSet, limits: &Limits) -> Result<()> {
    check_texture_size(t.width, t.height, limits)?;
    let full = full_mip_count(t.width, t.height);
    if !(1..=full).contains(&t.mip_count) {
        return Err(Error::invalid(
            "mip count",
            t.mip_count,
            format!("1..={full} for {}x{}", t.width, t.height),
        ));
    }
    check_channel_count(t.channels.len())?;
    check_source_count(t.sources.len())?;
    for (i, s) in t.sources.iter().enumerate() {
        check_name_len(&format!("name of source {i}"), s.name.len())?;
        check_source_name(i, &s.name)?;
        if t.sources[..i].iter().any(|o| o.name == s.name) {
            return Err(Error::BadName {
                field: format!("name of source {i}"),
                name: s.name.clone(),
                rule: "two source maps have this name",
            });
        }
        if !(1..=4).contains(&s.components) {
            return Err(Error::invalid(
                format!("components of source {i} ({})", s.name),
                s.components,
                "1..=4",
            ));
        }
        if s.inverted >> s.components != 0 {
            return Err(Error::invalid(
                format!("inverted mask of source {i} ({})", s.name),
                s.inverted,
                format!("bits below {}", s.components),
            ));
        }
    }
    validate_derived(t)?;
    let mut used = [[false; 4]; MAX_SOURCES];
    for (i, ch) in t.channels.iter().enumerate() {
        check_name_len(&format!("name of channel {i}"), ch.name.len())?;
        for (what, v) in [("scale", ch.mapping.scale), ("offset", ch.mapping.offset)] {
            if !v.is_finite() {
                return Err(Error::NonFinite {
                    field: format!("{what} of channel {i} ({})", ch.name),
                    value: v,
                });
            }
        }
        if let Some(s) = ch.source {
            let src = t.sources.get(usize::from(s)).ok_or_else(|| {
                Error::invalid(
                    format!("source of channel {i} ({})", ch.name),
                    s,
                    format!("an index below {} or 255 (none)", t.sources.len()),
                )
            })?;
            if ch.component >= src.components {
                return Err(Error::invalid(
                    format!("component of channel {i} ({})", ch.name),
                    ch.component,
                    format!("below {} (components of {})", src.components, src.name),
                ));
            }
            let slot = &mut used[usize::from(s)][usize::from(ch.component)];
            if *slot {
                return Err(Error::Inconsistent(format!(
                    "two channels map to component {} of source {}",
                    ch.component, src.name
                )));
            }
            *slot = true;
        } else if ch.component != 0 {
            return Err(Error::invalid(
                format!(
                    "component of channel {i} ({}), which has no source",
                    ch.name
                ),
                ch.component,
                "0",
            ));
        }
    }
    Ok(())
}

/// Derived channels (1.2): after every network channel, at least one network channel, and
/// each reading two distinct network channels.
fn validate_derived(t: &TextureSet) -> Result<()> {
    let n = t.network_channels();
    if n == 0 {
        return Err(Error::Inconsistent(
            "every channel is derived: at least one must be a network output".into(),
        ));
    }
    for (i, ch) in t.channels.iter().enumerate() {
        match ch.derived {
            None if i >= n => {
                return Err(Error::Inconsistent(format!(
                    "channel {i} ({}) is a network output after a derived channel: derived channels come last",
                    ch.name
                )));
            }
            None => {}
            Some(d) => {
                let [x, y] = d.inputs();
                for (what, v) in [("x", x), ("y", y)] {
                    if usize::from(v) >= n {
                        return Err(Error::invalid(
                            format!("derivation input {what} of channel {i} ({})", ch.name),
                            v,
                            format!("a network channel, below {n}"),
                        ));
                    }
                }
                if x == y {
                    return Err(Error::Inconsistent(format!(
                        "channel {i} ({}) derives from channel {x} twice: x and y must differ",
                        ch.name
                    )));
                }
            }
        }
    }
    Ok(())
}

fn validate_latents(latents: &Latents, mip_count: u32, limits: &Limits) -> Result<()> {
    let levels = &latents.levels;
    check_level_count(levels.len())?;
    let mut next_mip = 0;
    for (j, level) in levels.iter().enumerate() {
        if level.first_mip != next_mip || level.last_mip < level.first_mip {
            return Err(Error::Inconsistent(format!(
                "feature level {j} predicts mips {}..={}, expected a range starting at mip {next_mip}",
                level.first_mip, level.last_mip
            )));
        }
        next_mip = level.last_mip + 1;
        for (k, g) in [(0, &level.g0), (1, &level.g1)] {
            let name = format!("level {j} grid G{k}");
            check_grid_shape(&name, g.width, g.height, g.channels, g.bits, limits)?;
            if g.codes.len() as u64 != g.len() {
                return Err(Error::Inconsistent(format!(
                    "{name} is {}x{}x{} but holds {} codes",
                    g.width,
                    g.height,
                    g.channels,
                    g.codes.len()
                )));
            }
            if let Some(bad) = g.codes.iter().find(|&&c| u32::from(c) >> g.bits != 0) {
                return Err(Error::invalid(
                    format!("code in {name}"),
                    *bad,
                    format!("below 2^{}", g.bits),
                ));
            }
            let first = &levels[0];
            let same = if k == 0 { &first.g0 } else { &first.g1 };
            if g.channels != same.channels {
                return Err(Error::Inconsistent(format!(
                    "{name} has {} channels, level 0 has {}: all levels feed one network",
                    g.channels, same.channels
                )));
            }
        }
    }
    if next_mip != mip_count {
        return Err(Error::Inconsistent(format!(
            "the feature levels cover mips 0..{next_mip}, the texture set has {mip_count} mips"
        )));
    }
    Ok(())
}

/// `inputs`: the length of the network input vector; `channels`: of the texture set.
fn validate_network(n: &Network, inputs: u32, channels: usize) -> Result<()> {
    let layers = &n.layers;
    check_layer_count(layers.len())?;
    let mut expected_inputs = inputs;
    for (i, l) in layers.iter().enumerate() {
        if l.inputs != expected_inputs {
            return Err(Error::Inconsistent(format!(
                "layer {i} takes {} inputs, expected {expected_inputs}",
                l.inputs
            )));
        }
        check_layer_width(i, "outputs", l.outputs)?;
        if l.weights.len() as u64 != u64::from(l.inputs) * u64::from(l.outputs)
            || l.biases.len() as u64 != u64::from(l.outputs)
        {
            return Err(Error::Inconsistent(format!(
                "layer {i} is {}x{} but holds {} weights and {} biases",
                l.outputs,
                l.inputs,
                l.weights.len(),
                l.biases.len()
            )));
        }
        validate_layer_values(n.precision, i, l)?;
        validate_int8_scales(n.precision, i, l)?;
        expected_inputs = l.outputs;
    }
    if expected_inputs as usize != channels {
        return Err(Error::Inconsistent(format!(
            "the network has {expected_inputs} outputs, the texture set {channels} network (not derived) channels"
        )));
    }
    Ok(())
}

/// Layer `i`'s weights and biases: each one a value `precision` stores (an int8 layer's
/// integer weights in -127..=127, every other value finite within the precision's range).
fn validate_layer_values(precision: WeightPrecision, i: usize, l: &Layer) -> Result<()> {
    // The largest magnitude the precision stores as a finite value: the writer relies on
    // this check to store every weight finite.
    let max = match precision {
        WeightPrecision::F16 => f32::from(half::f16::MAX),
        _ => f32::MAX,
    };
    // An int8 layer's integer weights; its float inputs' weights are f32 like a float
    // layer's.
    let float_inputs = l.int8.as_ref().map_or(0, |q| q.float_inputs) as usize;
    let n_int = (l.inputs as usize).saturating_sub(float_inputs);
    let weight_ok = |j: usize, w: f32| match precision {
        WeightPrecision::Int8 if j % (l.inputs.max(1) as usize) < n_int => {
            w.abs() <= crate::INT8_MAX as f32 && w == w.trunc()
        }
        _ => !w.is_nan() && w.abs() <= max,
    };
    if let Some((j, &v)) = l
        .weights
        .iter()
        .enumerate()
        .find(|(j, w)| !weight_ok(*j, **w))
    {
        let field = format!("layer {i} weight {j} at {precision:?} precision");
        let integer = j % (l.inputs.max(1) as usize) < n_int;
        return Err(match precision {
            WeightPrecision::Int8 if !integer => Error::NonFinite { field, value: v },
            WeightPrecision::Int8 if v.is_finite() && v == v.trunc() => {
                Error::invalid(field, v as i64, "an integer in -127..=127")
            }
            WeightPrecision::Int8 => {
                Error::Inconsistent(format!("{field} is {v}: not an integer in -127..=127"))
            }
            _ => Error::NonFinite { field, value: v },
        });
    }
    if let Some((j, &v)) = l
        .biases
        .iter()
        .enumerate()
        .find(|(_, v)| v.is_nan() || v.abs() > max)
    {
        return Err(Error::NonFinite {
            field: format!("layer {i} bias {j} at {precision:?} precision"),
            value: v,
        });
    }
    Ok(())
}

/// Layer `i`'s int8 scales: present exactly when the network is int8, and each in range.
fn validate_int8_scales(precision: WeightPrecision, i: usize, l: &Layer) -> Result<()> {
    match (precision, &l.int8) {
        (WeightPrecision::Int8, Some(q)) => {
            if !(q.input_scale.is_finite() && q.input_scale > 0.0) {
                return Err(Error::Inconsistent(format!(
                    "layer {i} input scale is {}: it must be finite and positive",
                    q.input_scale
                )));
            }
            if !(-crate::INT8_MAX..=crate::INT8_MAX).contains(&q.input_offset) {
                return Err(Error::invalid(
                    format!("layer {i} input offset"),
                    q.input_offset,
                    "-127..=127",
                ));
            }
            if q.float_inputs > l.inputs {
                return Err(Error::invalid(
                    format!("float inputs of layer {i}"),
                    q.float_inputs,
                    format!("0..={} (the layer's inputs)", l.inputs),
                ));
            }
            if l.inputs - q.float_inputs > crate::INT8_MAX_INPUTS {
                return Err(Error::invalid(
                    format!("integer inputs of int8 layer {i}"),
                    l.inputs - q.float_inputs,
                    format!("0..={}", crate::INT8_MAX_INPUTS),
                ));
            }
            if q.row_scales.len() != l.outputs as usize {
                return Err(Error::Inconsistent(format!(
                    "layer {i} has {} outputs but {} row scales",
                    l.outputs,
                    q.row_scales.len()
                )));
            }
            if let Some((j, &v)) = q
                .row_scales
                .iter()
                .enumerate()
                .find(|(_, v)| !v.is_finite())
            {
                return Err(Error::NonFinite {
                    field: format!("layer {i} row scale {j}"),
                    value: v,
                });
            }
        }
        (WeightPrecision::Int8, None) => {
            return Err(Error::Inconsistent(format!(
                "layer {i} of an int8 network has no int8 scales"
            )));
        }
        (_, Some(_)) => {
            return Err(Error::Inconsistent(format!(
                "layer {i} has int8 scales but the network's precision is {precision:?}"
            )));
        }
        (_, None) => {}
    }
    Ok(())
}

fn validate_metadata(entries: &[(String, String)]) -> Result<()> {
    for (i, (k, v)) in entries.iter().enumerate() {
        check_name_len(&format!("metadata key {i}"), k.len())?;
        check_name_len(&format!("metadata value {i}"), v.len())?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Per-field checks, also run by the reader as it parses

/// A width or height (of the texture set or of a grid): `1..=` the smaller of
/// `limits.max_dimension` and [`crate::MAX_DIMENSION`].
fn check_dimension(field: &str, value: u32, limits: &Limits) -> Result<()> {
    let max = limits.max_dimension.min(crate::MAX_DIMENSION);
    if value == 0 {
        return Err(Error::invalid(field, value, format!("1..={max}")));
    }
    if value > max {
        return Err(Error::LimitExceeded {
            what: field.into(),
            requested: value.into(),
            limit: max.into(),
        });
    }
    Ok(())
}

/// The texture set's width, then its height.
pub(super) fn check_texture_size(width: u32, height: u32, limits: &Limits) -> Result<()> {
    check_dimension("texture set width", width, limits)?;
    check_dimension("texture set height", height, limits)
}

/// The number of channels of a texture set: `1..=MAX_CHANNELS`.
pub(super) fn check_channel_count(count: usize) -> Result<()> {
    if !(1..=MAX_CHANNELS).contains(&count) {
        return Err(Error::invalid(
            "channel count",
            count,
            format!("1..={MAX_CHANNELS}"),
        ));
    }
    Ok(())
}

/// The number of source maps of a texture set: `0..=MAX_SOURCES`.
pub(super) fn check_source_count(count: usize) -> Result<()> {
    if count > MAX_SOURCES {
        return Err(Error::invalid(
            "source count",
            count,
            format!("0..={MAX_SOURCES}"),
        ));
    }
    Ok(())
}

/// The byte length of a string field (a name, a metadata key or value).
pub(super) fn check_name_len(field: &str, len: usize) -> Result<()> {
    if len > MAX_NAME_LEN {
        return Err(Error::invalid(
            format!("length of {field}"),
            len,
            format!("at most {MAX_NAME_LEN} bytes"),
        ));
    }
    Ok(())
}

/// A source map's name is a plain file name, so that a decompressor can write it into a
/// folder as it stands: not empty, not `.` or `..`, no `/`, `\` or control character.
fn check_source_name(index: usize, name: &str) -> Result<()> {
    let rule = if name.is_empty() {
        "a source name must not be empty"
    } else if name == "." || name == ".." {
        "a source name must not be . or .."
    } else if name.contains(['/', '\\']) {
        "a source name is a file name, not a path (no / or \\)"
    } else if name.chars().any(char::is_control) {
        "a source name must not contain control characters"
    } else {
        return Ok(());
    };
    Err(Error::BadName {
        field: format!("name of source {index}"),
        name: name.to_string(),
        rule,
    })
}

/// The number of feature levels: `1..=MAX_LEVELS`.
pub(super) fn check_level_count(count: usize) -> Result<()> {
    if !(1..=MAX_LEVELS).contains(&count) {
        return Err(Error::invalid(
            "level count",
            count,
            format!("1..={MAX_LEVELS}"),
        ));
    }
    Ok(())
}

/// One grid's descriptor, `name` being e.g. `level 0 grid G1`: its width and height, its
/// channels (`1..=MAX_GRID_CHANNELS`) and its bit depth (1, 2, 4 or 8).
pub(super) fn check_grid_shape(
    name: &str,
    width: u32,
    height: u32,
    channels: u32,
    bits: u8,
    limits: &Limits,
) -> Result<()> {
    check_dimension(&format!("{name} width"), width, limits)?;
    check_dimension(&format!("{name} height"), height, limits)?;
    if !(1..=MAX_GRID_CHANNELS).contains(&channels) {
        return Err(Error::invalid(
            format!("{name} channels"),
            channels,
            format!("1..={MAX_GRID_CHANNELS}"),
        ));
    }
    if ![1, 2, 4, 8].contains(&bits) {
        return Err(Error::Unsupported {
            feature: "latent bit depth (1, 2, 4 or 8 are defined)",
            value: bits.into(),
        });
    }
    Ok(())
}

/// The number of layers: `1..=MAX_LAYERS`.
pub(super) fn check_layer_count(count: usize) -> Result<()> {
    if !(1..=MAX_LAYERS).contains(&count) {
        return Err(Error::invalid(
            "layer count",
            count,
            format!("1..={MAX_LAYERS}"),
        ));
    }
    Ok(())
}

/// The inputs or outputs (`what`) of layer `layer`: `1..=MAX_LAYER_WIDTH`.
pub(super) fn check_layer_width(layer: usize, what: &str, value: u32) -> Result<()> {
    if !(1..=MAX_LAYER_WIDTH).contains(&value) {
        return Err(Error::invalid(
            format!("layer {layer} {what}"),
            value,
            format!("1..={MAX_LAYER_WIDTH}"),
        ));
    }
    Ok(())
}
