//! Shape rules every backend shares: what a convolution (with its dropout passes and residual) and
//! a Concat produce from their input shapes, and the typed error when the shapes do not fit. The
//! CPU reference, the GPU recorder and the cost counter all call these, so they cannot disagree.

use crate::backend::Dropout;
use crate::error::{Result, UtmError};
use crate::model::ConvBlock;

/// The geometry of one convolution call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    /// Input batch: 1 (shared by every pass) or the number of passes.
    pub n: usize,
    pub h: usize,
    pub w: usize,
    pub oh: usize,
    pub ow: usize,
    /// Output batch: the dropout's pass count, else the input's batch.
    pub passes: usize,
    /// `Some(true)` for a batch-1 residual broadcast over the passes, `Some(false)` for one per pass.
    pub residual_shared: Option<bool>,
}

fn dims4(shape: &[usize]) -> Result<(usize, usize, usize, usize)> {
    match *shape {
        [n, c, h, w] => Ok((n, c, h, w)),
        _ => Err(UtmError::Input(format!("expected a rank-4 tensor, got shape {shape:?}"))),
    }
}

/// Check a convolution's input (and residual) shape and derive its output geometry.
pub fn conv(c: &ConvBlock, input: &[usize], dropout: Option<Dropout>, residual: Option<&[usize]>) -> Result<ConvShape> {
    let (n, c1, h, w) = dims4(input)?;
    if c1 != c.c1 {
        return Err(UtmError::Input(format!("{}: input has {c1} channels, expected {}", c.name, c.c1)));
    }
    let (oh, ow) = c.out_hw(h, w)?;
    let passes = match dropout {
        Some(d) if n != 1 && n != d.passes => {
            return Err(UtmError::Input(format!("{}: batch {n} does not match {} passes", c.name, d.passes)));
        }
        Some(d) => d.passes,
        None => n,
    };
    let residual_shared = match residual {
        None => None,
        Some(r) => match dims4(r)? {
            (rn, rc, rh, rw) if rc == c.c2 && (rh, rw) == (oh, ow) && (rn == 1 || rn == passes) => Some(rn == 1),
            _ => return Err(UtmError::Input(format!("{}: residual shape {r:?} does not fit the output", c.name))),
        },
    };
    Ok(ConvShape { n, h, w, oh, ow, passes, residual_shared })
}

/// The output (n, c, h, w) of a Concat along channels; batch-1 inputs broadcast to the largest batch.
pub fn concat(shapes: &[&[usize]]) -> Result<[usize; 4]> {
    let first = shapes.first().ok_or_else(|| UtmError::Input("concat of nothing".into()))?;
    let (_, _, h, w) = dims4(first)?;
    let n = shapes.iter().map(|s| s[0]).max().unwrap_or(1);
    let mut c_total = 0;
    for s in shapes {
        let (sn, sc, sh, sw) = dims4(s)?;
        if (sh, sw) != (h, w) || (sn != 1 && sn != n) {
            return Err(UtmError::Input(format!("concat of {first:?} with {s:?}")));
        }
        c_total += sc;
    }
    Ok([n, c_total, h, w])
}
