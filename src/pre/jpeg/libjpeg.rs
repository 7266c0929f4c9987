//! Native JPEG decoding that matches libjpeg-turbo bit for bit (islow IDCT, fancy upsampling), which is
//! what OpenCV and PIL decode with: the pure-Rust decoder differs by up to 4 levels on 13% of the
//! pixels of the fixtures' photo, enough to move detection scores by 2e-3.
//!
//! The header is validated first by the `image` crate so malformed files give a typed error. libjpeg
//! runs with an error manager of ours: fatal errors and the warnings that mean damaged image data
//! (premature end of file, corrupt entropy data, lost sync) unwind out of the decoder and become an
//! error naming the file, so a half-written or truncated frame is never passed off as a picture
//! (libjpeg alone would fill the missing part with grey). The call runs under `catch_unwind`, as the
//! `mozjpeg` crate requires.

use std::io::Cursor;
use std::os::raw::c_int;

use image::RgbImage;
use mozjpeg_sys as ffi;

use crate::error::{Result, UtmError};

/// What made libjpeg stop: the message code and its text.
struct JpegFault(String);

/// Warnings that mean the image data is damaged; the others (odd metadata, stray bytes between
/// segments, which real cameras write) are let through as libjpeg-turbo's callers do.
fn damaged(code: c_int) -> bool {
    [ffi::JWRN_JPEG_EOF, ffi::JWRN_HIT_MARKER, ffi::JWRN_HUFF_BAD_CODE, ffi::JWRN_MUST_RESYNC, ffi::JWRN_NOT_SEQUENTIAL, ffi::JWRN_BOGUS_PROGRESSION]
        .iter()
        .any(|c| *c as c_int == code)
}

fn message(cinfo: &ffi::jpeg_common_struct) -> String {
    // SAFETY: libjpeg calls our handlers with `err` pointing at the error manager we installed.
    let code = unsafe { (*cinfo.err).msg_code };
    match code as u32 {
        c if c == ffi::JWRN_JPEG_EOF as u32 => "the file ends before the image data does (truncated)".to_string(),
        c if c == ffi::JWRN_HIT_MARKER as u32 || c == ffi::JWRN_HUFF_BAD_CODE as u32 => "corrupt image data".to_string(),
        c if c == ffi::JWRN_MUST_RESYNC as u32 => "corrupt image data (lost sync between restart markers)".to_string(),
        _ => format!("libjpeg message {code}"),
    }
}

unsafe extern "C-unwind" fn on_message(cinfo: &mut ffi::jpeg_common_struct, level: c_int) {
    // SAFETY: as in `message`.
    let code = unsafe { (*cinfo.err).msg_code };
    if level < 0 && damaged(code) {
        std::panic::resume_unwind(Box::new(JpegFault(message(cinfo))));
    }
}

unsafe extern "C-unwind" fn on_error(cinfo: &mut ffi::jpeg_common_struct) {
    std::panic::resume_unwind(Box::new(JpegFault(format!("libjpeg rejected the file ({})", message(cinfo)))));
}

/// libjpeg's standard error manager with our two handlers.
fn error_manager() -> ffi::jpeg_error_mgr {
    // SAFETY: `jpeg_std_error` fills every field of a zeroed manager; the handlers never return
    // into libjpeg after a fault (they unwind, which the mozjpeg crate's C build supports).
    unsafe {
        let mut err: ffi::jpeg_error_mgr = std::mem::zeroed();
        ffi::jpeg_std_error(&mut err);
        err.error_exit = Some(on_error);
        err.emit_message = Some(on_message);
        err
    }
}

/// Decode a JPEG file's bytes to 8-bit RGB; a truncated or corrupt file is an error.
pub fn decode_jpeg(bytes: &[u8], path: &str) -> Result<RgbImage> {
    let bad = |reason: String| UtmError::Image { path: path.to_string(), reason };
    let reader = image::ImageReader::with_format(Cursor::new(bytes), image::ImageFormat::Jpeg);
    let (w, h) = reader.into_dimensions().map_err(|e| bad(e.to_string()))?;
    let decoded = std::panic::catch_unwind(|| -> std::io::Result<Vec<u8>> {
        let mut d = mozjpeg::Decompress::builder().with_err(error_manager()).from_mem(bytes)?;
        d.dct_method(mozjpeg::DctMethod::IntegerSlow);
        d.do_fancy_upsampling(true);
        let mut started = d.rgb()?;
        let data = started.read_scanlines::<u8>()?;
        started.finish()?;
        Ok(data)
    });
    let data = match decoded {
        Ok(Ok(data)) => data,
        Ok(Err(e)) => return Err(bad(e.to_string())),
        Err(payload) => match payload.downcast::<JpegFault>() {
            Ok(fault) => return Err(bad(fault.0)),
            Err(_) => return Err(bad("libjpeg rejected the file".into())),
        },
    };
    RgbImage::from_raw(w, h, data).ok_or_else(|| bad(format!("decoded data does not fill {w}x{h}")))
}
