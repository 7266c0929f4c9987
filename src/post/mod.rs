//! Post-processing of the decoded Detect output.

pub mod nms;

pub use nms::{nms, Box2, NmsParams};
