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
use crate::gpu::{GpuContext, Plan, PlanRequest};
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
    /// A hardware GPU when one is available, else the CPU reference (a software adapter such as
    /// lavapipe is slower than the CPU reference, so `auto` does not pick it).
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
    /// Nominal letterbox size for pictures (YOLOv5's `--img`), rounded up to the stride; `None`
    /// uses the checkpoint's training size (`imgsz` metadata), else 640.
    pub size: Option<u32>,
    /// Test-time MC dropout (UTM only); `None` runs the deterministic single pass.
    pub mc: Option<McOptions>,
    /// Also return the whole decoded output (on the GPU only the candidates are read back otherwise).
    pub keep_raw: bool,
}

impl Default for DetectParams {
    fn default() -> Self {
        DetectParams { nms: NmsParams::DETECT, size: None, mc: None, keep_raw: false }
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
    /// The decoded Detect output (1, rows, 5 + nc) in input pixels, when `keep_raw` asked for it.
    pub raw: Option<Tensor>,
    pub letterbox: Letterbox,
    pub uncertainty: Option<Uncertainty>,
}

/// Where a detector runs.
enum Engine {
    Cpu(Cpu),
    Gpu { ctx: Box<GpuContext>, plans: PlanCache },
}

/// One plan per input size, dropout setting and readback request.
#[derive(Clone, PartialEq, Eq, Hash)]
struct PlanKey {
    h: usize,
    w: usize,
    samples: Option<usize>,
    req: PlanRequest,
}

/// Plans kept at once: a stream of frames uses one; a detector fed frames of several sizes keeps
/// the most recently used few and frees the GPU buffers of older ones.
const MAX_PLANS: usize = 4;

/// The detector's plans, most recently used first, at most [`MAX_PLANS`].
struct PlanCache<P = Plan>(Vec<(PlanKey, P)>);

impl<P> Default for PlanCache<P> {
    fn default() -> Self {
        PlanCache(Vec::new())
    }
}

impl<P> PlanCache<P> {
    /// The plan for `key`, built by `build` when it is not kept; it becomes the most recent.
    fn get_or_build(&mut self, key: PlanKey, build: impl FnOnce() -> Result<P>) -> Result<&P> {
        match self.0.iter().position(|(k, _)| *k == key) {
            Some(i) => self.0[..=i].rotate_right(1),
            None => {
                let plan = build()?;
                self.0.truncate(MAX_PLANS - 1);
                self.0.insert(0, (key, plan));
            }
        }
        Ok(&self.0[0].1)
    }
}

/// A loaded model bound to a backend.
pub struct Detector {
    model: Model,
    engine: Engine,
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
        let model = Model::load(ckpt)?;
        let gpu = |ctx| Engine::Gpu { ctx: Box::new(ctx), plans: PlanCache::default() };
        let (engine, notice) = match device {
            Device::Cpu => (Engine::Cpu(Cpu::default()), None),
            Device::Gpu => (gpu(GpuContext::new()?), None),
            // A software adapter (lavapipe, WARP) is slower than the CPU reference: auto skips it.
            Device::Auto => match GpuContext::new() {
                Ok(ctx) if ctx.info.device_type == wgpu::DeviceType::Cpu => {
                    let note = format!("only a software GPU adapter ({}) was found; running on the CPU reference (--device gpu forces it)", ctx.info.name);
                    (Engine::Cpu(Cpu::default()), Some(note))
                }
                Ok(ctx) => (gpu(ctx), None),
                Err(e) => (Engine::Cpu(Cpu::default()), Some(format!("{e}; running on the CPU reference"))),
            },
        };
        Ok(Detector { model, engine, notice })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Whether the checkpoint is a two-branch UTM model.
    pub fn is_utm(&self) -> bool {
        self.model.utm.is_some()
    }

    /// The backend's device name (for the GPU: adapter, backend and device type).
    pub fn backend_name(&self) -> String {
        match &self.engine {
            Engine::Cpu(c) => c.name(),
            Engine::Gpu { ctx, .. } => ctx.describe(),
        }
    }

    /// The GPU context, when running on one.
    pub fn gpu(&self) -> Option<&GpuContext> {
        match &self.engine {
            Engine::Gpu { ctx, .. } => Some(ctx),
            Engine::Cpu(_) => None,
        }
    }

    /// A one-line note about the device choice (e.g. an `auto` fallback), if any.
    pub fn notice(&self) -> Option<&str> {
        self.notice.as_deref()
    }

    /// The letterbox size used when [`DetectParams::size`] is `None`: the checkpoint's `imgsz`, else 640.
    pub fn default_size(&self) -> u32 {
        self.model.imgsz.unwrap_or(640)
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
        let size = params.size.unwrap_or_else(|| self.default_size());
        let (input, letterbox) = frame.to_input(size, self.model.max_stride() as u32)?;
        let input = match self.model.input_channels {
            Some(map) => remap_channels(&input, map),
            None => input,
        };
        let no = self.model.head().no();
        let (input_boxes, raw, uncertainty) = match &mut self.engine {
            Engine::Cpu(cpu) => run_cpu(&self.model, cpu, &input, params)?,
            Engine::Gpu { ctx, plans } => run_gpu(&self.model, ctx, plans, &input, params, no)?,
        };
        let detections = input_boxes
            .iter()
            .map(|b| {
                let m = letterbox.to_image(b);
                Detection { x1: m.x1, y1: m.y1, x2: m.x2, y2: m.y2, score: m.score, class: m.class, name: self.model.names[m.class].clone() }
            })
            .collect();
        Ok(Detections { detections, input_boxes, input, raw, letterbox, uncertainty })
    }
}

/// The input with its channels taken from `map` (a thermal-only detector reads `[2, 2, 2]`).
fn remap_channels(input: &Tensor, map: [usize; 3]) -> Tensor {
    let plane = input.shape()[2] * input.shape()[3];
    let d = input.data();
    let data = map.iter().flat_map(|&c| d[c * plane..(c + 1) * plane].iter().copied()).collect();
    Tensor::new(input.shape().to_vec(), data).expect("same shape")
}

type RunResult = (Vec<crate::post::Box2>, Option<Tensor>, Option<Uncertainty>);

fn run_cpu(model: &Model, cpu: &mut Cpu, input: &Tensor, params: &DetectParams) -> Result<RunResult> {
    let out = model.forward(cpu, input, &ForwardOptions { mc: params.mc })?;
    let boxes = nms(out.raw.data(), model.head().no(), &params.nms);
    let uncertainty = out.maps.map(|m| Uncertainty {
        main_mean: m.main_mean,
        main_var: m.main_var,
        aux_mean: m.aux_mean,
        aux_var: m.aux_var,
        fused: m.fused,
    });
    Ok((boxes, params.keep_raw.then_some(out.raw), uncertainty))
}

fn run_gpu(model: &Model, ctx: &GpuContext, plans: &mut PlanCache, input: &Tensor, params: &DetectParams, no: usize) -> Result<RunResult> {
    model.check_input(input.shape())?;
    let (h, w) = (input.shape()[2], input.shape()[3]);
    let req = PlanRequest { raw: params.keep_raw, maps: model.utm.is_some(), layers: vec![] };
    let key = PlanKey { h, w, samples: params.mc.map(|m| m.samples), req: req.clone() };
    let plan = plans.get_or_build(key, || Plan::build(ctx, model, h, w, &ForwardOptions { mc: params.mc }, &req))?;
    let seed = params.mc.map_or(0, |m| m.seed);
    let out = plan.run(ctx, input, seed, params.nms.conf)?;
    let boxes = nms(&out.candidates, no, &params.nms);
    let uncertainty = out.maps.map(|[main_mean, main_var, aux_mean, aux_var, fused]| Uncertainty { main_mean, main_var, aux_mean, aux_var, fused });
    Ok((boxes, out.raw, uncertainty))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(h: usize) -> PlanKey {
        PlanKey { h, w: 320, samples: None, req: PlanRequest { raw: false, maps: true, layers: vec![] } }
    }

    #[test]
    fn plan_cache_keeps_the_most_recent_plans() {
        let mut cache: PlanCache<usize> = PlanCache::default();
        let mut builds = 0;
        let mut get = |cache: &mut PlanCache<usize>, h| {
            *cache.get_or_build(key(h), || { builds += 1; Ok(h) }).unwrap()
        };
        for h in [256, 320, 256, 192, 128, 64] {
            assert_eq!(get(&mut cache, h), h);
        }
        // 256 was used again before 320, so 320 is the one dropped when 64 arrived.
        let kept: Vec<usize> = cache.0.iter().map(|(k, _)| k.h).collect();
        assert_eq!(kept, [64, 128, 192, 256]);
        assert_eq!(get(&mut cache, 192), 192);
        assert_eq!(get(&mut cache, 320), 320);
        assert_eq!(cache.0.iter().map(|(k, _)| k.h).collect::<Vec<_>>(), [320, 192, 64, 128]);
        assert_eq!(builds, 6);
        // A failed build keeps what was there.
        assert!(cache.get_or_build(key(1), || Err(UtmError::Gpu("no".into()))).is_err());
        assert_eq!(cache.0.len(), MAX_PLANS);
    }
}
