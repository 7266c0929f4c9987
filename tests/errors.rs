//! Bad input gives a typed error naming the problem, never a panic: checkpoints, point clouds,
//! calibrations, frames, options; and the CLI exits non-zero with one line.

mod common;

use common::synth::*;
use utm::checkpoint::Checkpoint;
use utm::model::Model;
use utm::pre::calib::Calibration;
use utm::pre::pointcloud::{parse_csv, parse_pcd};
use utm::{DetectParams, Detector, Device, Frame, Mc, Tensor, UtmError};

fn load(bytes: &[u8]) -> Result<Model, UtmError> {
    Model::load(&Checkpoint::from_bytes(bytes)?)
}

#[test]
fn not_safetensors_truncated_and_huge_header() {
    assert!(matches!(load(b"\x89PNG not a checkpoint"), Err(UtmError::CheckpointFormat(_))));
    assert!(matches!(load(b""), Err(UtmError::CheckpointFormat(_))));
    let good = tiny_plain(1);
    assert!(load(&good).is_ok());
    for cut in [7, 100, good.len() / 2, good.len() - 1] {
        assert!(matches!(load(&good[..cut]), Err(UtmError::CheckpointFormat(_))), "cut at {cut}");
    }
    let mut huge = (1u64 << 40).to_le_bytes().to_vec();
    huge.extend_from_slice(b"{}");
    let e = load(&huge).unwrap_err();
    assert!(matches!(e, UtmError::CheckpointFormat(_)), "{e}");
}

#[test]
fn missing_tensor_is_named() {
    let bytes = rebuild(&tiny_plain(1), |name, r| (name != "model.4.m.1.cv2.bn.running_var").then_some(r));
    match load(&bytes) {
        Err(UtmError::MissingTensor(name)) => assert_eq!(name, "model.4.m.1.cv2.bn.running_var"),
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn wrong_shape_gives_expected_and_found() {
    let bytes = rebuild(&tiny_plain(1), |name, mut r| {
        if name == "model.1.conv.weight" {
            r.shape = vec![r.shape[0], r.shape[1], 1, 9];
        }
        Some(r)
    });
    match load(&bytes) {
        Err(UtmError::ShapeMismatch { name, expected, found }) => {
            assert_eq!(name, "model.1.conv.weight");
            assert_eq!(expected, [16, 8, 3, 3]);
            assert_eq!(found, [16, 8, 1, 9]);
        }
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn nan_weights_and_wrong_dtype() {
    let nan = rebuild(&tiny_plain(1), |name, mut r| {
        if name == "model.24.m.2.bias" {
            r.bytes[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
        }
        Some(r)
    });
    match load(&nan) {
        Err(UtmError::NonFinite { name, index }) => assert_eq!((name.as_str(), index), ("model.24.m.2.bias", 2)),
        other => panic!("{:?}", other.err()),
    }
    let int = rebuild(&tiny_plain(1), |name, mut r| {
        if name == "model.0.conv.weight" {
            r.dtype = safetensors::Dtype::I32;
        }
        Some(r)
    });
    match load(&int) {
        Err(UtmError::UnsupportedDtype { name, found }) => assert_eq!((name.as_str(), found.as_str()), ("model.0.conv.weight", "I32")),
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn f16_and_bf16_weights_load() {
    for dtype in [safetensors::Dtype::F16, safetensors::Dtype::BF16] {
        let bytes = rebuild(&tiny_plain(1), |_, mut r| {
            r.bytes = r
                .bytes
                .chunks_exact(4)
                .flat_map(|b| {
                    let v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    if dtype == safetensors::Dtype::F16 {
                        half::f16::from_f32(v).to_le_bytes()
                    } else {
                        half::bf16::from_f32(v).to_le_bytes()
                    }
                })
                .collect();
            r.dtype = dtype;
            Some(r)
        });
        assert!(load(&bytes).is_ok(), "{dtype:?}");
    }
}

fn with_meta(edit: impl Fn(&mut std::collections::HashMap<String, String>)) -> Result<Model, UtmError> {
    let bytes = tiny_utm_with_meta("vanilla_addition", 1, edit);
    Model::load(&Checkpoint::from_bytes(&bytes).unwrap())
}

#[test]
fn bad_metadata_is_named() {
    let key = |r: Result<Model, UtmError>| match r {
        Err(UtmError::Metadata { key, .. }) => key,
        other => panic!("{:?}", other.err()),
    };
    assert_eq!(key(with_meta(|m| drop(m.remove("config")))), "config");
    // (key, a value the loader refuses)
    let bad = [
        ("config", "{not json"),
        ("fusion_method", "magic"),
        ("dropout_rate", "1.5"),
        ("dropout_on_layer", "[7]"),
        ("stride", "[8, 16, 64]"),
        ("names", "[\"a\"]"),
    ];
    for (name, value) in bad {
        assert_eq!(key(with_meta(|m| drop(m.insert(name.into(), value.into())))), name, "{name} = {value}");
    }
    let cfg = with_meta(|m| {
        m.insert("config".into(), m["config"].replace("\"SPPF\"", "\"Focus\""));
    });
    assert!(matches!(cfg, Err(UtmError::Config { layer: Some(9), reason }) if reason.contains("Focus")));
}

#[test]
fn bad_frames_and_options() {
    let mut det = Detector::from_bytes(&tiny_utm("vanilla_addition", 1), Device::Cpu).unwrap();
    let odd = Frame::from_tensor(Tensor::zeros(vec![1, 3, 50, 64])).unwrap();
    assert!(matches!(det.detect(&odd, &DetectParams::default()), Err(UtmError::Input(_))));
    assert!(Frame::from_tensor(Tensor::zeros(vec![3, 64, 64])).is_err());
    let nan = Tensor::new(vec![1, 3, 1, 1], vec![0.0, f32::NAN, 0.0]).unwrap();
    assert!(Frame::from_tensor(nan).is_err());
    let ok = Frame::from_tensor(Tensor::zeros(vec![1, 3, 64, 64])).unwrap();
    let zero = DetectParams { mc: Mc::Samples { samples: 0, seed: 0 }, ..Default::default() };
    assert!(matches!(det.detect(&ok, &zero), Err(UtmError::Setting { name, .. }) if name == "samples"));
    let mut conf = DetectParams::default();
    conf.nms.conf = 2.0;
    assert!(matches!(det.detect(&ok, &conf), Err(UtmError::Setting { name, .. }) if name == "conf"));
    let mut none = DetectParams::default();
    none.nms.max_det = 0;
    assert!(matches!(det.detect(&ok, &none), Err(UtmError::Setting { name, .. }) if name == "max_det"));
    let mut plain = Detector::from_bytes(&tiny_plain(1), Device::Cpu).unwrap();
    let mc = DetectParams { mc: Mc::Samples { samples: 3, seed: 0 }, ..Default::default() };
    assert!(matches!(plain.detect(&ok, &mc), Err(UtmError::Setting { name, .. }) if name == "mc"));
    assert!(matches!(Frame::from_path("no/such/frame.png".as_ref()), Err(UtmError::Io { .. })));
    let dir = std::env::temp_dir().join(format!("utm-err-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fake = dir.join("fake.png");
    std::fs::write(&fake, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    assert!(matches!(Frame::from_path(&fake), Err(UtmError::Image { .. })));
    let fake_jpg = dir.join("fake.jpg");
    std::fs::write(&fake_jpg, [0xFF, 0xD8, 0xFF, 0xE0, 0, 2, 0, 0]).unwrap();
    assert!(matches!(Frame::from_path(&fake_jpg), Err(UtmError::Image { .. })));
}

fn pc_line(r: Result<Vec<[f32; 3]>, UtmError>) -> (usize, String) {
    match r {
        Err(UtmError::PointCloud { line, reason, .. }) => (line.unwrap_or(0), reason),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_point_clouds() {
    assert_eq!(pc_line(parse_csv(b"x,y,z\n1,2,3\n1,two,3\n", "p.csv")).0, 3);
    assert_eq!(pc_line(parse_csv(b"1,2,3\n1,2\n", "p.csv")).0, 2);
    assert!(pc_line(parse_csv(b"x,y,w\n1,2,3\n", "p.csv")).1.contains("`z`"));
    assert!(parse_csv(b"\xff\xfe", "p.csv").is_err());
    let head = "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n";
    assert!(pc_line(parse_pcd(format!("{head}DATA binary_compressed\n").as_bytes(), "p.pcd")).1.contains("binary_compressed"));
    let mut short = format!("{head}DATA binary\n").into_bytes();
    short.extend_from_slice(&[0u8; 20]);
    assert!(pc_line(parse_pcd(&short, "p.pcd")).1.contains("need 24"));
    assert!(pc_line(parse_pcd(format!("{head}DATA ascii\n1 2 3\n").as_bytes(), "p.pcd")).1.contains("POINTS says 2"));
    assert!(pc_line(parse_pcd(b"FIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 0\nDATA ascii\n", "p.pcd")).1.contains("x, y and z"));
    assert!(pc_line(parse_pcd(b"FIELDS x y z\n", "p.pcd")).1.contains("before DATA"));
    assert!(pc_line(parse_pcd(format!("{head}DATA ascii\n1 2 3\n4 5\n").as_bytes(), "p.pcd")).1.contains("values"));
}

const GOOD_CALIB: &str = r#"{"K": [[400, 0, 320], [0, 400, 256], [0, 0, 1]],
  "T": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], "image_size": [640, 512], "max_range": 10}"#;

#[test]
fn bad_calibrations() {
    assert!(Calibration::from_json(GOOD_CALIB, "c.json").is_ok());
    let bad = |text: &str, needle: &str| match Calibration::from_json(text, "c.json") {
        Err(UtmError::Calibration { reason, .. }) => assert!(reason.contains(needle), "{reason} lacks {needle}"),
        other => panic!("{other:?}"),
    };
    bad("{", "EOF");
    bad(&GOOD_CALIB.replace(", [0, 0, 1]]", "]"), "3x3");
    bad(&GOOD_CALIB.replace("[1, 0, 0, 0]", "[2, 0, 0, 0]"), "rotation");
    bad(&GOOD_CALIB.replace("\"max_range\": 10", "\"max_range\": -1"), "max_range");
    bad(&GOOD_CALIB.replace("[640, 512]", "[0, 512]"), "image_size");
    bad(&GOOD_CALIB.replace("[[400, 0, 320]", "[[-400, 0, 320]"), "focal");
    bad(&GOOD_CALIB.replace(", \"max_range\": 10", ""), "max_range");
    bad(&GOOD_CALIB.replace("}", ", \"extra\": 1}"), "extra");
}

#[test]
fn gpu_request_without_a_matching_adapter() {
    let dir = std::env::temp_dir().join(format!("utm-noadapter-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let w = dir.join("tiny.safetensors");
    std::fs::write(&w, tiny_plain(4)).unwrap();
    let img = dir.join("frame.png");
    image::RgbImage::from_pixel(64, 64, image::Rgb([90, 90, 90])).save(&img).unwrap();
    let run = |device: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_utm"))
            .args(["detect", "--weights", &w.display().to_string(), "--image", &img.display().to_string(), "--device", device])
            .env("WGPU_ADAPTER_NAME", "no adapter is called this")
            .output()
            .unwrap()
    };
    // --device gpu: a typed error, one line, non-zero exit.
    let gpu = run("gpu");
    let err = String::from_utf8_lossy(&gpu.stderr);
    assert!(!gpu.status.success());
    assert!(err.lines().any(|l| l.starts_with("utm: error: backend unavailable")), "{err}");
    // --device auto: the fast CPU backend, with a one-line notice.
    let auto = run("auto");
    let err = String::from_utf8_lossy(&auto.stderr);
    assert!(auto.status.success(), "{err}");
    assert!(err.lines().any(|l| l.contains("running on the fast CPU backend")), "{err}");
}

#[test]
fn cli_errors_are_one_line_and_nonzero() {
    let dir = std::env::temp_dir().join(format!("utm-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad_ckpt = dir.join("bad.safetensors");
    std::fs::write(&bad_ckpt, b"garbage").unwrap();
    let good = dir.join("tiny.safetensors");
    std::fs::write(&good, tiny_utm("vanilla_addition", 2)).unwrap();
    let calib = dir.join("calib.json");
    std::fs::write(&calib, GOOD_CALIB.replace("[1, 0, 0, 0]", "[3, 0, 0, 0]")).unwrap();
    let run = |args: &[&str]| std::process::Command::new(env!("CARGO_BIN_EXE_utm")).args(args).output().unwrap();
    let p = |p: &std::path::Path| p.display().to_string();
    let (labels, preds) = (dir.join("labels"), dir.join("preds"));
    std::fs::create_dir_all(&labels).unwrap();
    std::fs::create_dir_all(&preds).unwrap();
    std::fs::write(labels.join("a.txt"), "0 0.5 0.5 0.2 0.2\n").unwrap();
    std::fs::write(preds.join("a.txt"), "0 0.5 0.5 0.2 0.2 high\n").unwrap();
    for args in [
        vec!["eval", "--labels", &p(&labels), "--predictions", &p(&preds)],
        vec!["eval", "--labels", &p(&labels), "--predictions", &p(&dir.join("nothing"))],
        vec!["eval", "--data", &p(&dir), "--weights", &p(&good), "--device", "cpu"],
        vec!["eval", "--labels", &p(&labels), "--predictions", &p(&labels), "--ap-method", "voc"],
        vec!["simulate", "--out", &p(&dir.join("sim")), "--count", "0"],
        vec!["detect", "--weights", &p(&bad_ckpt), "--image", "x.png", "--device", "cpu"],
        vec!["detect", "--weights", &p(&good), "--image", "no/such.png", "--device", "cpu"],
        vec!["detect", "--weights", &p(&good), "--thermal", "t.png", "--radar", "r.csv", "--calib", &p(&calib), "--device", "cpu"],
        vec!["detect", "--weights", &p(&good), "--image", "x.png", "--device", "tpu"],
        vec!["info", "--weights", &p(&good), "--size", "100x64"],
    ] {
        let out = run(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].starts_with("utm: error: "), "{err}");
    }
}

/// A damaged frame is an error, never an empty scene, and requests the CPU cannot hold are refused
/// before anything is allocated: one line and a non-zero exit on the CPU and the GPU path alike.
/// A plain GPU run on a headless machine prints nothing on stderr.
#[test]
fn damaged_frames_and_oversized_requests_fail_cleanly() {
    let dir = std::env::temp_dir().join(format!("utm-damaged-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |p: &std::path::Path| p.display().to_string();
    let ckpt = dir.join("tiny.safetensors");
    let bytes = tiny_utm_with_meta("spatial_variance_self_guidence", 3, |m| {
        m.insert("imgsz".into(), "128".into());
    });
    std::fs::write(&ckpt, bytes).unwrap();
    let img = image::RgbImage::from_fn(160, 128, |x, y| image::Rgb([(x * 7 % 251) as u8, (y * 13 % 251) as u8, ((x + y) % 251) as u8]));
    let (jpg, png) = (dir.join("frame.jpg"), dir.join("frame.png"));
    img.save(&jpg).unwrap();
    img.save(&png).unwrap();
    let bytes = std::fs::read(&jpg).unwrap();
    let truncated = dir.join("truncated.jpg");
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    let mut flipped = std::fs::read(&png).unwrap();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x5a;
    let flipped_png = dir.join("flipped.png");
    std::fs::write(&flipped_png, flipped).unwrap();
    let e = utm::Frame::from_path(&truncated).unwrap_err();
    assert!(matches!(e, UtmError::Image { ref reason, .. } if reason.contains("truncated")), "{e}");
    assert!(matches!(utm::Frame::from_path(&flipped_png), Err(UtmError::Image { .. })));
    let run = |device: &str, extra: &[&str]| {
        let mut args = vec!["detect", "--weights", &p(&ckpt), "--device", device].into_iter().map(String::from).collect::<Vec<_>>();
        args.extend(extra.iter().map(|s| s.to_string()));
        std::process::Command::new(env!("CARGO_BIN_EXE_utm")).args(&args).env_remove("XDG_RUNTIME_DIR").output().unwrap()
    };
    let mut devices = vec!["cpu"];
    if common::gpu::gpu().is_some() {
        devices.push("gpu");
    }
    for device in devices {
        for extra in [
            vec!["--image", &p(&truncated)],
            vec!["--image", &p(&flipped_png)],
            vec!["--image", &p(&png), "--size", "100000"],
            vec!["--image", &p(&png), "--size", "0"],
            vec!["--image", &p(&png), "--mc", "--samples", "100000"],
        ] {
            let out = run(device, &extra);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{device} {extra:?}");
            assert_eq!(err.lines().count(), 1, "{device} {extra:?}: {err}");
            assert!(err.starts_with("utm: error: "), "{device} {extra:?}: {err}");
        }
        // A frame at another size than the UGF checkpoint's training size warns in one line.
        let out = run(device, &["--image", &p(&png), "--size", "64"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert!(err.lines().count() == 1 && err.starts_with("utm: warning: ") && err.contains("trained at size 128"), "{err}");
        let out = run(device, &["--image", &p(&png)]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success() && err.is_empty(), "{device}: a plain run prints nothing on stderr: {err}");
    }
}
