//! Launchers of the reductions: `mean_var.wgsl` (mean and unbiased variance over the MC passes),
//! `softmax_spatial.wgsl`, `softmax_channel.wgsl` and `guided_fusion.wgsl` (a variance-guided
//! fusion over positions in one dispatch).

use crate::backend::{shapes, Guidance, GuidedFusion, SoftmaxAxis, UtmMaps};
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

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GuidedParams {
    plane: u32,
    c: u32,
    t_main: u32,
    t_aux: u32,
    guidance: u32,
    main_origin: u32,
    aux_origin: u32,
    pad: u32,
}

/// Both branches' statistics and F: one dispatch for fusions over positions; over channels None
/// (the model composes the rule from the kernels above).
pub fn guided_fusion(rec: &mut Recorder, main: &GpuTensor, aux: &GpuTensor, f: GuidedFusion) -> Result<Option<UtmMaps<GpuTensor>>> {
    if f.axis == SoftmaxAxis::Channel {
        return Ok(None);
    }
    let shape = shapes::mean_var(&main.shape)?;
    shapes::binary(&shape, &shapes::mean_var(&aux.shape)?)?;
    let (_, c, h, w) = shapes::dims4(&shape)?;
    let [main_mean, main_var, aux_mean, aux_var, fused] = [(); 5].map(|_| rec.tensor(shape.clone()));
    let (main_mean, main_var, aux_mean, aux_var, fused) = (main_mean?, main_var?, aux_mean?, aux_var?, fused?);
    let guidance = match f.guidance {
        Guidance::SelfGuided => 0,
        Guidance::Cross => 1,
        Guidance::SharedAux => 2,
    };
    let plane = h * w;
    let (main_origin, aux_origin) = (main.origin(plane) as u32, aux.origin(plane) as u32);
    let params =
        GuidedParams { plane: plane as u32, c: c as u32, t_main: main.shape[0] as u32, t_aux: aux.shape[0] as u32, guidance, main_origin, aux_origin, pad: 0 };
    let binds = [main.bind(), aux.bind(), main_mean.bind(), main_var.bind(), aux_mean.bind(), aux_var.bind(), fused.bind()];
    let kernel = if rec.options.subgroups { Kernel::GuidedFusionSubgroup } else { Kernel::GuidedFusion };
    rec.step(kernel, "guided fusion".into(), &params, &binds, c as u32)?;
    Ok(Some(UtmMaps { main_mean, main_var, aux_mean, aux_var, fused }))
}
