//! YOLOv5's non-maximum suppression (docs/model.md section 5): confidence filter on objectness, class
//! score `cls * obj`, best class, sort, class-aware greedy IoU suppression by offsetting boxes by
//! `class * 7680`, at most `max_det` kept.

use crate::error::{Result, UtmError};

/// Class offset that keeps boxes of different classes apart (YOLOv5's `max_wh`).
pub const MAX_WH: f32 = 7680.0;
/// Candidates kept before suppression (YOLOv5's `max_nms`).
pub const MAX_NMS: usize = 30_000;

/// NMS settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NmsParams {
    /// Confidence threshold on objectness and on the class score.
    pub conf: f32,
    /// IoU above which a lower-scored box of the same class is suppressed.
    pub iou: f32,
    /// The most boxes kept after suppression (at least 1).
    pub max_det: usize,
}

impl NmsParams {
    /// Detection defaults: conf 0.25, IoU 0.45, 300 boxes.
    pub const DETECT: NmsParams = NmsParams { conf: 0.25, iou: 0.45, max_det: 300 };
    /// Evaluation defaults: conf 0.001, IoU 0.6 (the paper's NMS IoU), 300 boxes.
    pub const EVAL: NmsParams = NmsParams { conf: 0.001, iou: 0.6, max_det: 300 };

    /// Checks that `conf` and `iou` lie in [0, 1] and that `max_det` keeps at least one box: else a
    /// [`UtmError::Setting`] naming the one that does not.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("conf", self.conf), ("iou", self.iou)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(UtmError::setting(name, format!("{v} does not lie in [0, 1]")));
            }
        }
        if self.max_det == 0 {
            return Err(UtmError::setting("max_det", "0 would keep no detection (at least 1)"));
        }
        Ok(())
    }
}

/// A detected box in input pixels: corners, score and class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Box2 {
    /// Left edge, in pixels.
    pub x1: f32,
    /// Top edge, in pixels.
    pub y1: f32,
    /// Right edge, in pixels.
    pub x2: f32,
    /// Bottom edge, in pixels.
    pub y2: f32,
    /// Confidence: the best class's score times the objectness.
    pub score: f32,
    /// 0-based index of the best class (the first on ties).
    pub class: usize,
}

fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let area = |r: &[f32; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    inter / (area(a) + area(b) - inter)
}

/// The candidates of `raw` (rows of `no = 5 + nc` values: cx, cy, w, h, obj, classes) above `conf`.
pub fn candidates(raw: &[f32], no: usize, conf: f32) -> Vec<Box2> {
    let mut out = Vec::new();
    for row in raw.chunks_exact(no) {
        let obj = row[4];
        if obj <= conf {
            continue;
        }
        // First maximum, as torch's max.
        let (mut best, mut score) = (0, f32::NEG_INFINITY);
        for (c, v) in row[5..].iter().enumerate() {
            let s = v * obj;
            if s > score {
                best = c;
                score = s;
            }
        }
        if score > conf {
            let (cx, cy, w, h) = (row[0], row[1], row[2], row[3]);
            out.push(Box2 { x1: cx - w / 2.0, y1: cy - h / 2.0, x2: cx + w / 2.0, y2: cy + h / 2.0, score, class: best });
        }
    }
    out
}

/// NMS over decoded rows; the result is sorted by score, highest first.
pub fn nms(raw: &[f32], no: usize, params: &NmsParams) -> Vec<Box2> {
    let mut cands = candidates(raw, no, params.conf);
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    cands.truncate(MAX_NMS);
    suppress(&cands, params.iou, params.max_det)
}

/// Greedy suppression over boxes sorted by score, classes kept apart by the `MAX_WH` offset.
pub fn suppress(sorted: &[Box2], iou_thres: f32, max_det: usize) -> Vec<Box2> {
    let shifted: Vec<[f32; 4]> = sorted
        .iter()
        .map(|b| {
            let off = b.class as f32 * MAX_WH;
            [b.x1 + off, b.y1 + off, b.x2 + off, b.y2 + off]
        })
        .collect();
    let mut removed = vec![false; sorted.len()];
    let mut keep = Vec::new();
    for i in 0..sorted.len() {
        if removed[i] {
            continue;
        }
        keep.push(sorted[i]);
        if keep.len() == max_det {
            break;
        }
        for j in i + 1..sorted.len() {
            if !removed[j] && iou(&shifted[i], &shifted[j]) > iou_thres {
                removed[j] = true;
            }
        }
    }
    keep
}
