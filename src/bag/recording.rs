//! A thermal + radar recording in a ROS 2 bag: the thermal topic's `sensor_msgs/msg/Image`
//! frames, each paired with the radar topic's `sensor_msgs/msg/PointCloud2` nearest by header
//! stamp within a maximum skew (none: an empty radar channel), and the rig from the bag when it
//! has it: the thermal camera's `CameraInfo` and the radar-to-camera transform on `/tf_static`
//! (see [`Recording::calibration`]).
//!
//! Opening reads the bag once (headers, clouds, calibration); [`Recording::frames`] reads it again
//! on its own thread, decoding one thermal frame at a time, so a long recording never sits in
//! memory.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use super::cdr::CdrReader;
use super::geometry::{self, CameraInfo, Transform};
use super::msgs::{self, Header, ThermalImage};
use super::read::{Bag, BagMessage};
use super::write::BagWriter;
use crate::error::{Result, UtmError};
use crate::pre::{Calibration, Frame};

/// The topic of static transforms.
pub const TF_STATIC: &str = "/tf_static";
/// The thermal and radar topics read when none are given (as `utm simulate --bag` writes them).
pub const DEFAULT_THERMAL_TOPIC: &str = "/thermal/image";
/// The radar topic read when none is given.
pub const DEFAULT_RADAR_TOPIC: &str = "/radar/points";
const IMAGE: &str = "sensor_msgs/msg/Image";
const CLOUD: &str = "sensor_msgs/msg/PointCloud2";
const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";

/// Which topics hold what.
#[derive(Clone, Debug)]
pub struct Topics {
    /// The thermal topic (`sensor_msgs/msg/Image`).
    pub thermal: String,
    /// The radar topic (`sensor_msgs/msg/PointCloud2`).
    pub radar: String,
    /// The thermal camera's `CameraInfo`; None: the thermal topic's sibling `camera_info`, else
    /// the bag's only `CameraInfo` topic.
    pub camera_info: Option<String>,
}

/// Where a frame of [`Recording::frames`] came from.
#[derive(Clone, Debug, PartialEq)]
pub struct BagFrame {
    /// The thermal message's index on its topic, from 0.
    pub index: usize,
    /// The thermal message's log time, nanoseconds (0 on the error item of a stream whose
    /// reading thread could not start).
    pub log_time: u64,
    /// The thermal image's header; None where the message could not be decoded (its frame is
    /// then the error).
    pub header: Option<Header>,
    /// The stamp of the cloud paired with it (None: no cloud within the skew).
    pub radar_stamp_ns: Option<u64>,
}

/// An opened recording.
pub struct Recording {
    bag: Arc<Bag>,
    thermal_topic: String,
    radar_topic: String,
    camera_info_topic: Option<String>,
    /// Each thermal message's log time and header (None: undecodable).
    thermal: Vec<(u64, Option<Header>)>,
    /// Decoded clouds by header stamp.
    clouds: Arc<Vec<(u64, Vec<[f32; 3]>)>>,
    radar_frame: Option<String>,
    camera_info: Option<CameraInfo>,
    transforms: Vec<Transform>,
    /// Every topic and its type.
    topics: BTreeMap<String, String>,
    max_skew_ns: u64,
    skipped: Vec<UtmError>,
    left_out: usize,
}

/// What the first pass gathers.
#[derive(Default)]
struct Scan {
    thermal: Vec<(u64, Option<Header>)>,
    clouds: Vec<(u64, Vec<[f32; 3]>)>,
    radar_frame: Option<String>,
    camera_infos: BTreeMap<String, CameraInfo>,
    transforms: Vec<Transform>,
    topics: BTreeMap<String, String>,
    skipped: Vec<UtmError>,
    /// Thermal frames in damaged parts left out, and messages that could not be decoded.
    left_out: usize,
}

fn bad(bag: &Bag, topic: &str, index: usize, reason: String) -> UtmError {
    UtmError::Bag { path: bag.path().to_string(), topic: Some(topic.to_string()), index: Some(index), reason }
}

impl Scan {
    /// Take one message in; a message that cannot be decoded is an error, or with `skip_bad`
    /// left out and noted (a thermal frame is kept, as its error, for the stream to report).
    fn take(&mut self, bag: &Bag, topics: &Topics, m: &BagMessage, skip_bad: bool) -> Result<()> {
        let (topic, schema, index) = (m.topic(), m.schema(), m.index);
        if !self.topics.contains_key(topic) {
            self.topics.insert(topic.to_string(), schema.to_string());
        }
        let expect = |want: &str| -> Result<()> {
            if schema == want {
                Ok(())
            } else {
                Err(bad(bag, topic, index, format!("has type `{schema}`, not {want}")))
            }
        };
        let decoded: std::result::Result<(), String> = if topic == topics.thermal {
            expect(IMAGE)?;
            let header = CdrReader::new(&m.data).and_then(|mut r| Header::read(&mut r)).ok();
            self.thermal.push((m.log_time, header));
            Ok(())
        } else if topic == topics.radar {
            expect(CLOUD)?;
            msgs::read_cloud(&m.data).map(|(h, points)| {
                self.radar_frame.get_or_insert(h.frame_id);
                self.clouds.push((h.stamp_ns, points));
            })
        } else if schema == CAMERA_INFO {
            if self.camera_infos.contains_key(topic) {
                Ok(()) // the first one describes the camera
            } else {
                geometry::read_camera_info(&m.data).map(|info| {
                    self.camera_infos.insert(topic.to_string(), info);
                })
            }
        } else if topic == TF_STATIC {
            geometry::read_tf(&m.data).map(|t| self.transforms.extend(t))
        } else {
            Ok(())
        };
        match decoded {
            Ok(()) => Ok(()),
            Err(reason) if skip_bad => {
                self.skipped.push(bad(bag, topic, index, reason));
                self.left_out += 1;
                Ok(())
            }
            Err(reason) => Err(bad(bag, topic, index, reason)),
        }
    }
}

impl Recording {
    /// Read `path` (an `.mcap` file or a rosbag2 folder): the thermal frames' headers, every
    /// radar cloud, the camera info and static transforms. Errors: the bag is not MCAP or is
    /// damaged, a topic is missing (the error lists the bag's topics) or of another type, a
    /// cloud or transform cannot be decoded. With `skip_bad`, undecodable clouds and the damaged
    /// end of a bag are left out and listed in [`Recording::skipped`] instead.
    pub fn open(path: &Path, topics: &Topics, max_skew_ns: u64, skip_bad: bool) -> Result<Recording> {
        let bag = Bag::open(path)?;
        let mut scan = Scan::default();
        for m in bag.messages() {
            match m {
                Ok(m) => scan.take(&bag, topics, &m, skip_bad)?,
                Err(d) if skip_bad && d.skippable => {
                    scan.left_out += d.lost.iter().filter(|(t, _)| *t == topics.thermal).map(|(_, r)| r.len()).sum::<usize>();
                    scan.skipped.push(d.error);
                }
                Err(d) => return Err(d.error),
            }
        }
        for (topic, what) in [(&topics.thermal, "thermal"), (&topics.radar, "radar")] {
            if !scan.topics.contains_key(topic) {
                return Err(bag.error(format!("has no {what} topic `{topic}`; its topics are {}", list(&scan.topics))));
            }
        }
        let camera_info_topic = camera_info_topic(&bag, topics, &scan)?;
        let camera_info = camera_info_topic.as_ref().and_then(|t| scan.camera_infos.remove(t));
        scan.clouds.sort_by_key(|c| c.0);
        Ok(Recording {
            thermal_topic: topics.thermal.clone(),
            radar_topic: topics.radar.clone(),
            camera_info_topic,
            thermal: scan.thermal,
            clouds: Arc::new(scan.clouds),
            radar_frame: scan.radar_frame,
            camera_info,
            transforms: scan.transforms,
            topics: scan.topics,
            max_skew_ns,
            skipped: scan.skipped,
            left_out: scan.left_out,
            bag: Arc::new(bag),
        })
    }

    /// The number of thermal frames.
    pub fn len(&self) -> usize {
        self.thermal.len()
    }

    /// Whether the recording has no thermal frames.
    pub fn is_empty(&self) -> bool {
        self.thermal.is_empty()
    }

    /// Every topic of the bag and its type.
    pub fn topics(&self) -> &BTreeMap<String, String> {
        &self.topics
    }

    /// What `skip_bad` left out: damaged chunks and summaries (failing their CRCs), undecodable
    /// clouds or transforms, a damaged end of a file.
    pub fn skipped(&self) -> &[UtmError] {
        &self.skipped
    }

    /// How many bad items `skip_bad` left out: each thermal frame of a damaged chunk, and each
    /// message that could not be decoded.
    pub fn left_out(&self) -> usize {
        self.left_out
    }

    /// Per file, the CRCs its writer did not store (see [`Bag::integrity_gaps`]).
    pub fn integrity_gaps(&self) -> Vec<String> {
        self.bag.integrity_gaps()
    }

    /// The camera-info topic the intrinsics come from, if any.
    pub fn camera_info_topic(&self) -> Option<&str> {
        self.camera_info_topic.as_deref()
    }

    /// The rig as the bag describes it: K and the image size from the thermal camera's
    /// `CameraInfo`, T from `/tf_static` between the thermal and radar headers' frame ids, and
    /// `max_range` (a bag has no place for the depth scale; 16-bit frames map by their own
    /// minimum and maximum). An error names what the bag lacks.
    pub fn calibration(&self, max_range: f64) -> Result<Calibration> {
        let info = self.camera_info.as_ref().ok_or_else(|| {
            self.bag.error(format!("has no sensor_msgs/msg/CameraInfo for the thermal camera (its topics are {}); give a calibration file", list(&self.topics)))
        })?;
        let camera = self.thermal.iter().find_map(|(_, h)| h.as_ref()).map(|h| h.frame_id.as_str()).unwrap_or(&info.header.frame_id);
        let radar = self.radar_frame.as_deref().unwrap_or_default();
        let t = geometry::radar_to_camera(&self.transforms, camera, radar).ok_or_else(|| {
            let have: Vec<String> = self.transforms.iter().map(|t| format!("{} -> {}", t.parent, t.child)).collect();
            self.bag.error(format!(
                "{TF_STATIC} has no transform between the camera's frame `{camera}` and the radar's `{radar}` (it has [{}]); give a calibration file",
                have.join(", ")
            ))
        })?;
        let calib = Calibration {
            k: nalgebra::Matrix3::from_row_slice(&info.k),
            t: nalgebra::Matrix3x4::from_fn(|r, c| t[r][c]),
            width: info.width,
            height: info.height,
            max_range,
            thermal_range: None,
        };
        calib.validated(&format!("{} (CameraInfo and {TF_STATIC})", self.bag.path()))
    }

    /// The thermal frames in order, each with its paired cloud projected through `calib`, read
    /// on a thread of their own one frame ahead: items for [`crate::Detector::run_stream`].
    pub fn frames(&self, calib: &Calibration) -> impl Iterator<Item = (BagFrame, Result<Frame>)> + Send + 'static {
        let (tx, rx) = std::sync::mpsc::sync_channel(0);
        let (bag, clouds, calib) = (Arc::clone(&self.bag), Arc::clone(&self.clouds), calib.clone());
        let (topic, thermal, skew) = (self.thermal_topic.clone(), self.thermal.clone(), self.max_skew_ns);
        let spawned = std::thread::Builder::new().name("utm-bag".into()).spawn(move || {
            // The same messages the scan kept: it left out the same damaged parts, or failed.
            let images = bag.messages().filter_map(|m| m.ok()).filter(|m| m.topic() == topic);
            for (m, (log_time, header)) in images.zip(thermal) {
                let index = m.index;
                let cloud = header.as_ref().and_then(|h| crate::seq::nearest(&clouds, h.stamp_ns).filter(|c| c.0.abs_diff(h.stamp_ns) <= skew));
                let frame = thermal_frame(&m.data, cloud.map_or(&[][..], |c| &c.1), &calib).map_err(|reason| bad(&bag, &topic, index, reason));
                let tag = BagFrame { index, log_time, header, radar_stamp_ns: cloud.map(|c| c.0) };
                if tx.send((tag, frame)).is_err() {
                    break; // the stream was dropped
                }
            }
        });
        if let Err(e) = spawned {
            // No thread: one item saying so, rather than a recording that looks empty.
            let tag = BagFrame { index: 0, log_time: 0, header: None, radar_stamp_ns: None };
            let error = Err(UtmError::Backend(format!("cannot start the bag-reading thread: {e}")));
            let (tx, rx2) = std::sync::mpsc::sync_channel(1);
            let _ = tx.send((tag, error));
            return rx2.into_iter();
        }
        rx.into_iter()
    }

    /// Copy the recording's own messages (thermal, radar, camera info, static transforms) into
    /// `out`, so a bag of results shows the frames under them.
    pub fn copy_into(&self, out: &mut BagWriter) -> Result<()> {
        let keep = |t: &str| t == self.thermal_topic || t == self.radar_topic || t == TF_STATIC || Some(t) == self.camera_info_topic.as_deref();
        for m in self.bag.messages().filter_map(|m| m.ok()) {
            if keep(m.topic()) {
                out.copy(&m)?;
            }
        }
        Ok(())
    }
}

/// A thermal image message and its cloud as a frame (the error's text names what is wrong).
fn thermal_frame(data: &[u8], points: &[[f32; 3]], calib: &Calibration) -> std::result::Result<Frame, String> {
    let (_, image) = msgs::read_image(data)?;
    let frame = match &image {
        ThermalImage::Grey(g) => Frame::from_sensors(g, points, calib),
        ThermalImage::Counts(c) => Frame::from_sensors16(c, points, calib),
    };
    frame.map_err(|e| e.to_string())
}

/// `topic (type), ...` of a bag.
fn list(topics: &BTreeMap<String, String>) -> String {
    if topics.is_empty() {
        return "none (it holds no messages)".into();
    }
    topics.iter().map(|(t, ty)| format!("{t} ({ty})")).collect::<Vec<_>>().join(", ")
}

/// The camera-info topic: the one named, else the thermal topic's sibling `camera_info`, else the
/// bag's only `CameraInfo` topic; None when the bag has none (then a calibration file is needed).
fn camera_info_topic(bag: &Bag, topics: &Topics, scan: &Scan) -> Result<Option<String>> {
    if let Some(t) = &topics.camera_info {
        return match scan.camera_infos.contains_key(t) {
            true => Ok(Some(t.clone())),
            false => Err(bag.error(format!("has no CameraInfo on `{t}`; its topics are {}", list(&scan.topics)))),
        };
    }
    let sibling = match topics.thermal.rsplit_once('/') {
        Some((ns, _)) => format!("{ns}/camera_info"),
        None => "camera_info".into(),
    };
    if scan.camera_infos.contains_key(&sibling) {
        return Ok(Some(sibling));
    }
    Ok(match scan.camera_infos.len() {
        1 => scan.camera_infos.keys().next().cloned(),
        _ => None,
    })
}
