//! Launchers of the one-invocation-per-element kernels: `eltwise.wgsl` (sigmoid, add, mul, scale),
//! `copy_channels.wgsl` (channel take and Concat), `pool_pyramid.wgsl` (SPPF's pools and Concat,
//! and a single max pool) and `upsample.wgsl`.

use crate::backend::shapes;
use crate::error::Result;
use crate::gpu::kernels::Kernel;
use crate::gpu::recorder::{ChannelView, ConcatCopy, GpuTensor, OutSlice, Recorder, Sliceable};

/// Invocations per workgroup of these kernels (their entry point is generated with it).
pub const WG: usize = crate::gpu::kernels::WG as usize;

/// The elementwise operations of `eltwise.wgsl`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// `sigmoid(a)` (`b` is not read).
    Sigmoid = 0,
    /// `a + b`.
    Add = 1,
    /// `a * b`.
    Mul = 2,
    /// `a * scalar`.
    Scale = 3,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct EltParams {
    len: u32,
    op: u32,
    /// The number of [`Op::Scale`].
    scalar: f32,
    pad: u32,
}

fn groups(len: usize) -> u32 {
    len.div_ceil(WG) as u32
}

/// `op(a)` elementwise (sigmoid).
pub fn unary(rec: &mut Recorder, a: &GpuTensor, op: Op) -> Result<GpuTensor> {
    shapes::same4(&a.shape)?;
    binary(rec, a, a, op)
}

/// `op(a, b)` elementwise (add, mul; sigmoid ignores `b`).
pub fn binary(rec: &mut Recorder, a: &GpuTensor, b: &GpuTensor, op: Op) -> Result<GpuTensor> {
    launch(rec, a, b, op, 0.0)
}

/// `a` times `s` elementwise.
pub fn scale(rec: &mut Recorder, a: &GpuTensor, s: f32) -> Result<GpuTensor> {
    shapes::same4(&a.shape)?;
    launch(rec, a, a, Op::Scale, s)
}

fn launch(rec: &mut Recorder, a: &GpuTensor, b: &GpuTensor, op: Op, scalar: f32) -> Result<GpuTensor> {
    let out = rec.tensor(shapes::binary(&a.shape, &b.shape)?)?;
    let params = EltParams { len: a.len() as u32, op: op as u32, scalar, pad: 0 };
    rec.step(Kernel::Eltwise, format!("{op:?}"), &params, &[a.bind(), b.bind(), out.bind()], groups(a.len()))?;
    Ok(out)
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CopyParams {
    len: u32,
    plane: u32,
    c: u32,
    c_src: u32,
    c0: u32,
    c_dst: u32,
    off: u32,
    src_batch: u32,
    src_n_off: u32,
    pad: [u32; 3],
}

/// Copy channels `c0..c0 + c` of `src` (of a view: relative to the view) into `dst` at `off`.
fn copy_channels(rec: &mut Recorder, src: &GpuTensor, c0: usize, c: usize, dst: &GpuTensor, off: usize, label: &str) -> Result<()> {
    let (ns, _, h, w) = src.dims4()?;
    let (cs, view_off) = src.channels_in_buffer();
    let c0 = c0 + view_off;
    let (nd, cd, _, _) = dst.dims4()?;
    let len = nd * c * h * w;
    let params = CopyParams {
        len: len as u32,
        plane: (h * w) as u32,
        c: c as u32,
        c_src: cs as u32,
        c0: c0 as u32,
        c_dst: cd as u32,
        off: off as u32,
        src_batch: ns as u32,
        src_n_off: src.batch_offset() as u32,
        pad: [0; 3],
    };
    rec.step(Kernel::CopyChannels, label.to_string(), &params, &[src.bind(), dst.bind()], groups(len))
}

/// Channel `c` of `xs` as a view: no dispatch (a consumer that cannot read views copies it).
pub fn take_channel(xs: &GpuTensor, c: usize) -> Result<GpuTensor> {
    let shape = shapes::take_channel(&xs.shape, c)?;
    let (c_total, c_off) = xs.channels_in_buffer();
    Ok(GpuTensor { id: xs.id, shape, view: Some(ChannelView { c_total, c_off: c_off + c, n_off: xs.batch_offset() }) })
}

/// `xs` itself, or for a view a dense copy of its channels.
pub fn dense(rec: &mut Recorder, xs: &GpuTensor) -> Result<GpuTensor> {
    if xs.view.is_none() {
        return Ok(xs.clone());
    }
    let out = rec.tensor(xs.shape.clone())?;
    copy_channels(rec, xs, 0, xs.shape[1], &out, 0, "dense copy of a view")?;
    Ok(out)
}

/// `xs` concatenated along channels, `(N, C1 + C2 + ..., H, W)` (batch-1 inputs broadcast over
/// the passes): one copy per input, dropped when the recording is finished where the input's
/// writer can write its slice of the output itself.
pub fn concat(rec: &mut Recorder, xs: &[&GpuTensor]) -> Result<GpuTensor> {
    let shapes: Vec<&[usize]> = xs.iter().map(|x| x.shape.as_slice()).collect();
    let out = rec.tensor(shapes::concat(&shapes)?)?;
    let n = out.shape[0];
    let mut off = 0;
    for x in xs {
        copy_channels(rec, x, 0, x.shape[1], &out, off, "concat")?;
        // A view's channels are copied; only a whole tensor's writer can write the slice instead.
        if x.view.is_none() {
            rec.mark_concat(ConcatCopy { src: x.id, dst: out.id, off, same_batch: x.shape[0] == n });
        }
        off += x.shape[1];
    }
    Ok(out)
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct PyramidParams {
    len: u32,
    h: u32,
    w: u32,
    c: u32,
    blocks: u32,
    r: u32,
    first: u32,
    pad: u32,
}

/// `concat(x, p(x), p(p(x)), ...)` with `levels` max pools of kernel `k`, in one dispatch.
pub fn pool_pyramid(rec: &mut Recorder, xs: &GpuTensor, k: usize, levels: usize) -> Result<GpuTensor> {
    pyramid_blocks(rec, xs, k, 0, levels + 1, "pool pyramid")
}

/// One max pool of kernel `k`, stride 1 (the pyramid's block 1 alone).
pub fn max_pool(rec: &mut Recorder, xs: &GpuTensor, k: usize) -> Result<GpuTensor> {
    pyramid_blocks(rec, xs, k, 1, 2, "maxpool")
}

/// Blocks `first..blocks` of the pool pyramid of `xs`.
fn pyramid_blocks(rec: &mut Recorder, xs: &GpuTensor, k: usize, first: usize, blocks: usize, label: &str) -> Result<GpuTensor> {
    shapes::max_pool(&xs.shape, k)?;
    let (n, c, h, w) = xs.dims4()?;
    let out = rec.tensor(vec![n, (blocks - first) * c, h, w])?;
    let params =
        PyramidParams { len: out.len() as u32, h: h as u32, w: w as u32, c: c as u32, blocks: blocks as u32, r: (k / 2) as u32, first: first as u32, pad: 0 };
    rec.step(Kernel::PoolPyramid, label.into(), &params, &[xs.bind(), out.bind()], groups(out.len()))?;
    Ok(out)
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct UpsampleParams {
    len: u32,
    h: u32,
    w: u32,
    c: u32,
    c_out: u32,
    c_off: u32,
    /// Channels of the input's buffer and the element where the input starts.
    c_in: u32,
    in_origin: u32,
}

/// Nearest-neighbour x2; the output may later be redirected into a Concat's slice.
pub fn upsample2(rec: &mut Recorder, xs: &GpuTensor) -> Result<GpuTensor> {
    let out = rec.tensor(shapes::upsample2(&xs.shape)?)?;
    let (_, c, h, w) = xs.dims4()?;
    let params = UpsampleParams { len: out.len() as u32, h: h as u32, w: w as u32, c: c as u32, c_out: c as u32, c_off: 0, c_in: c as u32, in_origin: 0 };
    let encode = Box::new(move |o: Option<OutSlice>, i: Option<ChannelView>| {
        let mut q = params;
        if let Some(o) = o {
            (q.c_out, q.c_off) = (o.c_total, o.c_off);
        }
        if let Some(v) = i {
            (q.c_in, q.in_origin) = (v.c_total as u32, ((v.n_off * v.c_total + v.c_off) * h * w) as u32);
        }
        bytemuck::bytes_of(&q).to_vec()
    });
    let sliceable = Sliceable { out_binding: 1, in_binding: Some(0), encode };
    rec.step_sliceable(Kernel::Upsample, "upsample".into(), bytemuck::bytes_of(&params).to_vec(), &[xs.bind(), out.bind()], groups(out.len()), sliceable)?;
    Ok(out)
}
