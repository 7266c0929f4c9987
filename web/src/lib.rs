//! utm in a browser: the library compiled to `wasm32-unknown-unknown`, its WGSL kernels on the
//! page's WebGPU device, the CPU reference where there is none. JavaScript sees two classes:
//!
//! ```js
//! import init, { Detector, Frame } from "./pkg/utm_web.js";
//! await init();
//! const det = await Detector.create();               // the shipped checkpoint, on the GPU if any
//! const frame = Frame.fromThermal(bytes, "frame.png"); // or fromPicture / fromImageData / fromThermal16
//! const out = await det.detect(frame, { conf: 0.25, iou: 0.45, mc: true, samples: 5 });
//! out.detections[0].score; out.maps.thermal_variance.data; // a Float32Array of width * height
//! ```
//!
//! Every failure (a damaged file, a bad setting, a GPU error) is an exception carrying utm's own
//! message; nothing here panics on user input.

mod frame;
mod options;
mod result;

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::prelude::*;

pub use frame::Frame;

/// A JavaScript exception with utm's message.
fn js_err(e: utm::UtmError) -> JsError {
    JsError::new(&e.to_string())
}

/// A model bound to the page's GPU (or the CPU reference).
#[wasm_bindgen]
pub struct Detector {
    /// Shared with the promise of a running frame; a second frame while one runs is refused.
    inner: Rc<RefCell<utm::Detector>>,
    notice: Option<String>,
}

#[wasm_bindgen]
impl Detector {
    /// `await Detector.create(weights?, device?)`: a safetensors or `.pt` checkpoint's bytes (the
    /// shipped UTM when absent) on `device`: `"gpu"` (WebGPU), `"reference"` (the CPU reference)
    /// or `"auto"` (the default: the GPU where the browser offers one, else the reference, with
    /// the reason in `notice`).
    pub async fn create(weights: Option<Vec<u8>>, device: Option<String>) -> Result<Detector, JsError> {
        install_panic_hook();
        let bytes = weights.as_deref();
        let open = |d| utm::Detector::from_bytes_async(bytes, d);
        let (det, notice) = match device.as_deref().unwrap_or("auto") {
            "gpu" => (open(utm::Device::Gpu).await.map_err(js_err)?, None),
            "reference" | "cpu" => (open(utm::Device::Reference).await.map_err(js_err)?, None),
            "auto" => match open(utm::Device::Gpu).await {
                Ok(d) => (d, None),
                Err(utm::UtmError::Backend(e) | utm::UtmError::Gpu(e)) => {
                    let d = open(utm::Device::Reference).await.map_err(js_err)?;
                    (d, Some(format!("{e}; running on the CPU reference (no WebGPU)")))
                }
                Err(e) => return Err(js_err(e)),
            },
            other => return Err(JsError::new(&format!("device `{other}` is not gpu, reference or auto"))),
        };
        Ok(Detector { inner: Rc::new(RefCell::new(det)), notice })
    }

    /// The backend's name: the WebGPU adapter (name, backend, device type) or the CPU reference.
    #[wasm_bindgen(getter)]
    pub fn backend(&self) -> String {
        self.inner.borrow().backend_name()
    }

    /// Why the detector is not on the device asked for, if it is not.
    #[wasm_bindgen(getter)]
    pub fn notice(&self) -> Option<String> {
        self.notice.clone()
    }

    /// Whether the detector runs on a GPU.
    #[wasm_bindgen(getter, js_name = onGpu)]
    pub fn on_gpu(&self) -> bool {
        self.inner.borrow().gpu().is_some()
    }

    /// Whether the GPU can store f16 (`{precision: "f16"}`; the adapter has `shader-f16`).
    #[wasm_bindgen(getter, js_name = hasF16)]
    pub fn has_f16(&self) -> bool {
        self.inner.borrow().gpu().is_some_and(|g| g.has_f16())
    }

    /// Whether the model is a UTM (it has uncertainty maps); a plain YOLOv5 has none.
    #[wasm_bindgen(getter, js_name = isUtm)]
    pub fn is_utm(&self) -> bool {
        self.inner.borrow().is_utm()
    }

    /// The checkpoint's training size (the default `size`).
    #[wasm_bindgen(getter, js_name = defaultSize)]
    pub fn default_size(&self) -> u32 {
        self.inner.borrow().default_size()
    }

    /// The depth in metres a UTM checkpoint's radar channel was trained to read as 1.0 (its
    /// `max_range`); undefined where the checkpoint declares none.
    #[wasm_bindgen(getter, js_name = maxRange)]
    pub fn max_range(&self) -> Option<f64> {
        self.inner.borrow().max_range()
    }

    /// What the page should say about a radar cloud given with the calibration JSON `calib`, in
    /// the words of every front end: a thermal-only checkpoint ignores it, or the calibration's
    /// `max_range` is not the scale this checkpoint learnt; undefined when neither. A calibration
    /// that is not one throws.
    #[wasm_bindgen(js_name = radarWarning)]
    pub fn radar_warning(&self, calib: &str) -> Result<Option<String>, JsError> {
        let calib = utm::pre::Calibration::from_json(calib, "calibration").map_err(js_err)?;
        let det = self.inner.borrow();
        Ok(det.radar_warning("the radar cloud").or_else(|| det.depth_warning(&calib)))
    }

    /// `await det.detect(frame, options?)`: `{detections, maps, input}` (see `options.rs` for
    /// the settings, `result.rs` for what comes back).
    // The detector stays borrowed across the frame's await on purpose: a second `detect` before
    // the first resolves finds it borrowed and is refused (`try_borrow_mut`), never interleaved.
    #[allow(clippy::await_holding_refcell_ref)]
    pub fn detect(&self, frame: &Frame, options: JsValue) -> js_sys::Promise {
        let inner = self.inner.clone();
        let frame = frame.inner.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            let params = options::params(&options).map_err(JsValue::from)?;
            let mut det = inner.try_borrow_mut().map_err(|_| JsError::new("this detector is already running a frame; await it first"))?;
            let out = det.detect_async(&frame, &params).await.map_err(js_err)?;
            Ok(result::to_js(&out).into())
        })
    }
}

/// Panics (bugs, never user input) reach the console with their message instead of
/// "unreachable executed".
fn install_panic_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        std::panic::set_hook(Box::new(|info| web_sys::console::error_1(&format!("utm panicked: {info}").into())));
    });
}
