//! `utm info`: what a checkpoint holds and what a frame costs.

use std::fmt::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use utm::checkpoint::Checkpoint;
use utm::gpu::tune::TuneMode;
use utm::gpu::{GpuContext, GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, Layer, McOptions, Model};

#[derive(Args)]
pub struct InfoArgs {
    /// Checkpoint (.safetensors; default: the shipped UTM checkpoint).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Input size WxH (multiples of 32) at which to count GFLOPs.
    #[arg(long, default_value = "640x512")]
    size: String,
    /// MC passes to count with dropout on (default: the checkpoint's dropout_T).
    #[arg(long)]
    samples: Option<usize>,
    /// Where to plan the GPU buffers: gpu, auto (when an adapter exists), or cpu / reference (skip).
    #[arg(long, default_value = "auto")]
    device: String,
}

fn parse_size(s: &str) -> Result<(usize, usize)> {
    let (w, h) = s.split_once('x').unwrap_or((s, s));
    let w: usize = w.trim().parse().with_context(|| format!("--size `{s}` is not WxH"))?;
    let h: usize = h.trim().parse().with_context(|| format!("--size `{s}` is not WxH"))?;
    Ok((w, h))
}

/// A table of `layers` under `title`.
fn print_layers(out: &mut String, title: &str, layers: &[Layer]) -> std::fmt::Result {
    writeln!(out, "{title}")?;
    writeln!(out, "  {:>3}  {:<12} {:>2}  {:>9}  {:<10} {:>5}", "idx", "from", "n", "params", "module", "c2")?;
    for l in layers {
        let from: Vec<String> = l
            .from
            .iter()
            .map(|s| match s {
                utm::model::Src::Input => "input".to_string(),
                utm::model::Src::Layer(j) => j.to_string(),
            })
            .collect();
        writeln!(out, "  {:>3}  {:<12} {:>2}  {:>9}  {:<10} {:>5}", l.index, from.join(","), l.n, l.params(), l.kind, l.c2)?;
    }
    Ok(())
}

pub fn run(a: InfoArgs) -> Result<()> {
    // The report goes to stdout in one go at the end (a closed pipe is then not an error), with
    // what was written before an error.
    let mut out = String::new();
    let result = report(&a, &mut out);
    crate::output::emit(&out)?;
    result
}

fn report(a: &InfoArgs, out: &mut String) -> Result<()> {
    let ckpt = match &a.weights {
        Some(p) => Checkpoint::from_file(p)?,
        None => Checkpoint::from_bytes(crate::weights::DEFAULT)?,
    };
    let model = Model::load(&ckpt)?;
    let (w, h) = parse_size(&a.size)?;
    let s = model.max_stride();
    if w == 0 || h == 0 || w % s != 0 || h % s != 0 {
        bail!("--size {w}x{h}: both sides must be positive multiples of {s}");
    }
    match &a.weights {
        Some(p) => writeln!(out, "checkpoint: {}", p.display())?,
        None => writeln!(out, "checkpoint: {}", crate::weights::DEFAULT_NAME)?,
    }
    if let Some(size) = model.imgsz {
        writeln!(out, "trained at letterbox size {size} (the default --size of detect and eval)")?;
    }
    if let Some(c) = model.input_channels {
        writeln!(out, "input channels {c:?} of the pseudo-RGB frame")?;
    }
    let cfg = &model.config;
    writeln!(
        out,
        "depth_multiple {}, width_multiple {}, {} classes ({}{})",
        cfg.depth_multiple,
        cfg.width_multiple,
        cfg.nc,
        model.names.iter().take(5).cloned().collect::<Vec<_>>().join(", "),
        if cfg.nc > 5 { ", ..." } else { "" }
    )?;
    match &model.utm {
        None => {
            writeln!(out, "model: plain YOLOv5 detector")?;
            print_layers(out, "layers:", &model.layers)?;
        }
        Some(u) => {
            writeln!(
                out,
                "model: UTM, fusion {} ({}), dropout p={} on layers {:?}, T={}",
                u.fusion_method,
                u.fusion.label(),
                u.dropout_rate,
                u.dropout_layers,
                u.dropout_t
            )?;
            if u.fused_scale != utm::checkpoint::FusedScale::None {
                writeln!(out, "fused feature scaled to the training size at every input size (fused_scale {})", u.fused_scale.name())?;
            }
            if let Some(m) = model.max_range {
                writeln!(out, "radar channel trained with depths scaled by max_range {m} m (a calibration should say the same)")?;
            }
            print_layers(out, "thermal branch (model.0-4, reads input channel 2):", &model.layers[..u.split])?;
            print_layers(out, "radar branch (aux_encoder.0-4, reads input channel 0):", &u.aux)?;
            print_layers(out, "neck and head (on the fused feature):", &model.layers[u.split..])?;
        }
    }
    writeln!(out, "parameters: {} (BatchNorm folded)", model.param_count())?;
    let det = model.frame_cost(h, w, &ForwardOptions::default())?;
    writeln!(out, "GFLOPs at {w}x{h}: {:.2} deterministic (one pass)", det.conv_flops as f64 / 1e9)?;
    if let Some(u) = &model.utm {
        let t = a.samples.unwrap_or(u.dropout_t);
        let mc = ForwardOptions { mc: Some(McOptions { samples: t, seed: 0 }) };
        let c = model.frame_cost(h, w, &mc)?;
        writeln!(
            out,
            "GFLOPs at {w}x{h}: {:.2} with MC dropout T={t} (layers before the first dropout once, the dropout layers batched)",
            c.conv_flops as f64 / 1e9
        )?;
    }
    gpu_report(out, &a.device, &model, h, w, a.samples)?;
    let unused = ckpt.unused_keys();
    writeln!(out, "unused keys ({}): {}", unused.len(), if unused.is_empty() { "none".into() } else { unused.join(", ") })?;
    Ok(())
}

/// The adapter and the GPU buffers a frame's plan allocates (weights, activations, uniforms,
/// readbacks), counted by the engine as it creates them.
fn gpu_report(out: &mut String, device: &str, model: &Model, h: usize, w: usize, samples: Option<usize>) -> Result<()> {
    let device: utm::Device = device.parse()?;
    if matches!(device, utm::Device::Cpu | utm::Device::Reference) {
        return Ok(());
    }
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) if device == utm::Device::Auto => {
            writeln!(out, "GPU: none ({e})")?;
            return Ok(());
        }
        Err(e) => return Err(e.into()),
    };
    writeln!(out, "GPU: {}", ctx.describe())?;
    let req = PlanRequest { raw: false, maps: model.utm.is_some(), layers: vec![], conv: None, ..Default::default() };
    let mut opts = vec![("deterministic".to_string(), ForwardOptions::default())];
    if let Some(u) = &model.utm {
        let t = samples.unwrap_or(u.dropout_t);
        opts.push((format!("MC dropout T={t}"), ForwardOptions { mc: Some(McOptions { samples: t, seed: 0 }) }));
    }
    for (name, o) in opts {
        let fresh = GpuContext::new()?;
        let plan = Plan::build(&fresh, model, &GpuWeights::for_model(model.uid), h, w, &o, &req)?;
        writeln!(out, "GPU buffers at {w}x{h}, {name}: {:.1} MB ({} dispatches per frame)", fresh.allocated_bytes() as f64 / 1e6, plan.dispatches())?;
        kernel_report(out, &fresh, &plan)?;
    }
    Ok(())
}

/// The kernel of each convolution shape of `plan`, with what the tuner measured for every candidate.
fn kernel_report(out: &mut String, ctx: &GpuContext, plan: &Plan) -> Result<()> {
    let picks = ctx.tuner.picks()?;
    let how = match (ctx.tuner.mode, ctx.tuner.path()) {
        (TuneMode::Off, _) => "UTM_TUNE=off: the adapter's fixed kernels".to_string(),
        (TuneMode::Measure, Some(p)) => format!("measured on this adapter, cached in {}", p.display()),
        (TuneMode::Measure, None) => "measured on this adapter (no cache directory)".to_string(),
    };
    writeln!(out, "  convolution kernels ({how}):")?;
    let mut seen = Vec::new();
    for step in &plan.steps {
        let Some(shape) = &step.shape else { continue };
        if seen.contains(shape) {
            continue;
        }
        seen.push(shape.clone());
        let times = picks.get(shape).map_or(String::new(), |p| {
            let mut t: Vec<(&String, &f64)> = p.micros.iter().collect();
            t.sort_by(|a, b| a.1.total_cmp(b.1));
            t.iter().map(|(k, us)| format!("{k} {:.0} us", us)).collect::<Vec<_>>().join(", ")
        });
        writeln!(out, "    {:<52} {:<11} {times}", shape, step.kernel.name())?;
    }
    Ok(())
}
