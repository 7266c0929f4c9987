//! The GPU backend: [`Recorder`] implements [`Backend`] by handing each op to its launcher, so
//! running the model over a recorder records the frame.

use crate::backend::{Backend, Conv2d, DecodeSpec, Epilogue, GuidedFusion, SoftmaxAxis, UtmMaps};
use crate::error::Result;
use crate::gpu::recorder::{GpuTensor, Recorder};
use crate::gpu::{conv, detect, elementwise, reduce};
use crate::tensor::Tensor;

impl Backend for Recorder<'_> {
    type Tensor = GpuTensor;

    fn name(&self) -> String {
        self.ctx.describe()
    }

    fn scope(&mut self, name: &str) {
        self.scope = name.to_string();
    }

    fn upload(&mut self, xs: &Tensor) -> Result<GpuTensor> {
        self.input_tensor(xs.shape().to_vec())
    }

    fn conv(&mut self, xs: &GpuTensor, c: &Conv2d, epi: Epilogue<'_, GpuTensor>) -> Result<GpuTensor> {
        conv::record(self, xs, c, &epi)
    }

    fn take_channel(&mut self, xs: &GpuTensor, c: usize) -> Result<GpuTensor> {
        elementwise::take_channel(self, xs, c)
    }

    fn concat(&mut self, xs: &[&GpuTensor]) -> Result<GpuTensor> {
        elementwise::concat(self, xs)
    }

    fn max_pool(&mut self, xs: &GpuTensor, k: usize) -> Result<GpuTensor> {
        elementwise::max_pool(self, xs, k)
    }

    fn upsample2(&mut self, xs: &GpuTensor) -> Result<GpuTensor> {
        elementwise::upsample2(self, xs)
    }

    fn mean_var(&mut self, xs: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
        reduce::mean_var(self, xs)
    }

    fn sigmoid(&mut self, xs: &GpuTensor) -> Result<GpuTensor> {
        elementwise::unary(self, xs, elementwise::Op::Sigmoid)
    }

    fn softmax(&mut self, xs: &GpuTensor, axis: SoftmaxAxis) -> Result<GpuTensor> {
        reduce::softmax(self, xs, axis)
    }

    fn mul(&mut self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        elementwise::binary(self, a, b, elementwise::Op::Mul)
    }

    fn add(&mut self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        elementwise::binary(self, a, b, elementwise::Op::Add)
    }

    fn decode(&mut self, xs: &[&GpuTensor], spec: &DecodeSpec) -> Result<GpuTensor> {
        detect::decode(self, xs, spec)
    }

    fn guided_fusion(&mut self, main: &GpuTensor, aux: &GpuTensor, f: GuidedFusion) -> Result<UtmMaps<GpuTensor>> {
        reduce::guided_fusion(self, main, aux, f)
    }

    fn pool_pyramid(&mut self, xs: &GpuTensor, k: usize, levels: usize) -> Result<GpuTensor> {
        elementwise::pool_pyramid(self, xs, k, levels)
    }
}
