//! The C entry points called from Rust: what they return equals the Rust API's.

use std::ptr;

use super::*;

fn demo_bytes() -> Vec<u8> {
    std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../ntc-viewer/assets/demo.ntc"
    ))
    .unwrap()
}

fn open(bytes: &[u8]) -> *mut NtcMaterial {
    let mut m = ptr::null_mut();
    // SAFETY: valid pointers and length.
    let s = unsafe { ntc_material_open(bytes.as_ptr(), bytes.len(), ptr::null(), &mut m) };
    assert_eq!(s, NtcStatus::Ok);
    m
}

/// # Safety
/// `p` points to `n` readable bytes.
unsafe fn bytes_at<'a>(p: *const u8, n: usize) -> &'a [u8] {
    // SAFETY: as the caller says.
    unsafe { std::slice::from_raw_parts(p, n) }
}

#[test]
fn upload_and_shader_equal_the_runtimes() {
    let bytes = demo_bytes();
    let material = ntc_format::Material::from_bytes(&bytes, &Default::default()).unwrap();
    let m = open(&bytes);
    for (code, precision) in [(0, ntc_wgpu::Precision::F32), (1, ntc_wgpu::Precision::F16)] {
        let want = ntc_wgpu::UploadData::new(&material, precision).unwrap();
        let mut up = std::mem::MaybeUninit::<NtcUpload>::uninit();
        // SAFETY: a live handle and writable storage.
        assert_eq!(
            unsafe { ntc_material_upload(m, code, up.as_mut_ptr()) },
            NtcStatus::Ok
        );
        // SAFETY: written by the call above.
        let up = unsafe { up.assume_init() };
        // SAFETY: the handle owns these bytes until the next upload.
        unsafe {
            assert_eq!(bytes_at(up.uniform, up.uniform_size), want.uniform_bytes());
            assert_eq!(bytes_at(up.latents, up.latents_size), want.latent_bytes());
            assert_eq!(bytes_at(up.weights, up.weights_size), &want.weights[..]);
        }
        assert_eq!(up.precision, code);

        let shape = ntc_wgpu::NetworkShape::of(&material).unwrap();
        let b = ntc_bindings_default();
        let lib = ntc_wgpu::shader_library_for(&shape, precision, ntc_wgpu::Lang::Msl, &b.into())
            .unwrap();
        let mut out = std::mem::MaybeUninit::<NtcBytes>::uninit();
        // SAFETY: a live handle, null bindings (the defaults), writable storage.
        let s = unsafe {
            ntc_material_shader(
                m,
                NtcLang::Msl as u32,
                code,
                ptr::null(),
                0,
                out.as_mut_ptr(),
            )
        };
        assert_eq!(s, NtcStatus::Ok);
        // SAFETY: written by the call above; owned by the handle.
        let out = unsafe { out.assume_init() };
        assert_eq!(unsafe { bytes_at(out.data, out.size) }, lib.to_bytes());
        // SAFETY: text is NUL-terminated past its size.
        assert_eq!(unsafe { *out.data.add(out.size) }, 0);
    }
    // SAFETY: a live handle, freed once.
    unsafe { ntc_material_free(m) };
}

#[test]
fn info_and_channels_describe_the_material() {
    let bytes = demo_bytes();
    let material = ntc_format::Material::from_bytes(&bytes, &Default::default()).unwrap();
    let m = open(&bytes);
    let mut info = NtcInfo::default();
    // SAFETY: a live handle and writable storage.
    assert_eq!(unsafe { ntc_material_info(m, &mut info) }, NtcStatus::Ok);
    let t = &material.texture_set;
    assert_eq!(
        (info.width, info.height, info.mip_count),
        (t.width, t.height, t.mip_count)
    );
    assert_eq!(info.layer_count as usize, material.network.layers.len());
    assert_eq!(
        (info.file_bytes, info.gpu_decodable),
        (bytes.len() as u64, 1)
    );
    for (c, want) in t.channels.iter().enumerate() {
        let mut ch = std::mem::MaybeUninit::<NtcChannelInfo>::uninit();
        // SAFETY: as above.
        let s = unsafe { ntc_material_channel(m, c as u32, ch.as_mut_ptr()) };
        assert_eq!(s, NtcStatus::Ok);
        // SAFETY: written by the call above.
        let ch = unsafe { ch.assume_init() };
        // SAFETY: NUL-terminated within its 64 bytes.
        let name = unsafe { std::ffi::CStr::from_ptr(ch.name.as_ptr()) };
        assert_eq!(name.to_str().unwrap(), want.name);
        assert_eq!(ch.semantic, u32::from(want.semantic.code()));
    }
    // SAFETY: a live handle, freed once.
    unsafe { ntc_material_free(m) };
}
