//! The layer graph of a YOLOv5 v6 config (docs/model.md section 2): one [`Layer`] per yaml row, built with
//! the width and depth multiples, its inputs resolved, and run over any backend.

use serde_json::Value;

use crate::backend::Conv2d;
use crate::backend::{Backend, Epilogue};
use crate::checkpoint::{LayerSpec, ModelConfig, Vars};
use crate::error::{Result, UtmError};
use crate::model::blocks::{load_conv, LayerDropout, Sppf, C3};
use crate::model::detect::Detect;

/// Where a layer's input comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Src {
    /// The network (or branch) input.
    Input,
    /// The output of layer `j`.
    Layer(usize),
}

/// What a layer computes.
#[derive(Clone, Debug)]
pub enum Module {
    /// YOLOv5's `Conv`: convolution with BatchNorm folded in, then SiLU.
    Conv(Conv2d),
    /// YOLOv5's `C3`, the CSP bottleneck block.
    C3(Box<C3>),
    /// `SPPF`: spatial pyramid pooling, fast.
    Sppf(Sppf),
    /// `nn.Upsample(None, 2, 'nearest')`: nearest-neighbour upsampling by 2.
    Upsample,
    /// `Concat(1)`: channel concatenation of the inputs in `from` order.
    Concat,
    /// The Detect head; always the last layer.
    Detect(Detect),
}

/// One row of the graph.
#[derive(Clone, Debug)]
pub struct Layer {
    /// The layer's 0-based index: its row in `backbone` followed by `head`.
    pub index: usize,
    /// The inputs, resolved (several for Concat and Detect).
    pub from: Vec<Src>,
    /// Repeats after the depth multiple (C3 bottlenecks).
    pub n: usize,
    /// The yaml module name, for display.
    pub kind: String,
    /// What the layer computes, with its folded weights.
    pub module: Module,
    /// Output channels.
    pub c2: usize,
    /// Output stride relative to the input.
    pub stride: usize,
}

impl Layer {
    /// Run the layer on its inputs (in `from` order).
    pub fn forward<B: Backend>(&self, b: &mut B, xs: &[&B::Tensor], d: Option<&LayerDropout>) -> Result<B::Tensor> {
        match &self.module {
            Module::Conv(c) => b.conv(xs[0], c, Epilogue { dropout: d.map(|d| d.at(0)), residual: None }),
            Module::C3(c) => c.forward(b, xs[0], d),
            Module::Sppf(s) => s.forward(b, xs[0], d),
            Module::Upsample => b.upsample2(xs[0]),
            Module::Concat => b.concat(xs),
            Module::Detect(h) => h.forward(b, xs),
        }
    }

    /// [`Layer::convs`], to number them.
    pub fn convs_mut(&mut self) -> Vec<&mut Conv2d> {
        match &mut self.module {
            Module::Conv(c) => vec![c],
            Module::C3(c) => c.convs_mut(),
            Module::Sppf(s) => vec![&mut s.cv1, &mut s.cv2],
            Module::Detect(h) => h.convs.iter_mut().collect(),
            Module::Upsample | Module::Concat => vec![],
        }
    }

    /// Every convolution of the layer in module order.
    pub fn convs(&self) -> Vec<&Conv2d> {
        match &self.module {
            Module::Conv(c) => vec![c],
            Module::C3(c) => c.convs(),
            Module::Sppf(s) => vec![&s.cv1, &s.cv2],
            Module::Detect(h) => h.convs.iter().collect(),
            Module::Upsample | Module::Concat => vec![],
        }
    }

    /// Stored parameters: the weights and biases of its convolutions (as folded), plus the Detect
    /// anchors.
    pub fn params(&self) -> usize {
        let mut n: usize = self.convs().iter().map(|c| c.params()).sum();
        if let Module::Detect(h) = &self.module {
            n += h.spec.anchors.len();
        }
        n
    }
}

/// `ceil(x / 8) * 8`, YOLOv5's `make_divisible`.
fn make_divisible(x: f64) -> usize {
    ((x / 8.0).ceil() * 8.0) as usize
}

fn arg_usize(i: usize, args: &[Value], at: usize, default: Option<usize>) -> Result<usize> {
    match args.get(at) {
        None | Some(Value::Null) => default.ok_or_else(|| UtmError::config(Some(i), format!("argument {at} missing"))),
        Some(v) => v.as_u64().map(|x| x as usize).ok_or_else(|| UtmError::config(Some(i), format!("argument {at} = {v} is not a non-negative integer"))),
    }
}

/// What building a layer needs to know about the graph so far.
pub struct BuildCtx<'a> {
    /// The model config being built.
    pub cfg: &'a ModelConfig,
    /// Output channels of layers 0..i.
    pub ch: &'a [usize],
    /// Output strides of layers 0..i.
    pub strides: &'a [usize],
    /// Channels of the network input.
    pub in_ch: usize,
}

impl BuildCtx<'_> {
    fn resolve(&self, i: usize, f: i64) -> Result<Src> {
        let j = if f < 0 { i as i64 + f } else { f };
        if f == -1 && i == 0 {
            return Ok(Src::Input);
        }
        if j < 0 || j >= i as i64 {
            return Err(UtmError::config(Some(i), format!("input {f} does not name an earlier layer")));
        }
        Ok(Src::Layer(j as usize))
    }

    fn channels(&self, s: Src) -> usize {
        match s {
            Src::Input => self.in_ch,
            Src::Layer(j) => self.ch[j],
        }
    }

    fn stride(&self, s: Src) -> usize {
        match s {
            Src::Input => 1,
            Src::Layer(j) => self.strides[j],
        }
    }
}

/// Build layer `i` from its spec, loading its weights under `vars` (`model.{i}` or `aux_encoder.{i}`).
pub fn build_layer(ctx: &BuildCtx, i: usize, spec: &LayerSpec, vars: &Vars) -> Result<Layer> {
    let from = spec.from.iter().map(|f| ctx.resolve(i, *f)).collect::<Result<Vec<_>>>()?;
    let cfg = ctx.cfg;
    let n = if spec.number > 1 { (spec.number as f64 * cfg.depth_multiple).round_ties_even().max(1.0) as usize } else { 1 };
    let c1 = ctx.channels(from[0]);
    let s_in = ctx.stride(from[0]);
    let a = &spec.args;
    let width = |at: usize| -> Result<usize> { Ok(make_divisible(arg_usize(i, a, at, None)? as f64 * cfg.width_multiple)) };
    if n > 1 && spec.module != "C3" {
        return Err(UtmError::config(Some(i), format!("repeated {} (number {}) is not supported", spec.module, spec.number)));
    }
    let single = |what: &str| -> Result<()> {
        if from.len() != 1 {
            Err(UtmError::config(Some(i), format!("{what} takes one input")))
        } else {
            Ok(())
        }
    };
    let (module, c2, stride) = match spec.module.as_str() {
        "Conv" => {
            single("Conv")?;
            let c2 = width(0)?;
            let k = arg_usize(i, a, 1, Some(1))?;
            let s = arg_usize(i, a, 2, Some(1))?;
            let p = arg_usize(i, a, 3, Some(k / 2))?;
            if a.len() > 4 || k == 0 || s == 0 {
                return Err(UtmError::config(Some(i), format!("Conv arguments {a:?} are not supported (groups, dilation)")));
            }
            (Module::Conv(load_conv(vars, c1, c2, k, s, p)?), c2, s_in * s)
        }
        "C3" => {
            single("C3")?;
            let c2 = width(0)?;
            let shortcut = match a.get(1) {
                None => true,
                Some(v) => v.as_bool().ok_or_else(|| UtmError::config(Some(i), format!("C3 shortcut {v} is not a bool")))?,
            };
            (Module::C3(Box::new(C3::load(vars, c1, c2, n, shortcut)?)), c2, s_in)
        }
        "SPPF" => {
            single("SPPF")?;
            let c2 = width(0)?;
            let k = arg_usize(i, a, 1, Some(5))?;
            if k % 2 == 0 {
                return Err(UtmError::config(Some(i), format!("SPPF kernel {k} must be odd")));
            }
            (Module::Sppf(Sppf::load(vars, c1, c2, k)?), c2, s_in)
        }
        "nn.Upsample" | "Upsample" => {
            single("Upsample")?;
            let scale = a.get(1).and_then(Value::as_f64);
            let mode = a.get(2).and_then(Value::as_str).unwrap_or("nearest");
            if scale != Some(2.0) || mode != "nearest" || !s_in.is_multiple_of(2) {
                return Err(UtmError::config(Some(i), format!("only nearest x2 upsampling is supported, got {a:?}")));
            }
            (Module::Upsample, c1, s_in / 2)
        }
        "Concat" => {
            if a.first().and_then(Value::as_i64).unwrap_or(1) != 1 {
                return Err(UtmError::config(Some(i), "Concat only along channels (dimension 1)"));
            }
            if from.iter().any(|s| ctx.stride(*s) != s_in) {
                return Err(UtmError::config(Some(i), "Concat inputs have different strides"));
            }
            (Module::Concat, from.iter().map(|s| ctx.channels(*s)).sum(), s_in)
        }
        "Detect" => {
            let c_in: Vec<usize> = from.iter().map(|s| ctx.channels(*s)).collect();
            let strides: Vec<f32> = from.iter().map(|s| ctx.stride(*s) as f32).collect();
            let head = Detect::load(vars, &c_in, cfg.nc, cfg.anchors_per_level(i, from.len())?, strides)?;
            let no = head.no();
            (Module::Detect(head), no, 0)
        }
        other => return Err(UtmError::config(Some(i), format!("module `{other}` is not supported"))),
    };
    Ok(Layer { index: i, from, n, kind: spec.module.clone(), module, c2, stride })
}

/// Run `layers` in order; `outputs[j]` holds layer j's output (None where it is not kept). Each
/// layer's ops are scoped `{prefix}.{index}` (the checkpoint's key prefix of the layer).
pub fn run_layers<B: Backend>(
    b: &mut B, prefix: &str, layers: &[Layer], input: &B::Tensor, outputs: &mut Vec<Option<B::Tensor>>, dropout: &dyn Fn(usize) -> Option<LayerDropout>,
) -> Result<()> {
    for layer in layers {
        b.scope(&format!("{prefix}.{}", layer.index));
        let ys = {
            let mut xs = Vec::with_capacity(layer.from.len());
            for s in &layer.from {
                xs.push(match *s {
                    Src::Input => input,
                    Src::Layer(j) => outputs
                        .get(j)
                        .and_then(Option::as_ref)
                        .ok_or_else(|| UtmError::config(Some(layer.index), format!("input layer {j} is not available here")))?,
                });
            }
            layer.forward(b, &xs, dropout(layer.index).as_ref())?
        };
        if outputs.len() <= layer.index {
            outputs.resize_with(layer.index + 1, || None);
        }
        outputs[layer.index] = Some(ys);
    }
    Ok(())
}

/// The inputs of `layer` from its branch's input and outputs.
fn layer_inputs<'t, T>(layer: &Layer, input: &'t T, outputs: &'t [Option<T>]) -> Result<Vec<&'t T>> {
    layer
        .from
        .iter()
        .map(|s| match *s {
            Src::Input => Ok(input),
            Src::Layer(j) => {
                outputs.get(j).and_then(Option::as_ref).ok_or_else(|| UtmError::config(Some(layer.index), format!("input layer {j} is not available here")))
            }
        })
        .collect()
}

/// The two UTM branches, layer by layer: where both branches' layer i is a convolution or a C3,
/// the pair is one backend op ([`Backend::conv_pair`], [`Backend::csp_pair`]: a GPU runs each as
/// grouped dispatches), else each layer runs on its own. Each pair is scoped `{p0}.{i}+{p1}.{i}`.
pub fn run_branch_pair<B: Backend>(
    b: &mut B, prefixes: [&str; 2], layers: [&[Layer]; 2], inputs: [&B::Tensor; 2], outputs: [&mut Vec<Option<B::Tensor>>; 2],
    dropout: [&dyn Fn(usize) -> Option<LayerDropout>; 2],
) -> Result<()> {
    let [out0, out1] = outputs;
    if layers[0].len() != layers[1].len() {
        run_layers(b, prefixes[0], layers[0], inputs[0], out0, dropout[0])?;
        return run_layers(b, prefixes[1], layers[1], inputs[1], out1, dropout[1]);
    }
    for (l0, l1) in layers[0].iter().zip(layers[1]) {
        b.scope(&format!("{}.{}+{}.{}", prefixes[0], l0.index, prefixes[1], l1.index));
        let (d0, d1) = (dropout[0](l0.index), dropout[1](l1.index));
        let ys = {
            let (x0, x1) = (layer_inputs(l0, inputs[0], out0)?, layer_inputs(l1, inputs[1], out1)?);
            match (&l0.module, &l1.module) {
                (Module::Conv(c0), Module::Conv(c1)) => {
                    let e = |d: &Option<LayerDropout>| Epilogue { dropout: d.as_ref().map(|d| d.at(0)), residual: None };
                    b.conv_pair([x0[0], x1[0]], [c0, c1], [e(&d0), e(&d1)])?
                }
                (Module::C3(c0), Module::C3(c1)) => match b.csp_pair([x0[0], x1[0]], [c0, c1], [&c0.drops(d0.as_ref()), &c1.drops(d1.as_ref())])? {
                    Some(ys) => ys,
                    None => [c0.forward(b, x0[0], d0.as_ref())?, c1.forward(b, x1[0], d1.as_ref())?],
                },
                _ => [l0.forward(b, &x0, d0.as_ref())?, l1.forward(b, &x1, d1.as_ref())?],
            }
        };
        let [y0, y1] = ys;
        for (outputs, layer, y) in [(&mut *out0, l0, y0), (&mut *out1, l1, y1)] {
            if outputs.len() <= layer.index {
                outputs.resize_with(layer.index + 1, || None);
            }
            outputs[layer.index] = Some(y);
        }
    }
    Ok(())
}
