#![warn(missing_docs)]
//! utm: an inference engine for UTM, the uncertainty-guided thermal + mmWave radar human detector
//! (EWSN'23), and for plain YOLOv5 detectors.
//!
//! The architecture, from checkpoint to detections:
//! - [`checkpoint`]: the safetensors `state_dict` and its metadata;
//! - [`model`]: the layer graph, UTM's branches, MC dropout and fusion, written over
//! - [`backend`]: the tensor operations, with the CPU reference as the oracle;
//! - [`pre`]: images, letterbox, thermal frames, radar point clouds, calibration and projection;
//! - [`post`]: non-maximum suppression;
//! - [`detector`]: the small embedding API ([`Detector`], [`Frame`], [`Detections`]);
//! - [`eval`]: the paper's metrics over a dataset; [`sim`]: the thermal + radar scene simulator;
//! - [`seq`]: recorded sequences from folders; [`bag`]: ROS 2 bags (MCAP) in and out;
//!   [`stream`]: pipelined detection over either;
//! - [`synthetic`]: seeded random checkpoints of any size (tests, benchmarks);
//! - [`shipped`]: the default checkpoint built in; [`capi`]: the C ABI (`include/utm.h`).

pub mod backend;
#[cfg(feature = "ros")]
pub mod bag;
#[cfg(feature = "capi")]
pub mod capi;
pub mod checkpoint;
pub mod error;
pub mod eval;
pub mod gpu;
pub mod model;
pub mod post;
pub mod pre;
pub mod profile;
pub mod rng;
pub mod seq;
pub mod shipped;
#[cfg(feature = "sim")]
pub mod sim;
pub mod stream;
pub mod synthetic;
pub mod tensor;
pub mod yaml;

pub use error::{Result, UtmError};
pub use tensor::Tensor;
pub mod detector;
pub mod draw;
pub mod dump;

pub use detector::{DetectParams, Detection, Detections, Detector, Device, MapKind, Mc, Uncertainty};
pub use gpu::kernels::Precision;
pub use model::McOptions;
pub use post::NmsParams;
pub use pre::{Frame, Palette};
pub use stream::{Stream, StreamFrame};

// The README's and the command-line reference's Rust examples run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
#[cfg(doctest)]
#[doc = include_str!("../docs/cli.md")]
pub struct CliReferenceDoctests;
