//! The embedding API: a [`Detector`] built from a checkpoint, run on a [`Frame`], returning
//! [`Detections`] in the frame's pixels and, for UTM, the uncertainty maps.
//!
//! ```no_run
//! use utm::{DetectParams, Detector, Device, Frame};
//! let mut det = Detector::from_file("model.safetensors".as_ref(), Device::Cpu)?;
//! let frame = Frame::from_path("frame.png".as_ref())?;
//! for d in det.detect(&frame, &DetectParams::default())?.detections {
//!     println!("{} {:.2} at ({:.0}, {:.0})-({:.0}, {:.0})", d.name, d.score, d.x1, d.y1, d.x2, d.y2);
//! }
//! # Ok::<(), utm::UtmError>(())
//! ```

use std::path::Path;

use crate::backend::cpu::Cpu;
use crate::backend::Backend;
use crate::checkpoint::Checkpoint;
use crate::error::{Result, UtmError};
use crate::model::{ForwardOptions, McOptions, Model};
use crate::post::{nms, NmsParams};
use crate::pre::{Frame, Letterbox};
use crate::tensor::Tensor;

/// Which compute device to run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// The CPU reference backend.
    Cpu,
    /// A GPU through wgpu (an error where none is available).
    Gpu,
    /// A GPU when one is available, else the CPU reference.
    Auto,
}

impl std::str::FromStr for Device {
    type Err = UtmError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Device::Cpu),
            "gpu" => Ok(Device::Gpu),
            "auto" => Ok(Device::Auto),
            other => Err(UtmError::Input(format!("device `{other}` is not cpu, gpu or auto"))),
        }
    }
}

/// Settings of one detection call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectParams {
    pub nms: NmsParams,
    /// Nominal letterbox size for pictures (YOLOv5's `--img`), rounded up to the stride.
    pub size: u32,
    /// Test-time MC dropout (UTM only); `None` runs the deterministic single pass.
    pub mc: Option<McOptions>,
}

impl Default for DetectParams {
    fn default() -> Self {
        DetectParams { nms: NmsParams::DETECT, size: 640, mc: None }
    }
}

/// One detection in the frame's pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    pub x1: f32,
    pub y1: f32,
    pub x2: f32,
    pub y2: f32,
    pub score: f32,
    pub class: usize,
    pub name: String,
}

/// UTM's maps at layer 4's resolution, each (1, C, h, w).
#[derive(Clone, Debug)]
pub struct Uncertainty {
    pub main_mean: Tensor,
    /// Unbiased variance over the MC passes of the thermal branch (0 with dropout off).
    pub main_var: Tensor,
    pub aux_mean: Tensor,
    /// Unbiased variance over the MC passes of the radar branch (0 with dropout off).
    pub aux_var: Tensor,
    pub fused: Tensor,
}

/// Everything one detection call produced.
#[derive(Clone, Debug)]
pub struct Detections {
    /// After NMS, highest score first, in the frame's pixels.
    pub detections: Vec<Detection>,
    /// The same boxes in network-input pixels.
    pub input_boxes: Vec<crate::post::Box2>,
    /// The network input (1, 3, H, W).
    pub input: Tensor,
    /// The decoded Detect output (1, rows, 5 + nc) in input pixels.
    pub raw: Tensor,
    pub letterbox: Letterbox,
    pub uncertainty: Option<Uncertainty>,
}

/// A loaded model bound to a backend.
pub struct Detector {
    model: Model,
    cpu: Cpu,
    notice: Option<String>,
}

impl Detector {
    /// Load a checkpoint file.
    pub fn from_file(path: &Path, device: Device) -> Result<Self> {
        Self::from_checkpoint(&Checkpoint::from_file(path)?, device)
    }

    /// Load a checkpoint held in memory.
    pub fn from_bytes(bytes: &[u8], device: Device) -> Result<Self> {
        Self::from_checkpoint(&Checkpoint::from_bytes(bytes)?, device)
    }

    fn from_checkpoint(ckpt: &Checkpoint, device: Device) -> Result<Self> {
        let notice = match device {
            Device::Cpu => None,
            Device::Gpu => return Err(UtmError::Backend("this build has no GPU backend yet; use the CPU (--device cpu)".into())),
            Device::Auto => Some("no GPU backend in this build; running on the CPU reference".to_string()),
        };
        Ok(Detector { model: Model::load(ckpt)?, cpu: Cpu::default(), notice })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Whether the checkpoint is a two-branch UTM model.
    pub fn is_utm(&self) -> bool {
        self.model.utm.is_some()
    }

    /// The backend's device name.
    pub fn backend_name(&self) -> String {
        self.cpu.name()
    }

    /// A one-line note about the device choice (e.g. an `auto` fallback), if any.
    pub fn notice(&self) -> Option<&str> {
        self.notice.as_deref()
    }

    /// MC options with the checkpoint's T when `samples` is None; an error for a plain model.
    pub fn mc_options(&self, samples: Option<usize>, seed: u32) -> Result<McOptions> {
        let utm = self.model.utm.as_ref().ok_or_else(|| {
            UtmError::Input("MC dropout needs a UTM checkpoint; this one is a plain YOLOv5 detector".into())
        })?;
        let samples = samples.unwrap_or(utm.dropout_t);
        if samples == 0 {
            return Err(UtmError::Input("MC dropout needs at least 1 sample".into()));
        }
        Ok(McOptions { samples, seed })
    }

    /// Run the model on a frame.
    pub fn detect(&mut self, frame: &Frame, params: &DetectParams) -> Result<Detections> {
        params.nms.validate()?;
        if params.mc.is_some() && self.model.utm.is_none() {
            return Err(UtmError::Input("MC dropout needs a UTM checkpoint; this one is a plain YOLOv5 detector".into()));
        }
        let (input, letterbox) = frame.to_input(params.size, self.model.max_stride() as u32)?;
        let out = self.model.forward(&mut self.cpu, &input, &ForwardOptions { mc: params.mc })?;
        let raw = self.cpu.download(&out.raw)?;
        let no = self.model.head().no();
        let input_boxes = nms(raw.data(), no, &params.nms);
        let detections = input_boxes
            .iter()
            .map(|b| {
                let m = letterbox.to_image(b);
                Detection { x1: m.x1, y1: m.y1, x2: m.x2, y2: m.y2, score: m.score, class: m.class, name: self.model.names[m.class].clone() }
            })
            .collect();
        let uncertainty = match out.maps {
            None => None,
            Some(m) => Some(Uncertainty {
                main_mean: self.cpu.download(&m.main_mean)?,
                main_var: self.cpu.download(&m.main_var)?,
                aux_mean: self.cpu.download(&m.aux_mean)?,
                aux_var: self.cpu.download(&m.aux_var)?,
                fused: self.cpu.download(&m.fused)?,
            }),
        };
        Ok(Detections { detections, input_boxes, input, raw, letterbox, uncertainty })
    }
}
