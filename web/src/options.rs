//! The settings object of `detect(frame, options)`, read into [`utm::DetectParams`]. Every field
//! is optional:
//!
//! | field | meaning | default |
//! |---|---|---|
//! | `conf` | confidence threshold | 0.25 |
//! | `iou` | NMS IoU | 0.45 |
//! | `maxDet` | boxes kept | 300 |
//! | `size` | letterbox size | the checkpoint's `imgsz` |
//! | `mc` | MC dropout on | false |
//! | `samples` | MC passes (needs `mc`) | the checkpoint's T |
//! | `seed` | dropout mask seed | 0 |
//! | `precision` | `"f32"` or `"f16"` (GPU with shader-f16) | `"f32"` |
//!
//! A field of the wrong type or out of range is an exception naming it.

use utm::gpu::kernels::Precision;
use utm::post::NmsParams;
use utm::{DetectParams, Mc};
use wasm_bindgen::prelude::*;

/// The field `name` of `obj`, when present (not undefined or null).
fn field(obj: &JsValue, name: &str) -> Result<Option<JsValue>, JsError> {
    if obj.is_undefined() || obj.is_null() {
        return Ok(None);
    }
    if !obj.is_object() {
        return Err(JsError::new("detect options must be an object"));
    }
    let v = js_sys::Reflect::get(obj, &name.into()).map_err(|_| JsError::new(&format!("cannot read option `{name}`")))?;
    Ok((!v.is_undefined() && !v.is_null()).then_some(v))
}

fn number(obj: &JsValue, name: &str) -> Result<Option<f64>, JsError> {
    field(obj, name)?.map(|v| v.as_f64().ok_or_else(|| JsError::new(&format!("option `{name}` must be a number")))).transpose()
}

/// A whole number in `0..=max`.
fn count(obj: &JsValue, name: &str, max: f64) -> Result<Option<u64>, JsError> {
    match number(obj, name)? {
        Some(v) if v.fract() == 0.0 && (0.0..=max).contains(&v) => Ok(Some(v as u64)),
        Some(v) => Err(JsError::new(&format!("option `{name}` must be a whole number from 0 to {max}, not {v}"))),
        None => Ok(None),
    }
}

/// The detection settings `options` asks for.
pub fn params(options: &JsValue) -> Result<DetectParams, JsError> {
    let err = |e: utm::UtmError| JsError::new(&e.to_string());
    let mut nms = NmsParams::DETECT;
    if let Some(c) = number(options, "conf")? {
        nms.conf = c as f32;
    }
    if let Some(i) = number(options, "iou")? {
        nms.iou = i as f32;
    }
    if let Some(m) = count(options, "maxDet", 100_000.0)? {
        nms.max_det = m as usize;
    }
    nms.validate().map_err(err)?;
    let mc_on = match field(options, "mc")? {
        Some(v) => v.as_bool().ok_or_else(|| JsError::new("option `mc` must be true or false"))?,
        None => false,
    };
    let samples = count(options, "samples", 1000.0)?.map(|s| s as usize);
    let seed = count(options, "seed", f64::from(u32::MAX))?.unwrap_or(0) as u32;
    let mc = Mc::from_flags(mc_on, samples, seed).map_err(err)?;
    let size = count(options, "size", f64::from(u32::MAX))?.map(|s| s as u32);
    let precision = match field(options, "precision")?.map(|v| v.as_string()) {
        None => Precision::F32,
        Some(Some(p)) if p == "f32" => Precision::F32,
        Some(Some(p)) if p == "f16" => Precision::F16,
        Some(_) => return Err(JsError::new("option `precision` must be \"f32\" or \"f16\"")),
    };
    Ok(DetectParams { nms, size, mc, keep_raw: false, precision })
}
