//! Synthetic checkpoints: seeded random weights for any YOLOv5 or UTM config, written as a real
//! safetensors file. Benchmarks time the paper's model size with them, and tests build small models
//! and corrupt them. This module sits above [`crate::model`]: it loads the graph to learn which
//! tensors it needs, so the checkpoint format and the model loader know nothing of it.

use std::collections::HashMap;

use safetensors::Dtype;

use crate::checkpoint::{serialize, Checkpoint, RawTensor};
use crate::error::Result;
use crate::model::Model;

/// splitmix64: one well-mixed 64-bit value per counter.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The random tensor `name` of `shape` for `seed`, in ranges that keep activations well scaled:
/// BN scales and variances near 1, small shifts, conv weights uniform with variance 1 / fan_in,
/// anchors of a few stride units.
pub fn random_tensor(seed: u64, name: &str, shape: &[usize]) -> RawTensor {
    let key = name.bytes().fold(seed, |h, b| splitmix(h ^ u64::from(b)));
    let n: usize = shape.iter().product();
    let fan_in: usize = shape.iter().skip(1).product::<usize>().max(1);
    let (lo, hi) = if name.ends_with("running_var") || name.ends_with("bn.weight") {
        (0.5, 1.5)
    } else if name.ends_with("anchors") {
        (1.0, 8.0)
    } else if shape.len() == 4 {
        let a = (3.0 / fan_in as f64).sqrt();
        (-a, a)
    } else {
        (-0.1, 0.1)
    };
    let bytes = (0..n)
        .flat_map(|i| {
            let u = (splitmix(key ^ i as u64) >> 11) as f64 / (1u64 << 53) as f64;
            ((lo + (hi - lo) * u) as f32).to_le_bytes()
        })
        .collect();
    RawTensor { name: name.to_string(), dtype: Dtype::F32, shape: shape.to_vec(), bytes }
}

/// Load `meta`'s model from `tensors`, making every missing tensor at random; all tensors after.
fn fill(tensors: Vec<RawTensor>, meta: &HashMap<String, String>, seed: u64) -> Result<Vec<RawTensor>> {
    let ckpt = Checkpoint::with_source(tensors, meta.clone(), Box::new(move |name, shape| random_tensor(seed, name, shape)));
    Model::load(&ckpt)?;
    Ok(ckpt.tensors())
}

/// A complete random checkpoint for `meta` (whose `config` says the graph), as safetensors bytes.
/// `aux_layers` makes it UTM: `aux_encoder.0..aux_layers` mirror the shapes of `model.0..aux_layers`
/// (the fusion rule's own convolutions are made as the loader asks for them).
pub fn random_checkpoint(meta: HashMap<String, String>, aux_layers: Option<usize>, seed: u64) -> Result<Vec<u8>> {
    // The single-branch graph first: it says which `model.*` tensors exist and their shapes.
    let mut tensors = fill(Vec::new(), &meta, seed)?;
    if let Some(split) = aux_layers {
        let mut aux = Vec::new();
        for t in &tensors {
            let Some(rest) = t.name.strip_prefix("model.") else { continue };
            let layer: Option<usize> = rest.split('.').next().and_then(|i| i.parse().ok());
            if layer.is_some_and(|i| i < split) {
                aux.push(random_tensor(seed ^ 0xa5a5, &format!("aux_encoder.{rest}"), &t.shape));
            }
        }
        tensors.extend(aux);
        tensors = fill(tensors, &meta, seed)?;
    }
    serialize(&tensors, Some(meta))
}

/// The YOLOv5 v6.0 graph (`yolov5{n,s,m,l,x}.yaml` with the given multiples) as checkpoint metadata,
/// with `nc` classes; `fusion` makes it UTM with the paper's dropout settings (p 0.2 on layers 3 and
/// 4, T 5). With [`random_checkpoint`] it gives models of any published size for tests and benchmarks.
pub fn yolov5_meta(depth_multiple: f64, width_multiple: f64, nc: usize, fusion: Option<&str>) -> HashMap<String, String> {
    let config = format!(
        r#"{{"nc": {nc}, "depth_multiple": {depth_multiple}, "width_multiple": {width_multiple},
        "anchors": [[10, 13, 16, 30, 33, 23], [30, 61, 62, 45, 59, 119], [116, 90, 156, 198, 373, 326]],
        "backbone": [[-1, 1, "Conv", [64, 6, 2, 2]], [-1, 1, "Conv", [128, 3, 2]], [-1, 3, "C3", [128]],
          [-1, 1, "Conv", [256, 3, 2]], [-1, 6, "C3", [256]], [-1, 1, "Conv", [512, 3, 2]], [-1, 9, "C3", [512]],
          [-1, 1, "Conv", [1024, 3, 2]], [-1, 3, "C3", [1024]], [-1, 1, "SPPF", [1024, 5]]],
        "head": [[-1, 1, "Conv", [512, 1, 1]], [-1, 1, "nn.Upsample", ["None", 2, "nearest"]], [[-1, 6], 1, "Concat", [1]],
          [-1, 3, "C3", [512, false]], [-1, 1, "Conv", [256, 1, 1]], [-1, 1, "nn.Upsample", ["None", 2, "nearest"]],
          [[-1, 4], 1, "Concat", [1]], [-1, 3, "C3", [256, false]], [-1, 1, "Conv", [256, 3, 2]], [[-1, 14], 1, "Concat", [1]],
          [-1, 3, "C3", [512, false]], [-1, 1, "Conv", [512, 3, 2]], [[-1, 10], 1, "Concat", [1]], [-1, 3, "C3", [1024, false]],
          [[17, 20, 23], 1, "Detect", ["nc", "anchors"]]]}}"#
    );
    let names: Vec<String> = (0..nc).map(|i| if i == 0 { "\"person\"".to_string() } else { format!("\"class{i}\"") }).collect();
    let mut meta = HashMap::from([
        ("config".to_string(), config),
        ("stride".to_string(), "[8, 16, 32]".to_string()),
        ("names".to_string(), format!("[{}]", names.join(", "))),
    ]);
    if let Some(f) = fusion {
        meta.insert("fusion_method".into(), f.into());
        meta.insert("dropout_rate".into(), "0.2".into());
        meta.insert("dropout_on_layer".into(), "[3, 4]".into());
        meta.insert("dropout_T".into(), "5".into());
    }
    meta
}
