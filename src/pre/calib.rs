//! The thermal-radar calibration file (JSON) and the radar-to-depth-image projection of docs/model.md
//! section 5: `(u, v, 1)^T = (1 / z_c) K T (x, y, z, 1)^T`.
//!
//! ```json
//! {
//!   "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
//!   "T": [[r11, r12, r13, tx], [r21, r22, r23, ty], [r31, r32, r33, tz]],
//!   "image_size": [640, 512],
//!   "max_range": 10.0,
//!   "thermal_range": [lo, hi]
//! }
//! ```
//! `K` is the thermal camera's intrinsic matrix (pixels, OpenCV convention: pixel centres at integer
//! coordinates), `T` the radar-to-camera extrinsics (metres, rotation part orthonormal), `image_size`
//! the thermal frame's width and height, `max_range` the camera-frame depth in metres that maps to 1.0,
//! and `thermal_range` (optional) the raw 16-bit counts that map to 0 and 255.

use std::path::Path;

use nalgebra::{Matrix3, Matrix3x4, Vector4};
use serde::Deserialize;

use crate::error::{Result, UtmError};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibFile {
    #[serde(rename = "K")]
    k: Vec<Vec<f64>>,
    #[serde(rename = "T")]
    t: Vec<Vec<f64>>,
    image_size: [u32; 2],
    max_range: f64,
    #[serde(default)]
    thermal_range: Option<[f64; 2]>,
}

/// The depth scale a calibration without one takes (a bag cannot carry it): 12 m, the range the
/// shipped weights were trained with.
pub const DEFAULT_MAX_RANGE: f64 = 12.0;

/// A validated calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// `K`: the thermal camera's 3x3 intrinsic matrix, in pixels.
    pub k: Matrix3<f64>,
    /// `T`: the 3x4 radar-to-camera extrinsics `[R | t]`, translation in metres.
    pub t: Matrix3x4<f64>,
    /// Thermal frame width, in pixels (`image_size[0]`).
    pub width: u32,
    /// Thermal frame height, in pixels (`image_size[1]`).
    pub height: u32,
    /// The camera-frame depth that maps to 1.0, in metres.
    pub max_range: f64,
    /// The raw 16-bit thermal counts `(lo, hi)` that map to 0 and 255; `None`: each frame's own minimum and maximum.
    pub thermal_range: Option<(f64, f64)>,
}

fn matrix(path: &str, name: &str, rows: &[Vec<f64>], cols: usize) -> Result<Vec<f64>> {
    let bad = |reason: String| UtmError::Calibration { path: path.to_string(), reason };
    if rows.len() != 3 || rows.iter().any(|r| r.len() != cols) {
        return Err(bad(format!("{name} must be 3x{cols}, got {} rows", rows.len())));
    }
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    if flat.iter().any(|v| !v.is_finite()) {
        return Err(bad(format!("{name} holds a non-finite value")));
    }
    Ok(flat)
}

impl Calibration {
    /// A warning when this calibration maps depth to the radar channel otherwise than a network
    /// trained with `max_range` `trained` metres read it, else None: every return would reach the
    /// network at depths it never saw, and nothing else would say so.
    pub fn depth_scale_warning(&self, trained: f64) -> Option<String> {
        ((self.max_range - trained).abs() > 1e-6 * trained).then(|| {
            format!(
                "this checkpoint's radar channel was trained with max_range {trained} m and the calibration says {} m: its depths reach the network at {:.2} times the scale it learnt (set max_range to {trained})",
                self.max_range,
                trained / self.max_range
            )
        })
    }

    /// Parse and validate calibration JSON; `path` names the source in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self> {
        let bad = |reason: String| UtmError::Calibration { path: path.to_string(), reason };
        let f: CalibFile = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let k = Matrix3::from_row_slice(&matrix(path, "K", &f.k, 3)?);
        let t = Matrix3x4::from_row_slice(&matrix(path, "T", &f.t, 4)?);
        let [width, height] = f.image_size;
        let thermal_range = match f.thermal_range {
            Some([lo, hi]) if lo.is_finite() && hi.is_finite() && hi > lo => Some((lo, hi)),
            Some(r) => return Err(bad(format!("thermal_range {r:?} must be [lo, hi] with hi > lo"))),
            None => None,
        };
        Calibration { k, t, width, height, max_range: f.max_range, thermal_range }.validated(path)
    }

    /// This calibration if it is physically valid (positive focal lengths and K's last row
    /// [0, 0, 1], a rotation in T, a positive image size and max_range, finite values); `source`
    /// names where it came from in the error.
    pub fn validated(self, source: &str) -> Result<Self> {
        let bad = |reason: String| Err(UtmError::Calibration { path: source.to_string(), reason });
        let (k, t) = (&self.k, &self.t);
        if k.iter().chain(t.iter()).any(|v| !v.is_finite()) {
            return bad("K or T holds a non-finite value".into());
        }
        if k[(0, 0)] <= 0.0 || k[(1, 1)] <= 0.0 || k[(2, 0)] != 0.0 || k[(2, 1)] != 0.0 || k[(2, 2)] != 1.0 {
            return bad("K must have positive focal lengths and last row [0, 0, 1]".into());
        }
        let r = t.fixed_view::<3, 3>(0, 0).into_owned();
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > 1e-3 || r.determinant() < 0.0 {
            return bad(format!("the rotation part of T is not a rotation (|R^T R - I| = {err:.2e})"));
        }
        if self.width == 0 || self.height == 0 {
            return bad("image_size must be positive".into());
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return bad(format!("max_range {} must be a positive number of metres", self.max_range));
        }
        Ok(self)
    }

    /// Read and validate a calibration file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| UtmError::io(path, e))?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// The pixel `(u, v)` and camera depth `z_c` of a radar point, when `z_c > 0`.
    pub fn project(&self, p: [f32; 3]) -> Option<(f64, f64, f64)> {
        let cam = self.t * Vector4::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]), 1.0);
        if cam.z <= 0.0 {
            return None;
        }
        let uvw = self.k * cam;
        Some((uvw.x / uvw.z, uvw.y / uvw.z, cam.z))
    }

    /// The radar depth image (row-major, `width * height`): each pixel holds the nearest point's
    /// camera depth scaled by `max_range` to [0, 1] (clamped), empty pixels 0. A point lands in pixel
    /// `(round(u), round(v))` when that lies inside the image.
    pub fn depth_image(&self, points: &[[f32; 3]]) -> Vec<f32> {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut nearest = vec![f64::INFINITY; w * h];
        for p in points {
            let Some((u, v, z)) = self.project(*p) else { continue };
            let (px, py) = (u.round(), v.round());
            if px < 0.0 || py < 0.0 || px >= w as f64 || py >= h as f64 {
                continue;
            }
            let i = py as usize * w + px as usize;
            nearest[i] = nearest[i].min(z);
        }
        nearest.iter().map(|z| if z.is_finite() { (z / self.max_range).min(1.0) as f32 } else { 0.0 }).collect()
    }
}
