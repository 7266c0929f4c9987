//! The GPU backend: [`Recorder`] implements [`Backend`] by handing each op to its launcher, so
//! running the model over a recorder records the frame. Channel views (a taken channel) go to the
//! launchers that read them in place (convolution, Concat); the others get a dense copy.

use crate::backend::{Backend, Conv2d, CspBlock, DecodeSpec, Dropout, Epilogue, GuidedFusion, SoftmaxAxis, UtmMaps};
use crate::error::Result;
use crate::gpu::recorder::{GpuTensor, Recorder};
use crate::gpu::{conv, csp, detect, elementwise, reduce};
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
        elementwise::take_channel(xs, c)
    }

    fn concat(&mut self, xs: &[&GpuTensor]) -> Result<GpuTensor> {
        elementwise::concat(self, xs)
    }

    fn max_pool(&mut self, xs: &GpuTensor, k: usize) -> Result<GpuTensor> {
        let xs = &elementwise::dense(self, xs)?;
        elementwise::max_pool(self, xs, k)
    }

    fn upsample2(&mut self, xs: &GpuTensor) -> Result<GpuTensor> {
        let xs = &elementwise::dense(self, xs)?;
        elementwise::upsample2(self, xs)
    }

    fn mean_var(&mut self, xs: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
        let xs = &elementwise::dense(self, xs)?;
        reduce::mean_var(self, xs)
    }

    fn sigmoid(&mut self, xs: &GpuTensor) -> Result<GpuTensor> {
        let xs = &elementwise::dense(self, xs)?;
        elementwise::unary(self, xs, elementwise::Op::Sigmoid)
    }

    fn softmax(&mut self, xs: &GpuTensor, axis: SoftmaxAxis) -> Result<GpuTensor> {
        let xs = &elementwise::dense(self, xs)?;
        reduce::softmax(self, xs, axis)
    }

    fn mul(&mut self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        let (a, b) = (&elementwise::dense(self, a)?, &elementwise::dense(self, b)?);
        elementwise::binary(self, a, b, elementwise::Op::Mul)
    }

    fn add(&mut self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        let (a, b) = (&elementwise::dense(self, a)?, &elementwise::dense(self, b)?);
        elementwise::binary(self, a, b, elementwise::Op::Add)
    }

    fn decode(&mut self, xs: &[&GpuTensor], spec: &DecodeSpec) -> Result<GpuTensor> {
        let dense = xs.iter().map(|x| elementwise::dense(self, x)).collect::<Result<Vec<_>>>()?;
        let xs: Vec<&GpuTensor> = dense.iter().collect();
        detect::decode(self, &xs, spec)
    }

    fn guided_fusion(&mut self, main: &GpuTensor, aux: &GpuTensor, f: GuidedFusion) -> Result<UtmMaps<GpuTensor>> {
        let (main, aux) = (&elementwise::dense(self, main)?, &elementwise::dense(self, aux)?);
        reduce::guided_fusion(self, main, aux, f)
    }

    fn csp(&mut self, xs: &GpuTensor, block: &CspBlock, drops: &[Option<Dropout>]) -> Result<GpuTensor> {
        csp::record(self, xs, block, drops)
    }

    fn pool_pyramid(&mut self, xs: &GpuTensor, k: usize, levels: usize) -> Result<GpuTensor> {
        let xs = &elementwise::dense(self, xs)?;
        elementwise::pool_pyramid(self, xs, k, levels)
    }
}
