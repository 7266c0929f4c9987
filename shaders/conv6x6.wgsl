// conv6x6.wgsl: layer 0's 6x6 stride-2 convolution (the branches read one input channel each) as
// an implicit GEMM with register tiles and no workgroup memory, in the style of conv3x3.wgsl: one
// invocation computes 8 output channels x 8 consecutive output pixels of one output row; per input
// channel and kernel row it loads the 7 * 2 + 6 = 20 input values the 8 windows cover once (zero
// outside the image) and reuses them for the six kernel columns, each of which loads the 8
// weights as two vec4 from the transposed weights wt[k][m] and does 16 vec4 multiply-adds. The
// six columns and eight pixels are written out so every index is a constant. Bindings, tile
// placement and the epilogue are conv_rows.wgsl's.

const S: u32 = 2u;
const SPAN: u32 = 7u * S + 6u;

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
        for (var ky = 0u; ky < 6u; ky++) {
            let iy = iy0 + i32(ky);
            if (iy < 0 || iy >= i32(params.h)) {
                continue;
            }
            let row = x_ci + u32(iy) * params.w;
            for (var q = 0u; q < SPAN; q++) {
                xr[q] = row_value(row, ix0 + i32(q));
            }
            let k_row = (ci * 6u + ky) * 6u;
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
            let wa3 = vec4<f32>(wt[wbase + (k_row + 3u) * ws4 + 2u * tm]);
            let wb3 = vec4<f32>(wt[wbase + (k_row + 3u) * ws4 + 2u * tm + 1u]);
            lo[0] += wa3 * xr[0u * S + 3u]; hi[0] += wb3 * xr[0u * S + 3u];
            lo[1] += wa3 * xr[1u * S + 3u]; hi[1] += wb3 * xr[1u * S + 3u];
            lo[2] += wa3 * xr[2u * S + 3u]; hi[2] += wb3 * xr[2u * S + 3u];
            lo[3] += wa3 * xr[3u * S + 3u]; hi[3] += wb3 * xr[3u * S + 3u];
            lo[4] += wa3 * xr[4u * S + 3u]; hi[4] += wb3 * xr[4u * S + 3u];
            lo[5] += wa3 * xr[5u * S + 3u]; hi[5] += wb3 * xr[5u * S + 3u];
            lo[6] += wa3 * xr[6u * S + 3u]; hi[6] += wb3 * xr[6u * S + 3u];
            lo[7] += wa3 * xr[7u * S + 3u]; hi[7] += wb3 * xr[7u * S + 3u];
            let wa4 = vec4<f32>(wt[wbase + (k_row + 4u) * ws4 + 2u * tm]);
            let wb4 = vec4<f32>(wt[wbase + (k_row + 4u) * ws4 + 2u * tm + 1u]);
            lo[0] += wa4 * xr[0u * S + 4u]; hi[0] += wb4 * xr[0u * S + 4u];
            lo[1] += wa4 * xr[1u * S + 4u]; hi[1] += wb4 * xr[1u * S + 4u];
            lo[2] += wa4 * xr[2u * S + 4u]; hi[2] += wb4 * xr[2u * S + 4u];
            lo[3] += wa4 * xr[3u * S + 4u]; hi[3] += wb4 * xr[3u * S + 4u];
            lo[4] += wa4 * xr[4u * S + 4u]; hi[4] += wb4 * xr[4u * S + 4u];
            lo[5] += wa4 * xr[5u * S + 4u]; hi[5] += wb4 * xr[5u * S + 4u];
            lo[6] += wa4 * xr[6u * S + 4u]; hi[6] += wb4 * xr[6u * S + 4u];
            lo[7] += wa4 * xr[7u * S + 4u]; hi[7] += wb4 * xr[7u * S + 4u];
            let wa5 = vec4<f32>(wt[wbase + (k_row + 5u) * ws4 + 2u * tm]);
            let wb5 = vec4<f32>(wt[wbase + (k_row + 5u) * ws4 + 2u * tm + 1u]);
            lo[0] += wa5 * xr[0u * S + 5u]; hi[0] += wb5 * xr[0u * S + 5u];
            lo[1] += wa5 * xr[1u * S + 5u]; hi[1] += wb5 * xr[1u * S + 5u];
            lo[2] += wa5 * xr[2u * S + 5u]; hi[2] += wb5 * xr[2u * S + 5u];
            lo[3] += wa5 * xr[3u * S + 5u]; hi[3] += wb5 * xr[3u * S + 5u];
            lo[4] += wa5 * xr[4u * S + 5u]; hi[4] += wb5 * xr[4u * S + 5u];
            lo[5] += wa5 * xr[5u * S + 5u]; hi[5] += wb5 * xr[5u * S + 5u];
            lo[6] += wa5 * xr[6u * S + 5u]; hi[6] += wb5 * xr[6u * S + 5u];
            lo[7] += wa5 * xr[7u * S + 5u]; hi[7] += wb5 * xr[7u * S + 5u];
        }
    }
    store_row(tile, lo, hi);
}
