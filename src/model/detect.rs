//! The YOLOv5 Detect head: one 1x1 convolution with bias per level, then the decode of docs/model.md
//! section 4 (done by the backend from the head's [`DecodeSpec`]).

use crate::backend::{Backend, Conv2d, DecodeSpec};
use crate::checkpoint::Vars;
use crate::error::{Result, UtmError};
use crate::model::blocks::load_plain;

/// The Detect head.
#[derive(Clone, Debug)]
pub struct Detect {
    /// One per level: c_l -> na * (5 + nc), with bias, no activation.
    pub convs: Vec<Conv2d>,
    /// Anchors (nl, na, 2) in stride units, strides, anchors per level and classes.
    pub spec: DecodeSpec,
}

impl Detect {
    /// Values per anchor: box (4), objectness, class scores.
    pub fn no(&self) -> usize {
        self.spec.no()
    }

    /// Number of levels (one per input, one convolution each).
    pub fn nl(&self) -> usize {
        self.convs.len()
    }

    /// `na` anchors per level (from the config); the `anchors` tensor must be (nl, na, 2).
    pub fn load(vars: &Vars, c_in: &[usize], nc: usize, na: usize, strides: Vec<f32>) -> Result<Self> {
        let nl = c_in.len();
        let anchors = vars.get("anchors", &[nl, na, 2])?;
        if let Some(i) = anchors.iter().position(|a| *a <= 0.0) {
            return Err(UtmError::config(None, format!("{}[{i}] is not a positive anchor size", vars.key("anchors"))));
        }
        if strides.len() != nl {
            return Err(UtmError::config(None, format!("Detect has {nl} levels but {} strides", strides.len())));
        }
        let no = 5 + nc;
        let mut convs = Vec::with_capacity(nl);
        for (l, c1) in c_in.iter().enumerate() {
            convs.push(load_plain(&vars.pp("m").pp(l), *c1, na * no, 1)?);
        }
        Ok(Detect { convs, spec: DecodeSpec { anchors, strides, na, nc } })
    }

    /// The head convolutions, then the decode: `(1, sum_l na * ny * nx, 5 + nc)` in input pixels.
    pub fn forward<B: Backend>(&self, b: &mut B, xs: &[&B::Tensor]) -> Result<B::Tensor> {
        let mut outs = Vec::with_capacity(xs.len());
        for (conv, x) in self.convs.iter().zip(xs) {
            outs.push(b.conv(x, conv, Default::default())?);
        }
        let refs: Vec<&B::Tensor> = outs.iter().collect();
        b.decode(&refs, &self.spec)
    }
}
