// softmax_spatial.wgsl: one workgroup of 256 per (n, c) plane: softmax over its h * w positions
// (max, then sum of exponentials, by tree reductions in workgroup memory).

struct Params {
    plane: u32,
    planes: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs: array<act>;
@group(0) @binding(2) var<storage, read_write> ys: array<act>;

var<workgroup> red: array<f32, 256>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let pl = group_index(wid, nwg);
    if (pl >= params.planes) {
        return;
    }
    let base = pl * params.plane;
    var m = -0x1.fffffep+127f;
    for (var e = li; e < params.plane; e += 256u) {
        m = max(m, f32(xs[base + e]));
    }
    red[li] = m;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if (li < s) {
            red[li] = max(red[li], red[li + s]);
        }
        workgroupBarrier();
    }
    let mx = red[0];
    workgroupBarrier();
    var sum = 0.0;
    for (var e = li; e < params.plane; e += 256u) {
        sum += exp(f32(xs[base + e]) - mx);
    }
    red[li] = sum;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if (li < s) {
            red[li] += red[li + s];
        }
        workgroupBarrier();
    }
    let total = red[0];
    for (var e = li; e < params.plane; e += 256u) {
        ys[base + e] = act(exp(f32(xs[base + e]) - mx) / total);
    }
}
