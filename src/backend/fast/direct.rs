//! The convolution kernel: an indirect GEMM over channels-last input. A block of [`MR`] output
//! pixels by [`NR`] output channels is accumulated in registers; for each kernel tap the block's
//! `MR` input pixels are found (a pointer each, a row of zeros outside the image) and their `c1`
//! channels are multiplied by the tap's packed weights, so no patch matrix is ever written. 1x1
//! convolutions are the same kernel with one tap: a plain GEMM on the input's rows.
//!
//! The kernel is plain Rust over fixed-size arrays, which the compiler keeps in vector registers,
//! compiled for each instruction set of [`super::isa`].

use super::isa::Isa;
use super::masks::{self, MaskTable};
use super::math::silu;
use crate::backend::Conv2d;

/// Output pixels of a register block.
pub const MR: usize = 6;
/// Output channels of a register block (two AVX vectors).
pub const NR: usize = 16;
/// The most output pixels of one call of [`tile`].
pub const TILE_MAX: usize = 192;

/// A convolution's weights in blocks of [`NR`] output channels: value `j` of row
/// `(block * taps + tap) * c1 + ci` is the weight of output channel `block * NR + j`, input channel
/// `ci`, tap `tap` (`ky * k + kx`); channels past `c2` are zero.
pub struct Packed {
    w: Vec<f32>,
    blocks: usize,
}

impl Packed {
    /// Pack `c`'s weights `(c2, c1, k, k)`.
    pub fn of(c: &Conv2d) -> Self {
        let (c1, c2, taps) = (c.c1, c.c2, c.k * c.k);
        let blocks = c2.div_ceil(NR);
        let mut w = vec![0.0f32; blocks * taps * c1 * NR];
        for co in 0..c2 {
            let (b, j) = (co / NR, co % NR);
            for ci in 0..c1 {
                for t in 0..taps {
                    w[((b * taps + t) * c1 + ci) * NR + j] = c.weight[(co * c1 + ci) * taps + t];
                }
            }
        }
        Packed { w, blocks }
    }
}

/// Where a convolution reads: the input buffer (rows of `c_total` values per pixel, this tensor's
/// channels from `c_off`) and the geometry.
pub struct Window<'a> {
    /// The input buffer.
    pub xs: &'a [f32],
    /// Values per pixel of the buffer.
    pub c_total: usize,
    /// This tensor's first channel in each pixel.
    pub c_off: usize,
    /// Input channels read.
    pub c1: usize,
    /// Input height and width.
    pub h: usize,
    pub w: usize,
    /// Output height and width.
    pub oh: usize,
    pub ow: usize,
    /// Kernel size, stride and padding.
    pub k: usize,
    pub s: usize,
    pub p: usize,
    /// `k * c1` zeros, read for taps outside the image.
    pub zeros: &'a [f32],
}

/// Where output pixel `o`'s patch starts: its batch item's first pixel in `xs`, and the input
/// row and column of its top-left tap (negative in the padding).
#[derive(Clone, Copy)]
struct Origin {
    base: usize,
    y: isize,
    x: isize,
    /// The pixel's batch item (its MC pass where the input has one per pass) and its index in
    /// the output plane.
    item: usize,
    q: usize,
}

impl Window<'_> {
    #[inline(always)]
    fn origin(&self, o: usize) -> Origin {
        let oplane = self.oh * self.ow;
        let (b, q) = (o / oplane, o % oplane);
        let (oy, ox) = (q / self.ow, q % self.ow);
        Origin { base: b * self.h * self.w, y: (oy * self.s) as isize - self.p as isize, x: (ox * self.s) as isize - self.p as isize, item: b, q }
    }

    /// `len` input values from the pixel at `origin` under tap `(ky, kx)` on: zeros in the
    /// padding (a run of taps is either inside the image or in a padding row).
    #[inline(always)]
    fn source(&self, at: Origin, ky: usize, kx: usize, len: usize) -> &[f32] {
        let (y, x) = (at.y + ky as isize, at.x + kx as isize);
        if y < 0 || x < 0 || y >= self.h as isize || x >= self.w as isize {
            return &self.zeros[..len];
        }
        let start = (at.base + y as usize * self.w + x as usize) * self.c_total + self.c_off;
        &self.xs[start..start + len]
    }
}

/// Output pixels `first..first + m` (`m = ys.len() / c2`, at most [`TILE_MAX`]) of the
/// convolution, into `ys` (rows of `c2`): with `post`, its epilogue applied in registers, else
/// the bare products.
#[inline(always)]
pub fn tile<F: Isa>(win: &Window<'_>, packed: &Packed, post: Option<&Post<'_>>, c2: usize, first: usize, ys: &mut [f32]) {
    let m = ys.len() / c2;
    let taps = win.k * win.k;
    let block_len = taps * win.c1 * NR;
    let mut origins = [Origin { base: 0, y: 0, x: 0, item: 0, q: 0 }; TILE_MAX];
    for (i, at) in origins.iter_mut().take(m).enumerate() {
        *at = win.origin(first + i);
    }
    for b in 0..packed.blocks {
        let wb = &packed.w[b * block_len..(b + 1) * block_len];
        let (j0, nj) = (b * NR, NR.min(c2 - b * NR));
        let mut bias = [0.0f32; NR];
        if let Some(post) = post {
            bias[..nj].copy_from_slice(&post.bias[j0..j0 + nj]);
        }
        // Without dropout the bias is the accumulators' start; with it, it comes after the mask.
        let init = if post.is_some_and(|p| p.dropout.is_none()) { bias } else { [0.0; NR] };
        let mut i0 = 0;
        while i0 < m {
            let mr = MR.min(m - i0);
            let at: [Origin; MR] = std::array::from_fn(|i| origins[i0 + i.min(mr - 1)]);
            let mut acc = [init; MR];
            block::<F>(win, wb, &at, &mut acc);
            if let Some(post) = post {
                post.apply::<F>(&mut acc, &at, &bias, b);
            }
            for (i, row) in acc.iter().take(mr).enumerate() {
                let out = &mut ys[(i0 + i) * c2 + j0..(i0 + i) * c2 + j0 + nj];
                // A whole block is a copy of known length (vector stores, no library call).
                match <&mut [f32; NR]>::try_from(&mut *out) {
                    Ok(whole) => *whole = *row,
                    Err(_) => out.copy_from_slice(&row[..nj]),
                }
            }
            i0 += mr;
        }
    }
}

/// The epilogue a tile applies to its register blocks: MC dropout (the mask bits of a
/// [`MaskTable`] and the scale), bias, SiLU. A residual is added after the store.
pub struct Post<'a> {
    /// The convolution's bias.
    pub bias: &'a [f32],
    /// Whether SiLU follows.
    pub act: bool,
    /// The dropout's masks where there is one, each output pixel's pass its batch item.
    pub dropout: Option<&'a MaskTable>,
}

impl Post<'_> {
    /// The epilogue of one block: output channels `b * NR..(b + 1) * NR` (`bias`: theirs, added
    /// here only after a dropout) of the pixels at `at`; whole fixed-size arrays, so straight-line
    /// vector code.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // j is the bit of the mask word as well as the column
    fn apply<F: Isa>(&self, acc: &mut [[f32; NR]; MR], at: &[Origin; MR], bias: &[f32; NR], b: usize) {
        if let Some(m) = self.dropout {
            for (row, o) in acc.iter_mut().zip(at) {
                let word = m.word(o.item, o.q, b);
                for j in 0..NR {
                    row[j] = masks::keep(word, j, row[j] * m.scale) + bias[j];
                }
            }
        }
        if self.act {
            for row in acc.iter_mut() {
                for j in 0..NR {
                    row[j] = silu::<F>(row[j]);
                }
            }
        }
    }
}

/// Add to `acc` the products of the output pixels at `at` for one block of output channels, `wb`
/// its packed weights. Where the input's channels are its whole rows, a kernel row's taps are one
/// contiguous run of `k * c1` values for every pixel whose row of taps lies inside the image.
#[inline(always)]
fn block<F: Isa>(win: &Window<'_>, wb: &[f32], at: &[Origin; MR], acc: &mut [[f32; NR]; MR]) {
    let (c1, k) = (win.c1, win.k);
    let mut src: [&[f32]; MR] = [win.zeros; MR];
    let runs = win.c_total == c1 && at.iter().all(|o| o.x >= 0 && o.x as usize + k <= win.w);
    for ky in 0..k {
        if runs {
            for (s, o) in src.iter_mut().zip(at) {
                *s = win.source(*o, ky, 0, k * c1);
            }
            accumulate::<F>(acc, &src, &wb[ky * k * c1 * NR..(ky + 1) * k * c1 * NR], k * c1);
            continue;
        }
        for kx in 0..k {
            for (s, o) in src.iter_mut().zip(at) {
                *s = win.source(*o, ky, kx, c1);
            }
            let t = ky * k + kx;
            accumulate::<F>(acc, &src, &wb[t * c1 * NR..(t + 1) * c1 * NR], c1);
        }
    }
}

/// `acc[i][j] += sum_p src[i][p] * w[p * NR + j]` for `p < len`.
#[inline(always)]
fn accumulate<F: Isa>(acc: &mut [[f32; NR]; MR], src: &[&[f32]; MR], w: &[f32], len: usize) {
    // A local copy of the accumulators stays in registers through the loop.
    let mut sum = *acc;
    let src: [&[f32]; MR] = std::array::from_fn(|i| &src[i][..len]);
    for (p, wv) in w[..len * NR].chunks_exact(NR).enumerate() {
        for i in 0..MR {
            // SAFETY: p < len (w[..len * NR] has len chunks) and src[i] holds len values.
            let a = unsafe { *src[i].get_unchecked(p) };
            for j in 0..NR {
                sum[i][j] = F::mul_add(a, wv[j], sum[i][j]);
            }
        }
    }
    *acc = sum;
}
