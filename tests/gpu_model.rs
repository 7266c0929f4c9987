//! The whole forward on the GPU against the fixtures' goldens and the CPU reference, with dropout
//! off and on; the GPU memory budget; and the fault paths (oversized buffer, oversized grid, lost
//! device) that must give a typed error and no result.

mod common;

use common::gpu::gpu;
use common::synth::*;
use common::*;
use utm::backend::cpu::Cpu;
use utm::checkpoint::{random_checkpoint, yolov5_meta, Checkpoint};
use utm::gpu::{Plan, PlanRequest};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::post::{nms, NmsParams};
use utm::{DetectParams, Detector, Device, Frame, Tensor, UtmError};

/// GPU vs CPU over a whole network: float32 drift of two summation orders.
const GPU_NET: Tol = Tol { name: "GPU_NET", atol: 0.0, rtol: 1e-4, relative_to_max: true };

fn load(path: &std::path::Path) -> Model {
    Model::load(&Checkpoint::from_file(path).unwrap()).unwrap()
}

#[test]
fn yolov5n_on_gpu_matches_golden() {
    let (Some(dir), Some(ctx)) = (fixtures(), gpu()) else { return };
    let model = load(&dir.join("yolov5n-coco.safetensors"));
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let layers = vec![0, 4, 9, 17, 20, 23];
    let req = PlanRequest { raw: true, maps: false, layers: layers.clone() };
    let plan = Plan::build(&ctx, &model, 640, 480, &ForwardOptions::default(), &req).unwrap();
    let out = plan.run(&ctx, &g["input"], 0, NmsParams::DETECT.conf).unwrap();
    for (l, t) in &out.layers {
        assert_close(&format!("gpu yolov5n layer{l}"), t, &g[&format!("layer{l}")], FEATURE);
    }
    assert_eq!(out.layers.len(), layers.len());
    assert_close("gpu yolov5n raw", out.raw.as_ref().unwrap(), &g["raw"], RAW);
    let dets = nms(&out.candidates, 85, &NmsParams::DETECT);
    let golden: Vec<&[f32]> = g["dets"].data().chunks(6).collect();
    assert_eq!(dets.len(), golden.len());
    for (d, w) in dets.iter().zip(golden) {
        assert_eq!(d.class, w[5] as usize);
        assert!((d.score - w[4]).abs() < 1e-3 && (d.x1 - w[0]).abs() < 0.5 && (d.y2 - w[3]).abs() < 0.5, "{d:?} vs {w:?}");
    }
}

#[test]
fn detector_on_gpu_bus_jpg() {
    let (Some(dir), Some(_)) = (fixtures(), gpu()) else { return };
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let mut det = Detector::from_file(&dir.join("yolov5n-coco.safetensors"), Device::Gpu).unwrap();
    let frame = Frame::from_path(&dir.join("bus.jpg")).unwrap();
    let out = det.detect(&frame, &DetectParams::default()).unwrap();
    assert!(out.raw.is_none(), "only candidates are read back by default");
    let golden: Vec<&[f32]> = g["dets_original"].data().chunks(6).collect();
    assert_eq!(out.detections.len(), golden.len());
    for (d, w) in out.detections.iter().zip(golden) {
        assert_eq!(d.class, w[5] as usize);
        assert!((d.score - w[4]).abs() < 1e-3, "score {} vs {}", d.score, w[4]);
        for (a, b) in [d.x1, d.y1, d.x2, d.y2].iter().zip(w) {
            assert!((a - b).abs() < 0.5, "box {a} vs {b}");
        }
    }
    // A second frame reuses the plan.
    let again = det.detect(&frame, &DetectParams::default()).unwrap();
    assert_eq!(again.detections, out.detections);
}

fn utm_gpu_vs(ckpt: &str, golden: &str) {
    let (Some(dir), Some(ctx)) = (fixtures(), gpu()) else { return };
    let model = load(&dir.join(ckpt));
    let g = read_golden(&dir.join("golden").join(golden));
    let req = PlanRequest { raw: true, maps: true, layers: vec![] };
    let plan = Plan::build(&ctx, &model, 256, 320, &ForwardOptions::default(), &req).unwrap();
    let out = plan.run(&ctx, &g["input"], 0, NmsParams::EVAL.conf).unwrap();
    let [mm, mv, am, av, fused] = out.maps.unwrap();
    assert_close(&format!("gpu {golden} main_mean"), &mm, &g["main_mean"], FEATURE);
    assert_close(&format!("gpu {golden} aux_mean"), &am, &g["aux_mean"], FEATURE);
    assert!(mv.data().iter().chain(av.data()).all(|v| *v == 0.0), "dropout off: variance exactly 0");
    assert_close(&format!("gpu {golden} fused"), &fused, &g["fused"], FEATURE);
    assert_close(&format!("gpu {golden} raw"), out.raw.as_ref().unwrap(), &g["raw"], RAW);
    let dets = nms(&out.candidates, 85, &NmsParams::EVAL);
    assert_eq!(dets.len(), g["dets"].shape()[0]);
    assert!((dets[0].score - g["dets"].data()[4]).abs() < 1e-3);
    // MC dropout on, same seed: the GPU's masks, means and variances are the CPU's.
    let mc = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 77 }) };
    let plan = Plan::build(&ctx, &model, 256, 320, &mc, &req).unwrap();
    let got = plan.run(&ctx, &g["input"], 77, 0.001).unwrap();
    let want = model.forward(&mut Cpu::default(), &g["input"], &mc).unwrap();
    let maps = want.maps.unwrap();
    let names = ["main_mean", "main_var", "aux_mean", "aux_var", "fused"];
    let cpu_maps = [&maps.main_mean, &maps.main_var, &maps.aux_mean, &maps.aux_var, &maps.fused];
    for ((n, gm), cm) in names.iter().zip(got.maps.as_ref().unwrap()).zip(cpu_maps) {
        assert_close(&format!("gpu mc {golden} {n}"), gm, cm, GPU_NET);
    }
    assert!(got.maps.unwrap()[1].data().iter().any(|v| *v > 0.0));
    assert_close(&format!("gpu mc {golden} raw"), got.raw.as_ref().unwrap(), &want.raw, RAW);
}

#[test]
fn utm_ugf_on_gpu() {
    utm_gpu_vs("utm-ugf-yolov5n-coco.safetensors", "utm-ugf-yolov5n-det.safetensors");
}

#[test]
fn utm_va_on_gpu() {
    utm_gpu_vs("utm-va-yolov5n-coco.safetensors", "utm-va-yolov5n-det.safetensors");
}

#[test]
fn every_fusion_rule_on_gpu_matches_cpu() {
    let Some(ctx) = gpu() else { return };
    let x = Tensor::new(vec![1, 3, 64, 96], (0..3 * 64 * 96).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect()).unwrap();
    for name in utm::model::Fusion::NAMES {
        let model = Model::load(&Checkpoint::from_bytes(&tiny_utm(name, 5)).unwrap()).unwrap();
        let mc = ForwardOptions { mc: Some(McOptions { samples: 3, seed: 9 }) };
        let req = PlanRequest { raw: true, maps: true, layers: vec![] };
        let got = Plan::build(&ctx, &model, 64, 96, &mc, &req).unwrap().run(&ctx, &x, 9, 0.0).unwrap();
        let want = model.forward(&mut Cpu::default(), &x, &mc).unwrap();
        assert_close(&format!("gpu {name} fused"), &got.maps.unwrap()[4], &want.maps.unwrap().fused, GPU_NET);
        assert_close(&format!("gpu {name} raw"), got.raw.as_ref().unwrap(), &want.raw, RAW);
    }
}

#[test]
fn utm_s_plan_at_640x512_t5_stays_under_256_mb() {
    let Some(ctx) = gpu() else { return };
    let bytes = random_checkpoint(yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence")), Some(5), 1).unwrap();
    let model = Model::load(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    let before = ctx.allocated_bytes();
    let mc = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 0 }) };
    let plan = Plan::build(&ctx, &model, 512, 640, &mc, &PlanRequest { raw: false, maps: true, layers: vec![] }).unwrap();
    let used = ctx.allocated_bytes() - before;
    eprintln!("UTM-s 640x512 T=5: {} dispatches, {:.1} MB of GPU buffers", plan.dispatches(), used as f64 / 1e6);
    assert!(used < 256 << 20, "{used} bytes");
}

#[test]
fn oversized_buffer_and_grid_are_typed_errors() {
    let Some(ctx) = gpu() else { return };
    let before = ctx.allocated_bytes();
    let huge = ctx.limits.max_storage_buffer_binding_size + 4;
    let e = ctx.buffer("too big", huge, wgpu::BufferUsages::STORAGE).unwrap_err();
    assert!(matches!(e, UtmError::Gpu(ref m) if m.contains("limit")), "{e}");
    assert_eq!(ctx.allocated_bytes(), before, "nothing was allocated");
    let max = ctx.limits.max_compute_workgroups_per_dimension;
    assert_eq!(utm::gpu::recorder::fold(&ctx, max + 1, "t").unwrap(), (max, 2), "large grids fold onto y");
    assert!(matches!(utm::gpu::recorder::fold(&ctx, u32::MAX, "t"), Err(UtmError::Gpu(_))));
}

#[test]
fn a_frame_too_large_for_the_device_is_rejected_before_allocating() {
    let Some(ctx) = gpu() else { return };
    let model = Model::load(&Checkpoint::from_bytes(&tiny_plain(3)).unwrap()).unwrap();
    // Layer 0 outputs 8 channels at half resolution: 8 * (s/2)^2 * 4 = 8 s^2 bytes, over the limit.
    let limit = ctx.limits.max_storage_buffer_binding_size.min(ctx.limits.max_buffer_size);
    let side = ((limit as f64 / 8.0).sqrt() as usize / 64 + 2) * 64;
    let before = ctx.allocated_bytes();
    let r = Plan::build(&ctx, &model, side, side, &ForwardOptions::default(), &PlanRequest::default());
    assert!(matches!(r, Err(UtmError::Gpu(ref m)) if m.contains("limit")), "{:?}", r.err());
    assert_eq!(ctx.allocated_bytes(), before, "nothing allocated");
}

#[test]
fn more_candidates_than_the_first_readback_holds() {
    let Some(ctx) = gpu() else { return };
    let model = Model::load(&Checkpoint::from_bytes(&tiny_plain(6)).unwrap()).unwrap();
    // 320x320: 3 * (40^2 + 20^2 + 10^2) = 6300 rows, over the 4096 read back at first; conf 0 keeps all.
    let req = PlanRequest { raw: true, maps: false, layers: vec![] };
    let plan = Plan::build(&ctx, &model, 320, 320, &ForwardOptions::default(), &req).unwrap();
    let x = Tensor::new(vec![1, 3, 320, 320], (0..3 * 320 * 320).map(|i| (i % 97) as f32 / 97.0).collect()).unwrap();
    for _ in 0..2 {
        let out = plan.run(&ctx, &x, 0, 0.0).unwrap();
        let raw = out.raw.unwrap();
        assert_eq!(raw.shape(), [1, 6300, 7]);
        assert_eq!(out.candidates, raw.data(), "every row, in row order");
    }
}

#[test]
fn lost_device_gives_an_error_and_no_result() {
    let Some(ctx) = gpu() else { return };
    let model = Model::load(&Checkpoint::from_bytes(&tiny_plain(3)).unwrap()).unwrap();
    let plan = Plan::build(&ctx, &model, 64, 64, &ForwardOptions::default(), &PlanRequest::default()).unwrap();
    let x = Tensor::zeros(vec![1, 3, 64, 64]);
    assert!(plan.run(&ctx, &x, 0, 0.25).is_ok());
    ctx.destroy();
    let r = plan.run(&ctx, &x, 0, 0.25);
    assert!(matches!(r, Err(UtmError::Gpu(_))), "{:?}", r.map(|o| o.candidates.len()));
}
