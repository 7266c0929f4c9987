//! Sequences: `utm detect --source` and `--thermal-dir/--radar-dir` on simulated recordings give
//! what detecting frame by frame gives (pairing by stamps from index.csv, a frame without a cloud
//! in the skew run with an empty radar channel and counted); `Detector::run_stream` keeps the
//! order, reports a damaged frame as that frame's error and goes on, on the CPU and the GPU.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use utm::sim::dataset;
use utm::{DetectParams, Detector, Device, Frame, UtmError};

use common::detect_cli::{json_lines, rows, rows_json};

const FRAMES: u64 = 20;
/// The thermal camera's period (9 Hz) in nanoseconds, and the first stamp.
const PERIOD_NS: u64 = 111_111_111;
const T0: u64 = 1_700_000_000_000_000_000;
/// The frame whose cloud is missing from the recording.
const NO_CLOUD: usize = 5;

/// 20 simulated frames, restamped: thermal/index.csv at 9 Hz from T0, radar/index.csv with each
/// cloud 0-18 ms from its frame, frame NO_CLOUD's cloud left out (the simulator's own index.csv
/// files are overwritten).
fn recording(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("utm-seq-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dataset::write_dataset(&dir, FRAMES, 4242, &utm::sim::dataset::rig(4242), &utm::sim::Mix::default(), 2, &|| {}).expect("simulated recording");
    let names = names(&dir);
    let mut thermal = String::from("stamp,path\n");
    let mut radar = String::from("stamp,path\n");
    for (i, n) in names.iter().enumerate() {
        let t = T0 + i as u64 * PERIOD_NS;
        thermal += &format!("{t},{n}.png\n");
        if i != NO_CLOUD {
            radar += &format!("{},{n}.csv\n", t + (i as u64 * 7_000_000) % 19_000_000);
        }
    }
    std::fs::write(dir.join("thermal/index.csv"), thermal).unwrap();
    std::fs::write(dir.join("radar/index.csv"), radar).unwrap();
    dir
}

/// The frame names of a simulated dataset, in order.
fn names(dir: &Path) -> Vec<String> {
    let paths = std::fs::read_dir(dir.join("images")).unwrap().map(|e| e.unwrap().path());
    let mut n: Vec<String> =
        paths.filter(|p| p.extension().is_some_and(|x| x == "png")).map(|p| p.file_stem().unwrap().to_string_lossy().into_owned()).collect();
    n.sort();
    n
}

#[test]
fn source_folder_gives_the_frame_by_frame_detections() {
    let dir = recording("source");
    let (lines, stderr) = json_lines(&["--source", dir.join("images").to_str().unwrap()]);
    assert_eq!(lines.len(), FRAMES as usize);
    assert!(stderr.contains("20 frames") && stderr.contains("frames/s") && stderr.contains("p99"), "{stderr}");
    let mut det = Detector::shipped(Device::Cpu).unwrap();
    let mut people = 0;
    for (line, name) in lines.iter().zip(names(&dir)) {
        assert_eq!(line["frame"], format!("{name}.png"));
        let frame = Frame::from_path(&dir.join("images").join(format!("{name}.png"))).unwrap();
        let expected = det.detect(&frame, &DetectParams::default()).unwrap();
        assert_eq!(rows_json(&line["detections"]), rows(&expected.detections), "{name}");
        people += expected.detections.len();
    }
    assert!(people >= FRAMES as usize / 2, "the recording has people: {people} found");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sensor_folders_pair_by_stamp_and_run_without_radar_when_none_is_near() {
    let dir = recording("pairs");
    let p = |s: &str| dir.join(s).to_str().unwrap().to_string();
    let (lines, stderr) = json_lines(&["--thermal-dir", &p("thermal"), "--radar-dir", &p("radar"), "--calib", &p("calib.json")]);
    assert!(stderr.contains("1 without radar"), "{stderr}");
    let calib = utm::pre::Calibration::from_file(&dir.join("calib.json")).unwrap();
    let mut det = Detector::shipped(Device::Cpu).unwrap();
    for (i, (line, name)) in lines.iter().zip(names(&dir)).enumerate() {
        let t = T0 + i as u64 * PERIOD_NS;
        assert_eq!(line["stamp_ns"].as_u64(), Some(t));
        let gray = utm::pre::thermal::read_thermal(&dir.join(format!("thermal/{name}.png")), calib.thermal_range, utm::Palette::Auto).unwrap();
        let points = if i == NO_CLOUD {
            assert!(line["radar_stamp_ns"].is_null(), "frame {i}: the nearest cloud is a period away");
            vec![]
        } else {
            let skew = line["radar_stamp_ns"].as_u64().expect("paired") - t;
            assert!(skew < 19_000_000, "frame {i} took its own cloud");
            utm::pre::pointcloud::read_points(&dir.join(format!("radar/{name}.csv"))).unwrap()
        };
        let frame = Frame::from_sensors(&gray, &points, &calib).unwrap();
        let expected = det.detect(&frame, &DetectParams::default()).unwrap();
        assert_eq!(rows_json(&line["detections"]), rows(&expected.detections), "frame {i}");
    }
    // Stamps must come from somewhere: without index.csv these names carry none.
    std::fs::remove_file(dir.join("radar/index.csv")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_utm"))
        .args(["detect", "--device", "cpu", "--thermal-dir", &p("thermal"), "--radar-dir", &p("radar"), "--calib", &p("calib.json")])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("timestamp") && err.lines().count() == 1, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_damaged_frame_stops_the_run_or_is_skipped_and_counted() {
    let dir = recording("damaged");
    let names = names(&dir);
    std::fs::write(dir.join(format!("images/{}.png", names[3])), b"\x89PNG\r\n\x1a\ntruncated").unwrap();
    let images = dir.join("images");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_utm"))
            .args(["detect", "--device", "cpu", "--json", "--source", images.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap()
    };
    let stopped = run(&[]);
    let err = String::from_utf8_lossy(&stopped.stderr);
    assert!(!stopped.status.success() && err.contains(&names[3]), "{err}");
    let skipped = run(&["--skip-bad"]);
    let err = String::from_utf8_lossy(&skipped.stderr);
    assert!(skipped.status.success() && err.contains("1 bad skipped") && err.contains("19 frames"), "{err}");
    let lines = String::from_utf8_lossy(&skipped.stdout).lines().count();
    assert_eq!(lines, 19, "the damaged frame is not printed as an empty scene");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `run_stream` over `paths` (one of them unreadable) against `detect` frame by frame.
fn stream_matches_detect(mut det: Detector, dir: &Path, params: &DetectParams) {
    let mut paths: Vec<PathBuf> = names(dir).iter().take(8).map(|n| dir.join(format!("images/{n}.png"))).collect();
    paths.insert(4, dir.join("images/missing.png"));
    let source: Vec<(usize, utm::Result<Frame>)> = paths.iter().enumerate().map(|(i, p)| (i, Frame::from_path(p))).collect();
    let streamed: Vec<(usize, utm::Result<utm::StreamFrame>)> = det.run_stream(source, params).unwrap().collect();
    assert_eq!(streamed.iter().map(|(i, _)| *i).collect::<Vec<_>>(), (0..paths.len()).collect::<Vec<_>>(), "in order");
    for ((i, result), path) in streamed.into_iter().zip(&paths) {
        match result {
            Err(UtmError::Io { path: p, .. }) => assert!(i == 4 && p.contains("missing"), "frame {i}"),
            Err(e) => panic!("frame {i}: {e}"),
            Ok(s) => {
                let expected = det.detect(&Frame::from_path(path).unwrap(), params).unwrap();
                assert_eq!(rows(&s.detections.detections), rows(&expected.detections), "frame {i}");
                assert!(s.started.elapsed().as_nanos() > 0);
            }
        }
    }
    // A stream dropped early stops its preparing thread (the test would hang otherwise).
    let first_path = paths[0].clone();
    let lazy = (0..1000).map(move |i| (i, Frame::from_path(&first_path)));
    let first: Vec<_> = det.run_stream(lazy, params).unwrap().take(2).collect();
    assert_eq!(first.len(), 2);
}

#[test]
fn run_stream_keeps_order_and_reports_bad_frames_on_the_cpu() {
    let dir = recording("stream-cpu");
    stream_matches_detect(Detector::shipped(Device::Cpu).unwrap(), &dir, &DetectParams::default());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_stream_keeps_order_and_reports_bad_frames_on_the_gpu() {
    if common::gpu::gpu().is_none() {
        return;
    }
    let dir = recording("stream-gpu");
    let mc = DetectParams { mc: utm::Mc::Samples { samples: 2, seed: 3 }, ..Default::default() };
    stream_matches_detect(Detector::shipped(Device::Gpu).unwrap(), &dir, &mc);
    let _ = std::fs::remove_dir_all(&dir);
}
