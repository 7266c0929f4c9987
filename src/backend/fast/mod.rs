//! The fast CPU backend, written for speed beside the reference (which stays the oracle): the
//! same [`Backend`] trait, so the model code is the same, over channels-last tensors from a pool
//! of buffers (nothing is allocated per frame once a size has run). Convolutions are an indirect
//! GEMM on weights packed once per convolution, their epilogue applied in registers (`conv.rs`,
//! `direct.rs`, compiled per instruction set by [`isa`]); the other ops are tight loops over
//! contiguous channels (`ops.rs`); work is split over a pool of threads.
//!
//! Results equal the reference's up to summation order and the vectorisable `exp` of [`math`]:
//! the MC dropout masks are the reference's, drawn by the same counter hash for the same
//! elements, once per size and seed into bit tables (`masks.rs`: they are the same every frame).
//! While [`FastCpu::record`] is on, every op's wall time is kept as a profile step
//! under the model part the model last named ([`Backend::scope`]).

mod conv;
mod direct;
pub mod isa;
mod masks;
pub mod math;
mod ops;
mod tensor;

pub use tensor::{FastTensor, Pool};

use std::collections::HashMap;
use std::sync::Arc;
use web_time::Instant;

use crate::backend::{rewrite, Backend, Conv2d, ConvId, CspBlock, DecodeSpec, Dropout, Epilogue, SoftmaxAxis};
use crate::error::{Result, UtmError};
use crate::profile::StepTime;
use crate::tensor::Tensor;
use masks::{MaskTable, Run};

/// The fast CPU backend. One instance serves one model: packed weights are kept by
/// [`ConvId`], which numbers one model's convolutions.
pub struct FastCpu {
    threads: Arc<rayon::ThreadPool>,
    pool: Pool,
    packed: HashMap<ConvId, Arc<direct::Packed>>,
    /// C3 blocks' cv1 and cv2 stacked into one convolution ([`rewrite::stacked`]), by cv1's id.
    stacked: HashMap<ConvId, Arc<Conv2d>>,
    /// Each dropout convolution's masks for the latest size and seed it ran with.
    masks: HashMap<ConvId, Arc<MaskTable>>,
    /// The profile being recorded: the current model part and the steps so far.
    recording: Option<(String, Vec<StepTime>)>,
}

impl FastCpu {
    /// A backend on `threads` threads (at least 1).
    pub fn new(threads: usize) -> Result<Self> {
        let threads = threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("utm-cpu-{i}"))
            .build()
            .map_err(|e| UtmError::Backend(format!("cannot start {threads} CPU threads: {e}")))?;
        Ok(FastCpu { threads: Arc::new(pool), pool: Pool::default(), packed: HashMap::new(), stacked: HashMap::new(), masks: HashMap::new(), recording: None })
    }

    /// Threads the backend runs on.
    pub fn threads(&self) -> usize {
        self.threads.current_num_threads()
    }

    /// A tensor of the backend as a host tensor (N, C, H, W), or the decode's (1, rows, no).
    pub fn download(&self, xs: &FastTensor) -> Result<Tensor> {
        xs.to_host()
    }

    /// Values held by buffers waiting for reuse (what a frame of this size will take again).
    pub fn pooled_values(&self) -> usize {
        self.pool.idle_values()
    }

    /// Start keeping every op's time (dropping any steps kept before).
    pub fn record(&mut self) {
        self.recording = Some((String::new(), Vec::new()));
    }

    /// The steps kept since [`FastCpu::record`], which stops keeping them.
    pub fn recorded(&mut self) -> Vec<StepTime> {
        self.recording.take().map(|(_, steps)| steps).unwrap_or_default()
    }

    fn packed(&mut self, c: &Conv2d) -> Arc<direct::Packed> {
        self.packed.entry(c.id).or_insert_with(|| Arc::new(direct::Packed::of(c))).clone()
    }

    /// Convolution `id`'s masks ([`MaskTable::draw`]), drawn where the kept ones are for other
    /// arguments (nothing is allocated when they are kept).
    fn masks(&mut self, id: ConvId, runs: &[Run], c2: usize, plane: usize) -> Arc<MaskTable> {
        match self.masks.get(&id) {
            Some(m) if m.is(runs, c2, plane) => m.clone(),
            _ => self.masks.entry(id).insert_entry(Arc::new(MaskTable::draw(runs, c2, plane))).get().clone(),
        }
    }

    /// Mask values (16-bit words) kept for the dropout convolutions.
    pub fn mask_words(&self) -> usize {
        self.masks.values().map(|m| m.len()).sum()
    }

    /// `conv(xs)` with its epilogue, the dropout's masks drawn from `runs` (empty exactly when
    /// `epi` has no dropout).
    fn conv_runs(&mut self, xs: &FastTensor, c: &Conv2d, epi: Epilogue<'_, FastTensor>, runs: &[Run]) -> Result<FastTensor> {
        let packed = self.packed(c);
        // A wrong shape is the op's error to report; its step then counts no arithmetic.
        let hw = c.out_hw(xs.shape[2], xs.shape[3]).ok();
        let flops = hw.map_or(0, |(oh, ow)| 2 * xs.shape[0] as u64 * c.macs(oh, ow));
        let masks = hw.filter(|_| !runs.is_empty()).map(|(oh, ow)| self.masks(c.id, runs, c.c2, oh * ow));
        self.step(conv_kernel(c.k), &c.name, flops, &[xs], |b| conv::conv(&b.threads, &b.pool, xs, c, &packed, &epi, masks.as_deref()))
    }

    /// Run op `f`, keeping its time as a step while recording. `flops` is its arithmetic; its
    /// traffic is counted as the values of `inputs` and of its output, each moved once.
    fn step<T: Outputs>(&mut self, kernel: &'static str, label: &str, flops: u64, inputs: &[&FastTensor], f: impl FnOnce(&mut Self) -> Result<T>) -> Result<T> {
        if self.recording.is_none() {
            return f(self);
        }
        let t0 = Instant::now();
        let out = f(self)?;
        let seconds = t0.elapsed().as_secs_f64();
        let bytes = 4 * (inputs.iter().map(|x| x.len()).sum::<usize>() + out.values()) as u64;
        if let Some((group, steps)) = &mut self.recording {
            steps.push(StepTime { label: label.to_string(), kernel, group: group.clone(), seconds, flops, bytes });
        }
        Ok(out)
    }
}

/// What an op returns, sized for the profile's traffic.
trait Outputs {
    fn values(&self) -> usize;
}

impl Outputs for FastTensor {
    fn values(&self) -> usize {
        self.len()
    }
}

impl Outputs for (FastTensor, FastTensor) {
    fn values(&self) -> usize {
        self.0.len() + self.1.len()
    }
}

/// The kernel name of a `k`x`k` convolution in a profile.
fn conv_kernel(k: usize) -> &'static str {
    match k {
        1 => "conv 1x1",
        3 => "conv 3x3",
        6 => "conv 6x6",
        _ => "conv kxk",
    }
}

impl Backend for FastCpu {
    type Tensor = FastTensor;

    fn name(&self) -> String {
        format!("CPU ({})", crate::backend::cpu::threads_label(self.threads()))
    }

    fn scope(&mut self, name: &str) {
        if let Some((group, _)) = &mut self.recording {
            *group = name.to_string();
        }
    }

    fn upload(&mut self, xs: &Tensor) -> Result<FastTensor> {
        self.step("upload", "input", 0, &[], |b| FastTensor::from_host(&b.pool, xs))
    }

    fn conv(&mut self, xs: &FastTensor, c: &Conv2d, epi: Epilogue<'_, FastTensor>) -> Result<FastTensor> {
        let run = epi.dropout.map(|dropout| Run { start: 0, dropout });
        self.conv_runs(xs, c, epi, run.as_slice())
    }

    fn take_channel(&mut self, xs: &FastTensor, c: usize) -> Result<FastTensor> {
        crate::backend::shapes::take_channel(&xs.shape, c)?;
        // A dense copy (one value per pixel), so that convolutions read it in runs of taps.
        self.step("take channel", "take channel", 0, &[xs], |b| ops::map(&b.threads, &b.pool, &xs.channels(c, 1), |x| x))
    }

    fn concat(&mut self, xs: &[&FastTensor]) -> Result<FastTensor> {
        self.step("concat", "concat", 0, xs, |b| ops::concat(&b.threads, &b.pool, xs))
    }

    fn max_pool(&mut self, xs: &FastTensor, k: usize) -> Result<FastTensor> {
        self.step("max pool", "max pool", 0, &[xs], |b| ops::max_pool(&b.pool, xs, k))
    }

    fn upsample2(&mut self, xs: &FastTensor) -> Result<FastTensor> {
        self.step("upsample", "upsample", 0, &[xs], |b| ops::upsample2(&b.pool, xs))
    }

    fn mean_var(&mut self, xs: &FastTensor) -> Result<(FastTensor, FastTensor)> {
        self.step("mean var", "mean var", 0, &[xs], |b| ops::mean_var(&b.pool, xs))
    }

    fn sigmoid(&mut self, xs: &FastTensor) -> Result<FastTensor> {
        self.step("sigmoid", "sigmoid", 0, &[xs], |b| ops::sigmoid(&b.threads, &b.pool, xs))
    }

    fn softmax(&mut self, xs: &FastTensor, axis: SoftmaxAxis) -> Result<FastTensor> {
        self.step("softmax", "softmax", 0, &[xs], |b| ops::softmax(&b.pool, xs, axis))
    }

    fn mul(&mut self, a: &FastTensor, b: &FastTensor) -> Result<FastTensor> {
        self.step("mul", "mul", 0, &[a, b], |me| ops::zip(&me.threads, &me.pool, a, b, |x, y| x * y))
    }

    fn add(&mut self, a: &FastTensor, b: &FastTensor) -> Result<FastTensor> {
        self.step("add", "add", 0, &[a, b], |me| ops::zip(&me.threads, &me.pool, a, b, |x, y| x + y))
    }

    fn scale(&mut self, xs: &FastTensor, s: f32) -> Result<FastTensor> {
        self.step("scale", "scale", 0, &[xs], |b| ops::map(&b.threads, &b.pool, xs, |x| x * s))
    }

    /// cv1 and cv2 run as one convolution of twice the outputs (one pass over the input, full
    /// register blocks where `c_` is small), each half with its own convolution's masks; the
    /// bottlenecks read its first half in place.
    fn csp(&mut self, xs: &FastTensor, block: &CspBlock, drops: &[Option<Dropout>]) -> Result<Option<FastTensor>> {
        let d = |i: usize| drops.get(i).copied().flatten();
        let Some(dropout) = rewrite::stacked_dropout(block, d(0), d(1)) else { return Ok(None) };
        let stacked = match self.stacked.get(&block.cv1.id) {
            Some(c) => c.clone(),
            None => match rewrite::stacked(&block.cv1, &block.cv2) {
                Some(c) => self.stacked.entry(block.cv1.id).or_insert(Arc::new(c)).clone(),
                None => return Ok(None),
            },
        };
        let runs = dropout.map(|s| [Run { start: 0, dropout: s.first }, Run { start: s.split, dropout: s.second() }]);
        let runs = runs.as_ref().map_or(&[][..], |r| &r[..]);
        let both = self.conv_runs(xs, &stacked, Epilogue { dropout: dropout.map(|s| s.first), residual: None }, runs)?;
        let c = block.cv1.c2;
        let mut a = both.channels(0, c);
        for (j, m) in block.m.iter().enumerate() {
            let h = self.conv(&a, &m.cv1, Epilogue { dropout: d(3 + 2 * j), residual: None })?;
            let residual = block.shortcut.then_some(&a);
            a = self.conv(&h, &m.cv2, Epilogue { dropout: d(4 + 2 * j), residual })?;
        }
        let cat = self.concat(&[&a, &both.channels(c, block.cv2.c2)])?;
        self.conv(&cat, &block.cv3, Epilogue { dropout: d(2), residual: None }).map(Some)
    }

    fn decode(&mut self, xs: &[&FastTensor], spec: &DecodeSpec) -> Result<FastTensor> {
        self.step("decode", "decode", 0, xs, |b| ops::decode(&b.pool, xs, spec))
    }
}
