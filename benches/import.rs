//! Reading PyTorch `.pt` checkpoints: the paper's training checkpoint fixture (a YOLOv5n-width
//! UTM, `'model'` and `'ema'` module trees, 7.7 MB) and a 30 MB `state_dict` of UTM-s (the paper's
//! width, seeded random F32 weights) written as `torch.save` lays it out. Each iteration is the
//! whole import from the file's bytes: zip, pickle, storages, tensors, metadata.
//!
//! `cargo bench --bench import`

#[path = "../tests/common/pt.rs"]
mod pt;

use criterion::{criterion_group, criterion_main, Criterion};
use utm::checkpoint::{torch, Checkpoint};
use utm::synthetic::{random_checkpoint, yolov5_meta};

fn utm_s_state_dict() -> (Vec<u8>, serde_json::Value) {
    let meta = yolov5_meta(0.33, 0.5, 1, Some("spatial_variance_self_guidence"));
    let ckpt = Checkpoint::from_bytes(&random_checkpoint(meta.clone(), Some(5), 7).unwrap()).unwrap();
    let tensors: Vec<_> = ckpt.tensors().into_iter().map(|t| (t.name, t.dtype, t.shape, t.bytes)).collect();
    (pt::state_dict(&tensors), serde_json::from_str(&meta["config"]).unwrap())
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("import");
    let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/reference/utm-ugf-n.pt");
    match std::fs::read(&fixture) {
        Ok(bytes) => {
            g.bench_function(format!("training checkpoint utm-ugf-n.pt ({:.1} MB)", bytes.len() as f64 / 1e6), |b| {
                b.iter(|| torch::read(&bytes, None).unwrap())
            });
        }
        Err(_) => eprintln!("skipping the fixture: {} is absent", fixture.display()),
    }
    let (bytes, config) = utm_s_state_dict();
    g.bench_function(format!("state_dict utm-s ({:.1} MB)", bytes.len() as f64 / 1e6), |b| b.iter(|| torch::read(&bytes, Some(&config)).unwrap()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
