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
use crate::gpu::timing::time_steps;
use crate::gpu::tune::{ConvShape as TuneShape, Pick, TuneMode};
use crate::gpu::recorder::{Bind, ChannelView, GpuTensor, OutSlice, Recorder, Sliceable};
use crate::rng;

/// Output tile of one workgroup of `conv2d.wgsl`: 64 output channels by 64 output pixels.
pub const TILE: usize = 64;

/// The kernel, output tile (channels, pixels) and weight layout of one convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Variant {
    pub kernel: Kernel,
    pub tile_m: usize,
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

/// Mirrors `Params` of conv_epilogue.wgsl (shared by every variant).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ConvParams {
    pub c1: u32,
    pub h: u32,
    pub w: u32,
    pub c2: u32,
    pub oh: u32,
    pub ow: u32,
    pub k: u32,
    pub s: u32,
    pub p: u32,
    pub n_in: u32,
    pub passes: u32,
    pub act: u32,
    pub residual: u32,
    pub dropout: u32,
    pub branch_conv: u32,
    pub threshold: u32,
    pub scale: f32,
    pub tiles_n: u32,
    pub tiles_m: u32,
    pub total: u32,
    /// Channels of the tensor written and the first channel of this convolution's slice of it.
    pub c_out: u32,
    pub c_off: u32,
    /// Row length of the transposed weights (register variants): c2 rounded up to 8.
    pub wt_stride: u32,
    /// Channels of the input's buffer (its batch stride in channels).
    pub c_in: u32,
    /// Stacked convolutions: the output channel where the second one's dropout stream starts
    /// (`u32::MAX`: none) and that stream's branch and convolution.
    pub split: u32,
    pub branch_conv2: u32,
    /// Channels of the residual's buffer and the first one read.
    pub res_c: u32,
    pub res_c_off: u32,
    /// Grouped convolutions (two branches in one dispatch): where each group's input starts (an
    /// element of the input buffer), the weights of one group (in the weight binding's elements),
    /// group 1's dropout streams.
    pub in_origin0: u32,
    pub in_origin1: u32,
    pub w_group: u32,
    pub branch_conv_g1: u32,
    pub branch_conv2_g1: u32,
    pub groups: u32,
    /// The residual's first batch item in its buffer.
    pub res_n_off: u32,
    pub pad: u32,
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
        residual: match s.residual_shared {
            None => 0,
            Some(true) => 1,
            Some(false) => 2,
        },
        precision,
        groups: 1,
    }
}

/// The kernel the recorder's [`ConvChoice`] gives `c` at `shape`.
fn kernel_for(rec: &Recorder, c: &Conv2d, shape: &TuneShape, epi: &Epilogue<'_, GpuTensor>) -> Result<Kernel> {
    let npix = shape.npix();
    match rec.conv {
        ConvChoice::Family(f) => Ok(Variant::pick(f, c, npix).kernel),
        ConvChoice::Kernel(k) if Variant::candidates(c, npix).contains(&k) => Ok(k),
        ConvChoice::Kernel(k) => Err(UtmError::Input(format!("{}: kernel {} does not compute a {}x{} stride-{} convolution", c.name, k.name(), c.k, c.k, c.s))),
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
    let (kernel, _) = best.ok_or_else(|| UtmError::Gpu(format!("{}: no kernel computes this convolution", c.name)))?;
    Ok(Pick { kernel: kernel.name().to_string(), micros })
}

/// `c` alone (or as `shape.groups` groups of itself) on a zeroed input of `shape`, with the same
/// epilogue, as finished steps: the dispatch the plan will run.
fn one_conv(ctx: &GpuContext, c: &Conv2d, shape: &TuneShape, epi: &Epilogue<'_, GpuTensor>, kernel: Kernel) -> Result<Steps> {
    let mut rec = Recorder::new(ctx)?;
    rec.conv = ConvChoice::Kernel(kernel);
    rec.precision = shape.precision;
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
        let pair = record_pair(&mut rec, (&x0, c, &e0), (&x1, c, &e1), None)?;
        pair.ok_or_else(|| UtmError::Gpu(format!("{}: the tuner's grouped trial could not be grouped", c.name)))?[0].clone()
    } else {
        record(&mut rec, &x, c, &Epilogue { dropout: epi.dropout, residual: residual.as_ref() })?
    };
    Steps::from_recorder(rec, &[y.id])
}

/// The bindings of a conv step that hold its input and receive its output (frame, xs, weight,
/// bias, residual, out).
const IN_BINDING: usize = 1;
const OUT_BINDING: usize = 5;

/// Record `c` on `xs` with its epilogue; the output may later be redirected into a Concat's slice.
pub fn record(rec: &mut Recorder, xs: &GpuTensor, c: &Conv2d, epi: &Epilogue<'_, GpuTensor>) -> Result<GpuTensor> {
    let [y] = record_groups(rec, [(xs, c, epi)], None)?;
    Ok(y)
}

/// Record `c` writing channels `c_off..c_off + c.c2` of `dst` (which already exists); the result is
/// a view of `dst`. A residual that is that same region of `dst` is added in place.
pub fn record_into(rec: &mut Recorder, xs: &GpuTensor, c: &Conv2d, epi: &Epilogue<'_, GpuTensor>, dst: &GpuTensor, c_off: usize) -> Result<GpuTensor> {
    let [y] = record_groups(rec, [(xs, c, epi)], Some((dst, c_off)))?;
    Ok(y)
}

/// One convolution of a grouped dispatch: input, convolution, epilogue.
pub type Group<'g, 'e> = (&'g GpuTensor, &'g Conv2d, &'g Epilogue<'e, GpuTensor>);

/// Whether two convolutions can run as one grouped dispatch: one geometry and activation, inputs
/// of one shape in one buffer, epilogues of one kind (dropout of one seed, rate and pass count;
/// residuals of one shape, the second group's right after the first's in one buffer).
pub fn pairable(a: Group<'_, '_>, b: Group<'_, '_>) -> bool {
    let geometry = |c: &Conv2d| (c.c1, c.c2, c.k, c.s, c.p, c.act);
    let drop = |e: &Epilogue<'_, GpuTensor>| e.dropout.map(|d| (d.seed, d.p.to_bits(), d.passes, d.then.map(|t| t.0)));
    let residual_ok = match (a.2.residual, b.2.residual) {
        (None, None) => true,
        (Some(r0), Some(r1)) => {
            r0.id == r1.id && r0.shape == r1.shape && r0.channels_in_buffer() == r1.channels_in_buffer() && r1.batch_offset() == r0.batch_offset() + r0.shape[0]
        }
        _ => false,
    };
    geometry(a.1) == geometry(b.1)
        && a.0.id == b.0.id
        && a.0.shape == b.0.shape
        && a.0.channels_in_buffer().0 == b.0.channels_in_buffer().0
        && drop(a.2) == drop(b.2)
        && residual_ok
}

/// Two convolutions as one grouped dispatch when [`pairable`] (the two UTM branches' layers), else
/// `None`. The outputs are the two halves (by batch) of one tensor, or of `into`'s slice.
pub fn record_pair(rec: &mut Recorder, a: Group<'_, '_>, b: Group<'_, '_>, into: Option<(&GpuTensor, usize)>) -> Result<Option<[GpuTensor; 2]>> {
    if !pairable(a, b) {
        return Ok(None);
    }
    record_groups(rec, [a, b], into).map(Some)
}

fn record_groups<const G: usize>(rec: &mut Recorder, groups: [Group<'_, '_>; G], into: Option<(&GpuTensor, usize)>) -> Result<[GpuTensor; G]> {
    let (xs, c, epi) = groups[0];
    let s = shapes::conv(c, &xs.shape, epi.dropout, epi.residual.map(|r| r.shape.as_slice()))?;
    let (n, c1, h, w, oh, ow, passes) = (s.n, c.c1, s.h, s.w, s.oh, s.ow, s.passes);
    let shape = TuneShape { groups: G, ..tune_shape(c, &s, epi, rec.precision) };
    let group_shape = shapes::conv_out(c, &s);
    let mut out_shape = group_shape.clone();
    out_shape[0] = G * passes;
    let (out, c_out, c_off) = match into {
        None => (rec.tensor(out_shape.clone())?, c.c2, 0),
        Some((dst, off)) => {
            let (dn, dc, dh, dw) = dst.dims4()?;
            if dst.view.is_some() || dn != G * passes || (dh, dw) != (oh, ow) || off + c.c2 > dc {
                return Err(UtmError::Input(format!("{}: output {out_shape:?} does not fit channels {off}.. of {:?}", c.name, dst.shape)));
            }
            (dst.clone(), dc, off)
        }
    };
    let (mut residual, res_c, res_c_off, res_n_off) = match epi.residual {
        None => (0, 0, 0, 0),
        Some(r) => {
            let (rc, roff) = r.channels_in_buffer();
            (shape.residual, rc, roff, r.batch_offset())
        }
    };
    let in_place = epi.residual.is_some_and(|r| r.id == out.id);
    if in_place {
        // The output's own region: read before it is written, by the same invocation.
        if (res_c, res_c_off, res_n_off, epi.residual.map(|r| r.shape[0])) != (c_out, c_off, 0, Some(passes)) {
            return Err(UtmError::Input(format!("{}: the residual overlaps the output without being its region", c.name)));
        }
        residual = 3;
    }
    let v = Variant::of(kernel_for(rec, c, &shape, epi)?);
    let wt_stride = c.c2.next_multiple_of(8);
    let convs: Vec<&Conv2d> = groups.iter().map(|g| g.1).collect();
    let ((weight, bias), w_group) = match v.kernel {
        Kernel::Conv2d => (rec.weights.conv(rec.ctx, &convs, rec.precision)?, c.weight.len()),
        _ => (rec.weights.conv_transposed(rec.ctx, &convs, wt_stride, rec.precision)?, c1 * c.k * c.k * wt_stride / 4),
    };
    let (tiles_n, tiles_m) = (v.pixel_tiles(oh, ow), c.c2.div_ceil(v.tile_m));
    let total = tiles_n * tiles_m * n * G;
    let drops: Vec<Option<crate::backend::Dropout>> = groups.iter().map(|g| g.2.dropout).collect();
    let d = drops[0];
    let branch_conv = |d: Option<crate::backend::Dropout>, conv: Option<u32>| d.map_or(0, |d| (d.branch << 16) | (conv.unwrap_or(d.conv) & 0xffff));
    let second = |d: Option<crate::backend::Dropout>| branch_conv(d, d.and_then(|d| d.then.map(|t| t.1)));
    let plane = h * w;
    let origin = |g: usize| groups.get(g).map_or(0, |gr| gr.0.origin(plane)) as u32;
    let params = ConvParams {
        c1: c1 as u32,
        h: h as u32,
        w: w as u32,
        c2: c.c2 as u32,
        oh: oh as u32,
        ow: ow as u32,
        k: c.k as u32,
        s: c.s as u32,
        p: c.p as u32,
        n_in: n as u32,
        passes: passes as u32,
        act: u32::from(c.act),
        residual,
        dropout: u32::from(d.is_some()),
        branch_conv: branch_conv(d, None),
        threshold: d.map_or(0, |d| rng::threshold(d.p)),
        scale: d.map_or(1.0, |d| 1.0f32 / (1.0f32 - d.p)),
        tiles_n: tiles_n as u32,
        tiles_m: tiles_m as u32,
        total: total as u32,
        c_out: c_out as u32,
        c_off: c_off as u32,
        wt_stride: wt_stride as u32,
        c_in: xs.channels_in_buffer().0 as u32,
        split: d.and_then(|d| d.then).map_or(u32::MAX, |(at, _)| at as u32),
        branch_conv2: second(d),
        res_c: res_c as u32,
        res_c_off: res_c_off as u32,
        in_origin0: origin(0),
        in_origin1: origin(1),
        w_group: w_group as u32,
        branch_conv_g1: drops.get(1).map_or(0, |d| branch_conv(*d, None)),
        branch_conv2_g1: drops.get(1).map_or(0, |d| second(*d)),
        groups: G as u32,
        res_n_off: res_n_off as u32,
        pad: 0,
    };
    let res = match epi.residual {
        Some(r) if !in_place => r.bind(),
        _ => rec.dummy_bind(),
    };
    let binds = [rec.frame_bind(), xs.bind(), Bind::Fixed(weight), Bind::Fixed(bias), res, out.bind()];
    let wgs = v.groups(total) as u32;
    let label = convs.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(" + ");
    if into.is_some() || G > 1 {
        rec.step(v.kernel, label, &params, &binds, wgs)?;
    } else {
        let bytes = bytemuck::bytes_of(&params).to_vec();
        // Re-encoded when the output goes into a Concat's slice or the input comes from one (a
        // dense input only: a view's origin is already in the parameters).
        let input_dense = xs.view.is_none();
        let encode = Box::new(move |o: Option<OutSlice>, i: Option<ChannelView>| {
            let mut q = params;
            if let Some(o) = o {
                (q.c_out, q.c_off) = (o.c_total, o.c_off);
            }
            if let Some(v) = i {
                (q.c_in, q.in_origin0) = (v.c_total as u32, ((v.n_off * v.c_total + v.c_off) * plane) as u32);
            }
            bytemuck::bytes_of(&q).to_vec()
        });
        let in_binding = input_dense.then_some(IN_BINDING);
        rec.step_sliceable(v.kernel, label, bytes, &binds, wgs, Sliceable { out_binding: OUT_BINDING, in_binding, encode })?;
    }
    rec.describe_last(2 * (G * n) as u64 * c.macs(oh, ow), Some(shape.key()));
    let view = |g: usize| GpuTensor { id: out.id, shape: group_shape.clone(), view: Some(ChannelView { c_total: c_out, c_off, n_off: g * passes }) };
    Ok(std::array::from_fn(|g| if G == 1 && into.is_none() { out.clone() } else { view(g) }))
}
