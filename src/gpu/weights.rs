//! The GPU copies of one model's weights: each convolution's folded weights and bias and the
//! Detect anchors, uploaded once per loaded model (keyed by [`ConvId`], the convolution's place in
//! the model) and shared by that model's plans, which hold them and free them with the last one.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::backend::{Conv2d, ConvId, DecodeSpec};
use crate::error::{Result, UtmError};
use crate::gpu::context::GpuContext;
use crate::gpu::kernels::Precision;

/// What one weight buffer holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Part {
    ConvWeight(ConvId, Precision),
    /// Transposed (kdim, stride) with the output channels padded to `stride` by zeros.
    ConvWeightT(ConvId, Precision),
    ConvBias(ConvId),
    Anchors,
}

struct Inner {
    /// The [`crate::model::Model::uid`] these weights belong to; `None`: not cached (kernel tests).
    model: Option<u64>,
    bufs: Mutex<HashMap<Part, Arc<wgpu::Buffer>>>,
}

/// One model's weights on one device; clones share the buffers.
#[derive(Clone)]
pub struct GpuWeights(Arc<Inner>);

impl GpuWeights {
    /// An empty store for the model with `uid`: buffers are uploaded the first time a plan asks.
    pub fn for_model(uid: u64) -> Self {
        GpuWeights(Arc::new(Inner { model: Some(uid), bufs: Mutex::new(HashMap::new()) }))
    }

    /// A store that caches nothing: every request uploads (stand-alone kernels in tests and benchmarks,
    /// whose convolutions have no model to be unique in).
    pub fn uncached() -> Self {
        GpuWeights(Arc::new(Inner { model: None, bufs: Mutex::new(HashMap::new()) }))
    }

    /// An error unless these are the weights of the model with `uid`.
    pub fn check_owner(&self, uid: u64) -> Result<()> {
        match self.0.model {
            Some(m) if m == uid => Ok(()),
            _ => Err(UtmError::Input("these GPU weights belong to another model; make them with GpuWeights::for_model(model.uid)".into())),
        }
    }

    /// The buffer of `part` (`len` values stored at `precision`), made from `data()` the first time.
    fn get<D: AsRef<[f32]>>(&self, ctx: &GpuContext, part: Part, label: &str, len: usize, precision: Precision, data: impl FnOnce() -> D) -> Result<Arc<wgpu::Buffer>> {
        if self.0.model.is_none() {
            return Ok(Arc::new(ctx.upload(label, data().as_ref(), precision)?));
        }
        let mut bufs = self.0.bufs.lock().map_err(|_| UtmError::Gpu("weight store poisoned".into()))?;
        if let Some(b) = bufs.get(&part) {
            if b.size() != ((precision.bytes() * len) as u64).max(4).next_multiple_of(4) {
                return Err(UtmError::Gpu(format!("{label}: weights of another size are stored under {part:?}")));
            }
            return Ok(b.clone());
        }
        let b = Arc::new(ctx.upload(label, data().as_ref(), precision)?);
        bufs.insert(part, b.clone());
        Ok(b)
    }

    /// The folded weights (c2, c1, k, k) stored at `precision` and the bias (c2, f32) of `c`.
    pub fn conv(&self, ctx: &GpuContext, c: &Conv2d, precision: Precision) -> Result<(Arc<wgpu::Buffer>, Arc<wgpu::Buffer>)> {
        let w = self.get(ctx, Part::ConvWeight(c.id, precision), &format!("{}.weight", c.name), c.weight.len(), precision, || &c.weight)?;
        Ok((w, self.bias(ctx, c)?))
    }

    fn bias(&self, ctx: &GpuContext, c: &Conv2d) -> Result<Arc<wgpu::Buffer>> {
        self.get(ctx, Part::ConvBias(c.id), &format!("{}.bias", c.name), c.bias.len(), Precision::F32, || &c.bias)
    }

    /// The folded weights transposed to (c1 * k * k, stride), output channels padded with zeros to
    /// `stride` (a multiple of 8), and the bias: what the register-tiled kernels read as vec4.
    pub fn conv_transposed(&self, ctx: &GpuContext, c: &Conv2d, stride: usize, precision: Precision) -> Result<(Arc<wgpu::Buffer>, Arc<wgpu::Buffer>)> {
        let kdim = c.c1 * c.k * c.k;
        let transposed = || {
            let mut t = vec![0.0f32; kdim * stride];
            for m in 0..c.c2 {
                for k in 0..kdim {
                    t[k * stride + m] = c.weight[m * kdim + k];
                }
            }
            t
        };
        let w = self.get(ctx, Part::ConvWeightT(c.id, precision), &format!("{}.weight (transposed)", c.name), kdim * stride, precision, transposed)?;
        Ok((w, self.bias(ctx, c)?))
    }

    /// The Detect anchors (nl, na, 2).
    pub fn anchors(&self, ctx: &GpuContext, spec: &DecodeSpec) -> Result<Arc<wgpu::Buffer>> {
        self.get(ctx, Part::Anchors, "detect.anchors", spec.anchors.len(), Precision::F32, || &spec.anchors)
    }
}
