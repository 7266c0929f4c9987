//! A counting backend: tensors are shapes only, and every op adds the work it would do. Running the
//! model over it gives the FLOPs and activation bytes of a frame exactly as the engine computes it
//! (shared layers once, MC passes batched, one-channel branch inputs).

use crate::backend::{shapes, Backend, Epilogue, SoftmaxAxis};
use crate::error::{Result, UtmError};
use crate::model::{ConvBlock, Detect};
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
}

fn dims(s: &Shape) -> Result<(usize, usize, usize, usize)> {
    match s[..] {
        [n, c, h, w] => Ok((n, c, h, w)),
        _ => Err(UtmError::Input(format!("expected a rank-4 shape, got {s:?}"))),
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

    fn download(&mut self, xs: &Shape) -> Result<Tensor> {
        Ok(Tensor::zeros(xs.clone()))
    }

    fn shape(&self, xs: &Shape) -> Vec<usize> {
        xs.clone()
    }

    fn conv(&mut self, xs: &Shape, conv: &ConvBlock, epi: Epilogue<'_, Shape>) -> Result<Shape> {
        let s = shapes::conv(conv, xs, epi.dropout, epi.residual.map(Vec::as_slice))?;
        // A shared input is accumulated once, whatever the number of passes.
        self.cost.conv_flops += 2 * s.n as u64 * conv.macs(s.oh, s.ow);
        Ok(self.out(vec![s.passes, conv.c2, s.oh, s.ow]))
    }

    fn take_channel(&mut self, xs: &Shape, _c: usize) -> Result<Shape> {
        let (n, _, h, w) = dims(xs)?;
        Ok(self.out(vec![n, 1, h, w]))
    }

    fn concat(&mut self, xs: &[&Shape]) -> Result<Shape> {
        let shapes: Vec<&[usize]> = xs.iter().map(|s| s.as_slice()).collect();
        Ok(self.out(shapes::concat(&shapes)?.to_vec()))
    }

    fn max_pool(&mut self, xs: &Shape, _k: usize) -> Result<Shape> {
        Ok(self.out(xs.clone()))
    }

    fn upsample2(&mut self, xs: &Shape) -> Result<Shape> {
        let (n, c, h, w) = dims(xs)?;
        Ok(self.out(vec![n, c, 2 * h, 2 * w]))
    }

    fn mean_var(&mut self, xs: &Shape) -> Result<(Shape, Shape)> {
        let (_, c, h, w) = dims(xs)?;
        Ok((self.out(vec![1, c, h, w]), self.out(vec![1, c, h, w])))
    }

    fn sigmoid(&mut self, xs: &Shape) -> Result<Shape> {
        Ok(self.out(xs.clone()))
    }

    fn softmax(&mut self, xs: &Shape, _axis: SoftmaxAxis) -> Result<Shape> {
        Ok(self.out(xs.clone()))
    }

    fn mul(&mut self, a: &Shape, _b: &Shape) -> Result<Shape> {
        Ok(self.out(a.clone()))
    }

    fn add(&mut self, a: &Shape, _b: &Shape) -> Result<Shape> {
        Ok(self.out(a.clone()))
    }

    fn decode(&mut self, xs: &[&Shape], head: &Detect) -> Result<Shape> {
        let rows: usize = xs.iter().map(|s| head.na * s[2] * s[3]).sum();
        Ok(self.out(vec![1, rows, head.no()]))
    }
}

/// The cost of one frame of `h x w` through `model`, with MC dropout as `opts` says.
pub fn frame_cost(model: &crate::model::Model, h: usize, w: usize, opts: &crate::model::ForwardOptions) -> Result<Cost> {
    let mut counter = CostCounter::default();
    let input = Tensor::zeros(vec![1, model.config.ch, h, w]);
    model.forward(&mut counter, &input, opts)?;
    Ok(counter.cost)
}
