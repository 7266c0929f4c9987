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

mod output;
mod params;

pub use output::{Detection, Detections, MapKind, Uncertainty};
pub use params::{default_threads, DetectParams, Device, Mc};

use std::path::Path;
use web_time::Instant;

use crate::backend::cpu::Cpu;
use crate::backend::fast::FastCpu;
use crate::backend::Backend;
use crate::checkpoint::{Checkpoint, FusedScale};
use crate::error::{Result, UtmError};
use crate::gpu::kernels::Precision;
use crate::gpu::{GpuContext, GpuWeights, Plan, PlanRequest};
use crate::model::{ForwardOptions, McOptions, Model};
use crate::post::nms;
use crate::pre::{Calibration, Frame, InputSpec, Prepared};
use crate::profile::Profile;
use crate::tensor::Tensor;

/// Where a detector runs.
enum Engine {
    /// The CPU reference, the oracle.
    Reference(Cpu),
    /// The fast CPU backend.
    Fast(FastCpu),
    /// The model's weights are uploaded once and shared by its plans.
    Gpu { ctx: Box<GpuContext>, weights: GpuWeights, plans: PlanCache },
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

pub use crate::pre::MAX_SIZE;

/// The working memory a CPU frame may take unless told otherwise: `UTM_MEMORY_BUDGET` (bytes, or
/// with a K, M or G suffix), else half the machine's memory where it can be read, else 8 GiB.
pub fn default_memory_budget() -> Result<u64> {
    if let Ok(v) = std::env::var("UTM_MEMORY_BUDGET") {
        return parse_bytes(&v).ok_or_else(|| UtmError::setting("UTM_MEMORY_BUDGET", format!("`{v}` is not a size (e.g. 4G, 512M)")));
    }
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        let line = m.lines().find(|l| l.starts_with("MemTotal:"))?;
        line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kb| kb * 1024)
    });
    Ok(total.map_or(8 << 30, |t| t / 2))
}

/// `123`, `64K`, `512M`, `4G` (binary multiples) as bytes.
fn parse_bytes(s: &str) -> Option<u64> {
    let s = s.trim();
    let (num, shift) = match s.chars().last()?.to_ascii_uppercase() {
        'K' => (&s[..s.len() - 1], 10),
        'M' => (&s[..s.len() - 1], 20),
        'G' => (&s[..s.len() - 1], 30),
        _ => (s, 0),
    };
    num.trim().parse::<u64>().ok()?.checked_mul(1 << shift)
}

/// A loaded model bound to a backend.
pub struct Detector {
    model: Model,
    engine: Engine,
    notice: Option<String>,
    /// Bytes of working memory a CPU frame may take (checked before anything is allocated).
    memory_budget: u64,
    /// The last CPU input (h, w, MC passes) found to fit the budget: a stream of frames of one size
    /// is counted once, not every frame.
    fits_budget: Option<(usize, usize, Option<usize>)>,
}

impl Detector {
    /// Load a checkpoint file.
    pub fn from_file(path: &Path, device: Device) -> Result<Self> {
        Self::from_checkpoint(&Checkpoint::from_file(path)?, device)
    }

    /// The checkpoint at `path` (safetensors or `.pt`), or the shipped one when `path` is None:
    /// what every front end's "weights file, else the default" means.
    pub fn open(path: Option<&Path>, device: Device) -> Result<Self> {
        match path {
            Some(p) => Self::from_file(p, device),
            None => Self::shipped(device),
        }
    }

    /// The shipped UTM checkpoint ([`crate::shipped::UTM_UGF`]), built into the library.
    pub fn shipped(device: Device) -> Result<Self> {
        Self::from_bytes(crate::shipped::UTM_UGF, device)
    }

    /// Load a checkpoint held in memory.
    pub fn from_bytes(bytes: &[u8], device: Device) -> Result<Self> {
        Self::from_checkpoint(&Checkpoint::from_bytes(bytes)?, device)
    }

    fn from_checkpoint(ckpt: &Checkpoint, device: Device) -> Result<Self> {
        let model = Model::load(ckpt)?;
        let gpu = matches!(device, Device::Gpu | Device::Auto).then(open_gpu);
        Self::assemble(model, device, gpu)
    }

    /// [`Detector::from_bytes`] opening the GPU without blocking: how a browser builds one, where
    /// the adapter and device arrive as promises. `None` takes the shipped checkpoint.
    pub async fn from_bytes_async(bytes: Option<&[u8]>, device: Device) -> Result<Self> {
        let ckpt = Checkpoint::from_bytes(bytes.unwrap_or(crate::shipped::UTM_UGF))?;
        let model = Model::load(&ckpt)?;
        let gpu = match device {
            Device::Gpu | Device::Auto => Some(GpuContext::open(&gpu_options()).await),
            Device::Cpu | Device::Reference => None,
        };
        Self::assemble(model, device, gpu)
    }

    /// The detector of `model` on `device`; `gpu` is the opened context where `device` wants one.
    fn assemble(model: Model, device: Device, gpu: Option<Result<GpuContext>>) -> Result<Self> {
        let on_gpu = |ctx| Engine::Gpu { ctx: Box::new(ctx), weights: GpuWeights::for_model(model.uid), plans: PlanCache::default() };
        let threads = default_threads()?;
        let no_gpu = || UtmError::Internal("no GPU context was opened".into());
        let (engine, notice) = match device {
            Device::Cpu => (Engine::Fast(FastCpu::new(threads)?), None),
            Device::Reference => (Engine::Reference(Cpu::with_threads(threads)), None),
            Device::Gpu => (on_gpu(gpu.ok_or_else(no_gpu)??), None),
            // A software adapter (lavapipe, WARP) shares the CPU's cores: auto leaves it to --device gpu.
            Device::Auto => match gpu.ok_or_else(no_gpu)? {
                Ok(ctx) if ctx.info.device_type == wgpu::DeviceType::Cpu => {
                    let note = format!("only a software GPU adapter ({}) was found; running on the fast CPU backend (--device gpu forces it)", ctx.info.name);
                    (Engine::Fast(FastCpu::new(threads)?), Some(note))
                }
                Ok(ctx) => (on_gpu(ctx), None),
                Err(e) => (Engine::Fast(FastCpu::new(threads)?), Some(format!("{e}; running on the fast CPU backend"))),
            },
        };
        Ok(Detector { model, engine, notice, memory_budget: default_memory_budget()?, fits_budget: None })
    }

    /// The loaded model: its graph, class names and UTM settings.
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
            Engine::Reference(c) => c.name(),
            Engine::Fast(c) => c.name(),
            Engine::Gpu { ctx, .. } => ctx.describe(),
        }
    }

    /// The GPU context, when running on one.
    pub fn gpu(&self) -> Option<&GpuContext> {
        match &self.engine {
            Engine::Gpu { ctx, .. } => Some(ctx),
            Engine::Reference(_) | Engine::Fast(_) => None,
        }
    }

    /// Run the CPU backends on `threads` threads (at least 1; a GPU detector is unaffected).
    pub fn set_threads(&mut self, threads: usize) -> Result<()> {
        match &mut self.engine {
            Engine::Reference(c) => *c = Cpu::with_threads(threads),
            Engine::Fast(c) => *c = FastCpu::new(threads)?,
            Engine::Gpu { .. } => {}
        }
        Ok(())
    }

    /// A one-line note about the device choice (e.g. an `auto` fallback), if any.
    pub fn notice(&self) -> Option<&str> {
        self.notice.as_deref()
    }

    /// The letterbox size used when [`DetectParams::size`] is `None`: the checkpoint's `imgsz`, else 640.
    pub fn default_size(&self) -> u32 {
        self.model.imgsz.unwrap_or(640)
    }

    /// Bytes of working memory a CPU frame may take: frames that need more are refused with an error
    /// before anything is allocated.
    pub fn memory_budget(&self) -> u64 {
        self.memory_budget
    }

    /// Sets the working-memory budget of a CPU frame ([`Detector::memory_budget`]) to `bytes`.
    pub fn set_memory_budget(&mut self, bytes: u64) {
        self.memory_budget = bytes;
        self.fits_budget = None;
    }

    /// A warning when `size` is not the size this checkpoint was trained at and its fusion rule
    /// depends on the size (UGF's spatial softmax normalises over the positions) without the
    /// checkpoint scaling F to its training size (`fused_scale`), else None.
    pub fn size_warning(&self, size: Option<u32>) -> Option<String> {
        let utm = self.model.utm.as_ref().filter(|u| u.fusion.depends_on_size() && u.fused_scale == FusedScale::None)?;
        let trained = self.model.imgsz?;
        let stride = self.model.max_stride() as u32;
        let size = size.unwrap_or(trained);
        if !(stride..=MAX_SIZE).contains(&size) {
            return None; // refused by `detect` anyway
        }
        let size = size.div_ceil(stride) * stride;
        (size != trained).then(|| {
            format!(
                "this {} checkpoint was trained at size {trained}; its softmax over positions makes features depend on the input size, so results at {size} may not hold",
                utm.fusion.label()
            )
        })
    }

    /// A warning when `radar` (what the caller gave: "--radar", "the radar points") is handed to a
    /// checkpoint that reads the thermal channel only (a plain YOLOv5, TOD), else None: every
    /// front end says it in these words, so that nobody takes such detections for fused ones.
    pub fn radar_warning(&self, radar: &str) -> Option<String> {
        (!self.is_utm()).then(|| format!("this checkpoint reads the thermal channel only and ignores {radar} (a UTM checkpoint fuses the radar)"))
    }

    /// The depth in metres this checkpoint's radar channel was trained to read as 1.0 (its
    /// `max_range` metadata), where it declares one.
    pub fn max_range(&self) -> Option<f64> {
        self.model.max_range
    }

    /// A warning when `calib` scales depth otherwise than this checkpoint's radar channel was
    /// trained to read it (its `max_range`; [`Calibration::depth_scale_warning`]), else None.
    pub fn depth_warning(&self, calib: &Calibration) -> Option<String> {
        calib.depth_scale_warning(self.model.max_range?)
    }

    /// Check that a CPU frame of a `w x h` input fits the working-memory budget (a GPU plan checks
    /// its tensors against the device's limits when it is built).
    fn check_memory(&mut self, h: usize, w: usize, mc: Option<McOptions>) -> Result<()> {
        if matches!(self.engine, Engine::Gpu { .. }) {
            return Ok(());
        }
        let key = (h, w, mc.map(|m| m.samples));
        if self.fits_budget == Some(key) {
            return Ok(());
        }
        let cost = self.model.frame_cost(h, w, &ForwardOptions { mc })?;
        if cost.activation_bytes > self.memory_budget {
            let passes = mc.map_or(String::new(), |m| format!(" with {} MC passes", m.samples));
            return Err(UtmError::Input(format!(
                "a {w}x{h} frame{passes} needs {:.1} GB of working memory on the CPU, over the budget of {:.1} GB (UTM_MEMORY_BUDGET)",
                cost.activation_bytes as f64 / 1e9,
                self.memory_budget as f64 / 1e9
            )));
        }
        self.fits_budget = Some(key);
        Ok(())
    }

    /// What making this model's network input needs ([`InputSpec::prepare`]), for other threads.
    pub fn input_spec(&self) -> InputSpec {
        InputSpec {
            default_size: self.default_size(),
            stride: self.model.max_stride() as u32,
            channels: self.model.input_channels,
            radar: self.model.radar_resize,
        }
    }

    /// The checks of `params` every call makes before any work, and the MC passes it asks for.
    fn check_params(&self, params: &DetectParams) -> Result<Option<McOptions>> {
        params.nms.validate()?;
        self.mc_passes(params.mc)
    }

    /// The passes and seed `mc` runs on this checkpoint (None: dropout off); an error for a plain
    /// YOLOv5 model, which has no dropout layers.
    pub fn mc_passes(&self, mc: Mc) -> Result<Option<McOptions>> {
        let no_dropout = || UtmError::setting("mc", "MC dropout needs a UTM checkpoint; this one is a plain YOLOv5 detector");
        let samples = match mc {
            Mc::Off => return Ok(None),
            Mc::Checkpoint { .. } => self.model.utm.as_ref().ok_or_else(no_dropout)?.dropout_t,
            Mc::Samples { samples, .. } => {
                self.model.utm.as_ref().ok_or_else(no_dropout)?;
                samples
            }
        };
        if samples == 0 {
            return Err(UtmError::setting("samples", "MC dropout needs at least 1 sample"));
        }
        Ok(Some(McOptions { samples, seed: mc.seed() }))
    }

    /// Run the model on a frame.
    pub fn detect(&mut self, frame: &Frame, params: &DetectParams) -> Result<Detections> {
        let (prepared, mc) = self.network_input(frame, params)?;
        self.run_prepared(prepared, params, mc)
    }

    /// Run the model on a network input made by [`InputSpec::prepare`] (with this detector's
    /// [`Detector::input_spec`] and `params.size`).
    pub fn detect_prepared(&mut self, prepared: Prepared, params: &DetectParams) -> Result<Detections> {
        let mc = self.check_params(params)?;
        self.model.check_input(prepared.input.shape())?;
        let (h, w) = (prepared.input.shape()[2], prepared.input.shape()[3]);
        self.check_memory(h, w, mc)?;
        self.run_prepared(prepared, params, mc)
    }

    /// [`Detector::detect`] without blocking on the GPU's readback: what a browser calls (natively
    /// the same frame, ready when the GPU has finished).
    pub async fn detect_async(&mut self, frame: &Frame, params: &DetectParams) -> Result<Detections> {
        let (prepared, mc) = self.network_input(frame, params)?;
        let no = self.model.head().no();
        let result = match &mut self.engine {
            Engine::Gpu { ctx, weights, plans } => run_gpu(&self.model, ctx, weights, plans, &prepared.input, params, mc, no).await?,
            Engine::Reference(_) | Engine::Fast(_) => return self.run_prepared(prepared, params, mc),
        };
        Ok(self.detections(prepared, result))
    }

    fn run_prepared(&mut self, prepared: Prepared, params: &DetectParams, mc: Option<McOptions>) -> Result<Detections> {
        let no = self.model.head().no();
        let result = match &mut self.engine {
            Engine::Reference(cpu) => run_cpu(&self.model, cpu, &prepared.input, params, mc)?,
            Engine::Fast(fast) => run_fast(&self.model, fast, &prepared.input, params, mc)?,
            Engine::Gpu { ctx, weights, plans } => crate::gpu::block_on(run_gpu(&self.model, ctx, weights, plans, &prepared.input, params, mc, no))?,
        };
        Ok(self.detections(prepared, result))
    }

    /// The boxes of a run in the frame's pixels, with what else it produced.
    fn detections(&self, prepared: Prepared, (input_boxes, raw, uncertainty): RunResult) -> Detections {
        let Prepared { input, letterbox } = prepared;
        let detections = input_boxes
            .iter()
            .map(|b| {
                let m = letterbox.to_image(b);
                Detection { x1: m.x1, y1: m.y1, x2: m.x2, y2: m.y2, score: m.score, class_id: m.class, name: self.model.names[m.class].clone() }
            })
            .collect();
        Detections { detections, input_boxes, input, raw, letterbox, uncertainty }
    }
}

/// The GPU context a blocking constructor opens (natively; a browser opens one only asynchronously).
fn open_gpu() -> Result<GpuContext> {
    #[cfg(not(target_arch = "wasm32"))]
    return GpuContext::new();
    #[cfg(target_arch = "wasm32")]
    Err(UtmError::Backend("in a browser the GPU opens asynchronously: build the detector with Detector::from_bytes_async".into()))
}

/// How a context keeps what it learns: natively the user's cache and `UTM_TUNE`; in a browser
/// nothing is kept and nothing measured (a trial run would have to block).
fn gpu_options() -> crate::gpu::GpuOptions {
    if cfg!(target_arch = "wasm32") {
        crate::gpu::GpuOptions { cache_dir: None, tune: crate::gpu::tune::TuneMode::Off }
    } else {
        crate::gpu::GpuOptions::from_env()
    }
}

impl Detector {
    /// The checked network input of `frame`: sizes and working memory are checked before the
    /// letterboxed picture is allocated.
    fn network_input(&mut self, frame: &Frame, params: &DetectParams) -> Result<(Prepared, Option<McOptions>)> {
        let mc = self.check_params(params)?;
        let spec = self.input_spec();
        let size = spec.size(params.size);
        spec.check_size(frame, size)?;
        let (h, w) = spec.input_hw(frame, size);
        self.check_memory(h, w, mc)?;
        Ok((spec.prepare(frame, params.size)?, mc))
    }

    /// The time of every step of `frame` with `params`, the least of `reps` runs after a warm-up:
    /// each GPU dispatch of its plan ([`crate::gpu::Plan::profile`]) or each op of the fast CPU
    /// backend. An input error on the CPU reference, which is not written for speed.
    pub fn profile(&mut self, frame: &Frame, params: &DetectParams, reps: usize) -> Result<Profile> {
        let (prepared, mc) = self.network_input(frame, params)?;
        let input = prepared.input;
        match &mut self.engine {
            Engine::Gpu { ctx, weights, plans } => {
                let plan = gpu_plan(&self.model, ctx, weights, plans, &input, params, mc)?;
                plan.profile(ctx, &input, params.mc.seed(), params.nms.conf, reps)
            }
            Engine::Fast(fast) => profile_fast(&self.model, fast, &input, params, mc, reps),
            Engine::Reference(_) => Err(UtmError::Input("the profiler times the GPU and the fast CPU backend; this detector runs on the CPU reference".into())),
        }
    }
}

type RunResult = (Vec<crate::post::Box2>, Option<Tensor>, Option<Uncertainty>);

/// A frame on a CPU backend: the network, its outputs as host tensors (`host`), NMS.
fn run_on_cpu<B: Backend>(
    model: &Model, b: &mut B, input: &Tensor, params: &DetectParams, mc: Option<McOptions>, host: impl Fn(&B, B::Tensor) -> Result<Tensor>,
) -> Result<RunResult> {
    if params.precision != Precision::F32 {
        return Err(UtmError::setting("precision", "the CPU backends compute f32 only; f16 runs on a GPU (--device gpu)"));
    }
    let out = model.forward(b, input, &ForwardOptions { mc })?;
    let raw = host(b, out.raw)?;
    let boxes = nms(raw.data(), model.head().no(), &params.nms);
    let maps = out.maps.map(|m| m.try_map(|t| host(b, t))).transpose()?;
    Ok((boxes, params.keep_raw.then_some(raw), maps.map(Uncertainty::from)))
}

fn run_cpu(model: &Model, cpu: &mut Cpu, input: &Tensor, params: &DetectParams, mc: Option<McOptions>) -> Result<RunResult> {
    run_on_cpu(model, cpu, input, params, mc, |_, t| Ok(t))
}

fn run_fast(model: &Model, fast: &mut FastCpu, input: &Tensor, params: &DetectParams, mc: Option<McOptions>) -> Result<RunResult> {
    run_on_cpu(model, fast, input, params, mc, |f, t| f.download(&t))
}

fn profile_fast(model: &Model, fast: &mut FastCpu, input: &Tensor, params: &DetectParams, mc: Option<McOptions>, reps: usize) -> Result<Profile> {
    run_fast(model, fast, input, params, mc)?;
    let (mut steps, mut frame_seconds) = (Vec::new(), f64::INFINITY);
    for _ in 0..reps.max(1) {
        fast.record();
        let t0 = Instant::now();
        run_fast(model, fast, input, params, mc)?;
        frame_seconds = frame_seconds.min(t0.elapsed().as_secs_f64());
        let run = fast.recorded();
        if steps.is_empty() {
            steps = run;
        } else {
            for (kept, s) in steps.iter_mut().zip(run) {
                kept.seconds = kept.seconds.min(s.seconds);
            }
        }
    }
    Ok(Profile { adapter: fast.name(), clock: crate::profile::Clock::Ops, steps, frame_seconds })
}

/// The plan of `input`'s size and `params`, built (and its convolutions tuned) the first time.
fn gpu_plan<'p>(
    model: &Model, ctx: &GpuContext, weights: &GpuWeights, plans: &'p mut PlanCache, input: &Tensor, params: &DetectParams, mc: Option<McOptions>,
) -> Result<&'p Plan> {
    model.check_input(input.shape())?;
    let (h, w) = (input.shape()[2], input.shape()[3]);
    let req = PlanRequest { raw: params.keep_raw, maps: model.utm.is_some(), layers: vec![], conv: None, precision: params.precision };
    let key = PlanKey { h, w, samples: mc.map(|m| m.samples), req: req.clone() };
    plans.get_or_build(key, || Plan::build(ctx, model, weights, h, w, &ForwardOptions { mc }, &req))
}

#[allow(clippy::too_many_arguments)]
async fn run_gpu(
    model: &Model, ctx: &GpuContext, weights: &GpuWeights, plans: &mut PlanCache, input: &Tensor, params: &DetectParams, mc: Option<McOptions>, no: usize,
) -> Result<RunResult> {
    let plan = gpu_plan(model, ctx, weights, plans, input, params, mc)?;
    let seed = mc.map_or(0, |m| m.seed);
    let out = plan.run_async(ctx, input, seed, params.nms.conf).await?;
    let boxes = nms(&out.candidates, no, &params.nms);
    Ok((boxes, out.raw, out.maps.map(Uncertainty::from)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_sizes_parse() {
        assert_eq!(parse_bytes("123"), Some(123));
        assert_eq!(parse_bytes("4G"), Some(4 << 30));
        assert_eq!(parse_bytes(" 512m "), Some(512 << 20));
        assert_eq!(parse_bytes("lots"), None);
        assert_eq!(parse_bytes("99999999999G"), None);
    }

    fn key(h: usize) -> PlanKey {
        PlanKey { h, w: 320, samples: None, req: PlanRequest { raw: false, maps: true, layers: vec![], conv: None, precision: Precision::F32 } }
    }

    #[test]
    fn plan_cache_keeps_the_most_recent_plans() {
        let mut cache: PlanCache<usize> = PlanCache::default();
        let mut builds = 0;
        let mut get = |cache: &mut PlanCache<usize>, h| {
            *cache
                .get_or_build(key(h), || {
                    builds += 1;
                    Ok(h)
                })
                .unwrap()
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
