// conv1x1.wgsl: a 1x1 stride-1 convolution as a plain GEMM, out[m, n] = sum_k W[m, k] X[k, n], for
// planes whose pixel count is a multiple of 4, with register tiles and vec4 loads on both sides and
// no workgroup memory. One invocation computes 8 output channels x 8 pixels of one input batch
// item: per input channel k it loads the 8 weights as two vec4 from the transposed weights wt[k][m]
// (m padded to wt_stride) and 8 pixels as two vec4, then does 16 vec4 multiply-adds. The epilogue
// is conv_epilogue.wgsl's.

@group(0) @binding(2) var<storage, read> xs: array<act4>;
@group(0) @binding(3) var<storage, read> wt: array<wgt4>;

// Tile t of the grid (the generated entry point, src/gpu/kernels.rs, calls it for every tile).
fn element(t: u32) {
    let g = tile_of(t);
    let tn = g.x;
    let tm = g.y;
    let b = g.z;
    let npix = params.oh * params.ow;
    let np4 = npix / 4u;
    // The second vec4 of the last tile may lie past the plane: it reads the first one again.
    let q0 = 2u * tn;
    let q1 = min(2u * tn + 1u, np4 - 1u);
    let ws4 = params.wt_stride / 4u;
    let wbase = weight_base(b);
    var lo: array<vec4<f32>, 8>;
    var hi: array<vec4<f32>, 8>;
    var x_at = input_channel(b, 0u) / 4u;
    for (var k = 0u; k < params.c1; k++) {
        let x0 = vec4<f32>(xs[x_at + q0]);
        let x1 = vec4<f32>(xs[x_at + q1]);
        x_at += np4;
        let wa = vec4<f32>(wt[wbase + k * ws4 + 2u * tm]);
        let wb = vec4<f32>(wt[wbase + k * ws4 + 2u * tm + 1u]);
        lo[0] += wa.x * x0; hi[0] += wa.x * x1;
        lo[1] += wa.y * x0; hi[1] += wa.y * x1;
        lo[2] += wa.z * x0; hi[2] += wa.z * x1;
        lo[3] += wa.w * x0; hi[3] += wa.w * x1;
        lo[4] += wb.x * x0; hi[4] += wb.x * x1;
        lo[5] += wb.y * x0; hi[5] += wb.y * x1;
        lo[6] += wb.z * x0; hi[6] += wb.z * x1;
        lo[7] += wb.w * x0; hi[7] += wb.w * x1;
    }
    let passes = pass_range(b);
    let m0 = tm * 8u;
    let n0 = tn * 8u;
    for (var pass_i = passes.x; pass_i < passes.y; pass_i++) {
        let key = pass_key(pass_i);
        store4(key, pass_i, m0 + 0u, n0, lo[0], npix);
        store4(key, pass_i, m0 + 0u, n0 + 4u, hi[0], npix);
        store4(key, pass_i, m0 + 1u, n0, lo[1], npix);
        store4(key, pass_i, m0 + 1u, n0 + 4u, hi[1], npix);
        store4(key, pass_i, m0 + 2u, n0, lo[2], npix);
        store4(key, pass_i, m0 + 2u, n0 + 4u, hi[2], npix);
        store4(key, pass_i, m0 + 3u, n0, lo[3], npix);
        store4(key, pass_i, m0 + 3u, n0 + 4u, hi[3], npix);
        store4(key, pass_i, m0 + 4u, n0, lo[4], npix);
        store4(key, pass_i, m0 + 4u, n0 + 4u, hi[4], npix);
        store4(key, pass_i, m0 + 5u, n0, lo[5], npix);
        store4(key, pass_i, m0 + 5u, n0 + 4u, hi[5], npix);
        store4(key, pass_i, m0 + 6u, n0, lo[6], npix);
        store4(key, pass_i, m0 + 6u, n0 + 4u, hi[6], npix);
        store4(key, pass_i, m0 + 7u, n0, lo[7], npix);
        store4(key, pass_i, m0 + 7u, n0 + 4u, hi[7], npix);
    }
}
