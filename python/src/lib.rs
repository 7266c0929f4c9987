//! The Python extension module `utm._utm` (re-exported by the `utm` package): `Detector`,
//! `Detections`, `Detection` and the `UtmError` exception over the utm library, with NumPy arrays
//! in (frames, point clouds) and out (UTM's maps). The GIL is released while a frame runs.

// The detection methods take the keyword arguments the stubs promise.
#![allow(clippy::too_many_arguments)]

use std::ffi::CString;
use std::path::PathBuf;
use std::sync::Mutex;

use image::{GrayImage, ImageBuffer, RgbImage};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyException, PyTypeError, PyUserWarning, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use utm::pre::{Calibration, ThermalInput};
use utm::{DetectParams, Frame, MapKind, Mc, NmsParams, Tensor};

pyo3::create_exception!(utm, UtmError, PyException, "An error of the utm library; its message names what is wrong.");

fn utm_err(e: utm::UtmError) -> PyErr {
    UtmError::new_err(e.to_string())
}

/// One detection in the input image's pixels.
#[pyclass(module = "utm", frozen, get_all)]
#[derive(Clone)]
struct Detection {
    x1: f32,
    y1: f32,
    x2: f32,
    y2: f32,
    score: f32,
    class_id: usize,
    name: String,
}

#[pymethods]
impl Detection {
    fn __repr__(&self) -> String {
        format!("Detection({} {:.3} [{:.1}, {:.1}, {:.1}, {:.1}])", self.name, self.score, self.x1, self.y1, self.x2, self.y2)
    }
}

/// What one detection call found: the detections (highest score first; the object iterates,
/// indexes and measures as their list) and, for UTM, the maps as (C, h, w) float32 arrays.
#[pyclass(module = "utm", frozen)]
struct Detections {
    detections: Py<PyList>,
    /// In [`MapKind::ALL`]'s order.
    maps: Option<[Py<PyAny>; 5]>,
}

impl Detections {
    fn map(&self, py: Python<'_>, kind: MapKind) -> Option<Py<PyAny>> {
        self.maps.as_ref().map(|m| m[kind.index()].clone_ref(py))
    }
}

#[pymethods]
impl Detections {
    #[getter]
    fn detections(&self, py: Python<'_>) -> Py<PyList> {
        self.detections.clone_ref(py)
    }
    /// The thermal branch's unbiased variance over the MC passes (zeros with MC dropout off).
    #[getter]
    fn thermal_variance(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        self.map(py, MapKind::ThermalVariance)
    }
    /// The radar branch's unbiased variance over the MC passes (zeros with MC dropout off).
    #[getter]
    fn radar_variance(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        self.map(py, MapKind::RadarVariance)
    }
    #[getter]
    fn thermal_mean(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        self.map(py, MapKind::ThermalMean)
    }
    #[getter]
    fn radar_mean(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        self.map(py, MapKind::RadarMean)
    }
    #[getter]
    fn fused(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        self.map(py, MapKind::Fused)
    }
    fn __len__(&self, py: Python<'_>) -> usize {
        self.detections.bind(py).len()
    }
    fn __iter__(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(self.detections.bind(py).try_iter()?.into_any().unbind())
    }
    fn __getitem__(&self, py: Python<'_>, index: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        Ok(self.detections.bind(py).as_any().get_item(index)?.unbind())
    }
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!("Detections({})", self.detections.bind(py).repr()?))
    }
}

/// A (1, C, h, w) map as a (C, h, w) float32 array.
fn map_array(py: Python<'_>, t: &Tensor) -> PyResult<Py<PyAny>> {
    let s = t.shape();
    Ok(PyArray1::from_vec(py, t.data().to_vec()).reshape([s[1], s[2], s[3]])?.into_any().unbind())
}

/// A picture: a path (str or os.PathLike) or an (H, W, 3) uint8 array.
fn picture(image: &Bound<'_, PyAny>) -> PyResult<Frame> {
    if let Ok(arr) = image.extract::<PyReadonlyArray3<'_, u8>>() {
        let &[h, w, c] = arr.shape() else { unreachable!("a 3-d array") };
        if c != 3 || h == 0 || w == 0 {
            return Err(PyValueError::new_err(format!("an image array must be (H, W, 3) uint8, got shape {:?}", arr.shape())));
        }
        let data = values(&arr);
        let img = RgbImage::from_raw(w as u32, h as u32, data).ok_or_else(|| PyValueError::new_err("image array size"))?;
        return Ok(Frame::Picture(img));
    }
    if let Ok(path) = image.extract::<PathBuf>() {
        return Frame::from_path(&path).map_err(utm_err);
    }
    Err(PyTypeError::new_err(format!("image must be a path or an (H, W, 3) uint8 array, not {}", describe(image))))
}

/// A thermal frame argument: a path, an (H, W) uint8 or uint16 array, or (with `colour`) an
/// (H, W, 3) uint8 array in a false-colour palette.
fn thermal_input(x: &Bound<'_, PyAny>, colour: bool) -> PyResult<ThermalInput> {
    if colour && x.extract::<PyReadonlyArray3<'_, u8>>().is_ok() {
        let Frame::Picture(rgb) = picture(x)? else { unreachable!("an array is a picture") };
        return Ok(ThermalInput::Colour(rgb));
    }
    if colour && let Ok(path) = x.extract::<PathBuf>() {
        return Ok(ThermalInput::Path(path));
    }
    thermal(x)
}

/// An array's values in logical (C) order: one copy when contiguous, element by element otherwise.
fn values<T: numpy::Element + Copy, D: numpy::ndarray::Dimension>(arr: &numpy::PyReadonlyArray<'_, T, D>) -> Vec<T> {
    arr.as_slice().map_or_else(|_| arr.as_array().iter().copied().collect(), <[T]>::to_vec)
}

/// `type` (and dtype and shape for arrays) of a rejected argument.
fn describe(x: &Bound<'_, PyAny>) -> String {
    let ty = x.get_type().name().map_or_else(|_| "?".to_string(), |n| n.to_string());
    match (x.getattr("dtype"), x.getattr("shape")) {
        (Ok(d), Ok(s)) => format!("{ty} of dtype {d} and shape {s}"),
        _ => ty,
    }
}

fn plane<T: numpy::Element + Copy>(arr: &PyReadonlyArray2<'_, T>) -> PyResult<(u32, u32, Vec<T>)> {
    let &[h, w] = arr.shape() else { unreachable!("a 2-d array") };
    if h == 0 || w == 0 {
        return Err(PyValueError::new_err("the thermal frame is empty"));
    }
    Ok((w as u32, h as u32, values(arr)))
}

/// An (H, W) uint8 grey or uint16 counts array.
fn thermal(x: &Bound<'_, PyAny>) -> PyResult<ThermalInput> {
    if let Ok(a) = x.extract::<PyReadonlyArray2<'_, u8>>() {
        let (w, h, d) = plane(&a)?;
        return Ok(ThermalInput::Grey(GrayImage::from_raw(w, h, d).expect("w * h values")));
    }
    if let Ok(a) = x.extract::<PyReadonlyArray2<'_, u16>>() {
        let (w, h, d) = plane(&a)?;
        return Ok(ThermalInput::Counts(ImageBuffer::from_raw(w, h, d).expect("w * h values")));
    }
    Err(PyTypeError::new_err(format!("thermal must be an (H, W) uint8 or uint16 array, not {}", describe(x))))
}

/// Radar points: an (N, 3) float array of x, y, z in metres (None: an empty radar channel).
fn points(x: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<[f32; 3]>> {
    let Some(x) = x.filter(|x| !x.is_none()) else { return Ok(Vec::new()) };
    if let Ok(a) = x.extract::<PyReadonlyArray2<'_, f32>>() {
        return xyz_rows(&a, |v| v);
    }
    if let Ok(a) = x.extract::<PyReadonlyArray2<'_, f64>>() {
        return xyz_rows(&a, |v| v as f32);
    }
    Err(PyTypeError::new_err(format!("points must be an (N, 3) float32 or float64 array, not {}", describe(x))))
}

/// The rows of an (N, 3) array as points, converted by `f`.
fn xyz_rows<T: numpy::Element + Copy>(a: &PyReadonlyArray2<'_, T>, f: impl Fn(T) -> f32) -> PyResult<Vec<[f32; 3]>> {
    if a.shape()[1] != 3 {
        return Err(PyValueError::new_err(format!("points must be (N, 3), got shape {:?}", a.shape())));
    }
    Ok(a.as_array().rows().into_iter().map(|r| [f(r[0]), f(r[1]), f(r[2])]).collect())
}

/// A calibration: a dict of the calibration JSON's fields, or a path to the JSON file.
fn calibration(x: &Bound<'_, PyAny>) -> PyResult<Calibration> {
    if let Ok(d) = x.cast::<PyDict>() {
        let text: String = x.py().import("json")?.call_method1("dumps", (d,))?.extract()?;
        return Calibration::from_json(&text, "calib").map_err(utm_err);
    }
    if let Ok(path) = x.extract::<PathBuf>() {
        return Calibration::from_file(&path).map_err(utm_err);
    }
    Err(PyTypeError::new_err(format!("calib must be a dict or a path to a calibration JSON, not {}", describe(x))))
}

/// A loaded checkpoint bound to a device. Calls from several threads take turns (a frame runs
/// with the GIL released, so other Python threads go on meanwhile).
#[pyclass(module = "utm", frozen)]
struct Detector {
    /// Locked only with the GIL released, so a thread waiting for it never blocks the one inside.
    inner: Mutex<utm::Detector>,
    is_utm: bool,
    backend: String,
    names: Vec<String>,
    default_size: u32,
    notice: Option<String>,
    /// The library's warning for radar points given to a thermal-only checkpoint.
    radar_unused: Option<CString>,
    /// The depth scale the checkpoint's radar channel was trained at (`max_range` metadata).
    max_range: Option<f64>,
}

fn lock(m: &Mutex<utm::Detector>) -> std::sync::MutexGuard<'_, utm::Detector> {
    // A panic inside a detection leaves the detector usable: its state is rebuilt per frame.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

// The signatures' defaults are written as literals so that Python shows them (and the stubs
// repeat them); they are YOLOv5's, the library's `NmsParams::DETECT`.
const _: () = assert!(NmsParams::DETECT.conf == 0.25 && NmsParams::DETECT.iou == 0.45 && NmsParams::DETECT.max_det == 300);

/// The keyword arguments of a detection call, as the library's settings.
fn params(conf: f32, iou: f32, max_det: usize, size: Option<u32>, mc: bool, samples: Option<usize>, seed: u32, precision: &str) -> PyResult<DetectParams> {
    if !mc && samples.is_some() {
        return Err(PyValueError::new_err("samples needs mc=True"));
    }
    let mc = Mc::from_flags(mc, samples, seed).map_err(utm_err)?;
    let precision = precision.parse().map_err(utm_err)?;
    Ok(DetectParams { nms: NmsParams { conf, iou, max_det }, size, mc, precision, ..DetectParams::default() })
}

impl Detector {
    fn run(&self, py: Python<'_>, frame: Frame, params: DetectParams) -> PyResult<Detections> {
        let found = py.detach(|| lock(&self.inner).detect(&frame, &params)).map_err(utm_err)?;
        let dets =
            found.detections.iter().map(|d| Detection { x1: d.x1, y1: d.y1, x2: d.x2, y2: d.y2, score: d.score, class_id: d.class_id, name: d.name.clone() });
        let list = PyList::new(py, dets.map(|d| Py::new(py, d)).collect::<PyResult<Vec<_>>>()?)?;
        let maps = match &found.uncertainty {
            Some(u) => Some(
                MapKind::ALL
                    .map(|k| map_array(py, u.map(k)))
                    .into_iter()
                    .collect::<PyResult<Vec<_>>>()?
                    .try_into()
                    .map_err(|_| PyValueError::new_err("five maps"))?,
            ),
            None => None,
        };
        Ok(Detections { detections: list.unbind(), maps })
    }
}

#[pymethods]
impl Detector {
    /// Load `weights` (a safetensors or PyTorch `.pt` checkpoint, told apart by content; None:
    /// the shipped UTM checkpoint) on `device` ("cpu": the fast CPU backend, "reference": the CPU
    /// reference, "gpu", or "auto": a hardware GPU when there is one, else the fast CPU backend),
    /// the CPU backends on `threads` threads (None: `UTM_THREADS`, else every core).
    #[new]
    #[pyo3(signature = (weights = None, device = "auto", threads = None))]
    fn new(py: Python<'_>, weights: Option<PathBuf>, device: &str, threads: Option<usize>) -> PyResult<Self> {
        let device: utm::Device = device.parse().map_err(utm_err)?;
        if threads == Some(0) {
            return Err(PyValueError::new_err("threads must be at least 1"));
        }
        let inner = py.detach(|| {
            let mut det = utm::Detector::open(weights.as_deref(), device)?;
            if let Some(n) = threads {
                det.set_threads(n)?;
            }
            Ok::<_, utm::UtmError>(det)
        });
        let inner = inner.map_err(utm_err)?;
        Ok(Detector {
            is_utm: inner.is_utm(),
            backend: inner.backend_name(),
            names: inner.model().names.clone(),
            default_size: inner.default_size(),
            notice: inner.notice().map(str::to_string),
            radar_unused: inner.radar_warning("the radar points").and_then(|w| CString::new(w).ok()),
            max_range: inner.max_range(),
            inner: Mutex::new(inner),
        })
    }

    /// Detect in a picture: a path (PNG, JPEG, TIFF) or an (H, W, 3) uint8 array; pseudo-RGB
    /// (R radar depth, G = B thermal) for UTM, any photo for plain YOLOv5.
    #[pyo3(signature = (image, *, conf = 0.25, iou = 0.45, max_det = 300, size = None, mc = false, samples = None, seed = 0, precision = "f32"))]
    fn detect(
        &self, py: Python<'_>, image: &Bound<'_, PyAny>, conf: f32, iou: f32, max_det: usize, size: Option<u32>, mc: bool, samples: Option<usize>, seed: u32,
        precision: &str,
    ) -> PyResult<Detections> {
        let opts = params(conf, iou, max_det, size, mc, samples, seed, precision)?;
        let frame = picture(image)?;
        self.run(py, frame, opts)
    }

    /// Detect on raw sensor data with a UTM checkpoint: an (H, W) uint8 or uint16 thermal frame,
    /// an (N, 3) float array of radar points (x, y, z in metres, the radar's frame; None: an
    /// empty radar channel) and the calibration (a dict of its JSON fields or a path to it).
    /// A thermal-only checkpoint (TOD, a plain YOLOv5) given points (not None, not empty) warns
    /// that it ignores them, in the words of the command line, so its detections are not taken
    /// for fused ones; a calibration whose `max_range` is not the checkpoint's warns too.
    #[pyo3(signature = (thermal, points, calib, *, conf = 0.25, iou = 0.45, max_det = 300, size = None, mc = false, samples = None, seed = 0, precision = "f32"))]
    fn detect_sensors(
        &self, py: Python<'_>, thermal: &Bound<'_, PyAny>, points: Option<&Bound<'_, PyAny>>, calib: &Bound<'_, PyAny>, conf: f32, iou: f32, max_det: usize,
        size: Option<u32>, mc: bool, samples: Option<usize>, seed: u32, precision: &str,
    ) -> PyResult<Detections> {
        let opts = params(conf, iou, max_det, size, mc, samples, seed, precision)?;
        let (t, pts, cal) = (self::thermal(thermal)?, self::points(points)?, calibration(calib)?);
        if let Some(w) = self.radar_unused.as_deref().filter(|_| !pts.is_empty()) {
            PyErr::warn(py, &py.get_type::<PyUserWarning>(), w, 1)?;
        }
        if let Some(w) = self.max_range.and_then(|m| cal.depth_scale_warning(m)).and_then(|w| CString::new(w).ok()) {
            PyErr::warn(py, &py.get_type::<PyUserWarning>(), &w, 1)?;
        }
        let frame = Frame::from_thermal_input(&t, Some((&pts, &cal)), utm::Palette::Auto).map_err(utm_err)?;
        self.run(py, frame, opts)
    }

    /// Detect on a thermal frame alone, with an empty radar channel (what UTM sees when the radar
    /// returns nothing): a path, an (H, W) uint8 or uint16 array, or an (H, W, 3) uint8 picture in
    /// a false-colour palette (`palette`: auto, white-hot, black-hot, spectra or iron).
    #[pyo3(signature = (thermal, *, palette = "auto", conf = 0.25, iou = 0.45, max_det = 300, size = None, mc = false, samples = None, seed = 0, precision = "f32"))]
    fn detect_thermal(
        &self, py: Python<'_>, thermal: &Bound<'_, PyAny>, palette: &str, conf: f32, iou: f32, max_det: usize, size: Option<u32>, mc: bool,
        samples: Option<usize>, seed: u32, precision: &str,
    ) -> PyResult<Detections> {
        let opts = params(conf, iou, max_det, size, mc, samples, seed, precision)?;
        let palette: utm::Palette = palette.parse().map_err(utm_err)?;
        let frame = Frame::from_thermal_input(&thermal_input(thermal, true)?, None, palette).map_err(utm_err)?;
        self.run(py, frame, opts)
    }

    /// Whether the checkpoint is a two-branch UTM model (it has uncertainty maps).
    #[getter]
    fn is_utm(&self) -> bool {
        self.is_utm
    }
    /// The device it runs on (the fast CPU backend and its threads, the CPU reference, or the GPU
    /// adapter).
    #[getter]
    fn backend(&self) -> String {
        self.backend.clone()
    }
    /// The class names, by class id.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.names.clone()
    }
    /// The letterbox size used when `size` is None (the checkpoint's training size, else 640).
    #[getter]
    fn default_size(&self) -> u32 {
        self.default_size
    }
    /// The calibration `max_range` (metres read as a full radar channel) the checkpoint's radar
    /// channel was trained with, or None where it declares none; `detect_sensors` warns when the
    /// calibration says another.
    #[getter]
    fn max_range(&self) -> Option<f64> {
        self.max_range
    }
    /// A note about the device choice (e.g. an "auto" fallback to the CPU), or None.
    #[getter]
    fn notice(&self) -> Option<String> {
        self.notice.clone()
    }
    fn __repr__(&self) -> String {
        format!("Detector({}, {})", if self.is_utm { "UTM" } else { "YOLOv5" }, self.backend)
    }
}

#[pymodule]
fn _utm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Detector>()?;
    m.add_class::<Detections>()?;
    m.add_class::<Detection>()?;
    m.add("UtmError", m.py().get_type::<UtmError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
