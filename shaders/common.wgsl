// common.wgsl: helpers composed in front of every kernel (see src/gpu/kernels.rs).
// The dropout hash is the definition of src/rng.rs, bit for bit.

fn mix32(x_in: u32) -> u32 {
    var x = x_in;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

// The per-(seed, pass, branch, conv) key; `branch_conv` is (branch << 16) | conv.
fn stream_key(seed: u32, pass_index: u32, branch_conv: u32) -> u32 {
    var h = mix32(seed ^ 0x9e3779b9u);
    h = mix32(h ^ pass_index);
    return mix32(h ^ branch_conv);
}

fn keep(key: u32, element: u32, threshold: u32) -> bool {
    return (mix32(key ^ element) >> 8u) >= threshold;
}

fn silu(x: f32) -> f32 {
    return x / (1.0 + exp(-x));
}

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

// Grids above 65,535 workgroups are folded onto y: this is the linear workgroup index.
fn group_index(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.x + wid.y * nwg.x;
}

// Per-frame values written once per run: the dropout seed and the detection confidence.
struct Frame {
    seed: u32,
    conf: f32,
    pad0: u32,
    pad1: u32,
}
