//! Warm frame latency of the fast CPU backend (and, with `--reference`, the CPU reference) on one
//! checkpoint, the least and the median of several frames: a first look before the criterion
//! benchmark, and the utm side of `benches/ort_pytorch.py`'s comparison.
//!
//! `cargo run --release --example cpu_frame -- CHECKPOINT|utm-s WxH [T] [frames] [--reference]`
//! (`utm-s`: the paper's width with seeded random weights; T > 1 runs MC dropout with T passes;
//! threads: `UTM_THREADS`, else every core).

use std::time::Instant;

use utm::backend::cpu::Cpu;
use utm::backend::fast::FastCpu;
use utm::backend::Backend;
use utm::checkpoint::Checkpoint;
use utm::model::{ForwardOptions, McOptions, Model};
use utm::synthetic::{random_checkpoint, yolov5_meta};
use utm::Tensor;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let reference = args.iter().any(|a| a == "--reference");
    let args: Vec<&String> = args.iter().filter(|a| *a != "--reference").collect();
    let Some(which) = args.first() else { anyhow::bail!("usage: cpu_frame CHECKPOINT|utm-s WxH [T] [frames] [--reference]") };
    let (w, h) = args.get(1).and_then(|s| s.split_once('x')).map_or(Ok((640, 512)), |(w, h)| Ok::<_, anyhow::Error>((w.parse()?, h.parse()?)))?;
    let t: usize = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let frames: usize = args.get(3).map_or(Ok(10), |s| s.parse())?;
    let bytes = if which.as_str() == "utm-s" {
        random_checkpoint(yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence")), Some(5), 7)?
    } else {
        std::fs::read(which)?
    };
    let model = Model::load(&Checkpoint::from_bytes(&bytes)?)?;
    let opts = ForwardOptions { mc: (t > 1).then_some(McOptions { samples: t, seed: 1 }) };
    let gflop = model.frame_cost(h, w, &opts)?.conv_flops as f64 / 1e9;
    let x = Tensor::new(vec![1, 3, h, w], (0..3 * h * w).map(|i| ((i * 31) % 255) as f32 / 255.0).collect())?;
    println!("{which} {w}x{h} T={t}: {gflop:.2} GFLOP a frame, {frames} warm frames");
    let threads = utm::detector::default_threads()?;
    let mut fast = FastCpu::new(threads)?;
    let name = fast.name();
    report(&name, gflop, frames, || {
        let out = model.forward(&mut fast, &x, &opts)?;
        fast.download(&out.raw)?;
        Ok(())
    })?;
    if reference {
        let mut cpu = Cpu::with_threads(threads);
        let name = format!("reference {}", cpu.name());
        report(&name, gflop, frames.min(3), || model.forward(&mut cpu, &x, &opts).map(|_| ()))?;
    }
    Ok(())
}

/// Run `frame` once to warm up, then `frames` times; print the least and the median.
fn report(name: &str, gflop: f64, frames: usize, mut frame: impl FnMut() -> utm::Result<()>) -> anyhow::Result<()> {
    frame()?;
    let mut times = Vec::with_capacity(frames);
    for _ in 0..frames.max(1) {
        let t0 = Instant::now();
        frame()?;
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let (best, median) = (times[0], times[times.len() / 2]);
    println!("{name:<36} best {:>8.1} ms  median {:>8.1} ms  {:>6.2} GFLOP/s (best)", best * 1e3, median * 1e3, gflop / best);
    Ok(())
}
