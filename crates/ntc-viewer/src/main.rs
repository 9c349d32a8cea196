//! `ntc-viewer`: shows a `.ntc` material on a GGX-lit quad, decoded per pixel on the GPU.
//!
//! Status: the window and renderer are not written yet (they build on `ntc-wgpu`'s runtime).
//! Today the binary checks that the file reads and says so, and exits non-zero.

use std::process::ExitCode;

use ntc_format::{Limits, Material};

fn main() -> ExitCode {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: ntc-viewer MATERIAL.ntc");
        return ExitCode::from(2);
    };
    match Material::read_from_path(&path, &Limits::default()) {
        Ok(m) => {
            let t = &m.texture_set;
            eprintln!(
                "ntc-viewer: {} reads ({}x{}, {} channels), but the viewer window is not \
                 implemented yet",
                path.to_string_lossy(),
                t.width,
                t.height,
                t.channels.len()
            );
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("ntc-viewer: {e}");
            ExitCode::FAILURE
        }
    }
}
