//! Writing small `.pt` files the way `torch.save` lays them out (a zip of `NAME/data.pkl` and
//! `NAME/data/KEY` storages), so tests and benchmarks can make bare state_dicts and damaged
//! files without torch. The pickle is protocol 2, built opcode by opcode.
#![allow(dead_code)]

use std::io::Write;

use safetensors::Dtype;

/// A pickle program under construction.
#[derive(Default)]
pub struct Pickle(pub Vec<u8>);

impl Pickle {
    pub fn new() -> Self {
        Pickle(vec![0x80, 2])
    }
    pub fn op(&mut self, op: u8) -> &mut Self {
        self.0.push(op);
        self
    }
    pub fn mark(&mut self) -> &mut Self {
        self.op(b'(')
    }
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.0.push(b'X');
        self.0.extend((s.len() as u32).to_le_bytes());
        self.0.extend(s.as_bytes());
        self
    }
    pub fn int(&mut self, i: i32) -> &mut Self {
        self.0.push(b'J');
        self.0.extend(i.to_le_bytes());
        self
    }
    pub fn global(&mut self, module: &str, name: &str) -> &mut Self {
        self.0.push(b'c');
        self.0.extend(format!("{module}\n{name}\n").as_bytes());
        self
    }
    /// `torch._utils._rebuild_tensor_v2(storage KEY, 0, shape, contiguous stride, False, OrderedDict())`.
    pub fn tensor(&mut self, key: &str, class: &str, shape: &[usize]) -> &mut Self {
        let numel: usize = shape.iter().product();
        self.global("torch._utils", "_rebuild_tensor_v2").mark();
        self.mark().str("storage").global("torch", class).str(key).str("cpu").int(numel as i32).op(b't').op(b'Q');
        self.int(0).mark();
        for &d in shape {
            self.int(d as i32);
        }
        self.op(b't').mark();
        let mut stride = vec![1usize; shape.len()];
        for i in (0..shape.len().saturating_sub(1)).rev() {
            stride[i] = stride[i + 1] * shape[i + 1];
        }
        for s in stride {
            self.int(s as i32);
        }
        self.op(b't').op(0x89).global("collections", "OrderedDict").op(b')').op(b'R').op(b't').op(b'R')
    }
    pub fn stop(&mut self) -> Vec<u8> {
        self.0.push(b'.');
        std::mem::take(&mut self.0)
    }
}

/// The storage class torch names for a dtype.
pub fn storage_class(dtype: Dtype) -> &'static str {
    match dtype {
        Dtype::F32 => "FloatStorage",
        Dtype::F16 => "HalfStorage",
        Dtype::BF16 => "BFloat16Storage",
        Dtype::I64 => "LongStorage",
        Dtype::F64 => "DoubleStorage",
        other => panic!("no storage class for {other:?} in this writer"),
    }
}

/// A zip of `records` (name, bytes), stored uncompressed as torch writes them.
pub fn zip(records: &[(String, Vec<u8>)]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in records {
        w.start_file(name.as_str(), opts).unwrap();
        w.write_all(bytes).unwrap();
    }
    w.finish().unwrap().into_inner()
}

/// A `.pt` file of `torch.save(state_dict)`: an OrderedDict of the given tensors, one storage each.
pub fn state_dict(tensors: &[(String, Dtype, Vec<usize>, Vec<u8>)]) -> Vec<u8> {
    let mut p = Pickle::new();
    p.global("collections", "OrderedDict").op(b')').op(b'R').mark();
    let mut records = Vec::new();
    for (i, (name, dtype, shape, bytes)) in tensors.iter().enumerate() {
        p.str(name).tensor(&i.to_string(), storage_class(*dtype), shape);
        records.push((format!("archive/data/{i}"), bytes.clone()));
    }
    p.op(b'u');
    records.insert(0, ("archive/data.pkl".to_string(), p.stop()));
    records.push(("archive/version".to_string(), b"3\n".to_vec()));
    zip(&records)
}

/// A `.pt` file whose pickle is `program` and which holds no storages.
pub fn with_program(program: Vec<u8>) -> Vec<u8> {
    zip(&[("archive/data.pkl".to_string(), program), ("archive/version".to_string(), b"3\n".to_vec())])
}
