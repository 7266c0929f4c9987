//! The detector handle of the C ABI: creation from a checkpoint file or the shipped one, the
//! settings C has no default arguments for (MC dropout, letterbox size, max detections,
//! precision), and detection on an image file, an RGB buffer or raw sensor buffers (thermal-only
//! input: `thermal.rs`).

// The detection calls take the arguments the header promises, in its order.
#![allow(clippy::too_many_arguments)]

use std::ffi::{c_char, c_int, CString};

use image::{GrayImage, ImageBuffer, Luma, Pixel};

use super::args;
use super::status::{guard, Failure, UTM_ERR_ARGUMENT, UTM_ERR_CAPACITY, UTM_OK};
use crate::detector::{DetectParams, Detection, Detector, Device, Mc, Uncertainty};
use crate::gpu::kernels::Precision;
use crate::post::NmsParams;
use crate::pre::calib::Calibration;
use crate::pre::{Frame, Palette, ThermalInput};

/// `utm_detector_set_mc`'s sample count that means "the checkpoint's dropout_T".
pub const UTM_SAMPLES_CHECKPOINT: u32 = u32::MAX;

/// A loaded model bound to a device, with its detection settings and the last frame's maps.
/// Opaque to C.
pub struct UtmDetector {
    det: Detector,
    /// Letterbox size (`None`: the checkpoint's training size).
    size: Option<u32>,
    max_det: usize,
    mc: Mc,
    precision: Precision,
    names: Vec<CString>,
    backend: CString,
    /// The uncertainty maps of the last detection (UTM checkpoints only).
    pub(super) maps: Option<Uncertainty>,
    /// What the last detection call warned of (`utm_detector_warning`), or None.
    warning: Option<CString>,
}

/// What a sensor call was given besides its frame, which its warnings check against the
/// checkpoint: how many radar points, and the calibration.
struct Sensors {
    points: usize,
    calib: Calibration,
}

/// One detection in the input image's pixels: box corners, score and class index.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UtmDetection {
    /// Left edge, in pixels of the input image (clipped to the image).
    pub x1: f32,
    /// Top edge, in pixels of the input image (clipped to the image).
    pub y1: f32,
    /// Right edge, in pixels of the input image (clipped to the image).
    pub x2: f32,
    /// Bottom edge, in pixels of the input image (clipped to the image).
    pub y2: f32,
    /// Confidence in [0, 1]: the class score times the objectness.
    pub score: f32,
    /// 0-based class index; `utm_detector_class_name` gives its name.
    pub class_id: i32,
}

impl From<&Detection> for UtmDetection {
    fn from(d: &Detection) -> Self {
        UtmDetection { x1: d.x1, y1: d.y1, x2: d.x2, y2: d.y2, score: d.score, class_id: d.class_id as i32 }
    }
}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

impl UtmDetector {
    fn new(det: Detector) -> Self {
        let names = det.model().names.iter().map(|n| c_string(n)).collect();
        let backend = c_string(&det.backend_name());
        UtmDetector { det, size: None, max_det: NmsParams::DETECT.max_det, mc: Mc::Off, precision: Precision::F32, names, backend, maps: None, warning: None }
    }

    pub(super) fn is_utm(&self) -> bool {
        self.det.is_utm()
    }

    fn params(&self, conf: f32, iou: f32) -> DetectParams {
        let nms = NmsParams { conf, iou, max_det: self.max_det };
        DetectParams { nms, size: self.size, mc: self.mc, precision: self.precision, ..DetectParams::default() }
    }

    /// What a detection with these settings on a frame from `sensors` (None: a picture) should
    /// warn of, in the words `utm detect` and Python use: a size a UGF checkpoint was not trained
    /// at, radar points a thermal-only checkpoint ignores, a calibration on another depth scale.
    fn warnings(&self, sensors: Option<&Sensors>) -> Option<CString> {
        let mut said: Vec<String> = self.det.size_warning(self.size).into_iter().collect();
        if let Some(s) = sensors {
            said.extend(self.det.radar_warning("the radar points").filter(|_| s.points > 0));
            said.extend(self.det.depth_warning(&s.calib));
        }
        (!said.is_empty()).then(|| c_string(&said.join("\n")))
    }

    /// Detect on `frame` (made from `sensors`, where given), keep its maps and warnings, copy the
    /// detections out.
    fn run(&mut self, frame: &Frame, sensors: Option<&Sensors>, conf: f32, iou: f32, out: &mut [UtmDetection], count: &mut usize) -> Result<c_int, Failure> {
        let params = self.params(conf, iou);
        self.maps = None;
        let found = self.det.detect(frame, &params)?;
        self.maps = found.uncertainty;
        self.warning = self.warnings(sensors);
        *count = found.detections.len();
        for (o, d) in out.iter_mut().zip(&found.detections) {
            *o = d.into();
        }
        if found.detections.len() > out.len() {
            return Err(Failure::new(UTM_ERR_CAPACITY, format!("{} detections, the buffer holds {}", found.detections.len(), out.len())));
        }
        Ok(UTM_OK)
    }
}

/// Load a detector. `weights_path`: a safetensors or PyTorch `.pt` checkpoint (told apart by
/// content), or NULL for the shipped UTM checkpoint; `device`: "cpu" (the fast CPU backend),
/// "reference" (the CPU reference), "gpu" or "auto" (NULL: "auto", a hardware GPU when there is
/// one, else "cpu"). Returns NULL on failure (see `utm_last_error`). A detector may be used from
/// one thread at a time; different detectors from different threads at once.
///
/// # Safety
/// Both arguments are NULL or NUL-terminated strings.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_new(weights_path: *const c_char, device: *const c_char) -> *mut UtmDetector {
    let mut made = std::ptr::null_mut();
    guard(|| {
        let device: Device = unsafe { args::optional_text(device, "device") }?.unwrap_or("auto").parse()?;
        let path = if weights_path.is_null() { None } else { Some(unsafe { args::path(weights_path, "weights_path") }?) };
        let det = Detector::open(path.as_deref(), device)?;
        made = Box::into_raw(Box::new(UtmDetector::new(det)));
        Ok(UTM_OK)
    });
    made
}

/// Free a detector and everything it holds (NULL is ignored).
///
/// # Safety
/// `detector` is NULL or from `utm_detector_new`, and is not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_free(detector: *mut UtmDetector) {
    if !detector.is_null() {
        // SAFETY: made by Box::into_raw in utm_detector_new, freed once by the caller's contract.
        let boxed = unsafe { Box::from_raw(detector) };
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| drop(boxed)));
    }
}

/// Test-time MC dropout for the following detections (UTM checkpoints): `samples` passes (0: off,
/// the default; `UTM_SAMPLES_CHECKPOINT`: the checkpoint's dropout_T) with masks from `seed`.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_set_mc(detector: *mut UtmDetector, samples: u32, seed: u32) -> c_int {
    guard(|| {
        let d = unsafe { detector_arg(detector) }?;
        let mc = match samples {
            0 => Mc::Off,
            UTM_SAMPLES_CHECKPOINT => Mc::Checkpoint { seed },
            n => Mc::Samples { samples: n as usize, seed },
        };
        d.det.mc_passes(mc)?; // a plain checkpoint refuses it now, not at the next frame
        d.mc = mc;
        Ok(UTM_OK)
    })
}

/// The letterbox size of pictures (0: the checkpoint's training size, the default), rounded up to
/// a multiple of the model's stride.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_set_size(detector: *mut UtmDetector, size: u32) -> c_int {
    guard(|| {
        unsafe { detector_arg(detector) }?.size = (size != 0).then_some(size);
        Ok(UTM_OK)
    })
}

/// The most detections NMS keeps (at least 1: 0 makes the next detect fail; default 300).
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_set_max_det(detector: *mut UtmDetector, max_det: u32) -> c_int {
    guard(|| {
        unsafe { detector_arg(detector) }?.max_det = max_det as usize;
        Ok(UTM_OK)
    })
}

/// Threads of the CPU backends (at least 1; the default is `UTM_THREADS`, else the cores the
/// process may use). No effect on a GPU detector. A name `utm_detector_backend` returned before
/// is no longer valid after this call.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_set_threads(detector: *mut UtmDetector, threads: u32) -> c_int {
    guard(|| {
        if threads == 0 {
            return Err(Failure::new(UTM_ERR_ARGUMENT, "threads must be at least 1"));
        }
        let d = unsafe { detector_arg(detector) }?;
        d.det.set_threads(threads as usize)?;
        d.backend = CString::new(d.det.backend_name()).unwrap_or_default();
        Ok(UTM_OK)
    })
}

/// How a GPU stores activations and weights: "f32" (the default) or "f16".
///
/// # Safety
/// `detector` is NULL or a live detector; `precision` is NULL or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_set_precision(detector: *mut UtmDetector, precision: *const c_char) -> c_int {
    guard(|| {
        let p: Precision = unsafe { args::text(precision, "precision") }?.parse()?;
        unsafe { detector_arg(detector) }?.precision = p;
        Ok(UTM_OK)
    })
}

/// # Safety
/// `p` is NULL or a detector from `utm_detector_new` not yet freed.
pub(super) unsafe fn detector_arg<'a>(p: *mut UtmDetector) -> Result<&'a mut UtmDetector, Failure> {
    unsafe { args::out(p, "detector") }
}

/// The name of class `class_id` (NULL when out of range); valid while the detector lives.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_class_name(detector: *const UtmDetector, class_id: i32) -> *const c_char {
    // SAFETY: the caller's contract; NULL gives NULL.
    let Some(d) = (unsafe { detector.as_ref() }) else { return std::ptr::null() };
    usize::try_from(class_id).ok().and_then(|i| d.names.get(i)).map_or(std::ptr::null(), |n| n.as_ptr())
}

/// The device the detector runs on (e.g. "CPU (4 threads)", "CPU reference (4 threads)", or the
/// GPU adapter); valid until the detector is freed or its threads are set. NULL for a NULL
/// detector.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_backend(detector: *const UtmDetector) -> *const c_char {
    // SAFETY: the caller's contract; NULL gives NULL.
    unsafe { detector.as_ref() }.map_or(std::ptr::null(), |d| d.backend.as_ptr())
}

/// 1 when the checkpoint is a two-branch UTM model (it has uncertainty maps), 0 for a plain
/// YOLOv5 detector, `UTM_ERR_ARGUMENT` for a NULL detector.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_is_utm(detector: *const UtmDetector) -> c_int {
    // SAFETY: the caller's contract; NULL is refused.
    unsafe { detector.as_ref() }.map_or(UTM_ERR_ARGUMENT, |d| c_int::from(d.det.is_utm()))
}

/// The depth in metres a UTM checkpoint's radar channel was trained to read as 1.0 (its
/// `max_range` metadata): a calibration passed to `utm_detect_sensors` should carry the same
/// `max_range`, or every return reaches the network at another scale than it learnt. 0 where the
/// checkpoint declares none (thermal-only checkpoints, older UTM files) or the detector is NULL.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_max_range(detector: *const UtmDetector) -> f64 {
    // SAFETY: the caller's contract; NULL gives 0.
    unsafe { detector.as_ref() }.and_then(|d| d.det.max_range()).unwrap_or(0.0)
}

/// What the last detection call on `detector` warned of, in the words `utm detect` uses (one
/// warning a line): a calibration whose `max_range` is not the checkpoint's
/// (`utm_detector_max_range`), radar points handed to a thermal-only checkpoint, which ignores
/// them, or a letterbox size a UGF checkpoint that does not scale its fused feature was not
/// trained at; the detections are made all the same. NULL when it warned of nothing or could not
/// detect, and for a NULL detector. Valid until the next call on the detector.
///
/// # Safety
/// `detector` is NULL or a live detector.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detector_warning(detector: *const UtmDetector) -> *const c_char {
    // SAFETY: the caller's contract; NULL gives NULL.
    unsafe { detector.as_ref() }.and_then(|d| d.warning.as_ref()).map_or(std::ptr::null(), |w| w.as_ptr())
}

/// The body every detection entry point on a picture shares: check the detector and the output
/// arguments, make the frame, detect, copy out.
///
/// # Safety
/// As `utm_detect_image` for `detector`, `out`, `capacity` and `count`.
pub(super) unsafe fn detect_into(
    detector: *mut UtmDetector, conf: f32, iou: f32, out: *mut UtmDetection, capacity: usize, count: *mut usize, frame: impl FnOnce() -> Result<Frame, Failure>,
) -> c_int {
    unsafe { detect_sensors_into(detector, conf, iou, out, capacity, count, || Ok((frame()?, None))) }
}

/// `detect_into` for a frame made from sensor buffers, whose points and calibration the call's
/// warnings check.
///
/// # Safety
/// As `detect_into`.
unsafe fn detect_sensors_into(
    detector: *mut UtmDetector, conf: f32, iou: f32, out: *mut UtmDetection, capacity: usize, count: *mut usize,
    frame: impl FnOnce() -> Result<(Frame, Option<Sensors>), Failure>,
) -> c_int {
    guard(|| {
        let d = unsafe { detector_arg(detector) }?;
        d.warning = None;
        let (out, count) = unsafe { (args::slice_mut(out, capacity, "out")?, args::out(count, "count")?) };
        *count = 0;
        let (frame, sensors) = frame()?;
        d.run(&frame, sensors.as_ref(), conf, iou, out, count)
    })
}

/// Detect in an image file (PNG, JPEG, TIFF): a pseudo-RGB frame (R radar depth, G = B thermal)
/// for UTM, any photo for plain YOLOv5. Up to `capacity` detections, highest score first, are
/// written to `out`; `*count` receives how many there are, also when they did not fit
/// (`UTM_ERR_CAPACITY`). `conf` and `iou` are NMS's thresholds (YOLOv5's defaults: 0.25, 0.45).
///
/// # Safety
/// `detector` is NULL or a live detector, `image_path` a NUL-terminated string, `out` NULL or
/// `capacity` writable detections, `count` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detect_image(
    detector: *mut UtmDetector, image_path: *const c_char, conf: f32, iou: f32, out: *mut UtmDetection, capacity: usize, count: *mut usize,
) -> c_int {
    unsafe { detect_into(detector, conf, iou, out, capacity, count, || Ok(Frame::from_path(&args::path(image_path, "image_path")?)?)) }
}

/// Detect in an 8-bit RGB picture in memory (`width * height * 3` bytes, rows top to bottom,
/// no padding); otherwise as `utm_detect_image`.
///
/// # Safety
/// As `utm_detect_image`, with `rgb` pointing to `width * height * 3` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detect_rgb(
    detector: *mut UtmDetector, rgb: *const u8, width: u32, height: u32, conf: f32, iou: f32, out: *mut UtmDetection, capacity: usize, count: *mut usize,
) -> c_int {
    unsafe { detect_into(detector, conf, iou, out, capacity, count, || Ok(Frame::Picture(picture(rgb, width, height, "rgb")?))) }
}

/// A caller's 8-bit picture buffer (`width * height` pixels of `P`, rows top to bottom, no
/// padding), its pointer and size checked, copied into an image.
///
/// # Safety
/// `p` is NULL or points to `width * height * P::CHANNEL_COUNT` bytes.
pub(super) unsafe fn picture<P: Pixel<Subpixel = u8>>(p: *const u8, width: u32, height: u32, what: &str) -> Result<ImageBuffer<P, Vec<u8>>, Failure> {
    let bytes = unsafe { args::slice(p, picture_len(width, height, usize::from(P::CHANNEL_COUNT))?, what) }?;
    ImageBuffer::from_raw(width, height, bytes.to_vec()).ok_or_else(|| Failure::new(UTM_ERR_ARGUMENT, format!("`{what}` buffer size")))
}

/// `width * height * channels`, refused when zero or overflowing.
fn picture_len(width: u32, height: u32, channels: usize) -> Result<usize, Failure> {
    if width == 0 || height == 0 {
        return Err(Failure::new(UTM_ERR_ARGUMENT, format!("a {width}x{height} frame is empty")));
    }
    (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(channels))
        .ok_or_else(|| Failure::new(UTM_ERR_ARGUMENT, format!("a {width}x{height} frame is too large")))
}

/// The frame of raw sensor buffers: the thermal plane (`width * height` values, made a grey
/// frame by `make`), the radar cloud (`n_points` x, y, z triples; NULL with 0 points: an empty
/// radar channel) and the calibration JSON text, every pointer and size checked.
///
/// # Safety
/// As `utm_detect_sensors`.
unsafe fn sensor_frame<T: Copy>(
    thermal: *const T, width: u32, height: u32, points_xyz: *const f32, n_points: usize, calib_json: *const c_char,
    make: impl FnOnce(Vec<T>, &[[f32; 3]], &Calibration) -> crate::Result<Frame>,
) -> Result<(Frame, Option<Sensors>), Failure> {
    let plane = unsafe { args::slice(thermal, picture_len(width, height, 1)?, "thermal") }?;
    let n = n_points.checked_mul(3).ok_or_else(|| Failure::new(UTM_ERR_ARGUMENT, "n_points is too large"))?;
    let flat = unsafe { args::slice(points_xyz, n, "points_xyz") }?;
    let calib = Calibration::from_json(unsafe { args::text(calib_json, "calib_json") }?, "calib_json")?;
    let frame = make(plane.to_vec(), bytemuck::cast_slice(flat), &calib)?;
    Ok((frame, Some(Sensors { points: n_points, calib })))
}

/// Detect on raw sensor data with a UTM checkpoint: a 16-bit thermal frame (`width * height`
/// radiometric counts, mapped to 8 bits by the calibration's `thermal_range`, else by the frame's
/// own minimum and maximum), the radar cloud `points_xyz` (`n_points` x, y, z triples, metres, in
/// the radar's frame; NULL with 0 points for an empty radar channel) and the calibration as JSON
/// text (the format of `--calib`). A thermal-only checkpoint (`utm_detector_is_utm` 0: TOD, a
/// plain YOLOv5) ignores the points, and the calibration's `max_range` should be the one a UTM
/// checkpoint was trained with (`utm_detector_max_range`; 12 for the shipped ones): the call
/// detects either way and `utm_detector_warning` then says so, as `utm detect` and Python do.
/// Otherwise as `utm_detect_image`.
///
/// # Safety
/// As `utm_detect_image`, with `thermal` pointing to `width * height` values, `points_xyz` to
/// `3 * n_points` floats, `calib_json` a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detect_sensors(
    detector: *mut UtmDetector, thermal: *const u16, width: u32, height: u32, points_xyz: *const f32, n_points: usize, calib_json: *const c_char, conf: f32,
    iou: f32, out: *mut UtmDetection, capacity: usize, count: *mut usize,
) -> c_int {
    let frame = || unsafe {
        sensor_frame(thermal, width, height, points_xyz, n_points, calib_json, |plane, points, calib| {
            let counts: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(width, height, plane).expect("width * height values");
            Frame::from_thermal_input(&ThermalInput::Counts(counts), Some((points, calib)), Palette::Auto)
        })
    };
    unsafe { detect_sensors_into(detector, conf, iou, out, capacity, count, frame) }
}

/// `utm_detect_sensors` with an 8-bit thermal frame (`width * height` grey levels, used as they are).
///
/// # Safety
/// As `utm_detect_sensors`, with `thermal` pointing to `width * height` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_detect_sensors8(
    detector: *mut UtmDetector, thermal: *const u8, width: u32, height: u32, points_xyz: *const f32, n_points: usize, calib_json: *const c_char, conf: f32,
    iou: f32, out: *mut UtmDetection, capacity: usize, count: *mut usize,
) -> c_int {
    let frame = || unsafe {
        sensor_frame(thermal, width, height, points_xyz, n_points, calib_json, |plane, points, calib| {
            let grey = GrayImage::from_raw(width, height, plane).expect("width * height values");
            Frame::from_thermal_input(&ThermalInput::Grey(grey), Some((points, calib)), Palette::Auto)
        })
    };
    unsafe { detect_sensors_into(detector, conf, iou, out, capacity, count, frame) }
}
