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

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.len;
}

fn element(i: u32) {
    let ow = 2u * params.w;
    let x = i % ow;
    let y = (i / ow) % (2u * params.h);
    let plane = i / (ow * 2u * params.h);
    ys[i] = xs[(plane * params.h + y / 2u) * params.w + x / 2u];
}
