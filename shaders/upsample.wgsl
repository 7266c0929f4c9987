// upsample.wgsl: one invocation per output element: nearest-neighbour x2, out[y, x] = in[y / 2, x / 2],
// written to channels c_off.. of a tensor of c_out channels (a Concat written in place), read from
// channels of a larger tensor where the input lies in another Concat's slice.

struct Params {
    len: u32,
    h: u32, // input height
    w: u32, // input width
    c: u32, // channels
    c_out: u32,
    c_off: u32,
    c_in: u32,      // channels of the input's buffer
    in_origin: u32, // element of the input buffer where the input starts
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
    let src = params.in_origin + ((n * params.c_in + c) * params.h + y / 2u) * params.w + x / 2u;
    ys[(n * params.c_out + params.c_off + c) * out_plane + e] = xs[src];
}
