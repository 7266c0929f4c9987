//! YOLOv5's letterbox (docs/model.md section 5): scale to fit `size`, bilinear resize, pad to the next
//! multiple of the stride with value 114, and the map from network pixels back to image pixels.

use image::{Rgb, RgbImage};

use crate::post::Box2;
use crate::pre::resize::resize_linear;

/// The grey YOLOv5 pads with.
pub const PAD_VALUE: u8 = 114;

/// How an image was letterboxed, to map boxes back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Letterbox {
    /// Original image width and height.
    pub orig: (u32, u32),
    /// Network input width and height.
    pub input: (u32, u32),
    /// Resized (unpadded) width and height.
    pub resized: (u32, u32),
    /// Left padding in pixels.
    pub left: u32,
    /// Top padding in pixels.
    pub top: u32,
}

impl Letterbox {
    /// The identity: the image is the network input.
    pub fn identity(w: u32, h: u32) -> Self {
        Letterbox { orig: (w, h), input: (w, h), resized: (w, h), left: 0, top: 0 }
    }

    /// The scale and padding YOLOv5's `scale_boxes` uses to map back.
    fn gain_pad(&self) -> (f32, f32, f32) {
        let (w0, h0) = (f64::from(self.orig.0), f64::from(self.orig.1));
        let (w1, h1) = (f64::from(self.input.0), f64::from(self.input.1));
        let gain = (h1 / h0).min(w1 / w0);
        let px = ((w1 - w0 * gain) / 2.0 - 0.1).round_ties_even();
        let py = ((h1 - h0 * gain) / 2.0 - 0.1).round_ties_even();
        (gain as f32, px as f32, py as f32)
    }

    /// A box in network pixels mapped to image pixels, clipped to the image.
    pub fn to_image(&self, b: &Box2) -> Box2 {
        let (gain, px, py) = self.gain_pad();
        let (w, h) = (self.orig.0 as f32, self.orig.1 as f32);
        Box2 {
            x1: ((b.x1 - px) / gain).clamp(0.0, w),
            y1: ((b.y1 - py) / gain).clamp(0.0, h),
            x2: ((b.x2 - px) / gain).clamp(0.0, w),
            y2: ((b.y2 - py) / gain).clamp(0.0, h),
            ..*b
        }
    }
}

/// The geometry of YOLOv5's `letterbox(auto=True)` for a `w x h` image, a network of nominal size
/// `size` and largest stride `stride`: the input's sides are multiples of `stride`. `size` is first
/// rounded up to a multiple of `stride`, as YOLOv5's `check_img_size` does. Nothing is allocated.
pub fn letterbox_geometry(w: u32, h: u32, size: u32, stride: u32) -> Letterbox {
    let stride = stride.max(1);
    let size = size.max(1).div_ceil(stride) * stride;
    let (wf, hf) = (f64::from(w), f64::from(h));
    let r = (f64::from(size) / hf).min(f64::from(size) / wf);
    let nw = ((wf * r).round_ties_even() as u32).max(1);
    let nh = ((hf * r).round_ties_even() as u32).max(1);
    let dw = f64::from((size - nw.min(size)) % stride) / 2.0;
    let dh = f64::from((size - nh.min(size)) % stride) / 2.0;
    let top = (dh - 0.1).round_ties_even().max(0.0) as u32;
    let bottom = (dh + 0.1).round_ties_even() as u32;
    let left = (dw - 0.1).round_ties_even().max(0.0) as u32;
    let right = (dw + 0.1).round_ties_even() as u32;
    Letterbox { orig: (w, h), input: (nw + left + right, nh + top + bottom), resized: (nw, nh), left, top }
}

/// How the letterbox resizes a UTM frame's radar channel (0), a sparse image of point depths.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RadarResize {
    /// Bilinear, as the other channels (docs/model.md section 5): a point's value is spread over and
    /// averaged with its empty neighbours, so it fades as the input shrinks.
    #[default]
    Bilinear,
    /// Each non-empty pixel `(x, y)` of a `w x h` frame moves to the resized pixel
    /// `(floor((x + 0.5) nw / w), floor((y + 0.5) nh / h))`, the nearest depth (smallest non-zero
    /// value) winning: a radar point stays one pixel of its own depth at every input size.
    NearestDepth,
}

impl RadarResize {
    /// Every value `radar_resize` metadata may take.
    pub const NAMES: [&'static str; 2] = ["bilinear", "nearest_depth"];

    /// The resize a `radar_resize` metadata value names.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "bilinear" => Some(RadarResize::Bilinear),
            "nearest_depth" => Some(RadarResize::NearestDepth),
            _ => None,
        }
    }

    /// The checkpoint metadata value (`radar_resize`).
    pub fn name(self) -> &'static str {
        match self {
            RadarResize::Bilinear => "bilinear",
            RadarResize::NearestDepth => "nearest_depth",
        }
    }
}

/// [`letterbox`] with the radar channel resized by `radar`.
pub fn letterbox_with(img: &RgbImage, size: u32, stride: u32, radar: RadarResize) -> (RgbImage, Letterbox) {
    let (mut out, lb) = letterbox(img, size, stride);
    if radar == RadarResize::NearestDepth && lb.resized != lb.orig {
        pool_radar(img, &mut out, &lb);
    }
    (out, lb)
}

/// Channel 0 of the letterboxed `out` by [`RadarResize::NearestDepth`] from `img`.
fn pool_radar(img: &RgbImage, out: &mut RgbImage, lb: &Letterbox) {
    let (w, h) = (u64::from(img.width()), u64::from(img.height()));
    let (nw, nh) = (u64::from(lb.resized.0), u64::from(lb.resized.1));
    let mut nearest = vec![0u8; (nw * nh) as usize];
    for (x, y, px) in img.enumerate_pixels() {
        let v = px.0[0];
        if v == 0 {
            continue;
        }
        let tx = (2 * u64::from(x) + 1) * nw / (2 * w);
        let ty = (2 * u64::from(y) + 1) * nh / (2 * h);
        let cell = &mut nearest[(ty * nw + tx) as usize];
        if *cell == 0 || v < *cell {
            *cell = v;
        }
    }
    for (i, v) in nearest.into_iter().enumerate() {
        let (tx, ty) = (i as u64 % nw, i as u64 / nw);
        out.get_pixel_mut(lb.left + tx as u32, lb.top + ty as u32).0[0] = v;
    }
}

/// Letterbox `img` (see [`letterbox_geometry`]): bilinear resize, then padding with [`PAD_VALUE`].
pub fn letterbox(img: &RgbImage, size: u32, stride: u32) -> (RgbImage, Letterbox) {
    let lb = letterbox_geometry(img.width(), img.height(), size, stride);
    let resized = resize_linear(img, lb.resized.0, lb.resized.1);
    let mut out = RgbImage::from_pixel(lb.input.0, lb.input.1, Rgb([PAD_VALUE; 3]));
    image::imageops::replace(&mut out, &resized, i64::from(lb.left), i64::from(lb.top));
    (out, lb)
}
