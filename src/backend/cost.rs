//! A counting backend: tensors are shapes only, and every op adds the work it would do. Running the
//! model over it gives the FLOPs and activation bytes of a frame exactly as the engine computes it
//! (shared layers once, MC passes batched, one-channel branch inputs).

use crate::backend::{shapes, Backend, Conv2d, DecodeSpec, Epilogue, SoftmaxAxis};
use crate::error::Result;
use crate::tensor::Tensor;

/// What a frame costs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cost {
    /// Floating-point operations of the convolutions (2 per multiply-accumulate).
    pub conv_flops: u64,
    /// Bytes of every tensor the ops produce, as f32.
    pub activation_bytes: u64,
    /// Bytes of the largest single tensor (what one storage binding must hold).
    pub max_tensor_bytes: u64,
}

/// The counting backend.
#[derive(Default)]
pub struct CostCounter {
    /// The work counted so far, summed over every op run on this counter.
    pub cost: Cost,
}

type Shape = Vec<usize>;

impl CostCounter {
    fn out(&mut self, shape: Shape) -> Shape {
        let bytes = 4 * shape.iter().product::<usize>() as u64;
        self.cost.activation_bytes += bytes;
        self.cost.max_tensor_bytes = self.cost.max_tensor_bytes.max(bytes);
        shape
    }

    /// The network input of `shape`, counted like an upload (nothing is allocated).
    pub fn input(&mut self, shape: Shape) -> Shape {
        self.out(shape)
    }
}

impl Backend for CostCounter {
    type Tensor = Shape;

    fn name(&self) -> String {
        "cost counter".into()
    }

    fn upload(&mut self, xs: &Tensor) -> Result<Shape> {
        Ok(self.out(xs.shape().to_vec()))
    }

    fn conv(&mut self, xs: &Shape, conv: &Conv2d, epi: Epilogue<'_, Shape>) -> Result<Shape> {
        let s = shapes::conv(conv, xs, epi.dropout, epi.residual.map(Vec::as_slice))?;
        // A shared input is accumulated once, whatever the number of passes.
        self.cost.conv_flops += 2 * s.n as u64 * conv.macs(s.oh, s.ow);
        Ok(self.out(shapes::conv_out(conv, &s)))
    }

    fn take_channel(&mut self, xs: &Shape, c: usize) -> Result<Shape> {
        let s = shapes::take_channel(xs, c)?;
        Ok(self.out(s))
    }

    fn concat(&mut self, xs: &[&Shape]) -> Result<Shape> {
        let shapes: Vec<&[usize]> = xs.iter().map(|s| s.as_slice()).collect();
        let s = shapes::concat(&shapes)?;
        Ok(self.out(s))
    }

    fn max_pool(&mut self, xs: &Shape, k: usize) -> Result<Shape> {
        let s = shapes::max_pool(xs, k)?;
        Ok(self.out(s))
    }

    fn upsample2(&mut self, xs: &Shape) -> Result<Shape> {
        let s = shapes::upsample2(xs)?;
        Ok(self.out(s))
    }

    fn mean_var(&mut self, xs: &Shape) -> Result<(Shape, Shape)> {
        let s = shapes::mean_var(xs)?;
        Ok((self.out(s.clone()), self.out(s)))
    }

    fn sigmoid(&mut self, xs: &Shape) -> Result<Shape> {
        let s = shapes::same4(xs)?;
        Ok(self.out(s))
    }

    fn softmax(&mut self, xs: &Shape, _axis: SoftmaxAxis) -> Result<Shape> {
        let s = shapes::same4(xs)?;
        Ok(self.out(s))
    }

    fn mul(&mut self, a: &Shape, b: &Shape) -> Result<Shape> {
        let s = shapes::binary(a, b)?;
        Ok(self.out(s))
    }

    fn add(&mut self, a: &Shape, b: &Shape) -> Result<Shape> {
        let s = shapes::binary(a, b)?;
        Ok(self.out(s))
    }

    fn scale(&mut self, xs: &Shape, _s: f32) -> Result<Shape> {
        let s = shapes::same4(xs)?;
        Ok(self.out(s))
    }

    fn decode(&mut self, xs: &[&Shape], spec: &DecodeSpec) -> Result<Shape> {
        let shapes: Vec<&[usize]> = xs.iter().map(|s| s.as_slice()).collect();
        let s = shapes::decode(&shapes, spec)?;
        Ok(self.out(s))
    }
}
