//! The shipped default checkpoint (`weights/utm-ugf.safetensors`, trained by the project on its
//! simulated data; see weights/README.md), built into the binary so `utm detect` and `utm eval`
//! work without `--weights` from anywhere.

use std::path::Path;

use anyhow::Result;
use utm::{Detector, Device};

/// What `--weights` defaults to, as shown in messages.
pub const DEFAULT_NAME: &str = "the shipped weights/utm-ugf.safetensors";

/// The shipped checkpoint's bytes.
pub static DEFAULT: &[u8] = include_bytes!("../../../weights/utm-ugf.safetensors");

/// A detector from `path`, or from the shipped checkpoint when `path` is None.
pub fn detector(path: Option<&Path>, device: Device) -> Result<Detector> {
    match path {
        // Errors name the file themselves where it matters (I/O, format); a device error is about the device.
        Some(p) => Ok(Detector::from_file(p, device)?),
        None => Ok(Detector::from_bytes(DEFAULT, device)?),
    }
}
