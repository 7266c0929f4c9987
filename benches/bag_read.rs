//! What checking a bag's CRCs costs: a simulated 200-frame recording (640x512 16-bit thermal
//! frames, radar clouds, zstd chunks, every CRC stored) read the way `utm detect --bag` reads it
//! (open: upfront data and summary CRCs, every chunk decompressed and checked, clouds decoded;
//! then every thermal frame decoded and projected), beside the parts that are the checking
//! itself (CRC-32 over the file's bytes, over the chunks' decompressed bytes) and mcap's own
//! stream, which decompresses without checking. Detection itself is not timed here.
//!
//! `cargo bench --bench bag_read` (`UTM_BAG_FRAMES=N`, default 200)

use criterion::{criterion_group, criterion_main, Criterion};
use utm::bag::{Recording, Topics};

fn bench(c: &mut Criterion) {
    let frames: u64 = std::env::var("UTM_BAG_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
    let dir = std::env::temp_dir().join(format!("utm-bench-bag-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("rec.mcap");
    utm::sim::bag::write_bag(&path, frames, 12, &utm::sim::dataset::rig(12), &utm::sim::Mix::default(), 2, &|| {}).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let topics = Topics { thermal: "/thermal/image".into(), radar: "/radar/points".into(), camera_info: None };
    let chunks: Vec<u8> = mcap::MessageStream::new(&bytes).unwrap().flat_map(|m| m.unwrap().data.into_owned()).collect();
    eprintln!("{frames} frames: file {:.1} MB, messages {:.1} MB", bytes.len() as f64 / 1e6, chunks.len() as f64 / 1e6);

    let mut g = c.benchmark_group(format!("bag {frames} frames"));
    g.sample_size(10);
    g.bench_function("open + decode every frame (all CRCs checked)", |b| {
        b.iter(|| {
            let rec = Recording::open(&path, &topics, 50_000_000, false).unwrap();
            let calib = rec.calibration(12.0).unwrap();
            let mut decoded = 0;
            for (_, frame) in rec.frames(&calib) {
                std::hint::black_box(frame.unwrap());
                decoded += 1;
            }
            assert_eq!(decoded, frames as usize);
        })
    });
    g.bench_function("Bag::open + messages (all CRCs checked)", |b| {
        b.iter(|| {
            let bag = utm::bag::Bag::open(&path).unwrap();
            bag.messages().map(|m| m.unwrap().data.len()).sum::<usize>()
        })
    });
    g.bench_function("mcap's MessageStream, no CRC checked", |b| {
        b.iter(|| mcap::MessageStream::new(&bytes).unwrap().map(|m| m.unwrap().data.len()).sum::<usize>())
    });
    g.bench_function("CRC-32 of the file", |b| b.iter(|| crc32fast::hash(&bytes)));
    g.bench_function("CRC-32 of the messages (as chunk CRCs cover them)", |b| b.iter(|| crc32fast::hash(&chunks)));
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
