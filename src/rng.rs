//! The stateless counter hash that decides Monte-Carlo dropout masks.
//!
//! A mask bit depends only on `(seed, pass, branch, conv, element)`, never on thread or dispatch
//! geometry, so the WGSL kernels reproduce the CPU reference bit for bit. The definition, which
//! `shaders/common.wgsl` mirrors exactly:
//!
//! ```text
//! mix(x)   = lowbias32: x ^= x >> 16; x *= 0x7feb352d; x ^= x >> 15; x *= 0x846ca68b; x ^= x >> 16
//! h        = mix(seed ^ 0x9e3779b9)
//! h        = mix(h ^ pass)
//! h        = mix(h ^ (branch << 16 | conv))
//! h        = mix(h ^ element)
//! keep     = (h >> 8) >= threshold,   threshold = round(p * 2^24)
//! ```
//! All arithmetic is wrapping `u32`. `branch` is 0 for the main (thermal) branch and 1 for the auxiliary
//! (radar) branch; `conv` is [`conv_id`] of the convolution; `element` is the flat index
//! `(c * h + y) * w + x` of the value in that convolution's own output for one pass.

/// The lowbias32 integer finaliser (a bijection on `u32` with good avalanche).
#[inline]
pub fn mix(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// The word naming one convolution's masks in one branch, `branch << 16 | conv` (what the GPU
/// kernels receive as a dropout stream).
pub fn stream(branch: u32, conv: u32) -> u32 {
    (branch << 16) | (conv & 0xffff)
}

/// The per-(seed, pass, branch, conv) stream key; `element` is mixed in by [`keep`].
pub fn stream_key(seed: u32, pass: u32, branch: u32, conv: u32) -> u32 {
    let h = mix(seed ^ 0x9e37_79b9);
    let h = mix(h ^ pass);
    mix(h ^ stream(branch, conv))
}

/// The keep threshold on the 24-bit hash for a drop rate `p` in `[0, 1)`.
pub fn threshold(p: f32) -> u32 {
    (f64::from(p) * f64::from(1u32 << 24)).round() as u32
}

/// Whether `element` survives dropout in the stream `key` at `threshold`.
#[inline]
pub fn keep(key: u32, element: u32, threshold: u32) -> bool {
    (mix(key ^ element) >> 8) >= threshold
}

/// The id of a convolution inside a branch: `layer * 64 + local`, where `local` numbers the convs of
/// a layer in module order (Conv: 0; C3: cv1 0, cv2 1, cv3 2, m.j.cv1 3 + 2j, m.j.cv2 4 + 2j;
/// SPPF: cv1 0, cv2 1).
pub fn conv_id(layer: usize, local: usize) -> u32 {
    (layer * 64 + local) as u32
}
