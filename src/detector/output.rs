//! What a detection call returns: the detections in the frame's pixels and, for UTM, the five maps
//! of layer 4, named once here for every front end ([`MapKind`]).

use crate::model::UtmMaps;
use crate::post::Box2;
use crate::pre::Letterbox;
use crate::tensor::Tensor;

/// One detection in the frame's pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Left edge, in the frame's pixels (clipped to the frame).
    pub x1: f32,
    /// Top edge, in the frame's pixels (clipped to the frame).
    pub y1: f32,
    /// Right edge, in the frame's pixels (clipped to the frame).
    pub x2: f32,
    /// Bottom edge, in the frame's pixels (clipped to the frame).
    pub y2: f32,
    /// Confidence in [0, 1]: the class score times the objectness.
    pub score: f32,
    /// The class index in the checkpoint's `names`.
    pub class_id: usize,
    /// The class name (`names[class_id]`).
    pub name: String,
}

/// One of UTM's maps at layer 4's resolution. The names are the vocabulary of every front end
/// (JSON, C, Python, `--dump`); the order is the C ABI's `UTM_MAP_*` numbering.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MapKind {
    /// The thermal branch's unbiased variance over the MC passes (0 with dropout off).
    ThermalVariance,
    /// The radar branch's unbiased variance over the MC passes (0 with dropout off).
    RadarVariance,
    /// The thermal branch's mean over the passes.
    ThermalMean,
    /// The radar branch's mean over the passes.
    RadarMean,
    /// The fused feature F that replaces layer 4's output.
    Fused,
}

impl MapKind {
    /// Every map, in the C ABI's numbering.
    pub const ALL: [MapKind; 5] = [MapKind::ThermalVariance, MapKind::RadarVariance, MapKind::ThermalMean, MapKind::RadarMean, MapKind::Fused];

    /// The map's name: `thermal_variance`, `radar_variance`, `thermal_mean`, `radar_mean`, `fused`.
    pub fn name(self) -> &'static str {
        match self {
            MapKind::ThermalVariance => "thermal_variance",
            MapKind::RadarVariance => "radar_variance",
            MapKind::ThermalMean => "thermal_mean",
            MapKind::RadarMean => "radar_mean",
            MapKind::Fused => "fused",
        }
    }

    /// The map numbered `index` (the C ABI's `UTM_MAP_*`).
    pub fn from_index(index: usize) -> Option<MapKind> {
        MapKind::ALL.get(index).copied()
    }

    /// The map's number (the C ABI's `UTM_MAP_*`).
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// UTM's maps at layer 4's resolution, each (1, C, h, w).
#[derive(Clone, Debug)]
pub struct Uncertainty {
    /// `M_m`: the thermal (main) branch's mean over the MC passes.
    pub thermal_mean: Tensor,
    /// Unbiased variance over the MC passes of the thermal branch (0 with dropout off).
    pub thermal_variance: Tensor,
    /// `M_a`: the radar (auxiliary) branch's mean over the MC passes.
    pub radar_mean: Tensor,
    /// Unbiased variance over the MC passes of the radar branch (0 with dropout off).
    pub radar_variance: Tensor,
    /// `F`: the fused feature that replaces layer 4's output (scaled as `fused_scale` asks).
    pub fused: Tensor,
}

impl Uncertainty {
    /// The map of `kind`.
    pub fn map(&self, kind: MapKind) -> &Tensor {
        match kind {
            MapKind::ThermalVariance => &self.thermal_variance,
            MapKind::RadarVariance => &self.radar_variance,
            MapKind::ThermalMean => &self.thermal_mean,
            MapKind::RadarMean => &self.radar_mean,
            MapKind::Fused => &self.fused,
        }
    }

    /// Every map with its kind, in [`MapKind::ALL`]'s order.
    pub fn maps(&self) -> impl Iterator<Item = (MapKind, &Tensor)> {
        MapKind::ALL.into_iter().map(move |k| (k, self.map(k)))
    }
}

impl From<UtmMaps<Tensor>> for Uncertainty {
    fn from(m: UtmMaps<Tensor>) -> Self {
        Uncertainty { thermal_mean: m.main_mean, thermal_variance: m.main_var, radar_mean: m.aux_mean, radar_variance: m.aux_var, fused: m.fused }
    }
}

/// Everything one detection call produced.
#[derive(Clone, Debug)]
pub struct Detections {
    /// After NMS, highest score first, in the frame's pixels.
    pub detections: Vec<Detection>,
    /// The same boxes in network-input pixels.
    pub input_boxes: Vec<Box2>,
    /// The network input (1, 3, H, W).
    pub input: Tensor,
    /// The decoded Detect output (1, rows, 5 + nc) in input pixels, when `keep_raw` asked for it.
    pub raw: Option<Tensor>,
    /// The letterbox geometry that mapped the frame to the network input.
    pub letterbox: Letterbox,
    /// The maps of layer 4; `None` for a plain YOLOv5 detector.
    pub uncertainty: Option<Uncertainty>,
}
