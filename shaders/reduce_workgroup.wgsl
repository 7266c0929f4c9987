// reduce_workgroup.wgsl: composed after guided_fusion.wgsl: its reduction as a tree in workgroup
// memory, and the entry point (one workgroup of 256 per channel).

var<workgroup> red: array<vec2<f32>, 256>;

// Max (op 0) or sum (op 1) of `v` over the workgroup; every invocation gets the result.
fn reduce(li: u32, v: vec2<f32>, op: u32) -> vec2<f32> {
    red[li] = v;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if (li < s) {
            red[li] = select(red[li] + red[li + s], max(red[li], red[li + s]), op == 0u);
        }
        workgroupBarrier();
    }
    let r = red[0];
    workgroupBarrier();
    return r;
}

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let ch = group_index(wid, nwg);
    if (ch >= params.c) {
        return;
    }
    fuse_channel(ch, li);
}
