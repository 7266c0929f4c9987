//! Recording a frame: a [`Recorder`] is the GPU [`crate::backend::Backend`] (its impl is in
//! `gpu/backend.rs`): running the model over it records every dispatch of a frame as a labelled step
//! with its uniforms. Tensors are ids until [`finish`] assigns their buffers (reused by liveness,
//! Concat inputs written in place) and builds the bind groups; [`run`] encodes, submits and reads back.

pub mod finish;
pub mod run;

use std::collections::HashMap;
use std::sync::Arc;

use crate::backend::shapes;
use crate::error::{Result, UtmError};
use crate::gpu::context::GpuContext;
use crate::gpu::kernels::{ConvChoice, ConvFamily, Kernel, Precision};
use crate::gpu::weights::GpuWeights;
use crate::tensor::Tensor;

/// A tensor on the GPU, (N, C, H, W) or (1, rows, no). While recording it is an id; buffers are
/// assigned when the recording is finished, reusing the buffers of tensors no later step reads.
/// A view is channels of another tensor (`id` is then that tensor's): the convolutions and the
/// Concat copies read views in place, other launchers take a dense copy ([`crate::gpu::elementwise::dense`]).
#[derive(Clone, Debug)]
pub struct GpuTensor {
    /// The tensor's id in its recorder (for a view, the viewed tensor's).
    pub id: usize,
    /// Its shape (for a view, the view's own).
    pub shape: Vec<usize>,
    /// The channels and batch items of tensor `id` this one is; `None`: the whole tensor.
    pub view: Option<ChannelView>,
}

/// Channels `c_off..c_off + shape[1]` of batch items `n_off..n_off + shape[0]` of a tensor of
/// `c_total` channels (same H, W): a taken channel, half of a C3's stacked output, one branch of a
/// grouped (two-branch) tensor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ChannelView {
    /// Channels of the viewed tensor.
    pub c_total: usize,
    /// The view's first channel in it.
    pub c_off: usize,
    /// The view's first batch item in it.
    pub n_off: usize,
}

impl GpuTensor {
    /// The tensor's buffer (for a view, the viewed tensor's: launchers that bind a view pass its
    /// channel range in their parameters).
    pub fn bind(&self) -> Bind {
        Bind::Tensor(self.id)
    }

    /// (channels of the buffer, first channel) of what this tensor reads.
    pub fn channels_in_buffer(&self) -> (usize, usize) {
        self.view.map_or((self.shape.get(1).copied().unwrap_or(1), 0), |v| (v.c_total, v.c_off))
    }

    /// The first batch item of the buffer this tensor reads.
    pub fn batch_offset(&self) -> usize {
        self.view.map_or(0, |v| v.n_off)
    }

    /// The element of the buffer where this tensor's first value lies (planes of `plane` values).
    pub fn origin(&self, plane: usize) -> usize {
        let (c_total, c_off) = self.channels_in_buffer();
        (self.batch_offset() * c_total + c_off) * plane
    }

    /// `shape`'s batch items `n_off..` of this tensor as a view (same channels).
    pub fn batch_view(&self, n_off: usize, n: usize) -> GpuTensor {
        let (c_total, c_off) = self.channels_in_buffer();
        let mut shape = self.shape.clone();
        shape[0] = n;
        GpuTensor { id: self.id, shape, view: Some(ChannelView { c_total, c_off, n_off: self.batch_offset() + n_off }) }
    }

    /// Elements of the tensor (of the view, for a view).
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether it has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `(N, C, H, W)`, or an error for a tensor not of rank 4.
    pub fn dims4(&self) -> Result<(usize, usize, usize, usize)> {
        shapes::dims4(&self.shape)
    }
}

/// What a binding of a step refers to.
#[derive(Clone, Debug)]
pub enum Bind {
    /// A recorded tensor (its buffer is assigned at the end of recording).
    Tensor(usize),
    /// A buffer that exists already (weights, uniforms).
    Fixed(Arc<wgpu::Buffer>),
}

/// Where a step writes its output: channels `c_off..` of a tensor with `c_total` channels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutSlice {
    /// Channels of the tensor written.
    pub c_total: u32,
    /// The first channel written.
    pub c_off: u32,
}

/// A step whose output can go into a channel slice of a larger tensor (a Concat written in place)
/// and, with `in_binding`, whose input can be read from such a slice (a Concat input that other
/// steps read too): its output binding, its input binding, and how to encode its parameters for
/// either.
pub struct Sliceable {
    /// Index in the step's bindings (`binds`, after the parameters) of its output.
    pub out_binding: usize,
    /// Index in `binds` of the input that may be read from a Concat's slice; `None`: it may not.
    pub in_binding: Option<usize>,
    /// The step's parameters for its output slice and input slice.
    pub encode: Encode,
}

/// Parameter bytes of a step for its output slice and input slice (each optional).
pub type Encode = Box<dyn Fn(Option<OutSlice>, Option<ChannelView>) -> Vec<u8>>;

/// A Concat's copy of one input: (source tensor, destination tensor, channel offset, same batch).
#[derive(Clone, Copy, Debug)]
pub struct ConcatCopy {
    /// The input copied.
    pub src: usize,
    /// The Concat's output.
    pub dst: usize,
    /// The output's first channel the input fills.
    pub off: usize,
    /// Whether the input has the output's batch (a broadcast batch-1 input keeps its copy).
    pub same_batch: bool,
}

/// One recorded dispatch whose tensor buffers are not assigned yet.
struct Pending {
    label: String,
    kernel: Kernel,
    pipeline: Arc<wgpu::ComputePipeline>,
    params: Vec<u8>,
    binds: Vec<Bind>,
    groups: (u32, u32),
    sliceable: Option<Sliceable>,
    /// Set when the output goes into a Concat's slice (then `params` are re-encoded for it).
    out_slice: Option<OutSlice>,
    /// Set when the input is read from a Concat's slice instead (`params` re-encoded too).
    in_view: Option<ChannelView>,
    /// Set when this step is a Concat's copy.
    concat: Option<ConcatCopy>,
    /// The model part it belongs to ([`crate::backend::Backend::scope`]) and its arithmetic and
    /// traffic, for the profiler.
    group: String,
    flops: u64,
    bytes: u64,
    shape: Option<String>,
}

/// The per-frame uniform of `common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FrameUniform {
    pub(crate) seed: u32,
    pub(crate) conf: f32,
    pub(crate) pad: [u32; 2],
}

/// How a recorder records, fixed when it is made.
#[derive(Clone, Copy, Debug)]
pub struct RecorderOptions {
    /// How convolutions get their kernel (plans use the tuner).
    pub conv: ConvChoice,
    /// How activations and weights are stored.
    pub precision: Precision,
    /// The Detect decode also compacts the NMS candidates, into the (count, candidates) tensors it
    /// leaves in [`Recorder::candidates`] (plans).
    pub compact: bool,
    /// Reductions use subgroup operations.
    pub subgroups: bool,
}

impl RecorderOptions {
    /// The adapter's own: its design's fixed kernels ([`ConvFamily::for_adapter`]), f32, no
    /// compaction, subgroups where the adapter has `SUBGROUP`.
    pub fn for_adapter(ctx: &GpuContext) -> Self {
        RecorderOptions {
            conv: ConvChoice::Family(ConvFamily::for_adapter(ctx.info.device_type)),
            precision: Precision::F32,
            compact: false,
            subgroups: ctx.has_subgroups(),
        }
    }
}

/// Records a frame's steps while the model runs over it.
pub struct Recorder<'a> {
    /// The context the steps are recorded for.
    pub ctx: &'a GpuContext,
    /// The model's weights (or an uncached store for stand-alone kernels).
    pub weights: GpuWeights,
    pending: Vec<Pending>,
    /// Byte size, shape and storage type of every tensor id.
    sizes: Vec<u64>,
    shapes: Vec<Vec<usize>>,
    dtypes: Vec<Precision>,
    /// Tensors that already have a buffer (constants), by id.
    fixed: HashMap<usize, Arc<wgpu::Buffer>>,
    /// The per-frame uniform (seed, confidence), bound by dropout convolutions and compaction.
    pub frame: Arc<wgpu::Buffer>,
    /// Bound where a kernel's optional input is absent (a buffer may not be read and written by one dispatch).
    pub dummy: Arc<wgpu::Buffer>,
    input: Option<GpuTensor>,
    pub(crate) options: RecorderOptions,
    /// The model part being recorded (a layer), set through [`crate::backend::Backend::scope`].
    pub scope: String,
    /// With [`RecorderOptions::compact`]: the (count, candidates) tensors the Detect decode left.
    pub candidates: Option<(GpuTensor, GpuTensor)>,
}

/// `groups` workgroups folded onto a 2D grid within the device's per-dimension limit.
pub fn fold(ctx: &GpuContext, groups: u32, label: &str) -> Result<(u32, u32)> {
    let max = ctx.limits.max_compute_workgroups_per_dimension;
    if groups <= max {
        return Ok((groups.max(1), 1));
    }
    let y = groups.div_ceil(max);
    if y > max {
        return Err(UtmError::Gpu(format!("{label}: {groups} workgroups exceed the device's grid")));
    }
    Ok((max, y))
}

impl<'a> Recorder<'a> {
    /// A recorder for stand-alone kernels (tests, benchmarks) with the adapter's options: weights
    /// are uploaded per use.
    pub fn new(ctx: &'a GpuContext) -> Result<Self> {
        Self::with(ctx, RecorderOptions::for_adapter(ctx))
    }

    /// A recorder for stand-alone kernels with `options`.
    pub fn with(ctx: &'a GpuContext, options: RecorderOptions) -> Result<Self> {
        Self::with_weights(ctx, GpuWeights::uncached(), options)
    }

    /// A recorder whose convolutions take their buffers from `weights`.
    pub fn with_weights(ctx: &'a GpuContext, weights: GpuWeights, options: RecorderOptions) -> Result<Self> {
        let usage = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let frame = Arc::new(ctx.buffer("frame", std::mem::size_of::<FrameUniform>() as u64, usage)?);
        let dummy = Arc::new(ctx.buffer("dummy", 4, wgpu::BufferUsages::STORAGE)?);
        let (pending, sizes, shapes, dtypes, fixed) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), HashMap::new());
        Ok(Recorder { ctx, weights, pending, sizes, shapes, dtypes, fixed, frame, dummy, input: None, options, scope: String::new(), candidates: None })
    }

    /// A new activation tensor of `shape`, stored at the recording's precision (its buffer comes
    /// at the end of recording).
    pub fn tensor(&mut self, shape: Vec<usize>) -> Result<GpuTensor> {
        self.tensor_as(shape, self.options.precision)
    }

    /// A new tensor of `shape` stored as f32 whatever the precision (decoded boxes, counters).
    pub fn tensor_f32(&mut self, shape: Vec<usize>) -> Result<GpuTensor> {
        self.tensor_as(shape, Precision::F32)
    }

    fn tensor_as(&mut self, shape: Vec<usize>, dtype: Precision) -> Result<GpuTensor> {
        let n: usize = shape.iter().product();
        let bytes = ((dtype.bytes() * n) as u64).next_multiple_of(4).max(4);
        let storage_max = self.ctx.limits.max_storage_buffer_binding_size;
        if bytes > storage_max.min(self.ctx.limits.max_buffer_size) {
            return Err(UtmError::Gpu(format!("a tensor of shape {shape:?} needs {bytes} bytes, over the device's {storage_max}-byte storage buffer limit")));
        }
        self.sizes.push(bytes);
        self.shapes.push(shape.clone());
        self.dtypes.push(dtype);
        Ok(GpuTensor { id: self.sizes.len() - 1, shape, view: None })
    }

    /// How this recorder records.
    pub fn options(&self) -> RecorderOptions {
        self.options
    }

    /// How tensor `id` is stored.
    pub fn dtype(&self, id: usize) -> Precision {
        self.dtypes.get(id).copied().unwrap_or_default()
    }

    /// A tensor holding `data` now (weights-like constants; kernel tests and benchmarks).
    pub fn constant(&mut self, label: &str, data: &Tensor) -> Result<GpuTensor> {
        let t = self.tensor(data.shape().to_vec())?;
        let buf = Arc::new(self.ctx.upload(label, data.data(), self.options.precision)?);
        self.fixed.insert(t.id, buf);
        Ok(t)
    }

    /// Record one dispatch of `kernel`: binding 0 is `params`, bindings 1.. are `binds` in order.
    pub fn step<P: bytemuck::Pod>(&mut self, kernel: Kernel, label: String, params: &P, binds: &[Bind], groups: u32) -> Result<()> {
        self.push(kernel, label, bytemuck::bytes_of(params).to_vec(), binds, groups, None)
    }

    /// Record a dispatch whose output (`binds[sliceable.out_binding]`) may later be redirected
    /// into a Concat's channel slice.
    pub fn step_sliceable(&mut self, kernel: Kernel, label: String, params: Vec<u8>, binds: &[Bind], groups: u32, sliceable: Sliceable) -> Result<()> {
        self.push(kernel, label, params, binds, groups, Some(sliceable))
    }

    fn push(&mut self, kernel: Kernel, label: String, params: Vec<u8>, binds: &[Bind], groups: u32, sliceable: Option<Sliceable>) -> Result<()> {
        let pipeline = self.ctx.pipeline(kernel, self.options.precision)?;
        let groups = fold(self.ctx, groups, &label)?;
        let binds = binds.to_vec();
        // Traffic as the bytes of every buffer the step binds, each read or written once.
        let bytes = binds
            .iter()
            .map(|b| match b {
                Bind::Tensor(id) => self.sizes[*id],
                Bind::Fixed(buf) => buf.size(),
            })
            .sum();
        let group = self.scope.clone();
        self.pending.push(Pending {
            label,
            kernel,
            pipeline,
            params,
            binds,
            groups,
            sliceable,
            out_slice: None,
            in_view: None,
            concat: None,
            group,
            flops: 0,
            bytes,
            shape: None,
        });
        Ok(())
    }

    /// The arithmetic (multiply and add counted as two) and the problem shape (a convolution's
    /// [`crate::gpu::tune::ConvShape::key`]) of the step just recorded.
    pub fn describe_last(&mut self, flops: u64, shape: Option<String>) {
        if let Some(p) = self.pending.last_mut() {
            p.flops = flops;
            p.shape = shape;
        }
    }

    /// Mark the step just recorded as a Concat's copy.
    pub fn mark_concat(&mut self, copy: ConcatCopy) {
        if let Some(p) = self.pending.last_mut() {
            p.concat = Some(copy);
        }
    }

    /// The frame uniform as a binding.
    pub fn frame_bind(&self) -> Bind {
        Bind::Fixed(self.frame.clone())
    }

    /// The placeholder for an absent optional input.
    pub fn dummy_bind(&self) -> Bind {
        Bind::Fixed(self.dummy.clone())
    }

    /// (kernel, parameter bytes, bindings after the parameters) of every step recorded so far: what
    /// the tests compare with each shader's declarations.
    pub fn step_layouts(&self) -> Vec<(Kernel, usize, usize)> {
        self.pending.iter().map(|p| (p.kernel, p.params.len(), p.binds.len())).collect()
    }

    /// The network input tensor of `shape` (its buffer is kept for the frame's upload).
    pub fn input_tensor(&mut self, shape: Vec<usize>) -> Result<GpuTensor> {
        let t = self.tensor(shape)?;
        self.input = Some(t.clone());
        Ok(t)
    }
}
