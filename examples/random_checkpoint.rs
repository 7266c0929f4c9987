//! Write a checkpoint of any YOLOv5 / UTM size with seeded random weights, in the format training
//! exports (for timing and for trying the tools without a trained model).
//!
//! `cargo run --release --example random_checkpoint -- DEPTH WIDTH NC [FUSION] OUT.safetensors`
//! e.g. `0.33 0.5 1 spatial_variance_self_guidence utm-s-random.safetensors` (the paper's UTM-s).

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (depth, width, nc, fusion, out) = match &args[..] {
        [d, w, n, o] => (d, w, n, None, o),
        [d, w, n, f, o] => (d, w, n, Some(f.as_str()), o),
        _ => anyhow::bail!("usage: random_checkpoint DEPTH WIDTH NC [FUSION] OUT.safetensors"),
    };
    let meta = utm::synthetic::yolov5_meta(depth.parse()?, width.parse()?, nc.parse()?, fusion);
    let bytes = utm::synthetic::random_checkpoint(meta, fusion.map(|_| 5), 1)?;
    std::fs::write(out, bytes)?;
    println!("wrote {out}");
    Ok(())
}
