//! `utm info`: what a checkpoint holds and what a frame costs.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use utm::backend::cost::frame_cost;
use utm::checkpoint::Checkpoint;
use utm::gpu::{GpuContext, Plan, PlanRequest};
use utm::model::{ForwardOptions, Layer, McOptions, Model};

thread_local! {
    /// The report, written to stdout in one go at the end (a closed pipe is then not an error).
    static OUT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

macro_rules! outln {
    ($($arg:tt)*) => {
        OUT.with(|o| {
            let mut o = o.borrow_mut();
            o.push_str(&format!($($arg)*));
            o.push('\n');
        })
    };
}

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
    /// Where to plan the GPU buffers: gpu, auto (when an adapter exists) or cpu (skip).
    #[arg(long, default_value = "auto")]
    device: String,
}

fn parse_size(s: &str) -> Result<(usize, usize)> {
    let (w, h) = s.split_once('x').unwrap_or((s, s));
    let w: usize = w.trim().parse().with_context(|| format!("--size `{s}` is not WxH"))?;
    let h: usize = h.trim().parse().with_context(|| format!("--size `{s}` is not WxH"))?;
    Ok((w, h))
}

fn print_layers(title: &str, layers: &[Layer]) {
    outln!("{title}");
    outln!("  {:>3}  {:<12} {:>2}  {:>9}  {:<10} {:>5}", "idx", "from", "n", "params", "module", "c2");
    for l in layers {
        let from: Vec<String> = l
            .from
            .iter()
            .map(|s| match s {
                utm::model::Src::Input => "input".to_string(),
                utm::model::Src::Layer(j) => j.to_string(),
            })
            .collect();
        outln!("  {:>3}  {:<12} {:>2}  {:>9}  {:<10} {:>5}", l.index, from.join(","), l.n, l.params(), l.kind, l.c2);
    }
}

pub fn run(a: InfoArgs) -> Result<()> {
    let result = report(a);
    crate::output::emit(&OUT.with(|o| o.take()))?;
    result
}

fn report(a: InfoArgs) -> Result<()> {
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
        Some(p) => outln!("checkpoint: {}", p.display()),
        None => outln!("checkpoint: {}", crate::weights::DEFAULT_NAME),
    }
    if let Some(size) = model.imgsz {
        outln!("trained at letterbox size {size} (the default --size of detect and eval)");
    }
    if let Some(c) = model.input_channels {
        outln!("input channels {c:?} of the pseudo-RGB frame");
    }
    let cfg = &model.config;
    outln!("depth_multiple {}, width_multiple {}, {} classes ({}{})", cfg.depth_multiple, cfg.width_multiple, cfg.nc,
        model.names.iter().take(5).cloned().collect::<Vec<_>>().join(", "), if cfg.nc > 5 { ", ..." } else { "" });
    match &model.utm {
        None => {
            outln!("model: plain YOLOv5 detector");
            print_layers("layers:", &model.layers);
        }
        Some(u) => {
            outln!(
                "model: UTM, fusion {} ({}), dropout p={} on layers {:?}, T={}",
                u.fusion_method, u.fusion.label(), u.dropout_rate, u.dropout_layers, u.dropout_t
            );
            print_layers("thermal branch (model.0-4, reads input channel 2):", &model.layers[..u.split]);
            print_layers("radar branch (aux_encoder.0-4, reads input channel 0):", &u.aux);
            print_layers("neck and head (on the fused feature):", &model.layers[u.split..]);
        }
    }
    outln!("parameters: {} (BatchNorm folded)", model.param_count());
    let det = frame_cost(&model, h, w, &ForwardOptions::default())?;
    outln!("GFLOPs at {w}x{h}: {:.2} deterministic (one pass)", det.conv_flops as f64 / 1e9);
    if let Some(u) = &model.utm {
        let t = a.samples.unwrap_or(u.dropout_t);
        let mc = ForwardOptions { mc: Some(McOptions { samples: t, seed: 0 }) };
        let c = frame_cost(&model, h, w, &mc)?;
        outln!(
            "GFLOPs at {w}x{h}: {:.2} with MC dropout T={t} (layers before the first dropout once, the dropout layers batched)",
            c.conv_flops as f64 / 1e9
        );
    }
    gpu_report(&a.device, &model, h, w, a.samples)?;
    let unused = ckpt.unused_keys();
    outln!("unused keys ({}): {}", unused.len(), if unused.is_empty() { "none".into() } else { unused.join(", ") });
    Ok(())
}

/// The adapter and the GPU buffers a frame's plan allocates (weights, activations, uniforms,
/// readbacks), counted by the engine as it creates them.
fn gpu_report(device: &str, model: &Model, h: usize, w: usize, samples: Option<usize>) -> Result<()> {
    let device: utm::Device = device.parse()?;
    if device == utm::Device::Cpu {
        return Ok(());
    }
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) if device == utm::Device::Auto => {
            outln!("GPU: none ({e})");
            return Ok(());
        }
        Err(e) => return Err(e.into()),
    };
    outln!("GPU: {}", ctx.describe());
    let req = PlanRequest { raw: false, maps: model.utm.is_some(), layers: vec![] };
    let mut opts = vec![("deterministic".to_string(), ForwardOptions::default())];
    if let Some(u) = &model.utm {
        let t = samples.unwrap_or(u.dropout_t);
        opts.push((format!("MC dropout T={t}"), ForwardOptions { mc: Some(McOptions { samples: t, seed: 0 }) }));
    }
    for (name, o) in opts {
        let fresh = GpuContext::new()?;
        let plan = Plan::build(&fresh, model, h, w, &o, &req)?;
        outln!(
            "GPU buffers at {w}x{h}, {name}: {:.1} MB ({} dispatches per frame)",
            fresh.allocated_bytes() as f64 / 1e6,
            plan.dispatches()
        );
    }
    Ok(())
}
