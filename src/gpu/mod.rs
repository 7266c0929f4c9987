//! The GPU path: hand-written WGSL kernels (`shaders/`) run the UTM forward through wgpu on any
//! Vulkan, Metal or DX12 device.
//!
//! - [`context`]: adapter, device, limits, error scopes, compiled pipelines, memory count;
//! - [`weights`]: one model's weight buffers, uploaded once and shared by that model's plans;
//! - [`kernels`]: the registry of shader sources and the WGSL prelude generated from Rust;
//! - [`recorder`]: a [`Recorder`] records every dispatch of a frame while the model runs over it
//!   (its [`crate::backend::Backend`] impl is in `backend.rs`), then assigns buffers by liveness;
//! - [`plan`]: a [`Plan`] uploads the input and seed, encodes all steps in one command buffer,
//!   submits once and reads back once;
//! - [`tune`]: per convolution shape, the fastest kernel measured on the adapter (cached on disk,
//!   [`disk`]); [`timing`] measures steps (timestamp queries or wall clock); [`profile`] times a
//!   planned frame dispatch by dispatch;
//! - one launcher per kernel: [`conv`] ([`csp`]: a C3 block's convolutions with no Concat copy), [`elementwise`], [`reduce`], [`detect`], [`matmul`].

mod backend;
pub mod context;
pub mod conv;
pub mod csp;
pub mod detect;
pub mod disk;
pub mod elementwise;
pub mod kernels;
pub mod matmul;
pub mod plan;
pub mod profile;
pub mod recorder;
pub mod reduce;
pub mod timing;
pub mod tune;
pub mod weights;

pub use context::{GpuContext, GpuOptions};
pub use plan::{Plan, PlanOutputs, PlanRequest};
pub use recorder::finish::Steps;
pub use recorder::{GpuTensor, Recorder, RecorderOptions};
pub use weights::GpuWeights;
