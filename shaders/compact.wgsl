// compact.wgsl: one invocation per decoded row: rows whose objectness and best class score
// (cls * obj) exceed the frame's confidence are appended, with their row index, to a candidate
// list, so only candidates are read back for NMS. The order of the list is arbitrary; the host
// sorts it by row index, so NMS sees the rows in the order the CPU backends give them.

struct Params {
    rows: u32,
    no: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> frame: Frame;
@group(0) @binding(2) var<storage, read> raw: array<f32>;
@group(0) @binding(3) var<storage, read_write> count: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> cands: array<f32>;

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.rows;
}

fn element(r: u32) {
    let base = r * params.no;
    let obj = raw[base + 4u];
    if (obj <= frame.conf) {
        return;
    }
    var best = -1.0;
    for (var j = 5u; j < params.no; j++) {
        best = max(best, raw[base + j] * obj);
    }
    if (best <= frame.conf) {
        return;
    }
    let slot = atomicAdd(&count[0], 1u);
    let dst = slot * (params.no + 1u);
    cands[dst] = f32(r);
    for (var j = 0u; j < params.no; j++) {
        cands[dst + 1u + j] = raw[base + j];
    }
}
