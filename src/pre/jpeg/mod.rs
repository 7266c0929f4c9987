//! JPEG frames. Natively they decode through libjpeg-turbo's own code ([`libjpeg`]), bit for bit
//! what OpenCV and PIL give, so a photo makes the same network input as the reference pipeline. In
//! a browser (wasm32, where the C library is not built) `image`'s pure-Rust decoder reads them
//! ([`pure`]): up to a few grey levels apart on some pixels, a few thousandths on scores. Either way
//! a truncated or corrupt file is an error naming the file, never a half-grey picture.

#[cfg(not(target_arch = "wasm32"))]
mod libjpeg;
#[cfg(target_arch = "wasm32")]
mod pure;

#[cfg(not(target_arch = "wasm32"))]
pub use libjpeg::decode_jpeg;
#[cfg(target_arch = "wasm32")]
pub use pure::decode_jpeg;

/// Whether `bytes` start like a JPEG file (SOI marker).
pub fn is_jpeg(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0xFF, 0xD8, 0xFF])
}
