//! Writing named host tensors to a safetensors file (`utm detect --dump`).

use std::path::Path;

use crate::checkpoint::{serialize, RawTensor};
use crate::error::{Result, UtmError};
use crate::tensor::Tensor;

/// The safetensors bytes of `tensors` as F32.
pub fn to_bytes(tensors: &[(&str, &Tensor)]) -> Result<Vec<u8>> {
    let raw: Vec<RawTensor> = tensors.iter().map(|(n, t)| RawTensor::f32(n, t.shape(), t.data())).collect();
    serialize(&raw, None)
}

/// Write `tensors` to `path` as F32 safetensors.
pub fn write(path: &Path, tensors: &[(&str, &Tensor)]) -> Result<()> {
    let bytes = to_bytes(tensors)?;
    std::fs::write(path, bytes).map_err(|e| UtmError::io(path, e))
}
