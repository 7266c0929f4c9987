//! YOLOv5 NMS on hand-made rows: confidence filters, class-aware suppression, max_det, order.

use utm::post::{nms, NmsParams};

/// A row (cx, cy, w, h, obj, cls0, cls1).
fn row(cx: f32, cy: f32, w: f32, h: f32, obj: f32, c0: f32, c1: f32) -> [f32; 7] {
    [cx, cy, w, h, obj, c0, c1]
}

fn run(rows: &[[f32; 7]], p: NmsParams) -> Vec<(usize, f32, f32)> {
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    nms(&flat, 7, &p).iter().map(|b| (b.class, b.score, b.x1)).collect()
}

#[test]
fn suppression_is_class_aware_and_sorted() {
    let p = NmsParams { conf: 0.25, iou: 0.45, max_det: 300 };
    let rows = [
        row(50.0, 50.0, 20.0, 20.0, 0.9, 0.9, 0.1),  // class 0, 0.81
        row(52.0, 50.0, 20.0, 20.0, 0.95, 0.9, 0.0), // class 0, 0.855, IoU 0.82 with the first
        row(50.0, 50.0, 20.0, 20.0, 0.8, 0.1, 0.9),  // class 1, 0.72: other class, kept
        row(90.0, 50.0, 20.0, 20.0, 0.3, 0.5, 0.0),  // 0.15 <= conf after cls * obj: dropped
        row(10.0, 10.0, 4.0, 4.0, 0.2, 1.0, 1.0),    // objectness below conf: dropped
    ];
    let got = run(&rows, p);
    assert_eq!(got.len(), 2);
    assert_eq!((got[0].0, got[0].2), (0, 42.0), "the higher-scored class-0 box survives");
    assert!((got[0].1 - 0.855).abs() < 1e-6);
    assert_eq!(got[1].0, 1);
}

#[test]
fn iou_threshold_is_strict_and_max_det_caps() {
    // Two 10x10 boxes shifted by 5 px: IoU = 50 / 150 = 1/3.
    let rows = [row(5.0, 5.0, 10.0, 10.0, 0.9, 1.0, 0.0), row(10.0, 5.0, 10.0, 10.0, 0.8, 1.0, 0.0)];
    assert_eq!(run(&rows, NmsParams { conf: 0.1, iou: 0.34, max_det: 300 }).len(), 2);
    assert_eq!(run(&rows, NmsParams { conf: 0.1, iou: 0.33, max_det: 300 }).len(), 1);
    assert_eq!(run(&rows, NmsParams { conf: 0.1, iou: 0.9, max_det: 1 }).len(), 1);
}
