//! Warm frame latency of UTM-s (random weights, the paper's YOLOv5s width) on the CPU reference and
//! on the GPU with each convolution design and with the tuner's picks (the plan's build time
//! includes measuring shapes not in the cache yet), in one run so the figures compare. Quicker than the
//! criterion benchmark, for a first look on a new adapter.
//!
//! `cargo run --release --example frame_time -- [WxH] [T] [frames]` (default 640x512, T=5, 3 frames)

use std::time::Instant;

use utm::backend::cpu::Cpu;
use utm::backend::Backend;
use utm::checkpoint::Checkpoint;
use utm::gpu::kernels::{ConvFamily, Precision};
use utm::gpu::{GpuContext, GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::synthetic::{random_checkpoint, yolov5_meta};
use utm::Tensor;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (w, h) = args.first().and_then(|s| s.split_once('x')).map_or(Ok((640, 512)), |(w, h)| Ok::<_, anyhow::Error>((w.parse()?, h.parse()?)))?;
    let t: usize = args.get(1).map_or(Ok(5), |s| s.parse())?;
    let frames: usize = args.get(2).map_or(Ok(3), |s| s.parse())?;
    let bytes = random_checkpoint(yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence")), Some(5), 7)?;
    let model = Model::load(&Checkpoint::from_bytes(&bytes)?)?;
    let opts = ForwardOptions { mc: (t > 1).then_some(McOptions { samples: t, seed: 1 }) };
    let gflop = model.frame_cost(h, w, &opts)?.conv_flops as f64 / 1e9;
    let x = Tensor::new(vec![1, 3, h, w], (0..3 * h * w).map(|i| ((i * 31) % 255) as f32 / 255.0).collect())?;
    println!("UTM-s {w}x{h} T={t}: {gflop:.2} GFLOP a frame (as the engine computes it), {frames} warm frames each");
    let mut cpu = Cpu::default();
    model.forward(&mut cpu, &x, &opts)?;
    let t0 = Instant::now();
    for _ in 0..frames {
        model.forward(&mut cpu, &x, &opts)?;
    }
    let s = t0.elapsed().as_secs_f64() / frames as f64;
    println!("{:<40} {:>8.1} ms  {:>6.2} GFLOP/s", cpu.name(), s * 1e3, gflop / s);
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => {
            println!("no GPU: {e}");
            return Ok(());
        }
    };
    let weights = GpuWeights::for_model(model.uid);
    // Each fixed design at f32 (`UTM_FRAME_FIXED=0` skips them), then the tuner's picks at f32 and,
    // where the adapter has SHADER_F16, at f16.
    let fixed = std::env::var("UTM_FRAME_FIXED").as_deref() != Ok("0");
    let mut runs: Vec<(Option<ConvFamily>, Precision)> = if fixed { ConvFamily::ALL.map(|f| (Some(f), Precision::F32)).to_vec() } else { vec![] };
    runs.push((None, Precision::F32));
    if ctx.has_f16() {
        runs.push((None, Precision::F16));
    }
    for (conv, precision) in runs {
        let req = PlanRequest { raw: false, maps: true, layers: vec![], conv, precision };
        let t0 = Instant::now();
        let plan = Plan::build(&ctx, &model, &weights, h, w, &opts, &req)?;
        let built = t0.elapsed().as_secs_f64();
        plan.run(&ctx, &x, 1, 0.25)?;
        let t0 = Instant::now();
        for _ in 0..frames {
            plan.run(&ctx, &x, 1, 0.25)?;
        }
        let s = t0.elapsed().as_secs_f64() / frames as f64;
        let design = conv.map_or("tuned".to_string(), |f| format!("{f:?}")) + if precision == Precision::F16 { " f16" } else { "" };
        let name = format!("{} {design} ({} dispatches)", ctx.info.name, plan.dispatches());
        println!("{name:<40} {:>8.1} ms  {:>6.2} GFLOP/s  (plan built in {built:.2} s)", s * 1e3, gflop / s);
    }
    Ok(())
}
