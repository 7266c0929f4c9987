//! The checkpoint the project ships as its default (`weights/utm-ugf.safetensors`, trained by the
//! project on its simulated frames and on public-domain real thermal frames; see weights/README.md),
//! built into the library so that every front end (the CLI, the C ABI, the Python package) runs
//! without a weights file.

/// The shipped UTM (UGF fusion) checkpoint's safetensors bytes.
pub static UTM_UGF: &[u8] = include_bytes!("../weights/utm-ugf.safetensors");

/// How messages name the shipped checkpoint.
pub const UTM_UGF_NAME: &str = "the shipped weights/utm-ugf.safetensors";
