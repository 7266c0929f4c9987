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
    /// One convolution's weights, or a grouped pair's one after the other.
    ConvWeight(ConvIds, Precision),
    /// Transposed (kdim, stride) with the output channels padded to `stride` by zeros.
    ConvWeightT(ConvIds, Precision),
    ConvBias(ConvIds),
    Anchors,
}

/// The convolutions of one (possibly grouped) dispatch.
type ConvIds = (ConvId, Option<ConvId>);

fn ids(convs: &[&Conv2d]) -> ConvIds {
    (convs.first().map_or(ConvId::default(), |c| c.id), convs.get(1).map(|c| c.id))
}

fn names(convs: &[&Conv2d]) -> String {
    convs.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(" + ")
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
    fn get<D: AsRef<[f32]>>(
        &self, ctx: &GpuContext, part: Part, label: &str, len: usize, precision: Precision, data: impl FnOnce() -> D,
    ) -> Result<Arc<wgpu::Buffer>> {
        if self.0.model.is_none() {
            return Ok(Arc::new(ctx.upload(label, data().as_ref(), precision)?));
        }
        let mut bufs = self.0.bufs.lock().map_err(|_| UtmError::Internal("weight store poisoned".into()))?;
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

    /// The folded weights (c2, c1, k, k) stored at `precision` and the bias (c2, f32) of `convs`
    /// (one, or a grouped pair's one group after the other).
    pub fn conv(&self, ctx: &GpuContext, convs: &[&Conv2d], precision: Precision) -> Result<(Arc<wgpu::Buffer>, Arc<wgpu::Buffer>)> {
        let len = convs.iter().map(|c| c.weight.len()).sum();
        let data = || convs.iter().flat_map(|c| c.weight.iter().copied()).collect::<Vec<f32>>();
        let w = self.get(ctx, Part::ConvWeight(ids(convs), precision), &format!("{}.weight", names(convs)), len, precision, data)?;
        Ok((w, self.bias(ctx, convs)?))
    }

    fn bias(&self, ctx: &GpuContext, convs: &[&Conv2d]) -> Result<Arc<wgpu::Buffer>> {
        let len = convs.iter().map(|c| c.bias.len()).sum();
        let data = || convs.iter().flat_map(|c| c.bias.iter().copied()).collect::<Vec<f32>>();
        self.get(ctx, Part::ConvBias(ids(convs)), &format!("{}.bias", names(convs)), len, Precision::F32, data)
    }

    /// The folded weights transposed to (c1 * k * k, stride), output channels padded with zeros to
    /// `stride` (a multiple of 8), and the bias: what the register-tiled kernels read as vec4.
    pub fn conv_transposed(&self, ctx: &GpuContext, convs: &[&Conv2d], stride: usize, precision: Precision) -> Result<(Arc<wgpu::Buffer>, Arc<wgpu::Buffer>)> {
        let per: usize = convs.first().map_or(0, |c| c.c1 * c.k * c.k * stride);
        let transposed = || {
            let mut t = vec![0.0f32; per * convs.len()];
            for (g, c) in convs.iter().enumerate() {
                let kdim = c.c1 * c.k * c.k;
                for m in 0..c.c2 {
                    for k in 0..kdim {
                        t[g * per + k * stride + m] = c.weight[m * kdim + k];
                    }
                }
            }
            t
        };
        let label = format!("{}.weight (transposed)", names(convs));
        let w = self.get(ctx, Part::ConvWeightT(ids(convs), precision), &label, per * convs.len(), precision, transposed)?;
        Ok((w, self.bias(ctx, convs)?))
    }

    /// The Detect anchors (nl, na, 2).
    pub fn anchors(&self, ctx: &GpuContext, spec: &DecodeSpec) -> Result<Arc<wgpu::Buffer>> {
        self.get(ctx, Part::Anchors, "detect.anchors", spec.anchors.len(), Precision::F32, || &spec.anchors)
    }
}
