//! Convolutions over channels-last tensors: tiles of output pixels run on the backend's threads,
//! each through the indirect-GEMM kernel of [`direct`] on weights packed once per convolution,
//! then through the epilogue while its rows are in cache: MC dropout mask and scale (the
//! reference's masks, from a [`MaskTable`]), folded bias, SiLU, residual.

use rayon::prelude::*;

use super::direct::{self, Packed, Window, MR, NR, TILE_MAX};
use super::isa::{self, Isa, Task};
use super::masks::MaskTable;
use super::math::silu;
use super::tensor::{FastTensor, Pool};
use crate::backend::{shapes, Conv2d, Epilogue};
use crate::error::{Result, UtmError};

/// `conv(xs)` with its epilogue, on `threads`; the output has the dropout's passes as batch and
/// `masks` are its masks (present exactly when `epi` has a dropout).
pub fn conv(
    threads: &rayon::ThreadPool, pool: &Pool, xs: &FastTensor, c: &Conv2d, packed: &Packed, epi: &Epilogue<'_, FastTensor>, masks: Option<&MaskTable>,
) -> Result<FastTensor> {
    let s = shapes::conv(c, &xs.shape, epi.dropout, epi.residual.map(|r| r.shape.as_slice()))?;
    if epi.dropout.is_some() != masks.is_some() {
        return Err(UtmError::Internal(format!("{}: a dropout needs its masks", c.name)));
    }
    let mut out = FastTensor::new(pool, [s.passes, c.c2, s.oh, s.ow]);
    let oplane = s.oh * s.ow;
    let rows = s.n * oplane;
    let zeros = vec![0.0f32; c.k * c.c1];
    let win =
        Window { xs: xs.raw(), c_total: xs.c_total, c_off: xs.c_off, c1: c.c1, h: s.h, w: s.w, oh: s.oh, ow: s.ow, k: c.k, s: c.s, p: c.p, zeros: &zeros };
    let tile = tile_rows(rows, threads.current_num_threads());
    {
        let ys = &mut out.raw_mut()?[..rows * c.c2];
        threads.install(|| {
            ys.par_chunks_mut(tile * c.c2).enumerate().for_each(|(t, chunk)| {
                isa::run(ConvTask { win: &win, packed, c, epi, masks, first: t * tile, ys: chunk, oplane, epilogue: s.n == s.passes });
            });
        });
    }
    if s.n != s.passes {
        shared_passes(threads, &mut out, c, epi, masks, oplane)?;
    }
    Ok(out)
}

/// One task of a convolution: output pixels `first..` (as many as `ys` has rows), then their
/// epilogue unless the passes share the products (then [`shared_passes`] applies it).
struct ConvTask<'a, 'e> {
    win: &'a Window<'a>,
    packed: &'a Packed,
    c: &'a Conv2d,
    epi: &'a Epilogue<'e, FastTensor>,
    /// The dropout's masks, if any.
    masks: Option<&'a MaskTable>,
    first: usize,
    ys: &'a mut [f32],
    oplane: usize,
    epilogue: bool,
}

impl Task for ConvTask<'_, '_> {
    type Out = ();

    #[inline(always)]
    fn run<I: Isa>(self) {
        // Where each output pixel has its own products (always, except a batch-1 input feeding
        // every pass), the epilogue but the residual runs in the kernel's registers.
        if !self.epilogue {
            return direct::tile::<I>(self.win, self.packed, None, self.c.c2, self.first, self.ys);
        }
        let post = direct::Post { bias: &self.c.bias, act: self.c.act, dropout: self.masks };
        direct::tile::<I>(self.win, self.packed, Some(&post), self.c.c2, self.first, self.ys);
        if let Some(r) = self.epi.residual {
            for (i, row) in self.ys.chunks_exact_mut(self.c.c2).enumerate() {
                let o = self.first + i;
                add_residual(row, r, o / self.oplane, o % self.oplane, self.oplane);
            }
        }
    }
}

/// The epilogue of output rows `first..` of a batch-1 input's passes, as one task.
struct SharedTask<'a, 'e> {
    c: &'a Conv2d,
    epi: &'a Epilogue<'e, FastTensor>,
    masks: Option<&'a MaskTable>,
    first: usize,
    ys: &'a mut [f32],
    oplane: usize,
}

impl Task for SharedTask<'_, '_> {
    type Out = ();

    #[inline(always)]
    fn run<I: Isa>(self) {
        epilogue_rows::<I>(self.ys, self.c, self.epi, self.masks, self.first, self.oplane);
    }
}

/// Output pixels per task: at most [`TILE_MAX`], a multiple of the kernel's [`MR`], and small enough
/// that every thread gets several tasks on the smallest layers.
fn tile_rows(rows: usize, threads: usize) -> usize {
    let per = rows.div_ceil(4 * threads.max(1)).div_ceil(MR) * MR;
    per.clamp(MR, TILE_MAX)
}

/// Add the residual's pixel `q` (of pass `pass`, or its only batch item) to `row`.
#[inline(always)]
fn add_residual(row: &mut [f32], r: &FastTensor, pass: usize, q: usize, oplane: usize) {
    let rp = if r.shape[0] == 1 { 0 } else { pass };
    for (v, x) in row.iter_mut().zip(r.pixel(rp * oplane + q)) {
        *v += x;
    }
}

/// The epilogue of output rows `first..` (as many as `ys` holds), each output pixel its own pass's;
#[inline(always)]
fn epilogue_rows<I: Isa>(ys: &mut [f32], c: &Conv2d, epi: &Epilogue<'_, FastTensor>, masks: Option<&MaskTable>, first: usize, oplane: usize) {
    for (i, row) in ys.chunks_exact_mut(c.c2).enumerate() {
        let o = first + i;
        epilogue_row::<I>(row, c, epi, masks, o / oplane, o % oplane, oplane);
    }
}

/// Dropout, bias, SiLU and residual of output pixel `q` of pass `pass` (`row`: its `c2` values).
#[inline(always)]
fn epilogue_row<I: Isa>(row: &mut [f32], c: &Conv2d, epi: &Epilogue<'_, FastTensor>, masks: Option<&MaskTable>, pass: usize, q: usize, oplane: usize) {
    if let Some(m) = masks {
        for (b, vs) in row.chunks_mut(NR).enumerate() {
            m.apply(pass, q, b, vs);
        }
    }
    for (v, b) in row.iter_mut().zip(&c.bias) {
        *v += b;
    }
    if c.act {
        for v in row.iter_mut() {
            *v = silu::<I>(*v);
        }
    }
    if let Some(r) = epi.residual {
        add_residual(row, r, pass, q, oplane);
    }
}

/// A batch-1 input feeding `passes` outputs: pass 0's rows hold the accumulation; every pass
/// takes its own epilogue of it (the later passes first, so pass 0 is read before it is changed).
fn shared_passes(
    threads: &rayon::ThreadPool, out: &mut FastTensor, c: &Conv2d, epi: &Epilogue<'_, FastTensor>, masks: Option<&MaskTable>, oplane: usize,
) -> Result<()> {
    let per = oplane * c.c2;
    let passes = out.shape[0];
    let data = out.raw_mut()?;
    let (acc, rest) = data.split_at_mut(per);
    threads.install(|| {
        rest[..(passes - 1) * per].par_chunks_mut(TILE_MAX * c.c2).enumerate().for_each(|(t, chunk)| {
            let first = per / c.c2 + t * TILE_MAX;
            let start = (first % oplane) * c.c2;
            copy_wrapping(acc, start, chunk);
            isa::run(SharedTask { c, epi, masks, first, ys: chunk, oplane });
        });
        acc.par_chunks_mut(TILE_MAX * c.c2).enumerate().for_each(|(t, chunk)| isa::run(SharedTask { c, epi, masks, first: t * TILE_MAX, ys: chunk, oplane }));
    });
    Ok(())
}

/// Fill `dst` with the accumulation from `start` on, wrapping at its end (a task's chunk may cross
/// from one pass into the next).
fn copy_wrapping(acc: &[f32], start: usize, dst: &mut [f32]) {
    let (mut filled, mut at) = (0, start);
    while filled < dst.len() {
        let take = (acc.len() - at).min(dst.len() - filled);
        dst[filled..filled + take].copy_from_slice(&acc[at..at + take]);
        filled += take;
        at = 0;
    }
}
