//! Launchers of `decode.wgsl` (the Detect decode, one dispatch per level into one output) and
//! `compact.wgsl` (the NMS candidates above the confidence, so only those are read back).

use crate::backend::{shapes, DecodeSpec};
use crate::error::Result;
use crate::gpu::elementwise::WG;
use crate::gpu::kernels::Kernel;
use crate::gpu::recorder::{Bind, GpuTensor, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct DecodeParams {
    len: u32,
    na: u32,
    no: u32,
    ny: u32,
    nx: u32,
    row_offset: u32,
    anchor_offset: u32,
    stride: f32,
}

pub fn decode(rec: &mut Recorder, xs: &[&GpuTensor], head: &DecodeSpec) -> Result<GpuTensor> {
    let shapes: Vec<&[usize]> = xs.iter().map(|x| x.shape.as_slice()).collect();
    let out = rec.tensor(shapes::decode(&shapes, head)?)?;
    let (na, no) = (head.na, head.no());
    let anchors = rec.weights.anchors(rec.ctx, head)?;
    let mut offset = 0;
    for (l, x) in xs.iter().enumerate() {
        let (ny, nx) = (x.shape[2], x.shape[3]);
        let len = na * ny * nx;
        let params = DecodeParams {
            len: len as u32,
            na: na as u32,
            no: no as u32,
            ny: ny as u32,
            nx: nx as u32,
            row_offset: offset as u32,
            anchor_offset: (l * na * 2) as u32,
            stride: head.strides[l],
        };
        rec.step(Kernel::Decode, format!("decode level {l}"), &params, &[x.bind(), Bind::Fixed(anchors.clone()), out.bind()], len.div_ceil(WG) as u32)?;
        offset += len;
    }
    Ok(out)
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CompactParams {
    rows: u32,
    no: u32,
    pad: [u32; 2],
}

pub fn compact(rec: &mut Recorder, raw: &GpuTensor, count: &GpuTensor, cands: &GpuTensor) -> Result<()> {
    let (rows, no) = (raw.shape[1], raw.shape[2]);
    let params = CompactParams { rows: rows as u32, no: no as u32, pad: [0; 2] };
    let binds = [rec.frame_bind(), raw.bind(), count.bind(), cands.bind()];
    rec.step(Kernel::Compact, "compact candidates".into(), &params, &binds, rows.div_ceil(WG) as u32)
}
