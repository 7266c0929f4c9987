// conv2d.wgsl: convolution as an implicit GEMM, out[b, m, n] = sum_k W[m, k] * X[b, k, n], with
// m an output channel, n = oy * ow + ox an output pixel and k = (ci * K + ky) * K + kx. One workgroup
// computes a 64 x 64 tile of (m, n) for one input batch item; each of its 16 x 16 invocations
// accumulates 4 x 4 outputs (rows ty + 16 i, columns tx + 16 j), staging 16-deep slices of W and of the
// on-the-fly im2col of X in workgroup memory (the tiling discrete GPUs favour). The epilogue is
// conv_epilogue.wgsl's.

@group(0) @binding(2) var<storage, read> xs: array<act>;
@group(0) @binding(3) var<storage, read> weight: array<wgt>;

const TM: u32 = 64u;
const TN: u32 = 64u;
const TK: u32 = 16u;

var<workgroup> a_tile: array<f32, 1024>; // [TK][TM]
var<workgroup> b_tile: array<f32, 1024>; // [TK][TN]

// Input value of im2col row `kk` for an output pixel whose window starts at (iy0, ix0).
fn load_x(base: u32, kk: u32, iy0: i32, ix0: i32) -> f32 {
    let kk2 = params.k * params.k;
    let ci = kk / kk2;
    let r = kk - ci * kk2;
    let ky = r / params.k;
    let kx = r - ky * params.k;
    let iy = iy0 + i32(ky);
    let ix = ix0 + i32(kx);
    if (iy < 0 || ix < 0 || iy >= i32(params.h) || ix >= i32(params.w)) {
        return 0.0;
    }
    return f32(xs[base + (ci * params.h + u32(iy)) * params.w + u32(ix)]);
}

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>) {
    let g = group_index(wid, nwg);
    if (g >= params.total) {
        return;
    }
    let tile = tile_of(g);
    let tn = tile.x;
    let tm = tile.y;
    let b = tile.z;
    let kdim = params.c1 * params.k * params.k;
    let npix = params.oh * params.ow;
    let t = lid.y * 16u + lid.x;
    // Every tile load of this invocation is for the same output pixel (256 is a multiple of TN):
    // its window origin is computed once.
    let n_load = tn * TN + t % TN;
    let oy = n_load / params.ow;
    let ox = n_load - oy * params.ow;
    let iy0 = i32(oy * params.s) - i32(params.p);
    let ix0 = i32(ox * params.s) - i32(params.p);
    let x_base = input_channel(b, 0u);
    let wbase = weight_base(b);
    var acc: array<f32, 16>;
    for (var i = 0u; i < 16u; i++) {
        acc[i] = 0.0;
    }
    for (var k0 = 0u; k0 < kdim; k0 += TK) {
        // 1024 values of each tile, 4 per invocation.
        for (var e = 0u; e < 4u; e++) {
            let idx = t + e * 256u;
            let kk = idx / TM;
            let mm = idx % TM;
            let m = tm * TM + mm;
            let kg = k0 + kk;
            var av = 0.0;
            if (m < params.c2 && kg < kdim) {
                av = f32(weight[wbase + m * kdim + kg]);
            }
            a_tile[kk * TM + mm] = av;
            let nn = idx % TN;
            var bv = 0.0;
            if (n_load < npix && kg < kdim) {
                bv = load_x(x_base, kg, iy0, ix0);
            }
            b_tile[kk * TN + nn] = bv;
        }
        workgroupBarrier();
        for (var kk = 0u; kk < TK; kk++) {
            var av: array<f32, 4>;
            var bv: array<f32, 4>;
            for (var i = 0u; i < 4u; i++) {
                av[i] = a_tile[kk * TM + lid.y + 16u * i];
                bv[i] = b_tile[kk * TN + lid.x + 16u * i];
            }
            for (var i = 0u; i < 4u; i++) {
                for (var j = 0u; j < 4u; j++) {
                    acc[i * 4u + j] += av[i] * bv[j];
                }
            }
        }
        workgroupBarrier();
    }
    let passes = pass_range(b);
    for (var pass_i = passes.x; pass_i < passes.y; pass_i++) {
        let key = pass_key(pass_i);
        for (var i = 0u; i < 4u; i++) {
            let m = tm * TM + lid.y + 16u * i;
            for (var j = 0u; j < 4u; j++) {
                let n = tn * TN + lid.x + 16u * j;
                if (m < params.c2 && n < npix) {
                    store(key, pass_i, m, n, acc[i * 4u + j]);
                }
            }
        }
    }
}
