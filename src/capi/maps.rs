//! UTM's maps of the last detection through the C ABI: their shape, then a copy into a caller
//! buffer of that size. The variance maps are the uncertainty (zero with MC dropout off).

use std::ffi::c_int;

use super::args;
use super::detector::{detector_arg, UtmDetector};
use super::status::{guard, Failure, UTM_ERR_CAPACITY, UTM_ERR_INPUT, UTM_OK};
use crate::detector::MapKind;
use crate::tensor::Tensor;

/// The thermal branch's unbiased variance over the MC passes (the thermal uncertainty).
pub const UTM_MAP_THERMAL_VARIANCE: u32 = 0;
/// The radar branch's unbiased variance over the MC passes (the radar uncertainty).
pub const UTM_MAP_RADAR_VARIANCE: u32 = 1;
/// The thermal branch's mean features.
pub const UTM_MAP_THERMAL_MEAN: u32 = 2;
/// The radar branch's mean features.
pub const UTM_MAP_RADAR_MEAN: u32 = 3;
/// The fused features.
pub const UTM_MAP_FUSED: u32 = 4;

/// Map `which` of the last detection, (1, C, h, w).
fn map(d: &UtmDetector, which: u32) -> Result<&Tensor, Failure> {
    let maps = d.maps.as_ref().ok_or_else(|| {
        let why = if d.is_utm() { "no frame has been detected yet" } else { "a plain YOLOv5 checkpoint has no uncertainty maps" };
        Failure::new(UTM_ERR_INPUT, why)
    })?;
    let kind = MapKind::from_index(which as usize).ok_or_else(|| Failure::new(UTM_ERR_INPUT, format!("map {which} is not one of UTM_MAP_*")))?;
    Ok(maps.map(kind))
}

// The header's numbers are the library's map order.
const _: () = {
    assert!(MapKind::ThermalVariance.index() == UTM_MAP_THERMAL_VARIANCE as usize);
    assert!(MapKind::RadarVariance.index() == UTM_MAP_RADAR_VARIANCE as usize);
    assert!(MapKind::ThermalMean.index() == UTM_MAP_THERMAL_MEAN as usize);
    assert!(MapKind::RadarMean.index() == UTM_MAP_RADAR_MEAN as usize);
    assert!(MapKind::Fused.index() == UTM_MAP_FUSED as usize);
};

/// The shape of map `which` (a `UTM_MAP_*`) of the last detection: `channels x height x width`
/// floats, channel-major, at the network's stride-8 resolution of the letterboxed input. An error
/// before the first detection and for a plain YOLOv5 checkpoint.
///
/// # Safety
/// `detector` is NULL or a live detector; the out-pointers NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_map_shape(detector: *mut UtmDetector, which: u32, channels: *mut u32, height: *mut u32, width: *mut u32) -> c_int {
    guard(|| {
        let (d, c, h, w) = unsafe { (detector_arg(detector)?, args::out(channels, "channels")?, args::out(height, "height")?, args::out(width, "width")?) };
        let s = map(d, which)?.shape();
        (*c, *h, *w) = (s[1] as u32, s[2] as u32, s[3] as u32);
        Ok(UTM_OK)
    })
}

/// Copy map `which` of the last detection into `out` (`capacity` floats, at least
/// `channels * height * width` of `utm_map_shape`, else `UTM_ERR_CAPACITY` and nothing written).
///
/// # Safety
/// `detector` is NULL or a live detector; `out` NULL or `capacity` writable floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn utm_map_copy(detector: *mut UtmDetector, which: u32, out: *mut f32, capacity: usize) -> c_int {
    guard(|| {
        let (d, out) = unsafe { (detector_arg(detector)?, args::slice_mut(out, capacity, "out")?) };
        let data = map(d, which)?.data();
        if data.len() > out.len() {
            return Err(Failure::new(UTM_ERR_CAPACITY, format!("the map has {} floats, the buffer holds {}", data.len(), out.len())));
        }
        out[..data.len()].copy_from_slice(data);
        Ok(UTM_OK)
    })
}
