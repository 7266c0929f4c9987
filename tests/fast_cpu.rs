//! Every op of the fast CPU backend against the CPU reference on odd shapes (channel counts and
//! sizes that are not multiples of its tiles, 1x1 / 3x3 / 6x6, stride 2, tiles that cross from one
//! MC pass into the next, channel views as inputs), on one thread and on three; and its buffer
//! pool: a second frame of one size allocates nothing.

mod common;

use common::*;
use utm::backend::cpu::Cpu;
use utm::backend::fast::{FastCpu, FastTensor};
use utm::backend::{Backend, Bottleneck, Conv2d, ConvId, CspBlock, DecodeSpec, Dropout, Epilogue, SoftmaxAxis};
use utm::{rng, Tensor};

fn values(shape: &[usize], seed: u32) -> Tensor {
    let n: usize = shape.iter().product();
    let data = (0..n as u32).map(|i| (rng::mix(i ^ rng::mix(seed)) >> 8) as f32 / (1u32 << 23) as f32 - 1.0).collect();
    Tensor::new(shape.to_vec(), data).unwrap()
}

fn conv(c1: usize, c2: usize, k: usize, s: usize, p: usize, seed: u32) -> Conv2d {
    let weight = values(&[c2 * c1 * k * k], seed).into_data();
    let bias = values(&[c2], seed + 1).into_data();
    Conv2d { id: ConvId(seed), name: format!("conv{seed}"), c1, c2, k, s, p, act: seed.is_multiple_of(2), weight, bias }
}

fn fast(threads: usize) -> FastCpu {
    FastCpu::new(threads).unwrap()
}

/// Upload host tensors, run `f` on the fast backend, bring its results back.
fn on_fast(threads: usize, inputs: &[&Tensor], f: impl FnOnce(&mut FastCpu, &[FastTensor]) -> Vec<FastTensor>) -> Vec<Tensor> {
    let mut b = fast(threads);
    let xs: Vec<FastTensor> = inputs.iter().map(|t| b.upload(t).unwrap()).collect();
    let ys = f(&mut b, &xs);
    ys.iter().map(|y| b.download(y).unwrap()).collect()
}

#[test]
fn convolutions_match_the_reference_on_odd_shapes() {
    // The shared odd shapes (the 1x1 runs as a GEMM on the rows), then planes of more pixels than
    // a tile.
    let cases = ODD_CONVS.into_iter().chain([(2, 67, 9, 15, 29, 1, 1, 0), (1, 19, 13, 21, 23, 3, 1, 1)]);
    for (j, (n, c1, c2, h, w, k, s, p)) in cases.enumerate() {
        let c = conv(c1, c2, k, s, p, 10 + j as u32);
        let xs = values(&[n, c1, h, w], j as u32);
        let want = Cpu::default().conv(&xs, &c, Epilogue::default()).unwrap();
        for threads in [1, 3] {
            let got = on_fast(threads, &[&xs], |b, x| vec![b.conv(&x[0], &c, Epilogue::default()).unwrap()]).remove(0);
            assert_close(&format!("fast conv {k}x{k} s{s} {c1}->{c2} {h}x{w} n{n} threads {threads}"), &got, &want, FAST_OP);
        }
    }
}

#[test]
fn dropout_and_residuals_draw_the_references_masks() {
    let d = |branch| Dropout { seed: 77, branch, conv: rng::conv_id(3, 1), p: 0.3, passes: 3 };
    for (shared_input, k) in [(true, 3), (false, 1), (true, 1), (false, 3)] {
        let c = conv(6, 11, k, 1, k / 2, 40 + k as u32);
        // 31 x 17 output pixels: 527, so tiles of the shared case cross from one pass into the next.
        let xs = values(&[if shared_input { 1 } else { 3 }, 6, 31, 17], 3);
        for residual_batch in [0, 1, 3] {
            let r = values(&[residual_batch.max(1), 11, 31, 17], 4);
            let epi = || Epilogue { dropout: Some(d(1)), residual: (residual_batch > 0).then_some(&r) };
            let want = Cpu::default().conv(&xs, &c, epi()).unwrap();
            for threads in [1, 3] {
                let got = on_fast(threads, &[&xs, &r], |b, t| {
                    let e = Epilogue { dropout: Some(d(1)), residual: (residual_batch > 0).then_some(&t[1]) };
                    vec![b.conv(&t[0], &c, e).unwrap()]
                })
                .remove(0);
                assert_close(&format!("fast conv dropout shared {shared_input} k {k} residual batch {residual_batch} threads {threads}"), &got, &want, FAST_OP);
            }
        }
    }
}

#[test]
fn c3_blocks_with_stacked_cv1_and_cv2_match_the_composition() {
    // c_ = 5 (no multiple of the register block), two bottlenecks, with and without shortcut,
    // without dropout and with dropout on every convolution (cv1's and cv2's halves of the
    // stacked convolution each with its own masks) on a shared and a per-pass input; where only
    // one of cv1 and cv2 drops, the backend leaves the block to the model's composition.
    for shortcut in [true, false] {
        let block = CspBlock {
            cv1: conv(7, 5, 1, 1, 0, 60),
            cv2: conv(7, 5, 1, 1, 0, 62),
            cv3: conv(10, 9, 1, 1, 0, 64),
            m: vec![
                Bottleneck { cv1: conv(5, 5, 1, 1, 0, 66), cv2: conv(5, 5, 3, 1, 1, 68) },
                Bottleneck { cv1: conv(5, 5, 1, 1, 0, 70), cv2: conv(5, 5, 3, 1, 1, 72) },
            ],
            shortcut,
        };
        let none = vec![None; 7];
        let dropped: Vec<Option<Dropout>> = (0..7).map(|i| Some(Dropout { seed: 5, branch: 1, conv: rng::conv_id(4, i), p: 0.25, passes: 2 })).collect();
        for (drops, batch) in [(&none, 1), (&dropped, 1), (&dropped, 2)] {
            let xs = values(&[batch, 7, 19, 13], 8);
            let want = block.compose(&mut Cpu::default(), &xs, drops).unwrap();
            for threads in [1, 3] {
                let got = on_fast(threads, &[&xs], |b, x| vec![b.csp(&x[0], &block, drops).unwrap().expect("the fast backend stacks cv1 and cv2")]).remove(0);
                let dropout = drops[0].is_some();
                assert_close(&format!("fast C3 shortcut {shortcut} dropout {dropout} batch {batch} threads {threads}"), &got, &want, FAST_OP);
            }
        }
        let mut one = none.clone();
        one[0] = dropped[0];
        assert!(fast(1).csp(&fast(1).upload(&values(&[1, 7, 19, 13], 8)).unwrap(), &block, &one).unwrap().is_none());
    }
}

#[test]
fn masks_are_drawn_once_per_size_and_seed() {
    // The kept mask tables serve every frame of one size and seed; another seed redraws them
    // (no table kept for the old seed) and its masks are the reference's.
    let c = conv(6, 21, 3, 1, 1, 90);
    let xs = values(&[1, 6, 23, 11], 9);
    let d = |seed| Dropout { seed, branch: 0, conv: rng::conv_id(3, 0), p: 0.4, passes: 3 };
    let mut b = fast(2);
    let x = b.upload(&xs).unwrap();
    let mut words = Vec::new();
    for seed in [1, 1, 2] {
        let y = b.conv(&x, &c, Epilogue { dropout: Some(d(seed)), residual: None }).unwrap();
        let want = Cpu::default().conv(&xs, &c, Epilogue { dropout: Some(d(seed)), residual: None }).unwrap();
        assert_close(&format!("fast conv dropout seed {seed}"), &b.download(&y).unwrap(), &want, FAST_OP);
        words.push(b.mask_words());
    }
    // 3 passes x 253 pixels x 2 blocks of 16 channels.
    assert_eq!(words, vec![3 * 253 * 2; 3]);
}

#[test]
fn a_taken_channel_matches_the_reference() {
    let xs = values(&[1, 3, 13, 18], 5);
    let c = conv(1, 8, 6, 2, 2, 6);
    let mut cpu = Cpu::default();
    let taken = cpu.take_channel(&xs, 2).unwrap();
    let want = cpu.conv(&taken, &c, Epilogue::default()).unwrap();
    let got = on_fast(2, &[&xs], |b, x| {
        let ch = b.take_channel(&x[0], 2).unwrap();
        vec![b.conv(&ch, &c, Epilogue::default()).unwrap(), b.sigmoid(&ch).unwrap()]
    });
    assert_close("fast conv on channel 2 of 3", &got[0], &want, FAST_OP);
    let channel = cpu.take_channel(&xs, 2).unwrap();
    assert_close("fast sigmoid of channel 2", &got[1], &cpu.sigmoid(&channel).unwrap(), FAST_OP);
}

#[test]
fn the_other_ops_match_the_reference() {
    let a = values(&[3, 5, 9, 14], 1);
    let b = values(&[3, 5, 9, 14], 2);
    let one = values(&[1, 4, 9, 14], 3);
    let mut cpu = Cpu::default();
    let got = on_fast(2, &[&a, &b, &one], |f, t| {
        vec![
            f.concat(&[&t[0], &t[2], &t[1]]).unwrap(),
            f.max_pool(&t[0], 5).unwrap(),
            f.upsample2(&t[0]).unwrap(),
            f.mean_var(&t[0]).unwrap().0,
            f.mean_var(&t[0]).unwrap().1,
            f.mean_var(&t[2]).unwrap().1,
            f.sigmoid(&t[0]).unwrap(),
            f.softmax(&t[0], SoftmaxAxis::Spatial).unwrap(),
            f.softmax(&t[0], SoftmaxAxis::Channel).unwrap(),
            f.mul(&t[0], &t[1]).unwrap(),
            f.add(&t[0], &t[1]).unwrap(),
            f.scale(&t[0], -0.37).unwrap(),
        ]
    });
    let want = [
        cpu.concat(&[&a, &one, &b]).unwrap(),
        cpu.max_pool(&a, 5).unwrap(),
        cpu.upsample2(&a).unwrap(),
        cpu.mean_var(&a).unwrap().0,
        cpu.mean_var(&a).unwrap().1,
        cpu.mean_var(&one).unwrap().1,
        cpu.sigmoid(&a).unwrap(),
        cpu.softmax(&a, SoftmaxAxis::Spatial).unwrap(),
        cpu.softmax(&a, SoftmaxAxis::Channel).unwrap(),
        cpu.mul(&a, &b).unwrap(),
        cpu.add(&a, &b).unwrap(),
        cpu.scale(&a, -0.37).unwrap(),
    ];
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_close(&format!("fast op {i}"), g, w, FAST_OP);
    }
    assert!(want[5].data().iter().all(|v| *v == 0.0) && got[5].data().iter().all(|v| *v == 0.0), "one pass: variance exactly 0");
}

#[test]
fn the_decode_matches_the_reference() {
    let spec = DecodeSpec { anchors: values(&[3 * 2 * 2], 9).data().iter().map(|v| v.abs() + 0.5).collect(), strides: vec![8.0, 16.0, 32.0], na: 2, nc: 3 };
    let levels: Vec<Tensor> = [(12, 10), (6, 5), (3, 3)].iter().enumerate().map(|(l, &(h, w))| values(&[1, 2 * 8, h, w], 20 + l as u32)).collect();
    let want = Cpu::default().decode(&levels.iter().collect::<Vec<_>>(), &spec).unwrap();
    let got = on_fast(1, &levels.iter().collect::<Vec<_>>(), |f, t| vec![f.decode(&t.iter().collect::<Vec<_>>(), &spec).unwrap()]).remove(0);
    assert_eq!(got.shape(), want.shape());
    assert_close("fast decode", &got, &want, DECODED);
}

/// A second frame of one size takes every buffer from the pool: the pool holds as much after it
/// as after the first.
#[test]
fn frames_of_one_size_reuse_their_buffers() {
    let model =
        utm::model::Model::load(&utm::checkpoint::Checkpoint::from_bytes(&common::synth::tiny_utm("spatial_variance_self_guidence", 1)).unwrap()).unwrap();
    let x = Tensor::zeros(vec![1, 3, 64, 96]);
    let mut b = fast(2);
    let mc = utm::model::ForwardOptions { mc: Some(utm::McOptions { samples: 3, seed: 1 }) };
    drop(model.forward(&mut b, &x, &mc).unwrap());
    let after_one = b.pooled_values();
    assert!(after_one > 0);
    for _ in 0..2 {
        drop(model.forward(&mut b, &x, &mc).unwrap());
        assert_eq!(b.pooled_values(), after_one, "the second frame allocated");
    }
}
