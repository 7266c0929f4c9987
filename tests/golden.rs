//! Golden tests: the CPU reference against every tensor the fixtures' independent PyTorch
//! implementation computed (../shared/fixtures/golden), for plain YOLOv5n on bus.jpg and for both
//! UTM checkpoints. Skipped with a printed reason where the fixtures are absent.

mod common;

use common::*;
use utm::backend::cpu::Cpu;
use utm::checkpoint::Checkpoint;
use utm::model::{ForwardOptions, Model};
use utm::post::{nms, Box2, NmsParams};
use utm::{DetectParams, Detector, Device, Frame, Tensor};

fn load(dir: &std::path::Path, name: &str) -> Model {
    Model::load(&Checkpoint::from_file(&dir.join(name)).unwrap()).unwrap()
}

/// Detections after NMS against golden rows (x1, y1, x2, y2, score, class): same count and classes,
/// scores within 1e-3, corners within 0.5 px.
fn assert_dets(what: &str, ours: &[Box2], golden: &Tensor) {
    let rows: Vec<&[f32]> = golden.data().chunks(6).collect();
    assert_eq!(ours.len(), rows.len(), "{what}: detection count");
    let (mut ds, mut db) = (0.0f32, 0.0f32);
    for (b, g) in ours.iter().zip(rows) {
        assert_eq!(b.class, g[5] as usize, "{what}: class");
        ds = ds.max((b.score - g[4]).abs());
        for (x, y) in [b.x1, b.y1, b.x2, b.y2].iter().zip(g) {
            db = db.max((x - y).abs());
        }
    }
    eprintln!("{what}: {} detections, max score error {ds:.2e}, max box error {db:.2e} px", ours.len());
    assert!(ds <= 1e-3, "{what}: score error {ds}");
    assert!(db <= 0.5, "{what}: box error {db}");
}

#[test]
fn yolov5n_layers_and_raw() {
    let Some(dir) = fixtures() else { return };
    let model = load(&dir, "yolov5n-coco.safetensors");
    assert!(model.unused_keys.is_empty(), "{:?}", model.unused_keys);
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let out = model.forward(&mut Cpu::default(), &g["input"], &ForwardOptions::default()).unwrap();
    for l in [0, 4, 9, 17, 20, 23] {
        assert_close(&format!("yolov5n layer{l}"), out.layers[l].as_ref().unwrap(), &g[&format!("layer{l}")], FEATURE);
    }
    assert_close("yolov5n raw", &out.raw, &g["raw"], RAW);
    assert_dets("yolov5n dets", &nms(out.raw.data(), 85, &NmsParams::DETECT), &g["dets"]);
}

#[test]
fn yolov5n_head_on_golden_features() {
    let Some(dir) = fixtures() else { return };
    let model = load(&dir, "yolov5n-coco.safetensors");
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let raw = model.head().forward(&mut Cpu::default(), &[&g["layer17"], &g["layer20"], &g["layer23"]]).unwrap();
    assert_close("yolov5n head on golden layers", &raw, &g["raw"], DECODED);
}

#[test]
fn yolov5n_bus_jpg_end_to_end() {
    let Some(dir) = fixtures() else { return };
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let mut det = Detector::from_file(&dir.join("yolov5n-coco.safetensors"), Device::Cpu).unwrap();
    let frame = Frame::from_path(&dir.join("bus.jpg")).unwrap();
    let out = det.detect(&frame, &DetectParams::default()).unwrap();
    // JPEG decode and letterbox are bit-exact with the reference's cv2 pipeline.
    assert_eq!(out.input.shape(), g["input"].shape());
    assert_eq!(out.input.data(), g["input"].data(), "letterboxed input");
    assert_dets("bus.jpg dets (input pixels)", &out.input_boxes, &g["dets"]);
    let original: Vec<Box2> = out
        .detections
        .iter()
        .map(|d| Box2 { x1: d.x1, y1: d.y1, x2: d.x2, y2: d.y2, score: d.score, class: d.class })
        .collect();
    assert_dets("bus.jpg dets (image pixels)", &original, &g["dets_original"]);
    assert_eq!(out.detections[0].name, "person");
}

fn utm_golden(ckpt: &str, golden: &str, fusion: &str, unused: &[&str]) {
    let Some(dir) = fixtures() else { return };
    let model = load(&dir, ckpt);
    let utm = model.utm.as_ref().expect("a UTM checkpoint");
    assert_eq!(utm.fusion_method, fusion);
    assert_eq!((utm.dropout_rate, utm.dropout_layers.clone(), utm.dropout_t), (0.2, vec![3, 4], 5));
    assert_eq!(model.unused_keys, unused);
    let g = read_golden(&dir.join("golden").join(golden));
    let out = model.forward(&mut Cpu::default(), &g["input"], &ForwardOptions::default()).unwrap();
    let maps = out.maps.unwrap();
    assert_close(&format!("{golden} main_mean"), &maps.main_mean, &g["main_mean"], FEATURE);
    assert_close(&format!("{golden} aux_mean"), &maps.aux_mean, &g["aux_mean"], FEATURE);
    assert_eq!(maps.main_var.data(), g["main_var"].data(), "dropout off: variance exactly 0");
    assert!(maps.aux_var.data().iter().all(|v| *v == 0.0));
    assert_close(&format!("{golden} fused"), &maps.fused, &g["fused"], FEATURE);
    assert_close(&format!("{golden} raw"), &out.raw, &g["raw"], RAW);
    assert_dets(&format!("{golden} dets"), &nms(out.raw.data(), 85, &NmsParams::EVAL), &g["dets"]);
}

#[test]
fn utm_ugf_deterministic() {
    utm_golden(
        "utm-ugf-yolov5n-coco.safetensors",
        "utm-ugf-yolov5n-det.safetensors",
        "spatial_variance_self_guidence",
        // The reference UGF model creates a BatchNorm it never uses.
        &["bn.bias", "bn.running_mean", "bn.running_var", "bn.weight"],
    );
}

#[test]
fn utm_va_deterministic() {
    utm_golden("utm-va-yolov5n-coco.safetensors", "utm-va-yolov5n-det.safetensors", "vanilla_addition", &[]);
}
