//! A simulated dataset on disk, in the layout the reference training reads plus the raw sensor frames:
//!
//! ```text
//! DIR/images/NAME.png    pseudo-RGB: R radar depth, G = B 8-bit thermal (what the model sees)
//! DIR/labels/NAME.txt    YOLO: `class cx cy w h`, normalised to the image size
//! DIR/thermal/NAME.png   16-bit thermal counts (centikelvin, Boson TLinear)
//! DIR/thermal8/NAME.png  8-bit thermal (the frame's own min-max, as `utm detect` maps 16-bit frames)
//! DIR/radar/NAME.csv     radar points `x,y,z` (metres, radar frame; f32 values written exactly)
//! DIR/meta/NAME.json     the scene: room, people, poses, distances, visibility, radar points,
//!                        and its conditions (`utm::sim::conditions`)
//! DIR/calib.json         the rig's calibration (one rig per dataset)
//! DIR/*/index.csv        `stamp,path` of each sensor folder, as a recording: thermal frames (and
//!                        images, thermal8) at 9 Hz, each radar cloud within 15 ms of its frame
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::geom::{HEIGHT, WIDTH};
use super::radar::Rig;
use super::rand::Rng;
use super::{simulate_frame, Mix, SimFrame};
use crate::error::{Result, UtmError};

const FOLDERS: [&str; 6] = ["images", "labels", "thermal", "thermal8", "radar", "meta"];

/// The rig of the dataset with seed `seed`.
pub fn rig(seed: u64) -> Rig {
    Rig::random(&mut Rng::for_frame(seed, u64::MAX))
}

/// The file stem of frame `index` of dataset `seed` (unique across splits made with other seeds).
pub fn frame_name(seed: u64, index: u64) -> String {
    format!("s{seed}_{index:06}")
}

/// YOLO label lines: `class cx cy w h`, normalised.
pub fn label_text(frame: &SimFrame) -> String {
    let (w, h) = (f64::from(WIDTH), f64::from(HEIGHT));
    let mut s = String::new();
    for l in &frame.labels {
        let [x1, y1, x2, y2] = l.bbox;
        let _ = writeln!(s, "{} {:.6} {:.6} {:.6} {:.6}", l.class, (x1 + x2) / 2.0 / w, (y1 + y2) / 2.0 / h, (x2 - x1) / w, (y2 - y1) / h);
    }
    s
}

/// The radar CSV of a frame.
pub fn points_csv(points: &[[f32; 3]]) -> String {
    let mut s = String::from("x,y,z\n");
    for p in points {
        let _ = writeln!(s, "{},{},{}", p[0], p[1], p[2]);
    }
    s
}

/// The calibration JSON of a rig.
pub fn calibration_json(rig: &Rig) -> String {
    let c = rig.calibration();
    let k: Vec<Vec<f64>> = (0..3).map(|r| (0..3).map(|col| c.k[(r, col)]).collect()).collect();
    let t: Vec<Vec<f64>> = (0..3).map(|r| (0..4).map(|col| c.t[(r, col)]).collect()).collect();
    let v = serde_json::json!({ "K": k, "T": t, "image_size": [c.width, c.height], "max_range": c.max_range });
    serde_json::to_string_pretty(&v).expect("plain values") + "\n"
}

/// The `meta/NAME.json` of a frame: the scene, its people and its conditions.
pub fn scene_json(frame: &SimFrame) -> String {
    let people: Vec<_> = frame
        .labels
        .iter()
        .map(|l| {
            serde_json::json!({
                "pose": l.pose.name(), "box": l.bbox, "distance": l.distance,
                "visible": l.visible, "behind_glass": l.behind_glass, "behind_curtain": l.behind_curtain, "insulated": l.insulated,
                "radar_points": l.radar_points,
            })
        })
        .collect();
    let s = &frame.scene;
    let mut v = serde_json::json!({
        "room": s.kind.name(), "ambient": s.ambient, "camera_height": s.camera.centre.y,
        "camera_pitch": s.camera.pitch_degrees(),
        "spotlight": !s.hotspots.is_empty(), "radar_points": frame.points.len(), "people": people,
        "agc": frame.agc,
        "conditions": super::conditions::conditions(frame),
    });
    // Recorded only where drawn: other frames' records stay as they were.
    if let Some(map) = v.as_object_mut() {
        if let Some(c) = &frame.camera {
            map.insert("camera".into(), c.json());
        }
        if let Some(d) = s.daylight {
            map.insert("daylight".into(), d.name().into());
        }
        if let Some(f) = &frame.fog {
            map.insert("fog_visibility".into(), f.visibility.into());
        }
        if let Some((az, el)) = frame.angle_noise {
            map.insert("radar_angle_noise".into(), serde_json::json!([az, el]));
        }
    }
    v.to_string() + "\n"
}

fn write(path: PathBuf, bytes: &[u8]) -> Result<()> {
    std::fs::write(&path, bytes).map_err(|e| UtmError::io(&path, e))
}

fn save_png<P, C>(img: &image::ImageBuffer<P, C>, path: PathBuf) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    img.save(&path).map_err(|e| UtmError::Output { path: path.display().to_string(), reason: e.to_string() })
}

/// Write frame `index` of dataset `seed` under `dir`.
pub fn write_frame(dir: &Path, seed: u64, index: u64, rig: &Rig, mix: &Mix) -> Result<()> {
    let f = simulate_frame(seed, index, rig, mix);
    let name = frame_name(seed, index);
    save_png(&f.pseudo_rgb, dir.join("images").join(format!("{name}.png")))?;
    save_png(&f.thermal16, dir.join("thermal").join(format!("{name}.png")))?;
    save_png(&f.thermal8, dir.join("thermal8").join(format!("{name}.png")))?;
    write(dir.join("labels").join(format!("{name}.txt")), label_text(&f).as_bytes())?;
    write(dir.join("radar").join(format!("{name}.csv")), points_csv(&f.points).as_bytes())?;
    write(dir.join("meta").join(format!("{name}.json")), scene_json(&f).as_bytes())
}

/// Write `count` frames of dataset `seed` seen by `rig` (the dataset's own, [`rig`], or it with
/// another depth scale) with the added conditions of `mix` under `dir` on `threads` threads,
/// calling `progress` after each frame. Frames do not depend on the thread count or order.
pub fn write_dataset(dir: &Path, count: u64, seed: u64, rig: &Rig, mix: &Mix, threads: usize, progress: &(dyn Fn() + Sync)) -> Result<()> {
    for f in FOLDERS {
        let p = dir.join(f);
        std::fs::create_dir_all(&p).map_err(|e| UtmError::io(&p, e))?;
    }
    write(dir.join("calib.json"), calibration_json(rig).as_bytes())?;
    let next = AtomicUsize::new(0);
    let failure = std::sync::Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed) as u64;
                if i >= count || failure.lock().map(|f| f.is_some()).unwrap_or(true) {
                    break;
                }
                if let Err(e) = write_frame(dir, seed, i, rig, mix) {
                    if let Ok(mut f) = failure.lock() {
                        f.get_or_insert(e);
                    }
                    break;
                }
                progress();
            });
        }
    });
    if let Ok(Some(e)) = failure.into_inner() {
        return Err(e);
    }
    write_indexes(dir, count, seed)
}

/// The first thermal stamp of a simulated recording (nanoseconds since the Unix epoch).
pub const FIRST_STAMP_NS: u64 = 1_700_000_000_000_000_000;
/// The thermal camera's frame period: 9 Hz, as the paper's FLIR Boson.
pub const THERMAL_PERIOD_NS: u64 = 111_111_111;
/// The most a radar cloud's stamp differs from its frame's (sensor clocks and trigger jitter).
pub const RADAR_JITTER_NS: u64 = 15_000_000;

/// The stamps of frame `index` of dataset `seed`: (thermal, radar).
pub fn frame_stamps(seed: u64, index: u64) -> (u64, u64) {
    let thermal = FIRST_STAMP_NS + index * THERMAL_PERIOD_NS;
    // A stream apart from the frames' own (they use indexes from 0 up, the rig u64::MAX).
    let jitter = Rng::for_frame(seed, u64::MAX - 1 - index).next_u64() % (2 * RADAR_JITTER_NS + 1);
    (thermal, thermal + jitter - RADAR_JITTER_NS)
}

/// `index.csv` of the sensor folders (see the module's layout).
fn write_indexes(dir: &Path, count: u64, seed: u64) -> Result<()> {
    let (mut frames, mut clouds) = (String::from("stamp,path\n"), String::from("stamp,path\n"));
    for i in 0..count {
        let (t, r) = frame_stamps(seed, i);
        let name = frame_name(seed, i);
        let _ = writeln!(frames, "{t},{name}.png");
        let _ = writeln!(clouds, "{r},{name}.csv");
    }
    for f in ["images", "thermal", "thermal8"] {
        write(dir.join(f).join("index.csv"), frames.as_bytes())?;
    }
    write(dir.join("radar").join("index.csv"), clouds.as_bytes())
}
