//! The GPU device layer: adapter selection (with the `WGPU_BACKEND`, `WGPU_ADAPTER_NAME` and
//! `WGPU_POWER_PREF` overrides wgpu users know), the limits the engine needs requested explicitly,
//! error scopes that turn validation, out-of-memory and device-lost errors into [`UtmError::Gpu`],
//! the compiled pipelines, and a count of every byte the engine allocates. Weights are not here:
//! each model's plans own theirs ([`crate::gpu::GpuWeights`]).

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use std::path::{Path, PathBuf};

use crate::error::{Result, UtmError};
use crate::gpu::disk;
use crate::gpu::kernels::{Kernel, Precision, Slot};
use crate::gpu::tune::{TuneMode, Tuner};

/// A GPU adapter, its device and queue, built once and shared by every plan.
pub struct GpuContext {
    /// The wgpu device every buffer, pipeline and bind group is made on.
    pub device: wgpu::Device,
    /// The device's queue: uploads, uniform writes and submits.
    pub queue: wgpu::Queue,
    /// The adapter's name, backend, device type and driver (what keys the cache files; [`GpuContext::describe`]).
    pub info: wgpu::AdapterInfo,
    /// The limits the device was requested with: WebGPU's defaults, the adapter's largest storage
    /// buffer binding and buffer size, 8 storage buffers per stage. Tensors and grids are checked against them.
    pub limits: wgpu::Limits,
    lost: Arc<AtomicBool>,
    /// The first GPU error raised outside an error scope (in a browser every synchronous call is
    /// outside one: scopes there are popped asynchronously).
    uncaptured: Arc<Mutex<Option<String>>>,
    allocated: AtomicU64,
    pipelines: Mutex<HashMap<(Kernel, Precision), Arc<wgpu::ComputePipeline>>>,
    /// The driver's pipeline cache and its file, where the adapter has `PIPELINE_CACHE`.
    pipeline_cache: Option<DiskPipelineCache>,
    /// Each convolution shape's kernel, measured on this adapter.
    pub tuner: Tuner,
    cache_error: Mutex<Option<String>>,
}

/// How a context keeps what it learns about its adapter.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuOptions {
    /// Where tuner picks and compiled pipelines are kept between runs; `None` keeps nothing.
    pub cache_dir: Option<PathBuf>,
    /// Whether plans measure each convolution shape's kernel.
    pub tune: TuneMode,
}

impl GpuOptions {
    /// The user's cache directory (`UTM_CACHE_DIR`, else the platform's cache folder) and `UTM_TUNE`.
    pub fn from_env() -> Self {
        GpuOptions { cache_dir: disk::cache_dir(), tune: TuneMode::from_env() }
    }
}

/// The driver's compiled pipelines, kept in a file between runs.
struct DiskPipelineCache {
    cache: wgpu::PipelineCache,
    path: PathBuf,
    /// Pipelines were compiled since the file was written.
    dirty: AtomicBool,
}

/// Header of the pipeline cache file: the driver validates its own data, this guards against a
/// truncated or damaged file (which is then ignored).
const PIPELINE_MAGIC: &[u8; 8] = b"UTMPIPE1";

impl DiskPipelineCache {
    /// The cache of `info`'s adapter, filled from its file when that is whole.
    fn open(device: &wgpu::Device, info: &wgpu::AdapterInfo, dir: &Path) -> Option<Self> {
        if !device.features().contains(wgpu::Features::PIPELINE_CACHE) {
            return None;
        }
        let path = dir.join(format!("pipelines-{}.bin", disk::adapter_key(info)));
        let file = std::fs::read(&path).ok();
        let data = file.as_deref().and_then(|f| {
            let (head, rest) = f.split_at_checked(16)?;
            let sum = u64::from_le_bytes(head[8..16].try_into().ok()?);
            (&head[..8] == PIPELINE_MAGIC && disk::fingerprint(rest) == sum).then_some(rest)
        });
        // SAFETY: `data` is what `PipelineCache::get_data` returned in an earlier run (checked whole
        // by its fingerprint); wgpu and the driver validate it and start empty (`fallback`) when it
        // belongs to another adapter, driver or wgpu version.
        let cache = unsafe { device.create_pipeline_cache(&wgpu::PipelineCacheDescriptor { label: Some("utm pipelines"), data, fallback: true }) };
        Some(DiskPipelineCache { cache, path, dirty: AtomicBool::new(false) })
    }

    fn save(&self) -> Result<()> {
        if !self.dirty.swap(false, Ordering::SeqCst) {
            return Ok(());
        }
        let Some(data) = self.cache.get_data() else { return Ok(()) };
        let mut file = Vec::with_capacity(16 + data.len());
        file.extend_from_slice(PIPELINE_MAGIC);
        file.extend_from_slice(&disk::fingerprint(&data).to_le_bytes());
        file.extend_from_slice(&data);
        disk::write_atomic(&self.path, &file).map_err(|e| UtmError::Gpu(format!("writing {}: {e}", self.path.display())))
    }
}

fn gpu_err(what: &str, e: impl std::fmt::Display) -> UtmError {
    UtmError::Gpu(format!("{what}: {e}"))
}

/// Pick an adapter: `WGPU_ADAPTER_NAME` (a case-insensitive substring) when set, else wgpu's
/// default for `WGPU_POWER_PREF` (high performance unless told otherwise). Software adapters
/// (lavapipe) are allowed: CI runs the kernels on one.
async fn pick_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    if let Ok(want) = std::env::var("WGPU_ADAPTER_NAME") {
        let want = want.to_lowercase();
        let adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        return adapters
            .into_iter()
            .find(|a| a.get_info().name.to_lowercase().contains(&want))
            .ok_or_else(|| UtmError::Backend(format!("WGPU_ADAPTER_NAME={want} matches none of {names:?}")));
    }
    let power = wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance);
    let opts = wgpu::RequestAdapterOptions { power_preference: power, ..Default::default() };
    instance.request_adapter(&opts).await.map_err(|e| UtmError::Backend(format!("no GPU adapter: {e}")))
}

/// What the engine needs beyond WebGPU's defaults: the largest storage buffers the adapter allows.
fn required_limits(adapter: &wgpu::Adapter) -> Result<wgpu::Limits> {
    let have = adapter.limits();
    // 8 storage buffers per stage is WebGPU's baseline; the guided fusion binds 7.
    let need = wgpu::Limits {
        max_storage_buffer_binding_size: have.max_storage_buffer_binding_size,
        max_buffer_size: have.max_buffer_size,
        max_storage_buffers_per_shader_stage: 8,
        ..Default::default()
    };
    if have.max_storage_buffers_per_shader_stage < 8 || have.max_compute_invocations_per_workgroup < 256 || have.max_compute_workgroup_storage_size < 16384 {
        return Err(UtmError::Backend(format!("adapter `{}` lacks the compute limits the engine needs", adapter.get_info().name)));
    }
    Ok(need)
}

impl GpuContext {
    /// Open the adapter the environment selects, with [`GpuOptions::from_env`]; an error when there is none.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn new() -> Result<Self> {
        Self::with_options(&GpuOptions::from_env())
    }

    /// Open the adapter the environment selects, keeping caches and tuning as `opts` say.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn with_options(opts: &GpuOptions) -> Result<Self> {
        pollster::block_on(Self::open(opts))
    }

    /// Open the adapter without blocking: what a browser needs, where the adapter and device
    /// arrive as promises ([`GpuContext::with_options`] waits for this natively).
    pub async fn open(opts: &GpuOptions) -> Result<Self> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pick_adapter(&instance).await?;
        let limits = required_limits(&adapter)?;
        // Optional features the engine uses where the adapter has them: timestamps for the
        // profiler and the tuner, the driver's pipeline cache for fast second starts, f16 storage,
        // subgroup reductions.
        let wanted = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::PIPELINE_CACHE | wgpu::Features::SHADER_F16 | wgpu::Features::SUBGROUP;
        let features = adapter.features() & wanted;
        let desc = wgpu::DeviceDescriptor { label: Some("utm"), required_features: features, required_limits: limits.clone(), ..Default::default() };
        let (device, queue) = adapter.request_device(&desc).await.map_err(|e| gpu_err("request_device", e))?;
        let lost = Arc::new(AtomicBool::new(false));
        let flag = lost.clone();
        device.set_device_lost_callback(move |_, _| flag.store(true, Ordering::SeqCst));
        // Errors outside our scopes must not panic the host application; the first is kept.
        let uncaptured = Arc::new(Mutex::new(None));
        let first = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e| {
            eprintln!("utm: uncaptured GPU error: {e}");
            if let Ok(mut f) = first.lock() {
                f.get_or_insert_with(|| e.to_string());
            }
        }));
        let info = adapter.get_info();
        let pipeline_cache = opts.cache_dir.as_deref().and_then(|dir| DiskPipelineCache::open(&device, &info, dir));
        let tuner = Tuner::new(&info, opts.cache_dir.as_deref(), opts.tune);
        Ok(GpuContext {
            device,
            queue,
            info,
            limits,
            lost,
            uncaptured,
            allocated: AtomicU64::new(0),
            pipelines: Mutex::new(HashMap::new()),
            pipeline_cache,
            tuner,
            cache_error: Mutex::new(None),
        })
    }

    /// "name (backend, device type)".
    pub fn describe(&self) -> String {
        // A browser's WebGPU may not name its adapter.
        let name = if self.info.name.is_empty() { "unnamed adapter" } else { &self.info.name };
        format!("{name} ({:?}, {:?})", self.info.backend, self.info.device_type)
    }

    /// Bytes of every buffer the engine created on this device.
    pub fn allocated_bytes(&self) -> u64 {
        self.allocated.load(Ordering::Relaxed)
    }

    /// Take `bytes` of buffers that were freed again off the count (the tuner's trial runs).
    pub(crate) fn uncount(&self, bytes: u64) {
        self.allocated.fetch_sub(bytes, Ordering::Relaxed);
    }

    /// An error when the device has been lost (destroyed, reset, removed). In a browser also the
    /// first GPU error raised since the last check outside an error scope.
    pub fn check_alive(&self) -> Result<()> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(UtmError::Gpu("the GPU device was lost".into()));
        }
        if cfg!(target_arch = "wasm32")
            && let Some(e) = self.uncaptured.lock().ok().and_then(|mut e| e.take())
        {
            return Err(UtmError::Gpu(e));
        }
        Ok(())
    }

    /// Run `f` inside validation and out-of-memory error scopes; any captured error is returned.
    /// In a browser, where a scope can only be popped asynchronously, `f` runs unscoped and its
    /// errors are those [`GpuContext::check_alive`] reports.
    pub fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        self.check_alive()?;
        if cfg!(target_arch = "wasm32") {
            let out = f();
            self.check_alive().map_err(|e| gpu_err(what, e))?;
            return out;
        }
        crate::gpu::block_on(self.scoped_async(what, async { f() }))
    }

    /// [`GpuContext::scoped`] for work that awaits (a frame's readback): the scopes are popped
    /// without blocking, on every platform.
    pub async fn scoped_async<T>(&self, what: &str, f: impl Future<Output = Result<T>>) -> Result<T> {
        self.check_alive()?;
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f.await;
        let v = validation.pop().await;
        let o = oom.pop().await;
        self.check_alive()?;
        if let Some(e) = v.or(o) {
            return Err(gpu_err(what, e));
        }
        out
    }

    /// A buffer of `size` bytes, checked against the device limits before it is created.
    pub fn buffer(&self, label: &str, size: u64, usage: wgpu::BufferUsages) -> Result<wgpu::Buffer> {
        let size = size.max(4).next_multiple_of(4);
        let storage_max = self.limits.max_storage_buffer_binding_size;
        if size > self.limits.max_buffer_size || (usage.contains(wgpu::BufferUsages::STORAGE) && size > storage_max) {
            return Err(UtmError::Gpu(format!("{label}: {size} bytes exceed the device's storage buffer limit of {storage_max} bytes")));
        }
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false });
        self.allocated.fetch_add(size, Ordering::Relaxed);
        Ok(buf)
    }

    /// A storage buffer holding `data` stored at `precision`.
    pub fn upload(&self, label: &str, data: &[f32], precision: Precision) -> Result<wgpu::Buffer> {
        match precision {
            Precision::F32 => self.upload_f32(label, data),
            Precision::F16 => {
                let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC;
                let buf = self.buffer(label, 2 * data.len() as u64, usage)?;
                let bytes = to_f16_bytes(data);
                if !bytes.is_empty() {
                    self.queue.write_buffer(&buf, 0, &bytes);
                }
                Ok(buf)
            }
        }
    }

    /// A storage buffer holding `data`.
    pub fn upload_f32(&self, label: &str, data: &[f32]) -> Result<wgpu::Buffer> {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC;
        let buf = self.buffer(label, 4 * data.len() as u64, usage)?;
        if !data.is_empty() {
            self.queue.write_buffer(&buf, 0, bytemuck::cast_slice(data));
        }
        Ok(buf)
    }

    /// Whether kernels can use subgroup operations (the adapter has `SUBGROUP`).
    pub fn has_subgroups(&self) -> bool {
        self.device.features().contains(wgpu::Features::SUBGROUP)
    }

    /// Whether kernels can store f16 (the adapter has `SHADER_F16`).
    pub fn has_f16(&self) -> bool {
        self.device.features().contains(wgpu::Features::SHADER_F16)
    }

    /// An error unless this adapter can run kernels at `precision`.
    pub fn check_precision(&self, precision: Precision) -> Result<()> {
        if precision == Precision::F16 && !self.has_f16() {
            return Err(UtmError::Backend(format!("f16 needs SHADER_F16, which `{}` does not have; use f32", self.info.name)));
        }
        Ok(())
    }

    /// The compute pipeline of `kernel` at `precision`, compiled once per context.
    pub fn pipeline(&self, kernel: Kernel, precision: Precision) -> Result<Arc<wgpu::ComputePipeline>> {
        self.check_precision(precision)?;
        let mut cache = self.pipelines.lock().map_err(|_| UtmError::Internal("pipeline cache poisoned".into()))?;
        if let Some(p) = cache.get(&(kernel, precision)) {
            return Ok(p.clone());
        }
        let source = kernel.source_at(precision);
        let p = self.scoped(kernel.name(), || {
            let module =
                self.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(kernel.name()), source: wgpu::ShaderSource::Wgsl(source.into()) });
            // The layout the kernel declares: one bind group, its bindings in order.
            let entries: Vec<wgpu::BindGroupLayoutEntry> = kernel.bindings().iter().enumerate().map(|(i, slot)| layout_entry(i as u32, *slot)).collect();
            let group = self.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(kernel.name()), entries: &entries });
            let layout = self.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(kernel.name()),
                bind_group_layouts: &[Some(&group)],
                immediate_size: 0,
            });
            Ok(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(kernel.name()),
                layout: Some(&layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: self.pipeline_cache.as_ref().map(|c| &c.cache),
            }))
        })?;
        if let Some(c) = &self.pipeline_cache {
            c.dirty.store(true, Ordering::SeqCst);
        }
        let p = Arc::new(p);
        cache.insert((kernel, precision), p.clone());
        Ok(p)
    }

    /// Write what this run learnt to the cache directory: new tuner picks and newly compiled
    /// pipelines. Plans call it when they are built. A failure costs only a slower next start; it
    /// is kept for [`GpuContext::cache_error`].
    pub fn save_caches(&self) {
        let pipelines = self.pipeline_cache.as_ref().map_or(Ok(()), DiskPipelineCache::save);
        if let Err(e) = self.tuner.save().and(pipelines)
            && let Ok(mut last) = self.cache_error.lock()
        {
            *last = Some(e.to_string());
        }
    }

    /// The last failure to write the cache directory, if any.
    pub fn cache_error(&self) -> Option<String> {
        self.cache_error.lock().ok().and_then(|e| e.clone())
    }

    /// Whether compiled pipelines are kept on disk (the adapter has `PIPELINE_CACHE` and there is a cache directory).
    pub fn caches_pipelines(&self) -> bool {
        self.pipeline_cache.is_some()
    }

    /// Destroy the device (for tests of the device-lost path).
    pub fn destroy(&self) {
        self.device.destroy();
    }
}

/// The layout entry of binding `i` holding `slot`, seen by compute shaders.
fn layout_entry(i: u32, slot: Slot) -> wgpu::BindGroupLayoutEntry {
    let ty = match slot {
        Slot::Uniform => wgpu::BufferBindingType::Uniform,
        Slot::Read => wgpu::BufferBindingType::Storage { read_only: true },
        Slot::Write => wgpu::BufferBindingType::Storage { read_only: false },
    };
    wgpu::BindGroupLayoutEntry {
        binding: i,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

/// `data` as little-endian f16 (round to nearest even), padded to a multiple of 4 bytes.
pub fn to_f16_bytes(data: &[f32]) -> Vec<u8> {
    let mut out: Vec<u8> = data.iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()).collect();
    out.resize(out.len().next_multiple_of(4), 0);
    out
}

/// Little-endian f16 bytes as f32s.
pub fn from_f16_bytes(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32()).collect()
}
