// reduce_subgroup.wgsl: composed after guided_fusion.wgsl on adapters with SUBGROUP: its
// reduction with subgroup operations (one value per subgroup into workgroup memory, then every
// invocation folds those), and the entry point (one workgroup of 256 per channel). Which
// invocations share a subgroup is the driver's choice: each subgroup takes its own slot.

var<workgroup> partial: array<vec2<f32>, 256>;
var<workgroup> n_partial: atomic<u32>;
var<private> lane: u32;

// Max (op 0) or sum (op 1) of `v` over the workgroup; every invocation gets the result.
fn reduce(li: u32, v: vec2<f32>, op: u32) -> vec2<f32> {
    let r = select(subgroupAdd(v), subgroupMax(v), op == 0u);
    if (li == 0u) {
        atomicStore(&n_partial, 0u);
    }
    workgroupBarrier();
    if (lane == 0u) {
        partial[atomicAdd(&n_partial, 1u)] = r;
    }
    workgroupBarrier();
    let n = atomicLoad(&n_partial);
    var t = partial[0];
    for (var k = 1u; k < n; k++) {
        t = select(t + partial[k], max(t, partial[k]), op == 0u);
    }
    workgroupBarrier();
    return t;
}

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32, @builtin(subgroup_invocation_id) sid: u32) {
    lane = sid;
    let ch = group_index(wid, nwg);
    if (ch >= params.c) {
        return;
    }
    fuse_channel(ch, li);
}
