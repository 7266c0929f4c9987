//! The fusion rules of docs/model.md section 3: how the two branches' mean and variance maps become the
//! feature F that replaces layer 4's output.

use crate::backend::Conv2d;
use crate::backend::{Backend, Guidance, GuidedFusion, SoftmaxAxis, UtmMaps};
use crate::checkpoint::Vars;
use crate::error::{Result, UtmError};
use crate::model::blocks::load_conv;

/// A fusion rule, named as in checkpoints' `fusion_method`.
#[derive(Clone, Debug)]
pub enum Fusion {
    /// `spatial_variance_self_guidence` (UGF): `softmax_hw(sigmoid(V_m)) M_m + softmax_hw(sigmoid(V_a)) M_a`.
    Ugf,
    /// `vanilla_addition` (VA): `M_m + M_a`.
    VanillaAddition,
    /// `attention_2` (AM): `query_conv(M_m) * softmax_c(att_conv(M_a))`.
    Attention2 {
        /// `query_conv`: Conv 1x1, C -> C (BatchNorm folded, SiLU), on `M_m`.
        query: Conv2d,
        /// `att_conv`: Conv 1x1, C -> C (BatchNorm folded, SiLU), on `M_a`.
        att: Conv2d,
    },
    /// `attention_1`: `M_m * softmax_c(att_conv(M_a))`.
    Attention1 {
        /// `att_conv`: Conv 1x1, C -> C (BatchNorm folded, SiLU), on `M_a`.
        att: Conv2d,
    },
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
    /// `M_m`: the main (thermal) branch's mean over the passes.
    pub main_mean: &'a T,
    /// `V_m`: the main branch's unbiased variance over the passes (0 with one pass).
    pub main_var: &'a T,
    /// `M_a`: the auxiliary (radar) branch's mean over the passes.
    pub aux_mean: &'a T,
    /// `V_a`: the auxiliary branch's unbiased variance over the passes (0 with one pass).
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
                return Err(UtmError::Metadata { key: "fusion_method".into(), reason: format!("`{other}` is not one of {}", Fusion::NAMES.join(", ")) });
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

    /// [`Fusion::convs`], to number them.
    pub fn convs_mut(&mut self) -> Vec<&mut Conv2d> {
        match self {
            Fusion::Attention2 { query, att } => vec![query, att],
            Fusion::Attention1 { att } => vec![att],
            _ => vec![],
        }
    }

    /// The variance-guided form of the rule, for the rules that are one.
    pub fn guided(&self) -> Option<GuidedFusion> {
        use SoftmaxAxis::{Channel, Spatial};
        let (axis, guidance) = match self {
            Fusion::Ugf => (Spatial, Guidance::SelfGuided),
            Fusion::ChannelSelf => (Channel, Guidance::SelfGuided),
            Fusion::ChannelCross => (Channel, Guidance::Cross),
            Fusion::SpatialCross => (Spatial, Guidance::SharedAux),
            _ => return None,
        };
        Some(GuidedFusion { axis, guidance })
    }

    /// Both branches' MC mean and variance and F, from the branches' outputs (T passes each):
    /// a variance-guided rule as the backend's one kernel where it has one
    /// ([`Backend::guided_fusion`]), every rule otherwise composed as [`Fusion::apply`] writes it.
    pub fn fuse<B: Backend>(&self, b: &mut B, main: &B::Tensor, aux: &B::Tensor) -> Result<UtmMaps<B::Tensor>> {
        if let Some(g) = self.guided()
            && let Some(maps) = b.guided_fusion(main, aux, g)?
        {
            return Ok(maps);
        }
        let (main_mean, main_var) = b.mean_var(main)?;
        let (aux_mean, aux_var) = b.mean_var(aux)?;
        let st = BranchStats { main_mean: &main_mean, main_var: &main_var, aux_mean: &aux_mean, aux_var: &aux_var };
        let fused = self.apply(b, &st)?;
        Ok(UtmMaps { main_mean, main_var, aux_mean, aux_var, fused })
    }

    /// The fused feature F from the branches' statistics.
    pub fn apply<B: Backend>(&self, b: &mut B, st: &BranchStats<'_, B::Tensor>) -> Result<B::Tensor> {
        use SoftmaxAxis::Channel;
        match self {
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
            Fusion::Ugf | Fusion::ChannelSelf | Fusion::ChannelCross | Fusion::SpatialCross => {
                let g = self.guided().ok_or_else(|| UtmError::Internal(format!("{}: no variance-guided form", self.label())))?;
                guided_feature(b, [st.main_mean, st.main_var, st.aux_mean, st.aux_var], g)
            }
        }
    }
}

/// F of a variance-guided fusion from the branches' `[M_m, V_m, M_a, V_a]`, with the weight
/// `w(V) = softmax(sigmoid(V))` over the rule's axis (docs/model.md section 3):
/// self-guided `w(V_m) M_m + w(V_a) M_a`, cross-guided `w(V_a) M_m + w(V_m) M_a`, shared
/// `(M_m + M_a) w(V_a)`.
pub fn guided_feature<B: Backend>(b: &mut B, [mm, vm, ma, va]: [&B::Tensor; 4], f: GuidedFusion) -> Result<B::Tensor> {
    let weight = |b: &mut B, v: &B::Tensor| -> Result<B::Tensor> {
        let s = b.sigmoid(v)?;
        b.softmax(&s, f.axis)
    };
    match f.guidance {
        Guidance::SelfGuided | Guidance::Cross => {
            let (wm, wa) = match f.guidance {
                Guidance::SelfGuided => (weight(b, vm)?, weight(b, va)?),
                _ => (weight(b, va)?, weight(b, vm)?),
            };
            let x = b.mul(&wm, mm)?;
            let y = b.mul(&wa, ma)?;
            b.add(&x, &y)
        }
        Guidance::SharedAux => {
            let w = weight(b, va)?;
            let sum = b.add(mm, ma)?;
            b.mul(&sum, &w)
        }
    }
}
