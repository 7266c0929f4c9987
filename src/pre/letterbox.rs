//! YOLOv5's letterbox (MODEL.md section 5): scale to fit `size`, bilinear resize, pad to the next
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
    /// Left and top padding in pixels.
    pub left: u32,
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

/// Letterbox `img` (see [`letterbox_geometry`]): bilinear resize, then padding with [`PAD_VALUE`].
pub fn letterbox(img: &RgbImage, size: u32, stride: u32) -> (RgbImage, Letterbox) {
    let lb = letterbox_geometry(img.width(), img.height(), size, stride);
    let resized = resize_linear(img, lb.resized.0, lb.resized.1);
    let mut out = RgbImage::from_pixel(lb.input.0, lb.input.1, Rgb([PAD_VALUE; 3]));
    image::imageops::replace(&mut out, &resized, i64::from(lb.left), i64::from(lb.top));
    (out, lb)
}
