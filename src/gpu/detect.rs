//! Launchers of `decode.wgsl` (the Detect decode of every level into one output, one dispatch;
//! in a plan it also appends the NMS candidates above the confidence, so only those are read
//! back) and `compact.wgsl` (the same compaction as a dispatch of its own).

use crate::backend::{shapes, DecodeSpec};
use crate::error::Result;
use crate::gpu::elementwise::WG;
use crate::gpu::kernels::Kernel;
use crate::gpu::recorder::{Bind, GpuTensor, Recorder};

/// Levels decoded by one dispatch (the kernel's level bindings).
const LEVELS_PER_DISPATCH: usize = 4;

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct DecodeParams {
    len: u32,
    na: u32,
    no: u32,
    levels: u32,
    ny: [u32; 4],
    nx: [u32; 4],
    first: [u32; 4],
    stride: [f32; 4],
    row_offset: u32,
    anchor_offset: u32,
    compact: u32,
    pad: u32,
}

/// The decode of every level into one output, up to four levels per dispatch (YOLOv5's three in one).
pub fn decode(rec: &mut Recorder, xs: &[&GpuTensor], head: &DecodeSpec) -> Result<GpuTensor> {
    let shapes: Vec<&[usize]> = xs.iter().map(|x| x.shape.as_slice()).collect();
    // Boxes in input pixels stay f32 whatever the precision (f16 would round 600 px to 0.5 px).
    let out = rec.tensor_f32(shapes::decode(&shapes, head)?)?;
    let (na, no) = (head.na, head.no());
    let anchors = rec.weights.anchors(rec.ctx, head)?;
    // The candidate list of a plan (filled as rows are decoded), or placeholders.
    let rows = out.shape[1];
    let (count, cands) = if rec.options.compact {
        let c = (rec.tensor_f32(vec![1])?, rec.tensor_f32(vec![rows, no + 1])?);
        rec.candidates = Some(c.clone());
        c
    } else {
        (rec.tensor_f32(vec![1])?, rec.tensor_f32(vec![1])?)
    };
    let mut row_offset = 0;
    for (chunk, levels) in xs.chunks(LEVELS_PER_DISPATCH).enumerate() {
        let l0 = chunk * LEVELS_PER_DISPATCH;
        let mut p = DecodeParams {
            na: na as u32,
            no: no as u32,
            levels: levels.len() as u32,
            row_offset: row_offset as u32,
            anchor_offset: (l0 * na) as u32,
            compact: u32::from(rec.options.compact),
            ..Default::default()
        };
        let mut len = 0;
        let mut binds = Vec::with_capacity(LEVELS_PER_DISPATCH + 2);
        for (j, x) in levels.iter().enumerate() {
            let (ny, nx) = (x.shape[2], x.shape[3]);
            (p.ny[j], p.nx[j], p.first[j], p.stride[j]) = (ny as u32, nx as u32, len as u32, head.strides[l0 + j]);
            len += na * ny * nx;
            binds.push(x.bind());
        }
        while binds.len() < LEVELS_PER_DISPATCH {
            binds.push(rec.dummy_bind());
        }
        binds.extend([Bind::Fixed(anchors.clone()), out.bind(), rec.frame_bind(), count.bind(), cands.bind()]);
        p.len = len as u32;
        rec.step(Kernel::Decode, format!("decode levels {l0}..{}", l0 + levels.len()), &p, &binds, len.div_ceil(WG) as u32)?;
        row_offset += len;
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

/// The candidate compaction as a dispatch of its own: each row of the decoded `raw` `(1, rows, no)`
/// whose objectness and best class score (`cls * obj`) exceed the frame's confidence is appended to
/// `cands` `(rows, no + 1)`, its row index first, in any order; `count` (one `u32`, not cleared here)
/// counts them.
pub fn compact(rec: &mut Recorder, raw: &GpuTensor, count: &GpuTensor, cands: &GpuTensor) -> Result<()> {
    let (rows, no) = (raw.shape[1], raw.shape[2]);
    let params = CompactParams { rows: rows as u32, no: no as u32, pad: [0; 2] };
    let binds = [rec.frame_bind(), raw.bind(), count.bind(), cands.bind()];
    rec.step(Kernel::Compact, "compact candidates".into(), &params, &binds, rows.div_ceil(WG) as u32)
}
