//! What a bag says about the rig: `sensor_msgs/msg/CameraInfo` (the thermal camera's size and
//! intrinsics K) and `tf2_msgs/msg/TFMessage` on `/tf_static` (rigid transforms between frame
//! ids), and the radar-to-camera extrinsics found from them for the two sensors' frame ids:
//! a transform between the two in either direction, or two from a common parent.

use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3};

use super::cdr::{CdrReader, CdrResult, CdrWriter};
use super::msgs::Header;

/// The parts of a `CameraInfo` utm uses.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    /// The message's header: its stamp and the camera's frame id.
    pub header: Header,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Row-major 3x3 intrinsics.
    pub k: [f64; 9],
}

/// Decode a `sensor_msgs/msg/CameraInfo`'s header, image size and K (what follows K is not
/// read).
pub fn read_camera_info(data: &[u8]) -> CdrResult<CameraInfo> {
    let mut r = CdrReader::new(data)?;
    let header = Header::read(&mut r)?;
    let (height, width) = (r.u32()?, r.u32()?);
    let _distortion_model = r.string()?;
    let _d = r.seq(8, |r| r.f64())?;
    let k = r.f64s::<9>()?;
    Ok(CameraInfo { header, width, height, k })
}

/// A pinhole `CameraInfo` with no distortion (R identity, P = [K | 0]).
pub fn write_camera_info(info: &CameraInfo) -> Vec<u8> {
    let mut w = CdrWriter::default();
    info.header.write(&mut w);
    w.u32(info.height);
    w.u32(info.width);
    w.string("plumb_bob");
    w.count(5);
    w.f64s(&[0.0; 5]);
    w.f64s(&info.k);
    w.f64s(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let k = &info.k;
    w.f64s(&[k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0]);
    w.u32(0);
    w.u32(0);
    for _ in 0..4 {
        w.u32(0); // roi x_offset, y_offset, height, width
    }
    w.bool(false);
    w.finish()
}

/// One `geometry_msgs/msg/TransformStamped`: `child`'s pose in `parent`.
#[derive(Clone, Debug, PartialEq)]
pub struct Transform {
    /// The parent frame id (the header's `frame_id`).
    pub parent: String,
    /// The child frame id (`child_frame_id`).
    pub child: String,
    /// `child`'s origin in `parent` coordinates (x, y, z), metres.
    pub translation: [f64; 3],
    /// x, y, z, w.
    pub rotation: [f64; 4],
}

impl Transform {
    /// The 4x4 matrix taking `child` coordinates to `parent` coordinates.
    fn matrix(&self) -> Matrix4<f64> {
        let [x, y, z, w] = self.rotation;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let mut m = q.to_homogeneous();
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::from(self.translation));
        m
    }
}

/// Decode a `tf2_msgs/msg/TFMessage` into its transforms (their stamps dropped).
pub fn read_tf(data: &[u8]) -> CdrResult<Vec<Transform>> {
    let mut r = CdrReader::new(data)?;
    r.seq(8, |r| {
        let header = Header::read(r)?;
        let child = r.string()?;
        Ok(Transform { parent: header.frame_id, child, translation: r.f64s::<3>()?, rotation: r.f64s::<4>()? })
    })
}

/// Encode `transforms` as a `tf2_msgs/msg/TFMessage`, each stamped `stamp_ns` (nanoseconds
/// since the Unix epoch).
pub fn write_tf(stamp_ns: u64, transforms: &[Transform]) -> Vec<u8> {
    let mut w = CdrWriter::default();
    w.count(transforms.len());
    for t in transforms {
        Header { stamp_ns, frame_id: t.parent.clone() }.write(&mut w);
        w.string(&t.child);
        w.f64s(&t.translation);
        w.f64s(&t.rotation);
    }
    w.finish()
}

/// The transform taking `radar` coordinates to `camera` coordinates (rows of a 3x4 matrix):
/// `camera <- radar` given directly or inverted, or through a frame both hang from.
pub fn radar_to_camera(transforms: &[Transform], camera: &str, radar: &str) -> Option<[[f64; 4]; 3]> {
    let find = |parent: &str, child: &str| transforms.iter().find(|t| t.parent == parent && t.child == child).map(Transform::matrix);
    let m = find(camera, radar)
        .or_else(|| find(radar, camera)?.try_inverse())
        .or_else(|| transforms.iter().filter(|t| t.child == camera).find_map(|c| Some(c.matrix().try_inverse()? * find(&c.parent, radar)?)))?;
    Some(std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)])))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf(parent: &str, child: &str, t: [f64; 3], yaw: f64) -> Transform {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        Transform { parent: parent.into(), child: child.into(), translation: t, rotation: [q.i, q.j, q.k, q.w] }
    }

    fn apply(m: &[[f64; 4]; 3], p: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3])
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn camera_info_and_tf_round_trip() {
        let info = CameraInfo {
            header: Header { stamp_ns: 5, frame_id: "boson_optical".into() },
            width: 640,
            height: 512,
            k: [293.2, 0.0, 319.5, 0.0, 293.2, 255.5, 0.0, 0.0, 1.0],
        };
        assert_eq!(read_camera_info(&write_camera_info(&info)).unwrap(), info);
        let ts = vec![tf("base", "boson_optical", [0.1, 0.0, 0.2], 0.3), tf("base", "radar", [0.0, 0.05, 0.2], -0.1)];
        let back = read_tf(&write_tf(7, &ts)).unwrap();
        assert_eq!(back.len(), 2);
        assert!(back.iter().zip(&ts).all(|(a, b)| a.parent == b.parent && a.child == b.child && a.translation == b.translation));
    }

    #[test]
    fn extrinsics_found_directly_inverted_or_through_a_parent() {
        let direct = tf("cam", "radar", [0.5, -0.2, 0.1], 0.4);
        let p = [1.0, 2.0, 3.0];
        let want = apply(&radar_to_camera(std::slice::from_ref(&direct), "cam", "radar").unwrap(), p);
        let r = direct.matrix() * nalgebra::Vector4::new(p[0], p[1], p[2], 1.0);
        assert!(close(want, [r.x, r.y, r.z]));
        // The same pose given the other way round.
        let inv = direct.matrix().try_inverse().unwrap();
        let t = [inv[(0, 3)], inv[(1, 3)], inv[(2, 3)]];
        let q = UnitQuaternion::from_matrix(&inv.fixed_view::<3, 3>(0, 0).into_owned());
        let reverse = Transform { parent: "radar".into(), child: "cam".into(), translation: t, rotation: [q.i, q.j, q.k, q.w] };
        assert!(close(apply(&radar_to_camera(&[reverse], "cam", "radar").unwrap(), p), want));
        // Both from a common parent: cam = base * c, radar = base * r, so cam <- radar = c^-1 r.
        let c = tf("base", "cam", [0.2, 0.0, 0.0], 0.0);
        let rr = Transform { parent: "base".into(), ..direct.clone() };
        let rr = Transform { translation: [0.7, -0.2, 0.1], ..rr };
        let got = apply(&radar_to_camera(&[c, rr], "cam", "radar").unwrap(), p);
        assert!(close(got, want), "{got:?} vs {want:?}");
        assert!(radar_to_camera(&[direct], "cam", "lidar").is_none());
    }
}
