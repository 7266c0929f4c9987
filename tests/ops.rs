//! Per-op tests of the CPU reference with hand-checked values, and of the convolution against a
//! naive formula on odd shapes.

mod common;

use common::*;
use utm::backend::cpu::{self, Cpu};
use utm::backend::{Backend, Dropout, Epilogue, SoftmaxAxis};
use utm::backend::{Conv2d, ConvId, DecodeSpec};
use utm::model::blocks::{Bottleneck, C3};
use utm::rng;
use utm::Tensor;

fn t(shape: &[usize], data: Vec<f32>) -> Tensor {
    Tensor::new(shape.to_vec(), data).unwrap()
}

/// A conv block from `[c1, c2, k, s, p]`, its weights, bias and whether SiLU follows.
fn conv([c1, c2, k, s, p]: [usize; 5], weight: Vec<f32>, bias: Vec<f32>, act: bool) -> Conv2d {
    Conv2d { id: ConvId(0), name: "test".into(), c1, c2, k, s, p, act, weight, bias }
}

fn silu(x: f32) -> f32 {
    x / (1.0 + (-x).exp())
}

/// A small deterministic pseudo-random sequence in [-1, 1).
fn values(n: usize, seed: u32) -> Vec<f32> {
    (0..n as u32).map(|i| (rng::mix(i ^ rng::mix(seed)) >> 8) as f32 / (1u32 << 23) as f32 - 1.0).collect()
}

#[test]
fn conv_6x6_stride2_pad2_hand_values() {
    // 5x5 input 1..25, all-ones 6x6 kernel: each output sums the input inside its window.
    let xs = t(&[1, 1, 5, 5], (1..=25).map(|v| v as f32).collect());
    let c = conv([1, 1, 6, 2, 2], vec![1.0; 36], vec![0.5], false);
    let ys = Cpu::default().conv(&xs, &c, Epilogue::default()).unwrap();
    assert_eq!(ys.shape(), [1, 1, 2, 2]);
    // Windows: rows 0-3 / cols 0-3 = 160, rows 0-3 / cols 0-4 = 210, rows 0-4 / cols 0-3 = 250, all = 325.
    assert_eq!(ys.data(), [160.5, 210.5, 250.5, 325.5]);
}

/// `y[o, oy, ox] = b[o] + sum w[o, i, ky, kx] x[i, oy*s + ky - p, ox*s + kx - p]`, written plainly.
fn naive_conv(xs: &Tensor, c: &Conv2d) -> Tensor {
    let (n, _, h, w) = xs.dims4().unwrap();
    let (oh, ow) = c.out_hw(h, w).unwrap();
    let mut out = vec![0.0f32; n * c.c2 * oh * ow];
    for b in 0..n {
        for o in 0..c.c2 {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = 0.0f64;
                    for i in 0..c.c1 {
                        for ky in 0..c.k {
                            for kx in 0..c.k {
                                let iy = (oy * c.s + ky) as i64 - c.p as i64;
                                let ix = (ox * c.s + kx) as i64 - c.p as i64;
                                if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                                    let wv = c.weight[((o * c.c1 + i) * c.k + ky) * c.k + kx];
                                    acc += f64::from(wv) * f64::from(xs.at4(b, i, iy as usize, ix as usize));
                                }
                            }
                        }
                    }
                    let v = acc as f32 + c.bias[o];
                    out[((b * c.c2 + o) * oh + oy) * ow + ox] = if c.act { silu(v) } else { v };
                }
            }
        }
    }
    t(&[n, c.c2, oh, ow], out)
}

#[test]
fn conv_matches_naive_formula_on_odd_shapes() {
    // (c1, c2, h, w, k, s, p): 1x1, 3x3 stride 1 and 2, 6x6 stride 2 padding 2, odd everything.
    let cases = [(3, 5, 7, 9, 1, 1, 0), (5, 3, 11, 6, 3, 1, 1), (4, 7, 9, 13, 3, 2, 1), (3, 17, 13, 10, 6, 2, 2), (2, 3, 5, 5, 3, 2, 0)];
    for (j, &(c1, c2, h, w, k, s, p)) in cases.iter().enumerate() {
        let xs = t(&[2, c1, h, w], values(2 * c1 * h * w, j as u32));
        let c = conv([c1, c2, k, s, p], values(c2 * c1 * k * k, 100 + j as u32), values(c2, 200 + j as u32), j % 2 == 0);
        for threads in [1, 3] {
            let ys = cpu::conv2d(&xs, &c, &Epilogue::default(), threads).unwrap();
            assert_close(&format!("conv case {j} threads {threads}"), &ys, &naive_conv(&xs, &c), CLOSE);
        }
    }
}

#[test]
fn conv_epilogue_dropout_and_residual_by_hand() {
    // 1x1 conv, weight 2, bias 0.1, SiLU, residual: y = silu(mask * 2x / (1 - p) + 0.1) + r.
    let xs = t(&[1, 1, 3, 5], values(15, 7));
    let r = t(&[1, 1, 3, 5], values(15, 8));
    let c = conv([1, 1, 1, 1, 0], vec![2.0], vec![0.1], true);
    let d = Dropout { seed: 42, branch: 1, conv: rng::conv_id(4, 3), p: 0.2, passes: 3 };
    let ys = Cpu::default().conv(&xs, &c, Epilogue { dropout: Some(d), residual: Some(&r) }).unwrap();
    assert_eq!(ys.shape(), [3, 1, 3, 5]);
    let thr = rng::threshold(0.2);
    for pass in 0..3 {
        let key = rng::stream_key(42, pass as u32, 1, rng::conv_id(4, 3));
        for e in 0..15 {
            let acc = 2.0 * xs.data()[e];
            let v = if rng::keep(key, e as u32, thr) { acc * (1.0 / (1.0 - 0.2f32)) } else { 0.0 };
            let want = silu(v + 0.1) + r.data()[e];
            assert_eq!(ys.data()[pass * 15 + e], want, "pass {pass} element {e}");
        }
    }
    // Passes differ (their masks do).
    assert_ne!(ys.data()[..15], ys.data()[15..30]);
}

/// The stacking rewrite a backend may choose: two convolutions of one input as one whose output
/// is the pair's, one after the other, under an id of its own; with dropout, each half keeps its
/// own convolution's stream (the GPU runs it: `csp_block_matches_cpu` in gpu_kernels.rs).
#[test]
fn stacked_convolutions_equal_the_pair() {
    let xs = t(&[1, 3, 5, 6], values(90, 3));
    let mut a = conv([3, 4, 1, 1, 0], values(12, 4), values(4, 5), true);
    a.id = ConvId(7);
    let b = conv([3, 2, 1, 1, 0], values(6, 6), values(2, 7), true);
    let ab = utm::backend::rewrite::stacked(&a, &b).unwrap();
    assert_ne!(ab.id, a.id, "a derived id, its own GPU weights");
    let mut cpu = Cpu::default();
    let got = cpu.conv(&xs, &ab, Epilogue::default()).unwrap();
    let ya = cpu.conv(&xs, &a, Epilogue::default()).unwrap();
    let yb = cpu.conv(&xs, &b, Epilogue::default()).unwrap();
    assert_eq!(got, cpu.concat(&[&ya, &yb]).unwrap());
    assert!(utm::backend::rewrite::stacked(&conv([2, 1, 3, 1, 1], values(18, 1), vec![0.0], true), &a).is_none(), "different inputs");
    let blk = C3 { cv1: a.clone(), cv2: b.clone(), cv3: conv([6, 6, 1, 1, 0], values(36, 8), values(6, 9), true), m: vec![], shortcut: true };
    let da = Dropout { seed: 5, branch: 0, conv: rng::conv_id(2, 0), p: 0.3, passes: 2 };
    let db = Dropout { conv: rng::conv_id(2, 1), ..da };
    let (_, d) = utm::backend::rewrite::stack_cv12(&blk, Some(da), Some(db)).unwrap();
    assert_eq!(d, Some(utm::backend::rewrite::StackedDropout { first: da, split: 4, second_conv: db.conv }));
    assert!(utm::backend::rewrite::stack_cv12(&blk, Some(da), None).is_none(), "one with dropout, one without");
}

#[test]
fn dropout_keep_ratio_and_determinism() {
    let n = 1_000_000u32;
    let thr = rng::threshold(0.2);
    let key = rng::stream_key(7, 0, 0, rng::conv_id(3, 0));
    let kept = (0..n).filter(|e| rng::keep(key, *e, thr)).count() as f64 / f64::from(n);
    assert!((kept - 0.8).abs() < 0.002, "keep ratio {kept}");
    // Same inputs, same mask; every other coordinate gives an independent-looking mask
    // (agreement of two independent Bernoulli(0.8) masks is 0.8^2 + 0.2^2 = 0.68).
    let mask = |k: u32| (0..100_000u32).map(|e| rng::keep(k, e, thr)).collect::<Vec<_>>();
    assert_eq!(mask(key), mask(rng::stream_key(7, 0, 0, rng::conv_id(3, 0))));
    for other in [rng::stream_key(8, 0, 0, 192), rng::stream_key(7, 1, 0, 192), rng::stream_key(7, 0, 1, 192), rng::stream_key(7, 0, 0, 193)] {
        let agree = mask(key).iter().zip(mask(other)).filter(|(a, b)| **a == *b).count() as f64 / 1e5;
        assert!((agree - 0.68).abs() < 0.01, "agreement {agree}");
    }
    // Pinned values, computed independently from the definition in rng.rs with a Python
    // transcription; the WGSL hash must reproduce them too.
    assert_eq!(rng::mix(0), 0);
    assert_eq!(rng::mix(1), 0x6889_90c0);
    assert_eq!(key, 0x4391_2c75);
    assert_eq!(rng::threshold(0.2), 3_355_443);
    let first: Vec<bool> = (0..8).map(|e| rng::keep(key, e, thr)).collect();
    assert_eq!(first, [true, true, true, true, false, true, true, true]);
}

#[test]
fn sppf_pool_padding_never_wins() {
    // All values negative: zero padding would win at the borders; YOLOv5's pool ignores padding.
    let xs = t(&[1, 1, 3, 3], (1..=9).map(|v| -(v as f32)).collect());
    let ys = cpu::max_pool(&xs, 5).unwrap();
    assert!(ys.data().iter().all(|v| *v == -1.0), "{:?}", ys.data());
    let row = t(&[1, 1, 1, 6], vec![1.0, 5.0, 2.0, 0.0, 3.0, 4.0]);
    assert_eq!(cpu::max_pool(&row, 5).unwrap().data(), [5.0, 5.0, 5.0, 5.0, 4.0, 4.0]);
}

fn c3_by_hand(shortcut: bool) -> (C3, impl Fn(f32, f32) -> [f32; 2]) {
    // c1 = c2 = 2, c_ = 1, one bottleneck; every conv picks one channel with weight 1.
    let pick = |c1: usize, c2: usize, w: Vec<f32>| conv([c1, c2, 1, 1, 0], w, vec![0.0; c2], true);
    let mut center = vec![0.0; 9];
    center[4] = 1.0;
    let (cv1, cv2) = (pick(2, 1, vec![1.0, 0.0]), pick(2, 1, vec![0.0, 1.0]));
    let c3 = C3 {
        cv1,
        cv2,
        cv3: pick(2, 2, vec![1.0, 0.0, 0.0, 1.0]),
        m: vec![Bottleneck { cv1: pick(1, 1, vec![1.0]), cv2: conv([1, 1, 3, 1, 1], center, vec![0.0], true) }],
        shortcut,
    };
    let f = move |a: f32, b: f32| {
        let x = silu(a);
        let m = silu(silu(x)) + if shortcut { x } else { 0.0 };
        [silu(m), silu(silu(b))]
    };
    (c3, f)
}

#[test]
fn c3_with_and_without_shortcut_by_hand() {
    let xs = t(&[1, 2, 3, 4], values(24, 3).iter().map(|v| 3.0 * v).collect());
    for shortcut in [false, true] {
        let (c3, f) = c3_by_hand(shortcut);
        let ys = c3.forward(&mut Cpu::default(), &xs, None).unwrap();
        for e in 0..12 {
            let want = f(xs.data()[e], xs.data()[12 + e]);
            for (c, w) in want.iter().enumerate() {
                assert!((ys.data()[c * 12 + e] - w).abs() < 1e-6, "shortcut {shortcut} c {c} e {e}");
            }
        }
    }
}

#[test]
fn unbiased_variance_over_passes() {
    let xs = t(&[4, 1, 1, 2], vec![1.0, 0.0, 2.0, 0.0, 3.0, 0.0, 4.0, 0.0]);
    let (m, v) = cpu::mean_var(&xs).unwrap();
    assert_eq!(m.data(), [2.5, 0.0]);
    assert!((v.data()[0] - 5.0 / 3.0).abs() < 1e-6, "divides by T - 1: {}", v.data()[0]);
    assert_eq!(v.data()[1], 0.0);
    let (m1, v1) = cpu::mean_var(&t(&[1, 1, 1, 2], vec![3.0, -1.0])).unwrap();
    assert_eq!((m1.data(), v1.data()), (&[3.0, -1.0][..], &[0.0, 0.0][..]), "T = 1: variance exactly 0");
}

#[test]
fn softmax_both_directions() {
    let l3 = 3.0f32.ln();
    // (1, 2 channels, 1, 2 positions): ch0 = [0, ln 3], ch1 = [0, 0].
    let xs = t(&[1, 2, 1, 2], vec![0.0, l3, 0.0, 0.0]);
    let sp = cpu::softmax(&xs, SoftmaxAxis::Spatial).unwrap();
    let ch = cpu::softmax(&xs, SoftmaxAxis::Channel).unwrap();
    let near = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    assert!(near(sp.data(), &[0.25, 0.75, 0.5, 0.5]), "{:?}", sp.data());
    assert!(near(ch.data(), &[0.5, 0.75, 0.5, 0.25]), "{:?}", ch.data());
}

#[test]
fn upsample_and_concat_and_take_channel() {
    let xs = t(&[1, 1, 2, 2], vec![1.0, 2.0, 3.0, 4.0]);
    assert_eq!(cpu::upsample2(&xs).unwrap().data(), [1., 1., 2., 2., 1., 1., 2., 2., 3., 3., 4., 4., 3., 3., 4., 4.]);
    let ys = t(&[2, 1, 2, 2], vec![5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0]);
    let cat = cpu::concat(&[&xs, &ys]).unwrap();
    assert_eq!(cat.shape(), [2, 2, 2, 2], "batch-1 input broadcasts over passes");
    assert_eq!(&cat.data()[8..], [1.0, 2.0, 3.0, 4.0, 9.0, 10.0, 11.0, 12.0]);
    assert_eq!(cpu::take_channel(&cat, 1).unwrap().data(), [5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0]);
}

#[test]
fn detect_decode_by_hand() {
    // One level, one anchor (2, 3) in stride units, stride 8, one class, grid 1x2, all logits 0.
    let head = DecodeSpec { anchors: vec![2.0, 3.0], strides: vec![8.0], na: 1, nc: 1 };
    let raw = cpu::decode(&[&t(&[1, 6, 1, 2], vec![0.0; 12])], &head).unwrap();
    assert_eq!(raw.shape(), [1, 2, 6]);
    // cx = (2 * 0.5 + (gx - 0.5)) * 8, w = (2 * 0.5)^2 * 2 * 8, h = 3 * 8, scores sigmoid(0).
    assert_eq!(raw.data(), [4.0, 4.0, 16.0, 24.0, 0.5, 0.5, 12.0, 4.0, 16.0, 24.0, 0.5, 0.5]);
}
