//! ROS 2 bags (MCAP with CDR-serialised messages), as robots record thermal cameras and radars:
//! - [`cdr`]: the CDR codec; [`schemas`]: the `ros2msg` definitions written into bags;
//! - [`msgs`]: the sensor messages read (Image, PointCloud2); [`geometry`]: the rig (CameraInfo,
//!   `/tf_static`, the radar-to-camera extrinsics);
//! - [`read`]: the container (an `.mcap` file or a rosbag2 folder), its records walked with every
//!   CRC checked (`walk`); [`write`](mod@write): writing one;
//! - [`recording`]: thermal frames paired with radar clouds, as a stream of frames;
//! - [`results`]: the messages utm writes (Detection2DArray, ImageAnnotations, variance images).

pub mod cdr;
pub mod geometry;
pub mod msgs;
pub mod read;
pub mod recording;
pub mod results;
pub mod schemas;
mod walk;
pub mod write;

pub use read::{Bag, BagMessage, Damaged};
pub use recording::{BagFrame, Recording, Topics, DEFAULT_RADAR_TOPIC, DEFAULT_THERMAL_TOPIC};
pub use write::BagWriter;
