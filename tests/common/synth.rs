//! Small synthetic checkpoints (seeded random weights) so tests do not need the fixtures, and
//! helpers to corrupt a checkpoint's bytes.
#![allow(dead_code)]

use std::collections::HashMap;

use safetensors::{Dtype, SafeTensors};

/// The YOLOv5 v6 graph at a tiny width (channels 8..128) with `nc` classes.
pub fn tiny_config(nc: usize) -> String {
    format!(
        r#"{{"nc": {nc}, "depth_multiple": 0.33, "width_multiple": 0.125,
        "anchors": [[10, 13, 16, 30, 33, 23], [30, 61, 62, 45, 59, 119], [116, 90, 156, 198, 373, 326]],
        "backbone": [[-1, 1, "Conv", [64, 6, 2, 2]], [-1, 1, "Conv", [128, 3, 2]], [-1, 3, "C3", [128]],
          [-1, 1, "Conv", [256, 3, 2]], [-1, 6, "C3", [256]], [-1, 1, "Conv", [512, 3, 2]], [-1, 9, "C3", [512]],
          [-1, 1, "Conv", [1024, 3, 2]], [-1, 3, "C3", [1024]], [-1, 1, "SPPF", [1024, 5]]],
        "head": [[-1, 1, "Conv", [512, 1, 1]], [-1, 1, "nn.Upsample", ["None", 2, "nearest"]], [[-1, 6], 1, "Concat", [1]],
          [-1, 3, "C3", [512, false]], [-1, 1, "Conv", [256, 1, 1]], [-1, 1, "nn.Upsample", ["None", 2, "nearest"]],
          [[-1, 4], 1, "Concat", [1]], [-1, 3, "C3", [256, false]], [-1, 1, "Conv", [256, 3, 2]], [[-1, 14], 1, "Concat", [1]],
          [-1, 3, "C3", [512, false]], [-1, 1, "Conv", [512, 3, 2]], [[-1, 10], 1, "Concat", [1]], [-1, 3, "C3", [1024, false]],
          [[17, 20, 23], 1, "Detect", ["nc", "anchors"]]]}}"#
    )
}

pub fn plain_meta(nc: usize) -> HashMap<String, String> {
    let names: Vec<String> = (0..nc).map(|i| format!("\"c{i}\"")).collect();
    HashMap::from([
        ("config".to_string(), tiny_config(nc)),
        ("stride".to_string(), "[8, 16, 32]".to_string()),
        ("names".to_string(), format!("[{}]", names.join(", "))),
    ])
}

pub fn utm_meta(nc: usize, fusion: &str) -> HashMap<String, String> {
    let mut m = plain_meta(nc);
    m.insert("fusion_method".into(), fusion.into());
    m.insert("dropout_rate".into(), "0.2".into());
    m.insert("dropout_on_layer".into(), "[3, 4]".into());
    m.insert("dropout_T".into(), "5".into());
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
