//! End-to-end frame latency: plain YOLOv5s, UTM-s deterministic and UTM-s with T=5 MC dropout
//! (the paper's YOLOv5s width: depth 0.33, width 0.5, one class; seeded random weights), at
//! 640x512 and at 160x128, on the GPU (upload, one submit, candidate readback, NMS) and on the CPU
//! reference. Group names carry the device. `UTM_BENCH_SIZES=160x128` limits the sizes.
//!
//! `cargo bench --bench end_to_end`

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use utm::backend::cpu::Cpu;
use utm::backend::Backend;
use utm::checkpoint::Checkpoint;
use utm::gpu::{GpuContext, GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::post::{nms, NmsParams};
use utm::synthetic::{random_checkpoint, yolov5_meta};
use utm::Tensor;

fn model(fusion: Option<&str>) -> Model {
    let aux = fusion.map(|_| 5);
    let bytes = random_checkpoint(yolov5_meta(0.33, 0.5, 1, fusion), aux, 7).unwrap();
    Model::load(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap()
}

fn sizes() -> Vec<(usize, usize)> {
    let spec = std::env::var("UTM_BENCH_SIZES").unwrap_or_else(|_| "640x512,160x128".into());
    spec.split(',').filter_map(|s| s.split_once('x')).filter_map(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?))).collect()
}

fn bench(c: &mut Criterion) {
    let plain = model(None);
    let utm = model(Some("spatial_variance_self_guidence"));
    let mc = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 1 }) };
    let configs: [(&str, &Model, ForwardOptions); 3] =
        [("yolov5s", &plain, ForwardOptions::default()), ("utm-s deterministic", &utm, ForwardOptions::default()), ("utm-s mc T=5", &utm, mc)];
    let gpu = GpuContext::new().map_err(|e| eprintln!("no GPU for the end-to-end benchmark: {e}")).ok();
    for (w, h) in sizes() {
        let x = Tensor::new(vec![1, 3, h, w], (0..3 * h * w).map(|i| ((i * 31) % 255) as f32 / 255.0).collect()).unwrap();
        if let Some(ctx) = &gpu {
            let mut g = c.benchmark_group(format!("end to end {w}x{h} on {}", ctx.describe()));
            g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(5));
            for (name, m, opts) in &configs {
                let req = PlanRequest { raw: false, maps: m.utm.is_some(), layers: vec![], conv: None, ..Default::default() };
                let plan = Plan::build(ctx, m, &GpuWeights::for_model(m.uid), h, w, opts, &req).unwrap();
                g.bench_function(*name, |b| {
                    b.iter(|| {
                        let out = plan.run(ctx, &x, 1, NmsParams::DETECT.conf).unwrap();
                        nms(&out.candidates, m.head().no(), &NmsParams::DETECT)
                    })
                });
            }
            g.finish();
        }
        let mut cpu = Cpu::default();
        let mut g = c.benchmark_group(format!("end to end {w}x{h} on {}", cpu.name()));
        g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(5));
        for (name, m, opts) in &configs {
            g.bench_function(*name, |b| {
                b.iter(|| {
                    let out = m.forward(&mut cpu, &x, opts).unwrap();
                    nms(out.raw.data(), m.head().no(), &NmsParams::DETECT)
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
