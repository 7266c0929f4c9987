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

    fn scale(&mut self, xs: &GpuTensor, s: f32) -> Result<GpuTensor> {
        let xs = &elementwise::dense(self, xs)?;
        elementwise::scale(self, xs, s)
    }

    fn decode(&mut self, xs: &[&GpuTensor], spec: &DecodeSpec) -> Result<GpuTensor> {
        let dense = xs.iter().map(|x| elementwise::dense(self, x)).collect::<Result<Vec<_>>>()?;
        let xs: Vec<&GpuTensor> = dense.iter().collect();
        detect::decode(self, &xs, spec)
    }

    fn guided_fusion(&mut self, main: &GpuTensor, aux: &GpuTensor, f: GuidedFusion) -> Result<Option<UtmMaps<GpuTensor>>> {
        // Whole-channel views (one branch of a grouped tensor) are read in place.
        let whole = |t: &GpuTensor| t.channels_in_buffer() == (t.shape[1], 0);
        let main = &if whole(main) { main.clone() } else { elementwise::dense(self, main)? };
        let aux = &if whole(aux) { aux.clone() } else { elementwise::dense(self, aux)? };
        reduce::guided_fusion(self, main, aux, f)
    }

    fn csp(&mut self, xs: &GpuTensor, block: &CspBlock, drops: &[Option<Dropout>]) -> Result<Option<GpuTensor>> {
        csp::record(self, xs, block, drops)
    }

    fn conv_pair(&mut self, xs: [&GpuTensor; 2], convs: [&Conv2d; 2], epis: [Epilogue<'_, GpuTensor>; 2]) -> Result<[GpuTensor; 2]> {
        let calls = [conv::ConvCall::new(xs[0], convs[0], &epis[0]), conv::ConvCall::new(xs[1], convs[1], &epis[1])];
        if let Some(ys) = conv::record_pair(self, calls[0], calls[1], None)? {
            return Ok(ys);
        }
        Ok([conv::record_call(self, calls[0])?, conv::record_call(self, calls[1])?])
    }

    fn csp_pair(&mut self, xs: [&GpuTensor; 2], blocks: [&CspBlock; 2], drops: [&[Option<Dropout>]; 2]) -> Result<Option<[GpuTensor; 2]>> {
        csp::record_pair(self, xs, blocks, drops)
    }

    fn pool_pyramid(&mut self, xs: &GpuTensor, k: usize, levels: usize) -> Result<Option<GpuTensor>> {
        let xs = &elementwise::dense(self, xs)?;
        elementwise::pool_pyramid(self, xs, k, levels).map(Some)
    }
}
