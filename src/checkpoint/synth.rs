//! Synthetic checkpoints: seeded random weights for any config, created as the loader asks for
//! them, then written out as a real safetensors file. Benchmarks time the paper's model size with
//! them, and tests build small models and corrupt them.

use std::cell::RefCell;
use std::collections::{BTreeSet, HashMap};

use safetensors::Dtype;

use super::write::{serialize, RawTensor};
use super::{Checkpoint, Entry};
use crate::error::Result;

/// How a synthetic checkpoint makes tensors.
pub(super) struct Synth {
    seed: u64,
    pub(super) aux_layers: Option<usize>,
}

/// splitmix64: one well-mixed 64-bit value per counter.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Synth {
    /// Values in ranges that keep activations well scaled: BN scales and variances near 1, small
    /// shifts, conv weights uniform with variance 1 / fan_in, anchors of a few stride units.
    pub(super) fn entry(&self, name: &str, shape: &[usize]) -> Entry {
        let key = name.bytes().fold(self.seed, |h, b| splitmix(h ^ u64::from(b)));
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
        Entry { dtype: Dtype::F32, shape: shape.to_vec(), bytes }
    }
}

impl Checkpoint {
    /// An empty checkpoint with `meta` that creates seeded random tensors on request; `aux_layers`
    /// makes it a UTM checkpoint with that many `aux_encoder` layers.
    pub fn synthetic(meta: HashMap<String, String>, aux_layers: Option<usize>, seed: u64) -> Self {
        Checkpoint {
            entries: RefCell::new(HashMap::new()),
            meta,
            used: RefCell::new(BTreeSet::new()),
            synth: Some(Synth { seed, aux_layers }),
        }
    }

    /// The checkpoint as safetensors bytes, metadata included.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let tensors: Vec<RawTensor> = self
            .entries
            .borrow()
            .iter()
            .map(|(k, e)| RawTensor { name: k.clone(), dtype: e.dtype, shape: e.shape.clone(), bytes: e.bytes.clone() })
            .collect();
        serialize(&tensors, Some(self.meta.clone()))
    }
}

/// A complete random checkpoint for `meta` (whose `config` says the graph): every tensor the model
/// needs, as safetensors bytes.
pub fn random_checkpoint(meta: HashMap<String, String>, aux_layers: Option<usize>, seed: u64) -> Result<Vec<u8>> {
    let ckpt = Checkpoint::synthetic(meta, aux_layers, seed);
    crate::model::Model::load(&ckpt)?;
    ckpt.to_bytes()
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
