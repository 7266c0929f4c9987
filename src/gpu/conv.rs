//! Launcher of the convolution kernels: `conv2d.wgsl` (workgroup-memory tiles), `conv2d_reg.wgsl`
//! and `conv1x1.wgsl` (register tiles), all with the fused epilogue of `conv_epilogue.wgsl` (dropout
//! mask from the counter hash, folded bias, SiLU, residual, Concat slice). The recorder's
//! [`ConvChoice`] says how each shape gets its kernel: measured by the tuner, a design's fixed rule
//! ([`Variant::pick`]) or one kernel forced (tests, the tuner's own runs). The tuner's
//! measurements are made here; `gpu::tune` keeps the picks.

use crate::backend::{shapes, Conv2d, Epilogue};
use crate::error::{Result, UtmError};
use crate::gpu::kernels::{ConvChoice, ConvFamily, Kernel, Precision, REG_WG};
use std::collections::BTreeMap;

use crate::gpu::context::GpuContext;
use crate::gpu::recorder::finish::Steps;
use crate::gpu::recorder::{Bind, ChannelView, GpuTensor, OutSlice, Recorder, RecorderOptions, Sliceable};
use crate::gpu::timing::time_steps;
use crate::gpu::tune::{ConvShape as TuneShape, Pick, TuneMode};
use crate::rng;

/// Output tile of one workgroup of `conv2d.wgsl`: 64 output channels by 64 output pixels.
pub const TILE: usize = 64;

/// The kernel, output tile (channels, pixels) and weight layout of one convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Variant {
    /// The kernel that runs.
    pub kernel: Kernel,
    /// Output channels per tile: 64 for `conv2d`, 8 for the register kernels.
    pub tile_m: usize,
    /// Output pixels per tile: 64 for `conv2d`, 8 for the register kernels (8 of one output row for
    /// `conv2d_reg` and `conv_kxk`).
    pub tile_n: usize,
}

impl Variant {
    /// The tile of `kernel`.
    pub fn of(kernel: Kernel) -> Self {
        let t = if kernel == Kernel::Conv2d { TILE } else { 8 };
        Variant { kernel, tile_m: t, tile_n: t }
    }

    /// What `family` runs for `c` with `npix` output pixels per plane.
    pub fn pick(family: ConvFamily, c: &Conv2d, npix: usize) -> Self {
        let kernel = match family {
            ConvFamily::Tiled => Kernel::Conv2d,
            ConvFamily::Register if Self::gemm_1x1(c, npix) => Kernel::Conv1x1,
            ConvFamily::Register if c.k == 3 && c.s == 1 => Kernel::Conv3x3S1,
            ConvFamily::Register if c.k == 3 && c.s == 2 => Kernel::Conv3x3S2,
            ConvFamily::Register if c.k == 6 && c.s == 2 => Kernel::Conv6x6S2,
            ConvFamily::Register => Kernel::Conv2dReg,
        };
        Self::of(kernel)
    }

    /// Every kernel that computes `c` with `npix` output pixels per plane: the tuner's candidates.
    pub fn candidates(c: &Conv2d, npix: usize) -> Vec<Kernel> {
        let mut k = vec![Kernel::Conv2d, Kernel::Conv2dReg];
        if Self::gemm_1x1(c, npix) {
            k.push(Kernel::Conv1x1);
        }
        match (c.k, c.s) {
            (3, 1) => k.push(Kernel::Conv3x3S1),
            (3, 2) => k.push(Kernel::Conv3x3S2),
            (6, 2) => k.push(Kernel::Conv6x6S2),
            _ => {}
        }
        k
    }

    /// Whether `conv1x1.wgsl` computes `c`: 1x1, stride 1, no padding, planes of a multiple of 4 pixels.
    fn gemm_1x1(c: &Conv2d, npix: usize) -> bool {
        c.k == 1 && c.s == 1 && c.p == 0 && npix.is_multiple_of(4)
    }

    /// Output-pixel tiles of a `oh x ow` plane: `conv2d_reg` tiles each row separately.
    fn pixel_tiles(self, oh: usize, ow: usize) -> usize {
        match self.kernel {
            Kernel::Conv2dReg | Kernel::Conv3x3S1 | Kernel::Conv3x3S2 | Kernel::Conv6x6S2 => oh * ow.div_ceil(self.tile_n),
            _ => (oh * ow).div_ceil(self.tile_n),
        }
    }

    /// Workgroups for `tiles` output tiles.
    fn groups(self, tiles: usize) -> usize {
        match self.kernel {
            Kernel::Conv2d => tiles,
            _ => tiles.div_ceil(REG_WG as usize),
        }
    }
}

/// Mirrors `Params` of conv_epilogue.wgsl (shared by every variant), in its order: the WGSL
/// struct is flat, these groups are how the fields are made.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ConvParams {
    /// The convolution's shape and how its batch items and passes are grouped.
    pub geometry: Geometry,
    /// The dispatch's tile grid.
    pub grid: Grid,
    /// What the epilogue does to each accumulation.
    pub epilogue: EpilogueParams,
    /// Where the input, weights, residual and output lie in their buffers.
    pub layout: Layout,
}

/// The convolution and its batches.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Geometry {
    /// Input channels.
    pub c1: u32,
    /// Input height in pixels.
    pub h: u32,
    /// Input width in pixels.
    pub w: u32,
    /// Output channels of one group (group `g`'s bias starts at element `g * c2`).
    pub c2: u32,
    /// Output height in pixels.
    pub oh: u32,
    /// Output width in pixels.
    pub ow: u32,
    /// Kernel size (`k x k`).
    pub k: u32,
    /// Stride.
    pub s: u32,
    /// Zero padding on each side, in pixels.
    pub p: u32,
    /// Input batch items per group (1: shared by every pass).
    pub n_in: u32,
    /// Output passes per group.
    pub passes: u32,
    /// Convolutions in one dispatch (the two UTM branches: 2).
    pub groups: u32,
}

/// The dispatch's tiles and the transposed weights' row length.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Grid {
    /// Pixel tiles per output plane, the grid's fastest index: `ceil(oh * ow / tile_n)`, or
    /// `oh * ceil(ow / 8)` for the row-tiled kernels (`conv2d_reg`, `conv_kxk`).
    pub tiles_n: u32,
    /// Output-channel tiles: `ceil(c2 / tile_m)`.
    pub tiles_m: u32,
    /// Tiles of the whole dispatch, `tiles_n * tiles_m * n_in * groups`: one workgroup each for
    /// `conv2d` (workgroups past it return), one invocation each for the register kernels.
    pub total: u32,
    /// Row length of the transposed weights (register variants): c2 rounded up to 8.
    pub wt_stride: u32,
}

/// What happens to an accumulation before it is stored.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct EpilogueParams {
    /// 1: SiLU after the bias ([`Conv2d::act`]), 0: none.
    pub act: u32,
    /// A [`ResidualMode`].
    pub residual: u32,
    /// 1: inverted dropout on the accumulation, before the bias; 0: none.
    pub dropout: u32,
    /// Dropout's keep threshold on the 24-bit hash ([`rng::threshold`] of the drop rate): a value
    /// is kept when its hash is at least this.
    pub threshold: u32,
    /// Factor of a kept value, `1 / (1 - p)` (1 without dropout).
    pub scale: f32,
    /// Stacked convolutions: the output channel where the second one's stream starts (`u32::MAX`: none).
    pub split: u32,
    /// Each group's dropout stream ([`rng::stream`]), and its second one from `split` on.
    pub stream: [u32; 2],
    /// Each group's second dropout stream, drawn by output channels from `split` on (their masks
    /// counted from `split`); 0 where there is none.
    pub stream2: [u32; 2],
}

/// Where the input, residual and output lie in their buffers.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Layout {
    /// The element where each group's input starts.
    pub in_origin: [u32; 2],
    /// Channels of the input's buffer (its batch stride in channels).
    pub c_in: u32,
    /// Channels of the tensor written and the first channel of this convolution's slice of it.
    pub c_out: u32,
    /// The first output channel of this convolution's slice: it writes channels `c_off..c_off + c2`
    /// of `c_out`.
    pub c_off: u32,
    /// The weights of one group, in the weight binding's elements.
    pub w_group: u32,
    /// Channels of the residual's buffer, the first one read, and its first batch item.
    pub res_c: u32,
    /// The residual's first channel read: output channel `m` adds residual channel `res_c_off + m`.
    pub res_c_off: u32,
    /// The residual's first batch item in its buffer: mode 1 reads item `res_n_off + group`, mode 2
    /// `res_n_off + pass`.
    pub res_n_off: u32,
    /// Unused (0): makes the struct the 144 bytes of the WGSL struct.
    pub pad: u32,
}

/// How the epilogue adds the residual (`params.residual` in conv_epilogue.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum ResidualMode {
    /// No residual.
    None = 0,
    /// A batch-1 residual, shared by the passes.
    Shared = 1,
    /// One residual per pass.
    PerPass = 2,
    /// The output's own region, read before it is written by the same invocation.
    InPlace = 3,
}

/// What decides `c`'s kernel at shape `s` with `epi`.
fn tune_shape(c: &Conv2d, s: &shapes::ConvShape, epi: &Epilogue<'_, GpuTensor>, precision: Precision) -> TuneShape {
    TuneShape {
        c1: c.c1,
        c2: c.c2,
        k: c.k,
        s: c.s,
        p: c.p,
        h: s.h,
        w: s.w,
        n: s.n,
        passes: s.passes,
        dropout: epi.dropout.is_some(),
        residual: residual_mode(s) as u32,
        precision,
        groups: 1,
    }
}

/// The residual mode a convolution's shape asks for (in place is decided where it is recorded).
fn residual_mode(s: &shapes::ConvShape) -> ResidualMode {
    match s.residual_shared {
        None => ResidualMode::None,
        Some(true) => ResidualMode::Shared,
        Some(false) => ResidualMode::PerPass,
    }
}

/// The kernel the recorder's [`ConvChoice`] gives `c` at `shape`.
fn kernel_for(rec: &Recorder, c: &Conv2d, shape: &TuneShape, epi: &Epilogue<'_, GpuTensor>) -> Result<Kernel> {
    let npix = shape.npix();
    match rec.options.conv {
        ConvChoice::Family(f) => Ok(Variant::pick(f, c, npix).kernel),
        ConvChoice::Kernel(k) if Variant::candidates(c, npix).contains(&k) => Ok(k),
        ConvChoice::Kernel(k) => Err(UtmError::Setting {
            name: "conv kernel".into(),
            reason: format!("{}: kernel {} does not compute a {}x{} stride-{} convolution", c.name, k.name(), c.k, c.k, c.s),
        }),
        ConvChoice::Tuned => tuned_kernel(rec.ctx, c, shape, epi),
    }
}

/// The tuner's kernel for `c` at `shape`: the cached pick, else measured now (the adapter
/// family's fixed kernel with `UTM_TUNE=off`).
fn tuned_kernel(ctx: &GpuContext, c: &Conv2d, shape: &TuneShape, epi: &Epilogue<'_, GpuTensor>) -> Result<Kernel> {
    let fixed = Variant::pick(ConvFamily::for_adapter(ctx.info.device_type), c, shape.npix()).kernel;
    if ctx.tuner.mode == TuneMode::Off {
        return Ok(fixed);
    }
    if let Some(k) = ctx.tuner.cached(shape)? {
        return Ok(k);
    }
    let before = ctx.allocated_bytes();
    let pick = measure(ctx, c, shape, epi, fixed);
    // The measurement's buffers are gone again: they are not part of any plan's memory.
    ctx.uncount(ctx.allocated_bytes() - before);
    let pick = pick?;
    let kernel = Kernel::from_name(&pick.kernel).unwrap_or(fixed);
    ctx.tuner.insert(shape, pick)?;
    Ok(kernel)
}

/// Run every candidate of `shape` on zeroed inputs and return the fastest. The adapter's default
/// runs first; a candidate is run once, those within twice the best so far twice more, and the
/// least time counts.
fn measure(ctx: &GpuContext, c: &Conv2d, shape: &TuneShape, epi: &Epilogue<'_, GpuTensor>, default: Kernel) -> Result<Pick> {
    let mut micros = BTreeMap::new();
    let mut best: Option<(Kernel, f64)> = None;
    let mut candidates = Variant::candidates(c, shape.npix());
    candidates.sort_by_key(|&k| k != default);
    for kernel in candidates {
        let steps = one_conv(ctx, c, shape, epi, kernel)?;
        let mut t = time_steps(ctx, &steps.steps, 1)?.iter().sum::<f64>();
        if best.is_none_or(|(_, b)| t < 2.0 * b) {
            t = t.min(time_steps(ctx, &steps.steps, 2)?.iter().sum::<f64>());
        }
        micros.insert(kernel.name().to_string(), (t * 1e7).round() / 10.0);
        if best.is_none_or(|(_, b)| t < b) {
            best = Some((kernel, t));
        }
    }
    let (kernel, _) = best.ok_or_else(|| UtmError::Internal(format!("{}: no kernel computes this convolution", c.name)))?;
    Ok(Pick { kernel: kernel.name().to_string(), micros })
}

/// `c` alone (or as `shape.groups` groups of itself) on a zeroed input of `shape`, with the same
/// epilogue, as finished steps: the dispatch the plan will run.
fn one_conv(ctx: &GpuContext, c: &Conv2d, shape: &TuneShape, epi: &Epilogue<'_, GpuTensor>, kernel: Kernel) -> Result<Steps> {
    let options = RecorderOptions { conv: ConvChoice::Kernel(kernel), precision: shape.precision, ..RecorderOptions::for_adapter(ctx) };
    let mut rec = Recorder::with(ctx, options)?;
    let x = rec.tensor(vec![shape.groups * shape.n, shape.c1, shape.h, shape.w])?;
    let residual = match &epi.residual {
        Some(r) => Some(rec.tensor([&[shape.groups * r.shape[0]], &r.shape[1..]].concat())?),
        None => None,
    };
    let part = |t: &GpuTensor, g: usize| t.batch_view(g * (t.shape[0] / shape.groups), t.shape[0] / shape.groups);
    let y = if shape.groups == 2 {
        let (x0, x1) = (part(&x, 0), part(&x, 1));
        let (r0, r1) = (residual.as_ref().map(|r| part(r, 0)), residual.as_ref().map(|r| part(r, 1)));
        let (e0, e1) = (Epilogue { dropout: epi.dropout, residual: r0.as_ref() }, Epilogue { dropout: epi.dropout, residual: r1.as_ref() });
        let pair = record_pair(&mut rec, ConvCall::new(&x0, c, &e0), ConvCall::new(&x1, c, &e1), None)?;
        pair.ok_or_else(|| UtmError::Internal(format!("{}: the tuner's grouped trial could not be grouped", c.name)))?[0].clone()
    } else {
        record(&mut rec, &x, c, &Epilogue { dropout: epi.dropout, residual: residual.as_ref() })?
    };
    Steps::from_recorder(rec, &[y.id])
}

/// The bindings of a conv step that hold its input and receive its output (frame, xs, weight,
/// bias, residual, out).
const IN_BINDING: usize = 1;
const OUT_BINDING: usize = 5;

/// A second dropout stream of a stacked convolution ([`crate::backend::rewrite::StackedDropout`]):
/// output channels from `split` on draw the masks of convolution `conv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SecondStream {
    /// The first output channel of the second part; its masks count channels from here.
    pub split: usize,
    /// The [`rng::conv_id`] of the convolution whose masks the second part draws.
    pub conv: u32,
}

/// One convolution to record: its input, weights, epilogue and, for a stacked convolution, the
/// stream of its second part.
#[derive(Clone, Copy)]
pub struct ConvCall<'g, 'e> {
    /// The input `(N, C1, H, W)`, which may be a view.
    pub xs: &'g GpuTensor,
    /// The convolution, with its folded weights and bias.
    pub conv: &'g Conv2d,
    /// Its dropout and residual.
    pub epi: &'g Epilogue<'e, GpuTensor>,
    /// The second dropout stream of a stacked convolution; `None`: every output channel draws the
    /// first (ignored without dropout).
    pub second: Option<SecondStream>,
}

impl<'g, 'e> ConvCall<'g, 'e> {
    /// A call of `conv` on `xs` with `epi` and no second stream.
    pub fn new(xs: &'g GpuTensor, conv: &'g Conv2d, epi: &'g Epilogue<'e, GpuTensor>) -> Self {
        ConvCall { xs, conv, epi, second: None }
    }
}

/// Record `c` on `xs` with its epilogue; the output may later be redirected into a Concat's slice.
pub fn record(rec: &mut Recorder, xs: &GpuTensor, c: &Conv2d, epi: &Epilogue<'_, GpuTensor>) -> Result<GpuTensor> {
    record_call(rec, ConvCall::new(xs, c, epi))
}

/// Record one [`ConvCall`].
pub fn record_call(rec: &mut Recorder, call: ConvCall<'_, '_>) -> Result<GpuTensor> {
    let [y] = record_groups(rec, [call], None)?;
    Ok(y)
}

/// Record `call` writing channels `c_off..c_off + c2` of `dst` (which already exists); the result
/// is a view of `dst`. A residual that is that same region of `dst` is added in place.
pub fn record_into(rec: &mut Recorder, call: ConvCall<'_, '_>, dst: &GpuTensor, c_off: usize) -> Result<GpuTensor> {
    let [y] = record_groups(rec, [call], Some((dst, c_off)))?;
    Ok(y)
}

/// Whether two convolutions can run as one grouped dispatch: one geometry and activation, inputs
/// of one shape in one buffer, epilogues of one kind (dropout of one seed, rate, pass count and
/// split; residuals of one shape, the second group's right after the first's in one buffer).
pub fn pairable(a: ConvCall<'_, '_>, b: ConvCall<'_, '_>) -> bool {
    let geometry = |c: &Conv2d| (c.c1, c.c2, c.k, c.s, c.p, c.act);
    let drop = |x: ConvCall<'_, '_>| x.epi.dropout.map(|d| (d.seed, d.p.to_bits(), d.passes, x.second.map(|s| s.split)));
    let residual_ok = match (a.epi.residual, b.epi.residual) {
        (None, None) => true,
        (Some(r0), Some(r1)) => {
            r0.id == r1.id && r0.shape == r1.shape && r0.channels_in_buffer() == r1.channels_in_buffer() && r1.batch_offset() == r0.batch_offset() + r0.shape[0]
        }
        _ => false,
    };
    geometry(a.conv) == geometry(b.conv)
        && a.xs.id == b.xs.id
        && a.xs.shape == b.xs.shape
        && a.xs.channels_in_buffer().0 == b.xs.channels_in_buffer().0
        && drop(a) == drop(b)
        && residual_ok
}

/// Two convolutions as one grouped dispatch when [`pairable`] (the two UTM branches' layers), else
/// `None`. The outputs are the two halves (by batch) of one tensor, or of `into`'s slice.
pub fn record_pair(rec: &mut Recorder, a: ConvCall<'_, '_>, b: ConvCall<'_, '_>, into: Option<(&GpuTensor, usize)>) -> Result<Option<[GpuTensor; 2]>> {
    if !pairable(a, b) {
        return Ok(None);
    }
    record_groups(rec, [a, b], into).map(Some)
}

/// Where a dispatch writes: a new tensor, or channels `off..` of `into`'s (tensor, channels, first channel).
fn output_target(rec: &mut Recorder, c: &Conv2d, out_shape: &[usize], into: Option<(&GpuTensor, usize)>) -> Result<(GpuTensor, usize, usize)> {
    let Some((dst, off)) = into else { return Ok((rec.tensor(out_shape.to_vec())?, c.c2, 0)) };
    let (dn, dc, dh, dw) = dst.dims4()?;
    if dst.view.is_some() || dn != out_shape[0] || (dh, dw) != (out_shape[2], out_shape[3]) || off + c.c2 > dc {
        return Err(UtmError::Internal(format!("{}: output {out_shape:?} does not fit channels {off}.. of {:?}", c.name, dst.shape)));
    }
    Ok((dst.clone(), dc, off))
}

/// The residual's mode and place in its buffer (mode, channels of its buffer, first channel, first
/// batch item); a residual that is the output's own region is added in place.
fn residual_layout(
    call: ConvCall<'_, '_>, mode: ResidualMode, out: &GpuTensor, (c_out, c_off): (usize, usize), passes: usize,
) -> Result<(ResidualMode, [usize; 3])> {
    let Some(r) = call.epi.residual else { return Ok((ResidualMode::None, [0; 3])) };
    let ((rc, roff), rn) = (r.channels_in_buffer(), r.batch_offset());
    if r.id != out.id {
        return Ok((mode, [rc, roff, rn]));
    }
    // The output's own region: read before it is written, by the same invocation.
    if (rc, roff, rn, r.shape[0]) != (c_out, c_off, 0, passes) {
        return Err(UtmError::Internal(format!("{}: the residual overlaps the output without being its region", call.conv.name)));
    }
    Ok((ResidualMode::InPlace, [rc, roff, rn]))
}

/// The epilogue's parameters of the groups' dropouts (group 0's decides the kind; the others'
/// streams differ by branch).
fn epilogue_params<const G: usize>(groups: &[ConvCall<'_, '_>; G], residual: ResidualMode) -> EpilogueParams {
    let first = groups[0];
    let d = first.epi.dropout;
    let stream = |g: usize| groups.get(g).and_then(|x| x.epi.dropout).map_or(0, |d| rng::stream(d.branch, d.conv));
    let stream2 = |g: usize| groups.get(g).and_then(|x| x.epi.dropout.zip(x.second)).map_or(0, |(d, s)| rng::stream(d.branch, s.conv));
    EpilogueParams {
        act: u32::from(first.conv.act),
        residual: residual as u32,
        dropout: u32::from(d.is_some()),
        threshold: d.map_or(0, |d| d.threshold()),
        scale: d.map_or(1.0, |d| d.scale()),
        split: first.second.filter(|_| d.is_some()).map_or(u32::MAX, |s| s.split as u32),
        stream: [stream(0), stream(1)],
        stream2: [stream2(0), stream2(1)],
    }
}

/// Record `G` convolutions as one dispatch (`G` 2: the UTM branches' grouped layer), into a new
/// tensor or `into`'s slice.
fn record_groups<const G: usize>(rec: &mut Recorder, groups: [ConvCall<'_, '_>; G], into: Option<(&GpuTensor, usize)>) -> Result<[GpuTensor; G]> {
    let ConvCall { xs, conv: c, epi, .. } = groups[0];
    let s = shapes::conv(c, &xs.shape, epi.dropout, epi.residual.map(|r| r.shape.as_slice()))?;
    let shape = TuneShape { groups: G, ..tune_shape(c, &s, epi, rec.options.precision) };
    let group_shape = shapes::conv_out(c, &s);
    let mut out_shape = group_shape.clone();
    out_shape[0] = G * s.passes;
    let (out, c_out, c_off) = output_target(rec, c, &out_shape, into)?;
    let (mode, [res_c, res_c_off, res_n_off]) = residual_layout(groups[0], residual_mode(&s), &out, (c_out, c_off), s.passes)?;
    let v = Variant::of(kernel_for(rec, c, &shape, epi)?);
    let wt_stride = c.c2.next_multiple_of(8);
    let convs: Vec<&Conv2d> = groups.iter().map(|g| g.conv).collect();
    let ((weight, bias), w_group) = match v.kernel {
        Kernel::Conv2d => (rec.weights.conv(rec.ctx, &convs, rec.options.precision)?, c.weight.len()),
        _ => (rec.weights.conv_transposed(rec.ctx, &convs, wt_stride, rec.options.precision)?, c.c1 * c.k * c.k * wt_stride / 4),
    };
    let (tiles_n, tiles_m) = (v.pixel_tiles(s.oh, s.ow), c.c2.div_ceil(v.tile_m));
    let total = tiles_n * tiles_m * s.n * G;
    let plane = s.h * s.w;
    let origin = |g: usize| groups.get(g).map_or(0, |x| x.xs.origin(plane)) as u32;
    let u = |x: usize| x as u32;
    let params = ConvParams {
        geometry: Geometry {
            c1: u(c.c1),
            h: u(s.h),
            w: u(s.w),
            c2: u(c.c2),
            oh: u(s.oh),
            ow: u(s.ow),
            k: u(c.k),
            s: u(c.s),
            p: u(c.p),
            n_in: u(s.n),
            passes: u(s.passes),
            groups: u(G),
        },
        grid: Grid { tiles_n: u(tiles_n), tiles_m: u(tiles_m), total: u(total), wt_stride: u(wt_stride) },
        epilogue: epilogue_params(&groups, mode),
        layout: Layout {
            in_origin: [origin(0), origin(1)],
            c_in: u(xs.channels_in_buffer().0),
            c_out: u(c_out),
            c_off: u(c_off),
            w_group: u(w_group),
            res_c: u(res_c),
            res_c_off: u(res_c_off),
            res_n_off: u(res_n_off),
            pad: 0,
        },
    };
    let res = match epi.residual {
        Some(r) if mode != ResidualMode::InPlace => r.bind(),
        _ => rec.dummy_bind(),
    };
    let binds = [rec.frame_bind(), xs.bind(), Bind::Fixed(weight), Bind::Fixed(bias), res, out.bind()];
    let label = convs.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(" + ");
    let place = Place { sliceable: into.is_none() && G == 1, input_dense: xs.view.is_none(), plane };
    push_step(rec, v, label, params, &binds, total, place)?;
    rec.describe_last(2 * (G * s.n) as u64 * c.macs(s.oh, s.ow), Some(shape.key()));
    let view = |g: usize| GpuTensor { id: out.id, shape: group_shape.clone(), view: Some(ChannelView { c_total: c_out, c_off, n_off: g * s.passes }) };
    Ok(std::array::from_fn(|g| if G == 1 && into.is_none() { out.clone() } else { view(g) }))
}

/// Whether a dispatch's output may later go into a Concat's slice (a single convolution into a
/// new tensor) and its input come from one (a dense input), and its input planes' size.
struct Place {
    sliceable: bool,
    input_dense: bool,
    plane: usize,
}

/// Record the dispatch; a sliceable one with its parameters re-encoded for where its output
/// (and input) end up.
fn push_step(rec: &mut Recorder, v: Variant, label: String, params: ConvParams, binds: &[Bind], total: usize, place: Place) -> Result<()> {
    let wgs = v.groups(total) as u32;
    if !place.sliceable {
        return rec.step(v.kernel, label, &params, binds, wgs);
    }
    let bytes = bytemuck::bytes_of(&params).to_vec();
    let plane = place.plane;
    let encode = Box::new(move |o: Option<OutSlice>, i: Option<ChannelView>| {
        let mut q = params;
        if let Some(o) = o {
            (q.layout.c_out, q.layout.c_off) = (o.c_total, o.c_off);
        }
        if let Some(v) = i {
            (q.layout.c_in, q.layout.in_origin[0]) = (v.c_total as u32, ((v.n_off * v.c_total + v.c_off) * plane) as u32);
        }
        bytemuck::bytes_of(&q).to_vec()
    });
    let in_binding = place.input_dense.then_some(IN_BINDING);
    rec.step_sliceable(v.kernel, label, bytes, binds, wgs, Sliceable { out_binding: OUT_BINDING, in_binding, encode })
}
