// matmul_reg.wgsl: plain C = A * B (row-major, A M x K, B K x N with N a multiple of 4) with
// register tiles and no workgroup memory, the style CPU-like adapters favour: one invocation
// computes ROWS rows x 8 columns, reading B and writing C as vec4. ROWS (4 or 8) is composed
// before this file. With matmul.wgsl (workgroup-memory tiles) it is the yardstick the
// convolutions are compared with.

struct Params {
    m: u32,
    n: u32,
    k: u32,
    tiles_n: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> c: array<vec4<f32>>;

@compute @workgroup_size(REG_WG, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let t = group_index(wid, nwg) * REG_WG + li;
    let tn = t % params.tiles_n;
    let row0 = (t / params.tiles_n) * ROWS;
    if (row0 >= params.m) {
        return;
    }
    let n4 = params.n / 4u;
    // The second vec4 of the last tile may lie past the row: it reads the first one again.
    let q0 = 2u * tn;
    let q1 = min(q0 + 1u, n4 - 1u);
    var lo: array<vec4<f32>, ROWS>;
    var hi: array<vec4<f32>, ROWS>;
    for (var kk = 0u; kk < params.k; kk++) {
        let b0 = b[kk * n4 + q0];
        let b1 = b[kk * n4 + q1];
        for (var i = 0u; i < ROWS; i++) {
            let av = a[min(row0 + i, params.m - 1u) * params.k + kk];
            lo[i] += av * b0;
            hi[i] += av * b1;
        }
    }
    for (var i = 0u; i < ROWS; i++) {
        let r = row0 + i;
        if (r < params.m) {
            c[r * n4 + q0] = lo[i];
            if (q0 + 1u < n4) {
                c[r * n4 + q0 + 1u] = hi[i];
            }
        }
    }
}
