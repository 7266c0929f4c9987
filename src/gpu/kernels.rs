//! The registry of every WGSL kernel: one `shaders/*.wgsl` file per kernel, composed after
//! `shaders/common.wgsl` (the dropout hash, SiLU, grid folding) exactly as it is compiled at run time.
//!
//! The one-invocation-per-element kernels do not repeat their entry point: each defines
//! `element_count()` and `element(i)`, and the entry point generated here ([`element_entry`])
//! holds the workgroup size ([`WG`], the same constant the launchers divide by), the flat index
//! over a folded grid and the tail guard.

/// Invocations per workgroup of the one-invocation-per-element kernels.
pub const WG: u32 = 64;

/// The generated entry point of an element kernel: invocation `i` of the (folded) grid runs
/// `element(i)` when `i` is below `element_count()`.
pub fn element_entry() -> String {
    format!(
        "@compute @workgroup_size({WG}, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {{
    let i = group_index(wid, nwg) * {WG}u + li;
    if (i < element_count()) {{
        element(i);
    }}
}}
"
    )
}

/// A compute kernel; each has one shader file and one launcher in `src/gpu/`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    Conv2d,
    Eltwise,
    CopyChannels,
    MaxPool,
    Upsample,
    MeanVar,
    SoftmaxSpatial,
    SoftmaxChannel,
    Decode,
    Compact,
    /// Plain matrix multiply: the yardstick of the convolution's benchmark.
    Matmul,
}

const COMMON: &str = include_str!("../../shaders/common.wgsl");

impl Kernel {
    pub const ALL: [Kernel; 11] = [
        Kernel::Conv2d,
        Kernel::Eltwise,
        Kernel::CopyChannels,
        Kernel::MaxPool,
        Kernel::Upsample,
        Kernel::MeanVar,
        Kernel::SoftmaxSpatial,
        Kernel::SoftmaxChannel,
        Kernel::Decode,
        Kernel::Compact,
        Kernel::Matmul,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kernel::Conv2d => "conv2d",
            Kernel::Eltwise => "eltwise",
            Kernel::CopyChannels => "copy_channels",
            Kernel::MaxPool => "maxpool",
            Kernel::Upsample => "upsample",
            Kernel::MeanVar => "mean_var",
            Kernel::SoftmaxSpatial => "softmax_spatial",
            Kernel::SoftmaxChannel => "softmax_channel",
            Kernel::Decode => "decode",
            Kernel::Compact => "compact",
            Kernel::Matmul => "matmul",
        }
    }

    fn body(self) -> &'static str {
        match self {
            Kernel::Conv2d => include_str!("../../shaders/conv2d.wgsl"),
            Kernel::Eltwise => include_str!("../../shaders/eltwise.wgsl"),
            Kernel::CopyChannels => include_str!("../../shaders/copy_channels.wgsl"),
            Kernel::MaxPool => include_str!("../../shaders/maxpool.wgsl"),
            Kernel::Upsample => include_str!("../../shaders/upsample.wgsl"),
            Kernel::MeanVar => include_str!("../../shaders/mean_var.wgsl"),
            Kernel::SoftmaxSpatial => include_str!("../../shaders/softmax_spatial.wgsl"),
            Kernel::SoftmaxChannel => include_str!("../../shaders/softmax_channel.wgsl"),
            Kernel::Decode => include_str!("../../shaders/decode.wgsl"),
            Kernel::Compact => include_str!("../../shaders/compact.wgsl"),
            Kernel::Matmul => include_str!("../../shaders/matmul.wgsl"),
        }
    }

    /// Whether the kernel is one invocation per element (its entry point is generated).
    pub fn is_elementwise(self) -> bool {
        use Kernel::*;
        matches!(self, Eltwise | CopyChannels | MaxPool | Upsample | MeanVar | SoftmaxChannel | Decode | Compact)
    }

    /// The composed WGSL source: common helpers, the kernel, and for element kernels the entry point.
    pub fn source(self) -> String {
        let entry = if self.is_elementwise() { element_entry() } else { String::new() };
        format!("{COMMON}\n{}\n{entry}", self.body())
    }
}
