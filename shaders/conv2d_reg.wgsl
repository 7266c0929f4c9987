// conv2d_reg.wgsl: any convolution (k, s, p) as an implicit GEMM with register tiles and no
// workgroup memory, the shape CPU-like adapters (lavapipe) run fastest. One invocation computes 8
// output channels x 8 consecutive output pixels of one output row (ox0..ox0 + 8 at row oy) of one
// input batch item. Per input channel and kernel row it checks the input row once; per kernel
// column it loads the 8 weights as two vec4 from the transposed weights wt[k][m] (m padded to
// wt_stride, a multiple of 8) and the 8 input values, then does 16 vec4 multiply-adds, written out
// so that the accumulators keep constant indices (and registers). The epilogue is conv_epilogue.wgsl's.

@group(0) @binding(2) var<storage, read> xs: array<f32>;
@group(0) @binding(3) var<storage, read> wt: array<vec4<f32>>;

// Input value at column ix of the row starting at `row`, 0 outside the image.
fn row_value(row: u32, ix: i32) -> f32 {
    return select(0.0, xs[row + u32(max(ix, 0))], ix >= 0 && ix < i32(params.w));
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let t = group_index(wid, nwg) * 64u + li;
    if (t >= params.total) {
        return;
    }
    let tn = t % params.tiles_n;
    let tm = (t / params.tiles_n) % params.tiles_m;
    let b = t / (params.tiles_n * params.tiles_m);
    let per_row = (params.ow + 7u) / 8u;
    let oy = tn / per_row;
    let ox0 = (tn - oy * per_row) * 8u;
    let iy0 = i32(oy * params.s) - i32(params.p);
    let ix0 = i32(ox0 * params.s) - i32(params.p);
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    let plane = params.h * params.w;
    let ws4 = params.wt_stride / 4u;
    var kk = 0u;
    for (var ci = 0u; ci < params.c1; ci++) {
        let x_ci = (b * params.c1 + ci) * plane;
        for (var ky = 0u; ky < params.k; ky++) {
            let iy = iy0 + i32(ky);
            if (iy < 0 || iy >= i32(params.h)) {
                kk += params.k;
                continue;
            }
            let row = x_ci + u32(iy) * params.w;
            for (var kx = 0u; kx < params.k; kx++) {
                let w0 = wt[kk * ws4 + 2u * tm];
                let w1 = wt[kk * ws4 + 2u * tm + 1u];
                kk++;
                let x0 = row_value(row, ix0 + i32(0u * params.s + kx)); lo[0] += w0 * x0; hi[0] += w1 * x0;
                let x1 = row_value(row, ix0 + i32(1u * params.s + kx)); lo[1] += w0 * x1; hi[1] += w1 * x1;
                let x2 = row_value(row, ix0 + i32(2u * params.s + kx)); lo[2] += w0 * x2; hi[2] += w1 * x2;
                let x3 = row_value(row, ix0 + i32(3u * params.s + kx)); lo[3] += w0 * x3; hi[3] += w1 * x3;
                let x4 = row_value(row, ix0 + i32(4u * params.s + kx)); lo[4] += w0 * x4; hi[4] += w1 * x4;
                let x5 = row_value(row, ix0 + i32(5u * params.s + kx)); lo[5] += w0 * x5; hi[5] += w1 * x5;
                let x6 = row_value(row, ix0 + i32(6u * params.s + kx)); lo[6] += w0 * x6; hi[6] += w1 * x6;
                let x7 = row_value(row, ix0 + i32(7u * params.s + kx)); lo[7] += w0 * x7; hi[7] += w1 * x7;
            }
        }
    }
    let passes = pass_range(b);
    let m0 = tm * 8u;
    let n0 = oy * params.ow + ox0;
    let n_end = oy * params.ow + params.ow;
    for (var pass_i = passes.x; pass_i < passes.y; pass_i++) {
        let key = stream_key(frame.seed, pass_i, params.branch_conv);
        store8(key, pass_i, m0, n0 + 0u, lo[0], hi[0], n_end);
        store8(key, pass_i, m0, n0 + 1u, lo[1], hi[1], n_end);
        store8(key, pass_i, m0, n0 + 2u, lo[2], hi[2], n_end);
        store8(key, pass_i, m0, n0 + 3u, lo[3], hi[3], n_end);
        store8(key, pass_i, m0, n0 + 4u, lo[4], hi[4], n_end);
        store8(key, pass_i, m0, n0 + 5u, lo[5], hi[5], n_end);
        store8(key, pass_i, m0, n0 + 6u, lo[6], hi[6], n_end);
        store8(key, pass_i, m0, n0 + 7u, lo[7], hi[7], n_end);
    }
}
