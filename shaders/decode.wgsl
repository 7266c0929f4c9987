// decode.wgsl: one invocation per (level, anchor, y, x) of up to four Detect levels in one
// dispatch: sigmoid of the head output, then xy = (2 s + (g - 0.5)) * stride, wh = (2 s)^2 *
// anchor * stride, scores kept; level l's rows start at row `first[l]` of the decoded output
// (1, rows, no), ordered (a * ny + y) * nx + x within the level.

struct Params {
    len: u32, // rows decoded by this dispatch
    na: u32,
    no: u32,
    levels: u32,
    ny: vec4<u32>,
    nx: vec4<u32>,
    // Row of the output where each level starts (relative to this dispatch's first row).
    first: vec4<u32>,
    stride: vec4<f32>,
    row_offset: u32,  // first output row of this dispatch
    anchor_offset: u32, // first anchor pair of this dispatch's level 0 (level * na)
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs0: array<act>;
@group(0) @binding(2) var<storage, read> xs1: array<act>;
@group(0) @binding(3) var<storage, read> xs2: array<act>;
@group(0) @binding(4) var<storage, read> xs3: array<act>;
@group(0) @binding(5) var<storage, read> anchors: array<f32>;
@group(0) @binding(6) var<storage, read_write> rows: array<f32>;

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.len;
}

// Head output `idx` of level `l` (bindings cannot be indexed).
fn head(l: u32, idx: u32) -> f32 {
    switch l {
        case 0u: { return f32(xs0[idx]); }
        case 1u: { return f32(xs1[idx]); }
        case 2u: { return f32(xs2[idx]); }
        default: { return f32(xs3[idx]); }
    }
}

fn element(i: u32) {
    var l = 0u;
    for (var j = 1u; j < params.levels; j++) {
        if (i >= params.first[j]) {
            l = j;
        }
    }
    let r = i - params.first[l];
    let nx = params.nx[l];
    let ny = params.ny[l];
    let gx = r % nx;
    let gy = (r / nx) % ny;
    let a = r / (nx * ny);
    let plane = ny * nx;
    let src = a * params.no * plane + gy * nx + gx;
    let dst = (params.row_offset + i) * params.no;
    let s = params.stride[l];
    let at = 2u * (params.anchor_offset + l * params.na + a);
    let aw = anchors[at] * s;
    let ah = anchors[at + 1u] * s;
    let px = sigmoid(head(l, src));
    let py = sigmoid(head(l, src + plane));
    let pw = sigmoid(head(l, src + 2u * plane)) * 2.0;
    let ph = sigmoid(head(l, src + 3u * plane)) * 2.0;
    rows[dst] = (px * 2.0 + (f32(gx) - 0.5)) * s;
    rows[dst + 1u] = (py * 2.0 + (f32(gy) - 0.5)) * s;
    rows[dst + 2u] = pw * pw * aw;
    rows[dst + 3u] = ph * ph * ah;
    for (var j = 4u; j < params.no; j++) {
        rows[dst + j] = sigmoid(head(l, src + j * plane));
    }
}
