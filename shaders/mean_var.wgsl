// mean_var.wgsl: one invocation per element of one pass: the mean over the T passes and the
// unbiased variance (divide by T - 1; exactly 0 when T = 1), two-pass as the CPU reference.

struct Params {
    len: u32, // elements per pass
    t: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> xs: array<act>;
@group(0) @binding(2) var<storage, read_write> mean: array<act>;
@group(0) @binding(3) var<storage, read_write> var_out: array<act>;

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.len;
}

fn element(i: u32) {
    var s = 0.0;
    for (var p = 0u; p < params.t; p++) {
        s += f32(xs[p * params.len + i]);
    }
    let m = s / f32(params.t);
    var q = 0.0;
    for (var p = 0u; p < params.t; p++) {
        let d = f32(xs[p * params.len + i]) - m;
        q += d * d;
    }
    mean[i] = act(m);
    var_out[i] = act(select(0.0, q / f32(max(params.t, 2u) - 1u), params.t > 1u));
}
