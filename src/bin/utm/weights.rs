//! The shipped checkpoint's bytes and name, for the commands that describe the default when no
//! `--weights` is given ([`utm::shipped`]; detectors come from [`utm::Detector::open`]).

pub use utm::shipped::{UTM_UGF as DEFAULT, UTM_UGF_NAME as DEFAULT_NAME};
