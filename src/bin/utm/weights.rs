//! The checkpoint a command runs: `--weights`, else the shipped one built into the library
//! ([`utm::shipped`]).

use std::path::Path;

use anyhow::Result;
use utm::{Detector, Device};

pub use utm::shipped::{UTM_UGF as DEFAULT, UTM_UGF_NAME as DEFAULT_NAME};

/// A detector from `path`, or from the shipped checkpoint when `path` is None.
pub fn detector(path: Option<&Path>, device: Device) -> Result<Detector> {
    match path {
        // Errors name the file themselves where it matters (I/O, format); a device error is about the device.
        Some(p) => Ok(Detector::from_file(p, device)?),
        None => Ok(Detector::shipped(device)?),
    }
}
