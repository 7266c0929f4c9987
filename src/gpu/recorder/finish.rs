//! Finishing a recording: Concat inputs written in place, activation buffers assigned by liveness
//! from a pool, uniforms written and bind groups built. The result is a list of [`Step`]s that can be
//! encoded frame after frame.

use std::collections::HashSet;
use std::sync::Arc;

use crate::error::Result;
use crate::gpu::context::GpuContext;
use crate::gpu::kernels::Kernel;
use crate::gpu::recorder::{Bind, ChannelView, OutSlice, Pending, Recorder};

/// One dispatch, ready to encode.
pub struct Step {
    /// A name for messages and the profiler: the convolutions' checkpoint names (joined by ` + `),
    /// else the op (`concat`, `upsample`).
    pub label: String,
    /// The kernel it dispatches.
    pub kernel: Kernel,
    /// The model part (layer) it belongs to.
    pub group: String,
    /// Arithmetic (FLOPs) and bytes of the buffers it binds.
    pub flops: u64,
    /// Bytes of the buffers it binds, each counted once (as if read or written once).
    pub bytes: u64,
    /// A convolution's shape key (what the tuner picked its kernel for).
    pub shape: Option<String>,
    pub(crate) pipeline: Arc<wgpu::ComputePipeline>,
    pub(crate) bind_group: wgpu::BindGroup,
    pub(crate) groups: (u32, u32),
}

/// Finished steps and the buffer of every tensor id (a placeholder for tensors that got none).
pub struct Steps {
    /// The dispatches, in recording order.
    pub steps: Vec<Step>,
    /// The buffer of each tensor id.
    pub buffers: Vec<Arc<wgpu::Buffer>>,
}

impl Recorder<'_> {
    /// Concat without copies: where a Concat input is written by one sliceable step, that step
    /// writes its channel slice of the Concat's output directly and the copy is dropped, provided
    /// every other step reading the input can read it from that slice instead (its `in_binding`);
    /// those then read the slice.
    fn fuse_concats(&mut self, pinned: &[bool]) {
        let mut fused = Vec::new();
        for (i, step) in self.pending.iter().enumerate() {
            let Some(copy) = step.concat.filter(|c| c.same_batch && !pinned[c.src]) else { continue };
            let binds_src = |p: &Pending| p.binds.iter().filter(|b| matches!(b, Bind::Tensor(id) if *id == copy.src)).count();
            let writes_src =
                |p: &Pending| p.sliceable.as_ref().is_some_and(|s| matches!(p.binds.get(s.out_binding), Some(Bind::Tensor(id)) if *id == copy.src));
            let Some(j) = self.pending[..i].iter().position(writes_src) else { continue };
            let mut readers = Vec::new();
            let mut ok = binds_src(&self.pending[j]) == 1;
            for (k, p) in self.pending.iter().enumerate() {
                if k == i || k == j || binds_src(p) == 0 {
                    continue;
                }
                let reads_in_slice = binds_src(p) == 1
                    && p.in_view.is_none()
                    && p.sliceable.as_ref().and_then(|s| s.in_binding).is_some_and(|b| matches!(p.binds.get(b), Some(Bind::Tensor(id)) if *id == copy.src));
                ok &= reads_in_slice && k > j;
                readers.push(k);
            }
            if ok {
                fused.push((i, j, copy, readers));
            }
        }
        // A reader that writes into the same Concat (another input's slice) would read and write
        // one buffer in one dispatch: such inputs keep their copy.
        let writers: Vec<(usize, usize)> = fused.iter().map(|f| (f.1, f.2.dst)).collect();
        fused.retain(|(_, _, copy, readers)| !readers.iter().any(|k| writers.contains(&(*k, copy.dst))));
        for (_, j, copy, readers) in &fused {
            let c_total = self.shapes[copy.dst][1];
            let p = &mut self.pending[*j];
            let out = p.sliceable.as_ref().map_or(0, |s| s.out_binding);
            p.binds[out] = Bind::Tensor(copy.dst);
            p.out_slice = Some(OutSlice { c_total: c_total as u32, c_off: copy.off as u32 });
            for &k in readers {
                let p = &mut self.pending[k];
                let b = p.sliceable.as_ref().and_then(|s| s.in_binding).unwrap_or(0);
                p.binds[b] = Bind::Tensor(copy.dst);
                p.in_view = Some(ChannelView { c_total, c_off: copy.off, n_off: 0 });
            }
        }
        let dropped: HashSet<usize> = fused.iter().map(|f| f.0).collect();
        let mut k = 0;
        self.pending.retain(|_| {
            k += 1;
            !dropped.contains(&(k - 1))
        });
    }

    /// Assign buffers and build the bind groups. Steps run in order, so a tensor's buffer returns
    /// to the pool after the last step that reads it; a step's outputs are assigned before its
    /// inputs are released, so no dispatch reads and writes one buffer. `keep` (read back after
    /// the frame) and the input keep their own buffers.
    pub fn finish(mut self, keep: &[usize]) -> Result<Steps> {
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
        let pending = std::mem::take(&mut self.pending);
        for (i, p) in pending.into_iter().enumerate() {
            let mut entries = vec![self.uniform(&p)?];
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
            let bind_group = self.bind_group(&p, &entries);
            // A tensor bound twice by one step (two views of one grouped tensor) goes back once.
            let mut released = HashSet::new();
            for b in &p.binds {
                if let Bind::Tensor(id) = b
                    && last[*id] == i
                    && released.insert(*id)
                    && !pinned[*id]
                    && !self.fixed.contains_key(id)
                    && let Some(buf) = &bufs[*id]
                {
                    pool.give(self.sizes[*id], buf.clone());
                }
            }
            steps.push(Step {
                label: p.label,
                kernel: p.kernel,
                group: p.group,
                flops: p.flops,
                bytes: p.bytes,
                shape: p.shape,
                pipeline: p.pipeline,
                bind_group,
                groups: p.groups,
            });
        }
        // Tensors no step touches (fused Concat inputs) get no buffer of their own.
        let mut buffers = Vec::with_capacity(n);
        for (id, b) in bufs.into_iter().enumerate() {
            buffers.push(match b {
                Some(b) => b,
                None if pinned[id] => pool.take(self.sizes[id])?,
                None => self.dummy.clone(),
            });
        }
        Ok(Steps { steps, buffers })
    }

    /// The step's uniform buffer, holding its parameters (re-encoded for its output slice or
    /// input slice, if any).
    fn uniform(&self, p: &Pending) -> Result<Arc<wgpu::Buffer>> {
        let params = match &p.sliceable {
            Some(s) if p.out_slice.is_some() || p.in_view.is_some() => (s.encode)(p.out_slice, p.in_view),
            _ => p.params.clone(),
        };
        let usage = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let uniform = Arc::new(self.ctx.buffer(&p.label, params.len() as u64, usage)?);
        self.ctx.queue.write_buffer(&uniform, 0, &params);
        Ok(uniform)
    }

    fn bind_group(&self, p: &Pending, entries: &[Arc<wgpu::Buffer>]) -> wgpu::BindGroup {
        let group: Vec<wgpu::BindGroupEntry> =
            entries.iter().enumerate().map(|(j, b)| wgpu::BindGroupEntry { binding: j as u32, resource: b.as_entire_binding() }).collect();
        self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(&p.label), layout: &p.pipeline.get_bind_group_layout(0), entries: &group })
    }
}

impl Steps {
    /// Record everything `rec` holds into reusable steps, inside an error scope.
    pub fn from_recorder(rec: Recorder, keep: &[usize]) -> Result<Self> {
        let ctx = rec.ctx;
        ctx.scoped("finishing recorded steps", || rec.finish(keep))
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
