//! The backend trait: the tensor operations the model is written over. The CPU reference
//! ([`cpu::Cpu`]) is the first backend and the oracle for every other one; a backend's tensors are
//! opaque handles, so a GPU backend can record the same calls as a plan. The model composes every
//! formula (a C3 block, SPPF, a fusion rule) from these ops; a backend with a faster kernel
//! sequence for one answers its optional op ([`Backend::csp`], [`Backend::guided_fusion`], ...),
//! built with the shared dispatch rewrites of [`rewrite`].

pub mod cost;
pub mod cpu;
pub mod fast;
pub mod ops;
pub mod rewrite;
pub mod shapes;

pub use ops::{Bottleneck, Conv2d, ConvId, CspBlock, DecodeSpec, Dropout, Epilogue, Guidance, GuidedFusion, SoftmaxAxis, UtmMaps};

use crate::error::Result;
use crate::tensor::Tensor;

/// The operations of the UTM forward. Tensors are rank 4 `(N, C, H, W)` except [`Backend::decode`]'s
/// output `(1, rows, 5 + nc)`; N is 1 or the number of MC passes.
pub trait Backend {
    /// The backend's opaque tensor handle (host data on the CPU, a GPU buffer, a shape for
    /// [`cost::CostCounter`]).
    type Tensor: Clone;

    /// A human-readable name of the device this backend runs on.
    fn name(&self) -> String;
    /// Names the part of the model (a layer) the ops that follow belong to; a profiling backend
    /// groups its timings by it. Computing backends ignore it.
    fn scope(&mut self, _name: &str) {}
    /// Host tensor to backend tensor (the network input).
    fn upload(&mut self, xs: &Tensor) -> Result<Self::Tensor>;

    /// Convolution with the folded weights and bias of `conv`, then the epilogue.
    fn conv(&mut self, xs: &Self::Tensor, conv: &Conv2d, epi: Epilogue<'_, Self::Tensor>) -> Result<Self::Tensor>;
    /// Channel `c` of `xs` as a one-channel tensor.
    fn take_channel(&mut self, xs: &Self::Tensor, c: usize) -> Result<Self::Tensor>;
    /// Concatenation along channels, in order; batch-1 inputs broadcast over the passes.
    fn concat(&mut self, xs: &[&Self::Tensor]) -> Result<Self::Tensor>;
    /// Max pool, kernel `k`, stride 1, padding `k / 2` (padding never wins).
    fn max_pool(&mut self, xs: &Self::Tensor, k: usize) -> Result<Self::Tensor>;
    /// Nearest-neighbour upsampling by 2.
    fn upsample2(&mut self, xs: &Self::Tensor) -> Result<Self::Tensor>;
    /// Mean and unbiased variance over the batch (the MC passes); a batch of 1 gives variance 0.
    fn mean_var(&mut self, xs: &Self::Tensor) -> Result<(Self::Tensor, Self::Tensor)>;
    /// Elementwise logistic sigmoid.
    fn sigmoid(&mut self, xs: &Self::Tensor) -> Result<Self::Tensor>;
    /// Softmax over positions or channels.
    fn softmax(&mut self, xs: &Self::Tensor, axis: SoftmaxAxis) -> Result<Self::Tensor>;
    /// Elementwise product (same shapes).
    fn mul(&mut self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor>;
    /// Elementwise sum (same shapes).
    fn add(&mut self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor>;
    /// Every element times the number `s`.
    fn scale(&mut self, xs: &Self::Tensor, s: f32) -> Result<Self::Tensor>;
    /// Detect decode (docs/model.md section 4) of the per-level head convolution outputs.
    fn decode(&mut self, xs: &[&Self::Tensor], spec: &DecodeSpec) -> Result<Self::Tensor>;

    /// Both branches' mean and variance over the passes and the variance-guided fusion F of them,
    /// where the backend has one kernel for it; `None` (the default): the model composes the rule
    /// from the ops above (`model::fusion`).
    fn guided_fusion(&mut self, _main: &Self::Tensor, _aux: &Self::Tensor, _f: GuidedFusion) -> Result<Option<UtmMaps<Self::Tensor>>> {
        Ok(None)
    }

    /// Two convolutions of one geometry on their own inputs (the two UTM branches' layers): a
    /// backend may run them as one grouped dispatch; the default runs them one after the other.
    fn conv_pair(&mut self, xs: [&Self::Tensor; 2], convs: [&Conv2d; 2], epis: [Epilogue<'_, Self::Tensor>; 2]) -> Result<[Self::Tensor; 2]>
    where
        Self: Sized,
    {
        let [e0, e1] = epis;
        Ok([self.conv(xs[0], convs[0], e0)?, self.conv(xs[1], convs[1], e1)?])
    }

    /// A C3 block on `xs` (`drops[i]` the dropout of its convolution `i`, local order, see
    /// [`CspBlock`]) where the backend has a kernel sequence of its own for it; `None` (the
    /// default): the model composes the block from convolutions and a Concat (`model::blocks`).
    fn csp(&mut self, _xs: &Self::Tensor, _block: &CspBlock, _drops: &[Option<Dropout>]) -> Result<Option<Self::Tensor>> {
        Ok(None)
    }

    /// Two C3 blocks of one structure on their own inputs, as [`Backend::conv_pair`] for
    /// convolutions; `None` (the default): the model runs them one after the other.
    fn csp_pair(&mut self, _xs: [&Self::Tensor; 2], _blocks: [&CspBlock; 2], _drops: [&[Option<Dropout>]; 2]) -> Result<Option<[Self::Tensor; 2]>> {
        Ok(None)
    }

    /// SPPF's pools with their input, `concat(x, p(x), p(p(x)), ...)` with `levels` pools of kernel
    /// `k`, where the backend has one kernel for it; `None` (the default): the model composes
    /// max_pool and concat.
    fn pool_pyramid(&mut self, _xs: &Self::Tensor, _k: usize, _levels: usize) -> Result<Option<Self::Tensor>> {
        Ok(None)
    }
}
