//! Preprocessing: frames from photos, pseudo-RGB images, sensor data or tensors; OpenCV-exact
//! bilinear resize and YOLOv5's letterbox; thermal frames, radar point clouds, calibration and the
//! radar-to-depth projection.

pub mod calib;
pub mod frame;
pub mod input;
pub mod jpeg;
pub mod letterbox;
pub mod palette;
pub mod pointcloud;
pub mod resize;
pub mod thermal;

pub use calib::Calibration;
pub use frame::Frame;
pub use input::{InputSpec, Prepared, MAX_SIZE};
pub use letterbox::{letterbox, Letterbox, RadarResize};
pub use palette::Palette;
pub use thermal::ThermalInput;
