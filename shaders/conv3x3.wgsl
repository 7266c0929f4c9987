// conv3x3.wgsl: a 3x3 convolution of stride S (a constant the registry composes in front: 1 or 2)
// as an implicit GEMM with register tiles and no workgroup memory, for CPU-like adapters. One
// invocation computes 8 output channels x 8 consecutive output pixels of one output row of one
// input batch item. Per input channel and kernel row it loads the 7 S + 3 input values the 8
// windows cover once (zero outside the image) and reuses them for the three kernel columns; per
// kernel column it loads the 8 weights as two vec4 from the transposed weights wt[k][m] and does 16
// vec4 multiply-adds. The loops over kernel columns and pixels are written out, so that every
// accumulator index is a constant and the accumulators stay in registers. Bindings, tile placement
// and the epilogue are conv_rows.wgsl's.

const SPAN: u32 = 7u * S + 3u;

@compute @workgroup_size(REG_WG, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let t = group_index(wid, nwg) * REG_WG + li;
    if (t >= params.total) {
        return;
    }
    let tile = row_tile(t);
    let tm = tile.tm;
    let b = tile.b;
    let iy0 = i32(tile.oy * S) - i32(params.p);
    let ix0 = i32(tile.ox0 * S) - i32(params.p);
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    var xr: array<f32, SPAN>;
    let plane = params.h * params.w;
    let ws4 = params.wt_stride / 4u;
    let wbase = weight_base(b);
    for (var ci = 0u; ci < params.c1; ci++) {
        let x_ci = input_channel(b, ci);
        for (var ky = 0u; ky < 3u; ky++) {
            let iy = iy0 + i32(ky);
            if (iy < 0 || iy >= i32(params.h)) {
                continue;
            }
            let row = x_ci + u32(iy) * params.w;
            for (var q = 0u; q < SPAN; q++) {
                xr[q] = row_value(row, ix0 + i32(q));
            }
            let k_row = (ci * 3u + ky) * 3u;
            let wa0 = vec4<f32>(wt[wbase + (k_row + 0u) * ws4 + 2u * tm]);
            let wb0 = vec4<f32>(wt[wbase + (k_row + 0u) * ws4 + 2u * tm + 1u]);
            lo[0] += wa0 * xr[0u * S + 0u]; hi[0] += wb0 * xr[0u * S + 0u];
            lo[1] += wa0 * xr[1u * S + 0u]; hi[1] += wb0 * xr[1u * S + 0u];
            lo[2] += wa0 * xr[2u * S + 0u]; hi[2] += wb0 * xr[2u * S + 0u];
            lo[3] += wa0 * xr[3u * S + 0u]; hi[3] += wb0 * xr[3u * S + 0u];
            lo[4] += wa0 * xr[4u * S + 0u]; hi[4] += wb0 * xr[4u * S + 0u];
            lo[5] += wa0 * xr[5u * S + 0u]; hi[5] += wb0 * xr[5u * S + 0u];
            lo[6] += wa0 * xr[6u * S + 0u]; hi[6] += wb0 * xr[6u * S + 0u];
            lo[7] += wa0 * xr[7u * S + 0u]; hi[7] += wb0 * xr[7u * S + 0u];
            let wa1 = vec4<f32>(wt[wbase + (k_row + 1u) * ws4 + 2u * tm]);
            let wb1 = vec4<f32>(wt[wbase + (k_row + 1u) * ws4 + 2u * tm + 1u]);
            lo[0] += wa1 * xr[0u * S + 1u]; hi[0] += wb1 * xr[0u * S + 1u];
            lo[1] += wa1 * xr[1u * S + 1u]; hi[1] += wb1 * xr[1u * S + 1u];
            lo[2] += wa1 * xr[2u * S + 1u]; hi[2] += wb1 * xr[2u * S + 1u];
            lo[3] += wa1 * xr[3u * S + 1u]; hi[3] += wb1 * xr[3u * S + 1u];
            lo[4] += wa1 * xr[4u * S + 1u]; hi[4] += wb1 * xr[4u * S + 1u];
            lo[5] += wa1 * xr[5u * S + 1u]; hi[5] += wb1 * xr[5u * S + 1u];
            lo[6] += wa1 * xr[6u * S + 1u]; hi[6] += wb1 * xr[6u * S + 1u];
            lo[7] += wa1 * xr[7u * S + 1u]; hi[7] += wb1 * xr[7u * S + 1u];
            let wa2 = vec4<f32>(wt[wbase + (k_row + 2u) * ws4 + 2u * tm]);
            let wb2 = vec4<f32>(wt[wbase + (k_row + 2u) * ws4 + 2u * tm + 1u]);
            lo[0] += wa2 * xr[0u * S + 2u]; hi[0] += wb2 * xr[0u * S + 2u];
            lo[1] += wa2 * xr[1u * S + 2u]; hi[1] += wb2 * xr[1u * S + 2u];
            lo[2] += wa2 * xr[2u * S + 2u]; hi[2] += wb2 * xr[2u * S + 2u];
            lo[3] += wa2 * xr[3u * S + 2u]; hi[3] += wb2 * xr[3u * S + 2u];
            lo[4] += wa2 * xr[4u * S + 2u]; hi[4] += wb2 * xr[4u * S + 2u];
            lo[5] += wa2 * xr[5u * S + 2u]; hi[5] += wb2 * xr[5u * S + 2u];
            lo[6] += wa2 * xr[6u * S + 2u]; hi[6] += wb2 * xr[6u * S + 2u];
            lo[7] += wa2 * xr[7u * S + 2u]; hi[7] += wb2 * xr[7u * S + 2u];
        }
    }
    store_row(tile, lo, hi);
}
