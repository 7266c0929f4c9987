//! Every shape rule the backends share: what each op produces from its input shapes, and the typed
//! error when the shapes do not fit. The CPU reference, the GPU recorder and the cost counter all
//! call these, so they cannot disagree.

use crate::backend::ops::{Conv2d, DecodeSpec, Dropout};
use crate::error::{Result, UtmError};

/// The geometry of one convolution call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    /// Input batch: 1 (shared by every pass) or the number of passes.
    pub n: usize,
    /// Input height.
    pub h: usize,
    /// Input width.
    pub w: usize,
    /// Output height.
    pub oh: usize,
    /// Output width.
    pub ow: usize,
    /// Output batch: the dropout's pass count, else the input's batch.
    pub passes: usize,
    /// `Some(true)` for a batch-1 residual broadcast over the passes, `Some(false)` for one per pass.
    pub residual_shared: Option<bool>,
}

/// `(n, c, h, w)` of a rank-4 shape.
pub fn dims4(shape: &[usize]) -> Result<(usize, usize, usize, usize)> {
    match *shape {
        [n, c, h, w] => Ok((n, c, h, w)),
        _ => Err(UtmError::Shape(format!("expected a rank-4 tensor, got shape {shape:?}"))),
    }
}

/// Check a convolution's input (and residual) shape and derive its output geometry.
pub fn conv(c: &Conv2d, input: &[usize], dropout: Option<Dropout>, residual: Option<&[usize]>) -> Result<ConvShape> {
    let (n, c1, h, w) = dims4(input)?;
    if c1 != c.c1 {
        return Err(UtmError::Shape(format!("{}: input has {c1} channels, expected {}", c.name, c.c1)));
    }
    let (oh, ow) = c.out_hw(h, w)?;
    let passes = match dropout {
        Some(d) if n != 1 && n != d.passes => {
            return Err(UtmError::Shape(format!("{}: batch {n} does not match {} passes", c.name, d.passes)));
        }
        Some(d) => d.passes,
        None => n,
    };
    let residual_shared = match residual {
        None => None,
        Some(r) => match dims4(r)? {
            (rn, rc, rh, rw) if rc == c.c2 && (rh, rw) == (oh, ow) && (rn == 1 || rn == passes) => Some(rn == 1),
            _ => return Err(UtmError::Shape(format!("{}: residual shape {r:?} does not fit the output", c.name))),
        },
    };
    Ok(ConvShape { n, h, w, oh, ow, passes, residual_shared })
}

/// The output shape of a convolution.
pub fn conv_out(c: &Conv2d, s: &ConvShape) -> Vec<usize> {
    vec![s.passes, c.c2, s.oh, s.ow]
}

/// The output (n, c, h, w) of a Concat along channels; batch-1 inputs broadcast to the largest batch.
pub fn concat(shapes: &[&[usize]]) -> Result<Vec<usize>> {
    let first = shapes.first().ok_or_else(|| UtmError::Shape("concat of nothing".into()))?;
    let (_, _, h, w) = dims4(first)?;
    let n = shapes.iter().map(|s| s[0]).max().unwrap_or(1);
    let mut c_total = 0;
    for s in shapes {
        let (sn, sc, sh, sw) = dims4(s)?;
        if (sh, sw) != (h, w) || (sn != 1 && sn != n) {
            return Err(UtmError::Shape(format!("concat of {first:?} with {s:?}")));
        }
        c_total += sc;
    }
    Ok(vec![n, c_total, h, w])
}

/// An elementwise op of two tensors: the shapes must be equal.
pub fn binary(a: &[usize], b: &[usize]) -> Result<Vec<usize>> {
    if a != b {
        return Err(UtmError::Shape(format!("elementwise op on shapes {a:?} and {b:?}")));
    }
    Ok(a.to_vec())
}

/// Channel `c` of every batch item: (n, 1, h, w).
pub fn take_channel(shape: &[usize], c: usize) -> Result<Vec<usize>> {
    let (n, cs, h, w) = dims4(shape)?;
    if c >= cs {
        return Err(UtmError::Shape(format!("channel {c} of a {cs}-channel tensor")));
    }
    Ok(vec![n, 1, h, w])
}

/// Max pool of odd kernel `k`, stride 1, padding `k / 2`: the shape is kept.
pub fn max_pool(shape: &[usize], k: usize) -> Result<Vec<usize>> {
    dims4(shape)?;
    if k.is_multiple_of(2) {
        return Err(UtmError::Shape(format!("max pool kernel {k} is not odd")));
    }
    Ok(shape.to_vec())
}

/// Nearest-neighbour upsampling by 2: (n, c, 2h, 2w).
pub fn upsample2(shape: &[usize]) -> Result<Vec<usize>> {
    let (n, c, h, w) = dims4(shape)?;
    Ok(vec![n, c, 2 * h, 2 * w])
}

/// Mean and variance over the batch: each (1, c, h, w).
pub fn mean_var(shape: &[usize]) -> Result<Vec<usize>> {
    let (_, c, h, w) = dims4(shape)?;
    Ok(vec![1, c, h, w])
}

/// A rank-4 op that keeps its shape (sigmoid, softmax).
pub fn same4(shape: &[usize]) -> Result<Vec<usize>> {
    dims4(shape)?;
    Ok(shape.to_vec())
}

/// The decoded output (1, rows, no) of the per-level head outputs, each (1, na * no, ny, nx).
pub fn decode(shapes: &[&[usize]], spec: &DecodeSpec) -> Result<Vec<usize>> {
    let (na, no) = (spec.na, spec.no());
    if shapes.len() != spec.nl() {
        return Err(UtmError::Shape(format!("Detect decode of {} levels, the head has {}", shapes.len(), spec.nl())));
    }
    let mut rows = 0;
    for (l, s) in shapes.iter().enumerate() {
        match dims4(s)? {
            (1, c, ny, nx) if c == na * no => rows += na * ny * nx,
            _ => return Err(UtmError::Shape(format!("Detect level {l}: shape {s:?}, expected (1, {}, h, w)", na * no))),
        }
    }
    Ok(vec![1, rows, no])
}
