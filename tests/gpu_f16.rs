//! f16 storage (activations and weights in 16-bit floats, arithmetic in f32) against the fixtures'
//! golden outputs and the CPU reference, with the tolerances named here: the same detections on
//! bus.jpg and on the UTM fixtures, raw outputs within `RAW_F16`, MC variance maps within
//! `VAR_F16`. Every kernel at f16 against the CPU on odd shapes within `OP_F16`. Skipped where
//! the adapter lacks SHADER_F16 (lavapipe has it, so CI runs these).

mod common;

use common::gpu::gpu;
use common::*;
use utm::backend::cpu::Cpu;
use utm::backend::{Backend, Conv2d, ConvId, Epilogue, Guidance, GuidedFusion, SoftmaxAxis};
use utm::checkpoint::Checkpoint;
use utm::gpu::conv::Variant;
use utm::gpu::kernels::{ConvChoice, Precision};
use utm::gpu::{GpuContext, GpuWeights, Plan, PlanRequest, Recorder, RecorderOptions};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::post::{nms, Box2, NmsParams};
use utm::{rng, Tensor};

/// One kernel at f16 against the CPU in f32: inputs, weights and the output each rounded to
/// f16 (relative 2^-11), accumulated in f32 (measured on lavapipe: up to 6e-4 of the largest value).
const OP_F16: Tol = Tol { name: "OP_F16", atol: 0.0, rtol: 2e-3, relative_to_max: true };
/// The decoded output after a whole network at f16, in pixels and probabilities: 1 px plus 1%
/// (measured on lavapipe: up to 2 px on boxes ~255 px wide, 0.8%, depending on the kernels picked).
const RAW_F16: Tol = Tol { name: "RAW_F16", atol: 1.0, rtol: 1e-2, relative_to_max: false };
/// Feature maps after a network at f16 (the fused feature, the MC means), relative to the largest
/// (measured: up to 3.2e-3).
const FEATURE_F16: Tol = Tol { name: "FEATURE_F16", atol: 0.0, rtol: 1e-2, relative_to_max: true };
/// MC variance maps at f16, relative to the map's largest variance (measured: up to 2.2e-3).
const VAR_F16: Tol = Tol { name: "VAR_F16", atol: 0.0, rtol: 1e-2, relative_to_max: true };
/// Detections at f16: same count and classes, scores within this, corners within `BOX_F16` px
/// (measured: scores 9e-4, corners 0.08 px).
const SCORE_F16: f32 = 5e-3;
const BOX_F16: f32 = 0.5;

fn f16_gpu() -> Option<GpuContext> {
    let ctx = gpu()?;
    if !ctx.has_f16() {
        eprintln!("skipping f16 tests: {} has no SHADER_F16", ctx.describe());
        return None;
    }
    Some(ctx)
}

fn load(path: &std::path::Path) -> Model {
    Model::load(&Checkpoint::from_file(path).unwrap()).unwrap()
}

fn plan(ctx: &GpuContext, model: &Model, x: &Tensor, opts: &ForwardOptions, precision: Precision) -> Plan {
    let req = PlanRequest { raw: true, maps: model.utm.is_some(), precision, ..Default::default() };
    Plan::build(ctx, model, &GpuWeights::for_model(model.uid), x.shape()[2], x.shape()[3], opts, &req).unwrap()
}

fn assert_same_dets(what: &str, ours: &[Box2], want: &[Box2]) {
    assert_eq!(ours.len(), want.len(), "{what}: detection count");
    let (mut ds, mut db) = (0.0f32, 0.0f32);
    for (a, b) in ours.iter().zip(want) {
        assert_eq!(a.class, b.class, "{what}: class");
        ds = ds.max((a.score - b.score).abs());
        for (x, y) in [a.x1, a.y1, a.x2, a.y2].iter().zip([b.x1, b.y1, b.x2, b.y2]) {
            db = db.max((x - y).abs());
        }
    }
    eprintln!("{what}: {} detections, max score error {ds:.2e}, max box error {db:.2e} px", ours.len());
    assert!(ds <= SCORE_F16 && db <= BOX_F16, "{what}: score error {ds}, box error {db} px");
}

fn golden_boxes(t: &Tensor) -> Vec<Box2> {
    t.data().chunks(6).map(|g| Box2 { x1: g[0], y1: g[1], x2: g[2], y2: g[3], score: g[4], class: g[5] as usize }).collect()
}

#[test]
fn yolov5n_bus_at_f16_gives_the_same_detections() {
    let (Some(ctx), Some(dir)) = (f16_gpu(), fixtures()) else { return };
    let model = load(&dir.join("yolov5n-coco.safetensors"));
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let p = plan(&ctx, &model, &g["input"], &ForwardOptions::default(), Precision::F16);
    let out = p.run(&ctx, &g["input"], 0, NmsParams::DETECT.conf).unwrap();
    assert_close("f16 yolov5n raw", out.raw.as_ref().unwrap(), &g["raw"], RAW_F16);
    assert_same_dets("f16 yolov5n bus.jpg", &nms(&out.candidates, 85, &NmsParams::DETECT), &golden_boxes(&g["dets"]));
}

fn utm_at_f16(ckpt: &str, golden: &str) {
    let (Some(ctx), Some(dir)) = (f16_gpu(), fixtures()) else { return };
    let model = load(&dir.join(ckpt));
    let g = read_golden(&dir.join("golden").join(golden));
    let x = &g["input"];
    let p = plan(&ctx, &model, x, &ForwardOptions::default(), Precision::F16);
    let out = p.run(&ctx, x, 0, NmsParams::EVAL.conf).unwrap();
    assert_close(&format!("f16 {golden} raw"), out.raw.as_ref().unwrap(), &g["raw"], RAW_F16);
    assert_close(&format!("f16 {golden} fused"), &out.maps.as_ref().unwrap().fused, &g["fused"], FEATURE_F16);
    assert_same_dets(&format!("f16 {golden}"), &nms(&out.candidates, 85, &NmsParams::EVAL), &golden_boxes(&g["dets"]));
    // MC dropout: the same masks; means and variances within the named tolerances.
    let mc = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 77 }) };
    let want = model.forward(&mut Cpu::default(), x, &mc).unwrap();
    let got = plan(&ctx, &model, x, &mc, Precision::F16).run(&ctx, x, 77, 0.001).unwrap();
    let (gm, wm) = (got.maps.unwrap(), want.maps.unwrap());
    assert_close(&format!("f16 {golden} mc main_var"), &gm.main_var, &wm.main_var, VAR_F16);
    assert_close(&format!("f16 {golden} mc aux_var"), &gm.aux_var, &wm.aux_var, VAR_F16);
    assert_close(&format!("f16 {golden} mc main_mean"), &gm.main_mean, &wm.main_mean, FEATURE_F16);
    assert_close(&format!("f16 {golden} mc fused"), &gm.fused, &wm.fused, FEATURE_F16);
    assert_close(&format!("f16 {golden} mc raw"), got.raw.as_ref().unwrap(), &want.raw, RAW_F16);
}

#[test]
fn utm_ugf_at_f16_matches_within_named_tolerances() {
    utm_at_f16("utm-ugf-yolov5n-coco.safetensors", "utm-ugf-yolov5n-det.safetensors");
}

#[test]
fn utm_va_at_f16_matches_within_named_tolerances() {
    utm_at_f16("utm-va-yolov5n-coco.safetensors", "utm-va-yolov5n-det.safetensors");
}

fn values(shape: &[usize], seed: u32) -> Tensor {
    let n: usize = shape.iter().product();
    let data = (0..n as u32).map(|i| (rng::mix(i ^ rng::mix(seed)) >> 8) as f32 / (1u32 << 23) as f32 - 1.0).collect();
    Tensor::new(shape.to_vec(), data).unwrap()
}

fn conv(c1: usize, c2: usize, k: usize, s: usize, p: usize, seed: u32) -> Conv2d {
    let scale = 1.0 / ((c1 * k * k) as f32).sqrt();
    let weight = values(&[c2 * c1 * k * k], seed).data().iter().map(|w| w * scale).collect();
    Conv2d { id: ConvId(0), name: format!("conv{seed}"), c1, c2, k, s, p, act: true, weight, bias: values(&[c2], seed + 1).into_data() }
}

fn f16_recorder(ctx: &GpuContext) -> Recorder<'_> {
    f16_recorder_with(ctx, RecorderOptions::for_adapter(ctx).conv)
}

fn f16_recorder_with(ctx: &GpuContext, conv: ConvChoice) -> Recorder<'_> {
    Recorder::with(ctx, RecorderOptions { conv, precision: Precision::F16, ..RecorderOptions::for_adapter(ctx) }).unwrap()
}

#[test]
fn every_kernel_at_f16_matches_cpu() {
    let Some(ctx) = f16_gpu() else { return };
    let mut cpu = Cpu::default();
    for (n, c1, c2, h, w, k, s, p) in [(1, 3, 5, 7, 12, 1, 1, 0), (2, 5, 11, 9, 13, 3, 1, 1), (1, 4, 9, 11, 10, 3, 2, 1), (1, 1, 8, 13, 16, 6, 2, 2)] {
        let c = conv(c1, c2, k, s, p, 3);
        let (oh, ow) = c.out_hw(h, w).unwrap();
        let xs = values(&[n, c1, h, w], 4);
        let want = cpu.conv(&xs, &c, Epilogue::default()).unwrap();
        for kernel in Variant::candidates(&c, oh * ow) {
            let mut rec = f16_recorder_with(&ctx, ConvChoice::Kernel(kernel));
            let gx = rec.constant("x", &xs).unwrap();
            let gy = rec.conv(&gx, &c, Epilogue::default()).unwrap();
            let got = rec.execute(0, 0.0, &[&gy]).unwrap().remove(0);
            assert_close(&format!("f16 {} {k}x{k} s{s}", kernel.name()), &got, &want, OP_F16);
        }
    }
    let a = values(&[3, 5, 19, 23], 1);
    let b = values(&[3, 5, 19, 23], 2);
    let mut rec = f16_recorder(&ctx);
    let (ga, gb) = (rec.constant("a", &a).unwrap(), rec.constant("b", &b).unwrap());
    let outs = [
        rec.sigmoid(&ga).unwrap(),
        rec.mul(&ga, &gb).unwrap(),
        rec.concat(&[&ga, &gb]).unwrap(),
        rec.max_pool(&ga, 5).unwrap(),
        rec.pool_pyramid(&ga, 5, 3).unwrap().expect("one kernel"),
        rec.upsample2(&ga).unwrap(),
        rec.softmax(&ga, SoftmaxAxis::Spatial).unwrap(),
        rec.softmax(&ga, SoftmaxAxis::Channel).unwrap(),
        rec.mean_var(&ga).unwrap().1,
        rec.guided_fusion(&ga, &gb, GuidedFusion { axis: SoftmaxAxis::Spatial, guidance: Guidance::SelfGuided }).unwrap().expect("one kernel").fused,
    ];
    let got = rec.execute(0, 0.0, &outs.iter().collect::<Vec<_>>()).unwrap();
    let f = GuidedFusion { axis: SoftmaxAxis::Spatial, guidance: Guidance::SelfGuided };
    let pools = {
        let p1 = cpu.max_pool(&a, 5).unwrap();
        let p2 = cpu.max_pool(&p1, 5).unwrap();
        let p3 = cpu.max_pool(&p2, 5).unwrap();
        cpu.concat(&[&a, &p1, &p2, &p3]).unwrap()
    };
    let fused = {
        let (mm, vm) = cpu.mean_var(&a).unwrap();
        let (ma, va) = cpu.mean_var(&b).unwrap();
        utm::model::fusion::guided_feature(&mut cpu, [&mm, &vm, &ma, &va], f).unwrap()
    };
    let want = [
        cpu.sigmoid(&a).unwrap(),
        cpu.mul(&a, &b).unwrap(),
        cpu.concat(&[&a, &b]).unwrap(),
        cpu.max_pool(&a, 5).unwrap(),
        pools,
        cpu.upsample2(&a).unwrap(),
        cpu.softmax(&a, SoftmaxAxis::Spatial).unwrap(),
        cpu.softmax(&a, SoftmaxAxis::Channel).unwrap(),
        cpu.mean_var(&a).unwrap().1,
        fused,
    ];
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_close(&format!("f16 element op {i}"), g, w, OP_F16);
    }
}

#[test]
fn f16_is_refused_where_it_cannot_run() {
    let frame = utm::Frame::from_image(&image::DynamicImage::ImageRgb8(image::RgbImage::from_pixel(32, 32, image::Rgb([100, 100, 100]))));
    let mut det = utm::Detector::from_bytes(&common::synth::tiny_plain(3), utm::Device::Cpu).unwrap();
    let params = utm::DetectParams { precision: Precision::F16, ..Default::default() };
    let e = det.detect(&frame, &params).unwrap_err();
    assert!(matches!(e, utm::UtmError::Setting { ref name, ref reason } if name == "precision" && reason.contains("f32 only")), "{e}");
}
