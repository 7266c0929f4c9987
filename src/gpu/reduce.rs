//! Launchers of the reductions: `mean_var.wgsl` (mean and unbiased variance over the MC passes),
//! `softmax_spatial.wgsl` and `softmax_channel.wgsl`.

use crate::backend::{shapes, SoftmaxAxis};
use crate::error::Result;
use crate::gpu::elementwise::WG;
use crate::gpu::kernels::Kernel;
use crate::gpu::recorder::{GpuTensor, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params4 {
    a: u32,
    b: u32,
    c: u32,
    d: u32,
}

pub fn mean_var(rec: &mut Recorder, xs: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
    let shape = shapes::mean_var(&xs.shape)?;
    let (t, per) = (xs.shape[0], shape.iter().product::<usize>());
    let mean = rec.tensor(shape.clone())?;
    let var = rec.tensor(shape)?;
    let params = Params4 { a: per as u32, b: t as u32, c: 0, d: 0 };
    rec.step(Kernel::MeanVar, "mean_var".into(), &params, &[xs.bind(), mean.bind(), var.bind()], per.div_ceil(WG) as u32)?;
    Ok((mean, var))
}

pub fn softmax(rec: &mut Recorder, xs: &GpuTensor, axis: SoftmaxAxis) -> Result<GpuTensor> {
    let out = rec.tensor(shapes::same4(&xs.shape)?)?;
    let (n, c, h, w) = xs.dims4()?;
    let plane = h * w;
    match axis {
        SoftmaxAxis::Spatial => {
            let params = Params4 { a: plane as u32, b: (n * c) as u32, c: 0, d: 0 };
            rec.step(Kernel::SoftmaxSpatial, "softmax_hw".into(), &params, &[xs.bind(), out.bind()], (n * c) as u32)?;
        }
        SoftmaxAxis::Channel => {
            let len = n * plane;
            let params = Params4 { a: len as u32, b: c as u32, c: plane as u32, d: 0 };
            rec.step(Kernel::SoftmaxChannel, "softmax_c".into(), &params, &[xs.bind(), out.bind()], len.div_ceil(WG) as u32)?;
        }
    }
    Ok(out)
}
