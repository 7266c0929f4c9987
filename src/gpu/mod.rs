//! The GPU path: hand-written WGSL kernels (`shaders/`) run the UTM forward through wgpu on any
//! Vulkan, Metal or DX12 device.
//!
//! - [`context`]: adapter, device, limits, error scopes, weight and pipeline caches, memory count;
//! - [`kernels`]: the registry of shader sources;
//! - [`recorder`]: a [`Recorder`] is a [`crate::backend::Backend`] that, run once through the
//!   model, records every dispatch of a frame, then assigns buffers by liveness;
//! - [`plan`]: a [`Plan`] uploads the input and seed, encodes all steps in one command buffer,
//!   submits once and reads back once;
//! - one launcher per kernel: [`conv`], [`elementwise`], [`reduce`], [`detect`].

pub mod context;
pub mod conv;
pub mod detect;
pub mod elementwise;
pub mod kernels;
pub mod matmul;
pub mod plan;
pub mod recorder;
pub mod reduce;

pub use context::GpuContext;
pub use plan::{Plan, PlanOutputs, PlanRequest};
pub use recorder::{GpuTensor, Recorder, Steps};
