//! The precision-recall curve as a PNG: the interpolated precision of each class's ranked list at
//! IoU 0.50, 0.75 and 0.95 (the class mean), with the AP of each in the legend.

use image::{Rgb, RgbImage};

use super::metrics::{interpolated_precision, ClassCurve, Report};
use crate::draw::draw_text;

const W: u32 = 720;
const H: u32 = 560;
const LEFT: i64 = 70;
const TOP: i64 = 40;
const SIZE_X: i64 = 600;
const SIZE_Y: i64 = 460;

fn line(img: &mut RgbImage, (x0, y0): (i64, i64), (x1, y1): (i64, i64), c: Rgb<u8>, thick: i64) {
    let steps = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
    for s in 0..=steps {
        let x = x0 + (x1 - x0) * s / steps;
        let y = y0 + (y1 - y0) * s / steps;
        for dx in 0..thick {
            for dy in 0..thick {
                let (px, py) = (x + dx - thick / 2, y + dy - thick / 2);
                if px >= 0 && py >= 0 && px < i64::from(W) && py < i64::from(H) {
                    img.put_pixel(px as u32, py as u32, c);
                }
            }
        }
    }
}

fn to_px(r: f64, p: f64) -> (i64, i64) {
    (LEFT + (r * SIZE_X as f64).round() as i64, TOP + SIZE_Y - (p * SIZE_Y as f64).round() as i64)
}

/// Draw the dataset's class curves, with `report`'s APs in the legend; `title` goes on top.
pub fn pr_curve(curves: &[ClassCurve], report: &Report, title: &str) -> RgbImage {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let grey = Rgb([220, 220, 220]);
    let black = Rgb([0, 0, 0]);
    for k in 0..=10 {
        let v = f64::from(k) / 10.0;
        line(&mut img, to_px(v, 0.0), to_px(v, 1.0), grey, 1);
        line(&mut img, to_px(0.0, v), to_px(1.0, v), grey, 1);
        let (x, y) = to_px(v, 0.0);
        draw_text(&mut img, x - 12, y + 8, &format!("{v:.1}"), 1, black);
        let (x, y) = to_px(0.0, v);
        draw_text(&mut img, x - 34, y - 4, &format!("{v:.1}"), 1, black);
    }
    line(&mut img, to_px(0.0, 0.0), to_px(1.0, 0.0), black, 2);
    line(&mut img, to_px(0.0, 0.0), to_px(0.0, 1.0), black, 2);
    draw_text(&mut img, LEFT + SIZE_X / 2 - 24, TOP + SIZE_Y + 24, "recall", 1, black);
    draw_text(&mut img, 6, TOP - 24, "precision", 1, black);
    draw_text(&mut img, LEFT + 100, 10, title, 1, black);
    let series = [(0, "IoU 0.50", Rgb([31, 119, 180])), (5, "IoU 0.75", Rgb([255, 127, 14])), (9, "IoU 0.95", Rgb([44, 160, 44]))];
    for (n, (t, name, colour)) in series.into_iter().enumerate() {
        let mut mean = [0.0; 101];
        for c in curves {
            let (r, p) = c.curve(t);
            for (m, q) in mean.iter_mut().zip(interpolated_precision(&r, &p)) {
                *m += q / curves.len() as f64;
            }
        }
        let ap = report.ap[t];
        for k in 0..100 {
            line(&mut img, to_px(k as f64 / 100.0, mean[k]), to_px((k + 1) as f64 / 100.0, mean[k + 1]), colour, 2);
        }
        let y = TOP + SIZE_Y - 80 + 20 * n as i64;
        line(&mut img, (LEFT + 20, y + 4), (LEFT + 50, y + 4), colour, 3);
        draw_text(&mut img, LEFT + 58, y, &format!("{name}  AP {ap:.3}"), 1, black);
    }
    img
}
