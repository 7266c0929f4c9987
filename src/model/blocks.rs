//! The YOLOv5 building blocks as plain structs: [`ConvBlock`] (conv + folded BatchNorm + SiLU),
//! [`C3`] with its bottlenecks, and [`Sppf`]. Each has `load` (from a key path, folding BN once) and
//! `forward` over any [`Backend`].

use crate::backend::{Backend, Dropout, Epilogue};
use crate::checkpoint::Vars;
use crate::error::{Result, UtmError};
use crate::rng;

/// YOLOv5 sets BatchNorm eps to 1e-3 at init; the file does not store it.
pub const BN_EPS: f64 = 1e-3;

/// A convolution with its BatchNorm folded in, optionally followed by SiLU.
#[derive(Clone, Debug)]
pub struct ConvBlock {
    /// The key prefix it was loaded from, e.g. `model.4.m.0.cv1` (unique within a model).
    pub name: String,
    pub c1: usize,
    pub c2: usize,
    pub k: usize,
    pub s: usize,
    pub p: usize,
    /// SiLU after the bias (false for the Detect head's plain convolutions).
    pub act: bool,
    /// (c2, c1, k, k), BatchNorm scale folded in.
    pub weight: Vec<f32>,
    /// (c2), BatchNorm shift folded in.
    pub bias: Vec<f32>,
}

impl ConvBlock {
    /// A YOLOv5 `Conv`: `conv.weight` (no bias) and `bn.*`, folded as
    /// `w' = w g / sqrt(var + eps)`, `b' = beta - mean g / sqrt(var + eps)`.
    pub fn load(vars: &Vars, c1: usize, c2: usize, k: usize, s: usize, p: usize) -> Result<Self> {
        let conv = vars.pp("conv");
        let mut weight = conv.get("weight", &[c2, c1, k, k])?;
        let conv_bias = match conv.shape_of("bias") {
            Some(_) => Some(conv.get("bias", &[c2])?),
            None => None,
        };
        let bn = vars.pp("bn");
        let gamma = bn.get("weight", &[c2])?;
        let beta = bn.get("bias", &[c2])?;
        let mean = bn.get("running_mean", &[c2])?;
        let var = bn.get("running_var", &[c2])?;
        if let Some(i) = var.iter().position(|v| *v < 0.0) {
            return Err(UtmError::Config(format!("{}.running_var[{i}] is negative", bn.prefix())));
        }
        let per_out = c1 * k * k;
        let mut bias = vec![0.0; c2];
        for o in 0..c2 {
            let scale = f64::from(gamma[o]) / (f64::from(var[o]) + BN_EPS).sqrt();
            for w in &mut weight[o * per_out..(o + 1) * per_out] {
                *w = (f64::from(*w) * scale) as f32;
            }
            let cb = conv_bias.as_ref().map_or(0.0, |b| f64::from(b[o]));
            bias[o] = (f64::from(beta[o]) + (cb - f64::from(mean[o])) * scale) as f32;
        }
        Ok(ConvBlock { name: vars.prefix().to_string(), c1, c2, k, s, p, act: true, weight, bias })
    }

    /// A plain convolution with bias and no activation (`weight`, `bias` directly under `vars`).
    pub fn load_plain(vars: &Vars, c1: usize, c2: usize, k: usize) -> Result<Self> {
        let weight = vars.get("weight", &[c2, c1, k, k])?;
        let bias = vars.get("bias", &[c2])?;
        Ok(ConvBlock { name: vars.prefix().to_string(), c1, c2, k, s: 1, p: k / 2, act: false, weight, bias })
    }

    /// The same convolution applied to an input whose `c1` channels are all equal: the weights summed
    /// over the input channels, so it reads one channel (the UTM branches repeat one channel to three).
    pub fn summed_over_inputs(&self) -> ConvBlock {
        let kk = self.k * self.k;
        let mut weight = vec![0.0f32; self.c2 * kk];
        for o in 0..self.c2 {
            for i in 0..self.c1 {
                for j in 0..kk {
                    weight[o * kk + j] += self.weight[(o * self.c1 + i) * kk + j];
                }
            }
        }
        ConvBlock { c1: 1, weight, ..self.clone() }
    }

    /// Output height and width for an input of `h x w`, or an error when the input is too small.
    pub fn out_hw(&self, h: usize, w: usize) -> Result<(usize, usize)> {
        let (hp, wp) = (h + 2 * self.p, w + 2 * self.p);
        if hp < self.k || wp < self.k {
            return Err(UtmError::Input(format!("{}: input {h}x{w} is smaller than its {}x{} kernel", self.name, self.k, self.k)));
        }
        Ok(((hp - self.k) / self.s + 1, (wp - self.k) / self.s + 1))
    }

    /// Multiply-accumulates for one pass at output size `oh x ow`.
    pub fn macs(&self, oh: usize, ow: usize) -> u64 {
        (self.c1 * self.k * self.k * self.c2 * oh * ow) as u64
    }

    pub fn forward<B: Backend>(
        &self,
        b: &mut B,
        xs: &B::Tensor,
        dropout: Option<Dropout>,
        residual: Option<&B::Tensor>,
    ) -> Result<B::Tensor> {
        b.conv(xs, self, Epilogue { dropout, residual })
    }
}

/// Where Monte-Carlo dropout applies inside one layer of one branch.
#[derive(Clone, Copy, Debug)]
pub struct LayerDropout {
    pub seed: u32,
    pub branch: u32,
    pub layer: usize,
    pub p: f32,
    pub passes: usize,
}

impl LayerDropout {
    /// The dropout of the layer's conv number `local` (see [`rng::conv_id`]).
    pub fn at(&self, local: usize) -> Dropout {
        Dropout { seed: self.seed, branch: self.branch, conv: rng::conv_id(self.layer, local), p: self.p, passes: self.passes }
    }
}

fn drop_at(d: Option<&LayerDropout>, local: usize) -> Option<Dropout> {
    d.map(|d| d.at(local))
}

/// `cv2(cv1(x))`, plus `x` when `shortcut` (inside C3: 1x1 then 3x3, both c_ -> c_).
#[derive(Clone, Debug)]
pub struct Bottleneck {
    pub cv1: ConvBlock,
    pub cv2: ConvBlock,
}

/// CSP bottleneck with 3 convolutions.
#[derive(Clone, Debug)]
pub struct C3 {
    pub cv1: ConvBlock,
    pub cv2: ConvBlock,
    pub cv3: ConvBlock,
    pub m: Vec<Bottleneck>,
    pub shortcut: bool,
}

impl C3 {
    pub fn load(vars: &Vars, c1: usize, c2: usize, n: usize, shortcut: bool) -> Result<Self> {
        let c_ = c2 / 2;
        let cv1 = ConvBlock::load(&vars.pp("cv1"), c1, c_, 1, 1, 0)?;
        let cv2 = ConvBlock::load(&vars.pp("cv2"), c1, c_, 1, 1, 0)?;
        let cv3 = ConvBlock::load(&vars.pp("cv3"), 2 * c_, c2, 1, 1, 0)?;
        let mut m = Vec::with_capacity(n);
        for j in 0..n {
            let mv = vars.pp("m").pp(j);
            let cv1 = ConvBlock::load(&mv.pp("cv1"), c_, c_, 1, 1, 0)?;
            let cv2 = ConvBlock::load(&mv.pp("cv2"), c_, c_, 3, 1, 1)?;
            m.push(Bottleneck { cv1, cv2 });
        }
        Ok(C3 { cv1, cv2, cv3, m, shortcut })
    }

    pub fn forward<B: Backend>(&self, b: &mut B, xs: &B::Tensor, d: Option<&LayerDropout>) -> Result<B::Tensor> {
        let mut a = self.cv1.forward(b, xs, drop_at(d, 0), None)?;
        for (j, m) in self.m.iter().enumerate() {
            let h = m.cv1.forward(b, &a, drop_at(d, 3 + 2 * j), None)?;
            let residual = if self.shortcut { Some(&a) } else { None };
            let next = m.cv2.forward(b, &h, drop_at(d, 4 + 2 * j), residual)?;
            a = next;
        }
        let bx = self.cv2.forward(b, xs, drop_at(d, 1), None)?;
        let cat = b.concat(&[&a, &bx])?;
        self.cv3.forward(b, &cat, drop_at(d, 2), None)
    }

    /// Every convolution in module order, for counting.
    pub fn convs(&self) -> Vec<&ConvBlock> {
        let mut v = vec![&self.cv1, &self.cv2, &self.cv3];
        for m in &self.m {
            v.push(&m.cv1);
            v.push(&m.cv2);
        }
        v
    }
}

/// Spatial pyramid pooling, fast: three chained max pools of kernel `k`.
#[derive(Clone, Debug)]
pub struct Sppf {
    pub cv1: ConvBlock,
    pub cv2: ConvBlock,
    pub k: usize,
}

impl Sppf {
    pub fn load(vars: &Vars, c1: usize, c2: usize, k: usize) -> Result<Self> {
        let c_ = c1 / 2;
        let cv1 = ConvBlock::load(&vars.pp("cv1"), c1, c_, 1, 1, 0)?;
        let cv2 = ConvBlock::load(&vars.pp("cv2"), 4 * c_, c2, 1, 1, 0)?;
        Ok(Sppf { cv1, cv2, k })
    }

    pub fn forward<B: Backend>(&self, b: &mut B, xs: &B::Tensor, d: Option<&LayerDropout>) -> Result<B::Tensor> {
        let x = self.cv1.forward(b, xs, drop_at(d, 0), None)?;
        let y1 = b.max_pool(&x, self.k)?;
        let y2 = b.max_pool(&y1, self.k)?;
        let y3 = b.max_pool(&y2, self.k)?;
        let cat = b.concat(&[&x, &y1, &y2, &y3])?;
        self.cv2.forward(b, &cat, drop_at(d, 1), None)
    }
}
