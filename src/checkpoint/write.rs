//! Writing safetensors files: named tensors in their stored dtype, plus metadata. Used for
//! synthetic checkpoints, `utm detect --dump` and the tests that corrupt checkpoints.

use std::borrow::Cow;
use std::collections::HashMap;

use safetensors::{Dtype, View};

use crate::error::{Result, UtmError};

/// One tensor as stored: little-endian bytes of `dtype` for `shape`.
#[derive(Clone, Debug)]
pub struct RawTensor {
    /// The tensor's key, e.g. `model.0.conv.weight`.
    pub name: String,
    /// The stored element type.
    pub dtype: Dtype,
    /// The tensor's shape.
    pub shape: Vec<usize>,
    /// The elements in row-major order, little-endian.
    pub bytes: Vec<u8>,
}

impl RawTensor {
    /// An F32 tensor from values.
    pub fn f32(name: &str, shape: &[usize], values: &[f32]) -> Self {
        RawTensor { name: name.to_string(), dtype: Dtype::F32, shape: shape.to_vec(), bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }
}

impl View for &RawTensor {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// The safetensors bytes of `tensors` with `metadata`.
pub fn serialize(tensors: &[RawTensor], metadata: Option<HashMap<String, String>>) -> Result<Vec<u8>> {
    safetensors::serialize(tensors.iter().map(|t| (t.name.clone(), t)), metadata).map_err(|e| UtmError::Output { path: String::new(), reason: e.to_string() })
}
