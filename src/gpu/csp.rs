//! Launcher of a C3 block as the GPU runs it: cv1 and cv2 as one stacked convolution
//! ([`rewrite::stack_cv12`]) whose output `y` is laid out as the block's Concat (`[cv1 | cv2]`);
//! the bottlenecks read cv1's half in place, and the last one writes its result over that half
//! (adding its shortcut there, in place), so `y` becomes `concat(m(cv1(x)), cv2(x))` with no copy
//! and cv3 reads it. One dispatch fewer than the block as written, none for the Concat. Two
//! blocks of one structure (the UTM branches) run each of these steps as one grouped dispatch of
//! both ([`record_pair`]). Blocks whose cv1 and cv2 cannot be stacked return None: the model
//! composes them.

use crate::backend::rewrite::{self, StackedDropout};
use crate::backend::{Conv2d, CspBlock, Dropout, Epilogue};
use crate::error::{Result, UtmError};
use crate::gpu::conv::{self, ConvCall, SecondStream};
use crate::gpu::recorder::{ChannelView, GpuTensor, Recorder};

/// The stacked convolution's epilogue and second stream.
fn stacked_epilogue(d: Option<StackedDropout>) -> (Epilogue<'static, GpuTensor>, Option<SecondStream>) {
    let epi = Epilogue { dropout: d.map(|d| d.first), residual: None };
    (epi, d.map(|d| SecondStream { split: d.split, conv: d.second_conv }))
}

/// The `cv1` half of a stacked output `t` (channels `0..c_`).
fn first_half(t: &GpuTensor, c_: usize) -> GpuTensor {
    GpuTensor {
        id: t.id,
        shape: [&t.shape[..1], &[c_], &t.shape[2..]].concat(),
        view: Some(ChannelView { c_total: 2 * c_, c_off: 0, n_off: t.batch_offset() }),
    }
}

/// One C3 block, or None where its cv1 and cv2 cannot be stacked (their dropouts differ).
pub fn record(rec: &mut Recorder, xs: &GpuTensor, blk: &CspBlock, drops: &[Option<Dropout>]) -> Result<Option<GpuTensor>> {
    let d = |i: usize| drops.get(i).copied().flatten();
    let Some((cv12, d12)) = rewrite::stack_cv12(blk, d(0), d(1)) else { return Ok(None) };
    let (epi, second) = stacked_epilogue(d12);
    let y = conv::record_call(rec, ConvCall { xs, conv: &cv12, epi: &epi, second })?;
    let mut a = first_half(&y, blk.cv1.c2);
    let last = blk.m.len().saturating_sub(1);
    for (j, m) in blk.m.iter().enumerate() {
        let h = conv::record(rec, &a, &m.cv1, &Epilogue { dropout: d(3 + 2 * j), residual: None })?;
        let epi = Epilogue { dropout: d(4 + 2 * j), residual: blk.shortcut.then_some(&a) };
        let call = ConvCall::new(&h, &m.cv2, &epi);
        a = if j == last { conv::record_into(rec, call, &y, 0)? } else { conv::record_call(rec, call)? };
    }
    conv::record(rec, &y, &blk.cv3, &Epilogue { dropout: d(2), residual: None }).map(Some)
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
/// dispatch of both; blocks that differ run one after the other. None where a block cannot be
/// stacked.
pub fn record_pair(rec: &mut Recorder, xs: [&GpuTensor; 2], blks: [&CspBlock; 2], drops: [&[Option<Dropout>]; 2]) -> Result<Option<[GpuTensor; 2]>> {
    let d = |g: usize, i: usize| drops[g].get(i).copied().flatten();
    let n_convs = 3 + 2 * blks[0].m.len();
    let same = blks[0].m.len() == blks[1].m.len() && blks[0].shortcut == blks[1].shortcut && (0..n_convs).all(|i| compatible(d(0, i), d(1, i)));
    let stacked = [rewrite::stack_cv12(blks[0], d(0, 0), d(0, 1)), rewrite::stack_cv12(blks[1], d(1, 0), d(1, 1))];
    let one_by_one = |rec: &mut Recorder| -> Result<Option<[GpuTensor; 2]>> {
        match (record(rec, xs[0], blks[0], drops[0])?, record(rec, xs[1], blks[1], drops[1])?) {
            (Some(a), Some(b)) => Ok(Some([a, b])),
            _ => Err(UtmError::Internal(format!("{}: a C3 pair ran half stacked", blks[0].cv1.name))),
        }
    };
    let [Some((cv12a, d12a)), Some((cv12b, d12b))] = stacked else { return Ok(None) };
    if !same {
        return one_by_one(rec);
    }
    let ((ea, sa), (eb, sb)) = (stacked_epilogue(d12a), stacked_epilogue(d12b));
    let (ca, cb) = (ConvCall { xs: xs[0], conv: &cv12a, epi: &ea, second: sa }, ConvCall { xs: xs[1], conv: &cv12b, epi: &eb, second: sb });
    let Some([y0, y1]) = conv::record_pair(rec, ca, cb, None)? else { return one_by_one(rec) };
    grouped_rest(rec, blks, d, [y0, y1]).map(Some)
}

/// The bottlenecks and cv3 of two grouped blocks whose stacked outputs are `y`.
fn grouped_rest(rec: &mut Recorder, blks: [&CspBlock; 2], d: impl Fn(usize, usize) -> Option<Dropout>, [y0, y1]: [GpuTensor; 2]) -> Result<[GpuTensor; 2]> {
    let lost = || UtmError::Internal(format!("{}: a grouped C3 step could not be grouped", blks[0].cv1.name));
    let c_ = blks[0].cv1.c2;
    // The whole grouped tensor: both branches' [cv1 | cv2], branch 0's passes first.
    let mut whole_shape = y0.shape.clone();
    whole_shape[0] *= 2;
    let y = GpuTensor { id: y0.id, shape: whole_shape, view: None };
    let mut a = [first_half(&y0, c_), first_half(&y1, c_)];
    let last = blks[0].m.len().saturating_sub(1);
    let pair = |rec: &mut Recorder, xs: [&GpuTensor; 2], convs: [&Conv2d; 2], epis: [&Epilogue<'_, GpuTensor>; 2], into| {
        conv::record_pair(rec, ConvCall::new(xs[0], convs[0], epis[0]), ConvCall::new(xs[1], convs[1], epis[1]), into)?.ok_or_else(lost)
    };
    for j in 0..blks[0].m.len() {
        let (m0, m1) = (&blks[0].m[j], &blks[1].m[j]);
        let (e0, e1) = (Epilogue { dropout: d(0, 3 + 2 * j), residual: None }, Epilogue { dropout: d(1, 3 + 2 * j), residual: None });
        let h = pair(rec, [&a[0], &a[1]], [&m0.cv1, &m1.cv1], [&e0, &e1], None)?;
        let shortcut = blks[0].shortcut;
        let (e0, e1) = (
            Epilogue { dropout: d(0, 4 + 2 * j), residual: shortcut.then_some(&a[0]) },
            Epilogue { dropout: d(1, 4 + 2 * j), residual: shortcut.then_some(&a[1]) },
        );
        let into = (j == last).then_some((&y, 0));
        a = pair(rec, [&h[0], &h[1]], [&m0.cv2, &m1.cv2], [&e0, &e1], into)?;
    }
    let (e0, e1) = (Epilogue { dropout: d(0, 2), residual: None }, Epilogue { dropout: d(1, 2), residual: None });
    pair(rec, [&y0, &y1], [&blks[0].cv3, &blks[1].cv3], [&e0, &e1], None)
}
