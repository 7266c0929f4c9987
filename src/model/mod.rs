//! The model: a plain YOLOv5 detector or UTM (two Bayesian feature extractors, fusion, the shared
//! neck and head), built from a checkpoint and run over any [`Backend`].
//!
//! UTM forward (docs/model.md section 3): the main branch reads input channel 2 (thermal), the auxiliary
//! branch channel 0 (radar), each through its own layers `0..split`. With Monte-Carlo dropout on, the
//! dropout layers run as a batch of T passes; everything before the first dropout convolution runs
//! once. Each branch is reduced to a mean and an unbiased variance, the fusion rule combines them into
//! F, and F replaces layer `split - 1`'s output for the rest of the graph.

pub mod blocks;
pub mod detect;
pub mod fusion;
pub mod graph;

pub use blocks::{load_conv, load_plain, LayerDropout, BN_EPS};
pub use detect::Detect;
pub use fusion::Fusion;
pub use graph::{Layer, Module, Src};

use crate::backend::cost::{Cost, CostCounter};
use crate::backend::{Backend, ConvId};
use crate::checkpoint::{Checkpoint, FusedScale, Metadata, ModelConfig, Vars};
use crate::error::{Result, UtmError};
use crate::pre::letterbox::RadarResize;
use crate::tensor::Tensor;
use graph::{build_layer, run_branch_pair, run_layers, BuildCtx};

/// The input channel each UTM branch reads: thermal for the main branch, radar for the auxiliary one.
pub const MAIN_CHANNEL: usize = 2;
/// The input channel the auxiliary (radar) UTM branch reads.
pub const AUX_CHANNEL: usize = 0;

/// The two-branch part of a UTM model.
#[derive(Clone, Debug)]
pub struct Utm {
    /// `aux_encoder.0..split`: the radar feature extractor (layer 0 reads one channel).
    pub aux: Vec<Layer>,
    /// Number of feature-extractor layers per branch (5 for the paper's model).
    pub split: usize,
    /// The fusion rule, with its convolutions where it has them.
    pub fusion: Fusion,
    /// The checkpoint's `fusion_method`.
    pub fusion_method: String,
    /// MC dropout rate `p`, in [0, 1) (the checkpoint's `dropout_rate`).
    pub dropout_rate: f32,
    /// 0-based layers, each below `split`, whose convolutions get MC dropout (`dropout_on_layer`).
    pub dropout_layers: Vec<usize>,
    /// The checkpoint's number of passes T.
    pub dropout_t: usize,
    /// How F follows the input size (`fused_scale` metadata).
    pub fused_scale: FusedScale,
}

/// A loaded model.
#[derive(Clone, Debug)]
pub struct Model {
    /// Unique per [`Model::load`] call (clones share it): what the weights a backend uploads for this
    /// model are bound to, so another model's weights can never be used by mistake.
    pub uid: u64,
    /// The model yaml (`config` metadata).
    pub config: ModelConfig,
    /// `model.*`; for UTM, `layers[..split]` is the main (thermal) branch with a one-channel layer 0.
    pub layers: Vec<Layer>,
    /// The two-branch part; `None` for a plain YOLOv5 detector.
    pub utm: Option<Utm>,
    /// The class names, `nc` of them (`names` metadata, else `class0`, `class1`, ...).
    pub names: Vec<String>,
    /// The training letterbox size from the `imgsz` metadata, if any.
    pub imgsz: Option<u32>,
    /// The pseudo-RGB channels feeding a plain detector's inputs (`input_channels` metadata).
    pub input_channels: Option<[usize; 3]>,
    /// How the letterbox resizes the radar channel (`radar_resize` metadata, UTM only).
    pub radar_resize: RadarResize,
    /// The depth in metres the radar channel was trained to read as 1.0 (`max_range` metadata, UTM only).
    pub max_range: Option<f64>,
    /// Checkpoint keys no module used.
    pub unused_keys: Vec<String>,
}

/// Monte-Carlo dropout at test time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McOptions {
    /// Number of passes T (at least 1).
    pub samples: usize,
    /// Seed of the dropout masks (docs/model.md section 3, the dropout mask).
    pub seed: u32,
}

/// What a forward should do beyond the deterministic default.
#[derive(Clone, Copy, Debug, Default)]
pub struct ForwardOptions {
    /// `Some`: dropout on in the checkpoint's dropout layers; `None`: dropout off, one pass.
    pub mc: Option<McOptions>,
}

pub use crate::backend::ops::UtmMaps;

/// The result of a forward.
pub struct ForwardOutput<T> {
    /// Decoded Detect output (1, rows, 5 + nc) in input pixels.
    pub raw: T,
    /// `layers[i]`: output of layer i (for UTM: main-branch outputs below the split, F at `split - 1`).
    pub layers: Vec<Option<T>>,
    /// Both branches' mean and variance and F (after `fused_scale`); `None` for a plain detector.
    pub maps: Option<UtmMaps<T>>,
}

impl Model {
    /// Build the model a checkpoint describes, validating every tensor it needs.
    pub fn load(ckpt: &Checkpoint) -> Result<Self> {
        let meta = ckpt.metadata()?;
        let cfg = meta.config.clone();
        let split = aux_split(ckpt)?;
        let root = ckpt.vars();
        let layers = build_graph(&cfg, &root.pp("model"), split.is_some())?;
        check_strides(&meta, &layers)?;
        let utm = match split {
            None => None,
            Some(split) => Some(build_utm(&cfg, &meta, &root, &layers, split)?),
        };
        let names = class_names(&meta, cfg.nc)?;
        let radar_resize = match meta.radar_resize.as_deref() {
            None => RadarResize::default(),
            Some(name) => RadarResize::from_name(name)
                .ok_or_else(|| UtmError::Metadata { key: "radar_resize".into(), reason: format!("`{name}` is not {}", RadarResize::NAMES.join(" or ")) })?,
        };
        let (imgsz, input_channels, max_range) = (meta.imgsz, meta.input_channels, meta.max_range);
        static NEXT_UID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        let uid = NEXT_UID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut model = Model { uid, config: cfg, layers, utm, names, imgsz, input_channels, radar_resize, max_range, unused_keys: ckpt.unused_keys() };
        model.number_convs();
        Ok(model)
    }

    /// Give every convolution its [`ConvId`]: its place in module order over the main layers, the
    /// auxiliary branch and the fusion.
    fn number_convs(&mut self) {
        let utm = self.utm.as_mut();
        let (aux, fusion) = match utm {
            Some(u) => (u.aux.iter_mut().collect::<Vec<_>>(), u.fusion.convs_mut()),
            None => (Vec::new(), Vec::new()),
        };
        let convs = self.layers.iter_mut().chain(aux).flat_map(Layer::convs_mut).chain(fusion);
        for (i, c) in convs.enumerate() {
            c.id = ConvId(i as u32);
        }
    }

    /// The Detect head (the last layer).
    pub fn head(&self) -> &Detect {
        match self.layers.last().map(|l| &l.module) {
            Some(Module::Detect(h)) => h,
            _ => unreachable!("build_graph ends every model with Detect"),
        }
    }

    /// The largest stride: input sizes must be multiples of it.
    pub fn max_stride(&self) -> usize {
        self.head().spec.strides.iter().fold(1.0f32, |a, b| a.max(*b)) as usize
    }

    /// Parameters as the engine holds them (BatchNorm folded).
    pub fn param_count(&self) -> usize {
        let aux: usize = self.utm.iter().flat_map(|u| u.aux.iter()).map(Layer::params).sum();
        let fusion: usize = self.utm.iter().flat_map(|u| u.fusion.convs()).map(|c| c.params()).sum();
        self.layers.iter().map(Layer::params).sum::<usize>() + aux + fusion
    }

    /// What one frame of `h x w` costs as the engine runs it (FLOPs, activation bytes, largest tensor),
    /// found by running the model over the counting backend: no tensor is allocated.
    pub fn frame_cost(&self, h: usize, w: usize, opts: &ForwardOptions) -> Result<Cost> {
        let shape = vec![1, self.config.ch, h, w];
        self.check_input(&shape)?;
        let mut counter = CostCounter::default();
        let xs = counter.input(shape);
        self.forward_from(&mut counter, xs, (h, w), opts)?;
        Ok(counter.cost)
    }

    /// Check that `input` is (1, ch, H, W) with H and W positive multiples of the largest stride.
    pub fn check_input(&self, shape: &[usize]) -> Result<()> {
        let s = self.max_stride();
        match *shape {
            [1, c, h, w] if c == self.config.ch && h > 0 && w > 0 && h % s == 0 && w % s == 0 => Ok(()),
            _ => Err(UtmError::Input(format!("model input must be (1, {}, H, W) with H and W positive multiples of {s}, got {shape:?}", self.config.ch))),
        }
    }

    /// The forward pass (docs/model.md sections 2-4).
    pub fn forward<B: Backend>(&self, b: &mut B, input: &Tensor, opts: &ForwardOptions) -> Result<ForwardOutput<B::Tensor>> {
        self.check_input(input.shape())?;
        let xs = b.upload(input)?;
        let s = input.shape();
        self.forward_from(b, xs, (s[2], s[3]), opts)
    }

    /// The forward pass from an `h x w` input already on the backend (checked by the caller).
    pub fn forward_from<B: Backend>(&self, b: &mut B, xs: B::Tensor, (h, w): (usize, usize), opts: &ForwardOptions) -> Result<ForwardOutput<B::Tensor>> {
        if opts.mc.is_some_and(|m| m.samples == 0) {
            return Err(UtmError::setting("samples", "MC dropout needs at least 1 sample"));
        }
        let mut outputs = Vec::with_capacity(self.layers.len());
        let Some(utm) = &self.utm else {
            run_layers(b, "model", &self.layers, &xs, &mut outputs, &|_| None)?;
            let raw = outputs.last().cloned().flatten().expect("Detect output");
            return Ok(ForwardOutput { raw, layers: outputs, maps: None });
        };
        b.scope("input");
        let main_in = b.take_channel(&xs, MAIN_CHANNEL)?;
        let aux_in = b.take_channel(&xs, AUX_CHANNEL)?;
        let drop = |branch: u32| {
            move |layer: usize| {
                let mc = opts.mc?;
                utm.dropout_layers.contains(&layer).then_some(LayerDropout { seed: mc.seed, branch, layer, p: utm.dropout_rate, passes: mc.samples })
            }
        };
        let mut aux_outputs = Vec::with_capacity(utm.split);
        let (drop_main, drop_aux) = (drop(0), drop(1));
        run_branch_pair(
            b,
            ["model", "aux_encoder"],
            [&self.layers[..utm.split], &utm.aux],
            [&main_in, &aux_in],
            [&mut outputs, &mut aux_outputs],
            [&drop_main, &drop_aux],
        )?;
        let last = utm.split - 1;
        b.scope("fusion");
        let mut maps = utm.fusion.fuse(b, outputs[last].as_ref().expect("branch output"), aux_outputs[last].as_ref().expect("branch output"))?;
        let gain = utm.fused_scale.factor((h, w), self.imgsz);
        if gain != 1.0 {
            maps.fused = b.scale(&maps.fused, gain)?;
        }
        outputs[last] = Some(maps.fused.clone());
        run_layers(b, "model", &self.layers[utm.split..], &xs, &mut outputs, &|_| None)?;
        let raw = outputs.last().cloned().flatten().expect("Detect output");
        Ok(ForwardOutput { raw, layers: outputs, maps: Some(maps) })
    }
}

/// `Some(split)` for a UTM checkpoint: one more than the largest `aux_encoder.{i}` index.
fn aux_split(ckpt: &Checkpoint) -> Result<Option<usize>> {
    let mut split = None;
    for key in ckpt.keys() {
        if let Some(rest) = key.strip_prefix("aux_encoder.") {
            let i: usize =
                rest.split('.').next().and_then(|s| s.parse().ok()).ok_or_else(|| UtmError::config(None, format!("key `{key}` has no layer index")))?;
            split = Some(split.unwrap_or(0).max(i + 1));
        }
    }
    Ok(split)
}

/// Layers `0..count` of the config under `vars` (`model` or `aux_encoder`); with `one_channel_input`
/// layer 0 reads one channel (a UTM branch).
fn build_layers(cfg: &ModelConfig, count: usize, vars: &Vars, one_channel_input: bool) -> Result<Vec<Layer>> {
    let mut layers: Vec<Layer> = Vec::with_capacity(count);
    let (mut ch, mut strides) = (Vec::new(), Vec::new());
    for (i, spec) in cfg.layers[..count].iter().enumerate() {
        let ctx = BuildCtx { cfg, ch: &ch, strides: &strides, in_ch: cfg.ch };
        let mut layer = build_layer(&ctx, i, spec, &vars.pp(i))?;
        if one_channel_input && i == 0 {
            layer = one_channel(layer)?;
        }
        ch.push(layer.c2);
        strides.push(layer.stride);
        layers.push(layer);
    }
    Ok(layers)
}

/// Build `model.*` from the config; checks it ends with Detect.
fn build_graph(cfg: &ModelConfig, vars: &Vars, utm: bool) -> Result<Vec<Layer>> {
    let layers = build_layers(cfg, cfg.layers.len(), vars, utm)?;
    match layers.last().map(|l| &l.module) {
        Some(Module::Detect(_)) => {}
        _ => return Err(UtmError::config(None, "the last layer must be Detect")),
    }
    if layers[..layers.len() - 1].iter().any(|l| matches!(l.module, Module::Detect(_))) {
        return Err(UtmError::config(None, "Detect must be the last layer only"));
    }
    Ok(layers)
}

/// A branch's layer 0 reads one channel repeated three times: sum its weights over the inputs.
fn one_channel(mut layer: Layer) -> Result<Layer> {
    match &mut layer.module {
        Module::Conv(c) => {
            *c = c.summed_over_inputs();
            Ok(layer)
        }
        _ => Err(UtmError::config(None, format!("UTM branches must start with Conv, layer 0 is {}", layer.kind))),
    }
}

/// The auxiliary branch, fusion and dropout settings; validates that the branches are chains.
fn build_utm(cfg: &ModelConfig, meta: &Metadata, root: &Vars, layers: &[Layer], split: usize) -> Result<Utm> {
    let um = meta
        .utm
        .clone()
        .ok_or_else(|| UtmError::Metadata { key: "fusion_method".into(), reason: "missing in a UTM checkpoint (it has aux_encoder.* keys)".into() })?;
    if split >= layers.len() {
        return Err(UtmError::config(None, format!("aux_encoder has {split} layers, the model only {}", layers.len())));
    }
    let chain = |l: &Layer| l.from.len() == 1 && (l.index == 0 || l.from[0] == Src::Layer(l.index - 1));
    if let Some(l) = layers[..split].iter().find(|l| !chain(l)) {
        return Err(UtmError::config(Some(l.index), "a feature-extractor layer must take the previous layer"));
    }
    for l in &layers[split..] {
        if l.from.iter().any(|s| matches!(s, Src::Layer(j) if *j + 1 < split) || *s == Src::Input) {
            return Err(UtmError::config(Some(l.index), "reads inside the feature extractor"));
        }
    }
    if let Some(bad) = um.dropout_on_layer.iter().find(|l| **l >= split) {
        return Err(UtmError::Metadata {
            key: "dropout_on_layer".into(),
            reason: format!("layer {bad} is outside the feature extractor (layers 0..{})", split - 1),
        });
    }
    let aux = build_layers(cfg, split, &root.pp("aux_encoder"), true)?;
    let fusion = Fusion::load(&um.fusion_method, root, layers[split - 1].c2)?;
    if um.fused_scale != FusedScale::None && !fusion.depends_on_size() {
        return Err(UtmError::Metadata {
            key: "fused_scale".into(),
            reason: format!("`{}` is for fusions with a softmax over positions, not {}", um.fused_scale.name(), fusion.label()),
        });
    }
    Ok(Utm {
        aux,
        split,
        fusion,
        fusion_method: um.fusion_method,
        dropout_rate: um.dropout_rate,
        dropout_layers: um.dropout_on_layer,
        dropout_t: um.dropout_t,
        fused_scale: um.fused_scale,
    })
}

/// A stored `stride` must agree with the graph's.
fn check_strides(meta: &Metadata, layers: &[Layer]) -> Result<()> {
    let Some(Module::Detect(h)) = layers.last().map(|l| &l.module) else { return Ok(()) };
    if let Some(s) = &meta.stride
        && s != &h.spec.strides
    {
        return Err(UtmError::Metadata { key: "stride".into(), reason: format!("{s:?} disagrees with the graph's {:?}", h.spec.strides) });
    }
    Ok(())
}

fn class_names(meta: &Metadata, nc: usize) -> Result<Vec<String>> {
    match &meta.names {
        None => Ok((0..nc).map(|i| format!("class{i}")).collect()),
        Some(n) if n.len() == nc => Ok(n.clone()),
        Some(n) => Err(UtmError::Metadata { key: "names".into(), reason: format!("{} names for {nc} classes", n.len()) }),
    }
}
