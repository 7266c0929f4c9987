//! The message definitions utm writes into bags, as MCAP's `ros2msg` schema encoding wants them:
//! the root type's `.msg` fields, then each type it depends on once (depth first, dependencies in
//! name order, as rosbag2 writes them) after a line of 80 `=` and `MSG: pkg/Type`. The field
//! lists are those of ROS 2 Humble and later (vision_msgs 4, foxglove_msgs 2.2+), comments left
//! out, so any MCAP reader can decode utm's bags without the packages installed.

/// A message type: its name as a schema names it (`pkg/msg/Type`) and its definition text.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Schema(pub &'static str);

/// `sensor_msgs/msg/Image`: thermal frames and variance maps.
pub const IMAGE: Schema = Schema("sensor_msgs/msg/Image");
/// `sensor_msgs/msg/PointCloud2`: radar clouds.
pub const POINT_CLOUD2: Schema = Schema("sensor_msgs/msg/PointCloud2");
/// `sensor_msgs/msg/CameraInfo`: the thermal camera's image size and intrinsics.
pub const CAMERA_INFO: Schema = Schema("sensor_msgs/msg/CameraInfo");
/// `tf2_msgs/msg/TFMessage`: the rig's transforms on `/tf_static`.
pub const TF_MESSAGE: Schema = Schema("tf2_msgs/msg/TFMessage");
/// `vision_msgs/msg/Detection2DArray`: one frame's detections.
pub const DETECTION2D_ARRAY: Schema = Schema("vision_msgs/msg/Detection2DArray");
/// `foxglove_msgs/msg/ImageAnnotations`: one frame's boxes and labels drawn for Foxglove.
pub const IMAGE_ANNOTATIONS: Schema = Schema("foxglove_msgs/msg/ImageAnnotations");

/// Each type's fields (`pkg/Type` as `.msg` files name their fields' types) and the types they use.
const TYPES: &[(&str, &str, &[&str])] = &[
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n", &[]),
    ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n", &["builtin_interfaces/Time"]),
    ("sensor_msgs/Image", "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n", &["std_msgs/Header"]),
    (
        "sensor_msgs/PointField",
        "uint8 INT8 = 1\nuint8 UINT8 = 2\nuint8 INT16 = 3\nuint8 UINT16 = 4\nuint8 INT32 = 5\nuint8 UINT32 = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n",
        &[],
    ),
    (
        "sensor_msgs/PointCloud2",
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        &["sensor_msgs/PointField", "std_msgs/Header"],
    ),
    ("sensor_msgs/RegionOfInterest", "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n", &[]),
    (
        "sensor_msgs/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
        &["sensor_msgs/RegionOfInterest", "std_msgs/Header"],
    ),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n", &[]),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n", &[]),
    ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n", &[]),
    ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation\n", &["geometry_msgs/Quaternion", "geometry_msgs/Vector3"]),
    ("geometry_msgs/TransformStamped", "std_msgs/Header header\nstring child_frame_id\nTransform transform\n", &["geometry_msgs/Transform", "std_msgs/Header"]),
    ("tf2_msgs/TFMessage", "geometry_msgs/TransformStamped[] transforms\n", &["geometry_msgs/TransformStamped"]),
    ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n", &["geometry_msgs/Point", "geometry_msgs/Quaternion"]),
    ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance\n", &["geometry_msgs/Pose"]),
    ("vision_msgs/Point2D", "float64 x\nfloat64 y\n", &[]),
    ("vision_msgs/Pose2D", "vision_msgs/Point2D position\nfloat64 theta\n", &["vision_msgs/Point2D"]),
    ("vision_msgs/BoundingBox2D", "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n", &["vision_msgs/Pose2D"]),
    ("vision_msgs/ObjectHypothesis", "string class_id\nfloat64 score\n", &[]),
    ("vision_msgs/ObjectHypothesisWithPose", "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n", &["geometry_msgs/PoseWithCovariance", "vision_msgs/ObjectHypothesis"]),
    (
        "vision_msgs/Detection2D",
        "std_msgs/Header header\nObjectHypothesisWithPose[] results\nBoundingBox2D bbox\nstring id\n",
        &["std_msgs/Header", "vision_msgs/BoundingBox2D", "vision_msgs/ObjectHypothesisWithPose"],
    ),
    ("vision_msgs/Detection2DArray", "std_msgs/Header header\nDetection2D[] detections\n", &["std_msgs/Header", "vision_msgs/Detection2D"]),
    ("foxglove_msgs/Point2", "float64 x\nfloat64 y\n", &[]),
    ("foxglove_msgs/Color", "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n", &[]),
    (
        "foxglove_msgs/CircleAnnotation",
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\nfloat64 thickness\nfoxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color\n",
        &["builtin_interfaces/Time", "foxglove_msgs/Color", "foxglove_msgs/Point2"],
    ),
    (
        "foxglove_msgs/PointsAnnotation",
        "builtin_interfaces/Time timestamp\nuint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\nuint8 LINE_LIST=4\nuint8 type\nfoxglove_msgs/Point2[] points\nfoxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\nfoxglove_msgs/Color fill_color\nfloat64 thickness\n",
        &["builtin_interfaces/Time", "foxglove_msgs/Color", "foxglove_msgs/Point2"],
    ),
    (
        "foxglove_msgs/TextAnnotation",
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\nfloat64 font_size\nfoxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color\n",
        &["builtin_interfaces/Time", "foxglove_msgs/Color", "foxglove_msgs/Point2"],
    ),
    (
        "foxglove_msgs/ImageAnnotations",
        "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\nfoxglove_msgs/TextAnnotation[] texts\n",
        &["foxglove_msgs/CircleAnnotation", "foxglove_msgs/PointsAnnotation", "foxglove_msgs/TextAnnotation"],
    ),
];

const SEPARATOR: &str = "================================================================================";

fn entry(name: &str) -> &'static (&'static str, &'static str, &'static [&'static str]) {
    TYPES.iter().find(|t| t.0 == name).unwrap_or_else(|| panic!("schemas.rs defines {name}"))
}

impl Schema {
    /// The `ros2msg` definition text: the root's fields, then every dependency once.
    pub fn definition(self) -> String {
        let root = self.0.replacen("/msg/", "/", 1);
        let (_, fields, deps) = entry(&root);
        let mut seen = vec![root];
        let mut text = fields.to_string();
        add_deps(deps, &mut seen, &mut text);
        text
    }
}

fn add_deps(deps: &[&str], seen: &mut Vec<String>, text: &mut String) {
    for dep in deps {
        if seen.iter().any(|s| s == dep) {
            continue;
        }
        seen.push(dep.to_string());
        let (_, fields, more) = entry(dep);
        text.push_str(&format!("{SEPARATOR}\nMSG: {dep}\n{fields}"));
        add_deps(more, seen, text);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The complex field types of a `.msg` body (not primitives), qualified with `pkg`.
    fn used_types(fields: &str, pkg: &str) -> Vec<String> {
        const PRIMITIVES: [&str; 14] =
            ["bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "string"];
        let mut out: Vec<String> = fields
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .map(|t| t.split('[').next().unwrap_or(t))
            .filter(|t| !PRIMITIVES.contains(t))
            .map(|t| if t.contains('/') { t.to_string() } else { format!("{pkg}/{t}") })
            .collect();
        out.sort();
        out.dedup();
        out
    }

    #[test]
    fn every_type_lists_exactly_the_types_its_fields_use() {
        for (name, fields, deps) in TYPES {
            let pkg = name.split('/').next().unwrap();
            let mut listed: Vec<String> = deps.iter().map(|d| d.to_string()).collect();
            assert!(listed.is_sorted(), "{name}: dependencies in name order");
            listed.sort();
            assert_eq!(used_types(fields, pkg), listed, "{name}");
        }
    }

    #[test]
    fn definitions_hold_each_dependency_once_after_a_separator() {
        let text = DETECTION2D_ARRAY.definition();
        assert!(text.starts_with("std_msgs/Header header\nDetection2D[] detections\n"));
        let msgs: Vec<&str> = text.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
        assert_eq!(msgs.iter().filter(|m| **m == "std_msgs/Header").count(), 1);
        for m in ["vision_msgs/Detection2D", "vision_msgs/BoundingBox2D", "vision_msgs/Point2D", "geometry_msgs/Quaternion", "builtin_interfaces/Time"] {
            assert!(msgs.contains(&m), "{m} in {msgs:?}");
        }
        assert_eq!(text.lines().filter(|l| *l == SEPARATOR).count(), msgs.len());
        for s in [IMAGE, POINT_CLOUD2, CAMERA_INFO, TF_MESSAGE, IMAGE_ANNOTATIONS] {
            assert!(s.definition().contains("MSG: builtin_interfaces/Time"), "{}", s.0);
        }
    }
}
