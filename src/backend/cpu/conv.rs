//! The reference convolution: direct loops, one output channel at a time, with the epilogue of
//! [`Epilogue`] (dropout mask and scale, folded bias, SiLU, residual).

use crate::backend::{shapes, Conv2d, Dropout, Epilogue};
use crate::error::Result;
use crate::rng;
use crate::tensor::Tensor;

/// `SiLU(x) = x * sigmoid(x)`.
pub fn silu(x: f32) -> f32 {
    x / (1.0 + (-x).exp())
}

/// Geometry of one convolution call.
#[derive(Clone, Copy)]
struct Geom {
    h: usize,
    w: usize,
    oh: usize,
    ow: usize,
}

/// `conv(xs)` with the epilogue; the output batch is the dropout's pass count, else the input's.
pub fn conv2d(xs: &Tensor, cb: &Conv2d, epi: &Epilogue<'_, Tensor>, threads: usize) -> Result<Tensor> {
    let s = shapes::conv(cb, xs.shape(), epi.dropout, epi.residual.map(Tensor::shape))?;
    let (n, c1, h, w, oh, ow, passes) = (s.n, cb.c1, s.h, s.w, s.oh, s.ow, s.passes);
    let g = Geom { h, w, oh, ow };
    let per_out = cb.c2 * oh * ow;
    let mut out = vec![0.0f32; passes * per_out];
    for i in 0..n {
        let x = &xs.data()[i * c1 * h * w..(i + 1) * c1 * h * w];
        accumulate(x, cb, g, &mut out[i * per_out..(i + 1) * per_out], threads);
    }
    // A shared (batch-1) input: every pass starts from the same accumulation.
    for p in n..passes {
        out.copy_within(0..per_out, p * per_out);
    }
    for p in 0..passes {
        epilogue(&mut out[p * per_out..(p + 1) * per_out], cb, epi, p, oh * ow);
    }
    Tensor::new(shapes::conv_out(cb, &s), out)
}

/// Apply dropout, bias, activation and residual to one pass's output `ys` (c2, oh, ow).
fn epilogue(ys: &mut [f32], cb: &Conv2d, epi: &Epilogue<'_, Tensor>, pass: usize, plane: usize) {
    let mask = epi.dropout.map(|d| pass_mask(d, pass));
    let residual = epi.residual.map(|r| {
        let per = ys.len();
        let rp = if r.shape()[0] == 1 { 0 } else { pass };
        &r.data()[rp * per..(rp + 1) * per]
    });
    for (e, y) in ys.iter_mut().enumerate() {
        let mut v = *y;
        if let Some((key, thr, scale)) = mask {
            v = if rng::keep(key, e as u32, thr) { v * scale } else { 0.0 };
        }
        v += cb.bias[e / plane];
        if cb.act {
            v = silu(v);
        }
        if let Some(r) = residual {
            v += r[e];
        }
        *y = v;
    }
}

/// One pass's dropout stream: (key, keep threshold, scale).
///
/// Not inlined: inlined, the optimiser computed the threshold's `round` speculatively on the
/// unset payload of a `None` dropout (harmless, but memory checkers rightly flag a branch on
/// uninitialised memory, and the C ABI's test runs the library under valgrind).
#[inline(never)]
fn pass_mask(d: Dropout, pass: usize) -> (u32, u32, f32) {
    (d.key(pass), d.threshold(), d.scale())
}

/// The bias-free convolution of one input `xs` (c1, h, w) into `out` (c2, oh, ow), output channels
/// split over `threads`.
fn accumulate(xs: &[f32], cb: &Conv2d, g: Geom, out: &mut [f32], threads: usize) {
    let plane = g.oh * g.ow;
    let per_thread = cb.c2.div_ceil(threads.max(1)).max(1);
    if threads <= 1 || cb.c2 * plane < 4096 {
        for (o, ys) in out.chunks_mut(plane).enumerate() {
            conv_channel(xs, cb, g, o, ys);
        }
        return;
    }
    std::thread::scope(|s| {
        for (t, chunk) in out.chunks_mut(per_thread * plane).enumerate() {
            s.spawn(move || {
                for (j, ys) in chunk.chunks_mut(plane).enumerate() {
                    conv_channel(xs, cb, g, t * per_thread + j, ys);
                }
            });
        }
    });
}

/// Output columns `ox` whose input column `ox * s + kx - p` lies inside `0..w`.
fn valid_cols(kx: usize, cb: &Conv2d, g: Geom) -> std::ops::Range<usize> {
    let (s, p) = (cb.s, cb.p);
    let lo = if kx >= p { 0 } else { (p - kx).div_ceil(s) };
    let hi = if g.w + p > kx { ((g.w + p - kx - 1) / s + 1).min(g.ow) } else { 0 };
    lo..hi.max(lo)
}

/// Output channel `o`: `ys[oy, ox] = sum_{ci, ky, kx} w[o, ci, ky, kx] * xs[ci, oy*s + ky - p, ox*s + kx - p]`.
fn conv_channel(xs: &[f32], cb: &Conv2d, g: Geom, o: usize, ys: &mut [f32]) {
    let (k, s, p) = (cb.k, cb.s, cb.p);
    for ci in 0..cb.c1 {
        let x_plane = &xs[ci * g.h * g.w..(ci + 1) * g.h * g.w];
        for ky in 0..k {
            for kx in 0..k {
                let wv = cb.weight[((o * cb.c1 + ci) * k + ky) * k + kx];
                let cols = valid_cols(kx, cb, g);
                for oy in 0..g.oh {
                    let iy = oy * s + ky;
                    if iy < p || iy - p >= g.h {
                        continue;
                    }
                    let row = &x_plane[(iy - p) * g.w..(iy - p + 1) * g.w];
                    let orow = &mut ys[oy * g.ow..(oy + 1) * g.ow];
                    for ox in cols.clone() {
                        orow[ox] += wv * row[ox * s + kx - p];
                    }
                }
            }
        }
    }
}
