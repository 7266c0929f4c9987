//! Launcher of a C3 block as the GPU runs it: cv1 and cv2 as one stacked convolution whose
//! output `y` is laid out as the block's Concat (`[cv1 | cv2]`); the bottlenecks read cv1's half
//! in place, and the last one writes its result over that half (adding its shortcut there, in
//! place), so `y` becomes `concat(m(cv1(x)), cv2(x))` with no copy and cv3 reads it. One dispatch
//! fewer than the block as written, none for the Concat. Two blocks of one structure (the UTM
//! branches) run each of these steps as one grouped dispatch of both ([`record_pair`]).

use crate::backend::{compose_csp, CspBlock, Dropout, Epilogue};
use crate::error::{Result, UtmError};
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
    let half = |t: &GpuTensor| GpuTensor { id: t.id, shape: [&t.shape[..1], &[c_], &t.shape[2..]].concat(), view: Some(ChannelView { c_total: 2 * c_, c_off: 0, n_off: t.batch_offset() }) };
    let mut a = half(&y);
    let last = blk.m.len().saturating_sub(1);
    for (j, m) in blk.m.iter().enumerate() {
        let h = conv::record(rec, &a, &m.cv1, &Epilogue { dropout: d(3 + 2 * j), residual: None })?;
        let epi = Epilogue { dropout: d(4 + 2 * j), residual: blk.shortcut.then_some(&a) };
        a = if j == last { conv::record_into(rec, &h, &m.cv2, &epi, &y, 0)? } else { conv::record(rec, &h, &m.cv2, &epi)? };
    }
    conv::record(rec, &y, &blk.cv3, &Epilogue { dropout: d(2), residual: None })
}

/// Whether two dropouts can share a grouped dispatch (both absent, or one seed, rate and pass count).
fn compatible(a: Option<Dropout>, b: Option<Dropout>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => (a.seed, a.p.to_bits(), a.passes) == (b.seed, b.p.to_bits(), b.passes),
        _ => false,
    }
}

/// Two C3 blocks of one structure (the UTM branches' layer) with every convolution a grouped
/// dispatch of both; blocks that differ run one after the other.
pub fn record_pair(rec: &mut Recorder, xs: [&GpuTensor; 2], blks: [&CspBlock; 2], drops: [&[Option<Dropout>]; 2]) -> Result<[GpuTensor; 2]> {
    let d = |g: usize, i: usize| drops[g].get(i).copied().flatten();
    let n_convs = 3 + 2 * blks[0].m.len();
    let same = blks[0].m.len() == blks[1].m.len() && blks[0].shortcut == blks[1].shortcut && (0..n_convs).all(|i| compatible(d(0, i), d(1, i)));
    let stacked = [stacked_dropout(blks[0], d(0, 0), d(0, 1)), stacked_dropout(blks[1], d(1, 0), d(1, 1))];
    let (true, [Some(d12a), Some(d12b)]) = (same, stacked) else {
        return Ok([record(rec, xs[0], blks[0], drops[0])?, record(rec, xs[1], blks[1], drops[1])?]);
    };
    let (ea, eb) = (Epilogue { dropout: d12a, residual: None }, Epilogue { dropout: d12b, residual: None });
    let Some([y0, y1]) = conv::record_pair(rec, (xs[0], &blks[0].cv12, &ea), (xs[1], &blks[1].cv12, &eb), None)? else {
        return Ok([record(rec, xs[0], blks[0], drops[0])?, record(rec, xs[1], blks[1], drops[1])?]);
    };
    let lost = || UtmError::Gpu(format!("{}: a grouped C3 step could not be grouped", blks[0].cv1.name));
    let c_ = blks[0].cv1.c2;
    // The whole grouped tensor: both branches' [cv1 | cv2], branch 0's passes first.
    let mut whole_shape = y0.shape.clone();
    whole_shape[0] *= 2;
    let y = GpuTensor { id: y0.id, shape: whole_shape, view: None };
    let half = |t: &GpuTensor| GpuTensor { shape: [&t.shape[..1], &[c_], &t.shape[2..]].concat(), view: Some(ChannelView { c_total: 2 * c_, c_off: 0, n_off: t.batch_offset() }), ..t.clone() };
    let mut a = [half(&y0), half(&y1)];
    let last = blks[0].m.len().saturating_sub(1);
    for j in 0..blks[0].m.len() {
        let (m0, m1) = (&blks[0].m[j], &blks[1].m[j]);
        let (e0, e1) = (Epilogue { dropout: d(0, 3 + 2 * j), residual: None }, Epilogue { dropout: d(1, 3 + 2 * j), residual: None });
        let h = conv::record_pair(rec, (&a[0], &m0.cv1, &e0), (&a[1], &m1.cv1, &e1), None)?.ok_or_else(lost)?;
        let shortcut = blks[0].shortcut;
        let (e0, e1) = (Epilogue { dropout: d(0, 4 + 2 * j), residual: shortcut.then_some(&a[0]) }, Epilogue { dropout: d(1, 4 + 2 * j), residual: shortcut.then_some(&a[1]) });
        let into = (j == last).then_some((&y, 0));
        a = conv::record_pair(rec, (&h[0], &m0.cv2, &e0), (&h[1], &m1.cv2, &e1), into)?.ok_or_else(lost)?;
    }
    let (e0, e1) = (Epilogue { dropout: d(0, 2), residual: None }, Epilogue { dropout: d(1, 2), residual: None });
    conv::record_pair(rec, (&y0, &blks[0].cv3, &e0), (&y1, &blks[1].cv3, &e1), None)?.ok_or_else(lost)
}
