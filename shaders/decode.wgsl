// decode.wgsl: one invocation per (level, anchor, y, x) of up to four Detect levels in one
// dispatch: sigmoid of the head output, then xy = (2 s + (g - 0.5)) * stride, wh = (2 s)^2 *
// anchor * stride, scores kept; level l's rows start at row `first[l]` of the decoded output
// (1, rows, no), ordered (a * ny + y) * nx + x within the level. With `compact`, a row above the
// frame's confidence is also appended to the NMS candidates (as compact.wgsl does), so a plan
// needs no compaction dispatch.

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
    compact: u32,     // 1: also append rows above the frame's confidence to the candidates
    pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs0: array<act>;
@group(0) @binding(2) var<storage, read> xs1: array<act>;
@group(0) @binding(3) var<storage, read> xs2: array<act>;
@group(0) @binding(4) var<storage, read> xs3: array<act>;
@group(0) @binding(5) var<storage, read> anchors: array<f32>;
@group(0) @binding(6) var<storage, read_write> rows: array<f32>;
@group(0) @binding(7) var<uniform> frame: Frame;
@group(0) @binding(8) var<storage, read_write> count: array<atomic<u32>>;
@group(0) @binding(9) var<storage, read_write> cands: array<f32>;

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
    var best = -1.0;
    let obj = sigmoid(head(l, src + 4u * plane));
    for (var j = 4u; j < params.no; j++) {
        let v = sigmoid(head(l, src + j * plane));
        rows[dst + j] = v;
        if (j > 4u) {
            best = max(best, v * obj);
        }
    }
    // compact.wgsl's rule, on the row just decoded: objectness and best class score above conf.
    if (params.compact == 0u || obj <= frame.conf || best <= frame.conf) {
        return;
    }
    let slot = atomicAdd(&count[0], 1u);
    let cand = slot * (params.no + 1u);
    cands[cand] = f32(params.row_offset + i);
    for (var j = 0u; j < params.no; j++) {
        cands[cand + 1u + j] = rows[dst + j];
    }
}
