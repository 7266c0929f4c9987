//! The shipped checkpoints in weights/: the UTM default finds the people in simulated frames it
//! never saw (a split seed used nowhere else) and in the README's example frame; the baselines
//! (UTM with vanilla addition, thermal-only TOD) load and detect too; the far-scene checkpoint runs at
//! 640, finds the people of unseen street frames that the default loses, and makes fewer false
//! detections on streets with a long-range radar than with its channel emptied, and finds people
//! in coats or behind glass that the camera loses; its thermal-only twin finds the street people
//! from the thermal channel alone.

use std::path::{Path, PathBuf};

use utm::eval::metrics::iou;
use utm::eval::PredBox;
use utm::sim::{dataset, simulate_frame, Label};
use utm::{DetectParams, Detector, Device, Frame};

/// A label counts as found by a detection (at the detect default conf 0.25) with at least this IoU.
const FOUND_IOU: f64 = 0.5;
/// Share of the labelled people the shipped UTM checkpoint must find (the stage-7 UGF finds 69 of
/// this test's 82 people at conf 0.25, the stage-6 and stage-5 ones 65, the stage-4 one 67: 0.84,
/// 0.79 and 0.82).
const MIN_RECALL: f64 = 0.75;
/// Detections matching no person, per frame, at most.
const MAX_FALSE_PER_FRAME: f64 = 0.5;
/// Split seed of this test's frames (training used 1000, validation 2000, testing 3000).
const SEED: u64 = 4242;

fn weights(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("weights").join(name)
}

/// (found labels, labels, unmatched detections) over frames of the `SEED` split.
fn score(det: &mut Detector, frames: u64) -> (usize, usize, usize) {
    score_mix(det, SEED, frames, &utm::sim::Mix::default())
}

/// (found labels, labels, unmatched detections) over the first `frames` frames of split `seed` with
/// the conditions `mix`, at the checkpoint's own size.
fn score_mix(det: &mut Detector, seed: u64, frames: u64, mix: &utm::sim::Mix) -> (usize, usize, usize) {
    score_frames(det, seed, frames, mix, false)
}

/// [`score_mix`], with every frame's radar channel emptied where `no_radar`.
fn score_frames(det: &mut Detector, seed: u64, frames: u64, mix: &utm::sim::Mix, no_radar: bool) -> (usize, usize, usize) {
    score_people(det, seed, frames, mix, no_radar, |_| true)
}

/// (found, counted, unmatched detections) over the first `frames` frames of split `seed`: the
/// people found among those that `counts` picks, and the detections matching nobody at all.
fn score_people(det: &mut Detector, seed: u64, frames: u64, mix: &utm::sim::Mix, no_radar: bool, counts: impl Fn(&Label) -> bool) -> (usize, usize, usize) {
    let rig = dataset::rig(seed);
    let (mut found, mut counted, mut spurious) = (0, 0, 0);
    for i in 0..frames {
        let f = simulate_frame(seed, i, &rig, mix);
        let mut picture = f.pseudo_rgb.clone();
        if no_radar {
            picture.pixels_mut().for_each(|p| p.0[0] = 0);
        }
        let out = det.detect(&Frame::Picture(picture), &DetectParams::default()).unwrap();
        let boxes: Vec<[f64; 4]> = out.detections.iter().map(|d| PredBox::from(d).bbox).collect();
        let picked: Vec<&Label> = f.labels.iter().filter(|l| counts(l)).collect();
        counted += picked.len();
        found += picked.iter().filter(|l| boxes.iter().any(|b| iou(b, &l.bbox) >= FOUND_IOU)).count();
        spurious += boxes.iter().filter(|b| f.labels.iter().all(|l| iou(b, &l.bbox) < FOUND_IOU)).count();
    }
    (found, counted, spurious)
}

#[test]
fn shipped_utm_finds_people_in_unseen_frames() {
    let mut det = Detector::from_file(&weights("utm-ugf.safetensors"), Device::Cpu).unwrap();
    assert!(det.is_utm());
    // 48 frames (82 people): over 12 (19 people) one person moved the recall by 0.05.
    let frames = 48;
    let (found, labels, spurious) = score(&mut det, frames);
    println!("shipped UTM: found {found} of {labels} people in {frames} frames, {spurious} unmatched detections");
    assert!(labels >= 48, "{labels} people in the test frames");
    assert!(found as f64 >= MIN_RECALL * labels as f64, "found {found} of {labels}");
    assert!(spurious as f64 <= MAX_FALSE_PER_FRAME * frames as f64, "{spurious} detections match nobody");
}

fn read_labels(path: &Path, w: f64, h: f64) -> Vec<[f64; 4]> {
    utm::eval::files::read_labels(path).unwrap().iter().map(|g| [g.bbox[0] * w, g.bbox[1] * h, g.bbox[2] * w, g.bbox[3] * h]).collect()
}

#[test]
fn readme_example_frame_is_detected_from_either_input() {
    let ex = weights("example");
    let labels = read_labels(&ex.join("labels/example.txt"), 640.0, 512.0);
    let mut det = Detector::from_file(&weights("utm-ugf.safetensors"), Device::Cpu).unwrap();
    let picture = Frame::from_path(&ex.join("images/example.png")).unwrap();
    let sensors = Frame::from_sensor_files(&ex.join("thermal/example.png"), &ex.join("radar/example.csv"), &ex.join("calib.json"), utm::Palette::Auto).unwrap();
    for frame in [picture, sensors] {
        let out = det.detect(&frame, &DetectParams::default()).unwrap();
        for l in &labels {
            let best = out.detections.iter().map(|d| iou(&PredBox::from(d).bbox, l)).fold(0.0, f64::max);
            assert!(best >= FOUND_IOU, "person at {l:?} not found (best IoU {best:.2}) among {:?}", out.detections);
        }
    }
}

#[test]
fn shipped_utms_declare_the_depth_scale_of_the_example_calibration() {
    let calib = utm::pre::Calibration::from_file(&weights("example").join("calib.json")).unwrap();
    for name in ["utm-ugf.safetensors", "utm-va.safetensors", "utm-ugf-far.safetensors"] {
        let det = Detector::from_file(&weights(name), Device::Cpu).unwrap();
        assert_eq!(det.max_range(), Some(calib.max_range), "{name}: the simulator's 12 m, which it trained on");
        assert!(det.depth_warning(&calib).is_none());
    }
    assert_eq!(Detector::shipped(Device::Cpu).unwrap().max_range(), Some(12.0), "the built-in copy is the file");
}

#[test]
fn shipped_baselines_load_and_detect() {
    for name in ["utm-va.safetensors", "tod.safetensors"] {
        let mut det = Detector::from_file(&weights(name), Device::Cpu).unwrap();
        let (found, labels, _) = score(&mut det, 4);
        println!("{name}: found {found} of {labels}");
        assert!(found * 2 >= labels, "{name} found {found} of {labels}");
    }
}

#[test]
fn simulate_then_eval_from_the_command_line() {
    let dir = std::env::temp_dir().join(format!("utm-sim-eval-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let utm = |args: &[&str]| std::process::Command::new(env!("CARGO_BIN_EXE_utm")).args(args).output().unwrap();
    let d = dir.display().to_string();
    let sim = utm(&["simulate", "--out", &d, "--count", "3", "--seed", "4343"]);
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let plot = dir.join("pr.png").display().to_string();
    let ev = utm(&["eval", "--data", &d, "--device", "cpu", "--json", "--plot", &plot]);
    assert!(ev.status.success(), "{}", String::from_utf8_lossy(&ev.stderr));
    let v: serde_json::Value = serde_json::from_slice(&ev.stdout).unwrap();
    assert_eq!(v["report"]["images"], 3);
    let labels = v["report"]["labels"].as_u64().unwrap();
    assert!(labels >= 1 && v["report"]["ap"][0].as_f64().unwrap() > 0.5, "{v}");
    assert!(image::open(&plot).is_ok());
    std::fs::remove_dir_all(&dir).ok();
}

/// Split seed of the far-scene test's street frames (used nowhere else).
const STREET_SEED: u64 = 4646;
/// Split seed of the far-scene test's streets seen by the long-range radar (used nowhere else).
const LONG_RADAR_SEED: u64 = 4747;
/// Share of the street frames' people the far-scene checkpoint must find at its own size (the
/// stage-24 one finds 45 of this test's 82 at conf 0.25, the stage-22 one 48, the stage-21 one 44; one
/// person is 0.012).
const FAR_MIN_RECALL: f64 = 0.45;
/// How many more of them, as a share of the people, it must find than the default checkpoint at its
/// own size, 320 (which finds 18: the stage-21 far checkpoint finds 0.32 more).
const FAR_MIN_GAIN: f64 = 0.2;

#[test]
fn shipped_far_checkpoint_runs_at_640_and_finds_street_people_the_default_loses() {
    let mut far = Detector::from_file(&weights("utm-ugf-far.safetensors"), Device::Cpu).unwrap();
    assert!(far.is_utm());
    assert_eq!(far.default_size(), 640, "the far-scene checkpoint runs at 640 unless told otherwise");
    let mut default = Detector::from_file(&weights("utm-ugf.safetensors"), Device::Cpu).unwrap();
    let streets = utm::sim::Mix { outdoor: 1.0, camera: 0.5, ..Default::default() };
    let frames = 40;
    let (found, labels, spurious) = score_mix(&mut far, STREET_SEED, frames, &streets);
    let (found_default, _, _) = score_mix(&mut default, STREET_SEED, frames, &streets);
    println!("far-scene UTM: found {found} of {labels} street people in {frames} frames ({spurious} unmatched); the default {found_default}");
    assert!(labels >= 60, "{labels} people in the street frames");
    assert!(found as f64 >= FAR_MIN_RECALL * labels as f64, "found {found} of {labels}");
    assert!(found as f64 >= found_default as f64 + FAR_MIN_GAIN * labels as f64, "found {found}, the default {found_default}, of {labels}");
    assert!(spurious as f64 <= MAX_FALSE_PER_FRAME * frames as f64, "{spurious} detections match nobody");
}

/// The far-scene checkpoint was trained on streets seen by a long-range radar as well: on unseen
/// ones (`--conditions longrange`) the radar makes its detections surer: fewer false ones than
/// with the radar channel emptied, for about as many people found (stage 24's: 4 against 9 false,
/// 53 and 54 of 97 found; stage 22's 5 against 9, 52 and 55; on 300 such frames stage 24's
/// mAP50:95 is 0.336 against 0.337 emptied: the radar removes false detections more than it adds
/// people).
#[test]
fn shipped_far_checkpoint_uses_a_long_range_radar_on_streets() {
    let mut far = Detector::from_file(&weights("utm-ugf-far.safetensors"), Device::Cpu).unwrap();
    let streets = utm::sim::Mix { outdoor: 1.0, camera: 0.5, longrange: 1.0, ..Default::default() };
    let frames = 40;
    let (found, labels, spurious) = score_frames(&mut far, LONG_RADAR_SEED, frames, &streets, false);
    let (found_thermal, _, spurious_thermal) = score_frames(&mut far, LONG_RADAR_SEED, frames, &streets, true);
    println!("far-scene UTM, long-range radar: found {found} of {labels} ({spurious} unmatched); radar emptied {found_thermal} ({spurious_thermal} unmatched)");
    assert!(labels >= 60, "{labels} people in the street frames");
    assert!(found as f64 + 0.05 * labels as f64 >= found_thermal as f64, "found {found} with the radar, {found_thermal} without");
    assert!(spurious < spurious_thermal, "{spurious} unmatched detections with the radar, {spurious_thermal} without");
}

/// The far-scene checkpoint's thermal-only twin, for far scenes seen by a thermal camera alone:
/// it runs at 640 and finds the street people the default loses, reading the thermal channel only
/// (TOD 24, shipped by stage 24's rule, finds 44 of this test's 82 people at conf 0.25, 4 unmatched;
/// the default, radar emptied, 18).
#[test]
fn shipped_far_thermal_checkpoint_finds_street_people_without_a_radar() {
    let mut tod = Detector::from_file(&weights("tod-far.safetensors"), Device::Cpu).unwrap();
    assert!(!tod.is_utm(), "the far TOD reads the thermal channel only");
    assert_eq!(tod.default_size(), 640, "the far TOD runs at 640 unless told otherwise");
    let mut default = Detector::from_file(&weights("utm-ugf.safetensors"), Device::Cpu).unwrap();
    let streets = utm::sim::Mix { outdoor: 1.0, camera: 0.5, ..Default::default() };
    let frames = 40;
    let (found, labels, spurious) = score_frames(&mut tod, STREET_SEED, frames, &streets, true);
    let (found_default, _, _) = score_frames(&mut default, STREET_SEED, frames, &streets, true);
    println!("far-scene TOD: found {found} of {labels} street people in {frames} frames ({spurious} unmatched); the default, radar emptied, {found_default}");
    assert!(found as f64 >= FAR_MIN_RECALL * labels as f64, "found {found} of {labels}");
    assert!(found as f64 >= found_default as f64 + FAR_MIN_GAIN * labels as f64, "found {found}, the default {found_default}, of {labels}");
    assert!(spurious as f64 <= MAX_FALSE_PER_FRAME * frames as f64, "{spurious} detections match nobody");
}

/// Split seed of the far-scene test's winter streets (coats and glass; used nowhere else).
const WINTER_SEED: u64 = 4848;

/// Whether the thermal camera loses this person: a coat hides their heat, or glass hides as much
/// of them as makes a frame count as `glass` in `utm eval`.
fn hidden_from_the_camera(l: &Label) -> bool {
    l.insulated || l.behind_glass >= utm::sim::conditions::BEHIND_GLASS
}

/// Where the thermal camera loses people outdoors (coats, glass), the far UGF's long-range radar
/// finds some of them back: more than the far UGF with its radar emptied and more than `tod-far`,
/// with fewer false detections than emptied (UGF 24: 15 of 53 such people, 8 unmatched; emptied
/// 13, 12 unmatched; `tod-far` 13).
#[test]
fn shipped_far_checkpoint_finds_people_in_coats_and_behind_glass_with_its_radar() {
    let mut far = Detector::from_file(&weights("utm-ugf-far.safetensors"), Device::Cpu).unwrap();
    let mut tod = Detector::from_file(&weights("tod-far.safetensors"), Device::Cpu).unwrap();
    let winter = utm::sim::Mix { outdoor: 1.0, camera: 0.5, longrange: 1.0, insulated: 0.5, glass: 0.5, ..Default::default() };
    let frames = 60;
    let (found, hidden, spurious) = score_people(&mut far, WINTER_SEED, frames, &winter, false, hidden_from_the_camera);
    let (found_emptied, _, spurious_emptied) = score_people(&mut far, WINTER_SEED, frames, &winter, true, hidden_from_the_camera);
    let (found_tod, _, spurious_tod) = score_people(&mut tod, WINTER_SEED, frames, &winter, true, hidden_from_the_camera);
    println!("winter streets: of {hidden} people in coats or behind glass the far UGF finds {found} ({spurious} unmatched), radar emptied {found_emptied} ({spurious_emptied}), tod-far {found_tod} ({spurious_tod})");
    assert!(hidden >= 40, "{hidden} people in coats or behind glass");
    assert!(found > found_emptied && found > found_tod, "found {found} with the radar, {found_emptied} emptied, tod-far {found_tod}");
    assert!(spurious < spurious_emptied, "{spurious} unmatched detections with the radar, {spurious_emptied} without");
}
