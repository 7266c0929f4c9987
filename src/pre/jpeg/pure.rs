//! JPEG decoding with the `image` crate's pure-Rust decoder (the browser build). That decoder fills
//! missing image data in silently, so a file must end with the end-of-image marker first: a
//! truncated frame is an error, as it is natively.

use std::io::Cursor;

use image::RgbImage;

use crate::error::{Result, UtmError};

/// Decode a JPEG file's bytes to 8-bit RGB; a truncated or corrupt file is an error.
pub fn decode_jpeg(bytes: &[u8], path: &str) -> Result<RgbImage> {
    let bad = |reason: &str| UtmError::Image { path: path.to_string(), reason: reason.to_string() };
    // Cameras may pad after the marker; look for it in the last bytes.
    let tail = &bytes[bytes.len().saturating_sub(64)..];
    if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
        return Err(bad("the file ends before the image data does (truncated)"));
    }
    let img = image::load(Cursor::new(bytes), image::ImageFormat::Jpeg).map_err(|e| bad(&e.to_string()))?;
    Ok(img.to_rgb8())
}
