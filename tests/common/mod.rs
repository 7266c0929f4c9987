//! Shared test helpers: the fixtures folder, reading golden tensors, and named tolerances checked as
//! `|a - b| <= atol + rtol * scale` with a report of the worst element and the outlier count.
#![allow(dead_code)]

pub mod backends;
pub mod detect_cli;
pub mod gpu;
pub mod pt;
pub mod synth;

/// A convolution's shape in a kernel test: (n, c1, c2, h, w, k, s, p).
pub type ConvCase = (usize, usize, usize, usize, usize, usize, usize, usize);

/// The odd convolution shapes every backend's kernel test covers, before its own: 1x1, 3x3 s1 and
/// s2, 6x6 s2 p2, channel counts that are no power of two, more output channels than a tile.
pub const ODD_CONVS: [ConvCase; 4] = [(1, 3, 5, 7, 9, 1, 1, 0), (2, 5, 3, 11, 6, 3, 1, 1), (1, 4, 70, 9, 13, 3, 2, 1), (1, 3, 17, 13, 10, 6, 2, 2)];

use std::path::PathBuf;

use safetensors::SafeTensors;
use utm::Tensor;

/// `../shared/fixtures` beside the project, or None (and a printed reason) when absent.
pub fn fixtures() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures");
    if dir.join("README.md").exists() {
        Some(dir)
    } else {
        eprintln!("skipping: fixtures folder ../shared/fixtures is absent");
        None
    }
}

/// Every F32 tensor of a golden file.
pub fn read_golden(path: &std::path::Path) -> std::collections::HashMap<String, Tensor> {
    let bytes = std::fs::read(path).expect("golden file");
    let st = SafeTensors::deserialize(&bytes).expect("golden safetensors");
    let mut out = std::collections::HashMap::new();
    for (name, view) in st.iter() {
        assert_eq!(view.dtype(), safetensors::Dtype::F32, "{name}");
        let data = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        out.insert(name.to_string(), Tensor::new(view.shape().to_vec(), data).unwrap());
    }
    out
}

/// A named tolerance: `|a - b| <= atol + rtol * scale`, where `scale` is the reference tensor's
/// largest magnitude when `relative_to_max`, else `|b|`.
#[derive(Clone, Copy, Debug)]
pub struct Tol {
    pub name: &'static str,
    pub atol: f32,
    pub rtol: f32,
    pub relative_to_max: bool,
}

/// Feature maps in float32 against an independent float32 implementation (fixtures README: about
/// 1e-4 relative to the tensor's largest magnitude).
pub const FEATURE: Tol = Tol { name: "FEATURE", atol: 0.0, rtol: 1e-4, relative_to_max: true };
/// Decoded boxes in pixels (fixtures README: 1e-3 absolute, on values up to ~600).
pub const DECODED: Tol = Tol { name: "DECODED", atol: 1e-3, rtol: 0.0, relative_to_max: false };
/// The decoded output after the whole network: 1e-3 px plus the float32 drift of a 24-layer
/// network (the head alone, on the golden features, meets `DECODED`; end to end the widest boxes,
/// ~270 px, differ by up to ~3e-3 px, 1.2e-5 relative).
pub const RAW: Tol = Tol { name: "RAW", atol: 1e-3, rtol: 2e-5, relative_to_max: false };
/// Kernel vs kernel on the same inputs (summation order only).
pub const CLOSE: Tol = Tol { name: "CLOSE", atol: 1e-5, rtol: 1e-5, relative_to_max: false };
/// One GPU kernel against the CPU reference on the same inputs: same formula, other summation
/// hardware and `exp`.
pub const GPU_OP: Tol = Tol { name: "GPU_OP", atol: 2e-5, rtol: 2e-5, relative_to_max: false };
/// GPU vs CPU over a whole network: float32 drift of two summation orders.
pub const GPU_NET: Tol = Tol { name: "GPU_NET", atol: 0.0, rtol: 1e-4, relative_to_max: true };
/// The fast CPU backend vs the reference over a whole network: other summation orders (GEMM
/// blocking) and a polynomial `exp` within 2 ulp of the platform's.
pub const FAST_NET: Tol = Tol { name: "FAST_NET", atol: 0.0, rtol: 1e-4, relative_to_max: true };
/// One fast-backend op against the reference on the same inputs.
pub const FAST_OP: Tol = Tol { name: "FAST_OP", atol: 2e-5, rtol: 2e-5, relative_to_max: false };

/// A deterministic input in [0, 1) of `shape` (a network input without the fixtures).
pub fn pattern(shape: &[usize]) -> Tensor {
    let n: usize = shape.iter().product();
    Tensor::new(shape.to_vec(), (0..n).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect()).unwrap()
}

/// Max absolute and relative (to the reference's largest magnitude) errors.
pub fn errors(a: &Tensor, b: &Tensor) -> (f32, f32) {
    let scale = b.data().iter().fold(0.0f32, |m, v| m.max(v.abs())).max(f32::MIN_POSITIVE);
    let abs = a.data().iter().zip(b.data()).fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    (abs, abs / scale)
}

/// Assert `a` matches the reference `b` within `tol`; prints the errors either way.
pub fn assert_close(what: &str, a: &Tensor, b: &Tensor, tol: Tol) {
    assert_eq!(a.shape(), b.shape(), "{what}: shapes");
    let max = b.data().iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let mut bad = 0usize;
    let mut worst: Option<(usize, f32)> = None;
    for (i, (x, y)) in a.data().iter().zip(b.data()).enumerate() {
        let scale = if tol.relative_to_max { max } else { y.abs() };
        let err = (x - y).abs();
        let ok = err <= tol.atol + tol.rtol * scale;
        if !ok || x.is_nan() != y.is_nan() {
            bad += 1;
        }
        if worst.is_none_or(|(_, e)| err > e) {
            worst = Some((i, err));
        }
    }
    let (abs, rel) = errors(a, b);
    eprintln!("{what}: max abs {abs:.3e}, max rel-to-max {rel:.3e} ({})", tol.name);
    if bad > 0 {
        let (i, e) = worst.unwrap();
        panic!("{what}: {bad} of {} outside {}; worst at {i}: {} vs {} (err {e:.3e})", a.len(), tol.name, a.data()[i], b.data()[i]);
    }
}
