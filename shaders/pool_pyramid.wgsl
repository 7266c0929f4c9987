// pool_pyramid.wgsl: SPPF's pools and Concat in one pass, one invocation per output element:
// channel block g of the pyramid is g stride-1 max pools of kernel k applied to the input, which is
// one max pool of radius g * (k / 2) (windows clipped to the image compose exactly), block 0 the
// input itself. The output holds blocks first..blocks: (n, (blocks - first) * c, h, w); one max
// pool (Backend::max_pool) is blocks 1..2.

struct Params {
    len: u32,
    h: u32,
    w: u32,
    c: u32,
    blocks: u32,
    r: u32, // k / 2
    first: u32, // the first block written
    pad0: u32,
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
    let x = i % params.w;
    let y = (i / params.w) % params.h;
    let written = (params.blocks - params.first) * params.c;
    let ch = (i / (params.w * params.h)) % written;
    let n = i / (params.w * params.h * written);
    let g = params.first + ch / params.c;
    let base = (n * params.c + ch % params.c) * params.h * params.w;
    let r = g * params.r;
    let y0 = u32(max(i32(y) - i32(r), 0));
    let y1 = min(y + r + 1u, params.h);
    let x0 = u32(max(i32(x) - i32(r), 0));
    let x1 = min(x + r + 1u, params.w);
    var m = f32(xs[base + y * params.w + x]);
    for (var yy = y0; yy < y1; yy++) {
        for (var xx = x0; xx < x1; xx++) {
            m = max(m, f32(xs[base + yy * params.w + xx]));
        }
    }
    ys[i] = act(m);
}
