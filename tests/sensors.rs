//! The sensor path: point clouds in CSV and PCD, the calibration and the radar projection, 16-bit
//! thermal frames, the pseudo-RGB frame, letterbox mapping, and the CLI on sensor files.

mod common;

use common::synth::*;
use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use utm::post::Box2;
use utm::pre::calib::Calibration;
use utm::pre::letterbox::letterbox;
use utm::pre::pointcloud::{parse_csv, parse_pcd};
use utm::pre::thermal::thermal_to_gray;
use utm::Frame;

/// Camera looking along the radar's x axis: camera (right, down, forward) = radar (-y, -z, x).
const CALIB: &str = r#"{"K": [[400, 0, 320], [0, 400, 256], [0, 0, 1]],
  "T": [[0, -1, 0, 0], [0, 0, -1, 0.1], [1, 0, 0, 0]], "image_size": [640, 512], "max_range": 10}"#;

#[test]
fn projection_nearest_wins_and_range_scaling() {
    let c = Calibration::from_json(CALIB, "c.json").unwrap();
    // 4 m ahead, 0.1 m below the camera centre row: (u, v) = (320, 256 + 400 * 0.1 / 4) = (320, 266).
    let (u, v, z) = c.project([4.0, 0.0, 0.0]).unwrap();
    assert!((u - 320.0).abs() < 1e-9 && (v - 266.0).abs() < 1e-9 && (z - 4.0).abs() < 1e-12);
    assert!(c.project([-1.0, 0.0, 0.0]).is_none(), "behind the camera");
    let depth = c.depth_image(&[[4.0, 0.0, 0.0], [8.0, 0.0, -0.1], [20.0, 5.0, 0.0], [2.0, 100.0, 0.0], [-3.0, 0.0, 0.0]]);
    let at = |x: usize, y: usize| depth[y * 640 + x];
    // The 8 m point lands on the same pixel ((320, 256 + 400 * 0.2 / 8) = (320, 266)); nearest wins.
    assert_eq!(at(320, 266), 0.4);
    // 20 m is beyond max_range: clamped to 1. u = 320 - 400 * 5 / 20 = 220, v = 256 + 400 * 0.1 / 20 = 258.
    assert_eq!(at(220, 258), 1.0);
    assert_eq!(depth.iter().filter(|v| **v > 0.0).count(), 2, "off-image and behind points dropped");
}

#[test]
fn pseudo_rgb_frame_from_sensors() {
    let c = Calibration::from_json(CALIB, "c.json").unwrap();
    let thermal = GrayImage::from_fn(640, 512, |x, _| Luma([(x % 256) as u8]));
    let Frame::Picture(img) = Frame::from_sensors(&thermal, &[[5.0, 0.0, 0.1]], &c).unwrap() else { panic!() };
    // (u, v) = (320, 256); depth 5 / 10 -> round(0.5 * 255) = 128 in the radar channel.
    assert_eq!(img.get_pixel(320, 256).0, [128, 64, 64]);
    assert_eq!(img.get_pixel(10, 10).0, [0, 10, 10]);
    let small = GrayImage::new(320, 256);
    assert!(Frame::from_sensors(&small, &[], &c).is_err(), "size must match the calibration");
}

#[test]
fn csv_with_and_without_header() {
    let a = parse_csv(b"1,2,3\n4,5,6,0.5\n\n", "a.csv").unwrap();
    assert_eq!(a, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    let b = parse_csv(b"# radar frame 7\nintensity, z, y, x\n0.9, 3, 2, 1\n0.1, nan, 0, 0\n", "b.csv").unwrap();
    assert_eq!(b, [[1.0, 2.0, 3.0]], "columns by name, non-finite points dropped");
}

#[test]
fn pcd_ascii_and_binary() {
    let ascii = b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n1 2 3 9\nnan nan nan 0\n4 5 6 9\n";
    assert_eq!(parse_pcd(ascii, "a.pcd").unwrap(), [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    // Binary with a u16 field before x and double-precision z.
    let mut bin = b"VERSION 0.7\nFIELDS ring x y z\nSIZE 2 4 4 8\nTYPE U F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n".to_vec();
    for (r, x, y, z) in [(7u16, 1.5f32, -2.0f32, 3.25f64), (8, 0.0, 1.0, -1.0)] {
        bin.extend(r.to_le_bytes());
        bin.extend(x.to_le_bytes());
        bin.extend(y.to_le_bytes());
        bin.extend(z.to_le_bytes());
    }
    assert_eq!(parse_pcd(&bin, "b.pcd").unwrap(), [[1.5, -2.0, 3.25], [0.0, 1.0, -1.0]]);
}

#[test]
fn sixteen_bit_thermal_scaling() {
    let raw: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_fn(3, 1, |x, _| Luma([[1000, 1500, 2000][x as usize]]));
    let img = image::DynamicImage::ImageLuma16(raw);
    assert_eq!(thermal_to_gray(&img, None, utm::Palette::Auto).as_raw(), &[0, 128, 255], "frame min-max");
    assert_eq!(thermal_to_gray(&img, Some((0.0, 4000.0)), utm::Palette::Auto).as_raw(), &[64, 96, 128], "calibrated range");
}

#[test]
fn letterbox_pads_to_stride_and_maps_back() {
    let img = RgbImage::from_pixel(100, 70, image::Rgb([10, 20, 30]));
    let (out, lb) = letterbox(&img, 64, 32);
    // r = 0.64: 64x45, padded 19 rows (9 top, 10 bottom) to 64x64.
    assert_eq!((out.width(), out.height(), lb.resized, lb.top, lb.left), (64, 64, (64, 45), 9, 0));
    assert_eq!(out.get_pixel(5, 3).0, [114; 3]);
    assert_eq!(out.get_pixel(5, 30).0, [10, 20, 30]);
    // Back: gain 0.64, top pad round((64 - 44.8) / 2 - 0.1) = 9 (YOLOv5 scale_boxes), clipped to the image.
    let b = lb.to_image(&Box2 { x1: 0.0, y1: 9.0, x2: 64.0, y2: 50.0, score: 1.0, class: 0 });
    assert!((b.x1, b.x2) == (0.0, 100.0) && (b.y1 - 0.0).abs() < 0.01 && (b.y2 - 64.0625).abs() < 0.01, "{b:?}");
    let (same, id) = letterbox(&RgbImage::new(640, 512), 640, 32);
    assert_eq!((same.width(), same.height(), id.top, id.left), (640, 512, 0, 0), "a 640x512 thermal frame is used as is");
}

#[test]
fn cli_detect_on_sensor_files() {
    let dir = std::env::temp_dir().join(format!("utm-sensors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let w = dir.join("tiny.safetensors");
    std::fs::write(&w, tiny_utm("spatial_variance_self_guidence", 3)).unwrap();
    let t = dir.join("thermal.png");
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(640, 512, |x, y| Luma([(x * 50 + y * 30) as u16])).save(&t).unwrap();
    let r = dir.join("points.csv");
    std::fs::write(&r, "x,y,z,doppler\n3,0.2,0,0.1\n5,-1,0.5,0\n").unwrap();
    let c = dir.join("calib.json");
    std::fs::write(&c, CALIB).unwrap();
    let (save, dump, heat) = (dir.join("out.png"), dir.join("dump.safetensors"), dir.join("var.png"));
    let p = |p: &std::path::Path| p.display().to_string();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_utm"))
        .args(["detect", "--weights", &p(&w), "--thermal", &p(&t), "--radar", &p(&r), "--calib", &p(&c)])
        .args(["--device", "cpu", "--mc", "--samples", "3", "--conf", "0.0", "--max-det", "4", "--json"])
        .args(["--save", &p(&save), "--dump", &p(&dump), "--save-uncertainty", &p(&heat)])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dets: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let dets = dets.as_array().unwrap();
    assert_eq!(dets.len(), 4);
    for key in ["x1", "y1", "x2", "y2", "score", "class_id", "name", "class"] {
        assert!(dets[0].get(key).is_some(), "{key}");
    }
    let bytes = std::fs::read(&dump).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names = st.names();
    names.sort();
    assert_eq!(names, ["fused", "input", "radar_mean", "radar_variance", "raw", "thermal_mean", "thermal_variance"]);
    assert_eq!(st.tensor("input").unwrap().shape(), [1, 3, 512, 640]);
    assert_eq!(image::open(&save).unwrap().width(), 640);
    assert_eq!(image::open(&heat).unwrap().width(), 1280);
}

#[test]
fn cli_detect_says_when_a_thermal_only_checkpoint_is_given_a_radar() {
    let dir = std::env::temp_dir().join(format!("utm-sensors-tod-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (tod, ugf) = (dir.join("tod.safetensors"), dir.join("ugf.safetensors"));
    std::fs::write(&tod, tiny_plain(5)).unwrap();
    std::fs::write(&ugf, tiny_utm("spatial_variance_self_guidence", 5)).unwrap();
    let t = dir.join("thermal.png");
    GrayImage::from_fn(640, 512, |x, y| Luma([((x + y) % 256) as u8])).save(&t).unwrap();
    let r = dir.join("points.csv");
    std::fs::write(&r, "x,y,z\n3,0.2,0\n").unwrap();
    let c = dir.join("calib.json");
    std::fs::write(&c, CALIB).unwrap();
    let p = |p: &std::path::Path| p.display().to_string();
    let detect = |w: &std::path::Path, radar: bool| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_utm"));
        cmd.args(["detect", "--weights", &p(w), "--thermal", &p(&t), "--device", "cpu", "--size", "64"]);
        if radar {
            cmd.args(["--radar", &p(&r), "--calib", &p(&c)]);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let unused = "thermal channel only and ignores --radar";
    assert!(detect(&tod, true).contains(unused), "a plain checkpoint given --radar says so");
    assert!(!detect(&tod, false).contains(unused));
    assert!(!detect(&ugf, true).contains(unused), "a UTM reads the radar");
    // A UTM that declares its depth scale says when the calibration's is another (CALIB's is 10 m).
    let scaled = dir.join("ugf12.safetensors");
    let mut meta = common::synth::utm_meta(1, "spatial_variance_self_guidence");
    meta.insert("max_range".into(), "12".into());
    std::fs::write(&scaled, utm::synthetic::random_checkpoint(meta, Some(5), 5).unwrap()).unwrap();
    let said = detect(&scaled, true);
    assert!(said.contains("trained with max_range 12 m and the calibration says 10 m"), "{said}");
    assert!(!detect(&ugf, true).contains("max_range"), "no key, no warning");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn thermal_frames_from_png_and_tiff_files() {
    let dir = std::env::temp_dir().join(format!("utm-thermal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let raw: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_fn(4, 2, |x, y| Luma([(x * 1000 + y * 100) as u16]));
    for ext in ["png", "tiff"] {
        let path = dir.join(format!("t16.{ext}"));
        raw.save(&path).unwrap();
        let g = utm::pre::thermal::read_thermal(&path, None, utm::Palette::Auto).unwrap();
        assert_eq!((g.width(), g.height()), (4, 2));
        assert_eq!((g.as_raw()[0], g.as_raw()[7]), (0, 255), "{ext}: min-max scaled");
        let path8 = dir.join(format!("t8.{ext}"));
        GrayImage::from_fn(4, 2, |x, _| Luma([x as u8 * 10])).save(&path8).unwrap();
        assert_eq!(utm::pre::thermal::read_thermal(&path8, None, utm::Palette::Auto).unwrap().as_raw()[..4], [0, 10, 20, 30], "{ext}: 8-bit as stored");
    }
}

#[test]
fn thermal_only_frames_have_an_empty_radar_channel_and_read_false_colour_through_the_palette() {
    let grey = GrayImage::from_fn(40, 30, |x, y| Luma([(x * 6 + y) as u8]));
    let Frame::Picture(p) = Frame::from_thermal(&grey) else { panic!("a picture") };
    assert!(p.pixels().zip(grey.pixels()).all(|(c, g)| c.0 == [0, g.0[0], g.0[0]]));
    // A Spectra picture: cold blue to warm red reads as a rising grey, where luma would dip at red.
    let spectra = [[2u8, 18, 116], [2, 157, 6], [251, 234, 6], [248, 40, 6], [252, 252, 250]];
    let img = image::DynamicImage::ImageRgb8(RgbImage::from_fn(5, 1, |x, _| image::Rgb(spectra[x as usize])));
    let g = thermal_to_gray(&img, None, utm::Palette::Auto).into_raw();
    assert!(g.windows(2).all(|w| w[1] > w[0]), "{g:?}");
    let luma = thermal_to_gray(&img, None, utm::Palette::WhiteHot).into_raw();
    assert!(luma[3] < luma[2], "luma is not monotonic in this palette: {luma:?}");
    // A sensor frame with its radar emptied is the thermal-only frame.
    let small = CALIB.replace("[640, 512]", "[40, 30]").replace("320], [0, 400, 256]", "20], [0, 400, 15]");
    let calib = Calibration::from_json(&small, "c.json").unwrap();
    let with_radar = Frame::from_sensors(&grey, &[[4.0, 0.0, 0.0], [3.0, 0.01, 0.0]], &calib).unwrap();
    assert_ne!(with_radar.picture(), p, "the points land in the frame");
    assert_eq!(with_radar.without_radar().picture(), p);
    let black_hot = thermal_to_gray(&image::DynamicImage::ImageLuma8(grey.clone()), None, utm::Palette::BlackHot);
    assert_eq!(black_hot.get_pixel(0, 0).0[0], 255);
}
