// eltwise.wgsl: one invocation per element: op 0 sigmoid(a), 1 a + b, 2 a * b,
// 3 a * scalar.

struct Params {
    len: u32,
    op: u32,
    scalar: f32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> a: array<act>;
@group(0) @binding(2) var<storage, read> b: array<act>;
@group(0) @binding(3) var<storage, read_write> out: array<act>;

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.len;
}

fn element(i: u32) {
    let x = f32(a[i]);
    if (params.op == 0u) {
        out[i] = act(sigmoid(x));
    } else if (params.op == 1u) {
        out[i] = act(x + f32(b[i]));
    } else if (params.op == 2u) {
        out[i] = act(x * f32(b[i]));
    } else {
        out[i] = act(x * params.scalar);
    }
}
