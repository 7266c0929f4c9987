//! Launcher of a C3 block as the GPU runs it: cv1 and cv2 as one stacked convolution whose
//! output `y` is laid out as the block's Concat (`[cv1 | cv2]`); the bottlenecks read cv1's half
//! in place, and the last one writes its result over that half (adding its shortcut there, in
//! place), so `y` becomes `concat(m(cv1(x)), cv2(x))` with no copy and cv3 reads it. One dispatch
//! fewer than the block as written, none for the Concat.

use crate::backend::{compose_csp, CspBlock, Dropout, Epilogue};
use crate::error::Result;
use crate::gpu::conv;
use crate::gpu::recorder::{ChannelView, GpuTensor, Recorder};

/// The dropout of the stacked cv1 + cv2: cv1's, with cv2's stream from cv2's first channel on.
/// `None` inside: both without dropout; `None` outside: they cannot be stacked (one has dropout).
fn stacked_dropout(blk: &CspBlock, d1: Option<Dropout>, d2: Option<Dropout>) -> Option<Option<Dropout>> {
    match (d1, d2) {
        (None, None) => Some(None),
        (Some(a), Some(b)) if (a.seed, a.branch, a.p, a.passes) == (b.seed, b.branch, b.p, b.passes) => {
            Some(Some(Dropout { then: Some((blk.cv1.c2, b.conv)), ..a }))
        }
        _ => None,
    }
}

pub fn record(rec: &mut Recorder, xs: &GpuTensor, blk: &CspBlock, drops: &[Option<Dropout>]) -> Result<GpuTensor> {
    let d = |i: usize| drops.get(i).copied().flatten();
    let Some(d12) = stacked_dropout(blk, d(0), d(1)) else {
        return compose_csp(rec, xs, blk, drops);
    };
    let c_ = blk.cv1.c2;
    let y = conv::record(rec, xs, &blk.cv12, &Epilogue { dropout: d12, residual: None })?;
    let half = |t: &GpuTensor| GpuTensor { id: t.id, shape: [&t.shape[..1], &[c_], &t.shape[2..]].concat(), view: Some(ChannelView { c_total: 2 * c_, c_off: 0 }) };
    let mut a = half(&y);
    let last = blk.m.len().saturating_sub(1);
    for (j, m) in blk.m.iter().enumerate() {
        let h = conv::record(rec, &a, &m.cv1, &Epilogue { dropout: d(3 + 2 * j), residual: None })?;
        let epi = Epilogue { dropout: d(4 + 2 * j), residual: blk.shortcut.then_some(&a) };
        a = if j == last { conv::record_into(rec, &h, &m.cv2, &epi, &y, 0)? } else { conv::record(rec, &h, &m.cv2, &epi)? };
    }
    conv::record(rec, &y, &blk.cv3, &Epilogue { dropout: d(2), residual: None })
}
