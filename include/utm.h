/*
 * utm: the C ABI of the UTM thermal + mmWave radar human detector (and plain YOLOv5).
 * Generated from src/capi by cbindgen (cbindgen.toml); do not edit by hand.
 *
 * Status codes: every call returning int returns UTM_OK (0) or a negative UTM_ERR_* code, and
 * utm_last_error() then gives this thread's message. A detector may be used from one thread at a
 * time (calls on one detector must not overlap); different detectors may run on different
 * threads at once. Detections are in the input image's pixels, highest score first.
 */

#ifndef UTM_H
#define UTM_H

#include <stddef.h>
#include <stdint.h>

// `utm_detector_set_mc`'s sample count that means "the checkpoint's dropout_T".
#define UTM_SAMPLES_CHECKPOINT UINT32_MAX

// The thermal branch's unbiased variance over the MC passes (the thermal uncertainty).
#define UTM_MAP_THERMAL_VARIANCE 0

// The radar branch's unbiased variance over the MC passes (the radar uncertainty).
#define UTM_MAP_RADAR_VARIANCE 1

// The thermal branch's mean features.
#define UTM_MAP_THERMAL_MEAN 2

// The radar branch's mean features.
#define UTM_MAP_RADAR_MEAN 3

// The fused features.
#define UTM_MAP_FUSED 4

// The status every call returning `int` returns: `UTM_OK`, or a negative `UTM_ERR_*` code (then
// `utm_last_error` gives the message). An enum in the header, so the codes are C constants that
// compose in expressions (`x - UTM_ERR_INPUT` means what it says).
typedef enum UtmStatus {
  // Success.
  UTM_OK = 0,
  // A null pointer, a size of zero or a size that overflows, a string that is not UTF-8.
  UTM_ERR_ARGUMENT = -1,
  // An unusable input or setting (frame size, NMS settings, MC dropout on a plain model, ...).
  UTM_ERR_INPUT = -2,
  // A file could not be read.
  UTM_ERR_IO = -3,
  // The checkpoint is malformed (format, metadata, config, missing or misshapen tensors).
  UTM_ERR_CHECKPOINT = -4,
  // An image could not be decoded.
  UTM_ERR_IMAGE = -5,
  // A radar point cloud is malformed.
  UTM_ERR_POINT_CLOUD = -6,
  // A calibration is malformed or physically invalid.
  UTM_ERR_CALIBRATION = -7,
  // The requested device cannot be used (no GPU adapter, ...).
  UTM_ERR_BACKEND = -8,
  // The GPU reported an error (validation, out of memory, device lost).
  UTM_ERR_GPU = -9,
  // The caller's buffer is too small; the count (or size) it needed was written.
  UTM_ERR_CAPACITY = -10,
  // A bug in utm (a caught panic or a broken invariant): the detector should be freed and not
  // used again.
  UTM_ERR_INTERNAL = -11,
} UtmStatus;

// A loaded model bound to a device, with its detection settings and the last frame's maps.
// Opaque to C.
typedef struct UtmDetector UtmDetector;

// One detection in the input image's pixels: box corners, score and class index.
typedef struct UtmDetection {
  // Left edge, in pixels of the input image (clipped to the image).
  float x1;
  // Top edge, in pixels of the input image (clipped to the image).
  float y1;
  // Right edge, in pixels of the input image (clipped to the image).
  float x2;
  // Bottom edge, in pixels of the input image (clipped to the image).
  float y2;
  // Confidence in [0, 1]: the class score times the objectness.
  float score;
  // 0-based class index; `utm_detector_class_name` gives its name.
  int32_t class_id;
} UtmDetection;

#ifdef __cplusplus
extern "C" {
#endif // __cplusplus

// Load a detector. `weights_path`: a safetensors or PyTorch `.pt` checkpoint (told apart by
// content), or NULL for the shipped UTM checkpoint; `device`: "cpu" (the fast CPU backend),
// "reference" (the CPU reference), "gpu" or "auto" (NULL: "auto", a hardware GPU when there is
// one, else "cpu"). Returns NULL on failure (see `utm_last_error`). A detector may be used from
// one thread at a time; different detectors from different threads at once.
//
// # Safety
// Both arguments are NULL or NUL-terminated strings.
struct UtmDetector *utm_detector_new(const char *weights_path,
                                     const char *device);

// Free a detector and everything it holds (NULL is ignored).
//
// # Safety
// `detector` is NULL or from `utm_detector_new`, and is not used afterwards.
void utm_detector_free(struct UtmDetector *detector);

// Test-time MC dropout for the following detections (UTM checkpoints): `samples` passes (0: off,
// the default; `UTM_SAMPLES_CHECKPOINT`: the checkpoint's dropout_T) with masks from `seed`.
//
// # Safety
// `detector` is NULL or a live detector.
int utm_detector_set_mc(struct UtmDetector *detector,
                        uint32_t samples,
                        uint32_t seed);

// The letterbox size of pictures (0: the checkpoint's training size, the default), rounded up to
// a multiple of the model's stride.
//
// # Safety
// `detector` is NULL or a live detector.
int utm_detector_set_size(struct UtmDetector *detector,
                          uint32_t size);

// The most detections NMS keeps (at least 1: 0 makes the next detect fail; default 300).
//
// # Safety
// `detector` is NULL or a live detector.
int utm_detector_set_max_det(struct UtmDetector *detector,
                             uint32_t max_det);

// Threads of the CPU backends (at least 1; the default is `UTM_THREADS`, else the cores the
// process may use). No effect on a GPU detector. A name `utm_detector_backend` returned before
// is no longer valid after this call.
//
// # Safety
// `detector` is NULL or a live detector.
int utm_detector_set_threads(struct UtmDetector *detector,
                             uint32_t threads);

// How a GPU stores activations and weights: "f32" (the default) or "f16".
//
// # Safety
// `detector` is NULL or a live detector; `precision` is NULL or a NUL-terminated string.
int utm_detector_set_precision(struct UtmDetector *detector,
                               const char *precision);

// The name of class `class_id` (NULL when out of range); valid while the detector lives.
//
// # Safety
// `detector` is NULL or a live detector.
const char *utm_detector_class_name(const struct UtmDetector *detector,
                                    int32_t class_id);

// The device the detector runs on (e.g. "CPU (4 threads)", "CPU reference (4 threads)", or the
// GPU adapter); valid until the detector is freed or its threads are set. NULL for a NULL
// detector.
//
// # Safety
// `detector` is NULL or a live detector.
const char *utm_detector_backend(const struct UtmDetector *detector);

// 1 when the checkpoint is a two-branch UTM model (it has uncertainty maps), 0 for a plain
// YOLOv5 detector, `UTM_ERR_ARGUMENT` for a NULL detector.
//
// # Safety
// `detector` is NULL or a live detector.
int utm_detector_is_utm(const struct UtmDetector *detector);

// The depth in metres a UTM checkpoint's radar channel was trained to read as 1.0 (its
// `max_range` metadata): a calibration passed to `utm_detect_sensors` should carry the same
// `max_range`, or every return reaches the network at another scale than it learnt. 0 where the
// checkpoint declares none (thermal-only checkpoints, older UTM files) or the detector is NULL.
//
// # Safety
// `detector` is NULL or a live detector.
double utm_detector_max_range(const struct UtmDetector *detector);

// What the last detection call on `detector` warned of, in the words `utm detect` uses (one
// warning a line): a calibration whose `max_range` is not the checkpoint's
// (`utm_detector_max_range`), radar points handed to a thermal-only checkpoint, which ignores
// them, or a letterbox size a UGF checkpoint that does not scale its fused feature was not
// trained at; the detections are made all the same. NULL when it warned of nothing or could not
// detect, and for a NULL detector. Valid until the next call on the detector.
//
// # Safety
// `detector` is NULL or a live detector.
const char *utm_detector_warning(const struct UtmDetector *detector);

// Detect in an image file (PNG, JPEG, TIFF): a pseudo-RGB frame (R radar depth, G = B thermal)
// for UTM, any photo for plain YOLOv5. Up to `capacity` detections, highest score first, are
// written to `out`; `*count` receives how many there are, also when they did not fit
// (`UTM_ERR_CAPACITY`). `conf` and `iou` are NMS's thresholds (YOLOv5's defaults: 0.25, 0.45).
//
// # Safety
// `detector` is NULL or a live detector, `image_path` a NUL-terminated string, `out` NULL or
// `capacity` writable detections, `count` NULL or writable.
int utm_detect_image(struct UtmDetector *detector,
                     const char *image_path,
                     float conf,
                     float iou,
                     struct UtmDetection *out,
                     size_t capacity,
                     size_t *count);

// Detect in an 8-bit RGB picture in memory (`width * height * 3` bytes, rows top to bottom,
// no padding); otherwise as `utm_detect_image`.
//
// # Safety
// As `utm_detect_image`, with `rgb` pointing to `width * height * 3` bytes.
int utm_detect_rgb(struct UtmDetector *detector,
                   const uint8_t *rgb,
                   uint32_t width,
                   uint32_t height,
                   float conf,
                   float iou,
                   struct UtmDetection *out,
                   size_t capacity,
                   size_t *count);

// Detect on raw sensor data with a UTM checkpoint: a 16-bit thermal frame (`width * height`
// radiometric counts, mapped to 8 bits by the calibration's `thermal_range`, else by the frame's
// own minimum and maximum), the radar cloud `points_xyz` (`n_points` x, y, z triples, metres, in
// the radar's frame; NULL with 0 points for an empty radar channel) and the calibration as JSON
// text (the format of `--calib`). A thermal-only checkpoint (`utm_detector_is_utm` 0: TOD, a
// plain YOLOv5) ignores the points, and the calibration's `max_range` should be the one a UTM
// checkpoint was trained with (`utm_detector_max_range`; 12 for the shipped ones): the call
// detects either way and `utm_detector_warning` then says so, as `utm detect` and Python do.
// Otherwise as `utm_detect_image`.
//
// # Safety
// As `utm_detect_image`, with `thermal` pointing to `width * height` values, `points_xyz` to
// `3 * n_points` floats, `calib_json` a NUL-terminated string.
int utm_detect_sensors(struct UtmDetector *detector,
                       const uint16_t *thermal,
                       uint32_t width,
                       uint32_t height,
                       const float *points_xyz,
                       size_t n_points,
                       const char *calib_json,
                       float conf,
                       float iou,
                       struct UtmDetection *out,
                       size_t capacity,
                       size_t *count);

// `utm_detect_sensors` with an 8-bit thermal frame (`width * height` grey levels, used as they are).
//
// # Safety
// As `utm_detect_sensors`, with `thermal` pointing to `width * height` bytes.
int utm_detect_sensors8(struct UtmDetector *detector,
                        const uint8_t *thermal,
                        uint32_t width,
                        uint32_t height,
                        const float *points_xyz,
                        size_t n_points,
                        const char *calib_json,
                        float conf,
                        float iou,
                        struct UtmDetection *out,
                        size_t capacity,
                        size_t *count);

// The shape of map `which` (a `UTM_MAP_*`) of the last detection: `channels x height x width`
// floats, channel-major, at the network's stride-8 resolution of the letterboxed input. An error
// before the first detection and for a plain YOLOv5 checkpoint.
//
// # Safety
// `detector` is NULL or a live detector; the out-pointers NULL or writable.
int utm_map_shape(struct UtmDetector *detector,
                  uint32_t which,
                  uint32_t *channels,
                  uint32_t *height,
                  uint32_t *width);

// Copy map `which` of the last detection into `out` (`capacity` floats, at least
// `channels * height * width` of `utm_map_shape`, else `UTM_ERR_CAPACITY` and nothing written).
//
// # Safety
// `detector` is NULL or a live detector; `out` NULL or `capacity` writable floats.
int utm_map_copy(struct UtmDetector *detector,
                 uint32_t which,
                 float *out,
                 size_t capacity);

// The message of this thread's last failed utm call, or NULL when the last call succeeded. The
// text stays valid until the next utm call on this thread.
const char *utm_last_error(void);

// The library's version, e.g. "0.1.0" (static text).
const char *utm_version(void);

// Detect on a thermal picture file alone, with an empty radar channel: an 8-bit grey or
// 16-bit PNG/TIFF/JPEG (16-bit counts mapped by the frame's own minimum and maximum), or a
// false-colour picture turned back into grey through `palette` ("auto", "white-hot",
// "black-hot", "spectra" or "iron"; NULL: "auto", which recognises the palette or falls back to
// luma). Otherwise as `utm_detect_image`.
//
// # Safety
// As `utm_detect_image`, with `thermal_path` a NUL-terminated string and `palette` NULL or one.
int utm_detect_thermal(struct UtmDetector *detector,
                       const char *thermal_path,
                       const char *palette,
                       float conf,
                       float iou,
                       struct UtmDetection *out,
                       size_t capacity,
                       size_t *count);

// Detect on an 8-bit grey thermal frame in memory (`width * height` levels, white hot, rows top
// to bottom, no padding), with an empty radar channel. Otherwise as `utm_detect_image`.
//
// # Safety
// As `utm_detect_image`, with `grey` pointing to `width * height` bytes.
int utm_detect_thermal8(struct UtmDetector *detector,
                        const uint8_t *grey,
                        uint32_t width,
                        uint32_t height,
                        float conf,
                        float iou,
                        struct UtmDetection *out,
                        size_t capacity,
                        size_t *count);

// Detect on a false-colour thermal picture in memory (`width * height * 3` RGB bytes, as a
// camera's video output shows it), turned back into grey through `palette` (as in
// `utm_detect_thermal`), with an empty radar channel. Otherwise as `utm_detect_image`.
//
// # Safety
// As `utm_detect_image`, with `rgb` pointing to `width * height * 3` bytes and `palette` NULL
// or a NUL-terminated string.
int utm_detect_thermal_rgb(struct UtmDetector *detector,
                           const uint8_t *rgb,
                           uint32_t width,
                           uint32_t height,
                           const char *palette,
                           float conf,
                           float iou,
                           struct UtmDetection *out,
                           size_t capacity,
                           size_t *count);

#ifdef __cplusplus
}  // extern "C"
#endif  // __cplusplus

#endif  /* UTM_H */
