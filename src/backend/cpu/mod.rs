//! The CPU reference backend: plain loops over host [`Tensor`]s, written to be read and trusted. It
//! is the oracle every GPU kernel is tested against. Convolutions split their output channels over
//! the machine's cores; nothing else is parallel.

mod conv;
mod ops;

use crate::backend::{Backend, Conv2d, DecodeSpec, Epilogue, SoftmaxAxis};
use crate::error::Result;
use crate::tensor::Tensor;

pub use conv::conv2d;
pub use ops::{concat, decode, max_pool, mean_var, softmax, take_channel, upsample2};

/// The CPU reference backend.
#[derive(Clone, Debug)]
pub struct Cpu {
    threads: usize,
}

impl Default for Cpu {
    fn default() -> Self {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        Cpu { threads }
    }
}

impl Cpu {
    /// A backend using `threads` threads for convolutions (at least 1).
    pub fn with_threads(threads: usize) -> Self {
        Cpu { threads: threads.max(1) }
    }
}

impl Backend for Cpu {
    type Tensor = Tensor;

    fn name(&self) -> String {
        format!("CPU reference ({})", threads_label(self.threads))
    }

    fn upload(&mut self, xs: &Tensor) -> Result<Tensor> {
        Ok(xs.clone())
    }

    fn conv(&mut self, xs: &Tensor, conv: &Conv2d, epi: Epilogue<'_, Tensor>) -> Result<Tensor> {
        conv2d(xs, conv, &epi, self.threads)
    }

    fn take_channel(&mut self, xs: &Tensor, c: usize) -> Result<Tensor> {
        take_channel(xs, c)
    }

    fn concat(&mut self, xs: &[&Tensor]) -> Result<Tensor> {
        concat(xs)
    }

    fn max_pool(&mut self, xs: &Tensor, k: usize) -> Result<Tensor> {
        max_pool(xs, k)
    }

    fn upsample2(&mut self, xs: &Tensor) -> Result<Tensor> {
        upsample2(xs)
    }

    fn mean_var(&mut self, xs: &Tensor) -> Result<(Tensor, Tensor)> {
        mean_var(xs)
    }

    fn sigmoid(&mut self, xs: &Tensor) -> Result<Tensor> {
        ops::map(xs, ops::sigmoid)
    }

    fn softmax(&mut self, xs: &Tensor, axis: SoftmaxAxis) -> Result<Tensor> {
        softmax(xs, axis)
    }

    fn mul(&mut self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        ops::zip(a, b, |x, y| x * y)
    }

    fn scale(&mut self, xs: &Tensor, s: f32) -> Result<Tensor> {
        ops::map(xs, |x| x * s)
    }

    fn add(&mut self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        ops::zip(a, b, |x, y| x + y)
    }

    fn decode(&mut self, xs: &[&Tensor], spec: &DecodeSpec) -> Result<Tensor> {
        decode(xs, spec)
    }
}

/// "1 thread", "2 threads": how the CPU backends' names count their threads.
pub fn threads_label(n: usize) -> String {
    format!("{n} thread{}", if n == 1 { "" } else { "s" })
}
