// decode.wgsl: one invocation per (anchor, y, x) of one Detect level: sigmoid of the head output,
// then xy = (2 s + (g - 0.5)) * stride, wh = (2 s)^2 * anchor * stride, scores kept; the row goes
// to `row_offset + (a * ny + y) * nx + x` of the decoded output (1, rows, no).

struct Params {
    len: u32, // na * ny * nx
    na: u32,
    no: u32,
    ny: u32,
    nx: u32,
    row_offset: u32,
    anchor_offset: u32, // level * na * 2
    stride: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs: array<f32>;
@group(0) @binding(2) var<storage, read> anchors: array<f32>;
@group(0) @binding(3) var<storage, read_write> rows: array<f32>;

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.len;
}

fn element(i: u32) {
    let gx = i % params.nx;
    let gy = (i / params.nx) % params.ny;
    let a = i / (params.nx * params.ny);
    let plane = params.ny * params.nx;
    let at = gy * params.nx + gx;
    let src = a * params.no * plane + at;
    let dst = (params.row_offset + i) * params.no;
    let s = params.stride;
    let aw = anchors[params.anchor_offset + 2u * a] * s;
    let ah = anchors[params.anchor_offset + 2u * a + 1u] * s;
    let px = sigmoid(xs[src]);
    let py = sigmoid(xs[src + plane]);
    let pw = sigmoid(xs[src + 2u * plane]) * 2.0;
    let ph = sigmoid(xs[src + 3u * plane]) * 2.0;
    rows[dst] = (px * 2.0 + (f32(gx) - 0.5)) * s;
    rows[dst + 1u] = (py * 2.0 + (f32(gy) - 0.5)) * s;
    rows[dst + 2u] = pw * pw * aw;
    rows[dst + 3u] = ph * ph * ah;
    for (var j = 4u; j < params.no; j++) {
        rows[dst + j] = sigmoid(xs[src + j * plane]);
    }
}
