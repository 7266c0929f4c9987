//! A simulated recording as a ROS 2 bag (`utm simulate --bag`), stamped as a rig records one:
//! 16-bit thermal frames (`mono16`) and their `CameraInfo` at 9 Hz, radar clouds at 10 Hz with a
//! few milliseconds of stamp jitter, and the rig's extrinsics once on `/tf_static`.
//!
//! The simulator's frames are independent scenes, so each radar message carries the cloud of the
//! frame nearest to it in time (one radar message in ten repeats a frame's cloud). With the two
//! rates and jitter under 5 ms, every thermal frame's nearest cloud is its own and lies within
//! 50 ms (the offsets cycle through multiples of 11.1 ms, at most 44.4 ms), so a run with the
//! default `--max-skew` sees the frames `utm simulate --out` writes as pictures.

use std::path::Path;

use nalgebra::UnitQuaternion;

use super::dataset::{self, FIRST_STAMP_NS, THERMAL_PERIOD_NS};
use super::radar::Rig;
use super::rand::Rng;
use super::{simulate_frame, Mix, SimFrame};
use crate::bag::geometry::{write_camera_info, write_tf, CameraInfo, Transform};
use crate::bag::msgs::{write_cloud, write_image, Header, ThermalImage};
use crate::bag::recording::TF_STATIC;
use crate::bag::schemas::{CAMERA_INFO, IMAGE, POINT_CLOUD2, TF_MESSAGE};
use crate::bag::BagWriter;
use crate::error::Result;

/// The topics written: the ones `utm detect --bag` reads by default, and the thermal topic's
/// sibling `camera_info`.
pub const THERMAL_TOPIC: &str = crate::bag::DEFAULT_THERMAL_TOPIC;
/// The thermal camera's `CameraInfo` topic, the thermal topic's sibling.
pub const CAMERA_INFO_TOPIC: &str = "/thermal/camera_info";
/// The radar clouds' topic.
pub const RADAR_TOPIC: &str = crate::bag::DEFAULT_RADAR_TOPIC;
/// The sensors' frame ids (the camera's optical frame, the radar's own).
pub const THERMAL_FRAME: &str = "thermal";
/// The radar's frame id.
pub const RADAR_FRAME: &str = "radar";
/// The radar's period (10 Hz) and the most its stamps stray from it.
pub const RADAR_PERIOD_NS: u64 = 100_000_000;
/// The most a radar stamp strays from its period's tick, nanoseconds (5 ms).
pub const RADAR_JITTER_NS: u64 = 5_000_000;
/// How long after its stamp each message reaches the recorder.
const THERMAL_DELAY_NS: u64 = 3_000_000;
const RADAR_DELAY_NS: u64 = 2_000_000;

/// The stamp of radar message `j` of the recording with seed `seed`.
pub fn radar_stamp(seed: u64, j: u64) -> u64 {
    let jitter = Rng::for_frame(seed, u64::MAX / 2 - j).next_u64() % (2 * RADAR_JITTER_NS + 1);
    FIRST_STAMP_NS + j * RADAR_PERIOD_NS + jitter - RADAR_JITTER_NS
}

/// The frame whose thermal stamp is nearest to `stamp`, among `count` frames.
fn nearest_frame(stamp: u64, count: u64) -> u64 {
    let k = (stamp.saturating_sub(FIRST_STAMP_NS) + THERMAL_PERIOD_NS / 2) / THERMAL_PERIOD_NS;
    k.min(count - 1)
}

/// Write `count` frames of dataset `seed` seen by `rig` (the dataset's own, [`dataset::rig`], or
/// it with another radar angle noise; the bag stores raw points, so the rig's `max_range` does
/// not enter) with `mix`'s added conditions as a bag at `path`, simulating `threads` frames at a
/// time and calling `progress` after each frame.
pub fn write_bag(path: &Path, count: u64, seed: u64, rig: &Rig, mix: &Mix, threads: usize, progress: &(dyn Fn() + Sync)) -> Result<()> {
    if count == 0 {
        return Err(crate::error::UtmError::setting("count", "a simulated bag needs at least one frame"));
    }
    let calib = rig.calibration();
    let mut out = BagWriter::create(path)?;
    let q = UnitQuaternion::from_matrix(&rig.r);
    let tf = Transform { parent: THERMAL_FRAME.into(), child: RADAR_FRAME.into(), translation: rig.t.into(), rotation: [q.i, q.j, q.k, q.w] };
    out.write(TF_STATIC, TF_MESSAGE, FIRST_STAMP_NS, &write_tf(FIRST_STAMP_NS, &[tf]))?;
    let k: [f64; 9] = std::array::from_fn(|i| calib.k[(i / 3, i % 3)]);
    let last_radar_stamp = FIRST_STAMP_NS + (count - 1) * THERMAL_PERIOD_NS + THERMAL_PERIOD_NS / 2;
    let mut radar = 0u64;
    let batch = threads.max(1) as u64;
    for start in (0..count).step_by(batch as usize) {
        let frames: Vec<SimFrame> = std::thread::scope(|s| {
            let jobs: Vec<_> = (start..count.min(start + batch)).map(|i| s.spawn(move || simulate_frame(seed, i, rig, mix))).collect();
            jobs.into_iter().map(|j| j.join().expect("the simulator does not panic")).collect()
        });
        for (i, f) in (start..).zip(frames) {
            let (stamp, _) = dataset::frame_stamps(seed, i);
            let header = Header { stamp_ns: stamp, frame_id: THERMAL_FRAME.into() };
            out.write(THERMAL_TOPIC, IMAGE, stamp + THERMAL_DELAY_NS, &write_image(&header, &ThermalImage::Counts(f.thermal16)))?;
            let info = CameraInfo { header: header.clone(), width: calib.width, height: calib.height, k };
            out.write(CAMERA_INFO_TOPIC, CAMERA_INFO, stamp + THERMAL_DELAY_NS, &write_camera_info(&info))?;
            // The radar messages nearest to this frame carry its cloud.
            loop {
                let r = radar_stamp(seed, radar);
                if r > last_radar_stamp || nearest_frame(r, count) != i {
                    break;
                }
                let header = Header { stamp_ns: r, frame_id: RADAR_FRAME.into() };
                out.write(RADAR_TOPIC, POINT_CLOUD2, r + RADAR_DELAY_NS, &write_cloud(&header, &f.points))?;
                radar += 1;
            }
            progress();
        }
    }
    out.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_frame_has_its_own_cloud_nearest_and_within_50_ms() {
        let count = 200;
        let radar: Vec<u64> = (0..).map(|j| radar_stamp(7, j)).take_while(|r| *r < FIRST_STAMP_NS + count * THERMAL_PERIOD_NS).collect();
        let rate = radar.len() as f64 / (count as f64 / 9.0);
        assert!((rate - 10.0).abs() < 0.3, "radar at {rate:.2} Hz");
        for k in 0..count {
            let t = FIRST_STAMP_NS + k * THERMAL_PERIOD_NS;
            let near = radar.iter().min_by_key(|r| r.abs_diff(t)).unwrap();
            assert!(near.abs_diff(t) < 50_000_000, "frame {k}: {} ms", near.abs_diff(t) as f64 / 1e6);
            assert_eq!(nearest_frame(*near, count), k, "frame {k}'s nearest cloud is its own");
        }
    }
}
