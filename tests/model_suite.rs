//! The whole-model suite, written once and run on every backend (the CPU reference, then the GPU
//! plan where an adapter exists): every tensor the fixtures' independent PyTorch implementation
//! computed (../shared/fixtures/golden) for plain YOLOv5n on bus.jpg and for both UTM checkpoints;
//! MC dropout and every fusion rule against the CPU reference; two models planned on one GPU
//! context. Fixture tests skip with a printed reason where the fixtures are absent.

mod common;

use common::backends::{named_maps, runners};
use common::gpu::gpu;
use common::synth::*;
use common::*;
use utm::backend::cpu::Cpu;
use utm::backend::Backend;
use utm::checkpoint::Checkpoint;
use utm::gpu::{GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::post::{nms, Box2, NmsParams};
use utm::{DetectParams, Detector, Device, Frame, Tensor};

fn load(path: &std::path::Path) -> Model {
    Model::load(&Checkpoint::from_file(path).unwrap()).unwrap()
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

/// NMS over what the backend hands the host: the compacted candidates on the GPU, the raw rows on the CPU.
fn dets(out: &common::backends::HostOutput, no: usize, p: &NmsParams) -> Vec<Box2> {
    nms(out.candidates.as_deref().unwrap_or(out.raw.data()), no, p)
}

#[test]
fn yolov5n_layers_raw_and_detections() {
    let Some(dir) = fixtures() else { return };
    let model = load(&dir.join("yolov5n-coco.safetensors"));
    assert!(model.unused_keys.is_empty(), "{:?}", model.unused_keys);
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let layers = [0, 4, 9, 17, 20, 23];
    for mut r in runners() {
        let out = r.forward(&model, &g["input"], &ForwardOptions::default(), &layers, NmsParams::DETECT.conf);
        assert_eq!(out.layers.len(), layers.len());
        for (l, t) in &out.layers {
            assert_close(&format!("{} yolov5n layer{l}", r.name()), t, &g[&format!("layer{l}")], FEATURE);
        }
        assert_close(&format!("{} yolov5n raw", r.name()), &out.raw, &g["raw"], RAW);
        assert_dets(&format!("{} yolov5n dets", r.name()), &dets(&out, 85, &NmsParams::DETECT), &g["dets"]);
    }
}

#[test]
fn yolov5n_head_on_golden_features() {
    let Some(dir) = fixtures() else { return };
    let model = load(&dir.join("yolov5n-coco.safetensors"));
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let raw = model.head().forward(&mut Cpu::default(), &[&g["layer17"], &g["layer20"], &g["layer23"]]).unwrap();
    assert_close("yolov5n head on golden layers", &raw, &g["raw"], DECODED);
}

#[test]
fn yolov5n_bus_jpg_end_to_end() {
    let Some(dir) = fixtures() else { return };
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let mut devices = vec![Device::Cpu];
    devices.extend(gpu().map(|_| Device::Gpu));
    for device in devices {
        let mut det = Detector::from_file(&dir.join("yolov5n-coco.safetensors"), device).unwrap();
        let frame = Frame::from_path(&dir.join("bus.jpg")).unwrap();
        let out = det.detect(&frame, &DetectParams::default()).unwrap();
        // JPEG decode and letterbox are bit-exact with the reference's cv2 pipeline.
        assert_eq!(out.input.data(), g["input"].data(), "letterboxed input");
        assert!(out.raw.is_none(), "the whole output is kept only when asked for");
        assert_dets(&format!("{device:?} bus.jpg dets (input pixels)"), &out.input_boxes, &g["dets"]);
        let original: Vec<Box2> = out.detections.iter().map(|d| Box2 { x1: d.x1, y1: d.y1, x2: d.x2, y2: d.y2, score: d.score, class: d.class_id }).collect();
        assert_dets(&format!("{device:?} bus.jpg dets (image pixels)"), &original, &g["dets_original"]);
        assert_eq!(out.detections[0].name, "person");
        // A second frame reuses the plan and gives the same detections.
        assert_eq!(det.detect(&frame, &DetectParams::default()).unwrap().detections, out.detections);
    }
}

fn utm_golden(ckpt: &str, golden: &str, fusion: &str, unused: &[&str]) {
    let Some(dir) = fixtures() else { return };
    let model = load(&dir.join(ckpt));
    let utm = model.utm.as_ref().expect("a UTM checkpoint");
    assert_eq!(utm.fusion_method, fusion);
    assert_eq!((utm.dropout_rate, utm.dropout_layers.clone(), utm.dropout_t), (0.2, vec![3, 4], 5));
    assert_eq!(model.unused_keys, unused);
    let g = read_golden(&dir.join("golden").join(golden));
    let mc = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 77 }) };
    let want_mc = model.forward(&mut Cpu::default(), &g["input"], &mc).unwrap();
    for mut r in runners() {
        let what = format!("{} {golden}", r.name());
        let out = r.forward(&model, &g["input"], &ForwardOptions::default(), &[], NmsParams::EVAL.conf);
        let maps = out.maps.as_ref().unwrap();
        for name in ["main_mean", "aux_mean", "fused"] {
            let got = named_maps(maps).into_iter().find(|(n, _)| *n == name).unwrap().1;
            assert_close(&format!("{what} {name}"), got, &g[name], FEATURE);
        }
        assert!(maps.main_var.data().iter().chain(maps.aux_var.data()).all(|v| *v == 0.0), "{what}: dropout off, variance exactly 0");
        assert_close(&format!("{what} raw"), &out.raw, &g["raw"], RAW);
        assert_dets(&format!("{what} dets"), &dets(&out, 85, &NmsParams::EVAL), &g["dets"]);
        // MC dropout on, same seed: this backend's masks, means and variances are the reference's.
        let got = r.forward(&model, &g["input"], &mc, &[], 0.001);
        let (gm, wm) = (got.maps.as_ref().unwrap(), want_mc.maps.as_ref().unwrap());
        for ((n, a), (_, b)) in named_maps(gm).into_iter().zip(named_maps(wm)) {
            assert_close(&format!("{what} mc {n}"), a, b, r.vs_cpu());
        }
        assert!(gm.main_var.data().iter().any(|v| *v > 0.0), "{what}: MC dropout gives a variance");
        assert_close(&format!("{what} mc raw"), &got.raw, &want_mc.raw, RAW);
    }
}

#[test]
fn utm_ugf_golden_and_mc() {
    utm_golden(
        "utm-ugf-yolov5n-coco.safetensors",
        "utm-ugf-yolov5n-det.safetensors",
        "spatial_variance_self_guidence",
        // The reference UGF model creates a BatchNorm it never uses.
        &["bn.bias", "bn.running_mean", "bn.running_var", "bn.weight"],
    );
}

#[test]
fn utm_va_golden_and_mc() {
    utm_golden("utm-va-yolov5n-coco.safetensors", "utm-va-yolov5n-det.safetensors", "vanilla_addition", &[]);
}

#[test]
fn every_fusion_rule_matches_the_reference() {
    let x = pattern(&[1, 3, 64, 96]);
    let mc = ForwardOptions { mc: Some(McOptions { samples: 3, seed: 9 }) };
    for (seed, name) in utm::model::Fusion::NAMES.iter().enumerate() {
        // A different seed per rule: no two models share weights.
        let model = Model::load(&Checkpoint::from_bytes(&tiny_utm(name, 5 + seed as u64)).unwrap()).unwrap();
        let want = model.forward(&mut Cpu::default(), &x, &mc).unwrap();
        for mut r in runners() {
            let got = r.forward(&model, &x, &mc, &[], 0.0);
            assert_close(&format!("{} {name} fused", r.name()), &got.maps.unwrap().fused, &want.maps.as_ref().unwrap().fused, r.vs_cpu());
            assert_close(&format!("{} {name} raw", r.name()), &got.raw, &want.raw, RAW);
        }
    }
}

/// `fused_scale: input_area` leaves a UGF exactly as it is at its training size (whatever the
/// aspect) and multiplies F by (s / imgsz)^2 at another, on every backend.
#[test]
fn fused_scale_keeps_ugf_at_its_training_size() {
    let ugf = |scale: bool| {
        let mut meta = utm_meta(2, "spatial_variance_self_guidence");
        meta.insert("imgsz".into(), "96".into());
        if scale {
            meta.insert("fused_scale".into(), "input_area".into());
        }
        Model::load(&Checkpoint::from_bytes(&utm::synthetic::random_checkpoint(meta, Some(5), 31).unwrap()).unwrap()).unwrap()
    };
    let (plain, scaled) = (ugf(false), ugf(true));
    let mc = ForwardOptions { mc: Some(McOptions { samples: 3, seed: 4 }) };
    let at_training = pattern(&[1, 3, 64, 96]);
    let a = plain.forward(&mut Cpu::default(), &at_training, &mc).unwrap();
    let b = scaled.forward(&mut Cpu::default(), &at_training, &mc).unwrap();
    assert_eq!(a.raw.data(), b.raw.data(), "at the training size the scale is exactly 1");
    let twice = pattern(&[1, 3, 128, 192]);
    let a = plain.forward(&mut Cpu::default(), &twice, &mc).unwrap();
    let four_f = Cpu::default().scale(&a.maps.as_ref().unwrap().fused, 4.0).unwrap();
    let want = scaled.forward(&mut Cpu::default(), &twice, &mc).unwrap();
    assert_close("cpu fused_scale at twice the size", &want.maps.as_ref().unwrap().fused, &four_f, FEATURE);
    for mut r in runners() {
        let got = r.forward(&scaled, &twice, &mc, &[], 0.0);
        assert_close(&format!("{} fused_scale fused", r.name()), &got.maps.unwrap().fused, &want.maps.as_ref().unwrap().fused, r.vs_cpu());
        assert_close(&format!("{} fused_scale raw", r.name()), &got.raw, &want.raw, RAW);
    }
}

/// Two different models planned on one context each compute their own result: the weights belong
/// to each model's plans, not to the context (a UTM beside a plain detector, and two seeds).
#[test]
fn two_models_on_one_gpu_context() {
    let Some(ctx) = gpu() else { return };
    let models = [
        Model::load(&Checkpoint::from_bytes(&tiny_utm("vanilla_addition", 21)).unwrap()).unwrap(),
        Model::load(&Checkpoint::from_bytes(&tiny_plain(22)).unwrap()).unwrap(),
        Model::load(&Checkpoint::from_bytes(&tiny_plain(23)).unwrap()).unwrap(),
    ];
    let x = pattern(&[1, 3, 64, 64]);
    let req = PlanRequest { raw: true, maps: false, layers: vec![], conv: None, ..Default::default() };
    let opts = ForwardOptions::default();
    let weights: Vec<GpuWeights> = models.iter().map(|m| GpuWeights::for_model(m.uid)).collect();
    let plans: Vec<Plan> = models.iter().zip(&weights).map(|(m, w)| Plan::build(&ctx, m, w, 64, 64, &opts, &req).unwrap()).collect();
    for (i, (m, p)) in models.iter().zip(&plans).enumerate() {
        let got = p.run(&ctx, &x, 0, 0.0).unwrap().raw.unwrap();
        let want = m.forward(&mut Cpu::default(), &x, &opts).unwrap().raw;
        assert_close(&format!("model {i} of three on one context"), &got, &want, RAW);
    }
    // Another model's weights are refused, not silently used.
    assert!(Plan::build(&ctx, &models[1], &weights[2], 64, 64, &opts, &req).is_err());
}
