//! The non-blocking API a browser uses (`Detector::from_bytes_async`, `detect_async`, and under
//! them `GpuContext::open` and `Plan::run_async`), run natively: the same frames as the blocking
//! calls, on the GPU (lavapipe in CI) and on the CPU reference. The wasm build runs exactly this
//! code on WebGPU (web/tests drives it in Chromium).

mod common;

use utm::{DetectParams, Detector, Device, Frame, Mc};

fn example() -> Frame {
    let ex = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/example");
    Frame::from_sensor_files(&ex.join("thermal/example.png"), &ex.join("radar/example.csv"), &ex.join("calib.json"), Default::default()).unwrap()
}

fn assert_same(a: &utm::Detections, b: &utm::Detections) {
    assert!(!a.detections.is_empty(), "nobody found on the example frame: the comparison proves nothing");
    assert_eq!(a.detections, b.detections);
    let (ua, ub) = (a.uncertainty.as_ref().unwrap(), b.uncertainty.as_ref().unwrap());
    for ((k, ta), (_, tb)) in ua.maps().zip(ub.maps()) {
        assert_eq!(ta.data(), tb.data(), "{}", k.name());
    }
}

#[test]
fn async_gpu_frames_equal_blocking_ones() {
    if common::gpu::gpu().is_none() {
        return;
    }
    let frame = example();
    let params = DetectParams { mc: Mc::Samples { samples: 3, seed: 7 }, ..Default::default() };
    let mut blocking = Detector::shipped(Device::Gpu).unwrap();
    let want = blocking.detect(&frame, &params).unwrap();
    let mut det = pollster::block_on(Detector::from_bytes_async(None, Device::Gpu)).unwrap();
    assert!(det.gpu().is_some());
    // Twice: the first builds the plan, the second reuses it.
    for _ in 0..2 {
        let got = pollster::block_on(det.detect_async(&frame, &params)).unwrap();
        assert_same(&got, &want);
    }
}

#[test]
fn async_reference_frames_equal_blocking_ones() {
    let frame = example();
    let params = DetectParams::default();
    let want = Detector::shipped(Device::Reference).unwrap().detect(&frame, &params).unwrap();
    let mut det = pollster::block_on(Detector::from_bytes_async(Some(utm::shipped::UTM_UGF), Device::Reference)).unwrap();
    assert!(det.gpu().is_none());
    assert_same(&pollster::block_on(det.detect_async(&frame, &params)).unwrap(), &want);
}

#[test]
fn async_constructor_rejects_a_damaged_checkpoint() {
    let bytes = &utm::shipped::UTM_UGF[..1000];
    let err = pollster::block_on(Detector::from_bytes_async(Some(bytes), Device::Reference)).err().expect("a truncated checkpoint must fail");
    assert!(matches!(err, utm::UtmError::CheckpointFormat(_)), "{err}");
}
