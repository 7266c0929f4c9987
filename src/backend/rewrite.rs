//! Dispatch rewrites a backend may choose, derived from the plain graph's op descriptors: the
//! model and the CPU reference never see them. Each rewrite computes exactly what the ops it
//! replaces compute (same masks, same sums up to summation order).
//!
//! - [`stack_cv12`]: a C3 block's cv1 and cv2 (one input, 1x1) as one convolution whose output is
//!   `[cv1 | cv2]`, the block's Concat laid out already, with [`StackedDropout`] drawing each
//!   half's masks from its own convolution's stream.

use super::ops::{Conv2d, CspBlock, Dropout};

/// `first` and `second` (same input, geometry and activation) as one convolution whose output
/// channels are `first`'s then `second`'s; its id is derived from `first`'s. None where they
/// differ in input or geometry.
pub fn stacked(first: &Conv2d, second: &Conv2d) -> Option<Conv2d> {
    if (first.c1, first.k, first.s, first.p, first.act) != (second.c1, second.k, second.s, second.p, second.act) {
        return None;
    }
    Some(Conv2d {
        id: first.id.derived(),
        name: format!("{}+{}", first.name, second.name.rsplit('.').next().unwrap_or(&second.name)),
        c2: first.c2 + second.c2,
        weight: [first.weight.as_slice(), &second.weight].concat(),
        bias: [first.bias.as_slice(), &second.bias].concat(),
        ..first.clone()
    })
}

/// The dropout of two stacked convolutions: `first`'s masks on output channels `0..split`, and
/// from `split` on the masks of the convolution numbered `second_conv` (its channels counted
/// from 0), as each would draw them alone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StackedDropout {
    /// The first convolution's dropout, for output channels `0..split`; its seed, branch, rate and
    /// passes hold for both halves.
    pub first: Dropout,
    /// Where the second convolution's output channels start (the first's `c2`).
    pub split: usize,
    /// [`crate::rng::conv_id`] of the second convolution, whose masks the channels from `split` on
    /// draw.
    pub second_conv: u32,
}

impl StackedDropout {
    /// The second convolution's dropout, as it would draw its masks alone.
    pub fn second(&self) -> Dropout {
        Dropout { conv: self.second_conv, ..self.first }
    }
}

/// The dropout of a C3 block's cv1 and cv2 stacked: `Some(None)` when neither has dropout,
/// `Some(Some(..))` when both draw masks of one seed, branch, rate and pass count, None where
/// they differ.
pub fn stacked_dropout(blk: &CspBlock, d1: Option<Dropout>, d2: Option<Dropout>) -> Option<Option<StackedDropout>> {
    match (d1, d2) {
        (None, None) => Some(None),
        (Some(a), Some(b)) if (a.seed, a.branch, a.p.to_bits(), a.passes) == (b.seed, b.branch, b.p.to_bits(), b.passes) => {
            Some(Some(StackedDropout { first: a, split: blk.cv1.c2, second_conv: b.conv }))
        }
        _ => None,
    }
}

/// A C3 block's cv1 and cv2 stacked, with the dropout of the stacked convolution
/// ([`stacked_dropout`]). None where they cannot be stacked.
pub fn stack_cv12(blk: &CspBlock, d1: Option<Dropout>, d2: Option<Dropout>) -> Option<(Conv2d, Option<StackedDropout>)> {
    let dropout = stacked_dropout(blk, d1, d2)?;
    Some((stacked(&blk.cv1, &blk.cv2)?, dropout))
}
