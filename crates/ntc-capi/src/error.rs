//! Status codes, the thread's last error message, and the guard every entry point runs in.

use std::cell::RefCell;
use std::ffi::{CString, c_char};
use std::panic::{UnwindSafe, catch_unwind};

/// What a call did. Every value but `NTC_STATUS_OK` comes with a message from
/// `ntc_last_error`.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NtcStatus {
    /// Success.
    Ok = 0,
    /// A pointer argument that must not be null was null.
    NullArgument = 1,
    /// The bytes are not a valid `.ntc` file (truncated, corrupted, inconsistent).
    InvalidFile = 2,
    /// The file or a decode would exceed the limits the material was opened with.
    LimitExceeded = 3,
    /// Valid, but not supported (a newer format version, a network the GPU decoder does not
    /// run, a language that cannot express a precision).
    Unsupported = 4,
    /// The caller's buffer is too small; the size needed was written.
    BufferTooSmall = 5,
    /// An argument is out of range (a mip, a channel index, an enum value, bindings).
    InvalidArgument = 6,
    /// A bug inside the library (a panic, caught); the handle is still safe to free.
    Internal = 7,
}

/// A failed call: its status and message.
#[derive(Debug)]
pub(crate) struct Failure {
    pub status: NtcStatus,
    pub message: String,
}

impl Failure {
    pub fn new(status: NtcStatus, message: impl Into<String>) -> Self {
        Failure {
            status,
            message: message.into(),
        }
    }
}

impl From<ntc_format::Error> for Failure {
    fn from(e: ntc_format::Error) -> Self {
        let status = match e {
            ntc_format::Error::LimitExceeded { .. } => NtcStatus::LimitExceeded,
            ntc_format::Error::UnsupportedVersion { .. }
            | ntc_format::Error::UnknownRequiredSection { .. }
            | ntc_format::Error::Unsupported { .. } => NtcStatus::Unsupported,
            _ => NtcStatus::InvalidFile,
        };
        Failure::new(status, e.to_string())
    }
}

impl From<ntc_wgpu::Error> for Failure {
    fn from(e: ntc_wgpu::Error) -> Self {
        let status = match e {
            ntc_wgpu::Error::Format(f) => return f.into(),
            ntc_wgpu::Error::InvalidArgument(_) => NtcStatus::InvalidArgument,
            ntc_wgpu::Error::Unsupported(_) => NtcStatus::Unsupported,
            _ => NtcStatus::Internal,
        };
        Failure::new(status, e.to_string())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    // A message never holds NUL in practice; if one did, it is cut there.
    let message = message.split('\0').next().unwrap_or_default();
    let c = CString::new(message).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// Runs an entry point's body: its result as a status, its failure's message kept for
/// `ntc_last_error`, a panic caught and reported as `NTC_STATUS_INTERNAL`.
pub(crate) fn guard(f: impl FnOnce() -> Result<(), Failure> + UnwindSafe) -> NtcStatus {
    match catch_unwind(f) {
        Ok(Ok(())) => NtcStatus::Ok,
        Ok(Err(failure)) => {
            set_last_error(&failure.message);
            failure.status
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            set_last_error(&format!("internal error in ntc-capi: {what}"));
            NtcStatus::Internal
        }
    }
}

/// `Err(NullArgument)` naming `what` if `p` is null.
pub(crate) fn non_null<T>(p: *const T, what: &str) -> Result<(), Failure> {
    match p.is_null() {
        true => Err(Failure::new(
            NtcStatus::NullArgument,
            format!("{what} is null"),
        )),
        false => Ok(()),
    }
}

/// The message of the last failed call on this thread (empty if none failed yet), as a
/// NUL-terminated UTF-8 string owned by the library and valid until the next failing call
/// on this thread. Never null.
#[unsafe(no_mangle)]
pub extern "C" fn ntc_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last() -> String {
        // SAFETY: ntc_last_error returns a valid NUL-terminated string.
        unsafe { std::ffi::CStr::from_ptr(ntc_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn a_panic_is_caught_and_reported_as_internal() {
        let status = guard(|| panic!("the test's panic"));
        assert_eq!(status, NtcStatus::Internal);
        assert!(last().contains("the test's panic"), "{}", last());
        let status = guard(|| Err(Failure::new(NtcStatus::InvalidArgument, "bad\0cut")));
        assert_eq!(
            (status, last()),
            (NtcStatus::InvalidArgument, "bad".to_string())
        );
        assert_eq!(guard(|| Ok(())), NtcStatus::Ok);
    }
}
