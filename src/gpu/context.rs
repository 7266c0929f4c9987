//! The GPU device layer: adapter selection (with the `WGPU_BACKEND`, `WGPU_ADAPTER_NAME` and
//! `WGPU_POWER_PREF` overrides wgpu users know), the limits the engine needs requested explicitly,
//! error scopes that turn validation, out-of-memory and device-lost errors into [`UtmError::Gpu`],
//! the compiled pipelines, and a count of every byte the engine allocates. Weights are not here:
//! each model's plans own theirs ([`crate::gpu::GpuWeights`]).

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use crate::error::{Result, UtmError};
use crate::gpu::kernels::Kernel;

/// A GPU adapter, its device and queue, built once and shared by every plan.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    lost: Arc<AtomicBool>,
    allocated: AtomicU64,
    pipelines: Mutex<HashMap<Kernel, Arc<wgpu::ComputePipeline>>>,
}

fn gpu_err(what: &str, e: impl std::fmt::Display) -> UtmError {
    UtmError::Gpu(format!("{what}: {e}"))
}

/// Pick an adapter: `WGPU_ADAPTER_NAME` (a case-insensitive substring) when set, else wgpu's
/// default for `WGPU_POWER_PREF` (high performance unless told otherwise). Software adapters
/// (lavapipe) are allowed: CI runs the kernels on one.
fn pick_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    if let Ok(want) = std::env::var("WGPU_ADAPTER_NAME") {
        let want = want.to_lowercase();
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        return adapters
            .into_iter()
            .find(|a| a.get_info().name.to_lowercase().contains(&want))
            .ok_or_else(|| UtmError::Backend(format!("WGPU_ADAPTER_NAME={want} matches none of {names:?}")));
    }
    let power = wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance);
    let opts = wgpu::RequestAdapterOptions { power_preference: power, ..Default::default() };
    pollster::block_on(instance.request_adapter(&opts)).map_err(|e| UtmError::Backend(format!("no GPU adapter: {e}")))
}

/// What the engine needs beyond WebGPU's defaults: the largest storage buffers the adapter allows.
fn required_limits(adapter: &wgpu::Adapter) -> Result<wgpu::Limits> {
    let have = adapter.limits();
    let mut need = wgpu::Limits::default();
    need.max_storage_buffer_binding_size = have.max_storage_buffer_binding_size;
    need.max_buffer_size = have.max_buffer_size;
    need.max_storage_buffers_per_shader_stage = 6.max(need.max_storage_buffers_per_shader_stage.min(have.max_storage_buffers_per_shader_stage));
    if have.max_storage_buffers_per_shader_stage < 6 || have.max_compute_invocations_per_workgroup < 256 || have.max_compute_workgroup_storage_size < 16384 {
        return Err(UtmError::Backend(format!("adapter `{}` lacks the compute limits the engine needs", adapter.get_info().name)));
    }
    Ok(need)
}

impl GpuContext {
    /// Open the adapter the environment selects; an error when there is none.
    pub fn new() -> Result<Self> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pick_adapter(&instance)?;
        let limits = required_limits(&adapter)?;
        let desc = wgpu::DeviceDescriptor {
            label: Some("utm"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc)).map_err(|e| gpu_err("request_device", e))?;
        let lost = Arc::new(AtomicBool::new(false));
        let flag = lost.clone();
        device.set_device_lost_callback(move |_, _| flag.store(true, Ordering::SeqCst));
        // Errors outside our scopes must not panic the host application.
        device.on_uncaptured_error(Arc::new(|e| eprintln!("utm: uncaptured GPU error: {e}")));
        Ok(GpuContext {
            device,
            queue,
            info: adapter.get_info(),
            limits,
            lost,
            allocated: AtomicU64::new(0),
            pipelines: Mutex::new(HashMap::new()),
        })
    }

    /// "name (backend, device type)".
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {:?})", self.info.name, self.info.backend, self.info.device_type)
    }

    /// Bytes of every buffer the engine created on this device.
    pub fn allocated_bytes(&self) -> u64 {
        self.allocated.load(Ordering::Relaxed)
    }

    /// An error when the device has been lost (destroyed, reset, removed).
    pub fn check_alive(&self) -> Result<()> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(UtmError::Gpu("the GPU device was lost".into()));
        }
        Ok(())
    }

    /// Run `f` inside validation and out-of-memory error scopes; any captured error is returned.
    pub fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        self.check_alive()?;
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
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
            return Err(UtmError::Gpu(format!(
                "{label}: {size} bytes exceed the device's storage buffer limit of {storage_max} bytes"
            )));
        }
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false });
        self.allocated.fetch_add(size, Ordering::Relaxed);
        Ok(buf)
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

    /// The compute pipeline of `kernel`, compiled once per context.
    pub fn pipeline(&self, kernel: Kernel) -> Result<Arc<wgpu::ComputePipeline>> {
        let mut cache = self.pipelines.lock().map_err(|_| UtmError::Gpu("pipeline cache poisoned".into()))?;
        if let Some(p) = cache.get(&kernel) {
            return Ok(p.clone());
        }
        let source = kernel.source();
        let p = self.scoped(kernel.name(), || {
            let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(kernel.name()),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            Ok(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(kernel.name()),
                layout: None,
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            }))
        })?;
        let p = Arc::new(p);
        cache.insert(kernel, p.clone());
        Ok(p)
    }

    /// Destroy the device (for tests of the device-lost path).
    pub fn destroy(&self) {
        self.device.destroy();
    }
}
