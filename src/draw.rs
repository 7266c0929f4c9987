//! Pictures people look at: detections drawn on the frame (pseudo-RGB shown as the paper does:
//! thermal in red and green, radar in blue) and uncertainty heatmaps of UTM's variance maps.

use font8x8::{UnicodeFonts, BASIC_FONTS};
use image::{Rgb, RgbImage};

use crate::detector::Detection;
use crate::tensor::Tensor;

/// Box colours, one per class modulo the palette.
const PALETTE: [[u8; 3]; 10] = [
    [255, 56, 56],
    [255, 157, 151],
    [255, 112, 31],
    [255, 178, 29],
    [207, 210, 49],
    [72, 249, 10],
    [146, 204, 23],
    [61, 219, 134],
    [26, 147, 52],
    [0, 212, 187],
];

/// A pseudo-RGB frame (R radar, G = B thermal) as the paper shows it: R = G = thermal, B = radar.
pub fn pseudo_rgb_display(img: &RgbImage) -> RgbImage {
    RgbImage::from_fn(img.width(), img.height(), |x, y| {
        let [r, g, _] = img.get_pixel(x, y).0;
        Rgb([g, g, r])
    })
}

fn fill(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    for y in y0.max(0)..y1.min(h) {
        for x in x0.max(0)..x1.min(w) {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

/// Draw `text` with the 8x8 font scaled by `scale`, top-left at `(x, y)`.
pub fn draw_text(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: i64, c: Rgb<u8>) {
    for (i, ch) in text.chars().enumerate() {
        let glyph = BASIC_FONTS.get(ch).unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    let px = x + (i as i64 * 8 + col) * scale;
                    let py = y + row as i64 * scale;
                    fill(img, px, py, px + scale, py + scale, c);
                }
            }
        }
    }
}

/// A rectangle `[x0, y0, x1, y1)` in pixels.
type Rect = [i64; 4];

fn overlaps(a: &Rect, b: &Rect) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// Where a `lw x lh` label tab of box `(x1, y1, x2, y2)` goes: the first place inside the image
/// that covers no tab already placed, trying outside the box first (above it, below it, then one
/// and two tab heights further out) and then inside it (top, bottom); when every place is taken,
/// the first one inside the image.
fn place_label(b: Rect, lw: i64, lh: i64, (w, h): (i64, i64), placed: &[Rect]) -> Rect {
    let [x1, y1, _, y2] = b;
    let lx = x1.min(w - lw).max(0);
    let tab = |y: i64| [lx, y, lx + lw, y + lh];
    let rows = [y1 - lh, y2, y1 - 2 * lh, y2 + lh, y1 - 3 * lh, y2 + 2 * lh, y1, y2 - lh];
    let fits: Vec<Rect> = rows.into_iter().filter(|&y| y >= 0 && y + lh <= h).map(tab).collect();
    let free = fits.iter().find(|r| placed.iter().all(|p| !overlaps(r, p)));
    free.or(fits.first()).copied().unwrap_or_else(|| tab(y1.clamp(0, (h - lh).max(0))))
}

/// Draw every detection: its box, then (over all boxes) a label `name score` on a filled tab, placed
/// so that tabs do not cover each other where the frame leaves room.
pub fn annotate(img: &mut RgbImage, dets: &[Detection]) {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    let t = i64::from((img.width().max(img.height()) / 320).max(2));
    let scale = if img.width().max(img.height()) >= 640 { 2 } else { 1 };
    let boxes: Vec<Rect> = dets.iter().map(|d| [d.x1, d.y1, d.x2, d.y2].map(|v| v.round() as i64)).collect();
    for (d, &[x1, y1, x2, y2]) in dets.iter().zip(&boxes) {
        let c = Rgb(PALETTE[d.class_id % PALETTE.len()]);
        fill(img, x1, y1, x2, y1 + t, c);
        fill(img, x1, y2 - t, x2, y2, c);
        fill(img, x1, y1, x1 + t, y2, c);
        fill(img, x2 - t, y1, x2, y2, c);
    }
    let mut placed: Vec<Rect> = Vec::with_capacity(dets.len());
    for (d, &b) in dets.iter().zip(&boxes) {
        let c = Rgb(PALETTE[d.class_id % PALETTE.len()]);
        let label = format!("{} {:.2}", d.name, d.score);
        let (lw, lh) = (label.len() as i64 * 8 * scale + 4, 8 * scale + 4);
        let r = place_label(b, lw, lh, (w, h), &placed);
        fill(img, r[0], r[1], r[2], r[3], c);
        draw_text(img, r[0] + 2, r[1] + 2, &label, scale, Rgb([255, 255, 255]));
        placed.push(r);
    }
}

/// A colour map from black through red and yellow to white for `v` in [0, 1].
fn heat(v: f32) -> Rgb<u8> {
    let v = v.clamp(0.0, 1.0);
    let r = (v * 3.0).min(1.0);
    let g = (v * 3.0 - 1.0).clamp(0.0, 1.0);
    let b = (v * 3.0 - 2.0).clamp(0.0, 1.0);
    Rgb([(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8])
}

/// The channel mean of a (1, C, h, w) map.
/// The mean over channels of a (1, C, h, w) map, row-major h x w.
pub fn channel_mean(map: &Tensor) -> Vec<f32> {
    let (c, h, w) = (map.shape()[1], map.shape()[2], map.shape()[3]);
    let mut mean = vec![0.0f32; h * w];
    for plane in map.data().chunks(h * w) {
        for (m, v) in mean.iter_mut().zip(plane) {
            *m += v / c as f32;
        }
    }
    mean
}

/// Heatmaps of the channel means of (1, C, h, w) maps side by side, each scaled to `width x height`
/// by nearest neighbour, on one colour scale (the largest mean of all maps is white) so the maps can
/// be compared. All-zero maps (dropout off) are black.
pub fn heatmaps(maps: &[&Tensor], width: u32, height: u32) -> RgbImage {
    let means: Vec<Vec<f32>> = maps.iter().map(|m| channel_mean(m)).collect();
    let max = means.iter().flatten().fold(0.0f32, |a, b| a.max(*b));
    let mut out = RgbImage::new(width * maps.len() as u32, height);
    for (k, (map, mean)) in maps.iter().zip(&means).enumerate() {
        let (h, w) = (map.shape()[2], map.shape()[3]);
        for y in 0..height {
            for x in 0..width {
                let (sx, sy) = (x as usize * w / width as usize, y as usize * h / height as usize);
                let v = if max > 0.0 { mean[sy * w + sx] / max } else { 0.0 };
                out.put_pixel(k as u32 * width + x, y, heat(v));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME: (i64, i64) = (640, 512);

    #[test]
    fn label_goes_above_the_box_else_below_else_inside() {
        assert_eq!(place_label([100, 50, 160, 200], 60, 20, FRAME, &[]), [100, 30, 160, 50]);
        // No room above: below the box, or inside its top when the box fills the frame's height.
        assert_eq!(place_label([100, 5, 160, 200], 60, 20, FRAME, &[]), [100, 200, 160, 220]);
        assert_eq!(place_label([100, 5, 160, 500], 60, 20, FRAME, &[]), [100, 5, 160, 25]);
        // A box at the right edge keeps its tab inside the frame.
        assert_eq!(place_label([620, 50, 640, 200], 60, 20, FRAME, &[]), [580, 30, 640, 50]);
    }

    #[test]
    fn labels_of_boxes_side_by_side_do_not_cover_each_other() {
        let first = place_label([100, 50, 160, 200], 60, 20, FRAME, &[]);
        let second = place_label([110, 52, 170, 210], 60, 20, FRAME, &[first]);
        assert!(!overlaps(&first, &second), "{first:?} and {second:?}");
        // Above the second box is taken by the first tab: it goes below its own box.
        assert_eq!(second, [110, 210, 170, 230]);
        let third = place_label([105, 51, 165, 210], 60, 20, FRAME, &[first, second]);
        assert_eq!(third, [105, 230, 165, 250], "one tab height below its box");
        // With every place taken, the tab still lands inside the frame.
        let all = [[0, 0, 640, 512]];
        let r = place_label([110, 52, 170, 210], 60, 20, FRAME, &all);
        assert!(r[0] >= 0 && r[1] >= 0 && r[2] <= 640 && r[3] <= 512, "{r:?}");
        // A tab wider or taller than the frame starts at its corner.
        assert_eq!(place_label([0, 0, 10, 10], 700, 600, FRAME, &[]), [0, 0, 700, 600]);
    }
}
