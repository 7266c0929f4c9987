// conv3x3.wgsl: a 3x3 convolution of stride S (a constant the registry composes in front: 1 or 2)
// as an implicit GEMM with register tiles and no workgroup memory, for CPU-like adapters. One
// invocation computes 8 output channels x 8 consecutive output pixels of one output row of one
// input batch item. Per input channel and kernel row it loads the 7 S + 3 input values the 8
// windows cover once (zero outside the image) and reuses them for the three kernel columns; per
// kernel column it loads the 8 weights as two vec4 from the transposed weights wt[k][m] and does 16
// vec4 multiply-adds. The loops over kernel columns and pixels are written out, so that every
// accumulator index is a constant and the accumulators stay in registers. The epilogue is
// conv_epilogue.wgsl's.

@group(0) @binding(2) var<storage, read> xs: array<f32>;
@group(0) @binding(3) var<storage, read> wt: array<vec4<f32>>;

const SPAN: u32 = 7u * S + 3u;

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
    let iy0 = i32(oy * S) - i32(params.p);
    let ix0 = i32(ox0 * S) - i32(params.p);
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    var xr: array<f32, SPAN>;
    let plane = params.h * params.w;
    let ws4 = params.wt_stride / 4u;
    for (var ci = 0u; ci < params.c1; ci++) {
        let x_ci = (b * params.c1 + ci) * plane;
        for (var ky = 0u; ky < 3u; ky++) {
            let iy = iy0 + i32(ky);
            if (iy < 0 || iy >= i32(params.h)) {
                continue;
            }
            let row = x_ci + u32(iy) * params.w;
            for (var q = 0u; q < SPAN; q++) {
                let ix = ix0 + i32(q);
                xr[q] = select(0.0, xs[row + u32(max(ix, 0))], ix >= 0 && ix < i32(params.w));
            }
            let k_row = (ci * 3u + ky) * 3u;
            let wa0 = wt[(k_row + 0u) * ws4 + 2u * tm];
            let wb0 = wt[(k_row + 0u) * ws4 + 2u * tm + 1u];
            lo[0] += wa0 * xr[0u * S + 0u]; hi[0] += wb0 * xr[0u * S + 0u];
            lo[1] += wa0 * xr[1u * S + 0u]; hi[1] += wb0 * xr[1u * S + 0u];
            lo[2] += wa0 * xr[2u * S + 0u]; hi[2] += wb0 * xr[2u * S + 0u];
            lo[3] += wa0 * xr[3u * S + 0u]; hi[3] += wb0 * xr[3u * S + 0u];
            lo[4] += wa0 * xr[4u * S + 0u]; hi[4] += wb0 * xr[4u * S + 0u];
            lo[5] += wa0 * xr[5u * S + 0u]; hi[5] += wb0 * xr[5u * S + 0u];
            lo[6] += wa0 * xr[6u * S + 0u]; hi[6] += wb0 * xr[6u * S + 0u];
            lo[7] += wa0 * xr[7u * S + 0u]; hi[7] += wb0 * xr[7u * S + 0u];
            let wa1 = wt[(k_row + 1u) * ws4 + 2u * tm];
            let wb1 = wt[(k_row + 1u) * ws4 + 2u * tm + 1u];
            lo[0] += wa1 * xr[0u * S + 1u]; hi[0] += wb1 * xr[0u * S + 1u];
            lo[1] += wa1 * xr[1u * S + 1u]; hi[1] += wb1 * xr[1u * S + 1u];
            lo[2] += wa1 * xr[2u * S + 1u]; hi[2] += wb1 * xr[2u * S + 1u];
            lo[3] += wa1 * xr[3u * S + 1u]; hi[3] += wb1 * xr[3u * S + 1u];
            lo[4] += wa1 * xr[4u * S + 1u]; hi[4] += wb1 * xr[4u * S + 1u];
            lo[5] += wa1 * xr[5u * S + 1u]; hi[5] += wb1 * xr[5u * S + 1u];
            lo[6] += wa1 * xr[6u * S + 1u]; hi[6] += wb1 * xr[6u * S + 1u];
            lo[7] += wa1 * xr[7u * S + 1u]; hi[7] += wb1 * xr[7u * S + 1u];
            let wa2 = wt[(k_row + 2u) * ws4 + 2u * tm];
            let wb2 = wt[(k_row + 2u) * ws4 + 2u * tm + 1u];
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
