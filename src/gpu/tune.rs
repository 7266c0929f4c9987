//! The tuner's memory: when a plan is recorded, each distinct convolution shape runs every kernel
//! that can compute it on the adapter, once (`gpu::conv` measures), and the fastest is kept here,
//! in memory and on disk (`tune-<adapter and driver>.json` in the cache folder), keyed by the
//! kernels' source fingerprint and the shape, so a second start measures nothing. `UTM_TUNE=off`
//! skips measuring: each shape gets its adapter family's fixed kernel. Every candidate is tested
//! against the CPU reference, so a pick changes speed, not results beyond the stated tolerance.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::error::{Result, UtmError};
use crate::gpu::disk;
use crate::gpu::kernels::{Kernel, Precision};

/// What decides a convolution's kernel: geometry, batch and what its epilogue does.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ConvShape {
    /// Input channels.
    pub c1: usize,
    /// Output channels.
    pub c2: usize,
    /// Kernel size (`k x k`).
    pub k: usize,
    /// Stride.
    pub s: usize,
    /// Zero padding on each side.
    pub p: usize,
    /// Input height.
    pub h: usize,
    /// Input width.
    pub w: usize,
    /// Input batch and output passes (MC dropout with a shared input has 1 and T).
    pub n: usize,
    /// Output passes: the dropout's pass count, else the input batch.
    pub passes: usize,
    /// Whether the epilogue applies MC dropout.
    pub dropout: bool,
    /// 0: none, 1: shared over the passes, 2: one per pass.
    pub residual: u32,
    /// How activations and weights are stored.
    pub precision: Precision,
    /// Convolutions of this shape in one grouped dispatch (the two UTM branches: 2); `n` and
    /// `passes` are per group.
    pub groups: usize,
}

impl ConvShape {
    /// The key of this shape in the cache file.
    pub fn key(&self) -> String {
        format!(
            "{}x{}x{}x{} k{} s{} p{} -> {} passes {}{}{}{}{}",
            self.n,
            self.c1,
            self.h,
            self.w,
            self.k,
            self.s,
            self.p,
            self.c2,
            self.passes,
            if self.dropout { " dropout" } else { "" },
            ["", " residual", " residual per pass"][self.residual.min(2) as usize],
            if self.precision == Precision::F16 { " f16" } else { "" },
            if self.groups > 1 { format!(" x{} groups", self.groups) } else { String::new() }
        )
    }

    /// Output pixels of one plane.
    pub fn npix(&self) -> usize {
        let o = |x: usize| (x + 2 * self.p).saturating_sub(self.k) / self.s.max(1) + 1;
        o(self.h) * o(self.w)
    }
}

/// One shape's measurement: the pick and every candidate's time in microseconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pick {
    /// The fastest kernel's [`Kernel::name`].
    pub kernel: String,
    /// Each candidate's time in microseconds (the least of its runs, to 0.1 µs), by kernel name.
    pub micros: BTreeMap<String, f64>,
}

/// The cache file: picks of one adapter and driver, valid for one set of kernel sources.
#[derive(Default, Serialize, Deserialize)]
struct TuneFile {
    kernels: String,
    shapes: BTreeMap<String, Pick>,
}

/// Whether plans measure their convolutions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TuneMode {
    /// Measure each new shape once (the default).
    Measure,
    /// `UTM_TUNE=off`: the adapter family's fixed kernel for every shape.
    Off,
}

impl TuneMode {
    /// `UTM_TUNE=off` (or `0`): [`TuneMode::Off`], else [`TuneMode::Measure`].
    pub fn from_env() -> Self {
        match std::env::var("UTM_TUNE").as_deref() {
            Ok("off") | Ok("0") => TuneMode::Off,
            _ => TuneMode::Measure,
        }
    }
}

/// The picks of one context (an adapter and its driver).
pub struct Tuner {
    /// Whether plans measure new shapes or take the fixed kernels.
    pub mode: TuneMode,
    path: Option<PathBuf>,
    fingerprint: String,
    state: Mutex<State>,
    measured: std::sync::atomic::AtomicUsize,
}

#[derive(Default)]
struct State {
    shapes: BTreeMap<String, Pick>,
    loaded: bool,
    dirty: bool,
}

/// The fingerprint of every kernel source: picks measured with other sources are not reused.
fn kernels_fingerprint() -> String {
    let all: String = Kernel::ALL.iter().map(|k| k.source()).collect();
    format!("{:016x}", disk::fingerprint(all.as_bytes()))
}

impl Tuner {
    /// The tuner of the adapter described by `info`, keeping its picks in `dir` (if any).
    pub fn new(info: &wgpu::AdapterInfo, dir: Option<&Path>, mode: TuneMode) -> Self {
        let path = dir.map(|d| d.join(format!("tune-{}.json", disk::adapter_key(info))));
        Tuner { mode, path, fingerprint: kernels_fingerprint(), state: Mutex::new(State::default()), measured: Default::default() }
    }

    /// The cache file, when there is a cache directory.
    pub fn path(&self) -> Option<&PathBuf> {
        self.path.as_ref()
    }

    /// Shapes measured by this context (not loaded from the cache file).
    pub fn measured(&self) -> usize {
        self.measured.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn lock(&self) -> Result<std::sync::MutexGuard<'_, State>> {
        self.state.lock().map_err(|_| UtmError::Internal("tuner state poisoned".into()))
    }

    /// Read the cache file once; an unreadable, stale or damaged file is ignored (and replaced at the next save).
    fn load(&self, st: &mut State) {
        if st.loaded {
            return;
        }
        st.loaded = true;
        let Some(path) = &self.path else { return };
        let Ok(text) = std::fs::read_to_string(path) else { return };
        if let Ok(file) = serde_json::from_str::<TuneFile>(&text)
            && file.kernels == self.fingerprint
        {
            st.shapes.extend(file.shapes);
        }
    }

    /// The cached pick for `shape`, if any (the cache file is read the first time).
    pub fn cached(&self, shape: &ConvShape) -> Result<Option<Kernel>> {
        let mut st = self.lock()?;
        self.load(&mut st);
        Ok(st.shapes.get(&shape.key()).and_then(|p| Kernel::from_name(&p.kernel)))
    }

    /// Keep a measured pick for `shape` (written at the next [`Tuner::save`]).
    pub fn insert(&self, shape: &ConvShape, pick: Pick) -> Result<()> {
        self.measured.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut st = self.lock()?;
        st.shapes.insert(shape.key(), pick);
        st.dirty = true;
        Ok(())
    }

    /// Every pick known (loaded or measured), by shape key.
    pub fn picks(&self) -> Result<BTreeMap<String, Pick>> {
        let mut st = self.lock()?;
        self.load(&mut st);
        Ok(st.shapes.clone())
    }

    /// Write new picks to the cache file; a failure is returned for the caller to report, and
    /// costs nothing but a measurement next time.
    pub fn save(&self) -> Result<()> {
        let mut st = self.lock()?;
        let Some(path) = &self.path else { return Ok(()) };
        if !st.dirty {
            return Ok(());
        }
        let file = TuneFile { kernels: self.fingerprint.clone(), shapes: st.shapes.clone() };
        let text = serde_json::to_string_pretty(&file).map_err(|e| UtmError::Gpu(format!("tuner cache: {e}")))?;
        disk::write_atomic(path, text.as_bytes()).map_err(|e| UtmError::Gpu(format!("writing {}: {e}", path.display())))?;
        st.dirty = false;
        Ok(())
    }
}
