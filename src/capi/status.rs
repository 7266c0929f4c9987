//! Status codes of the C ABI, the per-thread last error, and [`guard`], which runs every entry
//! point's body: its code returned, its message kept, a panic caught.

use std::cell::RefCell;
use std::ffi::{c_char, c_int, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::error::UtmError;

/// The status every call returning `int` returns: `UTM_OK`, or a negative `UTM_ERR_*` code (then
/// `utm_last_error` gives the message). An enum in the header, so the codes are C constants that
/// compose in expressions (`x - UTM_ERR_INPUT` means what it says).
#[repr(C)]
#[allow(non_camel_case_types, clippy::upper_case_acronyms)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UtmStatus {
    /// Success.
    UTM_OK = 0,
    /// A null pointer, a size of zero or a size that overflows, a string that is not UTF-8.
    UTM_ERR_ARGUMENT = -1,
    /// An unusable input or setting (frame size, NMS settings, MC dropout on a plain model, ...).
    UTM_ERR_INPUT = -2,
    /// A file could not be read.
    UTM_ERR_IO = -3,
    /// The checkpoint is malformed (format, metadata, config, missing or misshapen tensors).
    UTM_ERR_CHECKPOINT = -4,
    /// An image could not be decoded.
    UTM_ERR_IMAGE = -5,
    /// A radar point cloud is malformed.
    UTM_ERR_POINT_CLOUD = -6,
    /// A calibration is malformed or physically invalid.
    UTM_ERR_CALIBRATION = -7,
    /// The requested device cannot be used (no GPU adapter, ...).
    UTM_ERR_BACKEND = -8,
    /// The GPU reported an error (validation, out of memory, device lost).
    UTM_ERR_GPU = -9,
    /// The caller's buffer is too small; the count (or size) it needed was written.
    UTM_ERR_CAPACITY = -10,
    /// A bug in utm (a caught panic or a broken invariant): the detector should be freed and not
    /// used again.
    UTM_ERR_INTERNAL = -11,
}

// The codes as the `int` the entry points return (the header has them through the enum).
/// cbindgen:ignore
pub const UTM_OK: c_int = UtmStatus::UTM_OK as c_int;
/// cbindgen:ignore
pub const UTM_ERR_ARGUMENT: c_int = UtmStatus::UTM_ERR_ARGUMENT as c_int;
/// cbindgen:ignore
pub const UTM_ERR_INPUT: c_int = UtmStatus::UTM_ERR_INPUT as c_int;
/// cbindgen:ignore
pub const UTM_ERR_IO: c_int = UtmStatus::UTM_ERR_IO as c_int;
/// cbindgen:ignore
pub const UTM_ERR_CHECKPOINT: c_int = UtmStatus::UTM_ERR_CHECKPOINT as c_int;
/// cbindgen:ignore
pub const UTM_ERR_IMAGE: c_int = UtmStatus::UTM_ERR_IMAGE as c_int;
/// cbindgen:ignore
pub const UTM_ERR_POINT_CLOUD: c_int = UtmStatus::UTM_ERR_POINT_CLOUD as c_int;
/// cbindgen:ignore
pub const UTM_ERR_CALIBRATION: c_int = UtmStatus::UTM_ERR_CALIBRATION as c_int;
/// cbindgen:ignore
pub const UTM_ERR_BACKEND: c_int = UtmStatus::UTM_ERR_BACKEND as c_int;
/// cbindgen:ignore
pub const UTM_ERR_GPU: c_int = UtmStatus::UTM_ERR_GPU as c_int;
/// cbindgen:ignore
pub const UTM_ERR_CAPACITY: c_int = UtmStatus::UTM_ERR_CAPACITY as c_int;
/// cbindgen:ignore
pub const UTM_ERR_INTERNAL: c_int = UtmStatus::UTM_ERR_INTERNAL as c_int;

/// A failed call: its status code and message.
pub(crate) struct Failure {
    code: c_int,
    message: String,
}

impl Failure {
    pub(crate) fn new(code: c_int, message: impl Into<String>) -> Self {
        Failure { code, message: message.into() }
    }
}

impl From<UtmError> for Failure {
    fn from(e: UtmError) -> Self {
        let code = match &e {
            UtmError::Input(_) | UtmError::Setting { .. } | UtmError::Shape(_) => UTM_ERR_INPUT,
            UtmError::Io { .. } | UtmError::Dataset { .. } | UtmError::Bag { .. } | UtmError::Output { .. } => UTM_ERR_IO,
            UtmError::CheckpointFormat(_)
            | UtmError::Torch { .. }
            | UtmError::Metadata { .. }
            | UtmError::Config { .. }
            | UtmError::MissingTensor(_)
            | UtmError::ShapeMismatch { .. }
            | UtmError::UnsupportedDtype { .. }
            | UtmError::NonFinite { .. } => UTM_ERR_CHECKPOINT,
            UtmError::Image { .. } => UTM_ERR_IMAGE,
            UtmError::PointCloud { .. } => UTM_ERR_POINT_CLOUD,
            UtmError::Calibration { .. } => UTM_ERR_CALIBRATION,
            UtmError::Backend(_) => UTM_ERR_BACKEND,
            UtmError::Gpu(_) => UTM_ERR_GPU,
            UtmError::Internal(_) => UTM_ERR_INTERNAL,
        };
        Failure { code, message: e.to_string() }
    }
}

thread_local! {
    /// The message of this thread's last failed call, cleared by each call that succeeds.
    static LAST_ERROR: RefCell<Option<CString>> = const { RefCell::new(None) };
}

fn set_last_error(message: Option<&str>) {
    // A message never holds NUL in practice; if one did, it is cut there rather than lost.
    let c = message.map(|m| CString::new(m.split('\0').next().unwrap_or_default()).unwrap_or_default());
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// Run one entry point's body: its status code, the last error set or cleared, a panic caught
/// and reported as [`UTM_ERR_INTERNAL`].
pub(crate) fn guard(body: impl FnOnce() -> Result<c_int, Failure>) -> c_int {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(code)) => {
            set_last_error(None);
            code
        }
        Ok(Err(f)) => {
            set_last_error(Some(&f.message));
            f.code
        }
        Err(panic) => {
            let what = panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned());
            set_last_error(Some(&format!("internal error (a bug in utm, please report it): {}", what.unwrap_or_default())));
            UTM_ERR_INTERNAL
        }
    }
}

/// The message of this thread's last failed utm call, or NULL when the last call succeeded. The
/// text stays valid until the next utm call on this thread.
#[unsafe(no_mangle)]
pub extern "C" fn utm_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ref().map_or(std::ptr::null(), |c| c.as_ptr()))
}

/// The library's version, e.g. "0.1.0" (static text).
#[unsafe(no_mangle)]
pub extern "C" fn utm_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}
