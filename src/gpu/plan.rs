//! Plan once, run many: a [`Plan`] holds every buffer, bind group and dispatch of a frame for one
//! input size and dropout setting, recorded once through the model; a frame is one input upload,
//! one seed/confidence write, one command buffer, one submit and one readback of the NMS
//! candidates (and of whatever else [`PlanRequest`] asks for).

use std::sync::Arc;

use crate::error::{Result, UtmError};
use crate::gpu::context::to_f16_bytes;
use crate::gpu::context::GpuContext;
use crate::gpu::kernels::{ConvChoice, ConvFamily, Precision};
use crate::gpu::recorder::finish::Step;
use crate::gpu::recorder::run::{block_on, decode_values, encode_steps, floats, map_all_async, staging, stored_bytes};
use crate::gpu::recorder::{FrameUniform, GpuTensor, Recorder, RecorderOptions};
use crate::gpu::weights::GpuWeights;
use crate::model::{ForwardOptions, Model, UtmMaps};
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
    /// Force a convolution design (tests, benchmarks); `None`: the tuner picks per shape.
    pub conv: Option<ConvFamily>,
    /// How activations and weights are stored (f16 needs an adapter with `SHADER_F16`).
    pub precision: Precision,
}

/// Host copies of what a frame produced.
#[derive(Clone, Debug, Default)]
pub struct PlanOutputs {
    /// Decoded rows (`5 + nc` values each) whose objectness and best class score exceed the
    /// confidence, in row order.
    pub candidates: Vec<f32>,
    /// The whole decoded output `(1, rows, 5 + nc)` in input pixels, when [`PlanRequest::raw`].
    pub raw: Option<Tensor>,
    /// UTM's maps, each `(1, C, h, w)`, when [`PlanRequest::maps`] and the model is a UTM.
    pub maps: Option<UtmMaps<Tensor>>,
    /// The requested layer outputs, in request order.
    pub layers: Vec<(usize, Tensor)>,
}

/// What one readback holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ReadKind {
    Raw,
    MainMean,
    MainVar,
    AuxMean,
    AuxVar,
    Fused,
    Layer(usize),
}

struct Readback {
    kind: ReadKind,
    shape: Vec<usize>,
    dtype: Precision,
    src: Arc<wgpu::Buffer>,
    staging: wgpu::Buffer,
}

impl Readback {
    fn len(&self) -> usize {
        self.shape.iter().product()
    }

    fn bytes(&self) -> u64 {
        stored_bytes(self.len(), self.dtype)
    }
}

/// Every step of a frame for one input size and dropout setting.
pub struct Plan {
    /// Every dispatch of a frame, in order.
    pub steps: Vec<Step>,
    input_shape: Vec<usize>,
    input: Arc<wgpu::Buffer>,
    precision: Precision,
    frame: Arc<wgpu::Buffer>,
    count: Arc<wgpu::Buffer>,
    candidates: Arc<wgpu::Buffer>,
    /// Candidate rows copied back with the first readback; more take a second copy.
    cap: std::cell::Cell<usize>,
    no: usize,
    reads: Vec<Readback>,
    count_staging: wgpu::Buffer,
    cand_staging: std::cell::RefCell<wgpu::Buffer>,
    /// The model's weights the steps bind (kept alive with the plan).
    _weights: GpuWeights,
}

impl Plan {
    /// Record the whole frame of `model` for an input of `h x w` with `opts`, its convolutions
    /// reading the buffers of `weights` (which must be this model's: [`GpuWeights::for_model`]).
    pub fn build(ctx: &GpuContext, model: &Model, weights: &GpuWeights, h: usize, w: usize, opts: &ForwardOptions, req: &PlanRequest) -> Result<Plan> {
        weights.check_owner(model.uid)?;
        ctx.check_precision(req.precision)?;
        // Shapes first: a tensor no storage binding can hold is rejected before anything is allocated.
        let cost = model.frame_cost(h, w, opts)?;
        let limit = ctx.limits.max_storage_buffer_binding_size.min(ctx.limits.max_buffer_size);
        if cost.max_tensor_bytes > limit {
            return Err(UtmError::Gpu(format!(
                "a {w}x{h} frame needs a {}-byte tensor, over the device's {limit}-byte storage buffer limit",
                cost.max_tensor_bytes
            )));
        }
        let plan = ctx.scoped("planning the GPU frame", || Self::record(ctx, model, weights, h, w, opts, req))?;
        ctx.save_caches();
        Ok(plan)
    }

    fn record(ctx: &GpuContext, model: &Model, weights: &GpuWeights, h: usize, w: usize, opts: &ForwardOptions, req: &PlanRequest) -> Result<Plan> {
        let conv = req.conv.map_or(ConvChoice::Tuned, ConvChoice::Family);
        let options = RecorderOptions { conv, precision: req.precision, compact: true, ..RecorderOptions::for_adapter(ctx) };
        let mut rec = Recorder::with_weights(ctx, weights.clone(), options)?;
        let input = rec.input_tensor(vec![1, model.config.ch, h, w])?;
        let out = model.forward_from(&mut rec, input.clone(), (h, w), opts)?;
        let (rows, no) = (out.raw.shape[1], out.raw.shape[2]);
        // The decode compacted the candidates as it wrote the rows.
        let (count, candidates) = rec.candidates.take().ok_or_else(|| UtmError::Internal("the plan's Detect decode recorded no candidate list".into()))?;
        let wanted = wanted(req, &out)?.into_iter().map(|(kind, t)| Ok((kind, crate::gpu::elementwise::dense(&mut rec, &t)?))).collect::<Result<Vec<_>>>()?;
        let frame = rec.frame.clone();
        let mut keep: Vec<usize> = wanted.iter().map(|(_, t)| t.id).collect();
        keep.extend([count.id, candidates.id, input.id]);
        let rec_dtypes: Vec<Precision> = (0..=keep.iter().copied().max().unwrap_or(0)).map(|id| rec.dtype(id)).collect();
        let done = rec.finish(&keep)?;
        let bufs = &done.buffers;
        let mut reads = Vec::with_capacity(wanted.len());
        for (kind, t) in wanted {
            let dtype = rec_dtypes[t.id];
            let staging = staging(ctx, &format!("{kind:?} readback"), stored_bytes(t.len(), dtype))?;
            reads.push(Readback { kind, shape: t.shape.clone(), dtype, src: bufs[t.id].clone(), staging });
        }
        let cap = rows.min(4096);
        Ok(Plan {
            input_shape: input.shape.clone(),
            input: bufs[input.id].clone(),
            precision: req.precision,
            frame,
            count: bufs[count.id].clone(),
            candidates: bufs[candidates.id].clone(),
            cap: std::cell::Cell::new(cap),
            no,
            reads,
            count_staging: staging(ctx, "count readback", 4)?,
            cand_staging: std::cell::RefCell::new(staging(ctx, "candidate readback", (4 * cap * (no + 1)) as u64)?),
            steps: done.steps,
            _weights: weights.clone(),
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
        for r in &self.reads {
            enc.copy_buffer_to_buffer(&r.src, 0, &r.staging, 0, r.bytes());
        }
        enc.finish()
    }

    /// Run one frame: `input` must have the planned shape.
    pub fn run(&self, ctx: &GpuContext, input: &Tensor, seed: u32, conf: f32) -> Result<PlanOutputs> {
        block_on(self.run_async(ctx, input, seed, conf))
    }

    /// [`Plan::run`] without blocking on the readback (a browser's GPU answers with promises);
    /// natively it is ready as soon as the GPU has finished.
    pub async fn run_async(&self, ctx: &GpuContext, input: &Tensor, seed: u32, conf: f32) -> Result<PlanOutputs> {
        if input.shape() != self.input_shape {
            return Err(UtmError::Input(format!("plan for input {:?} got {:?}", self.input_shape, input.shape())));
        }
        ctx.scoped_async("running a GPU frame", self.frame(ctx, input, seed, conf)).await
    }

    async fn frame(&self, ctx: &GpuContext, input: &Tensor, seed: u32, conf: f32) -> Result<PlanOutputs> {
        match self.precision {
            Precision::F32 => ctx.queue.write_buffer(&self.input, 0, bytemuck::cast_slice(input.data())),
            Precision::F16 => ctx.queue.write_buffer(&self.input, 0, &to_f16_bytes(input.data())),
        }
        ctx.queue.write_buffer(&self.frame, 0, bytemuck::bytes_of(&FrameUniform { seed, conf, pad: [0; 2] }));
        ctx.queue.submit([self.encode(ctx)]);
        let row = self.no + 1;
        // A handle of the staging buffer, not a borrow held across the await.
        let cand = self.cand_staging.borrow().clone();
        let mut bufs: Vec<(&wgpu::Buffer, u64)> = vec![(&self.count_staging, 4), (&cand, (4 * self.cap.get() * row) as u64)];
        for r in &self.reads {
            bufs.push((&r.staging, r.bytes()));
        }
        let mut data = map_all_async(ctx, &bufs).await?;
        let count = u32::from_le_bytes([data[0][0], data[0][1], data[0][2], data[0][3]]) as usize;
        let mut cands = floats(&data[1]);
        cands.truncate(count.min(self.cap.get()) * row);
        if count > self.cap.get() {
            cands = self.read_all_candidates(ctx, count).await?;
        }
        let read: Vec<(ReadKind, Tensor)> = self
            .reads
            .iter()
            .zip(data.drain(2..))
            .map(|(r, bytes)| Ok((r.kind, Tensor::new(r.shape.clone(), decode_values(&bytes, r.dtype, r.len()))?)))
            .collect::<Result<_>>()?;
        Ok(outputs(sort_candidates(cands, row), read))
    }

    /// More candidates than the readback holds: copy them all, and keep the larger capacity.
    async fn read_all_candidates(&self, ctx: &GpuContext, count: usize) -> Result<Vec<f32>> {
        let row = self.no + 1;
        let bytes = (4 * count * row) as u64;
        let big = staging(ctx, "candidate readback", bytes)?;
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("candidates") });
        enc.copy_buffer_to_buffer(&self.candidates, 0, &big, 0, bytes);
        ctx.queue.submit([enc.finish()]);
        let data = map_all_async(ctx, &[(&big, bytes)]).await?;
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

/// The tensors `req` asks for, with what each is.
fn wanted(req: &PlanRequest, out: &crate::model::ForwardOutput<GpuTensor>) -> Result<Vec<(ReadKind, GpuTensor)>> {
    let mut wanted = Vec::new();
    if req.raw {
        wanted.push((ReadKind::Raw, out.raw.clone()));
    }
    if req.maps
        && let Some(m) = &out.maps
    {
        use ReadKind::*;
        for (k, t) in [(MainMean, &m.main_mean), (MainVar, &m.main_var), (AuxMean, &m.aux_mean), (AuxVar, &m.aux_var), (Fused, &m.fused)] {
            wanted.push((k, t.clone()));
        }
    }
    for &l in &req.layers {
        let t = out.layers.get(l).and_then(Option::as_ref).ok_or_else(|| UtmError::Internal(format!("layer {l} has no output")))?;
        wanted.push((ReadKind::Layer(l), t.clone()));
    }
    Ok(wanted)
}

/// Sort what came back into the outputs it belongs to.
fn outputs(candidates: Vec<f32>, read: Vec<(ReadKind, Tensor)>) -> PlanOutputs {
    let mut out = PlanOutputs { candidates, ..Default::default() };
    let mut maps: [Option<Tensor>; 5] = Default::default();
    for (kind, t) in read {
        match kind {
            ReadKind::Raw => out.raw = Some(t),
            ReadKind::Layer(l) => out.layers.push((l, t)),
            ReadKind::MainMean => maps[0] = Some(t),
            ReadKind::MainVar => maps[1] = Some(t),
            ReadKind::AuxMean => maps[2] = Some(t),
            ReadKind::AuxVar => maps[3] = Some(t),
            ReadKind::Fused => maps[4] = Some(t),
        }
    }
    if let [Some(main_mean), Some(main_var), Some(aux_mean), Some(aux_var), Some(fused)] = maps {
        out.maps = Some(UtmMaps { main_mean, main_var, aux_mean, aux_var, fused });
    }
    out
}
