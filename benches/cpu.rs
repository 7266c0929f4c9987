//! The fast CPU backend on the three CPU rows of BENCHMARKS.md: the shipped UGF checkpoint at
//! 320x256 and UTM-s (the paper's width, seeded random weights) at 640x512, dropout off and with
//! T=5 MC dropout, warm frames (network and decode; NMS is the same on every backend). Threads:
//! `UTM_THREADS`, else every core. The reference, lavapipe, ONNX Runtime and PyTorch of the same
//! rows: `benches/ort_pytorch.py` (one run, the same cores).
//!
//! `cargo bench --bench cpu`

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use utm::backend::fast::FastCpu;
use utm::backend::Backend;
use utm::checkpoint::Checkpoint;
use utm::model::{ForwardOptions, McOptions, Model};
use utm::synthetic::{random_checkpoint, yolov5_meta};
use utm::Tensor;

fn input(w: usize, h: usize) -> Tensor {
    Tensor::new(vec![1, 3, h, w], (0..3 * h * w).map(|i| ((i * 31) % 255) as f32 / 255.0).collect()).unwrap()
}

fn bench(c: &mut Criterion) {
    let ugf = Model::load(&Checkpoint::from_bytes(utm::shipped::UTM_UGF).unwrap()).unwrap();
    let utm_s = Model::load(
        &Checkpoint::from_bytes(&random_checkpoint(yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence")), Some(5), 7).unwrap()).unwrap(),
    )
    .unwrap();
    let off = ForwardOptions::default();
    let mc = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 1 }) };
    let rows: [(&str, &Model, usize, usize, &ForwardOptions); 3] =
        [("shipped UGF 320x256", &ugf, 320, 256, &off), ("UTM-s 640x512", &utm_s, 640, 512, &off), ("UTM-s 640x512 MC T=5", &utm_s, 640, 512, &mc)];
    let mut fast = FastCpu::new(utm::detector::default_threads().unwrap()).unwrap();
    let mut g = c.benchmark_group(format!("fast {}", fast.name()));
    g.sample_size(10).warm_up_time(Duration::from_secs(2)).measurement_time(Duration::from_secs(8));
    for (name, model, w, h, opts) in rows {
        let x = input(w, h);
        g.bench_function(name, |b| {
            b.iter(|| {
                let out = model.forward(&mut fast, &x, opts).unwrap();
                fast.download(&out.raw).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
