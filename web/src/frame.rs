//! Frames as a page has them: a dropped file's bytes (a pseudo-RGB picture, or a thermal frame in
//! any palette, with or without a radar cloud and its calibration), a canvas's `ImageData`, or
//! 16-bit radiometric counts.

use std::rc::Rc;

use image::{DynamicImage, GrayImage, ImageBuffer, Luma, RgbImage};
use utm::pre::thermal::{decode_image, scale16, thermal_to_gray};
use utm::pre::{pointcloud, Calibration, Palette};
use wasm_bindgen::prelude::*;

use crate::js_err;

/// One frame to detect on.
#[wasm_bindgen]
pub struct Frame {
    pub(crate) inner: Rc<utm::Frame>,
}

/// A radar cloud and the calibration that projects it.
type Radar = (Vec<[f32; 3]>, Calibration);

/// The radar half of a frame: a CSV/PCD cloud's bytes (the format from `name`'s extension) and a
/// calibration JSON.
fn radar(points: Option<Vec<u8>>, points_name: Option<String>, calib: Option<String>) -> Result<Option<Radar>, JsError> {
    match (points, calib) {
        (None, None) => Ok(None),
        (Some(p), Some(c)) => {
            let name = points_name.unwrap_or_else(|| "points.csv".into());
            let pts = pointcloud::parse_points(&p, &name).map_err(js_err)?;
            Ok(Some((pts, Calibration::from_json(&c, "calibration").map_err(js_err)?)))
        }
        (Some(_), None) => Err(JsError::new("a radar point cloud needs its calibration (calib JSON) to be projected")),
        (None, Some(_)) => Err(JsError::new("a calibration was given without a radar point cloud")),
    }
}

fn palette(name: Option<String>) -> Result<Palette, JsError> {
    name.as_deref().unwrap_or("auto").parse::<Palette>().map_err(js_err)
}

/// A thermal frame (8-bit grey) with an empty radar channel, or with `radar` projected into it.
fn sensors(grey: impl Fn(Option<(f64, f64)>) -> GrayImage, radar: Option<Radar>) -> Result<utm::Frame, JsError> {
    match radar {
        None => Ok(utm::Frame::from_thermal(&grey(None))),
        Some((pts, calib)) => utm::Frame::from_sensors(&grey(calib.thermal_range), &pts, &calib).map_err(js_err),
    }
}

#[wasm_bindgen]
impl Frame {
    /// A picture file used as the network sees it (PNG, TIFF, JPEG): a pseudo-RGB frame of the
    /// dataset (R radar depth, G = B thermal) or, for a plain YOLOv5, a photo.
    #[wasm_bindgen(js_name = fromPicture)]
    pub fn from_picture(bytes: &[u8], name: &str) -> Result<Frame, JsError> {
        let img = decode_image(bytes, name).map_err(js_err)?;
        Ok(Frame { inner: Rc::new(utm::Frame::from_image(&img)) })
    }

    /// A thermal picture file (8-bit grey, 16-bit counts, or false colour read back through
    /// `palette`: auto, white-hot, black-hot, iron, spectra), alone or with a radar cloud
    /// (CSV or PCD bytes, `pointsName` giving the format) and its calibration JSON.
    #[wasm_bindgen(js_name = fromThermal)]
    pub fn from_thermal(
        bytes: &[u8], name: &str, palette_name: Option<String>, points: Option<Vec<u8>>, points_name: Option<String>, calib: Option<String>,
    ) -> Result<Frame, JsError> {
        let img = decode_image(bytes, name).map_err(js_err)?;
        let palette = palette(palette_name)?;
        let frame = sensors(|range| thermal_to_gray(&img, range, palette), radar(points, points_name, calib)?)?;
        Ok(Frame { inner: Rc::new(frame) })
    }

    /// Whether a picture file looks like a pseudo-RGB frame of the dataset: colour, G = B at every
    /// pixel and R (the radar depth) differing somewhere. A grey thermal frame has R = G = B, a
    /// false-colour one G != B; the page's "auto" reads the file as this says.
    #[wasm_bindgen(js_name = isPseudoRgb)]
    pub fn is_pseudo_rgb(bytes: &[u8], name: &str) -> Result<bool, JsError> {
        let img = decode_image(bytes, name).map_err(js_err)?;
        let DynamicImage::ImageRgb8(rgb) = img else { return Ok(false) };
        let gb_equal = rgb.pixels().all(|p| p[1] == p[2]);
        Ok(gb_equal && rgb.pixels().any(|p| p[0] != p[1]))
    }

    /// A canvas's pixels (`ImageData.data`, RGBA, `width * height * 4` bytes) as a picture; alpha
    /// is ignored.
    #[wasm_bindgen(js_name = fromImageData)]
    pub fn from_image_data(rgba: &[u8], width: u32, height: u32) -> Result<Frame, JsError> {
        let n = width as usize * height as usize;
        if width == 0 || height == 0 || rgba.len() != 4 * n {
            return Err(JsError::new(&format!("ImageData of {width}x{height} must hold {} bytes, not {}", 4 * n, rgba.len())));
        }
        let rgb: Vec<u8> = rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        let img = RgbImage::from_raw(width, height, rgb).ok_or_else(|| JsError::new("ImageData size"))?;
        Ok(Frame { inner: Rc::new(utm::Frame::from_image(&DynamicImage::ImageRgb8(img))) })
    }

    /// 16-bit radiometric counts (`width * height`, row by row), mapped to 8 bits by the
    /// calibration's `thermal_range` when given, else by the frame's own extremes.
    #[wasm_bindgen(js_name = fromThermal16)]
    pub fn from_thermal16(
        counts: &[u16], width: u32, height: u32, points: Option<Vec<u8>>, points_name: Option<String>, calib: Option<String>,
    ) -> Result<Frame, JsError> {
        let n = width as usize * height as usize;
        if width == 0 || height == 0 || counts.len() != n {
            return Err(JsError::new(&format!("a {width}x{height} thermal frame holds {n} counts, not {}", counts.len())));
        }
        let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(width, height, counts.to_vec()).ok_or_else(|| JsError::new("thermal16 size"))?;
        let frame = sensors(|range| scale16(&img, range), radar(points, points_name, calib)?)?;
        Ok(Frame { inner: Rc::new(frame) })
    }

    /// The frame as the network sees it, as RGBA bytes for a canvas (`width * height * 4`).
    pub fn rgba(&self) -> Vec<u8> {
        self.inner.picture().pixels().flat_map(|p| [p[0], p[1], p[2], 255]).collect()
    }

    /// The frame's width in pixels.
    #[wasm_bindgen(getter)]
    pub fn width(&self) -> u32 {
        self.inner.picture().width()
    }

    /// The frame's height in pixels.
    #[wasm_bindgen(getter)]
    pub fn height(&self) -> u32 {
        self.inner.picture().height()
    }
}
