//! Per-kernel GPU benchmarks at the shapes of UTM-s (the paper's YOLOv5s width) at 640x512, with
//! the plain matrix multiply they are compared with. Throughput is printed as FLOP/s
//! ("elem/s" = FLOP/s) for compute kernels and bytes/s for memory-bound ones; every timing waits
//! for the GPU. The group name carries the adapter.
//!
//! `cargo bench --bench kernels`

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use utm::backend::{Backend, Epilogue, SoftmaxAxis};
use utm::gpu::{GpuContext, Recorder, Steps};
use utm::backend::{Conv2d, ConvId};
use utm::Tensor;

fn filled(shape: &[usize]) -> Tensor {
    let n: usize = shape.iter().product();
    Tensor::new(shape.to_vec(), (0..n).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect()).unwrap()
}

fn conv_block(c1: usize, c2: usize, k: usize, s: usize) -> Conv2d {
    Conv2d { id: ConvId(0), name: format!("bench {c1}->{c2} k{k} s{s}"), c1, c2, k, s, p: if k == 6 { 2 } else { k / 2 }, act: true, weight: filled(&[c2 * c1 * k * k]).into_data(), bias: vec![0.01; c2] }
}

fn time(ctx: &GpuContext, steps: &Steps, iters: u64) -> Duration {
    let start = Instant::now();
    for _ in 0..iters {
        steps.submit_and_wait(ctx).expect("GPU run");
    }
    start.elapsed()
}

fn bench(c: &mut Criterion) {
    let ctx = match GpuContext::new() {
        Ok(ctx) => ctx,
        Err(e) => {
            eprintln!("skipping GPU kernel benchmarks: {e}");
            return;
        }
    };
    let mut g = c.benchmark_group(format!("kernels on {}", ctx.describe()));
    g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    // (label, batch, c1, c2, h, w, k, s): UTM-s layers at 640x512.
    let convs = [
        ("conv 6x6 s2 1->32 @640x512", 1, 1, 32, 512, 640, 6, 2),
        ("conv 3x3 s2 32->64 @320x256", 1, 32, 64, 256, 320, 3, 2),
        ("conv 3x3 64->64 @80x64 T=5", 5, 64, 64, 64, 80, 3, 1),
        ("conv 1x1 128->128 @80x64 T=5", 5, 128, 128, 64, 80, 1, 1),
        ("conv 1x1 512->256 @20x16", 1, 512, 256, 16, 20, 1, 1),
    ];
    for (label, n, c1, c2, h, w, k, s) in convs {
        let cb = conv_block(c1, c2, k, s);
        let (oh, ow) = cb.out_hw(h, w).unwrap();
        let mut rec = Recorder::new(&ctx).unwrap();
        let x = rec.constant("x", &filled(&[n, c1, h, w])).unwrap();
        rec.conv(&x, &cb, Epilogue::default()).unwrap();
        let steps = Steps::from_recorder(rec, &[]).unwrap();
        g.throughput(Throughput::Elements(2 * (n * c1 * k * k * c2 * oh * ow) as u64));
        g.bench_function(label, |b| b.iter_custom(|iters| time(&ctx, &steps, iters)));
    }
    for (m, k, n) in [(128, 1152, 5120), (256, 512, 1280)] {
        let mut rec = Recorder::new(&ctx).unwrap();
        let a = rec.constant("a", &filled(&[m, k])).unwrap();
        let b = rec.constant("b", &filled(&[k, n])).unwrap();
        utm::gpu::matmul::record(&mut rec, &a, &b).unwrap();
        let steps = Steps::from_recorder(rec, &[]).unwrap();
        g.throughput(Throughput::Elements(2 * (m * k * n) as u64));
        g.bench_function(format!("matmul {m}x{k} * {k}x{n}"), |bch| bch.iter_custom(|iters| time(&ctx, &steps, iters)));
    }
    let shape = [5, 128, 64, 80];
    let bytes = 4 * shape.iter().product::<usize>() as u64;
    type Op = fn(&mut Recorder, &utm::gpu::GpuTensor);
    let memory: [(&str, u64, Op); 4] = [
        ("maxpool 5x5 (1,256,16,20)", 2 * bytes / 20, |r, x| {
            let _ = r.max_pool(x, 5);
        }),
        ("sigmoid (5,128,64,80)", 2 * bytes, |r, x| {
            let _ = r.sigmoid(x);
        }),
        ("mean_var T=5 (5,128,64,80)", bytes + 2 * bytes / 5, |r, x| {
            let _ = r.mean_var(x);
        }),
        ("softmax_hw (5,128,64,80)", 2 * bytes, |r, x| {
            let _ = r.softmax(x, SoftmaxAxis::Spatial);
        }),
    ];
    for (label, moved, op) in memory {
        let mut rec = Recorder::new(&ctx).unwrap();
        let input = if label.starts_with("maxpool") { filled(&[1, 256, 16, 20]) } else { filled(&shape) };
        let x = rec.constant("x", &input).unwrap();
        op(&mut rec, &x);
        let steps = Steps::from_recorder(rec, &[]).unwrap();
        g.throughput(Throughput::Bytes(moved));
        g.bench_function(label, |b| b.iter_custom(|iters| time(&ctx, &steps, iters)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
