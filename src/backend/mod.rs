//! The backend trait: the tensor operations the model is written over. The CPU reference
//! ([`cpu::Cpu`]) is the first backend and the oracle for every other one; a backend's tensors are
//! opaque handles, so a GPU backend can record the same calls as a plan.

pub mod cost;
pub mod cpu;
pub mod ops;
pub mod shapes;

pub use ops::{Bottleneck, Conv2d, ConvId, CspBlock, DecodeSpec, Dropout, Epilogue, Guidance, GuidedFusion, SoftmaxAxis, UtmMaps};

use crate::error::Result;
use crate::tensor::Tensor;

/// The operations of the UTM forward. Tensors are rank 4 `(N, C, H, W)` except [`Backend::decode`]'s
/// output `(1, rows, 5 + nc)`; N is 1 or the number of MC passes.
pub trait Backend {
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

    /// Both branches' mean and variance over the passes and the variance-guided fusion F of
    /// them; the default composes the ops above exactly as docs/model.md writes the rule.
    fn guided_fusion(&mut self, main: &Self::Tensor, aux: &Self::Tensor, f: GuidedFusion) -> Result<UtmMaps<Self::Tensor>>
    where
        Self: Sized,
    {
        compose_guided_fusion(self, main, aux, f)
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

    /// Two C3 blocks of one structure on their own inputs, as [`Backend::conv_pair`] for convolutions.
    fn csp_pair(&mut self, xs: [&Self::Tensor; 2], blocks: [&CspBlock; 2], drops: [&[Option<Dropout>]; 2]) -> Result<[Self::Tensor; 2]>
    where
        Self: Sized,
    {
        Ok([self.csp(xs[0], blocks[0], drops[0])?, self.csp(xs[1], blocks[1], drops[1])?])
    }

    /// A C3 block on `xs` with `drops[i]` the dropout of its convolution `i` (local order, see
    /// [`CspBlock`]); the default composes conv and concat in the block's order.
    fn csp(&mut self, xs: &Self::Tensor, block: &CspBlock, drops: &[Option<Dropout>]) -> Result<Self::Tensor>
    where
        Self: Sized,
    {
        compose_csp(self, xs, block, drops)
    }

    /// The max pools of SPPF with their input: `concat(x, p(x), p(p(x)), ...)` with `levels` pools
    /// of kernel `k` (`levels + 1` blocks of channels); the default composes max_pool and concat.
    fn pool_pyramid(&mut self, xs: &Self::Tensor, k: usize, levels: usize) -> Result<Self::Tensor>
    where
        Self: Sized,
    {
        let mut blocks = vec![xs.clone()];
        for _ in 0..levels {
            let next = self.max_pool(blocks.last().unwrap_or(xs), k)?;
            blocks.push(next);
        }
        let refs: Vec<&Self::Tensor> = blocks.iter().collect();
        self.concat(&refs)
    }
}

/// [`Backend::csp`] composed of convolutions and a Concat, as the block is written.
pub fn compose_csp<B: Backend>(b: &mut B, xs: &B::Tensor, blk: &CspBlock, drops: &[Option<Dropout>]) -> Result<B::Tensor> {
    let d = |i: usize| drops.get(i).copied().flatten();
    let mut a = b.conv(xs, &blk.cv1, Epilogue { dropout: d(0), residual: None })?;
    for (j, m) in blk.m.iter().enumerate() {
        let h = b.conv(&a, &m.cv1, Epilogue { dropout: d(3 + 2 * j), residual: None })?;
        let residual = if blk.shortcut { Some(&a) } else { None };
        a = b.conv(&h, &m.cv2, Epilogue { dropout: d(4 + 2 * j), residual })?;
    }
    let bx = b.conv(xs, &blk.cv2, Epilogue { dropout: d(1), residual: None })?;
    let cat = b.concat(&[&a, &bx])?;
    b.conv(&cat, &blk.cv3, Epilogue { dropout: d(2), residual: None })
}

/// [`Backend::guided_fusion`] composed of the backend's elementwise ops, in docs/model.md's order.
pub fn compose_guided_fusion<B: Backend>(b: &mut B, main: &B::Tensor, aux: &B::Tensor, f: GuidedFusion) -> Result<UtmMaps<B::Tensor>> {
    let (main_mean, main_var) = b.mean_var(main)?;
    let (aux_mean, aux_var) = b.mean_var(aux)?;
    let fused = guided_feature(b, [&main_mean, &main_var, &aux_mean, &aux_var], f)?;
    Ok(UtmMaps { main_mean, main_var, aux_mean, aux_var, fused })
}

/// F of a variance-guided fusion from the branches' `[M_m, V_m, M_a, V_a]`, composed of the
/// backend's elementwise ops exactly as docs/model.md writes each rule.
pub fn guided_feature<B: Backend>(b: &mut B, [mm, vm, ma, va]: [&B::Tensor; 4], f: GuidedFusion) -> Result<B::Tensor> {
    let weight = |b: &mut B, v: &B::Tensor| -> Result<B::Tensor> {
        let s = b.sigmoid(v)?;
        b.softmax(&s, f.axis)
    };
    match f.guidance {
        Guidance::SelfGuided | Guidance::Cross => {
            let (wm, wa) = match f.guidance {
                Guidance::SelfGuided => (weight(b, vm)?, weight(b, va)?),
                _ => (weight(b, va)?, weight(b, vm)?),
            };
            let x = b.mul(&wm, mm)?;
            let y = b.mul(&wa, ma)?;
            b.add(&x, &y)
        }
        Guidance::SharedAux => {
            let w = weight(b, va)?;
            let sum = b.add(mm, ma)?;
            b.mul(&sum, &w)
        }
    }
}
