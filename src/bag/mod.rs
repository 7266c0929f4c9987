//! ROS 2 bags (MCAP with CDR-serialised messages), as robots record thermal cameras and radars.
//! So far the CDR codec ([`cdr`]) and the sensor messages read from bags ([`msgs`]: Image,
//! PointCloud2); CameraInfo, tf_static, the MCAP container and the detection messages come next
//! (issue 12).

pub mod cdr;
pub mod msgs;
