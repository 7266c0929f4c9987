//! The GPU path: hand-written WGSL kernels (`shaders/`) run the UTM forward through wgpu on any
//! Vulkan, Metal or DX12 device.
//!
//! - `context`: adapter, device, limits, error scopes, compiled pipelines, memory count ([`GpuContext`]);
//! - `weights`: one model's weight buffers, uploaded once and shared by that model's plans ([`GpuWeights`]);
//! - [`kernels`]: the registry of shader sources, their bindings, and the WGSL prelude generated from Rust;
//! - [`recorder`]: a [`Recorder`] records every dispatch of a frame while the model runs over it
//!   (its [`crate::backend::Backend`] impl is in `backend.rs`), then assigns buffers by liveness;
//! - `plan`: a [`Plan`] uploads the input and seed, encodes all steps in one command buffer,
//!   submits once and reads back once;
//! - [`tune`]: per convolution shape, the fastest kernel measured on the adapter (cached on disk by
//!   `disk`); [`timing`] measures steps (timestamp queries or wall clock); `profile` times a
//!   planned frame dispatch by dispatch ([`Profile`]);
//! - one launcher per kernel: [`conv`] (`csp`: a C3 block's convolutions with no Concat copy),
//!   [`elementwise`], `reduce`, [`detect`], [`matmul`].

// Buffers and weights are shared through `Arc` so native callers may hold a detector on any
// thread; in a browser wgpu's handles are neither `Send` nor `Sync` and the page is one thread,
// so the `Arc`s there are merely reference counts.
#![cfg_attr(target_arch = "wasm32", allow(clippy::arc_with_non_send_sync))]

mod backend;
mod context;
mod csp;
mod disk;
mod plan;
mod profile;
mod reduce;
mod weights;
// The launchers and the recording machinery kernel tests and benchmarks drive directly.
pub mod conv;
pub mod detect;
pub mod elementwise;
pub mod kernels;
pub mod matmul;
pub mod recorder;
pub mod timing;
pub mod tune;

pub use crate::profile::{GroupTime, Profile, StepTime};
pub use context::{GpuContext, GpuOptions};
pub use plan::{Plan, PlanOutputs, PlanRequest};
pub use recorder::finish::Steps;
pub(crate) use recorder::run::block_on;
pub use recorder::{GpuTensor, Recorder, RecorderOptions};
pub use weights::GpuWeights;
