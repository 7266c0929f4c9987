//! ROS 2 bags: `utm simulate --bag` writes a recording that `utm detect --bag` reads with the
//! same detections as the simulator's pictures through `--source` and frame by frame; the results
//! bag holds Detection2DArray, ImageAnnotations and (with --mc) 32FC1 variance images that read
//! back as the JSON says; a rosbag2 folder reads as its file; bad recordings get errors naming the
//! topic and message, and `--skip-bad` goes past them, counted.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use utm::bag::msgs::{write_cloud, write_cloud_layout, write_image, write_image_layout, Header, ThermalImage};
use utm::bag::{results, schemas, Bag, BagWriter};
use utm::{DetectParams, Detector, Device, Frame};

use common::detect_cli::{json_lines, rows, rows_json};

const FRAMES: u64 = 20;
const SEED: u64 = 31;

fn temp(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("utm-bag-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn utm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_utm")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The messages of `topic` in a bag, in order.
fn messages(path: &Path, topic: &str) -> Vec<Vec<u8>> {
    let bag = Bag::open(path).unwrap();
    bag.messages().map(|m| m.unwrap()).filter(|m| m.topic() == topic).map(|m| m.data).collect()
}

#[test]
fn a_simulated_bag_gives_the_detections_of_its_pictures_and_a_results_bag() {
    let dir = temp("sim");
    let (bag, pictures, out) = (dir.join("sim.mcap"), dir.join("sim"), dir.join("results.mcap"));
    let sim = utm(&["simulate", "--bag", s(&bag), "--out", s(&pictures), "--count", &FRAMES.to_string(), "--seed", &SEED.to_string()]);
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));

    let (from_bag, stderr) = json_lines(&["--bag", s(&bag), "--out", s(&out)]);
    assert!(stderr.contains("20 frames (0 without radar, 0 bad skipped)"), "{stderr}");
    let (from_source, _) = json_lines(&["--source", s(&pictures.join("images"))]);
    assert_eq!(from_bag.len(), FRAMES as usize);
    let mut det = Detector::shipped(Device::Cpu).unwrap();
    let mut names: Vec<PathBuf> =
        std::fs::read_dir(pictures.join("images")).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "png")).collect();
    names.sort();
    let mut people = 0;
    for (i, ((b, src), picture)) in from_bag.iter().zip(&from_source).zip(&names).enumerate() {
        assert_eq!(b["frame"], i, "bag frames are named by message index");
        let (stamp, radar) = (b["stamp_ns"].as_u64().unwrap(), b["radar_stamp_ns"].as_u64().expect("every frame has a cloud"));
        assert_eq!(stamp, utm::sim::dataset::frame_stamps(SEED, i as u64).0);
        assert!(stamp.abs_diff(radar) <= 50_000_000, "frame {i}: cloud within the skew");
        let expected = det.detect(&Frame::from_path(picture).unwrap(), &DetectParams::default()).unwrap();
        assert_eq!(rows_json(&b["detections"]), rows(&expected.detections), "frame {i}: bag and frame by frame");
        assert_eq!(b["detections"], src["detections"], "frame {i}: bag and --source");
        people += expected.detections.len();
    }
    assert!(people >= FRAMES as usize / 2, "the recording has people: {people} found");

    // The results bag: one Detection2DArray and one ImageAnnotations per frame, as the JSON says,
    // and the input's topics copied.
    let dets = messages(&out, "/utm/detections");
    let notes = messages(&out, "/utm/annotations");
    assert_eq!((dets.len(), notes.len()), (FRAMES as usize, FRAMES as usize));
    for (i, ((d, n), line)) in dets.iter().zip(&notes).zip(&from_bag).enumerate() {
        let (header, boxes) = results::read_detections(d).unwrap();
        assert_eq!((header.stamp_ns, header.frame_id.as_str()), (line["stamp_ns"].as_u64().unwrap(), "thermal"), "frame {i}");
        let want = rows_json(&line["detections"]);
        assert_eq!(boxes.len(), want.len());
        for (got, (_, score, [x1, y1, x2, y2])) in boxes.iter().zip(want) {
            assert_eq!(got.class_id, "person");
            assert_eq!(got.score, f64::from(score));
            let centre = [(f64::from(x1) + f64::from(x2)) / 2.0, (f64::from(y1) + f64::from(y2)) / 2.0];
            assert_eq!((got.centre, got.size), (centre, [f64::from(x2) - f64::from(x1), f64::from(y2) - f64::from(y1)]));
        }
        let a = results::read_annotations(n).unwrap();
        assert_eq!((a.outlines.len(), a.texts.len()), (boxes.len(), boxes.len()));
    }
    for (topic, count) in [("/thermal/image", FRAMES as usize), ("/thermal/camera_info", FRAMES as usize), ("/tf_static", 1)] {
        assert_eq!(messages(&out, topic).len(), count, "{topic} copied");
    }
    assert!(messages(&out, "/radar/points").len() > FRAMES as usize, "radar at 10 Hz");

    // A rosbag2 folder holding the file reads the same.
    let folder = dir.join("rosbag2");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::copy(&bag, folder.join("rosbag2_0.mcap")).unwrap();
    std::fs::write(
        folder.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n  - rosbag2_0.mcap\n",
    )
    .unwrap();
    let (from_folder, _) = json_lines(&["--bag", s(&folder)]);
    assert_eq!(from_folder, from_bag);
    let _ = std::fs::remove_dir_all(&dir);
}

fn header(stamp_ns: u64, frame_id: &str) -> Header {
    Header { stamp_ns, frame_id: frame_id.into() }
}

/// An `rgb8` image, which is not a thermal frame.
fn rgb_image(h: &Header) -> Vec<u8> {
    write_image_layout(h, 2, 2, "rgb8", false, 6, &[0; 12])
}

/// A 64x48 recording of `n` frames written with the project's own writer: frame `bad_image`
/// is rgb8, cloud `bad_cloud` has no x/y/z; no CameraInfo or /tf_static (so it needs --calib).
fn handmade(path: &Path, n: u64, bad_image: Option<u64>, bad_cloud: Option<u64>) {
    let mut out = BagWriter::create(path).unwrap();
    for i in 0..n {
        let t = 1_700_000_000_000_000_000 + i * 111_111_111;
        let h = header(t, "thermal");
        let grey = image::GrayImage::from_fn(64, 48, |x, y| image::Luma([((x * 3 + y * 5 + i as u32 * 7) % 256) as u8]));
        let image = if bad_image == Some(i) { rgb_image(&h) } else { write_image(&h, &ThermalImage::Grey(grey)) };
        out.write("/thermal/image", schemas::IMAGE, t, &image).unwrap();
        let r = header(t + 4_000_000, "radar");
        let cloud = if bad_cloud == Some(i) {
            write_cloud_layout(&r, &[("range", 0)], false, 4, &[0; 4])
        } else {
            write_cloud(&r, &[[0.1, 2.0, 0.0], [-0.3, 3.0, 0.2]])
        };
        out.write("/radar/points", schemas::POINT_CLOUD2, t + 4_000_000, &cloud).unwrap();
    }
    out.finish().unwrap();
}

fn calib_file(dir: &Path) -> PathBuf {
    let path = dir.join("calib.json");
    let json = r#"{"K": [[40, 0, 31.5], [0, 40, 23.5], [0, 0, 1]], "T": [[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0]], "image_size": [64, 48], "max_range": 12}"#;
    std::fs::write(&path, json).unwrap();
    path
}

/// stderr of a `utm detect --bag` run that must fail, checked to be one line.
fn refused(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_utm")).args(["detect", "--device", "cpu", "--bag"]).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "should fail: {args:?}");
    assert_eq!(err.lines().count(), 1, "{err}");
    err
}

#[test]
fn bad_recordings_name_the_topic_and_message_and_skip_bad_goes_on() {
    let dir = temp("bad");
    let calib = calib_file(&dir);
    let good = dir.join("good.mcap");
    handmade(&good, 4, None, None);
    // No CameraInfo in the bag: the calibration must come from a file.
    let err = refused(&[s(&good)]);
    assert!(err.contains("CameraInfo") && err.contains("calibration file"), "{err}");
    let (lines, _) = json_lines(&["--bag", s(&good), "--calib", s(&calib)]);
    assert_eq!(lines.len(), 4);
    // A topic the bag lacks: the error lists the topics it has.
    let err = refused(&[s(&good), "--calib", s(&calib), "--thermal-topic", "/boson/image_raw"]);
    assert!(
        err.contains("/boson/image_raw")
            && err.contains("/thermal/image (sensor_msgs/msg/Image)")
            && err.contains("/radar/points (sensor_msgs/msg/PointCloud2)"),
        "{err}"
    );
    // A topic of another type.
    let err = refused(&[s(&good), "--calib", s(&calib), "--thermal-topic", "/radar/points", "--radar-topic", "/thermal/image"]);
    assert!(err.contains("topic /thermal/image message 0") && err.contains("has type `sensor_msgs/msg/Image`, not sensor_msgs/msg/PointCloud2"), "{err}");

    // An rgb8 frame: an error naming topic and message, or skipped and counted.
    let rgb = dir.join("rgb.mcap");
    handmade(&rgb, 4, Some(2), None);
    let err = refused(&[s(&rgb), "--calib", s(&calib)]);
    assert!(err.contains("topic /thermal/image message 2") && err.contains("rgb8"), "{err}");
    let (lines, stderr) = json_lines(&["--bag", s(&rgb), "--calib", s(&calib), "--skip-bad"]);
    assert_eq!(lines.iter().map(|l| l["frame"].as_u64().unwrap()).collect::<Vec<_>>(), [0, 1, 3], "the bad frame is not an empty scene");
    assert!(stderr.contains("3 frames") && stderr.contains("1 bad skipped"), "{stderr}");

    // A cloud without x, y, z: its topic and index; skipped, its frame runs without radar.
    let noxyz = dir.join("noxyz.mcap");
    handmade(&noxyz, 4, None, Some(1));
    let err = refused(&[s(&noxyz), "--calib", s(&calib)]);
    assert!(err.contains("topic /radar/points message 1") && err.contains("no `x` field"), "{err}");
    let (lines, stderr) = json_lines(&["--bag", s(&noxyz), "--calib", s(&calib), "--skip-bad"]);
    assert_eq!(lines.len(), 4);
    assert!(lines[1]["radar_stamp_ns"].is_null() && lines[2]["radar_stamp_ns"].is_u64());
    assert!(stderr.contains("1 without radar") && stderr.contains("1 bad skipped"), "{stderr}");

    // A truncated bag (a recorder that lost power): damaged, or the frames before the damage.
    let sim = dir.join("sim.mcap");
    assert!(utm(&["simulate", "--bag", s(&sim), "--count", "6", "--seed", "5"]).status.success());
    let bytes = std::fs::read(&sim).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let err = refused(&[s(&cut)]);
    assert!(err.contains("damaged"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_utm")).args(["detect", "--device", "cpu", "--json", "--skip-bad", "--bag", s(&cut)]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // The truncated chunk holds the CameraInfo too when the cut is early: either way, no panic
    // and no frame passed off as empty.
    if out.status.success() {
        let n = String::from_utf8_lossy(&out.stdout).lines().count();
        assert!(n < 6 && stderr.contains("damaged") && stderr.contains(&format!("{n} frames")), "{stderr}");
    } else {
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
    }
    // Not a bag at all.
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file").unwrap();
    assert!(refused(&[s(&junk)]).contains("not an MCAP file"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mc_dropout_writes_variance_images_on_the_frame() {
    let dir = temp("mc");
    let (bag, out) = (dir.join("sim.mcap"), dir.join("out.mcap"));
    assert!(utm(&["simulate", "--bag", s(&bag), "--count", "2", "--seed", "9"]).status.success());
    let (lines, _) = json_lines(&["--bag", s(&bag), "--out", s(&out), "--mc", "--samples", "3"]);
    assert_eq!(lines.len(), 2);
    for topic in ["/utm/uncertainty/thermal", "/utm/uncertainty/radar"] {
        let maps = messages(&out, topic);
        assert_eq!(maps.len(), 2, "{topic}");
        for (m, line) in maps.iter().zip(&lines) {
            let (h, w, hh, values) = results::read_float_image(m).unwrap();
            assert_eq!((h.stamp_ns, w, hh), (line["stamp_ns"].as_u64().unwrap(), 640, 512));
            assert!(values.iter().all(|v| v.is_finite() && *v >= 0.0) && values.iter().any(|v| *v > 0.0), "{topic}: a variance map");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The top-level records of an MCAP file: (opcode, record start, body range).
fn records(bytes: &[u8]) -> Vec<(u8, usize, std::ops::Range<usize>)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() - 8 {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((bytes[at], at, at + 9..at + 9 + len));
        at += 9 + len;
    }
    out
}

/// A decoded thermal frame: its index, its radar cloud's stamp (ns) if any, its picture bytes.
type DecodedFrame = (usize, Option<u64>, Vec<u8>);

/// Every thermal frame of a bag, decoded (index, picture bytes), or the error; with `skip_bad`,
/// also how many frames were left out. The rig comes from the bag, else from `calib` (a damaged
/// chunk may have held the camera info).
fn decoded(path: &Path, skip_bad: bool, calib: Option<&utm::pre::Calibration>) -> utm::Result<(Vec<DecodedFrame>, usize)> {
    let topics = utm::bag::Topics { thermal: "/thermal/image".into(), radar: "/radar/points".into(), camera_info: None };
    let rec = utm::bag::Recording::open(path, &topics, 50_000_000, skip_bad)?;
    let calib = match calib {
        Some(c) => c.clone(),
        None => rec.calibration(12.0)?,
    };
    let mut frames = Vec::new();
    for (tag, frame) in rec.frames(&calib) {
        let Frame::Picture(p) = frame? else { panic!("a sensor frame is a picture") };
        frames.push((tag.index, tag.radar_stamp_ns, p.into_raw()));
    }
    Ok((frames, rec.left_out()))
}

/// A bit flipped anywhere a CRC covers (chunk content, chunk headers, message indexes, the
/// summary, the footer) is an error naming where; with `--skip-bad` a damaged chunk's frames are
/// left out and counted, and every frame given is the intact bag's, bit for bit, under its index.
#[test]
fn crc_covered_damage_is_never_passed_off_as_a_scene() {
    let dir = temp("crc");
    let bag = dir.join("sim.mcap");
    assert!(utm(&["simulate", "--bag", s(&bag), "--count", "8", "--seed", "3"]).status.success());
    let bytes = std::fs::read(&bag).unwrap();
    let (intact, none) = decoded(&bag, false, None).unwrap();
    let topics = utm::bag::Topics { thermal: "/thermal/image".into(), radar: "/radar/points".into(), camera_info: None };
    let calib = utm::bag::Recording::open(&bag, &topics, 0, false).unwrap().calibration(12.0).unwrap();
    assert_eq!((intact.len(), none), (8, 0));
    // Where to flip: in every chunk's compressed data, a chunk header's time range, the message
    // indexes, the summary and the footer's offsets.
    let recs = records(&bytes);
    let data_end = recs.iter().find(|r| r.0 == 0x0F).map(|r| r.1).unwrap();
    let mut places: Vec<(&str, usize)> = Vec::new();
    for (op, _, body) in &recs {
        match op {
            0x06 => {
                places.push(("chunk data", body.end - 7));
                places.push(("chunk data", body.start + (body.end - body.start) / 2));
                places.push(("chunk header", body.start + 3));
            }
            0x07 => places.push(("message index", body.end - 3)),
            _ => {}
        }
    }
    let footer = bytes.len() - 8 - 29;
    places.extend([("summary", data_end + 13 + 20), ("summary", footer - 40), ("footer", footer + 12)]);
    assert!(places.iter().filter(|p| p.0 == "chunk data").count() >= 4, "the bag has several chunks");
    // And anywhere at all: the error, or with --skip-bad what the rules above allow, or (the few
    // bytes no CRC covers: the end magic, the footer's framing) the intact frames.
    let mut state = 99u64;
    for _ in 0..16 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        places.push(("anywhere", (state >> 33) as usize % bytes.len()));
    }
    let damaged = dir.join("damaged.mcap");
    for (i, (what, at)) in places.iter().enumerate() {
        let mut b = bytes.clone();
        b[*at] ^= 1 << (i % 8);
        std::fs::write(&damaged, &b).unwrap();
        let (strict, lenient) = (decoded(&damaged, false, Some(&calib)), decoded(&damaged, true, Some(&calib)));
        if let Ok((frames, _)) = &strict {
            assert!(*what == "anywhere" && *at >= footer && frames == &intact, "{what} at {at}: accepted");
            continue;
        }
        let msg = strict.err().unwrap().to_string();
        assert!(msg.contains("damaged.mcap") && (msg.contains("CRC") || msg.contains("chunk at offset") || msg.contains("damaged")), "{what} at {at}: {msg}");
        match (lenient, *what) {
            (Ok((frames, left_out)), "chunk data" | "anywhere") => {
                assert_eq!(frames.len() + left_out, intact.len(), "{what} at {at}: every frame given or counted");
                // A frame is the intact one; where its cloud was in the damaged chunk, it runs
                // without radar (and says so), its thermal pixels the intact ones.
                for (index, radar, pixels) in &frames {
                    let (_, intact_radar, intact_pixels) = intact.iter().find(|f| f.0 == *index).unwrap();
                    let thermal = |p: &[u8]| p.chunks_exact(3).map(|c| c[1]).collect::<Vec<u8>>();
                    assert!(thermal(pixels) == thermal(intact_pixels), "{what} at {at}: frame {index}'s thermal pixels differ");
                    assert!(
                        pixels == intact_pixels || (radar.is_none() && intact_radar.is_some()),
                        "{what} at {at}: frame {index} differs from the intact bag's"
                    );
                }
            }
            (Ok((frames, 0)), "summary" | "footer") => assert_eq!(frames, intact, "{what} at {at}: the summary is not used"),
            (Err(e), "chunk header" | "message index") => assert!(e.to_string().contains("cannot be told"), "{what} at {at}: {e}"),
            (Err(_), "anywhere") => {}
            (r, _) => panic!("{what} at {at}: unexpected {:?}", r.map(|(f, n)| (f.len(), n))),
        }
    }
    // The CLI: one line naming the chunk, and with --skip-bad the frames left out and counted.
    let chunk = recs.iter().find(|r| r.0 == 0x06).unwrap();
    let mut b = bytes.clone();
    b[chunk.2.end - 7] ^= 0x10;
    std::fs::write(&damaged, &b).unwrap();
    let calib_file = dir.join("calib.json");
    let rows = |m: &[f64], n: usize| (0..m.len() / n).map(|r| m[r * n..(r + 1) * n].to_vec()).collect::<Vec<_>>();
    let (k, t): (Vec<f64>, Vec<f64>) = (calib.k.transpose().iter().copied().collect(), calib.t.transpose().iter().copied().collect());
    let json = serde_json::json!({ "K": rows(&k, 3), "T": rows(&t, 4), "image_size": [calib.width, calib.height], "max_range": calib.max_range });
    std::fs::write(&calib_file, json.to_string()).unwrap();
    let err = refused(&[s(&damaged)]);
    assert!(err.contains(&format!("chunk at offset {}", chunk.1)) && err.contains("/thermal/image messages 0.."), "{err}");
    let (lines, stderr) = json_lines(&["--bag", s(&damaged), "--skip-bad", "--calib", s(&calib_file)]);
    assert!(stderr.contains("utm: skipped") && stderr.contains(&format!("{} bad skipped", 8 - lines.len())), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A bag whose writer stored no CRCs reads as before, said so with -v.
#[test]
fn a_bag_without_crcs_reads_and_says_so() {
    let dir = temp("nocrc");
    let bag = dir.join("sim.mcap");
    assert!(utm(&["simulate", "--bag", s(&bag), "--count", "3", "--seed", "4"]).status.success());
    // Rewrite it without CRCs, as some ROS tools write bags.
    let plain = dir.join("plain.mcap");
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&plain).unwrap());
        let opts = mcap::WriteOptions::new().profile("ros2").calculate_chunk_crcs(false).calculate_data_section_crc(false).calculate_summary_section_crc(false);
        let mut w = opts.create(file).unwrap();
        let original = std::fs::read(&bag).unwrap();
        for m in mcap::MessageStream::new(&original).unwrap() {
            w.write(&m.unwrap()).unwrap();
        }
        w.finish().unwrap();
    }
    let (with, _) = decoded(&bag, false, None).unwrap();
    let (without, _) = decoded(&plain, false, None).unwrap();
    assert_eq!(with, without);
    let out = utm(&["detect", "--device", "cpu", "-v", "--bag", s(&plain)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("plain.mcap: its writer stored no CRC for") && stderr.contains("chunks"), "{stderr}");
    let out = utm(&["detect", "--device", "cpu", "-v", "--bag", s(&bag)]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("stored no CRC"), "the simulator's bag carries every CRC");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The results bag carries a CRC for every chunk, the data section and the summary, and they verify.
#[test]
fn the_results_bag_carries_crcs_that_verify() {
    let dir = temp("results-crc");
    let (bag, out) = (dir.join("sim.mcap"), dir.join("out.mcap"));
    assert!(utm(&["simulate", "--bag", s(&bag), "--count", "2", "--seed", "6"]).status.success());
    let (_, stderr) = json_lines(&["--bag", s(&bag), "--out", s(&out)]);
    assert!(stderr.contains("2 frames"), "{stderr}");
    let bytes = std::fs::read(&out).unwrap();
    let recs = records(&bytes);
    let (data_end, body) = recs.iter().find(|r| r.0 == 0x0F).map(|r| (r.1, r.2.clone())).unwrap();
    let saved = u32::from_le_bytes(bytes[body.start..body.start + 4].try_into().unwrap());
    assert!(saved != 0 && saved == crc32fast::hash(&bytes[..data_end]), "data section CRC");
    let chunks: Vec<_> = recs.iter().filter(|r| r.0 == 0x06).collect();
    assert!(!chunks.is_empty());
    for (_, _, body) in chunks {
        let crc = u32::from_le_bytes(bytes[body.start + 24..body.start + 28].try_into().unwrap());
        assert_ne!(crc, 0, "every chunk carries its CRC");
    }
    let mut reader_opts = mcap::sans_io::LinearReaderOptions::default();
    reader_opts = reader_opts.with_validate_chunk_crcs(true).with_validate_data_section_crc(true).with_validate_summary_section_crc(true);
    let mut reader = mcap::sans_io::LinearReader::new_with_options(reader_opts);
    let mut rest = &bytes[..];
    while let Some(event) = reader.next_event() {
        match event.expect("mcap's own reader verifies every CRC") {
            mcap::sans_io::LinearReadEvent::ReadRequest(n) => {
                let n = n.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            mcap::sans_io::LinearReadEvent::Record { .. } => {}
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
