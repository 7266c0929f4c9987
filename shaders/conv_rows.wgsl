// conv_rows.wgsl: composed after conv_epilogue.wgsl before the register-tiled kernels whose
// invocation computes 8 output channels x 8 consecutive pixels of one output row (conv2d_reg.wgsl,
// conv_kxk.wgsl): their input and weight bindings, where a tile lies, reading an input row with the
// zero padding, and the epilogue of a whole tile. Their entry point (REG_WG invocations a
// workgroup, one per tile) is generated in src/gpu/kernels.rs.

@group(0) @binding(2) var<storage, read> xs: array<act>;
// Transposed weights wt[k][m], m padded with zeros to wt_stride (a multiple of 8), read as vec4.
@group(0) @binding(3) var<storage, read> wt: array<wgt4>;

// Where one invocation's tile lies: input batch item, channel tile, output row, first column.
struct RowTile {
    b: u32,
    tm: u32,
    oy: u32,
    ox0: u32,
}

// Tile `t` of the grid: each output row holds ceil(ow / 8) pixel tiles.
fn row_tile(t: u32) -> RowTile {
    let g = tile_of(t);
    let per_row = (params.ow + 7u) / 8u;
    let oy = g.x / per_row;
    return RowTile(g.z, g.y, oy, (g.x - oy * per_row) * 8u);
}

// Input value at column ix of the row starting at `row`, 0 outside the image.
fn row_value(row: u32, ix: i32) -> f32 {
    return select(0.0, f32(xs[row + u32(max(ix, 0))]), ix >= 0 && ix < i32(params.w));
}

// The epilogue of a tile: lo[j] holds channels tm * 8 .. + 4 of pixel ox0 + j, hi[j] the next four.
// Every index is a constant, so the caller's accumulators stay in registers once this is inlined.
fn store_row(tile: RowTile, lo: array<vec4<f32>, 8>, hi: array<vec4<f32>, 8>) {
    let passes = pass_range(tile.b);
    let m0 = tile.tm * 8u;
    let n0 = tile.oy * params.ow + tile.ox0;
    let n_end = tile.oy * params.ow + params.ow;
    for (var pass_i = passes.x; pass_i < passes.y; pass_i++) {
        let key = pass_key(pass_i);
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
