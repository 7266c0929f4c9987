//! Every WGSL kernel against the CPU reference on odd shapes (channel counts and sizes that are
//! not multiples of the workgroup or tile, 1x1 / 3x3 / 6x6, stride 2, tail workgroups), plus the
//! shader validation that needs no GPU.

mod common;

use common::gpu::gpu;
use common::*;
use utm::backend::cpu::{self, Cpu};
use utm::backend::{Backend, Dropout, Epilogue, Guidance, GuidedFusion, SoftmaxAxis};
use utm::backend::{Bottleneck, Conv2d, ConvId, CspBlock, DecodeSpec};
use utm::gpu::conv::Variant;
use utm::gpu::kernels::{ConvChoice, ConvFamily, Kernel, Slot};
use utm::gpu::{Recorder, RecorderOptions};
use utm::{rng, Tensor};

/// GPU vs CPU: same formula, other summation hardware and `exp`.
const GPU: Tol = Tol { name: "GPU", atol: 2e-5, rtol: 2e-5, relative_to_max: false };

fn values(shape: &[usize], seed: u32) -> Tensor {
    let n: usize = shape.iter().product();
    let data = (0..n as u32).map(|i| (rng::mix(i ^ rng::mix(seed)) >> 8) as f32 / (1u32 << 23) as f32 - 1.0).collect();
    Tensor::new(shape.to_vec(), data).unwrap()
}

fn conv(c1: usize, c2: usize, k: usize, s: usize, p: usize, seed: u32) -> Conv2d {
    Conv2d {
        id: ConvId(0),
        name: format!("conv{seed}"),
        c1,
        c2,
        k,
        s,
        p,
        act: seed.is_multiple_of(2),
        weight: values(&[c2 * c1 * k * k], seed).into_data(),
        bias: values(&[c2], seed + 1).into_data(),
    }
}

#[test]
fn every_composed_shader_validates_with_naga() {
    for k in Kernel::ALL {
        let module = naga::front::wgsl::parse_str(&k.source()).unwrap_or_else(|e| panic!("{}: {}", k.name(), e.emit_to_string(&k.source())));
        // Subgroup operations are the one capability a kernel needs (used where the adapter has it).
        let caps = if k == Kernel::GuidedFusionSubgroup { naga::valid::Capabilities::SUBGROUP } else { naga::valid::Capabilities::empty() };
        let mut v = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), caps);
        v.validate(&module).unwrap_or_else(|e| panic!("{}: {e:?}", k.name()));
        // The layout the pipeline is made with is the shader's: each binding's number and kind.
        let mut found: Vec<(u32, Slot)> = module
            .global_variables
            .iter()
            .filter_map(|(_, g)| {
                let b = g.binding.as_ref()?;
                assert_eq!(b.group, 0, "{}: one bind group", k.name());
                let slot = match g.space {
                    naga::AddressSpace::Uniform => Slot::Uniform,
                    naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE) => Slot::Write,
                    naga::AddressSpace::Storage { .. } => Slot::Read,
                    other => panic!("{}: binding {} in {other:?}", k.name(), b.binding),
                };
                Some((b.binding, slot))
            })
            .collect();
        found.sort_by_key(|f| f.0);
        let declared: Vec<(u32, Slot)> = k.bindings().iter().enumerate().map(|(i, s)| (i as u32, *s)).collect();
        assert_eq!(found, declared, "{}: declared bindings", k.name());
    }
}

/// Decimal float literals of `src` (digits, a point, an exponent), as written.
fn float_literals(src: &str) -> Vec<&str> {
    let bytes = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = (bytes[i].is_ascii_digit() || bytes[i] == b'.') && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_'));
        if !starts {
            i += 1;
            continue;
        }
        let start = i;
        while i < bytes.len()
            && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'.' || ((bytes[i] == b'-' || bytes[i] == b'+') && matches!(bytes[i - 1], b'e' | b'E')))
        {
            i += 1;
        }
        let tok = &src[start..i];
        if !tok.starts_with("0x") && tok.contains(['e', 'E']) {
            out.push(tok.trim_end_matches(['f', 'h']));
        }
    }
    out
}

/// Chrome's WGSL compiler (Tint) rejects a decimal literal beyond f32's range where naga rounds it
/// (`-3.4028235e38` broke the guided fusion in the browser): every literal must be representable.
#[test]
fn every_float_literal_is_representable_as_f32() {
    for k in Kernel::ALL {
        let src = k.source();
        for lit in float_literals(&src) {
            let v: f64 = lit.parse().unwrap_or_else(|e| panic!("{}: literal {lit}: {e}", k.name()));
            assert!(v.abs() <= f64::from(f32::MAX), "{}: {lit} exceeds f32::MAX (write -0x1.fffffep+127f)", k.name());
        }
    }
    assert_eq!(float_literals("x = -3.4028235e38; y = 1e-3f; 0x1.fp+12f; a1e5"), ["3.4028235e38", "1e-3"]);
}

#[test]
fn conv_matches_cpu_on_odd_shapes() {
    let Some(ctx) = gpu() else { return };
    // The shared odd shapes, then > 64 channels and > 64 pixels per row, 1x1 on planes of 4k
    // pixels (the vec4 GEMM variant) and not, channel counts that are not multiples of 8 or 64, a
    // last tile of one pixel.
    let own = [(2, 67, 9, 5, 69, 1, 1, 0), (2, 19, 13, 6, 6, 1, 1, 0), (1, 1, 11, 17, 23, 6, 2, 2), (1, 9, 8, 5, 4, 1, 1, 0)];
    // Every kernel the tuner can pick for the shape.
    for (j, (n, c1, c2, h, w, k, s, p)) in ODD_CONVS.into_iter().chain(own).enumerate() {
        let c = conv(c1, c2, k, s, p, 10 + j as u32);
        let (oh, ow) = c.out_hw(h, w).unwrap();
        for kernel in Variant::candidates(&c, oh * ow) {
            let xs = values(&[n, c1, h, w], j as u32);
            let mut rec = Recorder::with(&ctx, RecorderOptions { conv: ConvChoice::Kernel(kernel), ..RecorderOptions::for_adapter(&ctx) }).unwrap();
            let gx = rec.constant("x", &xs).unwrap();
            let gy = rec.conv(&gx, &c, Epilogue::default()).unwrap();
            assert_eq!(rec.step_layouts()[0].0, kernel);
            let got = rec.execute(0, 0.0, &[&gy]).unwrap().remove(0);
            let want = cpu::conv2d(&xs, &c, &Epilogue::default(), 2).unwrap();
            assert_close(&format!("gpu {} case {j}", kernel.name()), &got, &want, GPU);
        }
    }
}

/// A convolution reading one channel of a larger tensor in place (the UTM branches' layer 0 on
/// the pseudo-RGB input), with every kernel that computes the shape.
#[test]
fn conv_reads_channel_views_in_place() {
    let Some(ctx) = gpu() else { return };
    let xs = values(&[1, 3, 13, 16], 3);
    for (k, s, p) in [(6, 2, 2), (3, 1, 1), (1, 1, 0)] {
        let c = conv(1, 9, k, s, p, 20 + k as u32);
        let (oh, ow) = c.out_hw(13, 16).unwrap();
        let one = cpu::take_channel(&xs, 2).unwrap();
        let want = cpu::conv2d(&one, &c, &Epilogue::default(), 2).unwrap();
        for kernel in Variant::candidates(&c, oh * ow) {
            let mut rec = Recorder::with(&ctx, RecorderOptions { conv: ConvChoice::Kernel(kernel), ..RecorderOptions::for_adapter(&ctx) }).unwrap();
            let gx = rec.constant("x", &xs).unwrap();
            let view = rec.take_channel(&gx, 2).unwrap();
            let gy = rec.conv(&view, &c, Epilogue::default()).unwrap();
            assert_eq!(rec.step_layouts().len(), 1, "the channel is read in place, not copied");
            let got = rec.execute(0, 0.0, &[&gy]).unwrap().remove(0);
            assert_close(&format!("gpu {} on channel 2 of 3", kernel.name()), &got, &want, GPU);
        }
    }
}

/// A C3 block as the GPU runs it (stacked cv1 + cv2 laid out as the Concat, the last bottleneck
/// written over cv1's half with its shortcut added in place) against the block as written on the
/// CPU: one and two bottlenecks, with and without shortcuts, with MC dropout from a shared input.
#[test]
fn csp_block_matches_cpu() {
    let Some(ctx) = gpu() else { return };
    let (c1, c2) = (6, 10);
    let c_ = c2 / 2;
    for (n, shortcut, dropout) in [(1, true, true), (2, true, false), (1, false, true), (3, true, true)] {
        let m = (0..n).map(|j| Bottleneck { cv1: conv(c_, c_, 1, 1, 0, 40 + j), cv2: conv(c_, c_, 3, 1, 1, 50 + j) }).collect();
        let (cv1, cv2) = (conv(c1, c_, 1, 1, 0, 30), conv(c1, c_, 1, 1, 0, 32));
        let blk = CspBlock { cv1, cv2, cv3: conv(2 * c_, c2, 1, 1, 0, 32), m, shortcut };
        let xs = values(&[1, c1, 7, 12], 5);
        let drops: Vec<Option<Dropout>> =
            (0..3 + 2 * n as usize).map(|i| dropout.then_some(Dropout { seed: 77, branch: 0, conv: rng::conv_id(2, i), p: 0.25, passes: 3 })).collect();
        let mut cpu = Cpu::default();
        assert!(cpu.csp(&xs, &blk, &drops).unwrap().is_none(), "the reference composes the block as it is written");
        let want = blk.compose(&mut cpu, &xs, &drops).unwrap();
        for family in ConvFamily::ALL {
            let mut rec = Recorder::with(&ctx, RecorderOptions { conv: ConvChoice::Family(family), ..RecorderOptions::for_adapter(&ctx) }).unwrap();
            let gx = rec.constant("x", &xs).unwrap();
            let gy = rec.csp(&gx, &blk, &drops).unwrap().expect("the GPU runs C3 stacked");
            assert_eq!(rec.step_layouts().len(), 2 + 2 * n as usize, "stacked cv1 + cv2, the bottlenecks, cv3; no copy");
            let got = rec.execute(77, 0.0, &[&gy]).unwrap().remove(0);
            assert_close(&format!("gpu {family:?} C3 n={n} shortcut {shortcut} dropout {dropout}"), &got, &want, GPU);
        }
    }
}

/// Two convolutions of one geometry as one grouped dispatch (the UTM branches), with every kernel
/// the tuner can pick: inputs as two channels of one tensor (layer 0) and as the two halves of a
/// grouped tensor, each branch's own weights, bias and dropout stream, residuals per pass.
#[test]
fn grouped_convolution_pairs_match_two_convolutions() {
    let Some(ctx) = gpu() else { return };
    for (k, s, p, c1, c2, shared) in [(3, 1, 1, 5, 9, false), (1, 1, 0, 6, 12, false), (3, 2, 1, 4, 7, false), (6, 2, 2, 1, 8, true)] {
        let (h, w) = (9, 12);
        let (a, b) = (conv(c1, c2, k, s, p, 60), conv(c1, c2, k, s, p, 62));
        let (oh, ow) = a.out_hw(h, w).unwrap();
        let d = |branch| Dropout { seed: 9, branch, conv: rng::conv_id(3, 0), p: 0.3, passes: 3 };
        // shared: both read one channel of a 3-channel batch-1 input; else each branch's 3 passes.
        let x = if shared { values(&[1, 3, h, w], 1) } else { values(&[6, c1, h, w], 1) };
        let (x0, x1) = if shared {
            (cpu::take_channel(&x, 2).unwrap(), cpu::take_channel(&x, 0).unwrap())
        } else {
            let half = x.data().len() / 2;
            (Tensor::new(vec![3, c1, h, w], x.data()[..half].to_vec()).unwrap(), Tensor::new(vec![3, c1, h, w], x.data()[half..].to_vec()).unwrap())
        };
        let r = values(&[6, c2, oh, ow], 2);
        let half = r.data().len() / 2;
        let (r0, r1) =
            (Tensor::new(vec![3, c2, oh, ow], r.data()[..half].to_vec()).unwrap(), Tensor::new(vec![3, c2, oh, ow], r.data()[half..].to_vec()).unwrap());
        let mut cpu = Cpu::default();
        let want0 = cpu.conv(&x0, &a, Epilogue { dropout: Some(d(0)), residual: Some(&r0) }).unwrap();
        let want1 = cpu.conv(&x1, &b, Epilogue { dropout: Some(d(1)), residual: Some(&r1) }).unwrap();
        for kernel in Variant::candidates(&a, oh * ow) {
            let mut rec = Recorder::with(&ctx, RecorderOptions { conv: ConvChoice::Kernel(kernel), ..RecorderOptions::for_adapter(&ctx) }).unwrap();
            let gx = rec.constant("x", &x).unwrap();
            let (g0, g1) =
                if shared { (rec.take_channel(&gx, 2).unwrap(), rec.take_channel(&gx, 0).unwrap()) } else { (gx.batch_view(0, 3), gx.batch_view(3, 3)) };
            let gr = rec.constant("r", &r).unwrap();
            let (gr0, gr1) = (gr.batch_view(0, 3), gr.batch_view(3, 3));
            let (e0, e1) = (Epilogue { dropout: Some(d(0)), residual: Some(&gr0) }, Epilogue { dropout: Some(d(1)), residual: Some(&gr1) });
            let [y0, y1] = rec.conv_pair([&g0, &g1], [&a, &b], [e0, e1]).unwrap();
            assert_eq!(rec.step_layouts().len(), 1, "one grouped dispatch");
            let (y0, y1) = (utm::gpu::elementwise::dense(&mut rec, &y0).unwrap(), utm::gpu::elementwise::dense(&mut rec, &y1).unwrap());
            let got = rec.execute(9, 0.0, &[&y0, &y1]).unwrap();
            assert_close(&format!("gpu {} group 0 k{k} s{s}", kernel.name()), &got[0], &want0, GPU);
            assert_close(&format!("gpu {} group 1 k{k} s{s}", kernel.name()), &got[1], &want1, GPU);
        }
    }
}

#[test]
fn conv_dropout_masks_and_residuals_match_cpu() {
    let Some(ctx) = gpu() else { return };
    let c = conv(6, 5, 3, 1, 1, 4);
    let c1x1 = conv(6, 5, 1, 1, 0, 6);
    let with_kernels = |c: &Conv2d, npix| Variant::candidates(c, npix).into_iter().map(|k| (k, c.clone())).collect::<Vec<_>>();
    let c6 = conv(6, 5, 6, 2, 2, 8);
    let pairs = [with_kernels(&c, 7 * 9), with_kernels(&c1x1, 4 * 9), with_kernels(&c6, 3 * 4)].concat();
    for (kernel, c, (n_in, res_n)) in pairs.iter().flat_map(|(k, c)| [(1, 1), (1, 3), (3, 3)].map(|r| (*k, c, r))) {
        let (h, w) = if c.k == 1 { (4, 9) } else { (7, 9) };
        let (oh, ow) = c.out_hw(h, w).unwrap();
        let xs = values(&[n_in, 6, h, w], 1);
        let r = values(&[res_n, 5, oh, ow], 2);
        let d = Dropout { seed: 1234, branch: 1, conv: rng::conv_id(4, 5), p: 0.2, passes: 3 };
        let mut rec = Recorder::with(&ctx, RecorderOptions { conv: ConvChoice::Kernel(kernel), ..RecorderOptions::for_adapter(&ctx) }).unwrap();
        let (gx, gr) = (rec.constant("x", &xs).unwrap(), rec.constant("r", &r).unwrap());
        let gy = rec.conv(&gx, c, Epilogue { dropout: Some(d), residual: Some(&gr) }).unwrap();
        assert_eq!(rec.step_layouts()[0].0, kernel);
        let got = rec.execute(1234, 0.0, &[&gy]).unwrap().remove(0);
        let want = Cpu::default().conv(&xs, c, Epilogue { dropout: Some(d), residual: Some(&r) }).unwrap();
        assert_close(&format!("gpu {} dropout n_in {n_in} residual {res_n}", kernel.name()), &got, &want, GPU);
    }
}

fn run1(
    ctx: &utm::gpu::GpuContext, options: &RecorderOptions, inputs: &[&Tensor],
    f: impl FnOnce(&mut Recorder, &[utm::gpu::GpuTensor]) -> Vec<utm::gpu::GpuTensor>,
) -> Vec<Tensor> {
    let mut rec = Recorder::with(ctx, *options).unwrap();
    let gs: Vec<_> = inputs.iter().map(|t| rec.constant("in", t).unwrap()).collect();
    let outs = f(&mut rec, &gs);
    // A taken channel is a view: read back a dense copy of it.
    let outs: Vec<_> = outs.iter().map(|t| utm::gpu::elementwise::dense(&mut rec, t).unwrap()).collect();
    let refs: Vec<_> = outs.iter().collect();
    rec.execute(0, 0.0, &refs).unwrap()
}

#[test]
fn elementwise_channel_and_spatial_kernels_match_cpu() {
    let Some(ctx) = gpu() else { return };
    let a = values(&[3, 5, 7, 9], 1);
    let b = values(&[3, 5, 7, 9], 2);
    let one = values(&[1, 2, 7, 9], 3);
    let got = run1(&ctx, &RecorderOptions::for_adapter(&ctx), &[&a, &b, &one], |r, g| {
        vec![
            r.sigmoid(&g[0]).unwrap(),
            r.add(&g[0], &g[1]).unwrap(),
            r.mul(&g[0], &g[1]).unwrap(),
            r.scale(&g[0], -2.75).unwrap(),
            r.concat(&[&g[0], &g[2], &g[1]]).unwrap(),
            r.take_channel(&g[0], 3).unwrap(),
            r.max_pool(&g[0], 5).unwrap(),
            r.upsample2(&g[0]).unwrap(),
        ]
    });
    let mut c = Cpu::default();
    let want = [
        c.sigmoid(&a).unwrap(),
        c.add(&a, &b).unwrap(),
        c.mul(&a, &b).unwrap(),
        c.scale(&a, -2.75).unwrap(),
        cpu::concat(&[&a, &one, &b]).unwrap(),
        cpu::take_channel(&a, 3).unwrap(),
        cpu::max_pool(&a, 5).unwrap(),
        cpu::upsample2(&a).unwrap(),
    ];
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_close(&format!("gpu elementwise op {i}"), g, w, GPU);
    }
}

#[test]
fn reductions_match_cpu() {
    let Some(ctx) = gpu() else { return };
    let passes = values(&[5, 3, 11, 13], 4);
    let single = values(&[1, 3, 11, 13], 5);
    // A plane larger than the 256-wide workgroup and one smaller, channel counts not multiples of 4.
    let big = values(&[1, 3, 19, 23], 6);
    let got = run1(&ctx, &RecorderOptions::for_adapter(&ctx), &[&passes, &single, &big], |r, g| {
        let (m, v) = r.mean_var(&g[0]).unwrap();
        let (m1, v1) = r.mean_var(&g[1]).unwrap();
        vec![
            m,
            v,
            m1,
            v1,
            r.softmax(&g[2], SoftmaxAxis::Spatial).unwrap(),
            r.softmax(&g[1], SoftmaxAxis::Spatial).unwrap(),
            r.softmax(&g[2], SoftmaxAxis::Channel).unwrap(),
        ]
    });
    let (m, v) = cpu::mean_var(&passes).unwrap();
    let (m1, v1) = cpu::mean_var(&single).unwrap();
    let want = [
        m,
        v,
        m1,
        v1.clone(),
        cpu::softmax(&big, SoftmaxAxis::Spatial).unwrap(),
        cpu::softmax(&single, SoftmaxAxis::Spatial).unwrap(),
        cpu::softmax(&big, SoftmaxAxis::Channel).unwrap(),
    ];
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_close(&format!("gpu reduction {i}"), g, w, GPU);
    }
    assert!(got[3].data().iter().all(|x| *x == 0.0), "T = 1: variance exactly 0");
}

/// A variance-guided fusion as the model composes it on the CPU reference: both branches' mean
/// and variance, then F by the rule's formula.
fn composed_guided_fusion(main: &Tensor, aux: &Tensor, f: GuidedFusion) -> utm::model::UtmMaps<Tensor> {
    let mut cpu = Cpu::default();
    assert!(cpu.guided_fusion(main, aux, f).unwrap().is_none(), "the reference composes the rule");
    let (main_mean, main_var) = cpu.mean_var(main).unwrap();
    let (aux_mean, aux_var) = cpu.mean_var(aux).unwrap();
    let fused = utm::model::fusion::guided_feature(&mut cpu, [&main_mean, &main_var, &aux_mean, &aux_var], f).unwrap();
    utm::model::UtmMaps { main_mean, main_var, aux_mean, aux_var, fused }
}

/// The fused SPPF pools and the one-dispatch guided fusion against the CPU's compositions of
/// the plain ops, on planes larger and smaller than a workgroup, T = 1 and T > 1, each guidance.
#[test]
fn fused_pools_and_guided_fusion_match_cpu() {
    let Some(ctx) = gpu() else { return };
    let x = values(&[2, 3, 9, 14], 7);
    let got =
        run1(&ctx, &RecorderOptions::for_adapter(&ctx), &[&x], |r, g| vec![r.pool_pyramid(&g[0], 5, 3).unwrap().expect("one kernel on the GPU")]).remove(0);
    let mut cpu = Cpu::default();
    let p1 = cpu.max_pool(&x, 5).unwrap();
    let p2 = cpu.max_pool(&p1, 5).unwrap();
    let p3 = cpu.max_pool(&p2, 5).unwrap();
    assert_close("gpu pool_pyramid", &got, &cpu.concat(&[&x, &p1, &p2, &p3]).unwrap(), GPU);
    // Workgroup reductions everywhere, subgroup reductions where the adapter has SUBGROUP.
    let reductions = if ctx.has_subgroups() { vec![false, true] } else { vec![false] };
    for (t_main, t_aux, (h, w), subgroups) in
        [(3, 3, (19, 23)), (1, 1, (5, 7)), (4, 2, (7, 9))].into_iter().flat_map(|c| reductions.iter().map(move |s| (c.0, c.1, c.2, *s)))
    {
        let main = values(&[t_main, 5, h, w], 8);
        let aux = values(&[t_aux, 5, h, w], 9);
        for guidance in [Guidance::SelfGuided, Guidance::Cross, Guidance::SharedAux] {
            let f = GuidedFusion { axis: SoftmaxAxis::Spatial, guidance };
            let options = RecorderOptions { subgroups, ..RecorderOptions::for_adapter(&ctx) };
            let got = run1(&ctx, &options, &[&main, &aux], |r, g| {
                let m = r.guided_fusion(&g[0], &g[1], f).unwrap().expect("one kernel over positions");
                vec![m.main_mean, m.main_var, m.aux_mean, m.aux_var, m.fused]
            });
            let w = composed_guided_fusion(&main, &aux, f);
            let want = [w.main_mean, w.main_var, w.aux_mean, w.aux_var, w.fused];
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_close(&format!("gpu guided fusion {guidance:?} T {t_main}/{t_aux} subgroups {subgroups} map {i}"), g, w, GPU);
            }
        }
    }
}

#[test]
fn decode_and_candidates_match_cpu() {
    let Some(ctx) = gpu() else { return };
    let head = DecodeSpec { anchors: values(&[3 * 3 * 2], 9).data().iter().map(|v| 2.0 + v).collect(), strides: vec![8.0, 16.0, 32.0], na: 3, nc: 2 };
    let levels = [values(&[1, 21, 9, 11], 1), values(&[1, 21, 5, 6], 2), values(&[1, 21, 3, 3], 3)];
    let scaled: Vec<Tensor> = levels.iter().map(|t| Tensor::new(t.shape().to_vec(), t.data().iter().map(|v| 4.0 * v).collect()).unwrap()).collect();
    let mut rec = Recorder::new(&ctx).unwrap();
    let g: Vec<_> = scaled.iter().map(|t| rec.constant("level", t).unwrap()).collect();
    let raw = rec.decode(&[&g[0], &g[1], &g[2]], &head).unwrap();
    let got = rec.execute(0, 0.0, &[&raw]).unwrap().remove(0);
    let want = cpu::decode(&[&scaled[0], &scaled[1], &scaled[2]], &head).unwrap();
    assert_close("gpu decode", &got, &want, GPU);
    // As a plan records it: the decode also appends the rows above the confidence to the
    // candidate list, each with its row index.
    let conf = 0.3;
    let mut rec = Recorder::with(&ctx, RecorderOptions { compact: true, ..RecorderOptions::for_adapter(&ctx) }).unwrap();
    let g: Vec<_> = scaled.iter().map(|t| rec.constant("level", t).unwrap()).collect();
    let raw = rec.decode(&[&g[0], &g[1], &g[2]], &head).unwrap();
    let (count, cands) = rec.candidates.clone().unwrap();
    assert_eq!(rec.step_layouts().len(), 1, "decode and compaction in one dispatch");
    let out = rec.execute(0, conf, &[&raw, &count, &cands]).unwrap();
    let n = out[1].data()[0].to_bits() as usize;
    let no = head.no();
    let mut got_rows: Vec<usize> = out[2].data().chunks(no + 1).take(n).map(|c| c[0] as usize).collect();
    got_rows.sort_unstable();
    let want_rows: Vec<usize> = want
        .data()
        .chunks(no)
        .enumerate()
        .filter(|(_, r)| r[4] > conf && r[5..].iter().map(|c| c * r[4]).fold(-1.0f32, f32::max) > conf)
        .map(|(i, _)| i)
        .collect();
    assert!(!want_rows.is_empty() && want_rows.len() < want.data().len() / no, "the threshold splits the rows");
    assert_eq!(got_rows, want_rows);
}

#[test]
fn matmul_yardstick_matches_cpu() {
    let Some(ctx) = gpu() else { return };
    // Odd row counts and depths; 132 columns (33 vec4: a last 8-column tile half outside) for the
    // register kernels, 131 for the workgroup-tiled one.
    for kernel in utm::gpu::matmul::KERNELS {
        let (m, k, n) = (67, 45, if kernel == Kernel::Matmul { 131 } else { 132 });
        let a = values(&[m, k], 1);
        let b = values(&[k, n], 2);
        let mut rec = Recorder::new(&ctx).unwrap();
        let (ga, gb) = (rec.constant("a", &a).unwrap(), rec.constant("b", &b).unwrap());
        let gc = utm::gpu::matmul::record(&mut rec, &ga, &gb, kernel).unwrap();
        let got = rec.execute(0, 0.0, &[&gc]).unwrap().remove(0);
        let mut want = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                want[i * n + j] = (0..k).map(|t| a.data()[i * k + t] * b.data()[t * n + j]).sum();
            }
        }
        assert_close(&format!("gpu {}", kernel.name()), &got, &Tensor::new(vec![m, n], want).unwrap(), GPU);
    }
    let mut rec = Recorder::new(&ctx).unwrap();
    let (a, b) = (rec.tensor(vec![4, 4]).unwrap(), rec.tensor(vec![4, 6]).unwrap());
    assert!(utm::gpu::matmul::record(&mut rec, &a, &b, Kernel::MatmulReg8).is_err(), "6 columns are not vec4s");
}

/// Each launcher's parameter struct has the size of its shader's `params` uniform, and it binds as
/// many buffers as the shader declares: every kernel is recorded (a tiny UTM of every fusion rule
/// with MC dropout, the candidate compaction, the ops fused away in models, the matmuls) and
/// compared with the composed source.
#[test]
fn launcher_parameters_and_bindings_match_their_shaders() {
    let Some(ctx) = gpu() else { return };
    let mut layouts = Vec::new();
    for (name, family) in utm::model::Fusion::NAMES.into_iter().flat_map(|n| ConvFamily::ALL.map(|f| (n, f))) {
        let model = utm::model::Model::load(&utm::checkpoint::Checkpoint::from_bytes(&common::synth::tiny_utm(name, 1)).unwrap()).unwrap();
        let mut rec = Recorder::with(&ctx, RecorderOptions { conv: ConvChoice::Family(family), ..RecorderOptions::for_adapter(&ctx) }).unwrap();
        let mc = utm::model::ForwardOptions { mc: Some(utm::McOptions { samples: 2, seed: 1 }) };
        let out = model.forward(&mut rec, &Tensor::zeros(vec![1, 3, 64, 64]), &mc).unwrap();
        let count = rec.tensor(vec![1]).unwrap();
        let cands = rec.tensor(vec![out.raw.shape[1], out.raw.shape[2] + 1]).unwrap();
        utm::gpu::detect::compact(&mut rec, &out.raw, &count, &cands).unwrap();
        // Ops the models no longer record on the GPU (fused into pool_pyramid and guided_fusion),
        // and the general register convolution (the tuner's fallback for every shape).
        let (a, b) = (rec.tensor(vec![4, 4]).unwrap(), rec.tensor(vec![4, 4]).unwrap());
        for k in utm::gpu::matmul::KERNELS {
            utm::gpu::matmul::record(&mut rec, &a, &b, k).unwrap();
        }
        layouts.extend(rec.step_layouts());
    }
    // Ops the models no longer record on the GPU (fused into pool_pyramid and guided_fusion),
    // the general register convolution (the tuner's fallback for every shape), and both
    // reductions of the guided fusion (the models record the adapter's one).
    for subgroups in [false, true].into_iter().filter(|s| !s || ctx.has_subgroups()) {
        let options = RecorderOptions { conv: ConvChoice::Kernel(Kernel::Conv2dReg), subgroups, ..RecorderOptions::for_adapter(&ctx) };
        let mut rec = Recorder::with(&ctx, options).unwrap();
        let t = rec.tensor(vec![2, 3, 5, 7]).unwrap();
        rec.conv(&t, &conv(3, 4, 3, 1, 1, 2), Epilogue::default()).unwrap();
        rec.max_pool(&t, 5).unwrap();
        rec.mean_var(&t).unwrap();
        rec.softmax(&t, SoftmaxAxis::Spatial).unwrap();
        rec.guided_fusion(&t, &t, GuidedFusion { axis: SoftmaxAxis::Spatial, guidance: Guidance::SelfGuided }).unwrap();
        layouts.extend(rec.step_layouts());
    }
    for k in Kernel::ALL.into_iter().filter(|k| *k != Kernel::GuidedFusionSubgroup || ctx.has_subgroups()) {
        let recorded: Vec<_> = layouts.iter().filter(|l| l.0 == k).collect();
        assert!(!recorded.is_empty(), "{}: never recorded", k.name());
        let module = naga::front::wgsl::parse_str(&k.source()).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let bound: Vec<_> = module.global_variables.iter().filter(|(_, v)| v.binding.is_some()).collect();
        let params = bound.iter().find(|(_, v)| v.name.as_deref() == Some("params")).unwrap_or_else(|| panic!("{}: no params", k.name()));
        let size = layouter[params.1.ty].size as usize;
        for &&(_, bytes, binds) in &recorded {
            assert_eq!(bytes, size, "{}: parameter struct size", k.name());
            assert_eq!(binds + 1, bound.len(), "{}: bindings", k.name());
        }
    }
}
