//! The utm metadata extensions: `imgsz` sets the default letterbox size, `input_channels` feeds a
//! plain detector chosen channels of the pseudo-RGB frame (the thermal-only TOD baseline),
//! `radar_resize` chooses how the radar channel is resized, `fused_scale` keeps UGF's fused
//! feature at its trained magnitude at other sizes and `max_range` declares the depth scale the
//! radar channel was trained at; bad values are typed errors naming the key.

mod common;

use common::synth::{plain_meta, utm_meta};
use utm::pre::Calibration;
use utm::synthetic::random_checkpoint;
use utm::{DetectParams, Detector, Device, Frame, NmsParams, Tensor};

fn frame(h: usize, w: usize) -> Tensor {
    let data = (0..3 * h * w).map(|i| ((i * 7919) % 251) as f32 / 250.0).collect();
    Tensor::new(vec![1, 3, h, w], data).unwrap()
}

fn picture(w: u32, h: u32) -> Frame {
    Frame::from_image(&image::DynamicImage::ImageRgb8(image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x % 255) as u8, (y % 255) as u8, ((x + y) % 255) as u8])
    })))
}

#[test]
fn imgsz_is_the_default_size() {
    let mut meta = plain_meta(1);
    meta.insert("imgsz".into(), "160".into());
    let mut det = Detector::from_bytes(&random_checkpoint(meta, None, 1).unwrap(), Device::Cpu).unwrap();
    assert_eq!(det.default_size(), 160);
    let out = det.detect(&picture(640, 512), &DetectParams::default()).unwrap();
    assert_eq!(out.input.shape(), &[1, 3, 128, 160]);
    let explicit = DetectParams { size: Some(320), ..Default::default() };
    assert_eq!(det.detect(&picture(640, 512), &explicit).unwrap().input.shape(), &[1, 3, 256, 320]);
    let plain = Detector::from_bytes(&random_checkpoint(plain_meta(1), None, 1).unwrap(), Device::Cpu).unwrap();
    assert_eq!(plain.default_size(), 640);
}

#[test]
fn input_channels_feed_the_chosen_channels() {
    let mut meta = plain_meta(1);
    meta.insert("input_channels".into(), "[2, 2, 2]".into());
    let bytes = random_checkpoint(meta, None, 3).unwrap();
    let plain_bytes = random_checkpoint(plain_meta(1), None, 3).unwrap();
    let params = DetectParams { nms: NmsParams::EVAL, keep_raw: true, ..Default::default() };
    let x = frame(64, 96);
    let mut thermal_only = x.data()[2 * 64 * 96..].to_vec().repeat(3);
    thermal_only.truncate(3 * 64 * 96);
    let x2 = Tensor::new(vec![1, 3, 64, 96], thermal_only).unwrap();
    let mut tod = Detector::from_bytes(&bytes, Device::Cpu).unwrap();
    let mut base = Detector::from_bytes(&plain_bytes, Device::Cpu).unwrap();
    let a = tod.detect(&Frame::from_tensor(x).unwrap(), &params).unwrap();
    let b = base.detect(&Frame::from_tensor(x2).unwrap(), &params).unwrap();
    assert_eq!(a.raw.unwrap().data(), b.raw.unwrap().data(), "channel 2 repeated is what the network sees");
    assert_eq!(a.input.data()[..64 * 96], a.input.data()[2 * 64 * 96..]);
}

#[test]
fn bad_extension_values_are_named() {
    let cases =
        [("imgsz", "big", "imgsz"), ("imgsz", "8", "imgsz"), ("input_channels", "[0, 1]", "input_channels"), ("input_channels", "[0, 1, 3]", "input_channels")];
    for (key, value, named) in cases {
        let mut meta = plain_meta(1);
        meta.insert(key.into(), value.into());
        let e = random_checkpoint(meta, None, 1).expect_err("rejected").to_string();
        assert!(e.contains(named), "{key}={value}: {e}");
    }
    let mut meta = utm_meta(1, "vanilla_addition");
    meta.insert("input_channels".into(), "[2, 2, 2]".into());
    let e = random_checkpoint(meta, Some(5), 1).expect_err("rejected for UTM").to_string();
    assert!(e.contains("plain detectors only"), "{e}");
    let mut meta = utm_meta(1, "vanilla_addition");
    meta.insert("radar_resize".into(), "nearest".into());
    let e = random_checkpoint(meta, Some(5), 1).expect_err("an unknown rule").to_string();
    assert!(e.contains("radar_resize") && e.contains("nearest_depth"), "{e}");
    let mut meta = plain_meta(1);
    meta.insert("radar_resize".into(), "nearest_depth".into());
    let e = random_checkpoint(meta, None, 1).expect_err("rejected for a plain detector").to_string();
    assert!(e.contains("UTM checkpoints only"), "{e}");
}

#[test]
fn bad_fused_scale_values_are_named() {
    let ugf = |extra: &[(&str, &str)]| {
        let mut meta = utm_meta(1, "spatial_variance_self_guidence");
        meta.extend(extra.iter().map(|(k, v)| (k.to_string(), v.to_string())));
        meta
    };
    let e = random_checkpoint(ugf(&[("fused_scale", "area"), ("imgsz", "64")]), Some(5), 1).expect_err("an unknown rule").to_string();
    assert!(e.contains("fused_scale") && e.contains("input_area"), "{e}");
    let e = random_checkpoint(ugf(&[("fused_scale", "input_area")]), Some(5), 1).expect_err("no training size").to_string();
    assert!(e.contains("fused_scale") && e.contains("imgsz"), "{e}");
    let mut meta = plain_meta(1);
    meta.insert("fused_scale".into(), "input_area".into());
    let e = random_checkpoint(meta, None, 1).expect_err("rejected for a plain detector").to_string();
    assert!(e.contains("UTM checkpoints only"), "{e}");
    // VA has no softmax over positions: its F does not shrink with the size.
    let mut meta = utm_meta(1, "vanilla_addition");
    meta.extend([("fused_scale".to_string(), "input_area".to_string()), ("imgsz".to_string(), "64".to_string())]);
    let e = random_checkpoint(meta, Some(5), 1).expect_err("rejected for VA").to_string();
    assert!(e.contains("fused_scale") && e.contains("VA"), "{e}");
    // `none` is docs/model.md's graph, written out.
    assert!(Detector::from_bytes(&random_checkpoint(ugf(&[("fused_scale", "none")]), Some(5), 1).unwrap(), Device::Cpu).is_ok());
}

#[test]
fn fused_scale_silences_the_size_warning() {
    let det = |scale: Option<&str>| {
        let mut meta = utm_meta(1, "spatial_variance_self_guidence");
        meta.insert("imgsz".into(), "64".into());
        if let Some(s) = scale {
            meta.insert("fused_scale".into(), s.into());
        }
        Detector::from_bytes(&random_checkpoint(meta, Some(5), 1).unwrap(), Device::Cpu).unwrap()
    };
    assert!(det(None).size_warning(Some(128)).is_some());
    assert!(det(None).size_warning(Some(64)).is_none());
    assert!(det(Some("input_area")).size_warning(Some(128)).is_none());
}

#[test]
fn max_range_says_when_a_calibration_scales_depth_otherwise() {
    let det = |range: Option<&str>| {
        let mut meta = utm_meta(1, "spatial_variance_self_guidence");
        meta.extend(range.map(|r| ("max_range".to_string(), r.to_string())));
        random_checkpoint(meta, Some(5), 1).and_then(|b| Detector::from_bytes(&b, Device::Cpu))
    };
    let calib = |m: f64| {
        let json = format!(
            r#"{{"K": [[400, 0, 320], [0, 400, 256], [0, 0, 1]], "T": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], "image_size": [640, 512], "max_range": {m}}}"#
        );
        Calibration::from_json(&json, "c.json").unwrap()
    };
    let twelve = det(Some("12")).unwrap();
    assert_eq!(twelve.max_range(), Some(12.0));
    assert!(twelve.depth_warning(&calib(12.0)).is_none());
    let w = twelve.depth_warning(&calib(50.0)).expect("a long-range radar's scale on a 12 m network");
    assert!(w.contains("max_range 12 m") && w.contains("50 m") && w.contains("0.24 times"), "{w}");
    let unsaid = det(None).unwrap();
    assert!(unsaid.max_range().is_none() && unsaid.depth_warning(&calib(50.0)).is_none(), "no key, nothing to compare");
    for bad in ["0", "-3", "far", "inf"] {
        let e = det(Some(bad)).map(|_| ()).expect_err("rejected").to_string();
        assert!(e.contains("max_range") && e.contains("positive number of metres"), "{bad}: {e}");
    }
    let mut meta = plain_meta(1);
    meta.insert("max_range".into(), "12".into());
    let e = random_checkpoint(meta, None, 1).expect_err("rejected for a plain detector").to_string();
    assert!(e.contains("max_range") && e.contains("UTM checkpoints only"), "{e}");
}

/// A 640x512 pseudo-RGB frame: thermal ramps in G and B, radar points in R at `dots`.
fn radar_frame(dots: &[(u32, u32, u8)]) -> Frame {
    let mut img = image::RgbImage::from_fn(640, 512, |x, y| image::Rgb([0, (x / 3) as u8, (y / 2) as u8]));
    for &(x, y, v) in dots {
        img.get_pixel_mut(x, y).0[0] = v;
    }
    Frame::from_image(&image::DynamicImage::ImageRgb8(img))
}

#[test]
fn radar_resize_nearest_depth_keeps_each_point_one_pixel_of_its_depth() {
    // (101, 51) and (100, 50) share the 320x256 pixel (50, 25): the nearer (smaller) depth wins.
    let dots = [(101, 51, 200), (100, 50, 90), (7, 500, 255), (639, 0, 12)];
    let input = |rule: Option<&str>, size: u32| {
        let mut meta = utm_meta(1, "vanilla_addition");
        if let Some(r) = rule {
            meta.insert("radar_resize".into(), r.into());
        }
        let mut det = Detector::from_bytes(&random_checkpoint(meta, Some(5), 1).unwrap(), Device::Cpu).unwrap();
        det.detect(&radar_frame(&dots), &DetectParams { size: Some(size), ..Default::default() }).unwrap().input
    };
    let near = input(Some("nearest_depth"), 320);
    let (h, w) = (near.shape()[2], near.shape()[3]);
    assert_eq!((h, w), (256, 320));
    let radar: Vec<(usize, usize, u8)> = (0..h * w).filter(|&i| near.data()[i] > 0.0).map(|i| (i % w, i / w, (near.data()[i] * 255.0).round() as u8)).collect();
    assert_eq!(radar, vec![(319, 0, 12), (50, 25, 90), (3, 250, 255)], "one pixel a point, its own depth");
    let bilinear = input(None, 320);
    assert_eq!(bilinear.data()[h * w..], near.data()[h * w..], "the thermal channels are resized as before");
    let spread = bilinear.data()[..h * w].iter().filter(|v| **v > 0.0).count();
    assert!(spread > 0 && bilinear.data()[..h * w].iter().all(|v| *v < 200.0 / 255.0), "bilinear fades the points");
    // At the frame's own size both rules leave the frame as it is.
    assert_eq!(input(Some("nearest_depth"), 640).data(), input(None, 640).data());
}
