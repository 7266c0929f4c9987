//! Backend-level op descriptors: what a backend needs to run a convolution (geometry, activation,
//! folded weights, the epilogue with MC dropout and residual), a softmax or the Detect decode
//! (anchors, strides), independent of the model's layer structs. The model builds them at load time; every backend reads them.

use crate::error::{Result, UtmError};

/// Identifies a convolution within one loaded model: its place in the model's module order (main
/// layers, then the auxiliary branch, then the fusion convolutions), numbered by the model once
/// it is built. GPU weight buffers are keyed by it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ConvId(pub u32);

impl ConvId {
    /// The id of a convolution a backend derives from this one ([`crate::backend::rewrite`]):
    /// model ids stay below 2^31, derived ones above.
    pub fn derived(self) -> ConvId {
        ConvId(self.0 | 1 << 31)
    }
}

/// A convolution with its BatchNorm folded in, optionally followed by SiLU.
#[derive(Clone, Debug)]
pub struct Conv2d {
    /// Position within the model (set when the model is loaded; 0 for stand-alone convolutions).
    pub id: ConvId,
    /// The checkpoint key prefix it was loaded from, e.g. `model.4.m.0.cv1` (for messages and labels).
    pub name: String,
    /// Input channels.
    pub c1: usize,
    /// Output channels.
    pub c2: usize,
    /// Kernel size: the kernel is `k x k`.
    pub k: usize,
    /// Stride.
    pub s: usize,
    /// Zero padding on each side, in pixels.
    pub p: usize,
    /// SiLU after the bias (false for the Detect head's plain convolutions).
    pub act: bool,
    /// (c2, c1, k, k), BatchNorm scale folded in.
    pub weight: Vec<f32>,
    /// (c2), BatchNorm shift folded in.
    pub bias: Vec<f32>,
}

impl Conv2d {
    /// The same convolution applied to an input whose `c1` channels are all equal: the weights summed
    /// over the input channels, so it reads one channel (the UTM branches repeat one channel to three).
    pub fn summed_over_inputs(&self) -> Conv2d {
        let kk = self.k * self.k;
        let mut weight = vec![0.0f32; self.c2 * kk];
        for o in 0..self.c2 {
            for i in 0..self.c1 {
                for j in 0..kk {
                    weight[o * kk + j] += self.weight[(o * self.c1 + i) * kk + j];
                }
            }
        }
        Conv2d { c1: 1, weight, ..self.clone() }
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

    /// Stored parameters (weights and bias).
    pub fn params(&self) -> usize {
        self.weight.len() + self.bias.len()
    }
}

/// `cv2(cv1(a))`, plus `a` when the block has shortcuts (inside C3: 1x1 then 3x3, both c_ -> c_).
#[derive(Clone, Debug)]
pub struct Bottleneck {
    /// The 1x1 convolution, `c_ -> c_`.
    pub cv1: Conv2d,
    /// The 3x3 convolution, `c_ -> c_`; the shortcut, if any, is its residual.
    pub cv2: Conv2d,
}

/// YOLOv5's C3, the CSP bottleneck with 3 convolutions: `cv3(concat(m(cv1(x)), cv2(x)))`, `m` the
/// bottlenecks in order. Dropouts are given per convolution in the block's local order (cv1 0,
/// cv2 1, cv3 2, m.j.cv1 3 + 2j, m.j.cv2 4 + 2j; [`crate::rng::conv_id`]).
#[derive(Clone, Debug)]
pub struct CspBlock {
    /// 1x1, `c1 -> c_` (`c_ = c2 / 2`): the input of the bottlenecks.
    pub cv1: Conv2d,
    /// 1x1, `c1 -> c_`: the path around the bottlenecks.
    pub cv2: Conv2d,
    /// 1x1, `2 c_ -> c2`, on the Concat of both paths.
    pub cv3: Conv2d,
    /// The bottlenecks `m.0`, `m.1`, ..., applied in order to cv1's output.
    pub m: Vec<Bottleneck>,
    /// Whether each bottleneck adds its input to its output (`C3(c2, shortcut)`).
    pub shortcut: bool,
}

/// What the Detect decode (docs/model.md section 4) needs: anchors and strides per level.
#[derive(Clone, Debug)]
pub struct DecodeSpec {
    /// (nl, na, 2) anchor sizes in stride units.
    pub anchors: Vec<f32>,
    /// (nl) stride of each level in input pixels.
    pub strides: Vec<f32>,
    /// Anchors per level.
    pub na: usize,
    /// Number of classes.
    pub nc: usize,
}

impl DecodeSpec {
    /// Values per anchor: box (4), objectness, class scores.
    pub fn no(&self) -> usize {
        5 + self.nc
    }

    /// Number of levels.
    pub fn nl(&self) -> usize {
        self.strides.len()
    }
}

/// Monte-Carlo dropout applied to one convolution's output (before its folded bias and SiLU).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dropout {
    /// Mask seed (`--seed`, default 0; docs/model.md section 3, the dropout mask).
    pub seed: u32,
    /// 0: main (thermal) branch, 1: auxiliary (radar) branch.
    pub branch: u32,
    /// [`crate::rng::conv_id`] of the convolution.
    pub conv: u32,
    /// Drop rate `p`; kept values are scaled by `1 / (1 - p)`.
    pub p: f32,
    /// Number of passes T: the output has batch T; the input has batch 1 (shared) or T.
    pub passes: usize,
}

impl Dropout {
    /// The mask stream key of pass `pass` ([`crate::rng::stream_key`]).
    pub fn key(&self, pass: usize) -> u32 {
        crate::rng::stream_key(self.seed, pass as u32, self.branch, self.conv)
    }

    /// The keep threshold of the 24-bit hash ([`crate::rng::threshold`]).
    pub fn threshold(&self) -> u32 {
        crate::rng::threshold(self.p)
    }

    /// The scale of a kept value, `1 / (1 - p)`.
    pub fn scale(&self) -> f32 {
        1.0f32 / (1.0f32 - self.p)
    }
}

/// What a convolution does after its accumulation, in this order:
/// `y = acc * mask / (1 - p)` (dropout), `y += bias`, `y = silu(y)` (when the block has an activation),
/// `y += residual`.
pub struct Epilogue<'a, T> {
    /// MC dropout of the accumulation; `None`: no dropout.
    pub dropout: Option<Dropout>,
    /// Added after the activation; batch 1 broadcasts over the passes.
    pub residual: Option<&'a T>,
}

impl<T> Default for Epilogue<'_, T> {
    fn default() -> Self {
        Epilogue { dropout: None, residual: None }
    }
}

/// The axis a softmax normalises over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SoftmaxAxis {
    /// Over the h*w positions of each channel.
    Spatial,
    /// Over the channels at each position.
    Channel,
}

/// The maps a UTM forward produces besides the detections, each (1, C, h, w): both branches' MC
/// mean and variance and the fused feature F.
#[derive(Clone, Debug)]
pub struct UtmMaps<T> {
    /// `M_m`: the main (thermal) branch's mean over the passes.
    pub main_mean: T,
    /// `V_m`: the main branch's unbiased variance over the passes (0 with one pass).
    pub main_var: T,
    /// `M_a`: the auxiliary (radar) branch's mean over the passes.
    pub aux_mean: T,
    /// `V_a`: the auxiliary branch's unbiased variance over the passes (0 with one pass).
    pub aux_var: T,
    /// `F`: the fused feature, which takes the place of the extractor's last layer output.
    pub fused: T,
}

impl<T> UtmMaps<T> {
    /// Each map through `f` (e.g. a backend tensor to a host one), in field order.
    pub fn try_map<U>(self, mut f: impl FnMut(T) -> crate::error::Result<U>) -> crate::error::Result<UtmMaps<U>> {
        Ok(UtmMaps {
            main_mean: f(self.main_mean)?,
            main_var: f(self.main_var)?,
            aux_mean: f(self.aux_mean)?,
            aux_var: f(self.aux_var)?,
            fused: f(self.fused)?,
        })
    }
}

/// Which variance weights which mean in a variance-guided fusion (docs/model.md section 3), with
/// `w(V) = softmax(sigmoid(V))` over the fusion's axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Guidance {
    /// `w(V_m) M_m + w(V_a) M_a` (UGF over positions, channel_variance_self_guidence over channels).
    SelfGuided,
    /// `w(V_a) M_m + w(V_m) M_a` (channel_variance_cross_guidence).
    Cross,
    /// `(M_m + M_a) w(V_a)` (spatial_variance_cross_guidence).
    SharedAux,
}

/// A variance-guided fusion of the two branches' MC outputs: mean and variance over the passes,
/// the weights and F in one op, so a backend may compute them in one pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GuidedFusion {
    /// The axis the weights' softmax normalises over.
    pub axis: SoftmaxAxis,
    /// Which variance weights which mean.
    pub guidance: Guidance,
}
