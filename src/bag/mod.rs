//! ROS 2 bags (MCAP with CDR-serialised messages), as robots record thermal cameras and radars.
//! So far the CDR codec ([`cdr`]), the sensor messages read from bags ([`msgs`]: Image,
//! PointCloud2) and the rig ([`geometry`]: CameraInfo, tf_static, the radar-to-camera extrinsics);
//! the MCAP container, the pairing of topics and the detection messages come next
//! (issue 12).

pub mod cdr;
pub mod geometry;
pub mod msgs;
