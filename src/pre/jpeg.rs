//! JPEG decoding that matches libjpeg-turbo bit for bit (islow IDCT, fancy upsampling), which is
//! what OpenCV and PIL decode with: the pure-Rust decoder differs by up to 4 levels on 13% of the
//! pixels of the fixtures' photo, enough to move detection scores by 2e-3.
//!
//! The header is validated first by the `image` crate so malformed files give a typed error; the
//! libjpeg call itself runs under `catch_unwind`, as the `mozjpeg` crate requires.

use std::io::Cursor;

use image::RgbImage;

use crate::error::{Result, UtmError};

/// Whether `bytes` start like a JPEG file (SOI marker).
pub fn is_jpeg(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0xFF, 0xD8, 0xFF])
}

/// Decode a JPEG file's bytes to 8-bit RGB.
pub fn decode_jpeg(bytes: &[u8], path: &str) -> Result<RgbImage> {
    let bad = |reason: String| UtmError::Image { path: path.to_string(), reason };
    let reader = image::ImageReader::with_format(Cursor::new(bytes), image::ImageFormat::Jpeg);
    let (w, h) = reader.into_dimensions().map_err(|e| bad(e.to_string()))?;
    let decoded = std::panic::catch_unwind(|| -> std::io::Result<Vec<u8>> {
        let mut d = mozjpeg::Decompress::new_mem(bytes)?;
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
        Err(_) => return Err(bad("libjpeg rejected the file".into())),
    };
    RgbImage::from_raw(w, h, data).ok_or_else(|| bad(format!("decoded data does not fill {w}x{h}")))
}
