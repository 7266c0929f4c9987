//! The fast backend's other ops over channels-last tensors, each a loop over pixels whose inner
//! loop runs over the contiguous channels: Concat (batch-1 inputs broadcast), max pool (separable,
//! padding never wins), nearest upsampling, the MC mean and unbiased variance, the elementwise
//! ops, the softmaxes and the Detect decode.

use rayon::prelude::*;

use super::isa::Baseline;
use super::math;
use super::tensor::{FastTensor, Pool};
use crate::backend::{shapes, DecodeSpec, SoftmaxAxis};
use crate::error::Result;

fn dims(shape: &[usize]) -> [usize; 4] {
    [shape[0], shape[1], shape[2], shape[3]]
}

/// Pixels per task of the elementwise ops: enough work to be worth a thread's wake-up.
const PIXELS: usize = 2048;

/// `f(first pixel, rows)` over `ys` (rows of `c` values, one per pixel) in tasks on `threads`.
fn par_pixels(threads: &rayon::ThreadPool, ys: &mut [f32], c: usize, f: impl Fn(usize, &mut [f32]) + Sync) {
    if c == 0 {
        return;
    }
    threads.install(|| ys.par_chunks_mut(PIXELS * c).enumerate().for_each(|(t, rows)| f(t * PIXELS, rows)));
}

/// Concatenation along channels; batch-1 inputs broadcast to the largest batch.
pub fn concat(threads: &rayon::ThreadPool, pool: &Pool, xs: &[&FastTensor]) -> Result<FastTensor> {
    let shape = dims(&shapes::concat(&xs.iter().map(|x| &x.shape[..]).collect::<Vec<_>>())?);
    let [_, c, h, w] = shape;
    let plane = h * w;
    let mut out = FastTensor::new(pool, shape);
    par_pixels(threads, out.raw_mut()?, c, |first, rows| {
        for (i, row) in rows.chunks_exact_mut(c).enumerate() {
            let (b, p) = ((first + i) / plane, (first + i) % plane);
            let mut at = 0;
            for x in xs {
                let src = if x.shape[0] == 1 { 0 } else { b };
                let part = x.pixel(src * plane + p);
                row[at..at + part.len()].copy_from_slice(part);
                at += part.len();
            }
        }
    });
    Ok(out)
}

/// `f` of every element, as a dense tensor.
pub fn map(threads: &rayon::ThreadPool, pool: &Pool, xs: &FastTensor, f: impl Fn(f32) -> f32 + Sync) -> Result<FastTensor> {
    let mut out = FastTensor::new(pool, xs.shape);
    let c = xs.shape[1];
    par_pixels(threads, out.raw_mut()?, c, |first, rows| {
        for (i, row) in rows.chunks_exact_mut(c).enumerate() {
            for (y, x) in row.iter_mut().zip(xs.pixel(first + i)) {
                *y = f(*x);
            }
        }
    });
    Ok(out)
}

/// `f` of every pair of elements of two tensors of one shape.
pub fn zip(threads: &rayon::ThreadPool, pool: &Pool, a: &FastTensor, b: &FastTensor, f: impl Fn(f32, f32) -> f32 + Sync) -> Result<FastTensor> {
    let shape = dims(&shapes::binary(&a.shape, &b.shape)?);
    let mut out = FastTensor::new(pool, shape);
    let c = shape[1];
    par_pixels(threads, out.raw_mut()?, c, |first, rows| {
        for (i, row) in rows.chunks_exact_mut(c).enumerate() {
            for ((y, x), z) in row.iter_mut().zip(a.pixel(first + i)).zip(b.pixel(first + i)) {
                *y = f(*x, *z);
            }
        }
    });
    Ok(out)
}

/// The sigmoid of every element.
pub fn sigmoid(threads: &rayon::ThreadPool, pool: &Pool, xs: &FastTensor) -> Result<FastTensor> {
    map(threads, pool, xs, math::sigmoid::<Baseline>)
}

/// Max pool with kernel `k` (odd), stride 1, padding `k / 2` that never wins: rows, then columns.
pub fn max_pool(pool: &Pool, xs: &FastTensor, k: usize) -> Result<FastTensor> {
    let shape = dims(&shapes::max_pool(&xs.shape, k)?);
    let [n, c, h, w] = shape;
    let r = k / 2;
    let mut rows = FastTensor::new(pool, shape);
    {
        let t = rows.raw_mut()?;
        for b in 0..n {
            for y in 0..h {
                for x in 0..w {
                    let dst = &mut t[((b * h + y) * w + x) * c..((b * h + y) * w + x + 1) * c];
                    dst.copy_from_slice(xs.pixel((b * h + y) * w + x));
                    for xx in x.saturating_sub(r)..(x + r + 1).min(w) {
                        for (d, v) in dst.iter_mut().zip(xs.pixel((b * h + y) * w + xx)) {
                            *d = d.max(*v);
                        }
                    }
                }
            }
        }
    }
    let mut out = FastTensor::new(pool, shape);
    let ys = out.raw_mut()?;
    let t = rows.raw();
    for b in 0..n {
        for y in 0..h {
            for x in 0..w {
                let at = ((b * h + y) * w + x) * c;
                ys[at..at + c].copy_from_slice(&t[at..at + c]);
                for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                    let src = ((b * h + yy) * w + x) * c;
                    for (d, v) in ys[at..at + c].iter_mut().zip(&t[src..src + c]) {
                        *d = d.max(*v);
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Nearest-neighbour upsampling by 2.
pub fn upsample2(pool: &Pool, xs: &FastTensor) -> Result<FastTensor> {
    let shape = dims(&shapes::upsample2(&xs.shape)?);
    let [n, c, oh, ow] = shape;
    let (h, w) = (xs.shape[2], xs.shape[3]);
    let mut out = FastTensor::new(pool, shape);
    let ys = out.raw_mut()?;
    for b in 0..n {
        for y in 0..oh {
            for x in 0..ow {
                let at = ((b * oh + y) * ow + x) * c;
                ys[at..at + c].copy_from_slice(xs.pixel((b * h + y / 2) * w + x / 2));
            }
        }
    }
    Ok(out)
}

/// Mean and unbiased variance over the batch (the MC passes); a batch of 1 gives variance 0.
pub fn mean_var(pool: &Pool, xs: &FastTensor) -> Result<(FastTensor, FastTensor)> {
    let shape = dims(&shapes::mean_var(&xs.shape)?);
    let (n, c, plane) = (xs.shape[0], xs.shape[1], xs.plane());
    let (mut mean, mut var) = (FastTensor::new(pool, shape), FastTensor::new(pool, shape));
    let (m, v) = (mean.raw_mut()?, var.raw_mut()?);
    for p in 0..plane {
        let (mp, vp) = (&mut m[p * c..(p + 1) * c], &mut v[p * c..(p + 1) * c]);
        mp.fill(0.0);
        vp.fill(0.0);
        for b in 0..n {
            for (a, x) in mp.iter_mut().zip(xs.pixel(b * plane + p)) {
                *a += x;
            }
        }
        mp.iter_mut().for_each(|a| *a /= n as f32);
        if n > 1 {
            for b in 0..n {
                for ((s, x), mu) in vp.iter_mut().zip(xs.pixel(b * plane + p)).zip(mp.iter()) {
                    *s += (x - mu) * (x - mu);
                }
            }
            vp.iter_mut().for_each(|s| *s /= (n - 1) as f32);
        }
    }
    Ok((mean, var))
}

/// Softmax over the positions of each channel, or over the channels at each position.
pub fn softmax(pool: &Pool, xs: &FastTensor, axis: SoftmaxAxis) -> Result<FastTensor> {
    let shape = dims(&shapes::same4(&xs.shape)?);
    let [n, c, h, w] = shape;
    let plane = h * w;
    let mut out = FastTensor::new(pool, shape);
    let ys = out.raw_mut()?;
    match axis {
        SoftmaxAxis::Channel => {
            for p in 0..n * plane {
                let (row, x) = (&mut ys[p * c..(p + 1) * c], xs.pixel(p));
                let max = x.iter().fold(f32::NEG_INFINITY, |a, v| a.max(*v));
                for (y, v) in row.iter_mut().zip(x) {
                    *y = math::exp::<Baseline>(v - max);
                }
                let sum: f32 = row.iter().sum();
                row.iter_mut().for_each(|y| *y /= sum);
            }
        }
        SoftmaxAxis::Spatial => {
            let (mut max, mut sum) = (vec![f32::NEG_INFINITY; c], vec![0.0f32; c]);
            for b in 0..n {
                max.fill(f32::NEG_INFINITY);
                sum.fill(0.0);
                for p in b * plane..(b + 1) * plane {
                    for (m, v) in max.iter_mut().zip(xs.pixel(p)) {
                        *m = m.max(*v);
                    }
                }
                for p in b * plane..(b + 1) * plane {
                    let row = &mut ys[p * c..(p + 1) * c];
                    for ((y, v), m) in row.iter_mut().zip(xs.pixel(p)).zip(&max) {
                        *y = math::exp::<Baseline>(v - m);
                    }
                    for (s, y) in sum.iter_mut().zip(row.iter()) {
                        *s += y;
                    }
                }
                for p in b * plane..(b + 1) * plane {
                    for (y, s) in ys[p * c..(p + 1) * c].iter_mut().zip(&sum) {
                        *y /= s;
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The Detect decode (docs/model.md section 4): rows ordered level, anchor, y, x, each
/// `(cx, cy, w, h, objectness, classes...)` in input pixels, as a `(1, rows, no)` tensor.
pub fn decode(pool: &Pool, xs: &[&FastTensor], spec: &DecodeSpec) -> Result<FastTensor> {
    let host: Vec<Vec<usize>> = xs.iter().map(|x| x.shape.to_vec()).collect();
    let out_shape = shapes::decode(&host.iter().map(Vec::as_slice).collect::<Vec<_>>(), spec)?;
    let (rows, no, na) = (out_shape[1], spec.no(), spec.na);
    let mut out = FastTensor::rows(pool, rows, no);
    let ys = out.raw_mut()?;
    let mut r = 0;
    for (l, x) in xs.iter().enumerate() {
        let (ny, nx) = (x.shape[2], x.shape[3]);
        let stride = spec.strides[l];
        for a in 0..na {
            let (aw, ah) = (spec.anchors[(l * na + a) * 2] * stride, spec.anchors[(l * na + a) * 2 + 1] * stride);
            for gy in 0..ny {
                for gx in 0..nx {
                    let src = &x.pixel(gy * nx + gx)[a * no..(a + 1) * no];
                    let row = &mut ys[r * no..(r + 1) * no];
                    for (y, v) in row.iter_mut().zip(src) {
                        *y = math::sigmoid::<Baseline>(*v);
                    }
                    row[0] = (row[0] * 2.0 + (gx as f32 - 0.5)) * stride;
                    row[1] = (row[1] * 2.0 + (gy as f32 - 0.5)) * stride;
                    row[2] = (row[2] * 2.0).powi(2) * aw;
                    row[3] = (row[3] * 2.0).powi(2) * ah;
                    r += 1;
                }
            }
        }
    }
    Ok(out)
}
