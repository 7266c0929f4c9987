// copy_channels.wgsl: one invocation per output element copies channels [c0, c0 + c) of a source
// (batch 1 broadcast over the passes, or one item per pass) into channels [off, off + c) of the
// destination: channel take, and Concat into its slice of the output.

struct Params {
    len: u32,       // n * c * plane: the elements written
    plane: u32,
    c: u32,         // channels copied
    c_src: u32,     // channels of the source
    c0: u32,        // first source channel
    c_dst: u32,     // channels of the destination
    off: u32,       // first destination channel
    src_batch: u32, // 1: broadcast, else per pass
    src_n_off: u32, // first batch item of the source (a view)
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<act>;
@group(0) @binding(2) var<storage, read_write> dst: array<act>;

// The element count; the generated entry point (src/gpu/kernels.rs) calls `element` for each
// index below it.
fn element_count() -> u32 {
    return params.len;
}

fn element(i: u32) {
    let e = i % params.plane;
    let c = (i / params.plane) % params.c;
    let n = i / (params.plane * params.c);
    let ns = select(n, 0u, params.src_batch == 1u) + params.src_n_off;
    dst[((n * params.c_dst) + params.off + c) * params.plane + e] = src[((ns * params.c_src) + params.c0 + c) * params.plane + e];
}
