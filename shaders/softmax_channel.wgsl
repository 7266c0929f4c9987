// softmax_channel.wgsl: one invocation per (n, position): softmax over the channels there.

struct Params {
    len: u32, // n * plane
    c: u32,
    plane: u32,
    pad0: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs: array<act>;
@group(0) @binding(2) var<storage, read_write> ys: array<act>;

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.len;
}

fn element(i: u32) {
    let e = i % params.plane;
    let base = (i / params.plane) * params.c * params.plane + e;
    var m = -0x1.fffffep+127f;
    for (var c = 0u; c < params.c; c++) {
        m = max(m, f32(xs[base + c * params.plane]));
    }
    var s = 0.0;
    for (var c = 0u; c < params.c; c++) {
        s += exp(f32(xs[base + c * params.plane]) - m);
    }
    for (var c = 0u; c < params.c; c++) {
        ys[base + c * params.plane] = act(exp(f32(xs[base + c * params.plane]) - m) / s);
    }
}
