//! The registry of every WGSL kernel: one `shaders/*.wgsl` file per kernel, composed after
//! `shaders/common.wgsl` (the dropout hash, SiLU, grid folding) exactly as it is compiled at run time.
//!
//! The one-invocation-per-element kernels do not repeat their entry point: each defines
//! `element_count()` and `element(i)`, and the entry point generated here ([`element_entry`])
//! holds the workgroup size ([`WG`], the same constant the launchers divide by), the flat index
//! over a folded grid and the tail guard.

/// The two designs of the convolution kernels. Discrete GPUs favour workgroup-memory tiles;
/// CPU-like adapters (lavapipe, WARP) favour register tiles with no workgroup memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConvFamily {
    /// `conv2d.wgsl`: 64 x 64 tiles staged in workgroup memory.
    Tiled,
    /// `conv_kxk.wgsl` for 3x3 shapes of stride 1 or 2 and 6x6 of stride 2, `conv2d_reg.wgsl`
    /// (8 channels x 8 pixels of a row per invocation) for other shapes and, for 1x1 stride-1
    /// shapes whose planes hold a multiple of 4 pixels, `conv1x1.wgsl` (8 x 8 with vec4 loads).
    Register,
}

impl ConvFamily {
    /// Both designs (the tests and benchmarks run each).
    pub const ALL: [ConvFamily; 2] = [ConvFamily::Tiled, ConvFamily::Register];

    /// `UTM_CONV=tiled|register` when set, else register tiles on CPU-like adapters and workgroup
    /// tiles on GPUs (measured: BENCHMARKS.md).
    pub fn for_adapter(device_type: wgpu::DeviceType) -> Self {
        match std::env::var("UTM_CONV").as_deref() {
            Ok("tiled") => ConvFamily::Tiled,
            Ok("register") => ConvFamily::Register,
            _ if device_type == wgpu::DeviceType::Cpu => ConvFamily::Register,
            _ => ConvFamily::Tiled,
        }
    }
}

/// How activations and weights are stored on the GPU; every kernel accumulates in f32.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Precision {
    /// 32-bit floats everywhere (the default).
    #[default]
    F32,
    /// Activations and weights stored as 16-bit floats (adapters with `SHADER_F16`), arithmetic,
    /// biases, anchors and the decoded boxes in f32.
    F16,
}

impl Precision {
    /// Bytes of one stored activation or weight.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F16 => 2,
        }
    }

    /// The WGSL that opens every kernel: the storage types `act`/`act4` (activations) and
    /// `wgt`/`wgt4` (weights) the kernels load through `f32(..)` and store through `act(..)`.
    fn prelude(self) -> &'static str {
        match self {
            Precision::F32 => "alias act = f32;\nalias act4 = vec4<f32>;\nalias wgt = f32;\nalias wgt4 = vec4<f32>;\n",
            Precision::F16 => "enable f16;\nalias act = f16;\nalias act4 = vec4<f16>;\nalias wgt = f16;\nalias wgt4 = vec4<f16>;\n",
        }
    }
}

impl std::str::FromStr for Precision {
    type Err = crate::error::UtmError;
    fn from_str(s: &str) -> crate::error::Result<Self> {
        match s {
            "f32" => Ok(Precision::F32),
            "f16" => Ok(Precision::F16),
            other => Err(crate::error::UtmError::setting("precision", format!("`{other}` is not f32 or f16"))),
        }
    }
}

/// How a recording gives each convolution its kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConvChoice {
    /// Measured per shape on the adapter, once ([`crate::gpu::tune`]); plans use this.
    Tuned,
    /// The fixed rule of a design ([`crate::gpu::conv::Variant::pick`]).
    Family(ConvFamily),
    /// This kernel for every convolution (it must compute the shape): tests and the tuner's runs.
    Kernel(Kernel),
}

/// Invocations per workgroup of the one-invocation-per-element kernels.
pub const WG: u32 = 64;

/// The generated entry point of an element kernel: invocation `i` of the (folded) grid runs
/// `element(i)` when `i` is below `element_count()`.
pub fn element_entry() -> String {
    entry(WG)
}

/// The same entry point with `wg` invocations per workgroup (the register-tiled convolutions
/// run one invocation per output tile, `REG_WG` to a workgroup).
fn entry(wg: u32) -> String {
    format!(
        "@compute @workgroup_size({wg}, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {{
    let i = group_index(wid, nwg) * {wg}u + li;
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
    /// Convolution, workgroup-memory tiles (64 x 64 per workgroup).
    Conv2d,
    /// Convolution, register tiles (8 channels x 8 pixels of a row per invocation).
    Conv2dReg,
    /// 1x1 convolution as a GEMM, register tiles with vec4 loads (8 x 8 per invocation).
    Conv1x1,
    /// 3x3 stride-1 convolution, register tiles reusing each loaded input row (8 x 8 per invocation).
    Conv3x3S1,
    /// The same kernel at stride 2.
    Conv3x3S2,
    /// Layer 0's 6x6 stride-2 convolution, the same design with six kernel columns.
    Conv6x6S2,
    /// Sigmoid, add, multiply or scale, one invocation per element.
    Eltwise,
    /// A channel range copied into channels of another tensor: channel take and Concat.
    CopyChannels,
    /// Nearest-neighbour x2 upsampling, optionally into a Concat's slice.
    Upsample,
    /// Mean and unbiased variance over the T MC-dropout passes, per element.
    MeanVar,
    /// Softmax over the positions of each (n, c) plane, one workgroup per plane.
    SoftmaxSpatial,
    /// Softmax over the channels at each (n, position).
    SoftmaxChannel,
    /// SPPF's max pools and Concat in one pass.
    PoolPyramid,
    /// Mean, variance, weights and F of a variance-guided fusion over positions, one pass per
    /// channel, reducing in workgroup memory.
    GuidedFusion,
    /// The same reducing with subgroup operations (adapters with `SUBGROUP`).
    GuidedFusionSubgroup,
    /// The Detect decode of up to four levels into one output, optionally appending the NMS candidates.
    Decode,
    /// The NMS candidate compaction as a dispatch of its own.
    Compact,
    /// Plain matrix multiply, workgroup-memory tiles: a yardstick of the convolution benchmarks.
    Matmul,
    /// Plain matrix multiply, register tiles of 4 rows x 8 columns with vec4 loads.
    MatmulReg4,
    /// The same with 8 rows x 8 columns.
    MatmulReg8,
}

const COMMON: &str = include_str!("../../shaders/common.wgsl");
/// Composed before every convolution variant: shared parameters, bindings and the fused epilogue.
const CONV_EPILOGUE: &str = include_str!("../../shaders/conv_epilogue.wgsl");
/// Composed after it before the row-tiled register kernels (conv2d_reg, conv_kxk).
const CONV_ROWS: &str = include_str!("../../shaders/conv_rows.wgsl");

/// What one binding of a kernel holds (its number is its place in [`Kernel::bindings`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// `var<uniform>`: the kernel's parameters, the frame uniform.
    Uniform,
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    Write,
}

/// Invocations per workgroup of the register-tiled kernels (the convolutions' generated entry
/// point, the register matmul's `REG_WG`; the launchers divide by it).
pub const REG_WG: u32 = 64;

impl Kernel {
    /// Every kernel, in declaration order.
    pub const ALL: [Kernel; 20] = [
        Kernel::Conv2d,
        Kernel::Conv2dReg,
        Kernel::Conv1x1,
        Kernel::Conv3x3S1,
        Kernel::Conv3x3S2,
        Kernel::Conv6x6S2,
        Kernel::Eltwise,
        Kernel::CopyChannels,
        Kernel::Upsample,
        Kernel::MeanVar,
        Kernel::SoftmaxSpatial,
        Kernel::SoftmaxChannel,
        Kernel::PoolPyramid,
        Kernel::GuidedFusion,
        Kernel::GuidedFusionSubgroup,
        Kernel::Decode,
        Kernel::Compact,
        Kernel::Matmul,
        Kernel::MatmulReg4,
        Kernel::MatmulReg8,
    ];

    /// The kernel's snake_case name (`conv3x3_s1`): how the tuner's cache, the profiler and
    /// [`Kernel::from_name`] name it.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Conv2d => "conv2d",
            Kernel::Conv2dReg => "conv2d_reg",
            Kernel::Conv1x1 => "conv1x1",
            Kernel::Conv3x3S1 => "conv3x3_s1",
            Kernel::Conv3x3S2 => "conv3x3_s2",
            Kernel::Conv6x6S2 => "conv6x6_s2",
            Kernel::Eltwise => "eltwise",
            Kernel::CopyChannels => "copy_channels",
            Kernel::Upsample => "upsample",
            Kernel::MeanVar => "mean_var",
            Kernel::SoftmaxSpatial => "softmax_spatial",
            Kernel::SoftmaxChannel => "softmax_channel",
            Kernel::PoolPyramid => "pool_pyramid",
            Kernel::GuidedFusion => "guided_fusion",
            Kernel::GuidedFusionSubgroup => "guided_fusion_subgroup",
            Kernel::Decode => "decode",
            Kernel::Compact => "compact",
            Kernel::Matmul => "matmul",
            Kernel::MatmulReg4 => "matmul_reg4x8",
            Kernel::MatmulReg8 => "matmul_reg8x8",
        }
    }

    /// The kernel's bindings in order, binding 0 its `params` uniform: the layout its pipeline is
    /// made with (the tests check it against each composed shader).
    pub fn bindings(self) -> &'static [Slot] {
        use Kernel::*;
        use Slot::{Read, Uniform, Write};
        match self {
            // params, frame, xs, weight, bias, residual, ys
            Conv2d | Conv2dReg | Conv1x1 | Conv3x3S1 | Conv3x3S2 | Conv6x6S2 => &[Uniform, Uniform, Read, Read, Read, Read, Write],
            Eltwise | Matmul | MatmulReg4 | MatmulReg8 => &[Uniform, Read, Read, Write],
            CopyChannels | Upsample | PoolPyramid | SoftmaxSpatial | SoftmaxChannel => &[Uniform, Read, Write],
            MeanVar => &[Uniform, Read, Write, Write],
            // params, both branches' passes, then their means, variances and F
            GuidedFusion | GuidedFusionSubgroup => &[Uniform, Read, Read, Write, Write, Write, Write, Write],
            // params, four levels, anchors, rows, frame, candidate count and candidates
            Decode => &[Uniform, Read, Read, Read, Read, Read, Write, Uniform, Write, Write],
            // params, frame, rows, count, candidates
            Compact => &[Uniform, Uniform, Read, Write, Write],
        }
    }

    /// The kernel called `name` ([`Kernel::name`]).
    pub fn from_name(name: &str) -> Option<Kernel> {
        Kernel::ALL.into_iter().find(|k| k.name() == name)
    }

    fn body(self) -> &'static str {
        match self {
            Kernel::Conv2d => include_str!("../../shaders/conv2d.wgsl"),
            Kernel::Conv2dReg => include_str!("../../shaders/conv2d_reg.wgsl"),
            Kernel::Conv1x1 => include_str!("../../shaders/conv1x1.wgsl"),
            Kernel::Conv3x3S1 | Kernel::Conv3x3S2 | Kernel::Conv6x6S2 => include_str!("../../shaders/conv_kxk.wgsl"),
            Kernel::Eltwise => include_str!("../../shaders/eltwise.wgsl"),
            Kernel::CopyChannels => include_str!("../../shaders/copy_channels.wgsl"),
            Kernel::Upsample => include_str!("../../shaders/upsample.wgsl"),
            Kernel::MeanVar => include_str!("../../shaders/mean_var.wgsl"),
            Kernel::SoftmaxSpatial => include_str!("../../shaders/softmax_spatial.wgsl"),
            Kernel::SoftmaxChannel => include_str!("../../shaders/softmax_channel.wgsl"),
            Kernel::PoolPyramid => include_str!("../../shaders/pool_pyramid.wgsl"),
            Kernel::GuidedFusion | Kernel::GuidedFusionSubgroup => include_str!("../../shaders/guided_fusion.wgsl"),
            Kernel::Decode => include_str!("../../shaders/decode.wgsl"),
            Kernel::Compact => include_str!("../../shaders/compact.wgsl"),
            Kernel::Matmul => include_str!("../../shaders/matmul.wgsl"),
            Kernel::MatmulReg4 | Kernel::MatmulReg8 => include_str!("../../shaders/matmul_reg.wgsl"),
        }
    }

    /// What is composed after the kernel's file: the reduction and entry point of the guided fusion.
    fn suffix(self) -> &'static str {
        match self {
            Kernel::GuidedFusion => include_str!("../../shaders/reduce_workgroup.wgsl"),
            Kernel::GuidedFusionSubgroup => include_str!("../../shaders/reduce_subgroup.wgsl"),
            _ => "",
        }
    }

    /// Whether the kernel is one invocation per element (its entry point is generated).
    pub fn is_elementwise(self) -> bool {
        use Kernel::*;
        matches!(self, Eltwise | CopyChannels | PoolPyramid | Upsample | MeanVar | SoftmaxChannel | Decode | Compact)
    }

    /// The composed WGSL source at f32: see [`Kernel::source_at`].
    pub fn source(self) -> String {
        self.source_at(Precision::F32)
    }

    /// The composed WGSL source: the storage types of `precision`, common helpers, the convolution
    /// epilogue for convolutions and the constants composed from Rust, the kernel, and for element
    /// kernels the generated entry point.
    pub fn source_at(self, precision: Precision) -> String {
        let entry = match self {
            _ if self.is_elementwise() => element_entry(),
            Kernel::Conv1x1 | Kernel::Conv2dReg | Kernel::Conv3x3S1 | Kernel::Conv3x3S2 | Kernel::Conv6x6S2 => entry(REG_WG),
            _ => String::new(),
        };
        let reg = CONV_EPILOGUE.to_string();
        let prelude = match self {
            Kernel::Conv2d => CONV_EPILOGUE.to_string(),
            Kernel::Conv1x1 => reg,
            Kernel::Conv2dReg => format!("{reg}{CONV_ROWS}"),
            Kernel::Conv3x3S1 => format!("{reg}{CONV_ROWS}\nconst K: u32 = 3u;\nconst S: u32 = 1u;\n"),
            Kernel::Conv3x3S2 => format!("{reg}{CONV_ROWS}\nconst K: u32 = 3u;\nconst S: u32 = 2u;\n"),
            Kernel::Conv6x6S2 => format!("{reg}{CONV_ROWS}\nconst K: u32 = 6u;\nconst S: u32 = 2u;\n"),
            Kernel::MatmulReg4 => format!("const REG_WG: u32 = {REG_WG}u;\nconst ROWS: u32 = 4u;\n"),
            Kernel::MatmulReg8 => format!("const REG_WG: u32 = {REG_WG}u;\nconst ROWS: u32 = 8u;\n"),
            _ => String::new(),
        };
        format!("{}{COMMON}\n{prelude}\n{}\n{}\n{entry}", precision.prelude(), self.body(), self.suffix())
    }
}
