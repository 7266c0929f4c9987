//! What YOLOv5 and UTM training put in a `.pt` file, turned into a safetensors checkpoint.
//!
//! A training run saves `{'epoch', 'best_fitness', 'model', 'ema', 'updates', 'optimizer', 'opt',
//! ...}` where `model` and `ema` are the model *object* (a `torch.nn.Module` tree, half precision);
//! the weights are read from `ema` when present and not None, else from `model`, as YOLOv5's own
//! loader does. A module's `state_dict` is its `_parameters` and persistent `_buffers`, then its
//! `_modules`' under `NAME.`. The metadata comes from the model's attributes (`yaml`, `stride`,
//! `names`, and for UTM `fusion_method`, `dropout_T`) and the training options `opt`
//! (`dropout_rate`, `dropout_on_layer`).

use std::collections::HashMap;
use std::fmt::Write;

use serde_json::Value as Json;

use super::archive::{as_tensor, Archive};
use super::pickle::Value;
use super::TorchError;
use crate::checkpoint::RawTensor;

/// Where the weights came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The exponential moving average of the weights (`'ema'`), what YOLOv5 evaluates and ships.
    Ema,
    /// `'model'` (the file has no EMA).
    Model,
    /// A bare `state_dict`.
    StateDict,
}

impl Source {
    /// The source's name: `ema`, `model` or `state_dict`.
    pub fn name(self) -> &'static str {
        match self {
            Source::Ema => "ema",
            Source::Model => "model",
            Source::StateDict => "state_dict",
        }
    }
}

/// A `.pt` file read as a checkpoint.
#[derive(Debug)]
pub struct Imported {
    /// The `state_dict`, in its stored dtypes and module order.
    pub tensors: Vec<RawTensor>,
    /// The safetensors `__metadata__` (docs/model.md section 1).
    pub metadata: HashMap<String, String>,
    /// Which entry of the file the weights were read from.
    pub source: Source,
    /// The model object's class, e.g. `models.yolo.DetectionModel` (None for a bare state_dict).
    pub class: Option<String>,
    /// The training epoch the file was saved at (`-1` in a stripped, finished run's file).
    pub epoch: Option<i64>,
}

/// Deepest module nesting followed (a real model is under 10; a cyclic pickle would not end).
const MAX_DEPTH: usize = 64;

/// The checkpoint held by the unpickled `top`.
pub fn import(archive: &Archive, top: &Value, config: Option<&Json>) -> Result<Imported, TorchError> {
    if let Some(tensors) = state_dict_entries(top) {
        return from_state_dict(archive, tensors, config);
    }
    let Value::Dict(_) = top else { return Err(TorchError::NoModel(format!("the file holds {}", top.kind()))) };
    let (model, source) = match (top.get("ema"), top.get("model")) {
        (Some(m @ Value::Object(_)), _) => (m, Source::Ema),
        (_, Some(m @ Value::Object(_))) => (m, Source::Model),
        (_, Some(sd)) if state_dict_entries(&sd).is_some() => {
            return from_state_dict(archive, state_dict_entries(&sd).unwrap_or_default(), config);
        }
        _ => return Err(TorchError::NoModel(format!("a dict with keys {} and no 'model' object", keys_of(top)))),
    };
    let mut named = Vec::new();
    walk_module(&model, "", 0, &mut named)?;
    let tensors = named.iter().map(|(name, t)| archive.tensor(name, t)).collect::<Result<Vec<_>, _>>()?;
    let mut metadata = model_metadata(archive, &model, config)?;
    if tensors.iter().any(|t| t.name.starts_with("aux_encoder.")) || model.get("fusion_method").is_some() {
        utm_metadata(&model, top.get("opt").as_ref(), &mut metadata)?;
    }
    let class = model.class().map(|c| c.to_string());
    Ok(Imported { tensors, metadata, source, class, epoch: top.get("epoch").and_then(|e| e.as_int()) })
}

/// The `(name, tensor)` entries of a dict holding nothing but tensors, if `v` is one.
fn state_dict_entries(v: &Value) -> Option<Vec<(String, Value)>> {
    let entries = v.str_entries()?;
    let all_tensors = !entries.is_empty() && entries.iter().all(|(_, t)| as_tensor(t).is_some());
    all_tensors.then_some(entries)
}

fn from_state_dict(archive: &Archive, entries: Vec<(String, Value)>, config: Option<&Json>) -> Result<Imported, TorchError> {
    let Some(config) = config else { return Err(TorchError::NeedsConfig(entries.len())) };
    let mut tensors = Vec::with_capacity(entries.len());
    for (name, t) in &entries {
        tensors.push(archive.tensor(name, &as_tensor(t).expect("entries checked to be tensors"))?);
    }
    let metadata = HashMap::from([("config".to_string(), config.to_string())]);
    Ok(Imported { tensors, metadata, source: Source::StateDict, class: None, epoch: None })
}

fn keys_of(v: &Value) -> String {
    let keys: Vec<String> = v.str_entries().unwrap_or_default().into_iter().map(|(k, _)| format!("'{k}'")).collect();
    format!("[{}]", keys.join(", "))
}

fn model_err(what: &str, reason: impl Into<String>) -> TorchError {
    TorchError::Model { what: what.to_string(), reason: reason.into() }
}

/// A module's parameters and persistent buffers, then its children's, as `state_dict` names them.
fn walk_module(module: &Value, prefix: &str, depth: usize, out: &mut Vec<(String, std::rc::Rc<super::archive::TensorRef>)>) -> Result<(), TorchError> {
    let here = if prefix.is_empty() { "model" } else { prefix.trim_end_matches('.') };
    if depth > MAX_DEPTH {
        return Err(model_err(here, format!("modules nested deeper than {MAX_DEPTH}")));
    }
    let Value::Object(_) = module else { return Err(model_err(here, format!("is {}, not a module", module.kind()))) };
    let non_persistent: Vec<String> = match module.get("_non_persistent_buffers_set") {
        Some(Value::Set(s)) => s.borrow().iter().filter_map(|v| v.as_str().map(str::to_string)).collect(),
        _ => Vec::new(),
    };
    for field in ["_parameters", "_buffers"] {
        let Some(entries) = module.get(field) else { continue };
        let entries = entries.str_entries().ok_or_else(|| model_err(here, format!("{field} is not a dict of names")))?;
        for (name, v) in entries {
            if matches!(v, Value::None) || (field == "_buffers" && non_persistent.contains(&name)) {
                continue;
            }
            let t = as_tensor(&v).ok_or_else(|| model_err(&format!("{prefix}{name}"), format!("is {}, not a tensor", v.kind())))?;
            out.push((format!("{prefix}{name}"), t));
        }
    }
    if let Some(children) = module.get("_modules") {
        let children = children.str_entries().ok_or_else(|| model_err(here, "_modules is not a dict of names"))?;
        for (name, child) in children {
            if !matches!(child, Value::None) {
                walk_module(&child, &format!("{prefix}{name}."), depth + 1, out)?;
            }
        }
    }
    Ok(())
}

/// `config`, `stride` and `names` from the model's attributes.
fn model_metadata(archive: &Archive, model: &Value, config: Option<&Json>) -> Result<HashMap<String, String>, TorchError> {
    let mut meta = HashMap::new();
    let yaml = match (config, model.get("yaml")) {
        (Some(c), _) => c.to_string(),
        (None, Some(y @ Value::Dict(_))) => to_json(&y).map_err(|r| model_err("yaml", r))?,
        (None, Some(other)) => return Err(model_err("yaml", format!("is {}, not a dict", other.kind()))),
        (None, None) => return Err(model_err("yaml", "is missing (give the model yaml with --config)")),
    };
    meta.insert("config".into(), yaml);
    if let Some(stride) = model.get("stride") {
        meta.insert("stride".into(), stride_json(archive, &stride)?);
    }
    if let Some(names) = model.get("names") {
        meta.insert("names".into(), names_json(&names)?);
    }
    Ok(meta)
}

/// The strides (a tensor on the model, a list in some exports) as a JSON list, integers as such.
fn stride_json(archive: &Archive, stride: &Value) -> Result<String, TorchError> {
    let values: Vec<f64> = match as_tensor(stride) {
        Some(t) => numbers(&archive.tensor("stride", &t)?).ok_or_else(|| model_err("stride", "is a tensor of an unexpected dtype"))?,
        None => stride
            .items()
            .and_then(|i| i.iter().map(Value::as_float).collect())
            .ok_or_else(|| model_err("stride", format!("is {}, not a tensor or list", stride.kind())))?,
    };
    let items: Vec<String> = values.iter().map(|&v| if v.fract() == 0.0 && v.abs() < 1e15 { format!("{}", v as i64) } else { python_float(v) }).collect();
    Ok(format!("[{}]", items.join(", ")))
}

/// The elements of a small numeric tensor.
fn numbers(t: &RawTensor) -> Option<Vec<f64>> {
    use safetensors::Dtype;
    let b = &t.bytes;
    Some(match t.dtype {
        Dtype::F32 => b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64).collect(),
        Dtype::F64 => b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect(),
        Dtype::F16 => b.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f64()).collect(),
        Dtype::I64 => b.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes")) as f64).collect(),
        Dtype::I32 => b.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64).collect(),
        _ => return None,
    })
}

fn names_json(names: &Value) -> Result<String, TorchError> {
    match names {
        // Later YOLOv5 versions keep names as {index: name}.
        Value::Dict(d) => {
            let mut pairs: Vec<(i64, Value)> = Vec::new();
            for (k, v) in d.borrow().iter() {
                pairs.push((k.as_int().ok_or_else(|| model_err("names", "a dict whose keys are not class indices"))?, v.clone()));
            }
            pairs.sort_by_key(|(k, _)| *k);
            let list = Value::List(std::rc::Rc::new(std::cell::RefCell::new(pairs.into_iter().map(|(_, v)| v).collect())));
            to_json(&list).map_err(|r| model_err("names", r))
        }
        v => to_json(v).map_err(|r| model_err("names", r)),
    }
}

/// `fusion_method`, `dropout_T`, `dropout_rate` and `dropout_on_layer` from the model's attributes
/// and the training options, whichever holds each.
fn utm_metadata(model: &Value, opt: Option<&Value>, meta: &mut HashMap<String, String>) -> Result<(), TorchError> {
    let find = |key: &str| model.get(key).filter(|v| !matches!(v, Value::None)).or_else(|| opt.and_then(|o| o.get(key)).filter(|v| !matches!(v, Value::None)));
    let missing = |key: &str| model_err(key, "is in neither the model object nor the training options 'opt'");
    let fusion = find("fusion_method").ok_or_else(|| missing("fusion_method"))?;
    let fusion = fusion.as_str().ok_or_else(|| model_err("fusion_method", "is not a string"))?;
    meta.insert("fusion_method".into(), fusion.to_string());
    let t = find("dropout_T").ok_or_else(|| missing("dropout_T"))?;
    let t = t.as_int().filter(|t| *t >= 1).ok_or_else(|| model_err("dropout_T", format!("is {}, not a count", t.kind())))?;
    meta.insert("dropout_T".into(), t.to_string());
    let p = find("dropout_rate").ok_or_else(|| missing("dropout_rate"))?;
    let p = p.as_float().ok_or_else(|| model_err("dropout_rate", format!("is {}, not a number", p.kind())))?;
    meta.insert("dropout_rate".into(), python_float(p));
    let layers = find("dropout_on_layer").ok_or_else(|| missing("dropout_on_layer"))?;
    meta.insert("dropout_on_layer".into(), layer_list(&layers)?);
    Ok(())
}

/// `dropout_on_layer` as a JSON list: training keeps a list, the command line gives `"3,4"`.
fn layer_list(v: &Value) -> Result<String, TorchError> {
    let bad = |why: &str| model_err("dropout_on_layer", why.to_string());
    let layers: Vec<i64> = match v {
        Value::Str(s) => s
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| s.parse().map_err(|_| bad("a string that is not a list of layer numbers")))
            .collect::<Result<_, _>>()?,
        Value::Int(i) => vec![*i],
        other => other
            .items()
            .ok_or_else(|| bad("is neither a list nor a string"))?
            .iter()
            .map(|i| i.as_int().ok_or_else(|| bad("holds something that is not a layer number")))
            .collect::<Result<_, _>>()?,
    };
    let items: Vec<String> = layers.iter().map(i64::to_string).collect();
    Ok(format!("[{}]", items.join(", ")))
}

/// A float as Python's `repr` writes it (`0.2`, `1.0`).
fn python_float(f: f64) -> String {
    if f.is_finite() && f.fract() == 0.0 && f.abs() < 1e16 {
        format!("{f:.1}")
    } else {
        format!("{f}")
    }
}

/// A pickled value as JSON text, in Python's `json.dumps` layout (`", "`, `": "`), keys in order.
pub fn to_json(v: &Value) -> Result<String, String> {
    let mut out = String::new();
    write_json(v, &mut out, 0)?;
    Ok(out)
}

fn write_json(v: &Value, out: &mut String, depth: usize) -> Result<(), String> {
    if depth > MAX_DEPTH {
        return Err("nested too deeply".into());
    }
    match v {
        Value::None => out.push_str("null"),
        Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Int(i) => {
            let _ = write!(out, "{i}");
        }
        Value::Float(f) if f.is_finite() => out.push_str(&python_float(*f)),
        Value::Str(s) => out.push_str(&Json::String(s.to_string()).to_string()),
        Value::Tuple(_) | Value::List(_) => {
            out.push('[');
            for (i, item) in v.items().unwrap_or_default().iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                write_json(item, out, depth + 1)?;
            }
            out.push(']');
        }
        Value::Dict(d) => {
            out.push('{');
            for (i, (k, item)) in d.borrow().iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                let key = match k {
                    Value::Str(s) => s.to_string(),
                    Value::Int(n) => n.to_string(),
                    other => return Err(format!("a dict key that is {}", other.kind())),
                };
                out.push_str(&Json::String(key).to_string());
                out.push_str(": ");
                write_json(item, out, depth + 1)?;
            }
            out.push('}');
        }
        other => return Err(format!("holds {}, which JSON cannot carry", other.kind())),
    }
    Ok(())
}
