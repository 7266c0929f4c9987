//! Small synthetic checkpoints (seeded random weights) so tests do not need the fixtures, and
//! helpers to corrupt a checkpoint's bytes.
#![allow(dead_code)]

use std::collections::HashMap;

use safetensors::{Dtype, SafeTensors};

/// The YOLOv5 v6 graph at a tiny width (channels 8..128) with `nc` classes (class names c0, c1, ...).
pub fn plain_meta(nc: usize) -> HashMap<String, String> {
    let mut m = utm::checkpoint::yolov5_meta(0.33, 0.125, nc, None);
    let names: Vec<String> = (0..nc).map(|i| format!("\"c{i}\"")).collect();
    m.insert("names".into(), format!("[{}]", names.join(", ")));
    m
}

pub fn utm_meta(nc: usize, fusion: &str) -> HashMap<String, String> {
    let mut m = utm::checkpoint::yolov5_meta(0.33, 0.125, nc, Some(fusion));
    let names: Vec<String> = (0..nc).map(|i| format!("\"c{i}\"")).collect();
    m.insert("names".into(), format!("[{}]", names.join(", ")));
    m
}

/// A tiny plain YOLOv5 checkpoint.
pub fn tiny_plain(seed: u64) -> Vec<u8> {
    utm::checkpoint::random_checkpoint(plain_meta(2), None, seed).unwrap()
}

/// A tiny UTM checkpoint with `fusion`.
pub fn tiny_utm(fusion: &str, seed: u64) -> Vec<u8> {
    utm::checkpoint::random_checkpoint(utm_meta(2, fusion), Some(5), seed).unwrap()
}

/// One tensor of a checkpoint as stored.
pub struct Raw {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub bytes: Vec<u8>,
}

struct V<'a>(&'a Raw);
impl safetensors::View for &V<'_> {
    fn dtype(&self) -> Dtype {
        self.0.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.0.shape
    }
    fn data(&self) -> std::borrow::Cow<'_, [u8]> {
        std::borrow::Cow::Borrowed(&self.0.bytes)
    }
    fn data_len(&self) -> usize {
        self.0.bytes.len()
    }
}

/// Rewrite a checkpoint: `edit` may change or drop (return None) each tensor; metadata kept.
pub fn rebuild(bytes: &[u8], mut edit: impl FnMut(&str, Raw) -> Option<Raw>) -> Vec<u8> {
    let (_, meta) = SafeTensors::read_metadata(bytes).unwrap();
    let st = SafeTensors::deserialize(bytes).unwrap();
    let mut kept = Vec::new();
    for (name, view) in st.iter() {
        let raw = Raw { dtype: view.dtype(), shape: view.shape().to_vec(), bytes: view.data().to_vec() };
        if let Some(r) = edit(name, raw) {
            kept.push((name.to_string(), r));
        }
    }
    let views: Vec<(String, V)> = kept.iter().map(|(n, r)| (n.clone(), V(r))).collect();
    safetensors::serialize(views.iter().map(|(n, v)| (n.clone(), v)), meta.metadata().clone()).unwrap()
}
