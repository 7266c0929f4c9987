//! The C ABI (`include/utm.h`, generated from this module by cbindgen and checked by
//! tests/c_api.rs): an opaque detector, detections copied into caller buffers, the uncertainty
//! maps copied into caller buffers of a size the library reports, status codes per error kind and
//! the last error's message per thread. No panic crosses the boundary: every entry point runs
//! inside `status::guard`, and every pointer and size is checked before it is used.

mod args;
mod detector;
mod maps;
mod status;
mod thermal;

pub use detector::*;
pub use maps::*;
pub use status::*;
pub use thermal::*;
