//! Launcher of `shaders/matmul.wgsl`: a plain matrix multiply, used by the benchmarks as the rate
//! the convolution kernel is compared with, and tested against a CPU product.

use crate::error::{Result, UtmError};
use crate::gpu::kernels::Kernel;
use crate::gpu::recorder::{GpuTensor, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    m: u32,
    n: u32,
    k: u32,
    tiles_n: u32,
}

/// `C (m, n) = A (m, k) * B (k, n)`; tensors of shape `[rows, cols]`.
pub fn record(rec: &mut Recorder, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
    let (m, k, n) = match (&a.shape[..], &b.shape[..]) {
        ([m, k], [k2, n]) if k == k2 => (*m, *k, *n),
        _ => return Err(UtmError::Input(format!("matmul of {:?} and {:?}", a.shape, b.shape))),
    };
    let c = rec.tensor(vec![m, n])?;
    let tiles_n = n.div_ceil(64);
    let params = Params { m: m as u32, n: n as u32, k: k as u32, tiles_n: tiles_n as u32 };
    rec.step(Kernel::Matmul, "matmul".into(), &params, &[a.bind(), b.bind(), c.bind()], (tiles_n * m.div_ceil(64)) as u32)?;
    Ok(c)
}
