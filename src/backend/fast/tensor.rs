//! The fast backend's tensors: channels-last (NHWC) f32 storage taken from a pool of buffers, so
//! that a stream of frames of one size allocates nothing after its first frame. A tensor may be a
//! channel view of a wider buffer (a taken input channel, half of a C3's stacked output): pixel
//! `(n, y, x)` holds its `c` channels at `c_off..c_off + c` of a row of `c_total`.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::error::{Result, UtmError};
use crate::tensor::Tensor;

/// Buffers returned by dropped tensors, by length, for the next tensor of that length.
#[derive(Clone, Default)]
pub struct Pool(Arc<Mutex<HashMap<usize, Vec<Vec<f32>>>>>);

impl Pool {
    /// A buffer of `len` values. Its contents are whatever its last user left: every op writes
    /// all of the values it owns before reading them.
    pub fn take(&self, len: usize) -> Buffer {
        let reused = self.0.lock().ok().and_then(|mut free| free.get_mut(&len).and_then(Vec::pop));
        Buffer { data: reused.unwrap_or_else(|| vec![0.0; len]), pool: self.clone() }
    }

    /// Values held by buffers waiting for reuse.
    pub fn idle_values(&self) -> usize {
        self.0.lock().map_or(0, |free| free.iter().map(|(len, bufs)| len * bufs.len()).sum())
    }
}

/// A buffer that goes back to its pool when the last tensor using it is dropped.
pub struct Buffer {
    data: Vec<f32>,
    pool: Pool,
}

impl Drop for Buffer {
    fn drop(&mut self) {
        let data = std::mem::take(&mut self.data);
        if let Ok(mut free) = self.pool.0.lock() {
            free.entry(data.len()).or_default().push(data);
        }
    }
}

/// A tensor of the fast backend.
#[derive(Clone)]
pub struct FastTensor {
    buf: Arc<Buffer>,
    /// (N, C, H, W) as the model sees it.
    pub shape: [usize; 4],
    /// Channels per pixel of the buffer.
    pub c_total: usize,
    /// The first of this tensor's channels in each pixel of the buffer.
    pub c_off: usize,
    /// Set for the Detect decode's output: the buffer is row-major in this host shape
    /// `(1, rows, 5 + nc)`, not channels-last.
    pub flat: Option<[usize; 3]>,
}

impl FastTensor {
    /// A dense tensor of `shape` in a buffer from `pool` (contents unspecified until written).
    pub fn new(pool: &Pool, shape: [usize; 4]) -> Self {
        let len = shape.iter().product();
        FastTensor { buf: Arc::new(pool.take(len)), shape, c_total: shape[1], c_off: 0, flat: None }
    }

    /// A row-major host-shaped tensor `(1, rows, no)` (the decode's output).
    pub fn rows(pool: &Pool, rows: usize, no: usize) -> Self {
        FastTensor { flat: Some([1, rows, no]), ..FastTensor::new(pool, [1, 1, rows, no]) }
    }

    /// Channels `c_off..c_off + c` of `self` (which must be dense or a view of the same buffer).
    pub fn channels(&self, c_off: usize, c: usize) -> FastTensor {
        FastTensor {
            buf: self.buf.clone(),
            shape: [self.shape[0], c, self.shape[2], self.shape[3]],
            c_total: self.c_total,
            c_off: self.c_off + c_off,
            flat: None,
        }
    }

    /// Values of the tensor (not of the buffer it may be a view of).
    pub fn len(&self) -> usize {
        self.flat.map_or(self.shape.iter().product(), |s| s.iter().product())
    }

    /// Whether the tensor has no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pixels per batch item.
    pub fn plane(&self) -> usize {
        self.shape[2] * self.shape[3]
    }

    /// The whole buffer (rows of `c_total`).
    pub fn raw(&self) -> &[f32] {
        &self.buf.data
    }

    /// The whole buffer, writable; an error if another tensor shares it (never for a tensor an
    /// op has just made).
    pub fn raw_mut(&mut self) -> Result<&mut [f32]> {
        match Arc::get_mut(&mut self.buf) {
            Some(b) => Ok(&mut b.data),
            None => Err(UtmError::Internal("a fast-backend tensor written while shared".into())),
        }
    }

    /// Pixel `p` (over all batch items) of this tensor's channels.
    pub fn pixel(&self, p: usize) -> &[f32] {
        let at = p * self.c_total + self.c_off;
        &self.buf.data[at..at + self.shape[1]]
    }

    /// The host tensor (N, C, H, W), or the decode's `(1, rows, no)`.
    pub fn to_host(&self) -> Result<Tensor> {
        if let Some(shape) = self.flat {
            return Tensor::new(shape.to_vec(), self.raw().to_vec());
        }
        let [n, c, h, w] = self.shape;
        let plane = h * w;
        let mut out = vec![0.0f32; n * c * plane];
        for b in 0..n {
            for p in 0..plane {
                for (ci, v) in self.pixel(b * plane + p).iter().enumerate() {
                    out[(b * c + ci) * plane + p] = *v;
                }
            }
        }
        Tensor::new(self.shape.to_vec(), out)
    }

    /// A host tensor (N, C, H, W) in a buffer of `pool`.
    pub fn from_host(pool: &Pool, xs: &Tensor) -> Result<FastTensor> {
        let shape: [usize; 4] = xs.shape().try_into().map_err(|_| UtmError::Shape(format!("expected a rank-4 tensor, got shape {:?}", xs.shape())))?;
        let [n, c, h, w] = shape;
        let plane = h * w;
        let mut t = FastTensor::new(pool, shape);
        let data = xs.data();
        let out = t.raw_mut()?;
        for b in 0..n {
            for ci in 0..c {
                for p in 0..plane {
                    out[(b * plane + p) * c + ci] = data[(b * c + ci) * plane + p];
                }
            }
        }
        Ok(t)
    }
}
