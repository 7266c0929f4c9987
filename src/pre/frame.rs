//! A frame to detect on: a picture (a photo for plain YOLOv5, a pseudo-RGB image for UTM with
//! channel 0 radar and 1-2 thermal) or a ready network input tensor.

use std::path::Path;

use image::{DynamicImage, GrayImage, ImageBuffer, Luma, Rgb, RgbImage};

use crate::error::{Result, UtmError};
use crate::pre::calib::Calibration;
use crate::pre::letterbox::{letterbox_geometry, letterbox_with, Letterbox, RadarResize};
use crate::pre::palette::Palette;
use crate::pre::thermal::ThermalInput;
use crate::pre::{pointcloud, thermal};
use crate::tensor::Tensor;

/// The input of one detection.
#[derive(Clone, Debug)]
pub enum Frame {
    /// An 8-bit RGB picture, letterboxed at detection time.
    Picture(RgbImage),
    /// A network input (1, 3, H, W) in [0, 1], used as is.
    Tensor(Tensor),
}

impl Frame {
    /// A frame from a decoded image (converted to 8-bit RGB).
    pub fn from_image(img: &DynamicImage) -> Self {
        Frame::Picture(img.to_rgb8())
    }

    /// A frame from an image file (PNG, JPEG, TIFF); JPEGs decode exactly as libjpeg-turbo does.
    pub fn from_path(path: &Path) -> Result<Self> {
        Ok(Self::from_image(&thermal::open_image(path)?))
    }

    /// A frame from a ready tensor (1, 3, H, W) of finite values.
    pub fn from_tensor(t: Tensor) -> Result<Self> {
        match t.shape() {
            [1, 3, h, w] if *h > 0 && *w > 0 => {}
            s => return Err(UtmError::Input(format!("a frame tensor must be (1, 3, H, W), got {s:?}"))),
        }
        if t.data().iter().any(|v| !v.is_finite()) {
            return Err(UtmError::Input("the frame tensor holds a non-finite value".into()));
        }
        Ok(Frame::Tensor(t))
    }

    /// The pseudo-RGB frame of the dataset from sensor data: R = the radar depth image projected
    /// through `calib`, G = B = the 8-bit thermal frame.
    pub fn from_sensors(thermal: &GrayImage, points: &[[f32; 3]], calib: &Calibration) -> Result<Self> {
        if (thermal.width(), thermal.height()) != (calib.width, calib.height) {
            return Err(UtmError::Input(format!(
                "thermal frame is {}x{}, the calibration's image_size is {}x{}",
                thermal.width(),
                thermal.height(),
                calib.width,
                calib.height
            )));
        }
        let depth = calib.depth_image(points);
        Ok(pseudo_rgb(thermal, |i| (depth[i] * 255.0).round().clamp(0.0, 255.0) as u8))
    }

    /// A thermal-only frame: G = B = `thermal`, the radar channel empty (what UTM sees when the
    /// radar returns nothing; a thermal-only detector reads the same frame).
    pub fn from_thermal(thermal: &GrayImage) -> Self {
        pseudo_rgb(thermal, |_| 0)
    }

    /// [`Frame::from_thermal`] from a thermal picture file (grey or 16-bit PNG/TIFF, or a
    /// false-colour picture read through `palette`).
    pub fn from_thermal_path(path: &Path, palette: Palette) -> Result<Self> {
        Ok(Self::from_thermal(&thermal::read_thermal(path, None, palette)?))
    }

    /// [`Frame::from_sensors`] with a 16-bit thermal frame (radiometric counts), mapped to 8 bits
    /// by the calibration's `thermal_range`, else by the frame's own minimum and maximum.
    pub fn from_sensors16(thermal: &ImageBuffer<Luma<u16>, Vec<u16>>, points: &[[f32; 3]], calib: &Calibration) -> Result<Self> {
        Self::from_sensors(&thermal::scale16(thermal, calib.thermal_range), points, calib)
    }

    /// A thermal frame as a front end received it, alone (an empty radar channel, as
    /// [`Frame::from_thermal`]) or with radar `points` projected through `calib` (as
    /// [`Frame::from_sensors`]; 16-bit counts then map by the calibration's `thermal_range`).
    pub fn from_thermal_input(thermal: &ThermalInput, radar: Option<(&[[f32; 3]], &Calibration)>, palette: Palette) -> Result<Self> {
        match radar {
            None => Ok(Self::from_thermal(&thermal.to_grey(None, palette)?)),
            Some((points, calib)) => Self::from_sensors(&thermal.to_grey(calib.thermal_range, palette)?, points, calib),
        }
    }

    /// [`Frame::from_sensors`] from files: a thermal picture (its colours read through `palette`),
    /// a CSV/PCD point cloud, a calibration JSON.
    pub fn from_sensor_files(thermal_path: &Path, radar_path: &Path, calib_path: &Path, palette: Palette) -> Result<Self> {
        Self::from_calibrated_files(thermal_path, Some(radar_path), &Calibration::from_file(calib_path)?, palette)
    }

    /// [`Frame::from_sensors`] from a thermal picture and a CSV/PCD point cloud (None: an empty
    /// radar channel) projected through a calibration already read.
    pub fn from_calibrated_files(thermal_path: &Path, radar_path: Option<&Path>, calib: &Calibration, palette: Palette) -> Result<Self> {
        let gray = thermal::read_thermal(thermal_path, calib.thermal_range, palette)?;
        let points = match radar_path {
            Some(p) => pointcloud::read_points(p)?,
            None => Vec::new(),
        };
        Self::from_sensors(&gray, &points, calib)
    }

    /// The network input's (height, width) for [`Frame::to_input`] with the same arguments, found
    /// without allocating anything.
    pub fn input_hw(&self, size: u32, stride: u32) -> (usize, usize) {
        match self {
            Frame::Tensor(t) => (t.shape()[2], t.shape()[3]),
            Frame::Picture(img) => {
                let (w, h) = letterbox_geometry(img.width(), img.height(), size, stride).input;
                (h as usize, w as usize)
            }
        }
    }

    /// The network input for a model of largest stride `stride` at nominal size `size`, with the
    /// letterbox that maps its boxes back to this frame's pixels.
    /// `radar`: how channel 0 is resized (UTM checkpoints say which in their metadata).
    pub fn to_input(&self, size: u32, stride: u32, radar: RadarResize) -> Result<(Tensor, Letterbox)> {
        match self {
            Frame::Tensor(t) => {
                let (h, w) = (t.shape()[2] as u32, t.shape()[3] as u32);
                Ok((t.clone(), Letterbox::identity(w, h)))
            }
            Frame::Picture(img) => {
                let (boxed, lb) = letterbox_with(img, size, stride, radar);
                Ok((image_to_tensor(&boxed), lb))
            }
        }
    }

    /// This frame with its radar channel (0) emptied: what UTM sees when the radar returns nothing.
    pub fn without_radar(self) -> Self {
        match self {
            Frame::Picture(mut img) => {
                img.pixels_mut().for_each(|p| p.0[0] = 0);
                Frame::Picture(img)
            }
            Frame::Tensor(t) => {
                let plane = t.shape()[2] * t.shape()[3];
                let (shape, mut data) = (t.shape().to_vec(), t.data().to_vec());
                data[..plane].iter_mut().for_each(|v| *v = 0.0);
                Frame::Tensor(Tensor::new(shape, data).expect("same shape"))
            }
        }
    }

    /// The frame as a picture (a tensor frame is rendered back to 8 bits).
    pub fn picture(&self) -> RgbImage {
        match self {
            Frame::Picture(img) => img.clone(),
            Frame::Tensor(t) => tensor_to_image(t),
        }
    }
}

/// The pseudo-RGB picture: R = `radar(pixel index)`, G = B = `thermal`.
fn pseudo_rgb(thermal: &GrayImage, radar: impl Fn(usize) -> u8) -> Frame {
    let mut img = RgbImage::new(thermal.width(), thermal.height());
    for (i, (px, t)) in img.pixels_mut().zip(thermal.as_raw()).enumerate() {
        *px = Rgb([radar(i), *t, *t]);
    }
    Frame::Picture(img)
}

/// (1, 3, H, W) with `v / 255`, channels in R, G, B order.
pub fn image_to_tensor(img: &RgbImage) -> Tensor {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut data = vec![0.0f32; 3 * w * h];
    for (i, px) in img.pixels().enumerate() {
        for c in 0..3 {
            data[c * w * h + i] = f32::from(px.0[c]) / 255.0;
        }
    }
    Tensor::new(vec![1, 3, h, w], data).expect("sized")
}

/// The inverse of [`image_to_tensor`], rounding and clamping to 8 bits.
pub fn tensor_to_image(t: &Tensor) -> RgbImage {
    let (h, w) = (t.shape()[2], t.shape()[3]);
    let d = t.data();
    RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let i = y as usize * w + x as usize;
        Rgb([0, 1, 2].map(|c| (d[c * w * h + i] * 255.0).round().clamp(0.0, 255.0) as u8))
    })
}
