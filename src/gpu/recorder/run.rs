//! Running recorded steps: every dispatch in one compute pass of one command buffer, staging
//! buffers for readback, and mapping them after the submit. [`Recorder::execute`] runs a recording
//! once (kernel tests); [`Steps::submit_and_wait`] runs finished steps again and again (benchmarks).
//! Readback is a future ([`map_all_async`]): natively it is ready once the device is polled, in a
//! browser it resolves when the maps do.

use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};

use crate::error::{Result, UtmError};
use crate::gpu::context::{from_f16_bytes, GpuContext};
use crate::gpu::kernels::Precision;
use crate::gpu::recorder::finish::{Step, Steps};
use crate::gpu::recorder::{FrameUniform, GpuTensor, Recorder};
use crate::tensor::Tensor;

/// Every step in one compute pass (WebGPU orders the dispatches' storage accesses).
pub(crate) fn encode_steps(enc: &mut wgpu::CommandEncoder, steps: &[Step]) {
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("utm forward"), timestamp_writes: None });
    for s in steps {
        pass.set_pipeline(&s.pipeline);
        pass.set_bind_group(0, &s.bind_group, &[]);
        pass.dispatch_workgroups(s.groups.0, s.groups.1, 1);
    }
}

/// A buffer the host can map after a copy into it.
pub(crate) fn staging(ctx: &GpuContext, label: &str, bytes: u64) -> Result<wgpu::Buffer> {
    ctx.buffer(label, bytes, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST)
}

pub(crate) fn wait(ctx: &GpuContext) -> Result<()> {
    ctx.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: None }).map(|_| ()).map_err(|e| UtmError::Gpu(format!("waiting for the GPU: {e}")))
}

/// Wait for a GPU future natively. In a browser nothing may block: a blocking call (kernel tests,
/// the profiler, the tuner's trials, [`crate::gpu::Plan::run`]) is an error there naming the
/// asynchronous way.
pub(crate) fn block_on<T>(f: impl Future<Output = Result<T>>) -> Result<T> {
    #[cfg(not(target_arch = "wasm32"))]
    return pollster::block_on(f);
    #[cfg(target_arch = "wasm32")]
    {
        drop(f);
        Err(UtmError::Backend("a blocking GPU call is not available in a browser; frames run with the async API (detect_async)".into()))
    }
}

/// Map every buffer of `bufs` (after the submit that filled them) and copy `len` bytes of each.
pub(crate) fn map_all(ctx: &GpuContext, bufs: &[(&wgpu::Buffer, u64)]) -> Result<Vec<Vec<u8>>> {
    block_on(map_all_async(ctx, bufs))
}

/// [`map_all`] without blocking: natively the device is polled until the maps are done, so the
/// future is ready at once; in a browser it resolves when the GPU process has mapped them.
pub(crate) async fn map_all_async(ctx: &GpuContext, bufs: &[(&wgpu::Buffer, u64)]) -> Result<Vec<Vec<u8>>> {
    let maps = Maps::new(bufs.len());
    for (b, len) in bufs {
        let m = maps.clone();
        b.slice(..(*len).max(4)).map_async(wgpu::MapMode::Read, move |r| m.done(r));
    }
    wait(ctx)?;
    // Natively the poll has run every callback; one missing would leave the future pending forever.
    if cfg!(not(target_arch = "wasm32")) && !maps.all_reported() {
        return Err(UtmError::Gpu("reading results back from the GPU failed".into()));
    }
    let results = maps.await;
    ctx.check_alive()?;
    if results.iter().any(|r| r.is_err()) {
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

/// The outcome of `n` buffer maps: a future ready when every map callback has run.
#[derive(Clone)]
struct Maps(Arc<Mutex<MapState>>);

struct MapState {
    n: usize,
    results: Vec<std::result::Result<(), wgpu::BufferAsyncError>>,
    waker: Option<Waker>,
}

impl Maps {
    fn new(n: usize) -> Self {
        Maps(Arc::new(Mutex::new(MapState { n, results: Vec::with_capacity(n), waker: None })))
    }

    /// Whether every map callback has run.
    fn all_reported(&self) -> bool {
        self.0.lock().is_ok_and(|s| s.results.len() == s.n)
    }

    /// A map callback reported `r`.
    fn done(&self, r: std::result::Result<(), wgpu::BufferAsyncError>) {
        if let Ok(mut s) = self.0.lock() {
            s.results.push(r);
            if s.results.len() == s.n
                && let Some(w) = s.waker.take()
            {
                w.wake();
            }
        }
    }
}

impl Future for Maps {
    type Output = Vec<std::result::Result<(), wgpu::BufferAsyncError>>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        // A poisoned lock means a callback panicked: report every map as failed.
        let Ok(mut s) = self.0.lock() else { return Poll::Ready(vec![Err(wgpu::BufferAsyncError)]) };
        if s.results.len() == s.n {
            return Poll::Ready(std::mem::take(&mut s.results));
        }
        s.waker = Some(cx.waker().clone());
        Poll::Pending
    }
}

/// Bytes a buffer of `len` values at `dtype` holds (whole 4-byte words).
pub(crate) fn stored_bytes(len: usize, dtype: Precision) -> u64 {
    ((len * dtype.bytes()) as u64).next_multiple_of(4).max(4)
}

/// The first `len` values of a buffer stored at `dtype`, as f32.
pub(crate) fn decode_values(bytes: &[u8], dtype: Precision, len: usize) -> Vec<f32> {
    let mut v = match dtype {
        Precision::F32 => floats(bytes),
        Precision::F16 => from_f16_bytes(bytes),
    };
    v.truncate(len);
    v
}

/// Little-endian bytes as `f32`s.
pub(crate) fn floats(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

impl Recorder<'_> {
    /// Run the recorded steps once (with `seed` and `conf` in the frame uniform) and read `outputs`
    /// back: one command buffer, one submit. For kernel tests and benchmarks; frames use a Plan.
    /// The outputs must be whole tensors, not channel views (`gpu::elementwise::dense` copies one).
    pub fn execute(self, seed: u32, conf: f32, outputs: &[&GpuTensor]) -> Result<Vec<Tensor>> {
        if let Some(t) = outputs.iter().find(|t| t.view.is_some()) {
            return Err(UtmError::Internal(format!("a read-back of shape {:?} is a view of another tensor; copy it with gpu::elementwise::dense", t.shape)));
        }
        let ctx = self.ctx;
        let frame = self.frame.clone();
        let ids: Vec<usize> = outputs.iter().map(|t| t.id).collect();
        let dtypes: Vec<Precision> = ids.iter().map(|&id| self.dtype(id)).collect();
        let steps = Steps::from_recorder(self, &ids)?;
        ctx.scoped("executing recorded steps", || {
            ctx.queue.write_buffer(&frame, 0, bytemuck::bytes_of(&FrameUniform { seed, conf, pad: [0; 2] }));
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
            encode_steps(&mut enc, &steps.steps);
            let mut stagings = Vec::with_capacity(outputs.len());
            let sizes: Vec<u64> = outputs.iter().zip(&dtypes).map(|(t, d)| stored_bytes(t.len(), *d)).collect();
            for (t, &bytes) in outputs.iter().zip(&sizes) {
                let s = staging(ctx, "readback", bytes)?;
                enc.copy_buffer_to_buffer(&steps.buffers[t.id], 0, &s, 0, bytes);
                stagings.push(s);
            }
            ctx.queue.submit([enc.finish()]);
            let bufs: Vec<(&wgpu::Buffer, u64)> = stagings.iter().zip(&sizes).map(|(s, b)| (s, *b)).collect();
            let data = map_all(ctx, &bufs)?;
            data.iter().zip(outputs).zip(&dtypes).map(|((d, t), dt)| Tensor::new(t.shape.clone(), decode_values(d, *dt, t.len()))).collect()
        })
    }
}

impl Steps {
    /// Encode every step, submit once and wait for the GPU to finish.
    pub fn submit_and_wait(&self, ctx: &GpuContext) -> Result<()> {
        ctx.scoped("running steps", || {
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
            encode_steps(&mut enc, &self.steps);
            ctx.queue.submit([enc.finish()]);
            wait(ctx)
        })
    }
}
