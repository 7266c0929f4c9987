//! Plan once, run many. A [`Recorder`] implements [`Backend`]: running the model over it creates,
//! once per input size, every activation buffer, uniform, bind group and dispatch of a frame as a
//! labelled step. A [`Plan`] then runs a frame with one input upload, one seed/confidence write, one
//! command buffer, one submit and one readback.

use std::sync::Arc;

use crate::backend::{Backend, Epilogue, SoftmaxAxis};
use crate::error::{Result, UtmError};
use crate::gpu::context::GpuContext;
use crate::gpu::kernels::Kernel;
use crate::gpu::{conv, detect, elementwise, reduce};
use crate::model::{ConvBlock, Detect};
use crate::tensor::Tensor;

/// A tensor on the GPU: a whole storage buffer holding (N, C, H, W) or (1, rows, no).
#[derive(Clone, Debug)]
pub struct GpuTensor {
    pub buf: Arc<wgpu::Buffer>,
    pub shape: Vec<usize>,
}

impl GpuTensor {
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn dims4(&self) -> Result<(usize, usize, usize, usize)> {
        match self.shape[..] {
            [n, c, h, w] => Ok((n, c, h, w)),
            _ => Err(UtmError::Input(format!("expected a rank-4 GPU tensor, got {:?}", self.shape))),
        }
    }
}

/// One recorded dispatch.
pub struct Step {
    pub label: String,
    pub kernel: Kernel,
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    groups: (u32, u32),
}

/// The per-frame uniform of `common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FrameUniform {
    seed: u32,
    conf: f32,
    pad: [u32; 2],
}

/// Records a frame's steps while the model runs over it.
pub struct Recorder<'a> {
    pub ctx: &'a GpuContext,
    pub steps: Vec<Step>,
    /// The per-frame uniform (seed, confidence), bound by dropout convolutions and compaction.
    pub frame: Arc<wgpu::Buffer>,
    /// Bound where a kernel's optional input is absent (a buffer may not be read and written by one dispatch).
    pub dummy: Arc<wgpu::Buffer>,
    input: Option<GpuTensor>,
}

/// `groups` workgroups folded onto a 2D grid within the device's per-dimension limit.
pub fn fold(ctx: &GpuContext, groups: u32, label: &str) -> Result<(u32, u32)> {
    let max = ctx.limits.max_compute_workgroups_per_dimension;
    if groups <= max {
        return Ok((groups.max(1), 1));
    }
    let y = groups.div_ceil(max);
    if y > max {
        return Err(UtmError::Gpu(format!("{label}: {groups} workgroups exceed the device's grid")));
    }
    Ok((max, y))
}

impl<'a> Recorder<'a> {
    pub fn new(ctx: &'a GpuContext) -> Result<Self> {
        let usage = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let frame = Arc::new(ctx.buffer("frame", std::mem::size_of::<FrameUniform>() as u64, usage)?);
        let dummy = Arc::new(ctx.buffer("dummy", 4, wgpu::BufferUsages::STORAGE)?);
        Ok(Recorder { ctx, steps: Vec::new(), frame, dummy, input: None })
    }

    /// A new activation buffer of `shape`.
    pub fn tensor(&self, label: &str, shape: Vec<usize>) -> Result<GpuTensor> {
        let n: usize = shape.iter().product();
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let buf = self.ctx.buffer(label, 4 * n as u64, usage)?;
        Ok(GpuTensor { buf: Arc::new(buf), shape })
    }

    /// A tensor holding `data` now (weights-like constants; kernel tests and benchmarks).
    pub fn constant(&self, label: &str, data: &Tensor) -> Result<GpuTensor> {
        let t = self.tensor(label, data.shape().to_vec())?;
        self.ctx.queue.write_buffer(&t.buf, 0, bytemuck::cast_slice(data.data()));
        Ok(t)
    }

    /// Run the recorded steps once (with `seed` and `conf` in the frame uniform) and read `outputs`
    /// back: one command buffer, one submit. For kernel tests and benchmarks; frames use [`Plan`].
    pub fn execute(&self, seed: u32, conf: f32, outputs: &[&GpuTensor]) -> Result<Vec<Tensor>> {
        let ctx = self.ctx;
        ctx.scoped("executing recorded steps", || {
            ctx.queue.write_buffer(&self.frame, 0, bytemuck::bytes_of(&FrameUniform { seed, conf, pad: [0; 2] }));
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
            encode_steps(&mut enc, &self.steps);
            let mut stagings = Vec::with_capacity(outputs.len());
            for t in outputs {
                let s = staging(ctx, "readback", 4 * t.len() as u64)?;
                enc.copy_buffer_to_buffer(&t.buf, 0, &s, 0, 4 * t.len() as u64);
                stagings.push(s);
            }
            ctx.queue.submit([enc.finish()]);
            let bufs: Vec<(&wgpu::Buffer, u64)> = stagings.iter().zip(outputs).map(|(s, t)| (s, 4 * t.len() as u64)).collect();
            let data = map_all(ctx, &bufs)?;
            data.iter().zip(outputs).map(|(d, t)| Tensor::new(t.shape.clone(), floats(d))).collect()
        })
    }

    /// Record one dispatch of `kernel`: binding 0 is `params`, bindings 1.. are `buffers` in order.
    pub fn step<P: bytemuck::Pod>(&mut self, kernel: Kernel, label: String, params: &P, buffers: &[&wgpu::Buffer], groups: u32) -> Result<()> {
        let pipeline = self.ctx.pipeline(kernel)?;
        let groups = fold(self.ctx, groups, &label)?;
        let usage = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let uniform = self.ctx.buffer(&label, std::mem::size_of::<P>() as u64, usage)?;
        self.ctx.queue.write_buffer(&uniform, 0, bytemuck::bytes_of(params));
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }];
        for (i, b) in buffers.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry { binding: i as u32 + 1, resource: b.as_entire_binding() });
        }
        let bind_group = self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&label),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        self.steps.push(Step { label, kernel, pipeline, bind_group, groups });
        Ok(())
    }
}

impl Backend for Recorder<'_> {
    type Tensor = GpuTensor;

    fn name(&self) -> String {
        self.ctx.describe()
    }

    fn upload(&mut self, xs: &Tensor) -> Result<GpuTensor> {
        let t = self.tensor("input", xs.shape().to_vec())?;
        self.input = Some(t.clone());
        Ok(t)
    }

    fn download(&mut self, _xs: &GpuTensor) -> Result<Tensor> {
        Err(UtmError::Gpu("a recorder has no data; read results through its plan".into()))
    }

    fn shape(&self, xs: &GpuTensor) -> Vec<usize> {
        xs.shape.clone()
    }

    fn conv(&mut self, xs: &GpuTensor, c: &ConvBlock, epi: Epilogue<'_, GpuTensor>) -> Result<GpuTensor> {
        conv::record(self, xs, c, &epi)
    }

    fn take_channel(&mut self, xs: &GpuTensor, c: usize) -> Result<GpuTensor> {
        elementwise::take_channel(self, xs, c)
    }

    fn concat(&mut self, xs: &[&GpuTensor]) -> Result<GpuTensor> {
        elementwise::concat(self, xs)
    }

    fn max_pool(&mut self, xs: &GpuTensor, k: usize) -> Result<GpuTensor> {
        elementwise::max_pool(self, xs, k)
    }

    fn upsample2(&mut self, xs: &GpuTensor) -> Result<GpuTensor> {
        elementwise::upsample2(self, xs)
    }

    fn mean_var(&mut self, xs: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
        reduce::mean_var(self, xs)
    }

    fn sigmoid(&mut self, xs: &GpuTensor) -> Result<GpuTensor> {
        elementwise::binary(self, xs, xs, elementwise::Op::Sigmoid)
    }

    fn softmax(&mut self, xs: &GpuTensor, axis: SoftmaxAxis) -> Result<GpuTensor> {
        reduce::softmax(self, xs, axis)
    }

    fn mul(&mut self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        elementwise::binary(self, a, b, elementwise::Op::Mul)
    }

    fn add(&mut self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        elementwise::binary(self, a, b, elementwise::Op::Add)
    }

    fn decode(&mut self, xs: &[&GpuTensor], head: &Detect) -> Result<GpuTensor> {
        detect::decode(self, xs, head)
    }
}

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
    src: GpuTensor,
    staging: wgpu::Buffer,
}

/// Every step of a frame for one input size and dropout setting.
pub struct Plan {
    pub steps: Vec<Step>,
    input: GpuTensor,
    frame: Arc<wgpu::Buffer>,
    count: GpuTensor,
    candidates: GpuTensor,
    /// Candidate rows copied back with the first readback; more take a second copy.
    cap: std::cell::Cell<usize>,
    no: usize,
    reads: Vec<(String, Readback)>,
    count_staging: wgpu::Buffer,
    cand_staging: std::cell::RefCell<wgpu::Buffer>,
}

/// Every step in one compute pass (WebGPU orders the dispatches' storage accesses).
fn encode_steps(enc: &mut wgpu::CommandEncoder, steps: &[Step]) {
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("utm forward"), timestamp_writes: None });
    for s in steps {
        pass.set_pipeline(&s.pipeline);
        pass.set_bind_group(0, &s.bind_group, &[]);
        pass.dispatch_workgroups(s.groups.0, s.groups.1, 1);
    }
}

fn staging(ctx: &GpuContext, label: &str, bytes: u64) -> Result<wgpu::Buffer> {
    ctx.buffer(label, bytes, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST)
}

/// Map every buffer of `bufs` (after the submit that filled them) and copy `len` bytes of each.
fn map_all(ctx: &GpuContext, bufs: &[(&wgpu::Buffer, u64)]) -> Result<Vec<Vec<u8>>> {
    let status = Arc::new(std::sync::Mutex::new(Vec::new()));
    for (b, len) in bufs {
        let s = status.clone();
        b.slice(..(*len).max(4)).map_async(wgpu::MapMode::Read, move |r| s.lock().expect("map status").push(r));
    }
    ctx.device
        .poll(wgpu::PollType::Wait { submission_index: None, timeout: None })
        .map_err(|e| UtmError::Gpu(format!("waiting for the GPU: {e}")))?;
    ctx.check_alive()?;
    let results = std::mem::take(&mut *status.lock().map_err(|_| UtmError::Gpu("map status poisoned".into()))?);
    if results.len() != bufs.len() || results.iter().any(|r| r.is_err()) {
        return Err(UtmError::Gpu("reading results back from the GPU failed".into()));
    }
    let mut out = Vec::with_capacity(bufs.len());
    for (b, len) in bufs {
        let view = b.slice(..(*len).max(4)).get_mapped_range().map_err(|e| UtmError::Gpu(format!("mapping a readback: {e}")))?;
        let bytes = view[..*len as usize].to_vec();
        drop(view);
        b.unmap();
        out.push(bytes);
    }
    Ok(out)
}

fn floats(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

impl Plan {
    /// Record the whole frame of `model` for an input of `h x w` with `opts`.
    pub fn build(ctx: &GpuContext, model: &crate::model::Model, h: usize, w: usize, opts: &crate::model::ForwardOptions, req: &PlanRequest) -> Result<Plan> {
        ctx.scoped("planning the GPU frame", || {
            let mut rec = Recorder::new(ctx)?;
            let input = Tensor::zeros(vec![1, model.config.ch, h, w]);
            let out = model.forward(&mut rec, &input, opts)?;
            let (rows, no) = (out.raw.shape[1], out.raw.shape[2]);
            let count = rec.tensor("candidate count", vec![1])?;
            let candidates = rec.tensor("candidates", vec![rows, no + 1])?;
            detect::compact(&mut rec, &out.raw, &count, &candidates)?;
            let mut reads = Vec::new();
            let mut read = |name: String, t: &GpuTensor| -> Result<()> {
                let staging = staging(ctx, &name, 4 * t.len() as u64)?;
                reads.push((name, Readback { src: t.clone(), staging }));
                Ok(())
            };
            if req.raw {
                read("raw".into(), &out.raw)?;
            }
            if req.maps
                && let Some(m) = &out.maps
            {
                for (n, t) in [("main_mean", &m.main_mean), ("main_var", &m.main_var), ("aux_mean", &m.aux_mean), ("aux_var", &m.aux_var), ("fused", &m.fused)] {
                    read(n.into(), t)?;
                }
            }
            for &l in &req.layers {
                let t = out.layers.get(l).and_then(Option::as_ref).ok_or_else(|| UtmError::Input(format!("layer {l} has no output")))?;
                read(format!("layer{l}"), t)?;
            }
            let cap = rows.min(4096);
            let count_staging = staging(ctx, "count readback", 4)?;
            let cand_staging = staging(ctx, "candidate readback", (4 * cap * (no + 1)) as u64)?;
            let input = rec.input.clone().ok_or_else(|| UtmError::Gpu("the model uploaded no input".into()))?;
            Ok(Plan {
                steps: rec.steps,
                input,
                frame: rec.frame,
                count,
                candidates,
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
        enc.clear_buffer(&self.count.buf, 0, None);
        encode_steps(&mut enc, &self.steps);
        enc.copy_buffer_to_buffer(&self.count.buf, 0, &self.count_staging, 0, 4);
        let cap_bytes = (4 * self.cap.get() * (self.no + 1)) as u64;
        enc.copy_buffer_to_buffer(&self.candidates.buf, 0, &self.cand_staging.borrow(), 0, cap_bytes);
        for (_, r) in &self.reads {
            enc.copy_buffer_to_buffer(&r.src.buf, 0, &r.staging, 0, 4 * r.src.len() as u64);
        }
        enc.finish()
    }

    /// Run one frame: `input` must have the planned shape.
    pub fn run(&self, ctx: &GpuContext, input: &Tensor, seed: u32, conf: f32) -> Result<PlanOutputs> {
        if input.shape() != self.input.shape {
            return Err(UtmError::Input(format!("plan for input {:?} got {:?}", self.input.shape, input.shape())));
        }
        ctx.scoped("running a GPU frame", || {
            ctx.queue.write_buffer(&self.input.buf, 0, bytemuck::cast_slice(input.data()));
            ctx.queue.write_buffer(&self.frame, 0, bytemuck::bytes_of(&FrameUniform { seed, conf, pad: [0; 2] }));
            ctx.queue.submit([self.encode(ctx)]);
            let row = self.no + 1;
            let mut bufs: Vec<(&wgpu::Buffer, u64)> = vec![(&self.count_staging, 4)];
            let cand = self.cand_staging.borrow();
            bufs.push((&cand, (4 * self.cap.get() * row) as u64));
            for (_, r) in &self.reads {
                bufs.push((&r.staging, 4 * r.src.len() as u64));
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
                let t = Tensor::new(r.src.shape.clone(), floats(&bytes))?;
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
        enc.copy_buffer_to_buffer(&self.candidates.buf, 0, &big, 0, bytes);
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
