//! Writing named host tensors to a safetensors file (`utm detect --dump`).

use std::borrow::Cow;
use std::path::Path;

use safetensors::{Dtype, View};

use crate::error::{Result, UtmError};
use crate::tensor::Tensor;

struct F32View<'a>(&'a Tensor, Vec<u8>);

impl View for &F32View<'_> {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        self.0.shape()
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.1)
    }
    fn data_len(&self) -> usize {
        self.1.len()
    }
}

/// The safetensors bytes of `tensors` as F32.
pub fn to_bytes(tensors: &[(&str, &Tensor)]) -> Result<Vec<u8>> {
    let views: Vec<(String, F32View)> = tensors
        .iter()
        .map(|(n, t)| (n.to_string(), F32View(t, t.data().iter().flat_map(|v| v.to_le_bytes()).collect())))
        .collect();
    safetensors::serialize(views.iter().map(|(n, v)| (n.clone(), v)), None)
        .map_err(|e| UtmError::Output { path: String::new(), reason: format!("{e:?}") })
}

/// Write `tensors` to `path` as F32 safetensors.
pub fn write(path: &Path, tensors: &[(&str, &Tensor)]) -> Result<()> {
    let bytes = to_bytes(tensors)?;
    std::fs::write(path, bytes).map_err(|e| UtmError::io(path, e))
}
