//! MC dropout masks as bit tables. A mask bit depends only on the seed, the pass, the
//! convolution and the element ([`crate::rng`]), so a convolution's masks are the same every
//! frame of one size and seed: they are drawn once, by the reference's counter hash, and kept
//! as one bit per output value in the kernel's layout; the epilogue then reads a word per
//! register block row instead of hashing every value.

use super::direct::NR;
use crate::backend::Dropout;

/// The dropout of a run of output channels from `start` on: its convolution's masks, that
/// convolution's channels counted from `start`. One convolution has one run from 0; two stacked
/// convolutions ([`crate::backend::rewrite::StackedDropout`]) have one each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Run {
    /// First output channel of the run.
    pub start: usize,
    /// The dropout drawing its masks.
    pub dropout: Dropout,
}

/// `v` where bit `j` of `word` is set, else 0: bit `j` moved to the sign and spread over the
/// value's 32 bits by an arithmetic shift, then a bitwise and (no branch, so whole register
/// blocks are masked by vector instructions).
#[inline(always)]
pub fn keep(word: u16, j: usize, v: f32) -> f32 {
    let spread = ((u32::from(word) << (31 - j)) as i32 >> 31) as u32;
    f32::from_bits(v.to_bits() & spread)
}

/// The masks of one convolution's passes: bit `j` of word `(pass * plane + q) * blocks + b`
/// keeps output channel `b * NR + j` at plane pixel `q` of pass `pass`.
pub struct MaskTable {
    /// What the table was drawn for: the runs of output channels, their count and the plane.
    runs: Vec<Run>,
    c2: usize,
    plane: usize,
    words: Vec<u16>,
    blocks: usize,
    /// Scale of the kept values, `1 / (1 - p)`.
    pub scale: f32,
}

impl MaskTable {
    /// Draw the masks of output channels `0..c2` (split into `runs`, the first starting at 0;
    /// every run has one rate and pass count: the first's) over output planes of `plane` pixels.
    pub fn draw(runs: &[Run], c2: usize, plane: usize) -> Self {
        let first = runs.first().map(|r| r.dropout);
        let (passes, scale) = first.map_or((0, 1.0), |d| (d.passes, d.scale()));
        let blocks = c2.div_ceil(NR);
        let mut words = vec![0u16; passes * plane * blocks];
        for (i, run) in runs.iter().enumerate() {
            let end = runs.get(i + 1).map_or(c2, |r| r.start);
            let threshold = run.dropout.threshold();
            for pass in 0..passes {
                let key = run.dropout.key(pass);
                for ch in run.start..end {
                    let (b, bit) = (ch / NR, 1u16 << (ch % NR));
                    let e0 = (ch - run.start) * plane;
                    for q in 0..plane {
                        if crate::rng::keep(key, (e0 + q) as u32, threshold) {
                            words[(pass * plane + q) * blocks + b] |= bit;
                        }
                    }
                }
            }
        }
        MaskTable { runs: runs.to_vec(), c2, plane, words, blocks, scale }
    }

    /// Whether the table holds the masks [`MaskTable::draw`] draws for these arguments.
    pub fn is(&self, runs: &[Run], c2: usize, plane: usize) -> bool {
        (self.runs.as_slice(), self.c2, self.plane) == (runs, c2, plane)
    }

    /// The mask word of output channels `b * NR..` at plane pixel `q` of pass `pass`.
    #[inline(always)]
    pub fn word(&self, pass: usize, q: usize, b: usize) -> u16 {
        self.words[(pass * self.plane + q) * self.blocks + b]
    }

    /// `vs` (output channels `b * NR..`, at most [`NR`], of pixel `q` of pass `pass`) masked and
    /// scaled.
    #[inline(always)]
    pub fn apply(&self, pass: usize, q: usize, b: usize, vs: &mut [f32]) {
        let word = self.word(pass, q, b);
        for (j, v) in vs.iter_mut().enumerate() {
            *v = keep(word, j, *v * self.scale);
        }
    }

    /// Values held (what keeping the table costs, in 16-bit words).
    pub fn len(&self) -> usize {
        self.words.len()
    }
}
