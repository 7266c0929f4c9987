//! Recording a frame: a [`Recorder`] implements [`Backend`], so running the model over it records
//! every dispatch of a frame as a labelled step with its uniforms; [`Recorder::finish`] then assigns
//! the activation buffers (reused by liveness, Concat inputs written in place) and builds the bind
//! groups. [`crate::gpu::Plan`] runs the result frame after frame.

use std::collections::HashMap;
use std::sync::Arc;

use crate::backend::{Backend, Epilogue, SoftmaxAxis};
use crate::error::{Result, UtmError};
use crate::gpu::context::GpuContext;
use crate::gpu::kernels::Kernel;
use crate::gpu::{conv, detect, elementwise, reduce};
use crate::model::{ConvBlock, Detect};
use crate::tensor::Tensor;

/// A tensor on the GPU, (N, C, H, W) or (1, rows, no). While recording it is an id; buffers are
/// assigned when the recording is finished, reusing the buffers of tensors no later step reads.
#[derive(Clone, Debug)]
pub struct GpuTensor {
    pub id: usize,
    pub shape: Vec<usize>,
}

/// What a binding of a step refers to.
#[derive(Clone, Debug)]
pub enum Bind {
    /// A recorded tensor (its buffer is assigned at the end of recording).
    Tensor(usize),
    /// A buffer that exists already (weights, uniforms).
    Fixed(Arc<wgpu::Buffer>),
}

impl GpuTensor {
    pub fn bind(&self) -> Bind {
        Bind::Tensor(self.id)
    }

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

/// One dispatch, ready to encode.
pub struct Step {
    pub label: String,
    pub kernel: Kernel,
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    groups: (u32, u32),
}

/// One recorded dispatch whose tensor buffers are not assigned yet.
struct Pending {
    label: String,
    kernel: Kernel,
    pipeline: Arc<wgpu::ComputePipeline>,
    params: Vec<u8>,
    binds: Vec<Bind>,
    groups: (u32, u32),
    /// For a Concat's copy: (source, destination, channel offset, same batch).
    concat: Option<(usize, usize, usize, bool)>,
}

/// The per-frame uniform of `common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FrameUniform {
    pub(crate) seed: u32,
    pub(crate) conf: f32,
    pub(crate) pad: [u32; 2],
}

/// Records a frame's steps while the model runs over it.
pub struct Recorder<'a> {
    pub ctx: &'a GpuContext,
    pending: Vec<Pending>,
    /// Byte size and shape of every tensor id.
    sizes: Vec<u64>,
    shapes: Vec<Vec<usize>>,
    /// Tensors that already have a buffer (constants), by id.
    fixed: HashMap<usize, Arc<wgpu::Buffer>>,
    /// The per-frame uniform (seed, confidence), bound by dropout convolutions and compaction.
    pub frame: Arc<wgpu::Buffer>,
    /// Bound where a kernel's optional input is absent (a buffer may not be read and written by one dispatch).
    pub dummy: Arc<wgpu::Buffer>,
    pub(crate) input: Option<GpuTensor>,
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
        Ok(Recorder { ctx, pending: Vec::new(), sizes: Vec::new(), shapes: Vec::new(), fixed: HashMap::new(), frame, dummy, input: None })
    }

    /// A new activation tensor of `shape` (its buffer comes at the end of recording).
    pub fn tensor(&mut self, _label: &str, shape: Vec<usize>) -> Result<GpuTensor> {
        let n: usize = shape.iter().product();
        let bytes = (4 * n as u64).max(4);
        let storage_max = self.ctx.limits.max_storage_buffer_binding_size;
        if bytes > storage_max.min(self.ctx.limits.max_buffer_size) {
            return Err(UtmError::Gpu(format!("a tensor of shape {shape:?} needs {bytes} bytes, over the device's {storage_max}-byte storage buffer limit")));
        }
        self.sizes.push(bytes);
        self.shapes.push(shape.clone());
        Ok(GpuTensor { id: self.sizes.len() - 1, shape })
    }

    /// A tensor holding `data` now (weights-like constants; kernel tests and benchmarks).
    pub fn constant(&mut self, label: &str, data: &Tensor) -> Result<GpuTensor> {
        let t = self.tensor(label, data.shape().to_vec())?;
        let buf = Arc::new(self.ctx.upload_f32(label, data.data())?);
        self.fixed.insert(t.id, buf);
        Ok(t)
    }

    /// Run the recorded steps once (with `seed` and `conf` in the frame uniform) and read `outputs`
    /// back: one command buffer, one submit. For kernel tests and benchmarks; frames use [`Plan`].
    pub fn execute(self, seed: u32, conf: f32, outputs: &[&GpuTensor]) -> Result<Vec<Tensor>> {
        let ctx = self.ctx;
        let frame = self.frame.clone();
        let ids: Vec<usize> = outputs.iter().map(|t| t.id).collect();
        let (steps, bufs) = ctx.scoped("finishing recorded steps", || self.finish(&ids))?;
        ctx.scoped("executing recorded steps", || {
            ctx.queue.write_buffer(&frame, 0, bytemuck::bytes_of(&FrameUniform { seed, conf, pad: [0; 2] }));
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
            encode_steps(&mut enc, &steps);
            let mut stagings = Vec::with_capacity(outputs.len());
            for t in outputs {
                let s = staging(ctx, "readback", 4 * t.len() as u64)?;
                enc.copy_buffer_to_buffer(&bufs[t.id], 0, &s, 0, 4 * t.len() as u64);
                stagings.push(s);
            }
            ctx.queue.submit([enc.finish()]);
            let bufs: Vec<(&wgpu::Buffer, u64)> = stagings.iter().zip(outputs).map(|(s, t)| (s, 4 * t.len() as u64)).collect();
            let data = map_all(ctx, &bufs)?;
            data.iter().zip(outputs).map(|(d, t)| Tensor::new(t.shape.clone(), floats(d))).collect()
        })
    }

    /// Record one dispatch of `kernel`: binding 0 is `params`, bindings 1.. are `binds` in order.
    pub fn step<P: bytemuck::Pod>(&mut self, kernel: Kernel, label: String, params: &P, binds: &[Bind], groups: u32) -> Result<()> {
        let pipeline = self.ctx.pipeline(kernel)?;
        let groups = fold(self.ctx, groups, &label)?;
        let params = bytemuck::bytes_of(params).to_vec();
        self.pending.push(Pending { label, kernel, pipeline, params, binds: binds.to_vec(), groups, concat: None });
        Ok(())
    }

    /// Mark the step just recorded as a Concat's copy of `src` into `dst` at channel `off`.
    pub fn mark_concat(&mut self, src: usize, dst: usize, off: usize, same_batch: bool) {
        if let Some(p) = self.pending.last_mut() {
            p.concat = Some((src, dst, off, same_batch));
        }
    }

    /// Concat without copies: where a Concat input is written by one convolution and read by
    /// nothing but the Concat, that convolution writes its channel slice of the Concat's output
    /// directly and the copy is dropped.
    fn fuse_concats(&mut self, pinned: &[bool]) {
        let mut refs = vec![0usize; self.sizes.len()];
        for p in &self.pending {
            for b in &p.binds {
                if let Bind::Tensor(id) = b {
                    refs[*id] += 1;
                }
            }
        }
        let mut fused = Vec::new();
        for (i, step) in self.pending.iter().enumerate() {
            let Some((src, dst, off, true)) = step.concat else { continue };
            if refs[src] != 2 || pinned[src] {
                continue;
            }
            let producer = self.pending[..i].iter().position(|p| {
                p.kernel == Kernel::Conv2d && matches!(p.binds.get(conv::OUT_BINDING), Some(Bind::Tensor(id)) if *id == src)
            });
            if let Some(j) = producer {
                fused.push((i, j, dst, off));
            }
        }
        for &(_, j, dst, off) in &fused {
            let c_dst = self.shapes[dst][1];
            let p = &mut self.pending[j];
            let mut params: conv::ConvParams = bytemuck::pod_read_unaligned(&p.params);
            params.c_out = c_dst as u32;
            params.c_off = off as u32;
            p.params = bytemuck::bytes_of(&params).to_vec();
            p.binds[conv::OUT_BINDING] = Bind::Tensor(dst);
        }
        let dropped: std::collections::HashSet<usize> = fused.iter().map(|f| f.0).collect();
        let mut k = 0;
        self.pending.retain(|_| {
            k += 1;
            !dropped.contains(&(k - 1))
        });
    }

    /// The frame uniform as a binding.
    pub fn frame_bind(&self) -> Bind {
        Bind::Fixed(self.frame.clone())
    }

    /// The placeholder for an absent optional input.
    pub fn dummy_bind(&self) -> Bind {
        Bind::Fixed(self.dummy.clone())
    }

    /// Assign buffers and build the bind groups. Steps run in order, so a tensor's buffer returns
    /// to the pool after the last step that reads it; a step's outputs are assigned before its
    /// inputs are released, so no dispatch reads and writes one buffer. `keep` (read back after
    /// the frame) and the input keep their own buffers.
    pub fn finish(mut self, keep: &[usize]) -> Result<(Vec<Step>, Vec<Arc<wgpu::Buffer>>)> {
        let n = self.sizes.len();
        let mut pinned = vec![false; n];
        for id in keep.iter().copied().chain(self.input.as_ref().map(|t| t.id)) {
            pinned[id] = true;
        }
        self.fuse_concats(&pinned);
        let mut last = vec![usize::MAX; n];
        for (i, p) in self.pending.iter().enumerate() {
            for b in &p.binds {
                if let Bind::Tensor(id) = b {
                    last[*id] = i;
                }
            }
        }
        let mut pool = BufferPool::new(self.ctx);
        let mut bufs: Vec<Option<Arc<wgpu::Buffer>>> = (0..n).map(|id| self.fixed.get(&id).cloned()).collect();
        let mut steps = Vec::with_capacity(self.pending.len());
        for (i, p) in self.pending.into_iter().enumerate() {
            let usage = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
            let uniform = Arc::new(self.ctx.buffer(&p.label, p.params.len() as u64, usage)?);
            self.ctx.queue.write_buffer(&uniform, 0, &p.params);
            let mut entries = vec![uniform];
            for b in &p.binds {
                entries.push(match b {
                    Bind::Fixed(f) => f.clone(),
                    Bind::Tensor(id) => match &bufs[*id] {
                        Some(buf) => buf.clone(),
                        None => {
                            let buf = pool.take(self.sizes[*id])?;
                            bufs[*id] = Some(buf.clone());
                            buf
                        }
                    },
                });
            }
            let group: Vec<wgpu::BindGroupEntry> =
                entries.iter().enumerate().map(|(j, b)| wgpu::BindGroupEntry { binding: j as u32, resource: b.as_entire_binding() }).collect();
            let bind_group = self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&p.label),
                layout: &p.pipeline.get_bind_group_layout(0),
                entries: &group,
            });
            for b in &p.binds {
                if let Bind::Tensor(id) = b
                    && last[*id] == i
                    && !pinned[*id]
                    && !self.fixed.contains_key(id)
                    && let Some(buf) = &bufs[*id]
                {
                    pool.give(self.sizes[*id], buf.clone());
                }
            }
            steps.push(Step { label: p.label, kernel: p.kernel, pipeline: p.pipeline, bind_group, groups: p.groups });
        }
        // Tensors no step touches (fused Concat inputs) get no buffer of their own.
        let mut out = Vec::with_capacity(n);
        for (id, b) in bufs.into_iter().enumerate() {
            out.push(match b {
                Some(b) => b,
                None if pinned[id] => pool.take(self.sizes[id])?,
                None => self.dummy.clone(),
            });
        }
        Ok((steps, out))
    }
}

/// Finished steps that can be submitted again and again (kernel benchmarks).
pub struct Steps {
    pub steps: Vec<Step>,
    pub buffers: Vec<Arc<wgpu::Buffer>>,
}

impl Steps {
    /// Record everything `rec` holds into reusable steps.
    pub fn from_recorder(rec: Recorder, keep: &[usize]) -> Result<Self> {
        let ctx = rec.ctx;
        let (steps, buffers) = ctx.scoped("finishing recorded steps", || rec.finish(keep))?;
        Ok(Steps { steps, buffers })
    }

    /// Encode every step, submit once and wait for the GPU to finish.
    pub fn submit_and_wait(&self, ctx: &GpuContext) -> Result<()> {
        ctx.scoped("running steps", || {
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
            encode_steps(&mut enc, &self.steps);
            ctx.queue.submit([enc.finish()]);
            ctx.device
                .poll(wgpu::PollType::Wait { submission_index: None, timeout: None })
                .map_err(|e| UtmError::Gpu(format!("waiting for the GPU: {e}")))?;
            Ok(())
        })
    }
}

/// Free activation buffers by size: a request takes the smallest free buffer that fits and is at
/// most twice its size, else a new one.
struct BufferPool<'a> {
    ctx: &'a GpuContext,
    free: Vec<(u64, Arc<wgpu::Buffer>)>,
}

impl<'a> BufferPool<'a> {
    fn new(ctx: &'a GpuContext) -> Self {
        BufferPool { ctx, free: Vec::new() }
    }

    fn take(&mut self, bytes: u64) -> Result<Arc<wgpu::Buffer>> {
        let best = (0..self.free.len()).filter(|&i| self.free[i].0 >= bytes && self.free[i].0 <= 2 * bytes).min_by_key(|&i| self.free[i].0);
        if let Some(i) = best {
            return Ok(self.free.swap_remove(i).1);
        }
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        Ok(Arc::new(self.ctx.buffer("activation", bytes, usage)?))
    }

    fn give(&mut self, bytes: u64, buf: Arc<wgpu::Buffer>) {
        self.free.push((bytes, buf));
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

/// Every step in one compute pass (WebGPU orders the dispatches' storage accesses).
pub(crate) fn encode_steps(enc: &mut wgpu::CommandEncoder, steps: &[Step]) {
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("utm forward"), timestamp_writes: None });
    for s in steps {
        pass.set_pipeline(&s.pipeline);
        pass.set_bind_group(0, &s.bind_group, &[]);
        pass.dispatch_workgroups(s.groups.0, s.groups.1, 1);
    }
}

pub(crate) fn staging(ctx: &GpuContext, label: &str, bytes: u64) -> Result<wgpu::Buffer> {
    ctx.buffer(label, bytes, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST)
}

/// Map every buffer of `bufs` (after the submit that filled them) and copy `len` bytes of each.
pub(crate) fn map_all(ctx: &GpuContext, bufs: &[(&wgpu::Buffer, u64)]) -> Result<Vec<Vec<u8>>> {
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

pub(crate) fn floats(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

