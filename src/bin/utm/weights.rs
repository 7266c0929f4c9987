//! The shipped default checkpoint (`weights/utm-ugf.safetensors`, trained by the project on its
//! simulated data; see weights/README.md), built into the binary so `utm detect` and `utm eval`
//! work without `--weights` from anywhere.

use std::path::Path;

use anyhow::{Context, Result};
use utm::{Detector, Device};

/// What `--weights` defaults to, as shown in messages.
pub const DEFAULT_NAME: &str = "the shipped weights/utm-ugf.safetensors";

/// The shipped checkpoint's bytes.
pub static DEFAULT: &[u8] = include_bytes!("../../../weights/utm-ugf.safetensors");

/// A detector from `path`, or from the shipped checkpoint when `path` is None.
pub fn detector(path: Option<&Path>, device: Device) -> Result<Detector> {
    match path {
        Some(p) => Detector::from_file(p, device).with_context(|| format!("loading {}", p.display())),
        None => Detector::from_bytes(DEFAULT, device).with_context(|| format!("loading {DEFAULT_NAME}")),
    }
}
