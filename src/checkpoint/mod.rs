//! Reading checkpoints: the PyTorch `state_dict` saved as safetensors (docs/model.md section 1).
//!
//! [`Checkpoint`] owns the parsed file; [`Vars`] is the key-path builder the layers load through
//! (`vars.pp("cv1").pp("conv").get("weight", &[c2, c1, k, k])`), mirroring the PyTorch module names
//! one to one. Every tensor fetched is checked for shape, dtype and finiteness and marked used, so the
//! keys no module used can be reported.

mod config;
pub mod torch;
mod write;

pub use write::{serialize, RawTensor};

pub use config::{FusedScale, LayerSpec, Metadata, ModelConfig, UtmMeta};

use std::cell::RefCell;
use std::collections::{BTreeSet, HashMap};

use safetensors::{Dtype, SafeTensors};

use crate::error::{Result, UtmError};

struct Entry {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

/// Makes a tensor the file lacks, given its key and the shape the loader expects.
pub type TensorSource = Box<dyn Fn(&str, &[usize]) -> RawTensor>;

/// A parsed checkpoint: its tensors (still in their stored dtype) and its metadata.
pub struct Checkpoint {
    entries: RefCell<HashMap<String, Entry>>,
    meta: HashMap<String, String>,
    used: RefCell<BTreeSet<String>>,
    /// Where tensors missing from the file come from (generated checkpoints only).
    source: Option<TensorSource>,
}

impl Checkpoint {
    /// Parse a checkpoint held in memory: safetensors, or a PyTorch `.pt` file (recognised by its
    /// content; see [`torch`]).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        if torch::is_torch_file(bytes) {
            let imported = torch::read(bytes, None).map_err(|error| UtmError::Torch { path: None, error })?;
            return Ok(Self::from_imported(imported));
        }
        Self::from_safetensors(bytes)
    }

    /// A checkpoint of the tensors and metadata a `.pt` file held.
    pub fn from_imported(imported: torch::Imported) -> Self {
        let entries = imported.tensors.into_iter().map(|t| (t.name, Entry { dtype: t.dtype, shape: t.shape, bytes: t.bytes })).collect();
        Self::assemble(entries, imported.metadata, None)
    }

    fn from_safetensors(bytes: &[u8]) -> Result<Self> {
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(format_error)?;
        let st = SafeTensors::deserialize(bytes).map_err(format_error)?;
        let mut entries = HashMap::new();
        for (name, view) in st.iter() {
            let entry = Entry { dtype: view.dtype(), shape: view.shape().to_vec(), bytes: view.data().to_vec() };
            entries.insert(name.to_string(), entry);
        }
        let meta = header.metadata().clone().unwrap_or_default();
        Ok(Self::assemble(entries, meta, None))
    }

    fn assemble(entries: HashMap<String, Entry>, meta: HashMap<String, String>, source: Option<TensorSource>) -> Self {
        Checkpoint { entries: RefCell::new(entries), meta, used: RefCell::new(BTreeSet::new()), source }
    }

    /// A checkpoint of `tensors` and `meta` in which every tensor a loader asks for and the file
    /// lacks is made by `source` and kept (how the `synthetic` module builds complete random checkpoints).
    pub fn with_source(tensors: Vec<RawTensor>, meta: HashMap<String, String>, source: TensorSource) -> Self {
        let entries = tensors.into_iter().map(|t| (t.name, Entry { dtype: t.dtype, shape: t.shape, bytes: t.bytes })).collect();
        Self::assemble(entries, meta, Some(source))
    }

    /// Every tensor held, sorted by key.
    pub fn tensors(&self) -> Vec<RawTensor> {
        let entries = self.entries.borrow();
        let mut out: Vec<RawTensor> =
            entries.iter().map(|(k, e)| RawTensor { name: k.clone(), dtype: e.dtype, shape: e.shape.clone(), bytes: e.bytes.clone() }).collect();
        out.sort_by(|a, b| a.name.cmp(&b.name));
        out
    }

    /// Read and parse a checkpoint file (safetensors or `.pt`, told apart by content).
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| UtmError::io(path, e))?;
        Self::from_bytes(&bytes).map_err(|e| match e {
            UtmError::Torch { path: None, error } => UtmError::Torch { path: Some(path.display().to_string()), error },
            other => other,
        })
    }

    /// The raw `__metadata__` strings.
    pub fn raw_metadata(&self) -> &HashMap<String, String> {
        &self.meta
    }

    /// The parsed metadata (config, strides, names, UTM settings).
    pub fn metadata(&self) -> Result<Metadata> {
        Metadata::parse(&self.meta)
    }

    /// Whether any key starts with `prefix`.
    pub fn has_prefix(&self, prefix: &str) -> bool {
        self.entries.borrow().keys().any(|k| k.starts_with(prefix))
    }

    /// All key names.
    pub fn keys(&self) -> Vec<String> {
        self.entries.borrow().keys().cloned().collect()
    }

    /// The root key path.
    pub fn vars(&self) -> Vars<'_> {
        Vars { ckpt: self, prefix: String::new() }
    }

    /// Keys no module read, sorted, without the weightless `num_batches_tracked` counters.
    pub fn unused_keys(&self) -> Vec<String> {
        let used = self.used.borrow();
        let entries = self.entries.borrow();
        let mut out: Vec<String> = entries.keys().filter(|k| !used.contains(*k) && !k.ends_with("num_batches_tracked")).cloned().collect();
        out.sort();
        out
    }

    fn fetch(&self, name: &str, expected: Option<&[usize]>) -> Result<(Vec<usize>, Vec<f32>)> {
        if let (Some(source), Some(shape)) = (&self.source, expected)
            && !self.entries.borrow().contains_key(name)
        {
            let t = source(name, shape);
            self.entries.borrow_mut().insert(name.to_string(), Entry { dtype: t.dtype, shape: t.shape, bytes: t.bytes });
        }
        let entries = self.entries.borrow();
        let entry = entries.get(name).ok_or_else(|| UtmError::MissingTensor(name.to_string()))?;
        if let Some(expected) = expected
            && entry.shape != expected
        {
            return Err(UtmError::ShapeMismatch { name: name.to_string(), expected: expected.to_vec(), found: entry.shape.clone() });
        }
        let values = decode(name, entry)?;
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(UtmError::NonFinite { name: name.to_string(), index });
        }
        self.used.borrow_mut().insert(name.to_string());
        Ok((entry.shape.clone(), values))
    }
}

fn format_error(e: safetensors::SafeTensorError) -> UtmError {
    UtmError::CheckpointFormat(e.to_string())
}

/// Little-endian bytes of a float dtype to `f32`, element count checked against the shape.
fn decode(name: &str, entry: &Entry) -> Result<Vec<f32>> {
    let count: usize = entry.shape.iter().product();
    let width = match entry.dtype {
        Dtype::F32 => 4,
        Dtype::F16 | Dtype::BF16 => 2,
        other => {
            return Err(UtmError::UnsupportedDtype { name: name.to_string(), found: format!("{other:?}") });
        }
    };
    if entry.bytes.len() != count * width {
        return Err(UtmError::CheckpointFormat(format!(
            "tensor `{name}` holds {} bytes, its shape {:?} needs {}",
            entry.bytes.len(),
            entry.shape,
            count * width
        )));
    }
    let values = match entry.dtype {
        Dtype::F32 => entry.bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect(),
        Dtype::F16 => entry.bytes.chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
        _ => entry.bytes.chunks_exact(2).map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
    };
    Ok(values)
}

/// A key path into a checkpoint, like `model.4.m.0.cv1`.
#[derive(Clone)]
pub struct Vars<'a> {
    ckpt: &'a Checkpoint,
    prefix: String,
}

impl<'a> Vars<'a> {
    /// The path extended by one component.
    pub fn pp(&self, name: impl std::fmt::Display) -> Vars<'a> {
        let prefix = if self.prefix.is_empty() { name.to_string() } else { format!("{}.{name}", self.prefix) };
        Vars { ckpt: self.ckpt, prefix }
    }

    /// The full key of `name` under this path.
    pub fn key(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.prefix)
        }
    }

    /// The tensor `name` as `f32`, which must have exactly `shape`.
    pub fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        Ok(self.ckpt.fetch(&self.key(name), Some(shape))?.1)
    }

    /// The tensor `name` with whatever shape it has.
    pub fn get_any(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
        self.ckpt.fetch(&self.key(name), None)
    }

    /// The stored shape of `name`, if present.
    pub fn shape_of(&self, name: &str) -> Option<Vec<usize>> {
        self.ckpt.entries.borrow().get(&self.key(name)).map(|e| e.shape.clone())
    }

    /// Whether any key lies under this path.
    pub fn exists(&self) -> bool {
        self.ckpt.has_prefix(&format!("{}.", self.prefix))
    }

    /// The key path itself, e.g. `model.4.m.0.cv1` (empty at the root).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
}
