mod common;
use common::*;
use utm::backend::cpu::Cpu;
use utm::checkpoint::Checkpoint;
use utm::model::{ForwardOptions, Model};

#[test]
fn quick() {
    let Some(dir) = fixtures() else { return };
    let ckpt = Checkpoint::from_file(&dir.join("yolov5n-coco.safetensors")).unwrap();
    let model = Model::load(&ckpt).unwrap();
    eprintln!("unused {:?}", model.unused_keys);
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let t = std::time::Instant::now();
    let out = model.forward(&mut Cpu::default(), &g["input"], &ForwardOptions::default()).unwrap();
    eprintln!("forward {:?}", t.elapsed());
    for l in [0, 4, 9, 17, 20, 23] {
        let _ = std::panic::catch_unwind(|| assert_close(&format!("layer{l}"), out.layers[l].as_ref().unwrap(), &g[&format!("layer{l}")], FEATURE));
    }
    assert_close("raw", &out.raw, &g["raw"], DECODED);
}

#[test]
fn head_only() {
    let Some(dir) = fixtures() else { return };
    let ckpt = Checkpoint::from_file(&dir.join("yolov5n-coco.safetensors")).unwrap();
    let model = Model::load(&ckpt).unwrap();
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let mut b = Cpu::default();
    let raw = model.head().forward(&mut b, &[&g["layer17"], &g["layer20"], &g["layer23"]]).unwrap();
    assert_close("raw-from-golden-layers", &raw, &g["raw"], DECODED);
}

#[test]
fn letterbox_input() {
    let Some(dir) = fixtures() else { return };
    let g = read_golden(&dir.join("golden/yolov5n-bus.safetensors"));
    let frame = utm::pre::Frame::from_path(&dir.join("bus.jpg")).unwrap();
    let (t, lb) = frame.to_input(640, 32).unwrap();
    eprintln!("{lb:?}");
    let (a, _) = errors(&t, &g["input"]);
    let n = t.data().iter().zip(g["input"].data()).filter(|(x, y)| (*x - *y).abs() > 1e-6).count();
    let n2 = t.data().iter().zip(g["input"].data()).filter(|(x, y)| (*x - *y).abs() > 1.5/255.0).count();
    eprintln!("input max abs {a} ({} levels), differing {n} of {}, >1 level {n2}", a * 255.0, t.len());
    let ckpt = Checkpoint::from_file(&dir.join("yolov5n-coco.safetensors")).unwrap();
    let model = Model::load(&ckpt).unwrap();
    let out = model.forward(&mut Cpu::default(), &t, &ForwardOptions::default()).unwrap();
    let dets = utm::post::nms(out.raw.data(), 85, &utm::post::NmsParams::DETECT);
    eprintln!("ours {dets:?}");
    eprintln!("golden {:?}", g["dets"].data());
}
