//! Small synthetic checkpoints (seeded random weights) so tests do not need the fixtures, and
//! helpers to corrupt a checkpoint's bytes.
#![allow(dead_code)]

use std::collections::HashMap;

use safetensors::SafeTensors;

/// The YOLOv5 v6 graph at a tiny width (channels 8..128) with `nc` classes (class names c0, c1, ...).
pub fn plain_meta(nc: usize) -> HashMap<String, String> {
    let mut m = utm::synthetic::yolov5_meta(0.33, 0.125, nc, None);
    let names: Vec<String> = (0..nc).map(|i| format!("\"c{i}\"")).collect();
    m.insert("names".into(), format!("[{}]", names.join(", ")));
    m
}

pub fn utm_meta(nc: usize, fusion: &str) -> HashMap<String, String> {
    let mut m = utm::synthetic::yolov5_meta(0.33, 0.125, nc, Some(fusion));
    let names: Vec<String> = (0..nc).map(|i| format!("\"c{i}\"")).collect();
    m.insert("names".into(), format!("[{}]", names.join(", ")));
    m
}

/// A tiny plain YOLOv5 checkpoint.
pub fn tiny_plain(seed: u64) -> Vec<u8> {
    utm::synthetic::random_checkpoint(plain_meta(2), None, seed).unwrap()
}

/// A tiny UTM checkpoint with `fusion`.
pub fn tiny_utm(fusion: &str, seed: u64) -> Vec<u8> {
    utm::synthetic::random_checkpoint(utm_meta(2, fusion), Some(5), seed).unwrap()
}

/// A tiny UTM checkpoint with `fusion` whose metadata `edit` has changed (the tensors unchanged).
pub fn tiny_utm_with_meta(fusion: &str, seed: u64, edit: impl FnOnce(&mut HashMap<String, String>)) -> Vec<u8> {
    let mut meta = utm_meta(2, fusion);
    edit(&mut meta);
    let tensors = utm::checkpoint::Checkpoint::from_bytes(&tiny_utm(fusion, seed)).unwrap().tensors();
    utm::checkpoint::serialize(&tensors, Some(meta)).unwrap()
}

pub use utm::checkpoint::RawTensor as Raw;

/// Rewrite a checkpoint: `edit` may change or drop (return None) each tensor; metadata kept.
pub fn rebuild(bytes: &[u8], mut edit: impl FnMut(&str, Raw) -> Option<Raw>) -> Vec<u8> {
    let (_, meta) = SafeTensors::read_metadata(bytes).unwrap();
    let st = SafeTensors::deserialize(bytes).unwrap();
    let mut kept = Vec::new();
    for (name, view) in st.iter() {
        let raw = Raw { name: name.to_string(), dtype: view.dtype(), shape: view.shape().to_vec(), bytes: view.data().to_vec() };
        kept.extend(edit(name, raw));
    }
    utm::checkpoint::serialize(&kept, meta.metadata().clone()).unwrap()
}
