//! File helpers: bounded reads and atomic writes.

use std::fs::{self, File};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::limits::Limits;
use crate::model::Material;

fn io_error<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> Error + 'a {
    move |source| Error::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically: into a temporary file beside it, flushed to disk,
/// then renamed over `path`. A reader never sees a half-written file, and if anything fails
/// the file that was at `path` is untouched.
///
/// # Errors
/// [`Error::Io`] naming the step and the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::Io {
            action: "writing",
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
        })?
        .to_string_lossy()
        .into_owned();
    // A web page has no file system (and its clock would panic): say so.
    if cfg!(target_arch = "wasm32") {
        return Err(io_error("writing", path)(
            std::io::ErrorKind::Unsupported.into(),
        ));
    }
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let tmp = dir.join(format!(".{name}.{}.{nanos:09}.tmp", std::process::id()));
    let result = (|| {
        {
            let mut file = fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)
                .map_err(io_error("creating", &tmp))?;
            file.write_all(bytes).map_err(io_error("writing", &tmp))?;
            file.sync_all().map_err(io_error("flushing", &tmp))?;
        } // Closed before the rename.
        fs::rename(&tmp, path).map_err(io_error("renaming into place", path))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Reads at most `max_bytes` bytes of `path`, failing before reading anything larger.
///
/// # Errors
/// [`Error::Io`] if the file cannot be read; [`Error::LimitExceeded`] if it is larger than
/// `max_bytes`.
pub fn read_bounded(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    let file = File::open(path).map_err(io_error("opening", path))?;
    let len = file
        .metadata()
        .map_err(io_error("reading the size of", path))?
        .len();
    if len > max_bytes {
        return Err(Error::LimitExceeded {
            what: format!("file {}", path.display()),
            requested: len,
            limit: max_bytes,
        });
    }
    let mut bytes = Vec::with_capacity(len as usize);
    // take() guards against a file that grows while we read it.
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io_error("reading", path))?;
    if bytes.len() as u64 > max_bytes {
        return Err(Error::LimitExceeded {
            what: format!("file {}", path.display()),
            requested: bytes.len() as u64,
            limit: max_bytes,
        });
    }
    Ok(bytes)
}

impl Material {
    /// Reads and validates a `.ntc` file, refusing files over `limits.max_file_size`.
    ///
    /// # Errors
    /// [`Error::Io`] for file-system errors, otherwise as [`Material::from_bytes`].
    pub fn read_from_path(path: impl AsRef<Path>, limits: &Limits) -> Result<Material> {
        let path = path.as_ref();
        let bytes = read_bounded(path, limits.max_file_size)?;
        Material::from_bytes(&bytes, limits)
    }

    /// Writes the material to `path` atomically (see [`write_atomic`]).
    ///
    /// # Errors
    /// As [`Material::to_bytes`], and [`Error::Io`] for file-system errors.
    pub fn write_to_path(&self, path: impl AsRef<Path>) -> Result<()> {
        write_atomic(path.as_ref(), &self.to_bytes()?)
    }
}
