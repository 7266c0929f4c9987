//! Thermal frames: 8-bit grey frames are used as stored; 16-bit frames (radiometric counts) are
//! mapped to 8 bits linearly, from the calibration's `thermal_range` when given, else from the
//! frame's own minimum and maximum (what the camera's automatic gain does for its 8-bit output);
//! colour pictures (a camera's false-colour palette) are turned back into grey through their
//! [`Palette`]. JPEGs decode as libjpeg-turbo does, as for every other picture.

use std::path::Path;

use image::{DynamicImage, GrayImage};

use crate::error::{Result, UtmError};
use crate::pre::jpeg;
use crate::pre::palette::Palette;

/// Decode an image file (read once), naming the file in errors; JPEGs decode exactly as
/// libjpeg-turbo does.
pub fn open_image(path: &Path) -> Result<DynamicImage> {
    let bytes = std::fs::read(path).map_err(|e| UtmError::io(path, e))?;
    decode_image(&bytes, &path.display().to_string())
}

/// Decode a picture file's bytes (PNG, TIFF, JPEG; the format from its first bytes), naming it
/// `name` in errors: what a front end without files (a browser) hands in.
pub fn decode_image(bytes: &[u8], name: &str) -> Result<DynamicImage> {
    if jpeg::is_jpeg(bytes) {
        return Ok(DynamicImage::ImageRgb8(jpeg::decode_jpeg(bytes, name)?));
    }
    let bad = |reason: String| UtmError::Image { path: name.to_string(), reason };
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(|e| bad(e.to_string()))?;
    reader.decode().map_err(|e| bad(e.to_string()))
}

/// A thermal frame as 8-bit grey, hotter brighter: colour pictures through `palette`, grey ones
/// inverted when `palette` is black-hot.
pub fn thermal_to_gray(img: &DynamicImage, range: Option<(f64, f64)>, palette: Palette) -> GrayImage {
    let grey = match img {
        DynamicImage::ImageLuma8(g) => g.clone(),
        DynamicImage::ImageLumaA8(_) => img.to_luma8(),
        DynamicImage::ImageRgb8(c) => return palette.to_grey(c),
        DynamicImage::ImageRgba8(_) => return palette.to_grey(&img.to_rgb8()),
        _ => scale16(&img.to_luma16(), range),
    };
    let mut grey = grey;
    if palette == Palette::BlackHot {
        image::imageops::invert(&mut grey);
    }
    grey
}

/// 16-bit counts as 8-bit grey: linear from `range`, else from the frame's own minimum and maximum.
pub fn scale16(g: &image::ImageBuffer<image::Luma<u16>, Vec<u16>>, range: Option<(f64, f64)>) -> GrayImage {
    let (lo, hi) = range.unwrap_or_else(|| {
        let lo = g.as_raw().iter().copied().min().unwrap_or(0);
        let hi = g.as_raw().iter().copied().max().unwrap_or(0);
        (f64::from(lo), f64::from(hi))
    });
    let span = (hi - lo).max(f64::MIN_POSITIVE);
    let data = g.as_raw().iter().map(|v| ((f64::from(*v) - lo) / span * 255.0).round().clamp(0.0, 255.0) as u8).collect();
    GrayImage::from_raw(g.width(), g.height(), data).expect("same size")
}

/// Read a thermal frame (8- or 16-bit PNG or TIFF, or a JPEG) as 8-bit grey.
pub fn read_thermal(path: &Path, range: Option<(f64, f64)>, palette: Palette) -> Result<GrayImage> {
    Ok(thermal_to_gray(&open_image(path)?, range, palette))
}

/// A thermal frame as a front end receives it: what the CLI, the C ABI and Python each take in,
/// turned into 8-bit grey in one place ([`ThermalInput::to_grey`]).
#[derive(Clone, Debug)]
pub enum ThermalInput {
    /// A picture file: 8-bit grey, 16-bit counts (PNG/TIFF), or false colour read through the palette.
    Path(std::path::PathBuf),
    /// 8-bit grey levels, white hot.
    Grey(GrayImage),
    /// 16-bit radiometric counts, mapped to 8 bits by the given range, else the frame's own extremes.
    Counts(image::ImageBuffer<image::Luma<u16>, Vec<u16>>),
    /// A false-colour picture as a camera's video output shows it, read back through the palette.
    Colour(image::RgbImage),
}

impl ThermalInput {
    /// The frame as 8-bit grey: counts mapped by `range` (a calibration's `thermal_range`) or
    /// their own minimum and maximum, colours read through `palette`.
    pub fn to_grey(&self, range: Option<(f64, f64)>, palette: Palette) -> Result<GrayImage> {
        Ok(match self {
            ThermalInput::Path(p) => read_thermal(p, range, palette)?,
            ThermalInput::Grey(g) => g.clone(),
            ThermalInput::Counts(c) => scale16(c, range),
            ThermalInput::Colour(rgb) => palette.to_grey(rgb),
        })
    }
}
