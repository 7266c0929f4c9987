//! Launcher of `shaders/matmul.wgsl` (workgroup-memory tiles) and `shaders/matmul_reg.wgsl`
//! (register tiles, vec4): plain matrix multiplies, the yardstick the benchmarks compare each
//! convolution with (the best of them on the adapter), tested against a CPU product.

use crate::error::{Result, UtmError};
use crate::gpu::kernels::{Kernel, REG_WG};
use crate::gpu::recorder::{GpuTensor, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    m: u32,
    n: u32,
    k: u32,
    tiles_n: u32,
}

/// The matrix multiply kernels.
pub const KERNELS: [Kernel; 3] = [Kernel::Matmul, Kernel::MatmulReg4, Kernel::MatmulReg8];

/// `C (m, n) = A (m, k) * B (k, n)` with `kernel` (one of [`KERNELS`]; the register kernels need
/// `n` a multiple of 4); tensors of shape `[rows, cols]`.
pub fn record(rec: &mut Recorder, a: &GpuTensor, b: &GpuTensor, kernel: Kernel) -> Result<GpuTensor> {
    let (m, k, n) = match (&a.shape[..], &b.shape[..]) {
        ([m, k], [k2, n]) if k == k2 => (*m, *k, *n),
        _ => return Err(UtmError::Shape(format!("matmul of {:?} and {:?}", a.shape, b.shape))),
    };
    let (rows, cols) = match kernel {
        Kernel::Matmul => (64, 64),
        Kernel::MatmulReg4 => (4, 8),
        Kernel::MatmulReg8 => (8, 8),
        other => return Err(UtmError::Shape(format!("{} is not a matrix multiply", other.name()))),
    };
    if kernel != Kernel::Matmul && !n.is_multiple_of(4) {
        return Err(UtmError::Shape(format!("{}: {n} columns are not a multiple of 4", kernel.name())));
    }
    let c = rec.tensor(vec![m, n])?;
    let tiles = (n.div_ceil(cols), m.div_ceil(rows));
    let params = Params { m: m as u32, n: n as u32, k: k as u32, tiles_n: tiles.0 as u32 };
    let groups = match kernel {
        Kernel::Matmul => tiles.0 * tiles.1,
        _ => (tiles.0 * tiles.1).div_ceil(REG_WG as usize),
    };
    rec.step(kernel, kernel.name().into(), &params, &[a.bind(), b.bind(), c.bind()], groups as u32)?;
    rec.describe_last(2 * (m * n * k) as u64, None);
    Ok(c)
}
