//! Other thermal cameras than the one the simulator renders through (`utm simulate --conditions
//! camera`): per frame a camera drawn from the kinds users point utm through, so that a model
//! stops learning one camera's look. What changes from camera to camera and is drawn here:
//!
//! - the sensor: 640x512, 320x256 or 160x120 pixels (a Boson or a HIKMicro, a Lepton 3.5, a
//!   Lepton 2). The scene is rendered at 640x512, averaged over the sensor's larger pixels, noised
//!   there, and scaled back up bilinearly, as a detector sees a small frame after its letterbox;
//! - the optics' blur (a Gaussian of 0.4-1.6 pixels of the 640-wide frame, cheap lenses and
//!   focus), the vignetting (0-1.2 K darker corners) and the noise (NETD 30-80 mK, column
//!   offsets up to 0.05 K);
//! - the palette the camera saves: white-hot, or black-hot (three frames in ten), which a user
//!   may feed without saying so;
//! - the file: a JPEG of quality 50-95 for half of the cameras (what phone-attached and
//!   networked cameras save), else lossless.
//!
//! The lens's field of view stays the rig's (its calibration is the dataset's).

use image::codecs::jpeg::JpegEncoder;
use image::GrayImage;

use super::geom::{HEIGHT, WIDTH};
use super::rand::Rng;
use super::render::separable_blur;

/// The sensors a camera is drawn with (width, height).
pub const SENSORS: [(u32, u32); 3] = [(640, 512), (320, 256), (160, 120)];

/// One drawn camera, recorded in `meta/NAME.json` (`"camera"`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Sensor pixels (one of [`SENSORS`]).
    pub sensor: (u32, u32),
    /// Gaussian blur of the optics, sigma in pixels of the 640 x 512 frame.
    pub blur: f64,
    /// Noise equivalent temperature difference, kelvin.
    pub netd: f64,
    /// How much colder the corners read than the centre, kelvin.
    pub vignette: f64,
    /// The saved frame is black-hot (hot dark).
    pub black_hot: bool,
    /// The saved frame's JPEG quality, or None for a lossless file.
    pub jpeg: Option<u8>,
}

impl Camera {
    /// A camera drawn from the kinds above.
    pub fn draw(rng: &mut Rng) -> Camera {
        let sensor = SENSORS[rng.weighted(&[0.4, 0.35, 0.25])];
        Camera {
            sensor,
            blur: rng.range(0.4, 1.6),
            netd: rng.range(0.03, 0.08),
            vignette: rng.range(0.0, 1.2),
            black_hot: rng.chance(0.3),
            jpeg: rng.chance(0.5).then(|| rng.int(50, 95) as u8),
        }
    }

    /// The camera as `meta/NAME.json` records it.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "sensor": [self.sensor.0, self.sensor.1], "blur": self.blur, "netd_mk": self.netd * 1000.0,
            "vignette": self.vignette, "palette": if self.black_hot { "black_hot" } else { "white_hot" },
            "jpeg_quality": self.jpeg,
        })
    }

    /// The camera's 16-bit counts (centikelvin, 640 x 512) of the scene's temperatures `temp`.
    pub fn sensor_counts(&self, temp: &[f64], rng: &mut Rng) -> Vec<u16> {
        let (w, h) = (WIDTH as usize, HEIGHT as usize);
        let blurred = gaussian(temp, w, h, self.blur);
        let (sw, sh) = (self.sensor.0 as usize, self.sensor.1 as usize);
        let mut small = area_resample(&blurred, w, h, sw, sh);
        let columns: Vec<f64> = (0..sw).map(|_| 0.05 * rng.normal()).collect();
        let (cx, cy) = (sw as f64 / 2.0, sh as f64 / 2.0);
        for (i, t) in small.iter_mut().enumerate() {
            let (x, y) = ((i % sw) as f64 + 0.5, (i / sw) as f64 + 0.5);
            let r2 = ((x - cx) / cx).powi(2) + ((y - cy) / cy).powi(2);
            *t += -self.vignette * 0.5 * r2 + self.netd * rng.normal() + columns[i % sw];
        }
        bilinear(&small, sw, sh, w, h).iter().map(|t| ((t + 273.15) * 100.0).round().clamp(0.0, 65535.0) as u16).collect()
    }

    /// The 8-bit frame as the camera saves it: inverted when black-hot, through its JPEG.
    pub fn save(&self, grey: GrayImage) -> GrayImage {
        let mut grey = grey;
        if self.black_hot {
            image::imageops::invert(&mut grey);
        }
        match self.jpeg {
            Some(q) => jpeg_round_trip(&grey, q),
            None => grey,
        }
    }
}

/// `src` (`w` x `h`) blurred by a separable Gaussian of `sigma` pixels, edges clamped.
fn gaussian(src: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let r = (2.5 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let total: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|v| v / total).collect();
    separable_blur(src, w, h, &k)
}

/// `src` (`w` x `h`) averaged onto a `sw` x `sh` grid: each target pixel the mean of the source
/// area it covers, partial pixels weighted by their overlap.
pub fn area_resample(src: &[f64], w: usize, h: usize, sw: usize, sh: usize) -> Vec<f64> {
    let (fx, fy) = (w as f64 / sw as f64, h as f64 / sh as f64);
    // The overlap of source pixel i with target pixel t's span [t f, (t + 1) f).
    let spans = |n: usize, f: f64, len: usize| -> Vec<Vec<(usize, f64)>> {
        (0..n)
            .map(|t| {
                let (a, b) = (t as f64 * f, (t + 1) as f64 * f);
                (a.floor() as usize..(b.ceil() as usize).min(len))
                    .map(|i| (i, (b.min(i as f64 + 1.0) - a.max(i as f64)) / f))
                    .filter(|(_, wgt)| *wgt > 0.0)
                    .collect()
            })
            .collect()
    };
    let (xs, ys) = (spans(sw, fx, w), spans(sh, fy, h));
    let mut out = vec![0.0; sw * sh];
    for (ty, yspan) in ys.iter().enumerate() {
        for (tx, xspan) in xs.iter().enumerate() {
            let mut acc = 0.0;
            for &(y, wy) in yspan {
                for &(x, wx) in xspan {
                    acc += wy * wx * src[y * w + x];
                }
            }
            out[ty * sw + tx] = acc;
        }
    }
    out
}

/// `src` (`sw` x `sh`) scaled to `w` x `h` bilinearly, pixel centres aligned.
pub fn bilinear(src: &[f64], sw: usize, sh: usize, w: usize, h: usize) -> Vec<f64> {
    let coord = |t: usize, n: usize, sn: usize| -> (usize, usize, f64) {
        let s = ((t as f64 + 0.5) * sn as f64 / n as f64 - 0.5).clamp(0.0, (sn - 1) as f64);
        let i = (s.floor() as usize).min(sn - 1);
        (i, (i + 1).min(sn - 1), s - i as f64)
    };
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        let (y0, y1, fy) = coord(y, h, sh);
        for x in 0..w {
            let (x0, x1, fx) = coord(x, w, sw);
            let top = src[y0 * sw + x0] * (1.0 - fx) + src[y0 * sw + x1] * fx;
            let bottom = src[y1 * sw + x0] * (1.0 - fx) + src[y1 * sw + x1] * fx;
            out[y * w + x] = top * (1.0 - fy) + bottom * fy;
        }
    }
    out
}

/// `grey` through a JPEG of quality `q` and back.
fn jpeg_round_trip(grey: &GrayImage, q: u8) -> GrayImage {
    let mut bytes = Vec::new();
    let encoded = JpegEncoder::new_with_quality(&mut bytes, q).encode_image(grey);
    let decoded = encoded.ok().and_then(|()| image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg).ok());
    // Encoding an in-memory 8-bit frame cannot fail; were it to, the lossless frame is kept.
    decoded.map(|img| img.to_luma8()).filter(|g| g.dimensions() == grey.dimensions()).unwrap_or_else(|| grey.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    #[test]
    fn resampling_keeps_the_mean_and_a_flat_field() {
        let (w, h) = (64, 48);
        let src: Vec<f64> = (0..w * h).map(|i| ((i * 37) % 101) as f64).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        for (sw, sh) in [(16, 12), (20, 15), (64, 48), (7, 5)] {
            let small = area_resample(&src, w, h, sw, sh);
            assert!((mean(&small) - mean(&src)).abs() < 1e-9, "{sw}x{sh}: the area average keeps the mean");
        }
        let flat = vec![3.25; 20 * 15];
        assert!(bilinear(&flat, 20, 15, w, h).iter().all(|v| (v - 3.25).abs() < 1e-12));
        assert!(gaussian(&vec![1.0; w * h], w, h, 1.3).iter().all(|v| (v - 1.0).abs() < 1e-12));
        // The identity grid is the identity.
        assert_eq!(area_resample(&src, w, h, w, h), src);
    }

    #[test]
    fn a_camera_saves_black_hot_and_jpeg_as_drawn() {
        let grey = GrayImage::from_fn(40, 30, |x, y| Luma([((x * 5 + y * 3) % 256) as u8]));
        let cam = Camera { sensor: (160, 120), blur: 1.0, netd: 0.05, vignette: 0.5, black_hot: true, jpeg: None };
        assert!(cam.save(grey.clone()).pixels().zip(grey.pixels()).all(|(a, b)| a.0[0] == 255 - b.0[0]));
        let lossy = Camera { black_hot: false, jpeg: Some(60), ..cam }.save(grey.clone());
        assert_eq!(lossy.dimensions(), grey.dimensions());
        let err = lossy.pixels().zip(grey.pixels()).map(|(a, b)| (i32::from(a.0[0]) - i32::from(b.0[0])).abs()).max().unwrap();
        assert!(err > 0 && err < 40, "a JPEG of quality 60 changes the frame a little: {err}");
        assert_eq!(cam.json()["palette"], "black_hot");
        assert_eq!(cam.json()["sensor"], serde_json::json!([160, 120]));
    }

    #[test]
    fn a_small_sensor_loses_detail_a_large_one_keeps() {
        // A 2-pixel warm stripe: the 640-wide sensor keeps its peak, the 160-wide one spreads it.
        let (w, h) = (WIDTH as usize, HEIGHT as usize);
        let temp: Vec<f64> = (0..w * h).map(|i| if (i % w) / 2 == 100 { 35.0 } else { 20.0 }).collect();
        let peak = |sensor| {
            let cam = Camera { sensor, blur: 0.4, netd: 0.0, vignette: 0.0, black_hot: false, jpeg: None };
            let counts = cam.sensor_counts(&temp, &mut Rng::for_frame(1, 2));
            f64::from(*counts.iter().max().unwrap()) / 100.0 - 273.15
        };
        let (big, small) = (peak((640, 512)), peak((160, 120)));
        assert!(big > 32.0 && small < 28.0, "peak 640: {big:.2} C, 160: {small:.2} C");
    }
}
