//! Thermal-only detection through the C ABI: a thermal picture file (grey, 16-bit, or false
//! colour read back through a palette), an 8-bit grey buffer or a false-colour RGB buffer, each
//! entering the model with an empty radar channel, as a deployed UTM sees a frame when the radar
//! returns nothing (and as a thermal-only YOLOv5 reads any frame).

// The detection calls take the arguments the header promises, in its order.
#![allow(clippy::too_many_arguments)]

use std::ffi::{c_char, c_int};

use image::{Luma, Rgb};

use super::args;
use super::detector::{detect_into, picture, UtmDetection, UtmDetector};
use super::status::Failure;
use crate::pre::{Frame, ThermalInput};
use crate::Palette;

/// The `palette` argument: NULL is "auto".
///
/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn palette_arg(p: *const c_char) -> Result<Palette, Failure> {
    Ok(unsafe { args::optional_text(p, "palette") }?.unwrap_or("auto").parse()?)
}

/// Detect on a thermal picture file alone, with an empty radar channel: an 8-bit grey or
/// 16-bit PNG/TIFF/JPEG (16-bit counts mapped by the frame's own minimum and maximum), or a
/// false-colour picture turned back into grey through `palette` ("auto", "white-hot",
/// "black-hot", "spectra" or "iron"; NULL: "auto", which recognises the palette or falls back to
/// luma). Otherwise as `utm_detect_image`.
///
/// # Safety
/// As `utm_detect_image`, with `thermal_path` a NUL-terminated string and `palette` NULL or one.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detect_thermal(
    detector: *mut UtmDetector, thermal_path: *const c_char, palette: *const c_char, conf: f32, iou: f32, out: *mut UtmDetection, capacity: usize,
    count: *mut usize,
) -> c_int {
    let frame = || unsafe { Ok(Frame::from_thermal_input(&ThermalInput::Path(args::path(thermal_path, "thermal_path")?), None, palette_arg(palette)?)?) };
    unsafe { detect_into(detector, conf, iou, out, capacity, count, frame) }
}

/// Detect on an 8-bit grey thermal frame in memory (`width * height` levels, white hot, rows top
/// to bottom, no padding), with an empty radar channel. Otherwise as `utm_detect_image`.
///
/// # Safety
/// As `utm_detect_image`, with `grey` pointing to `width * height` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detect_thermal8(
    detector: *mut UtmDetector, grey: *const u8, width: u32, height: u32, conf: f32, iou: f32, out: *mut UtmDetection, capacity: usize, count: *mut usize,
) -> c_int {
    let frame = || Ok(Frame::from_thermal_input(&ThermalInput::Grey(unsafe { picture::<Luma<u8>>(grey, width, height, "grey") }?), None, Palette::Auto)?);
    unsafe { detect_into(detector, conf, iou, out, capacity, count, frame) }
}

/// Detect on a false-colour thermal picture in memory (`width * height * 3` RGB bytes, as a
/// camera's video output shows it), turned back into grey through `palette` (as in
/// `utm_detect_thermal`), with an empty radar channel. Otherwise as `utm_detect_image`.
///
/// # Safety
/// As `utm_detect_image`, with `rgb` pointing to `width * height * 3` bytes and `palette` NULL
/// or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detect_thermal_rgb(
    detector: *mut UtmDetector, rgb: *const u8, width: u32, height: u32, palette: *const c_char, conf: f32, iou: f32, out: *mut UtmDetection, capacity: usize,
    count: *mut usize,
) -> c_int {
    let frame = || {
        let palette = unsafe { palette_arg(palette) }?;
        let image = unsafe { picture::<Rgb<u8>>(rgb, width, height, "rgb") }?;
        Ok(Frame::from_thermal_input(&ThermalInput::Colour(image), None, palette)?)
    };
    unsafe { detect_into(detector, conf, iou, out, capacity, count, frame) }
}
