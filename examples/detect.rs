//! Embedding utm: load a checkpoint, detect on a frame, read the uncertainty maps.
//!
//! `cargo run --release --example detect -- [CHECKPOINT] IMAGE` (default: the shipped checkpoint)
//!
//! `cargo run --release --example detect -- weights/example/images/example.png`

use utm::{DetectParams, Detector, Device, Frame, Mc};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/weights/utm-ugf.safetensors").to_string();
    let (weights, image) = match &args[..] {
        [image] => (&shipped, image),
        [weights, image] => (weights, image),
        _ => anyhow::bail!("usage: detect [CHECKPOINT] IMAGE"),
    };
    let mut detector = Detector::from_file(weights.as_ref(), Device::Auto)?;
    let frame = Frame::from_path(image.as_ref())?;
    let mut params = DetectParams::default();
    if detector.is_utm() {
        // Test-time MC dropout with the checkpoint's T, so the variance maps are informative.
        params.mc = Mc::Checkpoint { seed: 0 };
    }
    let out = detector.detect(&frame, &params)?;
    for d in &out.detections {
        println!("{:<10} {:.3} [{:.0}, {:.0}, {:.0}, {:.0}]", d.name, d.score, d.x1, d.y1, d.x2, d.y2);
    }
    if let Some(u) = &out.uncertainty {
        let mean = |t: &utm::Tensor| t.data().iter().sum::<f32>() / t.len() as f32;
        println!("mean variance: thermal {:.3e}, radar {:.3e}", mean(&u.thermal_variance), mean(&u.radar_variance));
    }
    Ok(())
}
