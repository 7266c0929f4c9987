//! The registry of every WGSL kernel: one `shaders/*.wgsl` file per kernel, composed after
//! `shaders/common.wgsl` (the dropout hash, SiLU, grid folding) exactly as it is compiled at run time.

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

    /// The composed WGSL source: common helpers, then the kernel.
    pub fn source(self) -> String {
        format!("{COMMON}\n{}", self.body())
    }
}
