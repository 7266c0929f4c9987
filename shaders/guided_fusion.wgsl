// guided_fusion.wgsl: a variance-guided fusion over positions in one pass per channel (one
// workgroup of 256 per channel c): both branches' mean and unbiased variance over their passes
// (two-pass, as mean_var.wgsl), the weights w(V) = softmax over the h * w positions of
// sigmoid(V) (max, then sum of exponentials, by workgroup reductions), and F:
//   guidance 0: w(V_m) M_m + w(V_a) M_a    1: w(V_a) M_m + w(V_m) M_a    2: (M_m + M_a) w(V_a)
// The four statistics maps are written too (they are the frame's uncertainty output).

struct Params {
    plane: u32,
    c: u32,
    t_main: u32,
    t_aux: u32,
    guidance: u32,
    // Elements of the input buffers where each branch starts (the branches may be two halves of
    // one grouped tensor).
    main_origin: u32,
    aux_origin: u32,
    pad0: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> main_in: array<act>;
@group(0) @binding(2) var<storage, read> aux_in: array<act>;
@group(0) @binding(3) var<storage, read_write> main_mean: array<act>;
@group(0) @binding(4) var<storage, read_write> main_var: array<act>;
@group(0) @binding(5) var<storage, read_write> aux_mean: array<act>;
@group(0) @binding(6) var<storage, read_write> aux_var: array<act>;
@group(0) @binding(7) var<storage, read_write> fused: array<act>;

// Value `idx` of branch `b`'s input (bindings cannot be indexed).
fn branch_value(b: u32, idx: u32) -> f32 {
    if (b == 0u) {
        return f32(main_in[idx]);
    }
    return f32(aux_in[idx]);
}

// Mean and unbiased variance (0 for one pass) of element i of branch b (0 main, 1 aux) over its passes.
fn stats(b: u32, i: u32) -> vec2<f32> {
    let per = params.c * params.plane;
    let t = select(params.t_main, params.t_aux, b == 1u);
    let at = select(params.main_origin, params.aux_origin, b == 1u) + i;
    var s = 0.0;
    for (var p = 0u; p < t; p++) {
        s += branch_value(b, at + p * per);
    }
    let m = s / f32(t);
    var q = 0.0;
    for (var p = 0u; p < t; p++) {
        let d = branch_value(b, at + p * per) - m;
        q += d * d;
    }
    return vec2<f32>(m, select(0.0, q / f32(max(t, 2u) - 1u), t > 1u));
}

// The fusion of channel `ch` by the 256 invocations of its workgroup (`li`: this one's index).
// `reduce(li, v, op)` (max for op 0, sum for op 1, every invocation gets the result) is composed
// after this file with the entry point: reduce_workgroup.wgsl (tree in workgroup memory) or
// reduce_subgroup.wgsl (subgroup operations, where the adapter has SUBGROUP).
fn fuse_channel(ch: u32, li: u32) {
    let base = ch * params.plane;
    // Pass 1: statistics, and the largest sigmoid of each variance.
    var mx = vec2<f32>(-0x1.fffffep+127f);
    for (var e = li; e < params.plane; e += 256u) {
        let i = base + e;
        let sm = stats(0u, i);
        let sa = stats(1u, i);
        main_mean[i] = act(sm.x);
        main_var[i] = act(sm.y);
        aux_mean[i] = act(sa.x);
        aux_var[i] = act(sa.y);
        mx = max(mx, vec2<f32>(sigmoid(sm.y), sigmoid(sa.y)));
    }
    mx = reduce(li, mx, 0u);
    // Pass 2: the softmax denominators.
    var sum = vec2<f32>(0.0);
    for (var e = li; e < params.plane; e += 256u) {
        let i = base + e;
        sum += exp(vec2<f32>(sigmoid(f32(main_var[i])), sigmoid(f32(aux_var[i]))) - mx);
    }
    sum = reduce(li, sum, 1u);
    // Pass 3: the weights and F.
    for (var e = li; e < params.plane; e += 256u) {
        let i = base + e;
        let w = exp(vec2<f32>(sigmoid(f32(main_var[i])), sigmoid(f32(aux_var[i]))) - mx) / sum;
        let mm = f32(main_mean[i]);
        let ma = f32(aux_mean[i]);
        switch params.guidance {
            case 0u: { fused[i] = act(w.x * mm + w.y * ma); }
            case 1u: { fused[i] = act(w.y * mm + w.x * ma); }
            default: { fused[i] = act((mm + ma) * w.y); }
        }
    }
}
