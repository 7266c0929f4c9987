//! Launcher of `shaders/conv2d.wgsl`: the convolution with its epilogue (dropout mask from the
//! counter hash, folded bias, SiLU, residual).

use crate::backend::{shapes, Conv2d, Epilogue};
use crate::error::Result;
use crate::gpu::kernels::Kernel;
use crate::gpu::recorder::{Bind, GpuTensor, OutSlice, Recorder, Sliceable};
use crate::rng;

/// Output tile of one workgroup: 64 output channels by 64 output pixels.
pub const TILE: usize = 64;

/// Mirrors `Params` of conv2d.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ConvParams {
    pub c1: u32,
    pub h: u32,
    pub w: u32,
    pub c2: u32,
    pub oh: u32,
    pub ow: u32,
    pub k: u32,
    pub s: u32,
    pub p: u32,
    pub n_in: u32,
    pub passes: u32,
    pub act: u32,
    pub residual: u32,
    pub dropout: u32,
    pub branch_conv: u32,
    pub threshold: u32,
    pub scale: f32,
    pub tiles_n: u32,
    pub tiles_m: u32,
    pub total: u32,
    /// Channels of the tensor written and the first channel of this convolution's slice of it.
    pub c_out: u32,
    pub c_off: u32,
    pub pad: [u32; 2],
}

/// The binding of a conv step that receives its output (frame, xs, weight, bias, residual, out).
const OUT_BINDING: usize = 5;

/// Record `c` on `xs` with its epilogue; the output may later be redirected into a Concat's slice.
pub fn record(rec: &mut Recorder, xs: &GpuTensor, c: &Conv2d, epi: &Epilogue<'_, GpuTensor>) -> Result<GpuTensor> {
    let s = shapes::conv(c, &xs.shape, epi.dropout, epi.residual.map(|r| r.shape.as_slice()))?;
    let (n, c1, h, w, oh, ow, passes) = (s.n, c.c1, s.h, s.w, s.oh, s.ow, s.passes);
    let residual = match s.residual_shared {
        None => 0,
        Some(true) => 1,
        Some(false) => 2,
    };
    let out = rec.tensor(shapes::conv_out(c, &s))?;
    let (weight, bias) = rec.weights.conv(rec.ctx, c)?;
    let (tiles_n, tiles_m) = ((oh * ow).div_ceil(TILE), c.c2.div_ceil(TILE));
    let total = tiles_n * tiles_m * n;
    let d = epi.dropout;
    let params = ConvParams {
        c1: c1 as u32,
        h: h as u32,
        w: w as u32,
        c2: c.c2 as u32,
        oh: oh as u32,
        ow: ow as u32,
        k: c.k as u32,
        s: c.s as u32,
        p: c.p as u32,
        n_in: n as u32,
        passes: passes as u32,
        act: u32::from(c.act),
        residual,
        dropout: u32::from(d.is_some()),
        branch_conv: d.map_or(0, |d| (d.branch << 16) | (d.conv & 0xffff)),
        threshold: d.map_or(0, |d| rng::threshold(d.p)),
        scale: d.map_or(1.0, |d| 1.0f32 / (1.0f32 - d.p)),
        tiles_n: tiles_n as u32,
        tiles_m: tiles_m as u32,
        total: total as u32,
        c_out: c.c2 as u32,
        c_off: 0,
        pad: [0; 2],
    };
    let res = epi.residual.map_or_else(|| rec.dummy_bind(), GpuTensor::bind);
    let binds = [rec.frame_bind(), xs.bind(), Bind::Fixed(weight), Bind::Fixed(bias), res, out.bind()];
    let encode = Box::new(move |o: OutSlice| bytemuck::bytes_of(&ConvParams { c_out: o.c_total, c_off: o.c_off, ..params }).to_vec());
    let sliceable = Sliceable { out_binding: OUT_BINDING, encode };
    rec.step_sliceable(Kernel::Conv2d, c.name.clone(), bytemuck::bytes_of(&params).to_vec(), &binds, total as u32, sliceable)?;
    Ok(out)
}
