//! Bilinear resize of 8-bit images with OpenCV's `INTER_LINEAR` semantics, so letterboxed inputs
//! match what YOLOv5 (cv2) feeds the network.
//!
//! Source coordinate of destination pixel `d`: `f = (d + 0.5) * (src / dst) - 0.5` (computed in
//! double, stored as float), `s = floor(f)`, clamped to the image with the weight moved to the edge
//! pixel. Weights are 11-bit fixed point (`round(w * 2048)`); the horizontal pass keeps integers and
//! the vertical pass rounds as OpenCV's x86 SIMD path does:
//! `((((S0 >> 4) * b0) >> 16) + (((S1 >> 4) * b1) >> 16) + 2) >> 2`.

use image::RgbImage;

const COEF_SCALE: f32 = 2048.0;

/// Source index and the two fixed-point weights for every destination index along one axis.
fn taps(src: usize, dst: usize) -> Vec<(usize, usize, i32, i32)> {
    // OpenCV stores dst/src and inverts it.
    let scale = 1.0 / (dst as f64 / src as f64);
    (0..dst)
        .map(|d| {
            let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let mut s = f.floor() as i64;
            let mut frac = f - s as f32;
            if s < 0 {
                s = 0;
                frac = 0.0;
            }
            if s as usize >= src - 1 {
                s = src as i64 - 1;
                frac = 0.0;
            }
            let s = s as usize;
            let w0 = ((1.0 - frac) * COEF_SCALE).round_ties_even() as i32;
            let w1 = (frac * COEF_SCALE).round_ties_even() as i32;
            (s, (s + 1).min(src - 1), w0, w1)
        })
        .collect()
}

/// Resize an RGB image to `w x h` (both at least 1) with OpenCV `INTER_LINEAR` rounding.
pub fn resize_linear(img: &RgbImage, w: u32, h: u32) -> RgbImage {
    let (sw, sh) = (img.width() as usize, img.height() as usize);
    let (dw, dh) = (w as usize, h as usize);
    if (sw, sh) == (dw, dh) {
        return img.clone();
    }
    let xt = taps(sw, dw);
    let yt = taps(sh, dh);
    let src = img.as_raw();
    // Horizontal pass for one source row: (dw * 3) integers scaled by 2048.
    let hrow = |y: usize| -> Vec<i32> {
        let row = &src[y * sw * 3..(y + 1) * sw * 3];
        let mut out = Vec::with_capacity(dw * 3);
        for &(s0, s1, w0, w1) in &xt {
            for c in 0..3 {
                out.push(i32::from(row[s0 * 3 + c]) * w0 + i32::from(row[s1 * 3 + c]) * w1);
            }
        }
        out
    };
    let rows: Vec<Vec<i32>> = (0..sh).map(hrow).collect();
    let mut out = vec![0u8; dw * dh * 3];
    for (y, &(s0, s1, b0, b1)) in yt.iter().enumerate() {
        let (r0, r1) = (&rows[s0], &rows[s1]);
        for x in 0..dw * 3 {
            let v = (((r0[x] >> 4) * b0) >> 16) + (((r1[x] >> 4) * b1) >> 16);
            out[y * dw * 3 + x] = ((v + 2) >> 2).clamp(0, 255) as u8;
        }
    }
    RgbImage::from_raw(w, h, out).expect("sized buffer")
}
