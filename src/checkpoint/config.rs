//! The checkpoint's `__metadata__`: the model yaml as JSON (`config`), strides, class names and the
//! UTM settings (`fusion_method`, `dropout_rate`, `dropout_on_layer`, `dropout_T`, and the utm
//! extensions `fused_scale`, `radar_resize` and `max_range`), plus `imgsz` and `input_channels`.

use std::collections::HashMap;

use serde_json::Value;

use crate::error::{Result, UtmError};

/// One row `[from, number, module, args]` of `backbone + head`.
#[derive(Clone, Debug)]
pub struct LayerSpec {
    /// Input layers; `-1` is the previous layer, other negatives count back from this one.
    pub from: Vec<i64>,
    /// The repeat count before the depth multiple.
    pub number: i64,
    /// The module name (`Conv`, `C3`, `SPPF`, `nn.Upsample`, `Concat`, `Detect`).
    pub module: String,
    /// The module arguments as written in the yaml.
    pub args: Vec<Value>,
}

/// The model yaml.
#[derive(Clone, Debug)]
pub struct ModelConfig {
    /// Number of classes (`nc`).
    pub nc: usize,
    /// Scale of the repeat counts (`depth_multiple`, default 1).
    pub depth_multiple: f64,
    /// Scale of the channel widths (`width_multiple`, default 1).
    pub width_multiple: f64,
    /// Input channels (`ch`, default 3).
    pub ch: usize,
    /// `anchors` as written: a list of per-level `[w, h, w, h, ...]` rows, or a count per level.
    pub anchors: Value,
    /// The rows of `backbone` followed by those of `head`: row `i` is layer `i`.
    pub layers: Vec<LayerSpec>,
}

/// The UTM settings of a two-branch checkpoint, as stored.
#[derive(Clone, Debug)]
pub struct UtmMeta {
    /// The fusion rule (docs/model.md section 3) as stored, e.g. `spatial_variance_self_guidence`.
    pub fusion_method: String,
    /// MC dropout rate `p`, in [0, 1) (`dropout_rate`, default 0.2).
    pub dropout_rate: f32,
    /// 0-based layers whose convolutions get MC dropout (`dropout_on_layer`, default `[3, 4]`).
    pub dropout_on_layer: Vec<usize>,
    /// Number of MC passes T, at least 1 (`dropout_T`, default 5).
    pub dropout_t: usize,
    /// How F follows the input size (`fused_scale`, default `none`).
    pub fused_scale: FusedScale,
}

/// How the fused feature F follows the input size (`fused_scale`, a utm extension, UTM only).
/// UGF's softmax over the h*w positions makes F about 1/(h*w) of the branch features, so a model
/// trained at one size reads F at a quarter of its trained magnitude at twice that size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FusedScale {
    /// F as docs/model.md section 3 writes it (`none`, the default).
    #[default]
    None,
    /// `input_area`: F times `(s / imgsz)^2`, `s` the input's long side and `imgsz` the training
    /// size, so that F of a scene is at every size what it was at the training size (exactly 1 at
    /// the training size, whatever the aspect).
    InputArea,
}

impl FusedScale {
    /// The metadata value.
    pub fn name(self) -> &'static str {
        match self {
            FusedScale::None => "none",
            FusedScale::InputArea => "input_area",
        }
    }

    /// What F is multiplied by for an `h x w` input of a checkpoint trained at `imgsz`.
    pub fn factor(self, (h, w): (usize, usize), imgsz: Option<u32>) -> f32 {
        match (self, imgsz) {
            (FusedScale::InputArea, Some(trained)) => {
                let r = h.max(w) as f32 / trained as f32;
                r * r
            }
            _ => 1.0,
        }
    }
}

/// Everything the metadata says.
#[derive(Clone, Debug)]
pub struct Metadata {
    /// The model yaml (`config`).
    pub config: ModelConfig,
    /// `stride`: the Detect levels' strides in input pixels; `None` when absent (the graph's
    /// strides are used either way, and a stored list must agree with them).
    pub stride: Option<Vec<f32>>,
    /// `names`: the class names in class order; `None` when absent (classes are then named
    /// `class0`, `class1`, ...).
    pub names: Option<Vec<String>>,
    /// Present when the metadata carries `fusion_method`.
    pub utm: Option<UtmMeta>,
    /// `imgsz` (a utm extension): the letterbox size the model was trained at, the default size
    /// to detect at. UGF's softmax over positions makes a model's features depend on the input size.
    pub imgsz: Option<u32>,
    /// `input_channels` (a utm extension, plain detectors only): which channels of the pseudo-RGB
    /// frame feed the network's three inputs, e.g. `[2, 2, 2]` for a thermal-only detector (TOD).
    pub input_channels: Option<[usize; 3]>,
    /// `radar_resize` (a utm extension, UTM only) as stored: how the letterbox resized the radar
    /// channel in training, `bilinear` (docs/model.md, the default) or `nearest_depth`; the
    /// letterbox reads the value ([`crate::pre::RadarResize::from_name`]).
    pub radar_resize: Option<String>,
    /// `max_range` (a utm extension, UTM only): the depth in metres the radar channel was trained
    /// to read as 1.0, the training calibration's `max_range`. A calibration with another scale
    /// hands the network depths it never saw; the detector warns of it.
    pub max_range: Option<f64>,
}

fn bad(key: &str, reason: impl Into<String>) -> UtmError {
    UtmError::Metadata { key: key.to_string(), reason: reason.into() }
}

fn json(meta: &HashMap<String, String>, key: &str) -> Result<Option<Value>> {
    match meta.get(key) {
        None => Ok(None),
        Some(s) => serde_json::from_str(s).map(Some).map_err(|e| bad(key, format!("not valid JSON: {e}"))),
    }
}

impl Metadata {
    /// Parse the metadata strings; `config` is required, the rest optional.
    pub fn parse(meta: &HashMap<String, String>) -> Result<Self> {
        let config = json(meta, "config")?.ok_or_else(|| bad("config", "missing (the model yaml as JSON)"))?;
        let config = ModelConfig::from_json(&config)?;
        let stride = match json(meta, "stride")? {
            None => None,
            Some(v) => Some(serde_json::from_value::<Vec<f32>>(v).map_err(|e| bad("stride", format!("a list of numbers: {e}")))?),
        };
        let names = match json(meta, "names")? {
            None => None,
            Some(Value::Object(map)) => Some(names_from_map(map)?),
            Some(v) => Some(serde_json::from_value(v).map_err(|e| bad("names", format!("a list of strings: {e}")))?),
        };
        let utm = match meta.get("fusion_method") {
            None => None,
            Some(f) => Some(UtmMeta::parse(f, meta)?),
        };
        let imgsz = match meta.get("imgsz") {
            None => None,
            Some(v) => match v.trim().parse::<u32>() {
                Ok(n) if (32..=8192).contains(&n) => Some(n),
                _ => return Err(bad("imgsz", format!("`{v}` is not a size in pixels between 32 and 8192"))),
            },
        };
        let input_channels = match json(meta, "input_channels")? {
            None => None,
            Some(v) => match serde_json::from_value::<[usize; 3]>(v) {
                Ok(c) if c.iter().all(|&i| i < 3) => Some(c),
                _ => return Err(bad("input_channels", "must be a list of three channel indices, each 0, 1 or 2")),
            },
        };
        if input_channels.is_some() && utm.is_some() {
            return Err(bad("input_channels", "applies to plain detectors only; UTM reads channels 0 and 2 itself"));
        }
        let radar_resize = meta.get("radar_resize").cloned();
        if radar_resize.as_deref().is_some_and(|r| r != "bilinear") && utm.is_none() {
            return Err(bad("radar_resize", "applies to UTM checkpoints only (those with fusion_method)"));
        }
        let max_range = match meta.get("max_range") {
            None => None,
            Some(v) => match v.trim().parse::<f64>() {
                Ok(m) if m > 0.0 && m.is_finite() => Some(m),
                _ => return Err(bad("max_range", format!("`{v}` is not a positive number of metres"))),
            },
        };
        if max_range.is_some() && utm.is_none() {
            return Err(bad("max_range", "applies to UTM checkpoints only (those with fusion_method)"));
        }
        if meta.contains_key("fused_scale") && utm.is_none() {
            return Err(bad("fused_scale", "applies to UTM checkpoints only (those with fusion_method)"));
        }
        if utm.as_ref().is_some_and(|u| u.fused_scale == FusedScale::InputArea) && imgsz.is_none() {
            return Err(bad("fused_scale", "`input_area` scales F to the training size, and the checkpoint has no `imgsz`"));
        }
        Ok(Metadata { config, stride, names, utm, imgsz, input_channels, radar_resize, max_range })
    }
}

/// YOLOv5 also writes names as `{"0": "person", ...}`.
fn names_from_map(map: serde_json::Map<String, Value>) -> Result<Vec<String>> {
    let mut pairs = Vec::new();
    for (k, v) in map {
        let i: usize = k.parse().map_err(|_| bad("names", format!("key `{k}` is not a class index")))?;
        let s = v.as_str().ok_or_else(|| bad("names", format!("name of class {i} is not a string")))?;
        pairs.push((i, s.to_string()));
    }
    pairs.sort();
    if pairs.iter().enumerate().any(|(j, (i, _))| *i != j) {
        return Err(bad("names", "class indices are not 0..n"));
    }
    Ok(pairs.into_iter().map(|(_, s)| s).collect())
}

impl UtmMeta {
    fn parse(fusion: &str, meta: &HashMap<String, String>) -> Result<Self> {
        let rate = match meta.get("dropout_rate") {
            None => 0.2,
            Some(s) => s.trim().parse::<f32>().map_err(|_| bad("dropout_rate", format!("`{s}` is not a number")))?,
        };
        if !(0.0..1.0).contains(&rate) {
            return Err(bad("dropout_rate", format!("{rate} is outside [0, 1)")));
        }
        let layers = match json(meta, "dropout_on_layer")? {
            None => vec![3, 4],
            Some(v) => serde_json::from_value(v).map_err(|e| bad("dropout_on_layer", format!("a list of layer indices: {e}")))?,
        };
        let t = match meta.get("dropout_T") {
            None => 5,
            Some(s) => s.trim().parse::<usize>().map_err(|_| bad("dropout_T", format!("`{s}` is not a count")))?,
        };
        if t == 0 {
            return Err(bad("dropout_T", "must be at least 1"));
        }
        let fused_scale = match meta.get("fused_scale").map(String::as_str) {
            None | Some("none") => FusedScale::None,
            Some("input_area") => FusedScale::InputArea,
            Some(v) => return Err(bad("fused_scale", format!("`{v}` is not none or input_area"))),
        };
        Ok(UtmMeta { fusion_method: fusion.to_string(), dropout_rate: rate, dropout_on_layer: layers, dropout_t: t, fused_scale })
    }
}

fn cfg_err(msg: impl Into<String>) -> UtmError {
    UtmError::config(None, msg.into())
}

impl ModelConfig {
    /// The config from the yaml's JSON form.
    pub fn from_json(v: &Value) -> Result<Self> {
        let num = |key: &str| v.get(key).and_then(Value::as_f64);
        let nc = num("nc").ok_or_else(|| cfg_err("`nc` missing or not a number"))?;
        if nc < 1.0 || nc.fract() != 0.0 {
            return Err(cfg_err(format!("`nc` = {nc} is not a positive class count")));
        }
        let depth_multiple = num("depth_multiple").unwrap_or(1.0);
        let width_multiple = num("width_multiple").unwrap_or(1.0);
        if !(depth_multiple > 0.0 && width_multiple > 0.0) {
            return Err(cfg_err("depth_multiple and width_multiple must be positive"));
        }
        let ch = num("ch").unwrap_or(3.0) as usize;
        let mut layers = Vec::new();
        for part in ["backbone", "head"] {
            let rows = v.get(part).and_then(Value::as_array).ok_or_else(|| cfg_err(format!("`{part}` missing")))?;
            for row in rows {
                layers.push(LayerSpec::from_json(layers.len(), row)?);
            }
        }
        let anchors = v.get("anchors").cloned().unwrap_or(Value::Null);
        Ok(ModelConfig { nc: nc as usize, depth_multiple, width_multiple, ch, anchors, layers })
    }

    /// Anchors per level for the Detect layer `i` with `nl` inputs.
    pub fn anchors_per_level(&self, i: usize, nl: usize) -> Result<usize> {
        let na = match &self.anchors {
            Value::Number(n) => n.as_u64().map(|n| n as usize),
            Value::Array(rows) if rows.len() == nl => {
                let lens: Vec<usize> = rows.iter().map(|r| r.as_array().map_or(0, Vec::len)).collect();
                (lens.iter().all(|l| *l == lens[0] && l % 2 == 0)).then(|| lens[0] / 2)
            }
            _ => None,
        };
        na.filter(|n| *n > 0).ok_or_else(|| cfg_err(format!("layer {i}: `anchors` must be a count or {nl} rows of w, h pairs")))
    }
}

impl LayerSpec {
    fn from_json(i: usize, row: &Value) -> Result<Self> {
        let err = |what: &str| cfg_err(format!("layer {i}: {what} in {row}"));
        let cols = row.as_array().filter(|a| a.len() == 4).ok_or_else(|| err("expected [from, number, module, args]"))?;
        let from = match &cols[0] {
            Value::Array(a) => a.iter().map(Value::as_i64).collect::<Option<Vec<_>>>(),
            other => other.as_i64().map(|f| vec![f]),
        }
        .ok_or_else(|| err("`from` is not an index or a list of indices"))?;
        let number = cols[1].as_i64().filter(|n| *n >= 1).ok_or_else(|| err("`number` is not a positive integer"))?;
        let module = cols[2].as_str().ok_or_else(|| err("module name is not a string"))?.to_string();
        let args = cols[3].as_array().ok_or_else(|| err("`args` is not a list"))?.clone();
        Ok(LayerSpec { from, number, module, args })
    }
}
