//! The YOLOv5 building blocks: `Conv` (a [`Conv2d`] with BatchNorm folded once at load, [`load_conv`]),
//! [`C3`] with its bottlenecks, and [`Sppf`]. Each has `load` (from a key path) and `forward` over any
//! [`Backend`].

use crate::backend::{Backend, Conv2d, ConvId, Dropout, Epilogue};
use crate::checkpoint::Vars;
use crate::error::{Result, UtmError};
use crate::rng;

/// YOLOv5 sets BatchNorm eps to 1e-3 at init; the file does not store it.
pub const BN_EPS: f64 = 1e-3;

/// A YOLOv5 `Conv` under `vars`: `conv.weight` (no bias) and `bn.*`, folded as
/// `w' = w g / sqrt(var + eps)`, `b' = beta - mean g / sqrt(var + eps)`, then SiLU.
pub fn load_conv(vars: &Vars, c1: usize, c2: usize, k: usize, s: usize, p: usize) -> Result<Conv2d> {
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
        return Err(UtmError::config(None, format!("{}.running_var[{i}] is negative", bn.prefix())));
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
    let name = vars.prefix().to_string();
    Ok(Conv2d { id: ConvId::default(), name, c1, c2, k, s, p, act: true, weight, bias })
}

/// A plain convolution with bias and no activation (`weight`, `bias` directly under `vars`).
pub fn load_plain(vars: &Vars, c1: usize, c2: usize, k: usize) -> Result<Conv2d> {
    let weight = vars.get("weight", &[c2, c1, k, k])?;
    let bias = vars.get("bias", &[c2])?;
    let name = vars.prefix().to_string();
    Ok(Conv2d { id: ConvId::default(), name, c1, c2, k, s: 1, p: k / 2, act: false, weight, bias })
}

/// `conv(xs)` with dropout and residual in the epilogue.
fn conv_fwd<B: Backend>(b: &mut B, c: &Conv2d, xs: &B::Tensor, dropout: Option<Dropout>, residual: Option<&B::Tensor>) -> Result<B::Tensor> {
    b.conv(xs, c, Epilogue { dropout, residual })
}

/// Where Monte-Carlo dropout applies inside one layer of one branch.
#[derive(Clone, Copy, Debug)]
pub struct LayerDropout {
    /// Mask seed (`--seed`).
    pub seed: u32,
    /// 0: main (thermal) branch, 1: auxiliary (radar) branch.
    pub branch: u32,
    /// The 0-based layer index (`conv = layer * 64 + local`, [`rng::conv_id`]).
    pub layer: usize,
    /// Drop rate `p`, in [0, 1).
    pub p: f32,
    /// Number of MC passes T.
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

pub use crate::backend::ops::{Bottleneck, CspBlock as C3};

impl C3 {
    /// The C3 under `vars` with `n` bottlenecks, from `c1` to `c2` channels (`c_ = c2 / 2`
    /// inside); `shortcut`: whether the bottlenecks add their input.
    pub fn load(vars: &Vars, c1: usize, c2: usize, n: usize, shortcut: bool) -> Result<Self> {
        let c_ = c2 / 2;
        let cv1 = load_conv(&vars.pp("cv1"), c1, c_, 1, 1, 0)?;
        let cv2 = load_conv(&vars.pp("cv2"), c1, c_, 1, 1, 0)?;
        let cv3 = load_conv(&vars.pp("cv3"), 2 * c_, c2, 1, 1, 0)?;
        let mut m = Vec::with_capacity(n);
        for j in 0..n {
            let mv = vars.pp("m").pp(j);
            let cv1 = load_conv(&mv.pp("cv1"), c_, c_, 1, 1, 0)?;
            let cv2 = load_conv(&mv.pp("cv2"), c_, c_, 3, 1, 1)?;
            m.push(Bottleneck { cv1, cv2 });
        }
        Ok(C3 { cv1, cv2, cv3, m, shortcut })
    }

    /// `cv3(concat(m(cv1(x)), cv2(x)))`, the bottlenecks in order (with their shortcut), as the
    /// block is written; a backend with a block kernel of its own ([`Backend::csp`]) runs that.
    pub fn forward<B: Backend>(&self, b: &mut B, xs: &B::Tensor, d: Option<&LayerDropout>) -> Result<B::Tensor> {
        let drops = self.drops(d);
        if let Some(ys) = b.csp(xs, self, &drops)? {
            return Ok(ys);
        }
        self.compose(b, xs, &drops)
    }

    /// The block composed of convolutions and a Concat, `drops[i]` the dropout of its convolution
    /// `i` in local order.
    pub fn compose<B: Backend>(&self, b: &mut B, xs: &B::Tensor, drops: &[Option<Dropout>]) -> Result<B::Tensor> {
        let d = |i: usize| drops.get(i).copied().flatten();
        let mut a = conv_fwd(b, &self.cv1, xs, d(0), None)?;
        for (j, m) in self.m.iter().enumerate() {
            let h = conv_fwd(b, &m.cv1, &a, d(3 + 2 * j), None)?;
            let residual = if self.shortcut { Some(&a) } else { None };
            a = conv_fwd(b, &m.cv2, &h, d(4 + 2 * j), residual)?;
        }
        let bx = conv_fwd(b, &self.cv2, xs, d(1), None)?;
        let cat = b.concat(&[&a, &bx])?;
        conv_fwd(b, &self.cv3, &cat, d(2), None)
    }

    /// The dropout of each of the block's convolutions (local order) within layer dropout `d`.
    pub fn drops(&self, d: Option<&LayerDropout>) -> Vec<Option<Dropout>> {
        (0..3 + 2 * self.m.len()).map(|i| drop_at(d, i)).collect()
    }

    /// Every convolution in module order.
    pub fn convs(&self) -> Vec<&Conv2d> {
        let mut v = vec![&self.cv1, &self.cv2, &self.cv3];
        for m in &self.m {
            v.push(&m.cv1);
            v.push(&m.cv2);
        }
        v
    }

    /// [`C3::convs`], to number them.
    pub fn convs_mut(&mut self) -> Vec<&mut Conv2d> {
        let mut v = vec![&mut self.cv1, &mut self.cv2, &mut self.cv3];
        for m in &mut self.m {
            v.push(&mut m.cv1);
            v.push(&mut m.cv2);
        }
        v
    }
}

/// Spatial pyramid pooling, fast: three chained max pools of kernel `k`.
#[derive(Clone, Debug)]
pub struct Sppf {
    /// 1x1, `c1 -> c_` (`c_ = c1 / 2`).
    pub cv1: Conv2d,
    /// 1x1, `4 c_ -> c2`, on the Concat of `cv1`'s output and its three pools.
    pub cv2: Conv2d,
    /// Max-pool kernel (odd), stride 1, padding `k / 2`.
    pub k: usize,
}

impl Sppf {
    /// The SPPF under `vars`, from `c1` to `c2` channels, pool kernel `k`.
    pub fn load(vars: &Vars, c1: usize, c2: usize, k: usize) -> Result<Self> {
        let c_ = c1 / 2;
        let cv1 = load_conv(&vars.pp("cv1"), c1, c_, 1, 1, 0)?;
        let cv2 = load_conv(&vars.pp("cv2"), 4 * c_, c2, 1, 1, 0)?;
        Ok(Sppf { cv1, cv2, k })
    }

    /// `cv2(concat(x, m(x), m(m(x)), m(m(m(x)))))` with `x = cv1(xs)` and `m` the max pool; a
    /// backend with a pyramid kernel of its own ([`Backend::pool_pyramid`]) runs the pools. `d`:
    /// the layer's MC dropout (`None`: none).
    pub fn forward<B: Backend>(&self, b: &mut B, xs: &B::Tensor, d: Option<&LayerDropout>) -> Result<B::Tensor> {
        let x = conv_fwd(b, &self.cv1, xs, drop_at(d, 0), None)?;
        // concat(x, m(x), m(m(x)), m(m(m(x)))) with m the max pool of kernel k.
        let cat = match b.pool_pyramid(&x, self.k, 3)? {
            Some(cat) => cat,
            None => {
                let mut blocks = vec![x.clone()];
                for _ in 0..3 {
                    let next = b.max_pool(blocks.last().unwrap_or(&x), self.k)?;
                    blocks.push(next);
                }
                b.concat(&blocks.iter().collect::<Vec<_>>())?
            }
        };
        conv_fwd(b, &self.cv2, &cat, drop_at(d, 1), None)
    }
}
