//! One test suite, every backend (tract's habit): a [`Runner`] runs a whole model forward on the
//! CPU reference, the fast CPU backend or as a GPU plan and hands back host tensors, so the golden,
//! fusion and MC tests are written once. The GPU runner is present where an adapter exists (and
//! required with `UTM_REQUIRE_GPU=1`).
#![allow(dead_code)]

use utm::backend::cpu::Cpu;
use utm::backend::fast::FastCpu;
use utm::gpu::kernels::ConvFamily;
use utm::gpu::{GpuContext, GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, Model, UtmMaps};
use utm::Tensor;

use super::gpu::gpu;
use super::Tol;

/// Where a suite test runs.
pub enum Runner {
    Cpu(Cpu),
    /// The fast CPU backend on this many threads (a fresh backend per forward: it serves one model).
    Fast(usize),
    /// A GPU plan with one convolution design: every variant a plan can pick is run by the suite.
    Gpu(std::rc::Rc<GpuContext>, ConvFamily),
}

/// What a forward gives back on the host.
pub struct HostOutput {
    pub raw: Tensor,
    pub maps: Option<UtmMaps<Tensor>>,
    /// The requested layer outputs, in request order.
    pub layers: Vec<(usize, Tensor)>,
    /// GPU: the candidate rows the plan compacted above `conf` (None on the CPU).
    pub candidates: Option<Vec<f32>>,
}

/// The CPU reference, the fast CPU backend on one thread and on three (its tiles split
/// unevenly), then the GPU with each convolution design when there is one.
pub fn runners() -> Vec<Runner> {
    let mut v = vec![Runner::Cpu(Cpu::default()), Runner::Fast(1), Runner::Fast(3)];
    if let Some(ctx) = gpu().map(std::rc::Rc::new) {
        v.extend(ConvFamily::ALL.map(|f| Runner::Gpu(ctx.clone(), f)));
    }
    v
}

impl Runner {
    pub fn name(&self) -> String {
        match self {
            Runner::Cpu(_) => "cpu".into(),
            Runner::Fast(t) => format!("fast cpu {t} threads"),
            Runner::Gpu(_, f) => format!("gpu {f:?}"),
        }
    }

    /// The tolerance for this backend against the CPU reference over a whole network: exact
    /// for the reference itself, float32 drift of two summation orders for the GPU.
    pub fn vs_cpu(&self) -> Tol {
        match self {
            Runner::Cpu(_) => super::CLOSE,
            Runner::Fast(_) => super::FAST_NET,
            Runner::Gpu(..) => super::GPU_NET,
        }
    }

    /// `model` on `input` with `opts` (MC seed included), reading back `layers` too.
    pub fn forward(&mut self, model: &Model, input: &Tensor, opts: &ForwardOptions, layers: &[usize], conf: f32) -> HostOutput {
        match self {
            Runner::Cpu(cpu) => {
                let out = model.forward(cpu, input, opts).unwrap();
                let picked = layers.iter().map(|&l| (l, out.layers[l].clone().unwrap())).collect();
                HostOutput { raw: out.raw, maps: out.maps, layers: picked, candidates: None }
            }
            Runner::Fast(threads) => {
                let mut fast = FastCpu::new(*threads).unwrap();
                let out = model.forward(&mut fast, input, opts).unwrap();
                let host = |t: &utm::backend::fast::FastTensor| fast.download(t).unwrap();
                let picked = layers.iter().map(|&l| (l, host(out.layers[l].as_ref().unwrap()))).collect();
                let maps = out.maps.as_ref().map(|m| UtmMaps {
                    main_mean: host(&m.main_mean),
                    main_var: host(&m.main_var),
                    aux_mean: host(&m.aux_mean),
                    aux_var: host(&m.aux_var),
                    fused: host(&m.fused),
                });
                HostOutput { raw: host(&out.raw), maps, layers: picked, candidates: None }
            }
            Runner::Gpu(ctx, family) => {
                let (h, w) = (input.shape()[2], input.shape()[3]);
                let req = PlanRequest { raw: true, maps: model.utm.is_some(), layers: layers.to_vec(), conv: Some(*family), ..Default::default() };
                let weights = GpuWeights::for_model(model.uid);
                let plan = Plan::build(ctx, model, &weights, h, w, opts, &req).unwrap();
                let seed = opts.mc.map_or(0, |m| m.seed);
                let out = plan.run(ctx, input, seed, conf).unwrap();
                HostOutput { raw: out.raw.unwrap(), maps: out.maps, layers: out.layers, candidates: Some(out.candidates) }
            }
        }
    }
}

/// The five maps with their names, for comparing map by map.
pub fn named_maps(m: &UtmMaps<Tensor>) -> [(&'static str, &Tensor); 5] {
    [("main_mean", &m.main_mean), ("main_var", &m.main_var), ("aux_mean", &m.aux_mean), ("aux_var", &m.aux_var), ("fused", &m.fused)]
}
