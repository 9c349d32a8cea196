//! Errors of the runtime.

/// What can go wrong creating a runtime, uploading a material or decoding it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The device lacks a feature the chosen option needs.
    #[error("the device lacks {feature:?}, needed for {needed_for}")]
    MissingFeature {
        /// The missing feature.
        feature: wgpu::Features,
        /// What needs it.
        needed_for: &'static str,
    },
    /// A device limit is below what the runtime or this material needs.
    #[error("the device's {limit} is {available}, but {what} needs {required}")]
    Limit {
        /// The `wgpu::Limits` field.
        limit: &'static str,
        /// What needs more.
        what: String,
        /// The value needed.
        required: u64,
        /// The device's value.
        available: u64,
    },
    /// The material is valid but uses something this runtime does not decode on the GPU.
    #[error("unsupported on the GPU: {0}")]
    Unsupported(String),
    /// An argument is out of range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// wgpu reported a validation or out-of-memory error while the runtime created
    /// resources or pipelines (a bug in the runtime or the device, not in the caller's data).
    #[error("wgpu error while {context}: {message}")]
    Gpu {
        /// What the runtime was doing.
        context: &'static str,
        /// wgpu's message.
        message: String,
    },
    /// naga could not write the decode library in another shading language (a bug in the
    /// library or in naga, not in the caller's data).
    #[error("writing the decode library in {lang}: {message}")]
    Shader {
        /// The language asked for (its name, `Lang::name`).
        lang: &'static str,
        /// naga's message.
        message: String,
    },
    /// The material could not be read or is invalid.
    #[error(transparent)]
    Format(#[from] ntc_format::Error),
}

/// The runtime's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Runs `f` inside validation and out-of-memory error scopes and turns what they catch into
/// [`Error::Gpu`]. Both scopes are popped before anything is awaited (error scopes belong to
/// the calling thread); on native wgpu the awaits are immediate, on WebGPU they are promises.
pub(crate) async fn scoped<T>(
    device: &wgpu::Device,
    context: &'static str,
    f: impl FnOnce() -> T,
) -> Result<T> {
    let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let value = f();
    let validation = validation.pop();
    let oom = oom.pop();
    let first = validation.await;
    let second = oom.await;
    match first.or(second) {
        None => Ok(value),
        Some(e) => Err(Error::Gpu {
            context,
            message: e.to_string(),
        }),
    }
}
