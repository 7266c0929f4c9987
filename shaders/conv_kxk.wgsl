// conv_kxk.wgsl: a K x K convolution of stride S (constants the registry composes in front: 3x3 at
// stride 1 and 2, layer 0's 6x6 at stride 2) as an implicit GEMM with register tiles and no
// workgroup memory, for CPU-like adapters. One invocation computes 8 output channels x 8
// consecutive output pixels of one output row of one input batch item. Per input channel and
// kernel row it loads the 7 S + K input values the 8 windows cover once (zero outside the image)
// and reuses them for the K kernel columns; per kernel column it loads the 8 weights as two vec4
// from the transposed weights wt[k][m] and does 16 vec4 multiply-adds (`column`). The columns are
// called with constant arguments and the pixels written out, so that once the calls are inlined
// every accumulator index is a constant and the accumulators stay in registers (a loop over the
// columns is not unrolled by llvmpipe, and was slower). Bindings, tile placement and the epilogue
// are conv_rows.wgsl's.

const SPAN: u32 = 7u * S + K;

// Kernel column kx of weight row w_row (the weights' first vec4 of this tile) over the row segment xr.
fn column(lo: ptr<function, array<vec4<f32>, 8>>, hi: ptr<function, array<vec4<f32>, 8>>, xr: ptr<function, array<f32, SPAN>>, w_row: u32, ws4: u32, kx: u32) {
    let wa = vec4<f32>(wt[w_row + kx * ws4]);
    let wb = vec4<f32>(wt[w_row + kx * ws4 + 1u]);
    (*lo)[0] += wa * (*xr)[0u * S + kx]; (*hi)[0] += wb * (*xr)[0u * S + kx];
    (*lo)[1] += wa * (*xr)[1u * S + kx]; (*hi)[1] += wb * (*xr)[1u * S + kx];
    (*lo)[2] += wa * (*xr)[2u * S + kx]; (*hi)[2] += wb * (*xr)[2u * S + kx];
    (*lo)[3] += wa * (*xr)[3u * S + kx]; (*hi)[3] += wb * (*xr)[3u * S + kx];
    (*lo)[4] += wa * (*xr)[4u * S + kx]; (*hi)[4] += wb * (*xr)[4u * S + kx];
    (*lo)[5] += wa * (*xr)[5u * S + kx]; (*hi)[5] += wb * (*xr)[5u * S + kx];
    (*lo)[6] += wa * (*xr)[6u * S + kx]; (*hi)[6] += wb * (*xr)[6u * S + kx];
    (*lo)[7] += wa * (*xr)[7u * S + kx]; (*hi)[7] += wb * (*xr)[7u * S + kx];
}

// Tile t of the grid (the generated entry point, src/gpu/kernels.rs, calls it for every tile).
fn element(t: u32) {
    let tile = row_tile(t);
    let tm = tile.tm;
    let b = tile.b;
    let iy0 = i32(tile.oy * S) - i32(params.p);
    let ix0 = i32(tile.ox0 * S) - i32(params.p);
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    var xr: array<f32, SPAN>;
    let ws4 = params.wt_stride / 4u;
    let wbase = weight_base(b);
    for (var ci = 0u; ci < params.c1; ci++) {
        let x_ci = input_channel(b, ci);
        for (var ky = 0u; ky < K; ky++) {
            let iy = iy0 + i32(ky);
            if (iy < 0 || iy >= i32(params.h)) {
                continue;
            }
            let row = x_ci + u32(iy) * params.w;
            for (var q = 0u; q < SPAN; q++) {
                xr[q] = row_value(row, ix0 + i32(q));
            }
            let w_row = wbase + (ci * K + ky) * K * ws4 + 2u * tm;
            column(&lo, &hi, &xr, w_row, ws4, 0u);
            column(&lo, &hi, &xr, w_row, ws4, 1u);
            column(&lo, &hi, &xr, w_row, ws4, 2u);
            if (K == 6u) {
                column(&lo, &hi, &xr, w_row, ws4, 3u);
                column(&lo, &hi, &xr, w_row, ws4, 4u);
                column(&lo, &hi, &xr, w_row, ws4, 5u);
            }
        }
    }
    store_row(tile, lo, hi);
}
