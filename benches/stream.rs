//! Pipelined sequences against one frame at a time, on the same device in the same run: a
//! simulated recording of raw sensor files (16-bit thermal PNG, radar CSV, one calibration) run
//! through the shipped UTM checkpoint, each frame read, decoded, projected, letterboxed, detected
//! (and NMS'd) either in turn (`detect` per frame) or with `Detector::run_stream` (the next frames
//! prepared on another thread). Prints frames/s and latency percentiles per device and mode;
//! the modes alternate, twice each, and the better round is kept.
//!
//! Devices: the fast CPU backend, the CPU reference (`UTM_STREAM_REFERENCE=0` leaves it out) and
//! a GPU where there is one (lavapipe counts as a GPU here, as with `--device gpu`).
//!
//! `cargo bench --bench stream` (`UTM_STREAM_FRAMES=N`, default 24; `UTM_STREAM_MC=T` adds MC
//! dropout).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use utm::pre::Calibration;
use utm::seq::SeqItem;
use utm::{DetectParams, Detector, Device, Mc};

fn env_usize(key: &str) -> Option<usize> {
    std::env::var(key).ok().and_then(|v| v.parse().ok())
}

/// The recording's items (thermal frame and its own cloud) and calibration.
fn recording(frames: u64) -> (Vec<SeqItem>, Calibration, PathBuf) {
    let dir = std::env::temp_dir().join(format!("utm-bench-stream-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    utm::sim::dataset::write_dataset(&dir, frames, 99, &utm::sim::dataset::rig(99), &utm::sim::Mix::default(), 2, &|| {}).expect("simulated recording");
    // The simulator's stamps pair each frame with its own cloud.
    let items = utm::seq::sensor_pairs(&dir.join("thermal"), &dir.join("radar"), 50_000_000).unwrap();
    assert!(items.iter().all(|i| i.radar.is_some()));
    let calib = Calibration::from_file(&dir.join("calib.json")).unwrap();
    (items, calib, dir)
}

/// Seconds for the whole sequence and each frame's latency, one frame at a time.
fn in_turn(det: &mut Detector, items: &[SeqItem], calib: &Calibration, params: &DetectParams) -> (Duration, Vec<Duration>) {
    let t0 = Instant::now();
    let mut lat = Vec::new();
    for item in items {
        let t = Instant::now();
        let frame = item.frame(Some(calib), Default::default()).unwrap();
        det.detect(&frame, params).unwrap();
        lat.push(t.elapsed());
    }
    (t0.elapsed(), lat)
}

/// The same, pipelined.
fn pipelined(det: &mut Detector, items: &[SeqItem], calib: &Calibration, params: &DetectParams) -> (Duration, Vec<Duration>) {
    let t0 = Instant::now();
    let (items, calib) = (items.to_vec(), calib.clone());
    let source = items.into_iter().map(move |it| {
        let f = it.frame(Some(&calib), Default::default());
        (it.name, f)
    });
    let lat = det.run_stream(source, params).unwrap().map(|(_, r)| r.unwrap().started.elapsed()).collect();
    (t0.elapsed(), lat)
}

fn p(sorted: &[Duration], q: f64) -> f64 {
    let rank = ((q / 100.0) * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted[rank.min(sorted.len()) - 1].as_secs_f64() * 1e3
}

fn report(device: &str, mode: &str, n: usize, (wall, mut lat): (Duration, Vec<Duration>)) {
    lat.sort();
    println!("| {device} | {mode} | {:.2} | {:.0} | {:.0} | {:.0} |", n as f64 / wall.as_secs_f64(), p(&lat, 50.0), p(&lat, 90.0), p(&lat, 99.0));
}

fn main() {
    let frames = env_usize("UTM_STREAM_FRAMES").unwrap_or(24);
    let mc = env_usize("UTM_STREAM_MC").map_or(Mc::Off, |samples| Mc::Samples { samples, seed: 1 });
    let params = DetectParams { mc, ..Default::default() };
    let (items, calib, dir) = recording(frames as u64);
    println!("{frames} frames of 640x512 raw sensor files, shipped UTM at 320, MC {:?}", params.mc);
    println!("| device | mode | frames/s | p50 ms | p90 ms | p99 ms |\n|---|---|---|---|---|---|");
    let mut devices: Vec<(String, Detector)> =
        [Device::Cpu, Device::Reference].into_iter().map(|d| Detector::shipped(d).unwrap()).map(|d| (d.backend_name(), d)).collect();
    if std::env::var("UTM_STREAM_REFERENCE").as_deref() == Ok("0") {
        devices.pop();
    }
    match Detector::shipped(Device::Gpu) {
        Ok(d) => devices.push((d.backend_name(), d)),
        Err(e) => eprintln!("no GPU: {e}"),
    }
    for (name, det) in &mut devices {
        // Warm up: plans built and tuned, caches filled.
        in_turn(det, &items[..2], &calib, &params);
        let mut best: [Option<(Duration, Vec<Duration>)>; 2] = [None, None];
        for _ in 0..2 {
            for (k, run) in [in_turn as fn(&mut Detector, &[SeqItem], &Calibration, &DetectParams) -> _, pipelined].iter().enumerate() {
                let r = run(det, &items, &calib, &params);
                if best[k].as_ref().is_none_or(|b| r.0 < b.0) {
                    best[k] = Some(r);
                }
            }
        }
        let [a, b] = best;
        report(name, "one frame at a time", frames, a.unwrap());
        report(name, "run_stream", frames, b.unwrap());
    }
    let _ = std::fs::remove_dir_all(Path::new(&dir));
}
