//! The zip container `torch.save` writes: `NAME/data.pkl` (the pickle), `NAME/data/KEY` (one record
//! per storage, raw elements), `NAME/byteorder` (`little` or `big`; absent means little) and a
//! format version. The pickle names storages by persistent id
//! `('storage', torch.HalfStorage, KEY, location, numel)` and rebuilds tensors from them with
//! `torch._utils._rebuild_tensor_v2(storage, offset, size, stride, ...)`; [`TorchHost`] builds both
//! as data and [`Archive::tensor`] reads a tensor's elements out of its storage.

use std::cell::RefCell;
use std::io::{Cursor, Read};
use std::rc::Rc;

use safetensors::Dtype;

use super::pickle::{self, Global, Host, Object, Value};
use super::TorchError;
use crate::checkpoint::RawTensor;

/// A storage the pickle refers to: its record key, element type and length.
#[derive(Debug)]
pub struct StorageRef {
    pub key: String,
    pub dtype: Dtype,
    pub numel: usize,
}

/// A tensor as the pickle describes it: a view of a storage.
#[derive(Debug)]
pub struct TensorRef {
    pub storage: Rc<StorageRef>,
    /// In elements.
    pub offset: usize,
    pub shape: Vec<usize>,
    /// In elements.
    pub stride: Vec<usize>,
}

/// An opened `.pt` archive.
pub struct Archive<'a> {
    zip: RefCell<zip::ZipArchive<Cursor<&'a [u8]>>>,
    /// The folder every record lies in (torch names it after the file it saved to).
    prefix: String,
    big_endian: bool,
}

impl<'a> Archive<'a> {
    /// Open the zip and find its `data.pkl`.
    pub fn open(bytes: &'a [u8]) -> Result<Self, TorchError> {
        let zip = zip::ZipArchive::new(Cursor::new(bytes)).map_err(|e| TorchError::Container(e.to_string()))?;
        let pkl = zip.file_names().filter_map(|n| n.ok()).find(|n| n.ends_with("data.pkl") && n.matches('/').count() <= 1).map(|n| n.into_owned());
        let Some(pkl) = pkl else { return Err(TorchError::MissingRecord("data.pkl".into())) };
        let prefix = pkl.strip_suffix("data.pkl").unwrap_or_default().to_string();
        let archive = Archive { zip: RefCell::new(zip), prefix, big_endian: false };
        let big_endian = match archive.optional_record("byteorder")? {
            None => false,
            Some(b) => match String::from_utf8_lossy(&b).trim() {
                "little" => false,
                "big" => true,
                other => return Err(TorchError::Container(format!("byteorder record says `{other}`"))),
            },
        };
        Ok(Archive { big_endian, ..archive })
    }

    fn optional_record(&self, name: &str) -> Result<Option<Vec<u8>>, TorchError> {
        let full = format!("{}{name}", self.prefix);
        let mut zip = self.zip.borrow_mut();
        let mut file = match zip.by_name(&full) {
            Ok(f) => f,
            Err(zip::result::ZipError::FileNotFound) => return Ok(None),
            Err(e) => return Err(TorchError::Container(format!("{full}: {e}"))),
        };
        let mut out = Vec::with_capacity(file.size().min(1 << 32) as usize);
        // Reading to the end also checks the record's CRC-32.
        file.read_to_end(&mut out).map_err(|e| TorchError::Container(format!("{full}: {e}")))?;
        Ok(Some(out))
    }

    fn record(&self, name: &str) -> Result<Vec<u8>, TorchError> {
        self.optional_record(name)?.ok_or_else(|| TorchError::MissingRecord(format!("{}{name}", self.prefix)))
    }

    /// Run the archive's pickle.
    pub fn unpickle(&self) -> Result<Value, TorchError> {
        let program = self.record("data.pkl")?;
        pickle::load(&program, &mut TorchHost)
    }

    /// The elements of `t`, contiguous and little-endian, as a named tensor of the storage's dtype.
    pub fn tensor(&self, name: &str, t: &TensorRef) -> Result<RawTensor, TorchError> {
        let s = &t.storage;
        let bad = |reason: String| TorchError::Storage { key: s.key.clone(), reason };
        let size = element_size(s.dtype);
        let data = self.record(&format!("data/{}", s.key))?;
        if data.len() < s.numel * size {
            return Err(bad(format!("holds {} bytes, its {} elements need {}", data.len(), s.numel, s.numel * size)));
        }
        let count: usize = t.shape.iter().product();
        let reach = t.shape.iter().zip(&t.stride).try_fold(t.offset, |acc, (&n, &st)| acc.checked_add(n.saturating_sub(1).checked_mul(st)?));
        if count > 0 && reach.is_none_or(|last| last >= s.numel) {
            return Err(bad(format!("tensor `{name}` of shape {:?} reaches past its {} elements", t.shape, s.numel)));
        }
        let mut bytes = Vec::with_capacity(count * size);
        if count > 0 {
            gather(&data, t, size, &mut bytes);
        }
        if self.big_endian {
            bytes.chunks_exact_mut(size).for_each(<[u8]>::reverse);
        }
        Ok(RawTensor { name: name.to_string(), dtype: s.dtype, shape: t.shape.clone(), bytes })
    }
}

/// Copy the elements of view `t` in row-major order.
fn gather(data: &[u8], t: &TensorRef, size: usize, out: &mut Vec<u8>) {
    let contiguous = t.shape.iter().zip(&t.stride).rev().try_fold(1usize, |want, (&n, &st)| (n == 1 || st == want).then_some(want * n));
    if contiguous.is_some() {
        let count: usize = t.shape.iter().product();
        out.extend_from_slice(&data[t.offset * size..(t.offset + count) * size]);
        return;
    }
    let mut index = vec![0usize; t.shape.len()];
    loop {
        let at = t.offset + index.iter().zip(&t.stride).map(|(i, s)| i * s).sum::<usize>();
        out.extend_from_slice(&data[at * size..(at + 1) * size]);
        let mut d = t.shape.len();
        loop {
            if d == 0 {
                return;
            }
            d -= 1;
            index[d] += 1;
            if index[d] < t.shape[d] {
                break;
            }
            index[d] = 0;
        }
    }
}

fn element_size(dtype: Dtype) -> usize {
    match dtype {
        Dtype::F64 | Dtype::I64 => 8,
        Dtype::F32 | Dtype::I32 => 4,
        Dtype::F16 | Dtype::BF16 | Dtype::I16 => 2,
        _ => 1,
    }
}

/// The dtype of a typed storage class (`torch.HalfStorage`).
fn storage_dtype(class: &Global) -> Option<Dtype> {
    if class.module != "torch" {
        return None;
    }
    Some(match class.name.as_str() {
        "FloatStorage" => Dtype::F32,
        "HalfStorage" => Dtype::F16,
        "BFloat16Storage" => Dtype::BF16,
        "DoubleStorage" => Dtype::F64,
        "LongStorage" => Dtype::I64,
        "IntStorage" => Dtype::I32,
        "ShortStorage" => Dtype::I16,
        "CharStorage" => Dtype::I8,
        "ByteStorage" => Dtype::U8,
        "BoolStorage" => Dtype::BOOL,
        _ => return None,
    })
}

/// The value `v` holds if it is a tensor.
pub fn as_tensor(v: &Value) -> Option<Rc<TensorRef>> {
    match v {
        Value::Host(h) => h.clone().downcast::<TensorRef>().ok(),
        _ => None,
    }
}

fn as_storage(v: &Value) -> Option<Rc<StorageRef>> {
    match v {
        Value::Host(h) => h.clone().downcast::<StorageRef>().ok(),
        _ => None,
    }
}

fn usizes(v: &Value) -> Option<Vec<usize>> {
    v.items()?.iter().map(|i| i.as_int().and_then(|i| usize::try_from(i).ok())).collect()
}

/// Builds torch's storages and tensors, and the few other values checkpoints hold, as data.
struct TorchHost;

impl Host for TorchHost {
    fn persistent_load(&mut self, pid: Value) -> Result<Value, String> {
        let items = pid.items().unwrap_or_default();
        let [tag, Value::Global(class), key, _location, numel] = items.as_slice() else {
            return Err(format!("a persistent id that is not a storage ({})", pid.kind()));
        };
        if tag.as_str() != Some("storage") {
            return Err("a persistent id that is not a storage".into());
        }
        let dtype = storage_dtype(class).ok_or_else(|| format!("storage class {class} is not one the reader knows"))?;
        let key = match key {
            Value::Str(s) => s.to_string(),
            Value::Int(i) => i.to_string(),
            _ => return Err("a storage key that is not a string".into()),
        };
        let numel = numel.as_int().and_then(|n| usize::try_from(n).ok()).ok_or("a storage length that is not a count")?;
        Ok(Value::Host(Rc::new(StorageRef { key, dtype, numel })))
    }

    fn call(&mut self, g: &Global, args: &[Value]) -> Option<Result<Value, String>> {
        let v = match (g.module.as_str(), g.name.as_str()) {
            ("torch._utils", "_rebuild_tensor_v2" | "_rebuild_tensor") => rebuild_tensor(args),
            ("torch._utils", "_rebuild_parameter" | "_rebuild_parameter_with_state") => {
                args.first().filter(|t| as_tensor(t).is_some()).cloned().ok_or_else(|| "needs a tensor".to_string())
            }
            ("torch._tensor", "_rebuild_from_type_v2") => match args {
                [Value::Global(func), _type, inner, ..] => {
                    let inner = inner.items().unwrap_or_default();
                    return self.call(func, &inner);
                }
                _ => Err("needs a function and its arguments".into()),
            },
            ("torch", "device") | ("pathlib", "PosixPath" | "WindowsPath" | "PurePosixPath" | "PureWindowsPath" | "Path") => {
                let parts: Vec<&str> = args.iter().filter_map(Value::as_str).collect();
                Ok(Value::Str(parts.join("/").into()))
            }
            // numpy arrays, scalars and dtypes (YOLOv5 stores `best_fitness` as one): kept as opaque
            // objects; `BUILD` gives them their state, nothing reads them as weights.
            ("numpy.core.multiarray" | "numpy._core.multiarray", "_reconstruct" | "scalar") | ("numpy", "dtype") => {
                let class = Rc::new(g.clone());
                Ok(Value::Object(Rc::new(RefCell::new(Object { class, args: args.to_vec(), state: None }))))
            }
            _ => return None,
        };
        Some(v)
    }
}

fn rebuild_tensor(args: &[Value]) -> Result<Value, String> {
    let [storage, offset, size, stride, ..] = args else { return Err("needs a storage, offset, size and stride".into()) };
    let storage = as_storage(storage).ok_or("its first argument is not a storage")?;
    let offset = offset.as_int().and_then(|o| usize::try_from(o).ok()).ok_or("a storage offset that is not a count")?;
    let shape = usizes(size).ok_or("a size that is not a tuple of counts")?;
    let stride = usizes(stride).ok_or("a stride that is not a tuple of counts")?;
    if shape.len() != stride.len() {
        return Err(format!("size {shape:?} and stride {stride:?} differ in rank"));
    }
    Ok(Value::Host(Rc::new(TensorRef { storage, offset, shape, stride })))
}
