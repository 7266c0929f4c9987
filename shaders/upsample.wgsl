// upsample.wgsl: one invocation per output element: nearest-neighbour x2, out[y, x] = in[y / 2, x / 2],
// written to channels c_off.. of a tensor of c_out channels (a Concat written in place).

struct Params {
    len: u32,
    h: u32, // input height
    w: u32, // input width
    c: u32, // channels
    c_out: u32,
    c_off: u32,
    pad0: u32,
    pad1: u32,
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
    let ow = 2u * params.w;
    let out_plane = ow * 2u * params.h;
    let e = i % out_plane;
    let x = e % ow;
    let y = e / ow;
    let plane = i / out_plane;
    let c = plane % params.c;
    let n = plane / params.c;
    ys[(n * params.c_out + params.c_off + c) * out_plane + e] = xs[(plane * params.h + y / 2u) * params.w + x / 2u];
}
