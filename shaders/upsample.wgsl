// upsample.wgsl: one invocation per output element: nearest-neighbour x2, out[y, x] = in[y / 2, x / 2].

struct Params {
    len: u32,
    h: u32, // input height
    w: u32, // input width
    pad0: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs: array<f32>;
@group(0) @binding(2) var<storage, read_write> ys: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let i = group_index(wid, nwg) * 64u + li;
    if (i >= params.len) {
        return;
    }
    let ow = 2u * params.w;
    let x = i % ow;
    let y = (i / ow) % (2u * params.h);
    let plane = i / (ow * 2u * params.h);
    ys[i] = xs[(plane * params.h + y / 2u) * params.w + x / 2u];
}
