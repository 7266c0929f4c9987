// conv2d_reg.wgsl: any convolution (k, s, p) as an implicit GEMM with register tiles and no
// workgroup memory, the shape CPU-like adapters (lavapipe) run fastest. One invocation computes 8
// output channels x 8 consecutive output pixels of one output row (ox0..ox0 + 8 at row oy) of one
// input batch item. Per input channel and kernel row it checks the input row once; per kernel
// column it loads the 8 weights as two vec4 from the transposed weights and the 8 input values, then
// does 16 vec4 multiply-adds, written out so that the accumulators keep constant indices (and
// registers). Bindings, tile placement and the epilogue are conv_rows.wgsl's.

// Tile t of the grid (the generated entry point, src/gpu/kernels.rs, calls it for every tile).
fn element(t: u32) {
    let tile = row_tile(t);
    let tm = tile.tm;
    let b = tile.b;
    let iy0 = i32(tile.oy * params.s) - i32(params.p);
    let ix0 = i32(tile.ox0 * params.s) - i32(params.p);
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    let plane = params.h * params.w;
    let ws4 = params.wt_stride / 4u;
    let wbase = weight_base(b);
    var kk = 0u;
    for (var ci = 0u; ci < params.c1; ci++) {
        let x_ci = input_channel(b, ci);
        for (var ky = 0u; ky < params.k; ky++) {
            let iy = iy0 + i32(ky);
            if (iy < 0 || iy >= i32(params.h)) {
                kk += params.k;
                continue;
            }
            let row = x_ci + u32(iy) * params.w;
            for (var kx = 0u; kx < params.k; kx++) {
                let w0 = vec4<f32>(wt[wbase + kk * ws4 + 2u * tm]);
                let w1 = vec4<f32>(wt[wbase + kk * ws4 + 2u * tm + 1u]);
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
    store_row(tile, lo, hi);
}
