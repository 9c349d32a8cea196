//! What a GPU decodes a material from: its three buffers and the decode library in the
//! engine's shading language.

use ntc_wgpu::{Bindings, Lang, NetworkShape, Precision, UploadData};

use crate::codes::{NtcPrecision, lang_from_code};
use crate::error::{Failure, NtcStatus, guard, non_null};
use crate::material::NtcMaterial;

/// Where the library's resources go (`ntc_wgpu::Bindings`; per language in
/// docs/RUNTIME.md): a group / register space / descriptor set, and distinct binding
/// numbers (HLSL registers b, t, t, b, u; MSL buffer indices).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct NtcBindings {
    /// Bind group (WGSL), register space (HLSL), descriptor set (SPIR-V).
    pub group: u32,
    /// The material uniform (`NtcUpload::uniform`).
    pub material: u32,
    /// The latent buffer (`NtcUpload::latents`).
    pub latents: u32,
    /// The weight buffer (`NtcUpload::weights`).
    pub weights: u32,
    /// The decode kernel's pass uniform (16 bytes: the mip, then three zero words).
    pub pass: u32,
    /// The decode kernel's output buffer (f32 texels).
    pub output: u32,
    /// MSL: the kernel's buffer of array sizes.
    pub sizes: u32,
}

impl From<NtcBindings> for Bindings {
    fn from(b: NtcBindings) -> Self {
        Bindings {
            group: b.group,
            material: b.material,
            latents: b.latents,
            weights: b.weights,
            pass: b.pass,
            output: b.output,
            sizes: b.sizes,
        }
    }
}

/// Group 0; material 0, latents 1, weights 2, pass 3, output 4, sizes 5.
#[unsafe(no_mangle)]
pub extern "C" fn ntc_bindings_default() -> NtcBindings {
    let b = Bindings::default();
    NtcBindings {
        group: b.group,
        material: b.material,
        latents: b.latents,
        weights: b.weights,
        pass: b.pass,
        output: b.output,
        sizes: b.sizes,
    }
}

/// The three buffers to upload, owned by the material handle: valid until the next
/// `ntc_material_upload` on it or `ntc_material_free`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct NtcUpload {
    /// The material uniform (`NtcMaterial` in the library): bind as a uniform buffer.
    pub uniform: *const u8,
    /// Its size in bytes.
    pub uniform_size: usize,
    /// The latent codes: bind as a read-only storage buffer (HLSL `ByteAddressBuffer`).
    pub latents: *const u8,
    /// Its size in bytes (a multiple of 4).
    pub latents_size: usize,
    /// The weights: bind as a read-only storage buffer.
    pub weights: *const u8,
    /// Its size in bytes (a multiple of 16).
    pub weights_size: usize,
    /// The precision they are laid out for (an `NtcPrecision`): generate the library at it.
    pub precision: u32,
}

/// Bytes owned by the material handle: valid until the next call that returns bytes of the
/// same kind on it, or `ntc_material_free`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct NtcBytes {
    /// The bytes (text is NUL-terminated past `size`; SPIR-V is little-endian words).
    pub data: *const u8,
    /// Their count, without the NUL.
    pub size: usize,
}

fn handle_mut<'a>(material: *mut NtcMaterial) -> Result<&'a mut NtcMaterial, Failure> {
    non_null(material, "material")?;
    // SAFETY: non-null; the caller passes a live handle used by one thread at a time.
    Ok(unsafe { &mut *material })
}

/// Lays out the buffers a GPU decodes the material from, for `precision` (an
/// `NtcPrecision`; an int8 material's is always int8), into `*out`.
///
/// # Safety
/// `material` is a live handle; `out` points to writable storage for an `NtcUpload`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_upload(
    material: *mut NtcMaterial,
    precision: u32,
    out: *mut NtcUpload,
) -> NtcStatus {
    guard(|| {
        let h = handle_mut(material)?;
        non_null(out, "out")?;
        let preferred = NtcPrecision::from_code(precision)?;
        let data = h.upload.insert(UploadData::new(&h.material, preferred)?);
        let upload = NtcUpload {
            uniform: data.uniform_bytes().as_ptr(),
            uniform_size: data.uniform_bytes().len(),
            latents: data.latent_bytes().as_ptr(),
            latents_size: data.latent_bytes().len(),
            weights: data.weights.as_ptr(),
            weights_size: data.weights.len(),
            precision: NtcPrecision::code(data.precision),
        };
        // SAFETY: checked non-null; the caller gives writable storage.
        unsafe { *out = upload };
        Ok(())
    })
}

/// The decode library for this material's network in `lang` (an `NtcLang`) at `precision`
/// (an `NtcPrecision`), its resources at `bindings` (null: `ntc_bindings_default()`), with
/// the compute kernel `ntc_decode_to_buffer` if `kernel` is nonzero (SPIR-V: always), into
/// `*out`.
///
/// # Safety
/// `material` is a live handle; `bindings` is null or points to an `NtcBindings`; `out`
/// points to writable storage for an `NtcBytes`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ntc_material_shader(
    material: *mut NtcMaterial,
    lang: u32,
    precision: u32,
    bindings: *const NtcBindings,
    kernel: u32,
    out: *mut NtcBytes,
) -> NtcStatus {
    guard(|| {
        let h = handle_mut(material)?;
        non_null(out, "out")?;
        let lang = lang_from_code(lang)?;
        let precision = Precision::of(&h.material, NtcPrecision::from_code(precision)?);
        let bindings: Bindings = match bindings.is_null() {
            true => Bindings::default(),
            // SAFETY: non-null, and the caller passes an NtcBindings.
            false => unsafe { *bindings }.into(),
        };
        let shape = NetworkShape::of(&h.material)?;
        let code = match kernel != 0 || lang == Lang::SpirV {
            true => ntc_wgpu::decode_kernel_for(&shape, precision, lang, &bindings)?,
            false => ntc_wgpu::shader_library_for(&shape, precision, lang, &bindings)?,
        };
        h.shader = code.to_bytes();
        let size = h.shader.len();
        h.shader.push(0);
        let bytes = NtcBytes {
            data: h.shader.as_ptr(),
            size,
        };
        // SAFETY: checked non-null; the caller gives writable storage.
        unsafe { *out = bytes };
        Ok(())
    })
}
