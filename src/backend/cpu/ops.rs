//! The reference versions of every non-convolution op: channel take, concat, max pool, upsample,
//! the MC mean / unbiased variance, sigmoid, softmax over positions or channels, elementwise ops and
//! the Detect decode.

use crate::backend::{shapes, DecodeSpec, SoftmaxAxis};
use crate::error::Result;
use crate::tensor::Tensor;

/// The logistic sigmoid `1 / (1 + e^-x)`.
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `f` of every element (a rank-4 tensor).
pub fn map(xs: &Tensor, f: impl Fn(f32) -> f32) -> Result<Tensor> {
    let shape = shapes::same4(xs.shape())?;
    Tensor::new(shape, xs.data().iter().map(|v| f(*v)).collect())
}

/// `f` of every pair of elements of two tensors of one shape.
pub fn zip(a: &Tensor, b: &Tensor, f: impl Fn(f32, f32) -> f32) -> Result<Tensor> {
    let shape = shapes::binary(a.shape(), b.shape())?;
    let data = a.data().iter().zip(b.data()).map(|(x, y)| f(*x, *y)).collect();
    Tensor::new(shape, data)
}

/// Channel `c` of every batch item, as (n, 1, h, w).
pub fn take_channel(xs: &Tensor, c: usize) -> Result<Tensor> {
    let shape = shapes::take_channel(xs.shape(), c)?;
    let (n, cs, h, w) = xs.dims4()?;
    let plane = h * w;
    let mut out = Vec::with_capacity(n * plane);
    for i in 0..n {
        out.extend_from_slice(&xs.data()[(i * cs + c) * plane..(i * cs + c + 1) * plane]);
    }
    Tensor::new(shape, out)
}

/// Concatenation along channels; inputs of batch 1 broadcast to the largest batch.
pub fn concat(xs: &[&Tensor]) -> Result<Tensor> {
    let shapes: Vec<&[usize]> = xs.iter().map(|x| x.shape()).collect();
    let shape = shapes::concat(&shapes)?;
    let (n, c_total, h, w) = shapes::dims4(&shape)?;
    let mut out = Vec::with_capacity(n * c_total * h * w);
    for i in 0..n {
        for x in xs {
            let per = x.shape()[1] * h * w;
            let src = if x.shape()[0] == 1 { 0 } else { i };
            out.extend_from_slice(&x.data()[src * per..(src + 1) * per]);
        }
    }
    Tensor::new(shape, out)
}

/// Max pool with kernel `k` (odd), stride 1, padding `k / 2`; padded positions never win.
pub fn max_pool(xs: &Tensor, k: usize) -> Result<Tensor> {
    let shape = shapes::max_pool(xs.shape(), k)?;
    let (_, _, h, w) = xs.dims4()?;
    let r = k / 2;
    let mut out = vec![0.0f32; xs.len()];
    for (plane_in, plane_out) in xs.data().chunks(h * w).zip(out.chunks_mut(h * w)) {
        for y in 0..h {
            for x in 0..w {
                let mut m = f32::NEG_INFINITY;
                for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                    for xx in x.saturating_sub(r)..(x + r + 1).min(w) {
                        m = m.max(plane_in[yy * w + xx]);
                    }
                }
                plane_out[y * w + x] = m;
            }
        }
    }
    Tensor::new(shape, out)
}

/// Nearest-neighbour upsampling by 2: `out[y, x] = in[y / 2, x / 2]`.
pub fn upsample2(xs: &Tensor) -> Result<Tensor> {
    let shape = shapes::upsample2(xs.shape())?;
    let (_, _, h, w) = xs.dims4()?;
    let mut out = Vec::with_capacity(xs.len() * 4);
    for plane in xs.data().chunks(h * w) {
        for y in 0..2 * h {
            for x in 0..2 * w {
                out.push(plane[(y / 2) * w + x / 2]);
            }
        }
    }
    Tensor::new(shape, out)
}

/// Mean and unbiased variance (divide by T - 1) over the batch of T passes; T = 1 gives variance 0.
pub fn mean_var(xs: &Tensor) -> Result<(Tensor, Tensor)> {
    let shape = shapes::mean_var(xs.shape())?;
    let t = xs.shape()[0];
    let per: usize = shape.iter().product();
    let d = xs.data();
    let mut mean = vec![0.0f32; per];
    let mut var = vec![0.0f32; per];
    for e in 0..per {
        let mut s = 0.0f32;
        for p in 0..t {
            s += d[p * per + e];
        }
        let m = s / t as f32;
        mean[e] = m;
        if t > 1 {
            let mut q = 0.0f32;
            for p in 0..t {
                let dv = d[p * per + e] - m;
                q += dv * dv;
            }
            var[e] = q / (t - 1) as f32;
        }
    }
    Ok((Tensor::new(shape.clone(), mean)?, Tensor::new(shape, var)?))
}

/// Softmax over the h*w positions of each (n, c) plane, or over the channels at each (n, y, x).
pub fn softmax(xs: &Tensor, axis: SoftmaxAxis) -> Result<Tensor> {
    let shape = shapes::same4(xs.shape())?;
    let (n, c, h, w) = xs.dims4()?;
    let plane = h * w;
    let mut out = xs.data().to_vec();
    match axis {
        SoftmaxAxis::Spatial => {
            for v in out.chunks_mut(plane) {
                let m = v.iter().fold(f32::NEG_INFINITY, |a, b| a.max(*b));
                let mut s = 0.0f32;
                for x in v.iter_mut() {
                    *x = (*x - m).exp();
                    s += *x;
                }
                v.iter_mut().for_each(|x| *x /= s);
            }
        }
        SoftmaxAxis::Channel => {
            for i in 0..n {
                let item = &mut out[i * c * plane..(i + 1) * c * plane];
                for e in 0..plane {
                    let m = (0..c).map(|ci| item[ci * plane + e]).fold(f32::NEG_INFINITY, f32::max);
                    let mut s = 0.0f32;
                    for ci in 0..c {
                        let v = (item[ci * plane + e] - m).exp();
                        item[ci * plane + e] = v;
                        s += v;
                    }
                    for ci in 0..c {
                        item[ci * plane + e] /= s;
                    }
                }
            }
        }
    }
    Tensor::new(shape, out)
}

/// Detect decode of the per-level head outputs (1, na * no, ny, nx) into (1, rows, no), rows ordered
/// level, anchor, y, x: `xy = (2 sigmoid(t) + (g - 0.5)) * s`, `wh = (2 sigmoid(t))^2 * (A * s)`.
pub fn decode(xs: &[&Tensor], head: &DecodeSpec) -> Result<Tensor> {
    let shapes: Vec<&[usize]> = xs.iter().map(|x| x.shape()).collect();
    let shape = shapes::decode(&shapes, head)?;
    let (na, no) = (head.na, head.no());
    let mut rows = Vec::with_capacity(shape.iter().product());
    for (l, x) in xs.iter().enumerate() {
        let (_, _, ny, nx) = x.dims4()?;
        let s = head.strides[l];
        let d = x.data();
        for a in 0..na {
            let aw = head.anchors[(l * na + a) * 2] * s;
            let ah = head.anchors[(l * na + a) * 2 + 1] * s;
            for gy in 0..ny {
                for gx in 0..nx {
                    let at = |j: usize| sigmoid(d[((a * no + j) * ny + gy) * nx + gx]);
                    rows.push((at(0) * 2.0 + (gx as f32 - 0.5)) * s);
                    rows.push((at(1) * 2.0 + (gy as f32 - 0.5)) * s);
                    rows.push((at(2) * 2.0).powi(2) * aw);
                    rows.push((at(3) * 2.0).powi(2) * ah);
                    for j in 4..no {
                        rows.push(at(j));
                    }
                }
            }
        }
    }
    Tensor::new(shape, rows)
}
