// matmul.wgsl: plain C = A * B (row-major, A M x K, B K x N), the yardstick the convolution is
// measured against. Same tiling as conv2d.wgsl: a 64 x 64 tile of C per workgroup, 4 x 4 per
// invocation, 16-deep slices of A and B staged in workgroup memory.

struct Params {
    m: u32,
    n: u32,
    k: u32,
    tiles_n: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> c: array<f32>;

var<workgroup> a_tile: array<f32, 1024>;
var<workgroup> b_tile: array<f32, 1024>;

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_id) lid: vec3<u32>) {
    let g = group_index(wid, nwg);
    let tn = g % params.tiles_n;
    let tm = g / params.tiles_n;
    if (tm * 64u >= params.m) {
        return;
    }
    let t = lid.y * 16u + lid.x;
    var acc: array<f32, 16>;
    for (var i = 0u; i < 16u; i++) {
        acc[i] = 0.0;
    }
    for (var k0 = 0u; k0 < params.k; k0 += 16u) {
        for (var e = 0u; e < 4u; e++) {
            let idx = t + e * 256u;
            let kk = idx / 64u;
            let mm = idx % 64u;
            let row = tm * 64u + mm;
            let kg = k0 + kk;
            a_tile[kk * 64u + mm] = select(0.0, a[row * params.k + kg], row < params.m && kg < params.k);
            let col = tn * 64u + mm;
            b_tile[kk * 64u + mm] = select(0.0, b[kg * params.n + col], col < params.n && kg < params.k);
        }
        workgroupBarrier();
        for (var kk = 0u; kk < 16u; kk++) {
            var av: array<f32, 4>;
            var bv: array<f32, 4>;
            for (var i = 0u; i < 4u; i++) {
                av[i] = a_tile[kk * 64u + lid.y + 16u * i];
                bv[i] = b_tile[kk * 64u + lid.x + 16u * i];
            }
            for (var i = 0u; i < 4u; i++) {
                for (var j = 0u; j < 4u; j++) {
                    acc[i * 4u + j] += av[i] * bv[j];
                }
            }
        }
        workgroupBarrier();
    }
    for (var i = 0u; i < 4u; i++) {
        let row = tm * 64u + lid.y + 16u * i;
        for (var j = 0u; j < 4u; j++) {
            let col = tn * 64u + lid.x + 16u * j;
            if (row < params.m && col < params.n) {
                c[row * params.n + col] = acc[i * 4u + j];
            }
        }
    }
}
