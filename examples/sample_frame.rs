//! The browser page's sample frame timed natively: the shipped UTM on weights/example (thermal,
//! radar cloud, calibration) with MC dropout at T=5, the page's defaults, warm frames after the
//! first (which builds the plan). BENCHMARKS.md sets it beside the page's own figure
//! (`benches/web.sh`). Set `UTM_TUNE=off` for the page's kernels (a browser does not tune).
//!
//! `cargo run --release --example sample_frame -- [gpu|cpu|reference] [frames]` (default gpu, 5)

use std::path::Path;
use std::time::Instant;

use utm::{DetectParams, Detector, Device, Frame, Mc};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let device: Device = args.first().map_or("gpu", String::as_str).parse()?;
    let frames: usize = args.get(1).map_or(Ok(5), |s| s.parse())?;
    let ex = Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/example");
    let frame = Frame::from_sensor_files(&ex.join("thermal/example.png"), &ex.join("radar/example.csv"), &ex.join("calib.json"), Default::default())?;
    let params = DetectParams { mc: Mc::Samples { samples: 5, seed: 0 }, ..Default::default() };
    let mut det = Detector::shipped(device)?;
    let t0 = Instant::now();
    let n = det.detect(&frame, &params)?.detections.len();
    let first = t0.elapsed().as_secs_f64() * 1e3;
    let mut times = Vec::with_capacity(frames);
    for _ in 0..frames {
        let t0 = Instant::now();
        det.detect(&frame, &params)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "{}: {n} people; first frame {first:.0} ms, {frames} warm frames least {:.1} ms, median {median:.1} ms",
        det.backend_name(),
        times.first().copied().unwrap_or(f64::NAN)
    );
    Ok(())
}
