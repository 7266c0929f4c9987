//! GPU-only properties of a plan: its memory budget, the candidate readback growing past its first
//! capacity, and the fault paths (oversized buffer, oversized grid, a frame too large for the
//! device, a lost device) that must give a typed error and no result. The whole-model results on
//! the GPU are checked by the backend suite (`tests/model_suite.rs`).

mod common;

use common::gpu::gpu;
use common::synth::*;
use utm::checkpoint::Checkpoint;
use utm::gpu::kernels::ConvFamily;
use utm::gpu::{GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::synthetic::{random_checkpoint, yolov5_meta};
use utm::{Tensor, UtmError};

fn plan(ctx: &utm::gpu::GpuContext, model: &Model, h: usize, w: usize, opts: &ForwardOptions, req: &PlanRequest) -> utm::Result<Plan> {
    Plan::build(ctx, model, &GpuWeights::for_model(model.uid), h, w, opts, req)
}

#[test]
fn utm_s_plan_at_640x512_t5_stays_under_256_mb_and_60_dispatches() {
    let Some(ctx) = gpu() else { return };
    let bytes = random_checkpoint(yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence")), Some(5), 1).unwrap();
    let model = Model::load(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    let before = ctx.allocated_bytes();
    let mc = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 0 }) };
    // The adapter's fixed kernels: the memory does not depend on the tuner's picks (and measuring
    // every shape of this frame on a software adapter would take most of a minute).
    let conv = Some(ConvFamily::for_adapter(ctx.info.device_type));
    let p = plan(&ctx, &model, 512, 640, &mc, &PlanRequest { raw: false, maps: true, layers: vec![], conv, ..Default::default() }).unwrap();
    let used = ctx.allocated_bytes() - before;
    eprintln!("UTM-s 640x512 T=5: {} dispatches, {:.1} MB of GPU buffers", p.dispatches(), used as f64 / 1e6);
    assert!(used < 256 << 20, "{used} bytes");
    // The fusions hold: the branches grouped, C3 without its Concat, the guided fusion, SPPF and
    // the decode with its compaction one dispatch each, the head's Concats written in place.
    assert!(p.dispatches() <= 60, "{} dispatches", p.dispatches());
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
    let r = plan(&ctx, &model, side, side, &ForwardOptions::default(), &PlanRequest::default());
    assert!(matches!(r, Err(UtmError::Gpu(ref m)) if m.contains("limit")), "{:?}", r.err());
    assert_eq!(ctx.allocated_bytes(), before, "nothing allocated");
}

#[test]
fn more_candidates_than_the_first_readback_holds() {
    let Some(ctx) = gpu() else { return };
    let model = Model::load(&Checkpoint::from_bytes(&tiny_plain(6)).unwrap()).unwrap();
    // 320x320: 3 * (40^2 + 20^2 + 10^2) = 6300 rows, over the 4096 read back at first; conf 0 keeps all.
    let req = PlanRequest { raw: true, maps: false, layers: vec![], conv: None, ..Default::default() };
    let p = plan(&ctx, &model, 320, 320, &ForwardOptions::default(), &req).unwrap();
    let x = Tensor::new(vec![1, 3, 320, 320], (0..3 * 320 * 320).map(|i| (i % 97) as f32 / 97.0).collect()).unwrap();
    for _ in 0..2 {
        let out = p.run(&ctx, &x, 0, 0.0).unwrap();
        let raw = out.raw.unwrap();
        assert_eq!(raw.shape(), [1, 6300, 7]);
        assert_eq!(out.candidates, raw.data(), "every row, in row order");
    }
}

#[test]
fn lost_device_gives_an_error_and_no_result() {
    let Some(ctx) = gpu() else { return };
    let model = Model::load(&Checkpoint::from_bytes(&tiny_plain(3)).unwrap()).unwrap();
    let p = plan(&ctx, &model, 64, 64, &ForwardOptions::default(), &PlanRequest::default()).unwrap();
    let x = Tensor::zeros(vec![1, 3, 64, 64]);
    assert!(p.run(&ctx, &x, 0, 0.25).is_ok());
    ctx.destroy();
    let r = p.run(&ctx, &x, 0, 0.25);
    assert!(matches!(r, Err(UtmError::Gpu(_))), "{:?}", r.map(|o| o.candidates.len()));
}
