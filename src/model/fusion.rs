//! The fusion rules of MODEL.md section 3: how the two branches' mean and variance maps become the
//! feature F that replaces layer 4's output.

use crate::backend::{Backend, SoftmaxAxis};
use crate::checkpoint::Vars;
use crate::error::{Result, UtmError};
use crate::backend::Conv2d;
use crate::model::blocks::load_conv;

/// A fusion rule, named as in checkpoints' `fusion_method`.
#[derive(Clone, Debug)]
pub enum Fusion {
    /// `spatial_variance_self_guidence` (UGF): `softmax_hw(sigmoid(V_m)) M_m + softmax_hw(sigmoid(V_a)) M_a`.
    Ugf,
    /// `vanilla_addition` (VA): `M_m + M_a`.
    VanillaAddition,
    /// `attention_2` (AM): `query_conv(M_m) * softmax_c(att_conv(M_a))`.
    Attention2 { query: Conv2d, att: Conv2d },
    /// `attention_1`: `M_m * softmax_c(att_conv(M_a))`.
    Attention1 { att: Conv2d },
    /// `main_only`: `M_m`.
    MainOnly,
    /// `vanilla_product`: `M_m * M_a`.
    VanillaProduct,
    /// `spatial_variance_cross_guidence`: `(M_m + M_a) * softmax_hw(sigmoid(V_a))`.
    SpatialCross,
    /// `channel_variance_self_guidence`: UGF with the softmax over channels.
    ChannelSelf,
    /// `channel_variance_cross_guidence`: `softmax_c(sigmoid(V_a)) M_m + softmax_c(sigmoid(V_m)) M_a`.
    ChannelCross,
}

/// The mean and variance maps of both branches, each (1, C, h, w).
pub struct BranchStats<'a, T> {
    pub main_mean: &'a T,
    pub main_var: &'a T,
    pub aux_mean: &'a T,
    pub aux_var: &'a T,
}

impl Fusion {
    /// Every name the engine accepts.
    pub const NAMES: [&'static str; 9] = [
        "spatial_variance_self_guidence",
        "vanilla_addition",
        "attention_2",
        "attention_1",
        "main_only",
        "vanilla_product",
        "spatial_variance_cross_guidence",
        "channel_variance_self_guidence",
        "channel_variance_cross_guidence",
    ];

    /// The rule `name`, loading `query_conv.*` / `att_conv.*` (Conv 1x1, c -> c) where it has them.
    pub fn load(name: &str, root: &Vars, c: usize) -> Result<Self> {
        let conv = |key: &str| load_conv(&root.pp(key), c, c, 1, 1, 0);
        Ok(match name {
            "spatial_variance_self_guidence" => Fusion::Ugf,
            "vanilla_addition" => Fusion::VanillaAddition,
            "attention_2" => Fusion::Attention2 { query: conv("query_conv")?, att: conv("att_conv")? },
            "attention_1" => Fusion::Attention1 { att: conv("att_conv")? },
            "main_only" => Fusion::MainOnly,
            "vanilla_product" => Fusion::VanillaProduct,
            "spatial_variance_cross_guidence" => Fusion::SpatialCross,
            "channel_variance_self_guidence" => Fusion::ChannelSelf,
            "channel_variance_cross_guidence" => Fusion::ChannelCross,
            other => {
                return Err(UtmError::Metadata {
                    key: "fusion_method".into(),
                    reason: format!("`{other}` is not one of {}", Fusion::NAMES.join(", ")),
                });
            }
        })
    }

    /// The paper's short name, where it has one.
    pub fn label(&self) -> &'static str {
        match self {
            Fusion::Ugf => "UGF",
            Fusion::VanillaAddition => "VA",
            Fusion::Attention2 { .. } => "AM",
            Fusion::Attention1 { .. } => "attention_1",
            Fusion::MainOnly => "main_only",
            Fusion::VanillaProduct => "vanilla_product",
            Fusion::SpatialCross => "spatial_variance_cross_guidence",
            Fusion::ChannelSelf => "channel_variance_self_guidence",
            Fusion::ChannelCross => "channel_variance_cross_guidence",
        }
    }

    /// Whether the rule normalises over the h*w positions, so that what it computes depends on the
    /// input size (a checkpoint using it is tuned to its training size).
    pub fn depends_on_size(&self) -> bool {
        matches!(self, Fusion::Ugf | Fusion::SpatialCross)
    }

    /// The convolutions the rule owns.
    pub fn convs(&self) -> Vec<&Conv2d> {
        match self {
            Fusion::Attention2 { query, att } => vec![query, att],
            Fusion::Attention1 { att } => vec![att],
            _ => vec![],
        }
    }

    /// The fused feature F.
    pub fn apply<B: Backend>(&self, b: &mut B, st: &BranchStats<'_, B::Tensor>) -> Result<B::Tensor> {
        use SoftmaxAxis::{Channel, Spatial};
        match self {
            Fusion::Ugf => self_guided(b, st, Spatial),
            Fusion::ChannelSelf => self_guided(b, st, Channel),
            Fusion::VanillaAddition => b.add(st.main_mean, st.aux_mean),
            Fusion::VanillaProduct => b.mul(st.main_mean, st.aux_mean),
            Fusion::MainOnly => Ok(st.main_mean.clone()),
            Fusion::Attention2 { query, att } => {
                let q = b.conv(st.main_mean, query, Default::default())?;
                let a = b.conv(st.aux_mean, att, Default::default())?;
                let w = b.softmax(&a, Channel)?;
                b.mul(&q, &w)
            }
            Fusion::Attention1 { att } => {
                let a = b.conv(st.aux_mean, att, Default::default())?;
                let w = b.softmax(&a, Channel)?;
                b.mul(st.main_mean, &w)
            }
            Fusion::SpatialCross => {
                let w = weight(b, st.aux_var, Spatial)?;
                let sum = b.add(st.main_mean, st.aux_mean)?;
                b.mul(&sum, &w)
            }
            Fusion::ChannelCross => {
                let wa = weight(b, st.aux_var, Channel)?;
                let wm = weight(b, st.main_var, Channel)?;
                let x = b.mul(&wa, st.main_mean)?;
                let y = b.mul(&wm, st.aux_mean)?;
                b.add(&x, &y)
            }
        }
    }
}

/// `softmax(sigmoid(v))` over `axis`.
fn weight<B: Backend>(b: &mut B, v: &B::Tensor, axis: SoftmaxAxis) -> Result<B::Tensor> {
    let s = b.sigmoid(v)?;
    b.softmax(&s, axis)
}

fn self_guided<B: Backend>(b: &mut B, st: &BranchStats<'_, B::Tensor>, axis: SoftmaxAxis) -> Result<B::Tensor> {
    let wm = weight(b, st.main_var, axis)?;
    let wa = weight(b, st.aux_var, axis)?;
    let x = b.mul(&wm, st.main_mean)?;
    let y = b.mul(&wa, st.aux_mean)?;
    b.add(&x, &y)
}
