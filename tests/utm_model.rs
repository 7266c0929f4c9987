//! UTM behaviour on small synthetic checkpoints: MC dropout semantics (one pass when off, passes
//! batched and independent of T when on, seeds), the work the engine does (layers before the first
//! dropout once), and every fusion rule against its formula.

mod common;

use common::synth::*;
use utm::backend::cpu::{self, Cpu};
use utm::backend::{Backend, SoftmaxAxis};
use utm::checkpoint::Checkpoint;
use utm::model::fusion::{BranchStats, Fusion};
use utm::model::{ForwardOptions, McOptions, Model};
use utm::Tensor;

fn model(fusion: &str) -> Model {
    Model::load(&Checkpoint::from_bytes(&tiny_utm(fusion, 1)).unwrap()).unwrap()
}

fn input(h: usize, w: usize) -> Tensor {
    let n = 3 * h * w;
    Tensor::new(vec![1, 3, h, w], (0..n).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect()).unwrap()
}

fn mc(samples: usize, seed: u32) -> ForwardOptions {
    ForwardOptions { mc: Some(McOptions { samples, seed }) }
}

#[test]
fn dropout_off_is_one_pass_with_zero_variance() {
    let m = model("spatial_variance_self_guidence");
    let out = m.forward(&mut Cpu::default(), &input(64, 96), &ForwardOptions::default()).unwrap();
    assert_eq!(out.layers[3].as_ref().unwrap().shape()[0], 1, "one pass");
    let maps = out.maps.unwrap();
    assert!(maps.main_var.data().iter().chain(maps.aux_var.data()).all(|v| *v == 0.0));
}

#[test]
fn mc_passes_are_batched_seeded_and_independent_of_t() {
    let m = model("spatial_variance_self_guidence");
    let x = input(64, 64);
    let run = |o: ForwardOptions| m.forward(&mut Cpu::default(), &x, &o).unwrap();
    let a = run(mc(5, 3));
    let b = run(mc(5, 3));
    let c = run(mc(5, 4));
    let one = run(mc(1, 3));
    // Layer 3 (the first dropout layer) of the main branch holds the passes; layer 4's slot holds F.
    let l3 = |o: &utm::model::ForwardOutput<Tensor>| o.layers[3].clone().unwrap();
    assert_eq!(l3(&a).shape()[0], 5, "the dropout layer's output holds the 5 passes");
    assert_eq!(a.layers[4].as_ref().unwrap().shape()[0], 1, "F is one map");
    assert_eq!(a.raw, b.raw, "same seed, same result");
    assert_ne!(a.raw, c.raw, "another seed, other masks");
    // A pass's mask depends on its index, not on how many passes run.
    let per = l3(&one).len();
    assert_eq!(&l3(&a).data()[..per], l3(&one).data());
    assert_ne!(&l3(&a).data()[per..2 * per], l3(&one).data());
    // Layer 2 (before the dropout layers) ran once.
    assert_eq!(a.layers[2].as_ref().unwrap().shape()[0], 1);
    let maps = a.maps.clone().unwrap();
    assert!(maps.main_var.data().iter().any(|v| *v > 0.0));
    assert!(maps.aux_var.data().iter().any(|v| *v > 0.0));
    assert!(maps.main_var.data().iter().all(|v| *v >= 0.0));
}

#[test]
fn shared_layers_run_once_in_the_flop_count() {
    let m = model("vanilla_addition");
    let (h, w) = (64, 96);
    let det = m.frame_cost(h, w, &ForwardOptions::default()).unwrap().conv_flops;
    let t = 5;
    let with = m.frame_cost(h, w, &mc(t, 0)).unwrap().conv_flops;
    // Dropout on layers 3 and 4: layer 3's conv reads the shared layer-2 output and runs once;
    // layer 4 (C3) reads per-pass inputs and runs T times, in both branches.
    let layer4: u64 = m.layers[4].convs().iter().map(|c| 2 * c.macs(h / 8, w / 8)).sum();
    assert_eq!(with - det, 2 * (t as u64 - 1) * layer4);
}

fn stats(seed: u32) -> [Tensor; 4] {
    [0, 1, 2, 3].map(|k| {
        let n = 3 * 2 * 5;
        let data = (0..n).map(|i| (utm::rng::mix(i + 97 * k + seed) % 1000) as f32 / 250.0 - 2.0).collect();
        Tensor::new(vec![1, 3, 2, 5], data).unwrap()
    })
}

fn ew(a: &Tensor, b: &Tensor, f: impl Fn(f32, f32) -> f32) -> Tensor {
    Tensor::new(a.shape().to_vec(), a.data().iter().zip(b.data()).map(|(x, y)| f(*x, *y)).collect()).unwrap()
}

#[test]
fn fusion_rules_match_their_formulas() {
    let [mm, vm, ma, va] = stats(5);
    let mut b = Cpu::default();
    let w = |b: &mut Cpu, v: &Tensor, axis| {
        let s = b.sigmoid(v).unwrap();
        cpu::softmax(&s, axis).unwrap()
    };
    let (sp, ch) = (SoftmaxAxis::Spatial, SoftmaxAxis::Channel);
    let mul = |a: &Tensor, c: &Tensor| ew(a, c, |x, y| x * y);
    let add = |a: &Tensor, c: &Tensor| ew(a, c, |x, y| x + y);
    let cases: Vec<(Fusion, Tensor)> = vec![
        (Fusion::Ugf, add(&mul(&w(&mut b, &vm, sp), &mm), &mul(&w(&mut b, &va, sp), &ma))),
        (Fusion::ChannelSelf, add(&mul(&w(&mut b, &vm, ch), &mm), &mul(&w(&mut b, &va, ch), &ma))),
        (Fusion::VanillaAddition, add(&mm, &ma)),
        (Fusion::VanillaProduct, mul(&mm, &ma)),
        (Fusion::MainOnly, mm.clone()),
        (Fusion::SpatialCross, mul(&add(&mm, &ma), &w(&mut b, &va, sp))),
        (Fusion::ChannelCross, add(&mul(&w(&mut b, &va, ch), &mm), &mul(&w(&mut b, &vm, ch), &ma))),
    ];
    let st = BranchStats { main_mean: &mm, main_var: &vm, aux_mean: &ma, aux_var: &va };
    for (f, want) in cases {
        let got = f.apply(&mut b, &st).unwrap();
        assert_eq!(got, want, "{}", f.label());
    }
    // UGF weights are a spatial softmax: each channel's weights sum to 1.
    let wm = w(&mut b, &vm, sp);
    for plane in wm.data().chunks(10) {
        assert!((plane.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }
}

#[test]
fn every_fusion_rule_loads_and_runs() {
    for name in Fusion::NAMES {
        let m = model(name);
        let out = m.forward(&mut Cpu::default(), &input(32, 64), &mc(2, 1)).unwrap();
        assert_eq!(out.raw.shape(), [1, 3 * (4 * 8 + 2 * 4 + 2), 7], "{name}");
        assert!(out.raw.data().iter().all(|v| v.is_finite()), "{name}");
    }
    let am = model("attention_2");
    assert!(matches!(am.utm.as_ref().unwrap().fusion, Fusion::Attention2 { .. }));
}
