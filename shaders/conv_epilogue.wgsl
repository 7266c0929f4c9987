// conv_epilogue.wgsl: composed before every convolution kernel (src/gpu/kernels.rs). It declares
// the parameters and the bindings all variants share (frame, bias, residual, output) and the fused
// epilogue of one output value: inverted dropout from the counter hash (before the bias), the folded
// bias, SiLU, the residual, and the store into a channel slice [c_off, c_off + c2) of a tensor with
// c_out channels (a Concat written in place). Each variant declares its own `xs` and `weight`.

// Mirrors ConvParams of src/gpu/conv.rs, flat, in its groups' order.
struct Params {
    // Geometry: batch items come in `groups` blocks of n_in, output passes in blocks of `passes`
    // (groups 2: the two UTM branches in one dispatch).
    c1: u32, h: u32, w: u32, c2: u32,
    oh: u32, ow: u32, k: u32, s: u32,
    p: u32, n_in: u32, passes: u32, groups: u32,
    // Grid, and the transposed weights' row length.
    tiles_n: u32, tiles_m: u32, total: u32, wt_stride: u32,
    // Epilogue: activation, residual mode (0 none, 1 shared by the passes, 2 one per pass, 3 in
    // place), dropout; group g draws the stream stream[g], and with two stacked convolutions
    // stream2[g] from output channel `split` on, channels counted from `split` (no split:
    // split = 0xffffffff).
    act: u32, residual: u32, dropout: u32, threshold: u32,
    scale: f32, split: u32, stream: vec2<u32>,
    stream2: vec2<u32>,
    // Layout: group g reads its input from element in_origin[g] of a buffer of c_in channels, its
    // weights from g * w_group (in the weight binding's elements), its bias from g * c2; the output
    // is channels c_off.. of c_out; the residual channels res_c_off.. of a buffer of res_c channels
    // from batch item res_n_off.
    in_origin: vec2<u32>,
    c_in: u32, c_out: u32, c_off: u32, w_group: u32,
    res_c: u32, res_c_off: u32, res_n_off: u32, pad: u32,
}

// The tiles of a register-tiled kernel's grid, one invocation each (its generated entry point
// runs `element(t)` for every t below this; the workgroup-tiled conv2d has its own entry).
fn element_count() -> u32 {
    return params.total;
}

// The group of input batch item b and of output pass pass_i.
fn group_of_item(b: u32) -> u32 {
    return b / params.n_in;
}

fn group_of_pass(pass_i: u32) -> u32 {
    return pass_i / params.passes;
}

// First element of input channel ci of input batch item b.
fn input_channel(b: u32, ci: u32) -> u32 {
    let g = group_of_item(b);
    return params.in_origin[g] + ((b - g * params.n_in) * params.c_in + ci) * params.h * params.w;
}

// Where the weights of batch item b's group start in the weight binding.
fn weight_base(b: u32) -> u32 {
    return group_of_item(b) * params.w_group;
}

// The dropout stream of output pass pass_i: its group's branch and its pass within the group.
fn pass_key(pass_i: u32) -> u32 {
    let g = group_of_pass(pass_i);
    return stream_key(frame.seed, pass_i - g * params.passes, params.stream[g]);
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> frame: Frame;
@group(0) @binding(4) var<storage, read> bias: array<f32>;
@group(0) @binding(5) var<storage, read> res: array<act>;
@group(0) @binding(6) var<storage, read_write> ys: array<act>;

// Output tile `t` of a convolution's grid, pixel tiles fastest, then channel tiles, then input
// batch items: (tn, tm, b).
fn tile_of(t: u32) -> vec3<u32> {
    return vec3<u32>(t % params.tiles_n, (t / params.tiles_n) % params.tiles_m, t / (params.tiles_n * params.tiles_m));
}

// The output passes an accumulation of input batch item `b` feeds: its group's passes for a
// shared (batch-1) input, else its own pass alone.
fn pass_range(b: u32) -> vec2<u32> {
    let g = group_of_item(b);
    let first = g * params.passes;
    if (params.n_in == 1u) {
        return vec2<u32>(first, first + params.passes);
    }
    let own = first + b - g * params.n_in;
    return vec2<u32>(own, own + 1u);
}

// Output channel m, pixel n of pass `pass_i` (dropout stream `key`, [`pass_key`]) from its accumulation.
fn store(key: u32, pass_i: u32, m: u32, n: u32, acc: f32) {
    let npix = params.oh * params.ow;
    var v = acc;
    if (params.dropout != 0u) {
        var k = key;
        var mm = m;
        if (m >= params.split) {
            let g = group_of_pass(pass_i);
            k = stream_key(frame.seed, pass_i - g * params.passes, params.stream2[g]);
            mm = m - params.split;
        }
        v = select(0.0, v * params.scale, keep(k, mm * npix + n, params.threshold));
    }
    let g = group_of_pass(pass_i);
    v += bias[g * params.c2 + m];
    if (params.act != 0u) {
        v = silu(v);
    }
    let out = (pass_i * params.c_out + params.c_off + m) * npix + n;
    if (params.residual == 1u) {
        v += f32(res[((params.res_n_off + g) * params.res_c + params.res_c_off + m) * npix + n]);
    } else if (params.residual == 2u) {
        v += f32(res[((params.res_n_off + pass_i) * params.res_c + params.res_c_off + m) * npix + n]);
    } else if (params.residual == 3u) {
        v += f32(ys[out]);
    }
    ys[out] = act(v);
}

// Four outputs of channel m at pixels n0..n0 + 4 (those inside the plane and the channel range).
// Kernels pass their accumulators with constant indices, so that the accumulators stay in registers.
fn store4(key: u32, pass_i: u32, m: u32, n0: u32, v: vec4<f32>, n_end: u32) {
    if (m >= params.c2) {
        return;
    }
    for (var j = 0u; j < 4u; j++) {
        if (n0 + j < n_end) {
            store(key, pass_i, m, n0 + j, v[j]);
        }
    }
}

// Channels m0..m0 + 8 of pixel n (lo: channels m0..m0 + 4, hi: the next four), when n < n_end.
fn store8(key: u32, pass_i: u32, m0: u32, n: u32, lo: vec4<f32>, hi: vec4<f32>, n_end: u32) {
    if (n >= n_end) {
        return;
    }
    for (var i = 0u; i < 4u; i++) {
        if (m0 + i < params.c2) {
            store(key, pass_i, m0 + i, n, lo[i]);
        }
        if (m0 + 4u + i < params.c2) {
            store(key, pass_i, m0 + 4u + i, n, hi[i]);
        }
    }
}
