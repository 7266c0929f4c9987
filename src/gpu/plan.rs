//! Plan once, run many: a [`Plan`] holds every buffer, bind group and dispatch of a frame for one
//! input size and dropout setting, recorded once through the model; a frame is one input upload,
//! one seed/confidence write, one command buffer, one submit and one readback of the NMS
//! candidates (and of whatever else [`PlanRequest`] asks for).

use std::sync::Arc;

use crate::error::{Result, UtmError};
use crate::gpu::context::GpuContext;
use crate::gpu::detect;
use crate::gpu::recorder::{encode_steps, floats, map_all, staging, FrameUniform, GpuTensor, Recorder, Step};
use crate::tensor::Tensor;

/// What a plan reads back besides the NMS candidates.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct PlanRequest {
    /// The whole decoded output (for dumps and tests).
    pub raw: bool,
    /// UTM's mean, variance and fused maps.
    pub maps: bool,
    /// Outputs of these layers (tests).
    pub layers: Vec<usize>,
}

/// Host copies of what a frame produced.
#[derive(Clone, Debug, Default)]
pub struct PlanOutputs {
    /// Decoded rows (`5 + nc` values each) whose objectness and best class score exceed the
    /// confidence, in row order.
    pub candidates: Vec<f32>,
    pub raw: Option<Tensor>,
    /// main_mean, main_var, aux_mean, aux_var, fused.
    pub maps: Option<[Tensor; 5]>,
    pub layers: Vec<(usize, Tensor)>,
}

struct Readback {
    shape: Vec<usize>,
    src: Arc<wgpu::Buffer>,
    staging: wgpu::Buffer,
}

impl Readback {
    fn bytes(&self) -> u64 {
        4 * self.shape.iter().product::<usize>() as u64
    }
}

/// Every step of a frame for one input size and dropout setting.
pub struct Plan {
    pub steps: Vec<Step>,
    input_shape: Vec<usize>,
    input: Arc<wgpu::Buffer>,
    frame: Arc<wgpu::Buffer>,
    count: Arc<wgpu::Buffer>,
    candidates: Arc<wgpu::Buffer>,
    /// Candidate rows copied back with the first readback; more take a second copy.
    cap: std::cell::Cell<usize>,
    no: usize,
    reads: Vec<(String, Readback)>,
    count_staging: wgpu::Buffer,
    cand_staging: std::cell::RefCell<wgpu::Buffer>,
}

impl Plan {
    /// Record the whole frame of `model` for an input of `h x w` with `opts`.
    pub fn build(ctx: &GpuContext, model: &crate::model::Model, h: usize, w: usize, opts: &crate::model::ForwardOptions, req: &PlanRequest) -> Result<Plan> {
        // Shapes first: a tensor no storage binding can hold is rejected before anything is allocated.
        let cost = crate::backend::cost::frame_cost(model, h, w, opts)?;
        let limit = ctx.limits.max_storage_buffer_binding_size.min(ctx.limits.max_buffer_size);
        if cost.max_tensor_bytes > limit {
            return Err(UtmError::Gpu(format!(
                "a {w}x{h} frame needs a {}-byte tensor, over the device's {limit}-byte storage buffer limit",
                cost.max_tensor_bytes
            )));
        }
        ctx.scoped("planning the GPU frame", || {
            let mut rec = Recorder::new(ctx)?;
            let input = Tensor::zeros(vec![1, model.config.ch, h, w]);
            let out = model.forward(&mut rec, &input, opts)?;
            let (rows, no) = (out.raw.shape[1], out.raw.shape[2]);
            let count = rec.tensor("candidate count", vec![1])?;
            let candidates = rec.tensor("candidates", vec![rows, no + 1])?;
            detect::compact(&mut rec, &out.raw, &count, &candidates)?;
            let mut wanted: Vec<(String, GpuTensor)> = Vec::new();
            if req.raw {
                wanted.push(("raw".into(), out.raw.clone()));
            }
            if req.maps
                && let Some(m) = &out.maps
            {
                for (n, t) in [("main_mean", &m.main_mean), ("main_var", &m.main_var), ("aux_mean", &m.aux_mean), ("aux_var", &m.aux_var), ("fused", &m.fused)] {
                    wanted.push((n.into(), t.clone()));
                }
            }
            for &l in &req.layers {
                let t = out.layers.get(l).and_then(Option::as_ref).ok_or_else(|| UtmError::Input(format!("layer {l} has no output")))?;
                wanted.push((format!("layer{l}"), t.clone()));
            }
            let input = rec.input.clone().ok_or_else(|| UtmError::Gpu("the model uploaded no input".into()))?;
            let frame = rec.frame.clone();
            let mut keep: Vec<usize> = wanted.iter().map(|(_, t)| t.id).collect();
            keep.extend([count.id, candidates.id, input.id]);
            let (steps, bufs) = rec.finish(&keep)?;
            let mut reads = Vec::with_capacity(wanted.len());
            for (name, t) in wanted {
                let staging = staging(ctx, &name, 4 * t.len() as u64)?;
                reads.push((name, Readback { shape: t.shape.clone(), src: bufs[t.id].clone(), staging }));
            }
            let cap = rows.min(4096);
            let count_staging = staging(ctx, "count readback", 4)?;
            let cand_staging = staging(ctx, "candidate readback", (4 * cap * (no + 1)) as u64)?;
            Ok(Plan {
                steps,
                input_shape: input.shape.clone(),
                input: bufs[input.id].clone(),
                frame,
                count: bufs[count.id].clone(),
                candidates: bufs[candidates.id].clone(),
                cap: std::cell::Cell::new(cap),
                no,
                reads,
                count_staging,
                cand_staging: std::cell::RefCell::new(cand_staging),
            })
        })
    }

    /// The number of dispatches a frame encodes.
    pub fn dispatches(&self) -> usize {
        self.steps.len()
    }

    fn encode(&self, ctx: &GpuContext) -> wgpu::CommandBuffer {
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("utm frame") });
        enc.clear_buffer(&self.count, 0, None);
        encode_steps(&mut enc, &self.steps);
        enc.copy_buffer_to_buffer(&self.count, 0, &self.count_staging, 0, 4);
        let cap_bytes = (4 * self.cap.get() * (self.no + 1)) as u64;
        enc.copy_buffer_to_buffer(&self.candidates, 0, &self.cand_staging.borrow(), 0, cap_bytes);
        for (_, r) in &self.reads {
            enc.copy_buffer_to_buffer(&r.src, 0, &r.staging, 0, r.bytes());
        }
        enc.finish()
    }

    /// Run one frame: `input` must have the planned shape.
    pub fn run(&self, ctx: &GpuContext, input: &Tensor, seed: u32, conf: f32) -> Result<PlanOutputs> {
        if input.shape() != self.input_shape {
            return Err(UtmError::Input(format!("plan for input {:?} got {:?}", self.input_shape, input.shape())));
        }
        ctx.scoped("running a GPU frame", || {
            ctx.queue.write_buffer(&self.input, 0, bytemuck::cast_slice(input.data()));
            ctx.queue.write_buffer(&self.frame, 0, bytemuck::bytes_of(&FrameUniform { seed, conf, pad: [0; 2] }));
            ctx.queue.submit([self.encode(ctx)]);
            let row = self.no + 1;
            let mut bufs: Vec<(&wgpu::Buffer, u64)> = vec![(&self.count_staging, 4)];
            let cand = self.cand_staging.borrow();
            bufs.push((&cand, (4 * self.cap.get() * row) as u64));
            for (_, r) in &self.reads {
                bufs.push((&r.staging, r.bytes()));
            }
            let mut data = map_all(ctx, &bufs)?;
            drop(cand);
            let count = u32::from_le_bytes([data[0][0], data[0][1], data[0][2], data[0][3]]) as usize;
            let mut cands = floats(&data[1]);
            cands.truncate(count.min(self.cap.get()) * row);
            if count > self.cap.get() {
                cands = self.read_all_candidates(ctx, count)?;
            }
            let mut out = PlanOutputs { candidates: sort_candidates(cands, row), ..Default::default() };
            let mut maps = Vec::new();
            for ((name, r), bytes) in self.reads.iter().zip(data.drain(2..)) {
                let t = Tensor::new(r.shape.clone(), floats(&bytes))?;
                match name.as_str() {
                    "raw" => out.raw = Some(t),
                    n if n.starts_with("layer") => out.layers.push((n[5..].parse().unwrap_or(0), t)),
                    _ => maps.push(t),
                }
            }
            if let Ok(m) = <[Tensor; 5]>::try_from(maps) {
                out.maps = Some(m);
            }
            Ok(out)
        })
    }

    /// More candidates than the readback holds: copy them all, and keep the larger capacity.
    fn read_all_candidates(&self, ctx: &GpuContext, count: usize) -> Result<Vec<f32>> {
        let row = self.no + 1;
        let bytes = (4 * count * row) as u64;
        let big = staging(ctx, "candidate readback", bytes)?;
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("candidates") });
        enc.copy_buffer_to_buffer(&self.candidates, 0, &big, 0, bytes);
        ctx.queue.submit([enc.finish()]);
        let data = map_all(ctx, &[(&big, bytes)])?;
        self.cap.set(count);
        *self.cand_staging.borrow_mut() = big;
        Ok(floats(&data[0]))
    }
}

/// Candidate records `[row index, values...]` in row order, without the index.
fn sort_candidates(flat: Vec<f32>, row: usize) -> Vec<f32> {
    let mut recs: Vec<&[f32]> = flat.chunks_exact(row).collect();
    recs.sort_by(|a, b| a[0].total_cmp(&b[0]));
    recs.iter().flat_map(|r| r[1..].iter().copied()).collect()
}
