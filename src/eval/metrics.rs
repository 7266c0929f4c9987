//! The paper's detection metrics (docs/model.md section 6, YOLOv5's val): per-image matching at the ten
//! IoU thresholds 0.50:0.05:0.95, then per class the ranked precision/recall curve, AP by 101-point
//! interpolation, F1, and P and R at the F1-best point of IoU 0.5.

/// The IoU thresholds 0.50, 0.55, ..., 0.95.
pub const IOU_THRESHOLDS: [f64; 10] = [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95];

/// A ground-truth box: class and (x1, y1, x2, y2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GtBox {
    /// Class index.
    pub class: usize,
    /// (x1, y1, x2, y2), in the image's coordinate system ([`ImageResult`]).
    pub bbox: [f64; 4],
}

/// A predicted box with its confidence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PredBox {
    /// Class index.
    pub class: usize,
    /// (x1, y1, x2, y2), in the image's coordinate system ([`ImageResult`]).
    pub bbox: [f64; 4],
    /// Confidence, 0-1.
    pub conf: f64,
}

impl From<&crate::detector::Detection> for PredBox {
    /// A detection in the frame's pixels.
    fn from(d: &crate::detector::Detection) -> Self {
        PredBox { class: d.class_id, bbox: [d.x1, d.y1, d.x2, d.y2].map(f64::from), conf: f64::from(d.score) }
    }
}

/// One image's labels and predictions (in one coordinate system: pixels, or normalised, since IoU
/// does not change when x and y are scaled).
#[derive(Clone, Debug, Default)]
pub struct ImageResult {
    /// The ground-truth boxes.
    pub labels: Vec<GtBox>,
    /// The predicted boxes, in any order ([`Matched::new`] ranks them).
    pub preds: Vec<PredBox>,
}

/// How AP integrates the precision envelope.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ApMethod {
    /// COCO's 101-point interpolation: the mean, over recall r = 0, 0.01, ..., 1, of the best
    /// precision at recall >= r (0 where recall never reaches r). Perfect predictions give 1.
    #[default]
    Coco101,
    /// YOLOv5's `compute_ap`: the trapezoid integral of the envelope linearly interpolated at 101
    /// recall points, with the curve closed at (1, 0); perfect predictions give 0.995.
    Yolov5,
}

/// Intersection over union of two (x1, y1, x2, y2) boxes.
pub fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Which predictions are true positives at each threshold, as YOLOv5's `process_batch`: among the
/// (label, prediction) pairs of one class with IoU >= t, each prediction takes its highest-IoU
/// label; a label taken by several goes to the most confident of them; the rest are false
/// positives. `preds` must be sorted by confidence, highest first (ties keep their order).
pub fn match_image(labels: &[GtBox], preds: &[PredBox]) -> Vec<[bool; 10]> {
    let mut correct = vec![[false; 10]; preds.len()];
    let ious: Vec<Vec<f64>> = labels.iter().map(|l| preds.iter().map(|p| iou(&l.bbox, &p.bbox)).collect()).collect();
    for (ti, &t) in IOU_THRESHOLDS.iter().enumerate() {
        let mut pairs: Vec<(usize, usize, f64)> = Vec::new();
        for (li, l) in labels.iter().enumerate() {
            for (pi, p) in preds.iter().enumerate() {
                if l.class == p.class && ious[li][pi] >= t {
                    pairs.push((li, pi, ious[li][pi]));
                }
            }
        }
        // Highest IoU first; equal IoUs by prediction, then label order.
        pairs.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.1.cmp(&b.1)).then(a.0.cmp(&b.0)));
        let mut best_label: Vec<Option<usize>> = vec![None; preds.len()];
        for &(li, pi, _) in &pairs {
            best_label[pi].get_or_insert(li);
        }
        let mut label_taken = vec![false; labels.len()];
        for (pi, li) in best_label.iter().enumerate() {
            // Predictions are in confidence order, so the first to claim a label is the most confident.
            if let Some(li) = *li
                && !label_taken[li]
            {
                label_taken[li] = true;
                correct[pi][ti] = true;
            }
        }
    }
    correct
}

/// One class's ranked predictions at every threshold.
#[derive(Clone, Debug, Default)]
pub struct ClassCurve {
    /// Class index.
    pub class: usize,
    /// The number of ground-truth boxes of the class.
    pub labels: usize,
    /// Confidence, highest first, and the cumulative true positives at each threshold.
    pub conf: Vec<f64>,
    /// Per ranked prediction, the true positives up to and including it at each of
    /// [`IOU_THRESHOLDS`].
    pub tp: Vec<[u32; 10]>,
}

impl ClassCurve {
    /// Precision and recall after the first `i + 1` predictions, at threshold `t`.
    pub fn pr(&self, i: usize, t: usize) -> (f64, f64) {
        let tp = f64::from(self.tp[i][t]);
        (tp / (i + 1) as f64, tp / self.labels as f64)
    }

    /// The recall and precision lists at threshold `t`.
    pub fn curve(&self, t: usize) -> (Vec<f64>, Vec<f64>) {
        (0..self.conf.len()).map(|i| self.pr(i, t)).map(|(p, r)| (r, p)).unzip()
    }

    /// The largest F1 over the ranked list at threshold `t` and the (P, R, confidence) there.
    pub fn best_f1(&self, t: usize) -> (f64, f64, f64, f64) {
        let mut best = (0.0, 0.0, 0.0, 0.0);
        for i in 0..self.conf.len() {
            let (p, r) = self.pr(i, t);
            let f1 = if p + r > 0.0 { 2.0 * p * r / (p + r) } else { 0.0 };
            if f1 > best.0 {
                best = (f1, p, r, self.conf[i]);
            }
        }
        best
    }

    /// AP at threshold `t` (an index into [`IOU_THRESHOLDS`]) by `method`.
    pub fn ap(&self, t: usize, method: ApMethod) -> f64 {
        let (recall, precision) = self.curve(t);
        match method {
            ApMethod::Coco101 => ap_coco101(&recall, &precision),
            ApMethod::Yolov5 => ap_yolov5(&recall, &precision),
        }
    }
}

/// The precision envelope: each value replaced by the largest precision at or after it.
fn envelope(precision: &[f64]) -> Vec<f64> {
    let mut env = precision.to_vec();
    for i in (0..env.len().saturating_sub(1)).rev() {
        env[i] = env[i].max(env[i + 1]);
    }
    env
}

/// The envelope's precision at the 101 recall points r = 0, 0.01, ..., 1 (0 beyond the last recall).
/// `recall` is non-decreasing, so one pass finds each point's first ranked position.
pub fn interpolated_precision(recall: &[f64], precision: &[f64]) -> [f64; 101] {
    let env = envelope(precision);
    let mut q = [0.0; 101];
    let mut i = 0;
    for (k, qk) in q.iter_mut().enumerate() {
        let r = k as f64 / 100.0;
        // First ranked position whose recall reaches r (a hair of slack for rounding of k / 100).
        while i < recall.len() && recall[i] < r - 1e-12 {
            i += 1;
        }
        if i < recall.len() {
            *qk = env[i];
        }
    }
    q
}

fn ap_coco101(recall: &[f64], precision: &[f64]) -> f64 {
    interpolated_precision(recall, precision).iter().sum::<f64>() / 101.0
}

/// numpy's `interp(x, xp, fp)` for non-decreasing `xp` (repeated values allowed).
fn np_interp(x: f64, xp: &[f64], fp: &[f64]) -> f64 {
    let n = xp.len();
    if x < xp[0] {
        return fp[0];
    }
    if x >= xp[n - 1] {
        return fp[n - 1];
    }
    // The last j with xp[j] <= x; then xp[j + 1] > x.
    let j = xp.partition_point(|&v| v <= x) - 1;
    let slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    fp[j] + slope * (x - xp[j])
}

fn ap_yolov5(recall: &[f64], precision: &[f64]) -> f64 {
    let mrec: Vec<f64> = std::iter::once(0.0).chain(recall.iter().copied()).chain([1.0]).collect();
    let mpre: Vec<f64> = std::iter::once(1.0).chain(precision.iter().copied()).chain([0.0]).collect();
    let mpre = envelope(&mpre);
    let y: Vec<f64> = (0..101).map(|k| np_interp(k as f64 / 100.0, &mrec, &mpre)).collect();
    y.windows(2).map(|w| (w[0] + w[1]) / 2.0 * 0.01).sum()
}

/// One image matched once: its predictions as (confidence, class, true positive at each threshold),
/// highest confidence first, and its labels' classes. Rankings over any set of images (the whole
/// dataset, a condition, a bootstrap resample) are built from these without matching again.
#[derive(Clone, Debug, Default)]
pub struct Matched {
    /// Each prediction as (confidence, class, true positive at each of [`IOU_THRESHOLDS`]),
    /// highest confidence first.
    pub rows: Vec<(f64, usize, [bool; 10])>,
    /// Each label's class.
    pub label_classes: Vec<usize>,
}

impl Matched {
    /// Rank an image's predictions by confidence and match them to its labels ([`match_image`]).
    pub fn new(img: &ImageResult) -> Self {
        let mut preds = img.preds.clone();
        preds.sort_by(|a, b| b.conf.total_cmp(&a.conf));
        let correct = match_image(&img.labels, &preds);
        let rows = preds.iter().zip(correct).map(|(p, c)| (p.conf, p.class, c)).collect();
        Matched { rows, label_classes: img.labels.iter().map(|l| l.class).collect() }
    }
}

/// Per-class ranked curves over a whole dataset. Predictions are ranked by confidence, highest first;
/// equal confidences keep dataset order (image order, then each image's own order).
pub fn class_curves(images: &[ImageResult]) -> Vec<ClassCurve> {
    let matched: Vec<Matched> = images.iter().map(Matched::new).collect();
    ranked_curves(matched.iter())
}

/// [`class_curves`] of images already matched, in the order given (an image may come more than once).
pub fn ranked_curves<'a>(images: impl Iterator<Item = &'a Matched>) -> Vec<ClassCurve> {
    let mut rows: Vec<(f64, usize, [bool; 10])> = Vec::new();
    let mut counts: std::collections::BTreeMap<usize, usize> = Default::default();
    for img in images {
        for &class in &img.label_classes {
            *counts.entry(class).or_default() += 1;
        }
        rows.extend_from_slice(&img.rows);
    }
    rows.sort_by(|a, b| b.0.total_cmp(&a.0));
    counts
        .into_iter()
        .map(|(class, labels)| {
            let mut curve = ClassCurve { class, labels, ..Default::default() };
            let mut acc = [0u32; 10];
            for (conf, _, c) in rows.iter().filter(|r| r.1 == class) {
                for t in 0..10 {
                    acc[t] += u32::from(c[t]);
                }
                curve.conf.push(*conf);
                curve.tp.push(acc);
            }
            curve
        })
        .collect()
}

/// The paper's table for one dataset (means over the classes that have labels).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Report {
    /// The number of images.
    pub images: usize,
    /// The number of ground-truth boxes, all images.
    pub labels: usize,
    /// The number of predicted boxes, all images.
    pub predictions: usize,
    /// Precision at the F1-best point of IoU 0.5 (class mean).
    pub precision: f64,
    /// Recall at the F1-best point of IoU 0.5 (class mean).
    pub recall: f64,
    /// AP at each of [`IOU_THRESHOLDS`].
    pub ap: [f64; 10],
    /// The mean of `ap` over the ten thresholds (mAP50:95).
    pub map50_95: f64,
    /// The best F1 at each threshold.
    pub f1: [f64; 10],
    /// The mean of `f1` over the ten thresholds.
    pub mmf1: f64,
    /// The confidence at which P and R are taken (class mean).
    pub best_conf: f64,
}

/// Evaluate a dataset.
pub fn evaluate(images: &[ImageResult], method: ApMethod) -> Report {
    report(&class_curves(images), images, method)
}

/// AP at each of [`IOU_THRESHOLDS`], the mean over the classes that have labels (0 where none has).
pub fn mean_ap(curves: &[ClassCurve], method: ApMethod) -> [f64; 10] {
    let mut ap = [0.0; 10];
    let n = curves.len() as f64;
    for c in curves {
        for (t, a) in ap.iter_mut().enumerate() {
            *a += c.ap(t, method) / n;
        }
    }
    ap
}

/// The table from the dataset's [`class_curves`] (computed once, shared with the plot).
pub fn report(curves: &[ClassCurve], images: &[ImageResult], method: ApMethod) -> Report {
    let mut r = Report {
        images: images.len(),
        labels: images.iter().map(|i| i.labels.len()).sum(),
        predictions: images.iter().map(|i| i.preds.len()).sum(),
        ..Default::default()
    };
    if curves.is_empty() {
        return r;
    }
    let n = curves.len() as f64;
    r.ap = mean_ap(curves, method);
    for c in curves {
        for t in 0..10 {
            let (f1, p, rec, conf) = c.best_f1(t);
            r.f1[t] += f1 / n;
            if t == 0 {
                // P and R at the F1-best point of IoU 0.5.
                r.precision += p / n;
                r.recall += rec / n;
                r.best_conf += conf / n;
            }
        }
    }
    r.map50_95 = r.ap.iter().sum::<f64>() / 10.0;
    r.mmf1 = r.f1.iter().sum::<f64>() / 10.0;
    r
}
