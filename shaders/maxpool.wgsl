// maxpool.wgsl: one invocation per output element: the max over a k x k window, stride 1,
// padding k / 2 that never wins (SPPF's pools).

struct Params {
    len: u32,
    h: u32,
    w: u32,
    r: u32, // k / 2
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
    let base = i - y * params.w - x;
    let y0 = u32(max(i32(y) - i32(params.r), 0));
    let y1 = min(y + params.r + 1u, params.h);
    let x0 = u32(max(i32(x) - i32(params.r), 0));
    let x1 = min(x + params.r + 1u, params.w);
    var m = f32(xs[base + y0 * params.w + x0]);
    for (var yy = y0; yy < y1; yy++) {
        for (var xx = x0; xx < x1; xx++) {
            m = max(m, f32(xs[base + yy * params.w + xx]));
        }
    }
    ys[i] = act(m);
}
