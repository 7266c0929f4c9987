//! Per-kernel GPU benchmarks at the shapes of UTM-s (the paper's YOLOv5s width) at 640x512, and
//! the yardstick they are judged by: the best plain matrix multiply this adapter runs, found in the
//! same run by trying the workgroup-memory tiling and register-tiled vec4 variants.
//!
//! First a table (GPU time of each dispatch, least of 3 runs after a warm-up: timestamp queries
//! where the adapter has them): every matmul variant, each convolution with the kernel the tuner
//! picks for it and its rate as a share of the best matmul, then a whole UTM-s 640x512 T=5 frame
//! (FLOPs as `utm info` counts them). Then criterion timings of the same convolutions, the
//! matmuls and the memory-bound kernels ("elem/s" = FLOP/s for compute kernels, bytes/s for the
//! rest); every timing waits for the GPU. Group names carry the adapter.
//!
//! `cargo bench --bench kernels` (`UTM_BENCH_TABLE_ONLY=1`: the table alone)

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use utm::backend::{Backend, Conv2d, ConvId, Epilogue, SoftmaxAxis};
use utm::checkpoint::Checkpoint;
use utm::gpu::kernels::{ConvChoice, Kernel};
use utm::gpu::timing::{clock_of, time_steps, Clock};
use utm::gpu::{matmul, GpuContext, GpuWeights, Plan, PlanRequest, Recorder, RecorderOptions, Steps};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::synthetic::{random_checkpoint, yolov5_meta};
use utm::Tensor;

fn filled(shape: &[usize]) -> Tensor {
    let n: usize = shape.iter().product();
    Tensor::new(shape.to_vec(), (0..n).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect()).unwrap()
}

fn conv_block(c1: usize, c2: usize, k: usize, s: usize) -> Conv2d {
    Conv2d {
        id: ConvId(0),
        name: format!("bench {c1}->{c2} k{k} s{s}"),
        c1,
        c2,
        k,
        s,
        p: if k == 6 { 2 } else { k / 2 },
        act: true,
        weight: filled(&[c2 * c1 * k * k]).into_data(),
        bias: vec![0.01; c2],
    }
}

/// (label, batch, c1, c2, h, w, k, s).
type ConvCase = (&'static str, usize, usize, usize, usize, usize, usize, usize);

/// The main convolution shapes of UTM-s at 640x512.
const CONVS: [ConvCase; 5] = [
    ("conv 6x6 s2 1->32 @640x512 (layer 0)", 1, 1, 32, 512, 640, 6, 2),
    ("conv 3x3 s2 32->64 @320x256", 1, 32, 64, 256, 320, 3, 2),
    ("conv 3x3 64->64 @80x64 T=5", 5, 64, 64, 64, 80, 3, 1),
    ("conv 1x1 128->128 @80x64 T=5", 5, 128, 128, 64, 80, 1, 1),
    ("conv 1x1 512->256 @20x16", 1, 512, 256, 16, 20, 1, 1),
];

/// (m, k, n) of the yardstick products: the 3x3 64->64 T=5 shape as a GEMM, and a smaller one.
const MATMULS: [(usize, usize, usize); 2] = [(128, 1152, 5120), (256, 512, 1280)];

/// A convolution of `CONVS` recorded with the tuner's kernel: (steps, FLOPs, kernel).
fn conv_steps(ctx: &GpuContext, i: usize) -> (Steps, u64, Kernel) {
    let (_, n, c1, c2, h, w, k, s) = CONVS[i];
    let cb = conv_block(c1, c2, k, s);
    let (oh, ow) = cb.out_hw(h, w).unwrap();
    let mut rec = Recorder::with(ctx, RecorderOptions { conv: ConvChoice::Tuned, ..RecorderOptions::for_adapter(ctx) }).unwrap();
    let x = rec.constant("x", &filled(&[n, c1, h, w])).unwrap();
    rec.conv(&x, &cb, Epilogue::default()).unwrap();
    let kernel = rec.step_layouts()[0].0;
    (Steps::from_recorder(rec, &[]).unwrap(), 2 * (n * c1 * k * k * c2 * oh * ow) as u64, kernel)
}

fn matmul_steps(ctx: &GpuContext, (m, k, n): (usize, usize, usize), kernel: Kernel) -> Steps {
    let mut rec = Recorder::new(ctx).unwrap();
    let a = rec.constant("a", &filled(&[m, k])).unwrap();
    let b = rec.constant("b", &filled(&[k, n])).unwrap();
    matmul::record(&mut rec, &a, &b, kernel).unwrap();
    Steps::from_recorder(rec, &[]).unwrap()
}

/// GFLOP/s of `steps` (one dispatch): least GPU time of 3 runs after a warm-up.
fn rate(ctx: &GpuContext, steps: &Steps, flops: u64) -> f64 {
    time_steps(ctx, &steps.steps, 1).unwrap();
    let t: f64 = time_steps(ctx, &steps.steps, 3).unwrap().iter().sum();
    flops as f64 / t / 1e9
}

/// The yardstick table (see the module header), printed to stdout.
fn table(ctx: &GpuContext) {
    let clock = match clock_of(ctx) {
        Clock::Timestamps => "GPU timestamps",
        Clock::WallClock | Clock::Ops => "wall clock per dispatch",
    };
    println!("\nyardstick on {} ({clock}, least of 3 runs)", ctx.describe());
    let mut best = (0.0f64, String::new());
    for mnk in MATMULS {
        for kernel in matmul::KERNELS {
            let r = rate(ctx, &matmul_steps(ctx, mnk, kernel), 2 * (mnk.0 * mnk.1 * mnk.2) as u64);
            let label = format!("matmul {}x{}x{} {}", mnk.0, mnk.1, mnk.2, kernel.name());
            println!("  {label:<44} {r:>8.2} GFLOP/s");
            if r > best.0 {
                best = (r, label);
            }
        }
    }
    println!("  best matmul: {} at {:.2} GFLOP/s", best.1, best.0);
    for (i, conv) in CONVS.iter().enumerate() {
        let (steps, flops, kernel) = conv_steps(ctx, i);
        let r = rate(ctx, &steps, flops);
        println!("  {:<44} {r:>8.2} GFLOP/s {:>5.0}% of best matmul ({})", conv.0, 100.0 * r / best.0, kernel.name());
    }
    let bytes = random_checkpoint(yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence")), Some(5), 7).unwrap();
    let model = Model::load(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    let opts = ForwardOptions { mc: Some(McOptions { samples: 5, seed: 1 }) };
    let flops = model.frame_cost(512, 640, &opts).unwrap().conv_flops;
    let req = PlanRequest { raw: false, maps: true, layers: vec![], conv: None, ..Default::default() };
    let plan = Plan::build(ctx, &model, &GpuWeights::for_model(model.uid), 512, 640, &opts, &req).unwrap();
    let x = filled(&[1, 3, 512, 640]);
    plan.run(ctx, &x, 1, 0.25).unwrap();
    let mut t = f64::INFINITY;
    for _ in 0..3 {
        let t0 = Instant::now();
        plan.run(ctx, &x, 1, 0.25).unwrap();
        t = t.min(t0.elapsed().as_secs_f64());
    }
    let r = flops as f64 / t / 1e9;
    println!(
        "  {:<44} {r:>8.2} GFLOP/s {:>5.0}% of best matmul ({:.1} ms a frame, wall clock, {} dispatches)",
        "UTM-s 640x512 T=5 frame (tuned)",
        100.0 * r / best.0,
        t * 1e3,
        plan.dispatches()
    );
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
    table(&ctx);
    if std::env::var("UTM_BENCH_TABLE_ONLY").as_deref() == Ok("1") {
        return;
    }
    let mut g = c.benchmark_group(format!("kernels on {}", ctx.describe()));
    g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    for (i, conv) in CONVS.iter().enumerate() {
        let (steps, flops, kernel) = conv_steps(&ctx, i);
        g.throughput(Throughput::Elements(flops));
        g.bench_function(format!("{} {}", conv.0, kernel.name()), |b| b.iter_custom(|iters| time(&ctx, &steps, iters)));
    }
    for mnk @ (m, k, n) in MATMULS {
        for kernel in matmul::KERNELS {
            let steps = matmul_steps(&ctx, mnk, kernel);
            g.throughput(Throughput::Elements(2 * (m * k * n) as u64));
            g.bench_function(format!("matmul {m}x{k} * {k}x{n} {}", kernel.name()), |bch| bch.iter_custom(|iters| time(&ctx, &steps, iters)));
        }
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
