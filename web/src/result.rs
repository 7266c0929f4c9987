//! What `detect` resolves to, as plain JavaScript objects:
//!
//! ```text
//! { detections: [{x1, y1, x2, y2, score, class_id, name}],   // frame pixels, best first
//!   maps: { thermal_variance: {width, height, channels, data, min, max}, radar_variance, ... } | null,
//!   input: {width, height} }                                   // the letterboxed network input
//! ```
//!
//! A map's `data` is a Float32Array of `width * height`: the mean over its channels of each
//! position of layer 4 (the heatmap a page draws); `min` / `max` give its colour bar's ends.

use js_sys::{Array, Float32Array, Object, Reflect};
use utm::{Detections, MapKind};
use wasm_bindgen::prelude::*;

fn set(obj: &Object, key: &str, v: impl Into<JsValue>) {
    // Setting a property of a fresh plain object cannot fail.
    let _ = Reflect::set(obj, &key.into(), &v.into());
}

fn detection(d: &utm::Detection) -> Object {
    let o = Object::new();
    for (k, v) in [("x1", d.x1), ("y1", d.y1), ("x2", d.x2), ("y2", d.y2), ("score", d.score)] {
        set(&o, k, f64::from(v));
    }
    set(&o, "class_id", d.class_id as f64);
    set(&o, "name", d.name.as_str());
    o
}

/// A (1, C, h, w) map as its per-position channel mean.
fn map(t: &utm::Tensor) -> Object {
    let s = t.shape();
    let (c, h, w) = (s[1], s[2], s[3]);
    let plane = h * w;
    let mut mean = vec![0f32; plane];
    for ch in t.data().chunks_exact(plane) {
        for (m, v) in mean.iter_mut().zip(ch) {
            *m += v / c as f32;
        }
    }
    let (lo, hi) = mean.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
    let o = Object::new();
    set(&o, "width", w as f64);
    set(&o, "height", h as f64);
    set(&o, "channels", c as f64);
    set(&o, "min", f64::from(lo));
    set(&o, "max", f64::from(hi));
    set(&o, "data", Float32Array::from(mean.as_slice()));
    o
}

/// The result object of one frame.
pub fn to_js(out: &Detections) -> Object {
    let o = Object::new();
    let dets: Array = out.detections.iter().map(detection).collect();
    set(&o, "detections", dets);
    let maps: JsValue = match &out.uncertainty {
        Some(u) => {
            let m = Object::new();
            for kind in MapKind::ALL {
                set(&m, kind.name(), map(u.map(kind)));
            }
            m.into()
        }
        None => JsValue::NULL,
    };
    set(&o, "maps", maps);
    let input = Object::new();
    set(&input, "width", out.input.shape()[3] as f64);
    set(&input, "height", out.input.shape()[2] as f64);
    set(&o, "input", input);
    o
}
