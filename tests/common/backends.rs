//! One test suite, every backend (tract's habit): a [`Runner`] runs a whole model forward on the
//! CPU reference or as a GPU plan and hands back host tensors, so the golden, fusion and MC tests
//! are written once. The GPU runner is present where an adapter exists (and required with
//! `UTM_REQUIRE_GPU=1`).
#![allow(dead_code)]

use utm::backend::cpu::Cpu;
use utm::gpu::kernels::ConvFamily;
use utm::gpu::{GpuContext, GpuWeights, Plan, PlanRequest};
use utm::model::{ForwardOptions, Model, UtmMaps};
use utm::Tensor;

use super::gpu::gpu;
use super::Tol;

/// Where a suite test runs.
pub enum Runner {
    Cpu(Cpu),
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

/// The CPU reference, then the GPU with each convolution design when there is one.
pub fn runners() -> Vec<Runner> {
    let mut v = vec![Runner::Cpu(Cpu::default())];
    if let Some(ctx) = gpu().map(std::rc::Rc::new) {
        v.extend(ConvFamily::ALL.map(|f| Runner::Gpu(ctx.clone(), f)));
    }
    v
}

impl Runner {
    pub fn name(&self) -> String {
        match self {
            Runner::Cpu(_) => "cpu".into(),
            Runner::Gpu(_, f) => format!("gpu {f:?}"),
        }
    }

    /// The tolerance for this backend against the CPU reference over a whole network: exact
    /// for the reference itself, float32 drift of two summation orders for the GPU.
    pub fn vs_cpu(&self) -> Tol {
        match self {
            Runner::Cpu(_) => super::CLOSE,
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
