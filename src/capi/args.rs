//! Checked reading of the C caller's arguments: every pointer is tested for NULL and every size
//! for overflow before a slice or string is made from it.

use std::ffi::{c_char, CStr};
use std::path::PathBuf;

use super::status::{Failure, UTM_ERR_ARGUMENT};

fn null(what: &str) -> Failure {
    Failure::new(UTM_ERR_ARGUMENT, format!("`{what}` is NULL"))
}

/// A NUL-terminated UTF-8 string argument.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string that outlives the call.
pub(crate) unsafe fn text<'a>(p: *const c_char, what: &str) -> Result<&'a str, Failure> {
    if p.is_null() {
        return Err(null(what));
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract.
    let c = unsafe { CStr::from_ptr(p) };
    c.to_str().map_err(|_| Failure::new(UTM_ERR_ARGUMENT, format!("`{what}` is not UTF-8")))
}

/// An optional string argument: NULL is `None`.
///
/// # Safety
/// As [`text`].
pub(crate) unsafe fn optional_text<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>, Failure> {
    if p.is_null() {
        Ok(None)
    } else {
        unsafe { text(p, what) }.map(Some)
    }
}

/// A path argument (bytes as the OS takes them on Unix, UTF-8 elsewhere).
///
/// # Safety
/// As [`text`].
pub(crate) unsafe fn path(p: *const c_char, what: &str) -> Result<PathBuf, Failure> {
    if p.is_null() {
        return Err(null(what));
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        // SAFETY: non-NULL and NUL-terminated by the caller's contract.
        let bytes = unsafe { CStr::from_ptr(p) }.to_bytes();
        Ok(PathBuf::from(std::ffi::OsStr::from_bytes(bytes)))
    }
    #[cfg(not(unix))]
    {
        unsafe { text(p, what) }.map(PathBuf::from)
    }
}

/// A caller array of `len` elements (NULL allowed only when `len` is 0).
///
/// # Safety
/// `p` is NULL or points to `len` initialised elements that outlive the call.
pub(crate) unsafe fn slice<'a, T>(p: *const T, len: usize, what: &str) -> Result<&'a [T], Failure> {
    if len == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(null(what));
    }
    if len.checked_mul(size_of::<T>()).is_none_or(|b| b > isize::MAX as usize) {
        return Err(Failure::new(UTM_ERR_ARGUMENT, format!("`{what}` has an impossible length {len}")));
    }
    // SAFETY: non-NULL, `len` elements, size checked above.
    Ok(unsafe { std::slice::from_raw_parts(p, len) })
}

/// A caller output array of `capacity` elements (NULL allowed only when `capacity` is 0).
///
/// # Safety
/// `p` is NULL or points to `capacity` writable elements that outlive the call.
pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, capacity: usize, what: &str) -> Result<&'a mut [T], Failure> {
    if capacity == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(null(what));
    }
    if capacity.checked_mul(size_of::<T>()).is_none_or(|b| b > isize::MAX as usize) {
        return Err(Failure::new(UTM_ERR_ARGUMENT, format!("`{what}` has an impossible capacity {capacity}")));
    }
    // SAFETY: non-NULL, `capacity` writable elements, size checked above.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, capacity) })
}

/// A caller out-parameter.
///
/// # Safety
/// `p` is NULL or points to a writable `T`.
pub(crate) unsafe fn out<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T, Failure> {
    // SAFETY: the caller's contract; NULL is refused.
    unsafe { p.as_mut() }.ok_or_else(|| null(what))
}
