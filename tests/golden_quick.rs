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
