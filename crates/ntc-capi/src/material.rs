//! The material handle: open, describe, decode on the CPU, free.

use std::ffi::c_char;

use ntc_format::{Limits, Material, ReferenceDecoder};

use crate::error::{Failure, NtcStatus, guard, non_null};

/// An open `.ntc` material (opaque). Made by `ntc_material_open`, freed by
/// `ntc_material_free`.
#[derive(Debug)]
pub struct NtcMaterial {
    pub(crate) material: Material,
    pub(crate) limits: Limits,
    /// Size of the bytes it was opened from.
    pub(crate) file_bytes: u64,
    /// What `ntc_material_upload` last laid out (its pointers point here).
    pub(crate) upload: Option<ntc_wgpu::UploadData>,
    /// What `ntc_material_shader` last wrote (its pointer points here).
    pub(crate) shader: Vec<u8>,
}

/// Bounds on what an untrusted file may make the library allocate (`ntc_format::Limits`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct NtcLimits {
    /// Bytes one material may allocate when read, and one decode call for its output.
    pub max_alloc: u64,
    /// Largest width or height of the texture set and of each grid (at most 32768).
    pub max_dimension: u32,
    /// Largest file accepted, in bytes.
    pub max_file_size: u64,
}

/// What a material is: sizes, channels, network.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct NtcInfo {
    /// Mip 0's width in texels.
    pub width: u32,
    /// Mip 0's height in texels.
    pub height: u32,
    /// Mips in the chain (each half the last, rounded down, at least 1).
    pub mip_count: u32,
    /// Channels a decoded texel holds (`ntc_material_channel` describes each).
    pub channel_count: u32,
    /// 0: wrap (repeat), 1: clamp to edge.
    pub addressing: u32,
    /// Feature levels (latent grid pairs).
    pub feature_levels: u32,
    /// Latent channels of the fine (G0) and coarse (G1) grids.
    pub g0_channels: u32,
    /// See `g0_channels`.
    pub g1_channels: u32,
    /// Inputs of the network's first layer.
    pub network_inputs: u32,
    /// Layers of the network (hidden and output).
    pub layer_count: u32,
    /// Outputs of each layer (`layer_count` of them; zero past it).
    pub layer_outputs: [u32; 8],
    /// The stored weights' precision (an `NtcPrecision`): `F16`, `F32` or `INT8`.
    pub weight_precision: u32,
    /// 1 if the GPU decode library runs this network (`ntc_material_upload` and
    /// `ntc_material_shader` succeed), 0 if only the CPU decodes it.
    pub gpu_decodable: u32,
    /// Size of the file's bytes.
    pub file_bytes: u64,
}

/// One channel of a decoded texel.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct NtcChannelInfo {
    /// What it means (`ntc_semantic_name` names the code): 0 albedo, 1 normal, 2 roughness,
    /// 3 ao, 4 height, 5 metalness, 6 opacity, 7 emissive, 8 specular, 9 mask, 10 other.
    pub semantic: u32,
    /// 0 linear, 1 sRGB-encoded (decoded values are stored values: not linearised).
    pub color_space: u32,
    /// Index of the source map it came from, or -1 if none is recorded.
    pub source: i32,
    /// Component of that source map (0 R, 1 G, 2 B, 3 A).
    pub component: u32,
    /// 0 for a network output, else the derivation's code (1: a unit normal's z from the
    /// two channels `derived_inputs` names).
    pub derived: u32,
    /// The input channels of a derived channel (zero otherwise).
    pub derived_inputs: [u32; 2],
    /// The channel's name, NUL-terminated UTF-8, cut to 63 bytes at a character boundary.
    pub name: [c_char; 64],
}

/// The library's version, e.g. "0.1.0". Never null.
#[unsafe(no_mangle)]
pub extern "C" fn ntc_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// The default limits: 1 GiB allocations and files, 32768 texels a side.
#[unsafe(no_mangle)]
pub extern "C" fn ntc_limits_default() -> NtcLimits {
    let l = Limits::default();
    NtcLimits {
        max_alloc: l.max_alloc,
        max_dimension: l.max_dimension,
        max_file_size: l.max_file_size,
    }
}

/// Reads and validates a `.ntc` file from `len` bytes at `bytes` (the bytes are copied;
/// the caller keeps them) under `limits` (null: `ntc_limits_default()`), and writes a new
/// handle to `*out` (null on failure).
///
/// # Safety
/// `bytes` points to `len` readable bytes; `limits` is null or points to an `NtcLimits`;
/// `out` points to writable storage for a pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_open(
    bytes: *const u8,
    len: usize,
    limits: *const NtcLimits,
    out: *mut *mut NtcMaterial,
) -> NtcStatus {
    guard(|| {
        non_null(out, "out")?;
        // SAFETY: checked non-null; the caller gives writable storage.
        unsafe { *out = std::ptr::null_mut() };
        non_null(bytes, "bytes")?;
        let limits = match limits.is_null() {
            true => Limits::default(),
            // SAFETY: non-null, and the caller passes an NtcLimits.
            false => {
                let l = unsafe { *limits };
                Limits {
                    max_alloc: l.max_alloc,
                    max_dimension: l.max_dimension,
                    max_file_size: l.max_file_size,
                }
            }
        };
        if len as u64 > limits.max_file_size {
            return Err(Failure::new(
                NtcStatus::LimitExceeded,
                format!(
                    "the file is {len} bytes, over the limit of {}",
                    limits.max_file_size
                ),
            ));
        }
        // SAFETY: the caller gives `len` readable bytes at `bytes`.
        let data = unsafe { std::slice::from_raw_parts(bytes, len) };
        let material = Material::from_bytes(data, &limits)?;
        let handle = Box::new(NtcMaterial {
            material,
            limits,
            file_bytes: len as u64,
            upload: None,
            shader: Vec::new(),
        });
        // SAFETY: as above.
        unsafe { *out = Box::into_raw(handle) };
        Ok(())
    })
}

/// Frees a handle from `ntc_material_open` and everything its calls returned. Null is
/// allowed (nothing happens).
///
/// # Safety
/// `material` is null or a handle from `ntc_material_open` not freed before.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_free(material: *mut NtcMaterial) {
    if !material.is_null() {
        // SAFETY: a live handle from Box::into_raw, freed once.
        drop(unsafe { Box::from_raw(material) });
    }
}

/// The handle behind a pointer the caller passed.
pub(crate) fn handle<'a>(material: *const NtcMaterial) -> Result<&'a NtcMaterial, Failure> {
    non_null(material, "material")?;
    // SAFETY: non-null; the caller passes a live handle (the functions' contract).
    Ok(unsafe { &*material })
}

/// Describes the material into `*out`.
///
/// # Safety
/// `material` is a live handle; `out` points to writable storage for an `NtcInfo`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_info(
    material: *const NtcMaterial,
    out: *mut NtcInfo,
) -> NtcStatus {
    guard(|| {
        let h = handle(material)?;
        let m = &h.material;
        non_null(out, "out")?;
        let t = &m.texture_set;
        let level0 = m.latents.levels.first();
        let mut info = NtcInfo {
            width: t.width,
            height: t.height,
            mip_count: t.mip_count,
            channel_count: t.channels.len() as u32,
            addressing: u32::from(t.addressing == ntc_format::Addressing::Clamp),
            feature_levels: m.latents.levels.len() as u32,
            g0_channels: level0.map_or(0, |l| l.g0.channels),
            g1_channels: level0.map_or(0, |l| l.g1.channels),
            network_inputs: m.network.layers.first().map_or(0, |l| l.inputs),
            layer_count: m.network.layers.len() as u32,
            weight_precision: crate::codes::NtcPrecision::of_weights(m.network.precision) as u32,
            gpu_decodable: u32::from(ntc_wgpu::NetworkShape::of(m).is_ok()),
            file_bytes: h.file_bytes,
            ..NtcInfo::default()
        };
        for (slot, layer) in info.layer_outputs.iter_mut().zip(&m.network.layers) {
            *slot = layer.outputs;
        }
        // SAFETY: checked non-null; the caller gives writable storage.
        unsafe { *out = info };
        Ok(())
    })
}

/// Describes channel `index` (below `NtcInfo::channel_count`) into `*out`.
///
/// # Safety
/// `material` is a live handle; `out` points to writable storage for an `NtcChannelInfo`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_channel(
    material: *const NtcMaterial,
    index: u32,
    out: *mut NtcChannelInfo,
) -> NtcStatus {
    guard(|| {
        let m = &handle(material)?.material;
        non_null(out, "out")?;
        let channels = &m.texture_set.channels;
        let c = channels.get(index as usize).ok_or_else(|| {
            Failure::new(
                NtcStatus::InvalidArgument,
                format!("channel {index}: the material has {}", channels.len()),
            )
        })?;
        let (derived, derived_inputs) = match c.derived {
            Some(d) => (u32::from(d.code()), d.inputs().map(u32::from)),
            None => (0, [0, 0]),
        };
        let mut info = NtcChannelInfo {
            semantic: u32::from(c.semantic.code()),
            color_space: u32::from(c.color_space.code()),
            source: c.source.map_or(-1, i32::from),
            component: u32::from(c.component),
            derived,
            derived_inputs,
            name: [0; 64],
        };
        let mut end = c.name.len().min(63);
        while !c.name.is_char_boundary(end) {
            end -= 1;
        }
        for (d, s) in info.name.iter_mut().zip(&c.name.as_bytes()[..end]) {
            *d = *s as c_char;
        }
        // SAFETY: checked non-null; the caller gives writable storage.
        unsafe { *out = info };
        Ok(())
    })
}

/// Writes mip `mip`'s width and height to `*width` and `*height`.
///
/// # Safety
/// `material` is a live handle; `width` and `height` point to writable `uint32_t`s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_mip_size(
    material: *const NtcMaterial,
    mip: u32,
    width: *mut u32,
    height: *mut u32,
) -> NtcStatus {
    guard(|| {
        let t = &handle(material)?.material.texture_set;
        non_null(width, "width")?;
        non_null(height, "height")?;
        check_mip(mip, t.mip_count)?;
        let (w, h) = ntc_format::mip_size(t.width, t.height, mip);
        // SAFETY: checked non-null; the caller gives writable storage.
        unsafe {
            *width = w;
            *height = h;
        }
        Ok(())
    })
}

fn check_mip(mip: u32, count: u32) -> Result<(), Failure> {
    match mip < count {
        true => Ok(()),
        false => Err(Failure::new(
            NtcStatus::InvalidArgument,
            format!("mip {mip}: the material has {count}"),
        )),
    }
}

/// Decodes every texel of mip `mip` with the scalar reference decoder (docs/FORMAT.md §6,
/// bit for bit) into `out`: `width * height * channel_count` floats in [0, 1], row-major,
/// channels interleaved in `ntc_material_channel` order. `*written` receives the count
/// needed; if `capacity` (in floats) is below it, nothing is decoded and the call returns
/// `NTC_STATUS_BUFFER_TOO_SMALL` (pass `out = NULL, capacity = 0` to ask the size).
///
/// # Safety
/// `material` is a live handle; `out` is null or points to `capacity` writable floats;
/// `written` points to a writable `size_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_decode_mip(
    material: *const NtcMaterial,
    mip: u32,
    out: *mut f32,
    capacity: usize,
    written: *mut usize,
) -> NtcStatus {
    guard(|| {
        let h = handle(material)?;
        non_null(written, "written")?;
        let t = &h.material.texture_set;
        check_mip(mip, t.mip_count)?;
        let (w, hh) = ntc_format::mip_size(t.width, t.height, mip);
        let needed = w as usize * hh as usize * t.channels.len();
        // SAFETY: checked non-null; the caller gives writable storage.
        unsafe { *written = needed };
        if out.is_null() || capacity < needed {
            return Err(Failure::new(
                NtcStatus::BufferTooSmall,
                format!("mip {mip} needs {needed} floats, the buffer holds {capacity}"),
            ));
        }
        let image = ReferenceDecoder::new(&h.material)?.decode_mip(mip, &h.limits)?;
        // SAFETY: the caller gives `capacity >= needed` writable floats at `out`.
        let dest = unsafe { std::slice::from_raw_parts_mut(out, needed) };
        dest.copy_from_slice(&image.data);
        Ok(())
    })
}

/// The name of a semantic code (`NtcChannelInfo::semantic`): "albedo", "normal", ...;
/// "unknown" for a code this version does not know. Never null; static.
#[unsafe(no_mangle)]
pub extern "C" fn ntc_semantic_name(code: u32) -> *const c_char {
    let name: &'static str = match code {
        0 => "albedo\0",
        1 => "normal\0",
        2 => "roughness\0",
        3 => "ao\0",
        4 => "height\0",
        5 => "metalness\0",
        6 => "opacity\0",
        7 => "emissive\0",
        8 => "specular\0",
        9 => "mask\0",
        10 => "other\0",
        _ => "unknown\0",
    };
    name.as_ptr().cast()
}
