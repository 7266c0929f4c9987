//! `utm detect`: one frame in, detections out (text or JSON), optionally an annotated picture,
//! an uncertainty heatmap and a dump of the tensors.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use utm::eval::{files, PredBox};
use utm::{draw, dump, DetectParams, Device, Frame, Mc, NmsParams};

use crate::output::{detection_json, detection_lines, emit};
use crate::sequence::{self, FrameId, SeqOutputs, Tag};

#[derive(Args)]
pub struct DetectArgs {
    /// Checkpoint (.safetensors state_dict with metadata; default: the shipped UTM checkpoint).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// A picture: pseudo-RGB (R radar, G = B thermal) for UTM, any photo for plain YOLOv5.
    #[arg(long, conflicts_with_all = ["thermal", "radar", "calib"])]
    image: Option<PathBuf>,
    /// Thermal frame (8- or 16-bit PNG or TIFF, or a false-colour picture: see --palette); alone,
    /// without --radar and --calib, it runs with an empty radar channel.
    #[arg(long)]
    thermal: Option<PathBuf>,
    /// Radar point cloud (CSV x,y,z[,...] or PCD).
    #[arg(long, requires_all = ["thermal", "calib"])]
    radar: Option<PathBuf>,
    /// Calibration JSON (K, T, image_size, max_range), with --thermal or --thermal-dir.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// A folder of pictures, run in name order (a sequence: --json prints JSON Lines).
    #[arg(long, conflicts_with_all = ["image", "thermal", "radar", "thermal_dir", "bag"])]
    source: Option<PathBuf>,
    /// --source: the pictures are thermal frames (read as --thermal is), run with an empty radar
    /// channel, instead of pseudo-RGB.
    #[arg(long, requires = "source")]
    thermal_only: bool,
    /// How thermal pictures' colours encode temperature: auto (a known false-colour palette when
    /// the colours fit one, else grey), white-hot, black-hot, spectra (Seek) or iron (FLIR).
    #[arg(long, default_value = "auto")]
    palette: String,
    /// A ROS 2 bag (an .mcap file or a rosbag2 folder): each thermal image paired with the radar
    /// cloud nearest by header stamp (calibration from its CameraInfo and /tf_static, or --calib).
    #[arg(long, conflicts_with_all = ["image", "thermal", "radar", "thermal_dir"])]
    bag: Option<PathBuf>,
    /// --bag: the thermal camera's topic (sensor_msgs/msg/Image: mono8, 8UC1, mono16, 16UC1).
    #[arg(long, default_value = utm::bag::DEFAULT_THERMAL_TOPIC, requires = "bag")]
    thermal_topic: String,
    /// --bag: the radar's topic (sensor_msgs/msg/PointCloud2 with float32 x, y, z).
    #[arg(long, default_value = utm::bag::DEFAULT_RADAR_TOPIC, requires = "bag")]
    radar_topic: String,
    /// --bag: the thermal camera's CameraInfo topic (default: the thermal topic's sibling
    /// camera_info, else the bag's only CameraInfo topic).
    #[arg(long, requires = "bag")]
    camera_info_topic: Option<String>,
    /// --bag: the depth in metres that maps to a full radar channel, which a bag cannot carry
    /// (default: the checkpoint's `max_range`, else 12, what the shipped weights were trained at).
    #[arg(long, requires = "bag")]
    max_range: Option<f64>,
    /// --bag: write a bag of results: the input's thermal, radar, camera-info and /tf_static
    /// messages, /utm/detections (vision_msgs/msg/Detection2DArray), /utm/annotations
    /// (foxglove_msgs/msg/ImageAnnotations) and, with --mc, /utm/uncertainty/{thermal,radar}.
    #[arg(long, requires = "bag")]
    out: Option<PathBuf>,
    /// A folder of thermal frames, each paired with the --radar-dir cloud nearest in time (stamps
    /// from index.csv or the file names; see the README).
    #[arg(long, requires_all = ["radar_dir", "calib"], conflicts_with_all = ["image", "thermal", "radar"])]
    thermal_dir: Option<PathBuf>,
    /// A folder of radar clouds (CSV or PCD) for --thermal-dir.
    #[arg(long, requires = "thermal_dir")]
    radar_dir: Option<PathBuf>,
    /// The largest time difference, in milliseconds, at which a cloud pairs with a thermal frame
    /// (frames without one run with an empty radar channel).
    #[arg(long, default_value_t = 50.0)]
    max_skew: f64,
    /// Sequences: write each frame's annotated picture into this folder (NAME.png).
    #[arg(long)]
    save_dir: Option<PathBuf>,
    /// Sequences: write each frame's detections as YOLO txt into this folder (NAME.txt).
    #[arg(long)]
    save_txt_dir: Option<PathBuf>,
    /// Sequences: go on past a frame that cannot be read (reported and counted) instead of stopping.
    #[arg(long)]
    skip_bad: bool,
    /// Confidence threshold.
    #[arg(long, default_value_t = NmsParams::DETECT.conf)]
    conf: f32,
    /// NMS IoU threshold.
    #[arg(long, default_value_t = NmsParams::DETECT.iou)]
    iou: f32,
    /// Maximum detections kept.
    #[arg(long, default_value_t = NmsParams::DETECT.max_det)]
    max_det: usize,
    /// Letterbox size for pictures, rounded up to a multiple of the stride (default: the
    /// checkpoint's training size, else 640).
    #[arg(long)]
    size: Option<u32>,
    /// Test-time Monte-Carlo dropout (UTM).
    #[arg(long)]
    mc: bool,
    /// MC passes T (default: the checkpoint's dropout_T).
    #[arg(long, requires = "mc")]
    samples: Option<usize>,
    /// Seed of the dropout masks.
    #[arg(long, default_value_t = 0, requires = "mc")]
    seed: u32,
    /// cpu (the fast CPU backend), reference (the CPU reference, the tests' oracle), gpu, or auto
    /// (a hardware GPU when there is one, else cpu).
    #[arg(long, default_value = "auto")]
    device: String,
    /// Threads of the CPU backends (default: UTM_THREADS, else the cores the process may use).
    #[arg(long)]
    threads: Option<usize>,
    /// How the GPU stores activations and weights: f32, or f16 on adapters with SHADER_F16
    /// (arithmetic stays f32; see BENCHMARKS.md for the measured differences).
    #[arg(long, default_value = "f32")]
    precision: String,
    /// Print detections as a JSON array of {x1, y1, x2, y2, score, class, name}.
    #[arg(long)]
    json: bool,
    /// Write the frame with boxes, labels and scores drawn (PNG).
    #[arg(long)]
    save: Option<PathBuf>,
    /// Write UTM's variance maps as heatmaps on one scale (PNG: thermal branch left, radar right).
    #[arg(long)]
    save_uncertainty: Option<PathBuf>,
    /// Write the detections as YOLO txt (`class cx cy w h conf`, normalised), for `utm eval --predictions`.
    #[arg(long)]
    save_txt: Option<PathBuf>,
    /// Write input, raw and (UTM) the five maps (thermal_variance, radar_variance, thermal_mean,
    /// radar_mean, fused) as safetensors.
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Print the backend and timings to stderr.
    #[arg(short, long)]
    verbose: bool,
    /// Time every GPU dispatch of the frame (timestamp queries where the adapter has them) and
    /// print them by layer and by kernel, with GFLOP/s and GB/s, to stderr.
    #[arg(long)]
    profile: bool,
}

fn frame(det: &utm::Detector, a: &DetectArgs) -> Result<Frame> {
    let palette: utm::Palette = a.palette.parse()?;
    Ok(match (&a.image, &a.thermal, &a.radar, &a.calib) {
        (Some(img), ..) => Frame::from_path(img)?,
        (None, Some(t), Some(r), Some(c)) => Frame::from_calibrated_files(t, Some(r), &checked_calibration(det, c)?, palette)?,
        (None, Some(t), None, None) => Frame::from_thermal_path(t, palette)?,
        (None, Some(_), ..) => bail!("--radar and --calib go together with --thermal (or leave both out: no radar)"),
        _ => bail!("give --image, or --thermal (with --radar and --calib, or alone)"),
    })
}

/// `--source` or `--thermal-dir`: the sequence, pipelined.
fn run_sequence(det: &mut utm::Detector, a: &DetectArgs, params: &DetectParams) -> Result<()> {
    check_sequence_flags(a)?;
    let (items, calib) = match (&a.source, &a.thermal_dir, &a.radar_dir, &a.calib) {
        (Some(dir), ..) => (utm::seq::pictures(dir)?, None),
        (None, Some(t), Some(r), Some(c)) => (utm::seq::sensor_pairs(t, r, skew_ns(a))?, Some(checked_calibration(det, c)?)),
        _ => bail!("give --source, or --thermal-dir with --radar-dir and --calib"),
    };
    let outputs = outputs(a, calib.is_some(), None, 0);
    let read = utm::seq::Reading { palette: a.palette.parse()?, thermal_only: a.thermal_only };
    let len = items.len();
    let source = items.into_iter().map(move |item| {
        let frame = item.frame(calib.as_ref(), read);
        let tag = Tag { frame: FrameId::Name(item.name), stamp_ns: item.stamp_ns, radar_stamp_ns: item.radar.map(|(_, s)| s), bag: None };
        (tag, frame)
    });
    sequence::run(det, source, len, params, outputs)?;
    Ok(())
}

/// What a sequence run writes, from the flags: `paired` when frames have radar partners to count,
/// the results bag, and the bad messages already left out.
fn outputs(a: &DetectArgs, paired: bool, bag: Option<utm::bag::BagWriter>, skipped_before: usize) -> SeqOutputs {
    SeqOutputs { json: a.json, save_dir: a.save_dir.clone(), save_txt_dir: a.save_txt_dir.clone(), skip_bad: a.skip_bad, paired, bag, mc: a.mc, skipped_before }
}

fn skew_ns(a: &DetectArgs) -> u64 {
    (a.max_skew * 1e6).round() as u64
}

/// `--bag`: the recording's thermal frames, pipelined, and the results bag.
fn run_bag(det: &mut utm::Detector, a: &DetectArgs, path: &std::path::Path, params: &DetectParams) -> Result<()> {
    check_sequence_flags(a)?;
    let max_range = a.max_range.or(det.max_range()).unwrap_or(utm::pre::calib::DEFAULT_MAX_RANGE);
    if !(max_range > 0.0 && max_range.is_finite()) {
        bail!("--max-range must be a positive number of metres");
    }
    let topics = utm::bag::Topics { thermal: a.thermal_topic.clone(), radar: a.radar_topic.clone(), camera_info: a.camera_info_topic.clone() };
    let recording = utm::bag::Recording::open(path, &topics, skew_ns(a), a.skip_bad)?;
    if a.verbose {
        for gap in recording.integrity_gaps() {
            eprintln!("utm: bag {gap}");
        }
    }
    for e in recording.skipped() {
        eprintln!("utm: skipped {e}");
    }
    let calib = match &a.calib {
        Some(c) => checked_calibration(det, c)?,
        None => depth_checked(det, recording.calibration(max_range)?),
    };
    let bag = a.out.as_deref().map(utm::bag::BagWriter::create).transpose()?;
    let outputs = outputs(a, true, bag, recording.left_out());
    let source = recording.frames(&calib).map(|(f, frame)| {
        let tag = Tag {
            frame: FrameId::Index(f.index),
            stamp_ns: f.header.as_ref().map(|h| h.stamp_ns),
            radar_stamp_ns: f.radar_stamp_ns,
            bag: Some((f.header, f.log_time)),
        };
        (tag, frame)
    });
    if let Some(mut bag) = sequence::run(det, source, recording.len(), params, outputs)? {
        recording.copy_into(&mut bag)?;
        bag.finish()?;
    }
    Ok(())
}

/// A radar given to a checkpoint that reads the thermal channel only: said once, in the library's
/// words. A bag's radar topic has a default and is not counted as given.
fn radar_unused(det: &utm::Detector, a: &DetectArgs) -> Option<String> {
    let given = [("--radar", a.radar.is_some()), ("--radar-dir", a.radar_dir.is_some())];
    let (flag, _) = given.into_iter().find(|(_, set)| *set)?;
    det.radar_warning(flag)
}

/// The calibration `--calib` names, after saying so if its depth scale is not the one the
/// checkpoint's radar channel was trained at.
fn checked_calibration(det: &utm::Detector, path: &std::path::Path) -> Result<utm::pre::Calibration> {
    Ok(depth_checked(det, utm::pre::Calibration::from_file(path)?))
}

/// `calib`, after a warning where its depth scale is not the checkpoint's.
fn depth_checked(det: &utm::Detector, calib: utm::pre::Calibration) -> utm::pre::Calibration {
    if let Some(w) = det.depth_warning(&calib) {
        eprintln!("utm: warning: {w}");
    }
    calib
}

/// What a sequence refuses: one-frame outputs, a negative skew.
fn check_sequence_flags(a: &DetectArgs) -> Result<()> {
    let single = [
        ("--save", a.save.is_some()),
        ("--save-uncertainty", a.save_uncertainty.is_some()),
        ("--save-txt", a.save_txt.is_some()),
        ("--dump", a.dump.is_some()),
        ("--profile", a.profile),
    ];
    if let Some((flag, _)) = single.iter().find(|(_, set)| *set) {
        bail!("{flag} is for one frame; a sequence takes --save-dir and --save-txt-dir");
    }
    if !(a.max_skew >= 0.0 && a.max_skew.is_finite()) {
        bail!("--max-skew must be a number of milliseconds >= 0");
    }
    Ok(())
}

pub fn run(a: DetectArgs) -> Result<()> {
    let device: Device = a.device.parse()?;
    let t0 = Instant::now();
    let mut det = utm::Detector::open(a.weights.as_deref(), device)?;
    if let Some(n) = a.threads {
        det.set_threads(n)?;
    }
    if let Some(n) = det.notice() {
        eprintln!("utm: {n}");
    }
    if let Some(w) = det.size_warning(a.size) {
        eprintln!("utm: warning: {w}");
    }
    if let Some(w) = radar_unused(&det, &a) {
        eprintln!("utm: warning: {w}");
    }
    let mc = Mc::from_flags(a.mc, a.samples, a.seed)?;
    det.mc_passes(mc)?; // --mc on a plain checkpoint fails here, before any frame is read
    let nms = NmsParams { conf: a.conf, iou: a.iou, max_det: a.max_det };
    let params = DetectParams { nms, size: a.size, mc, keep_raw: a.dump.is_some(), precision: a.precision.parse()? };
    if let Some(path) = &a.bag {
        return run_bag(&mut det, &a, path, &params);
    }
    if a.source.is_some() || a.thermal_dir.is_some() {
        return run_sequence(&mut det, &a, &params);
    }
    let for_sequences = [("--save-dir", a.save_dir.is_some()), ("--save-txt-dir", a.save_txt_dir.is_some()), ("--skip-bad", a.skip_bad)];
    if let Some((flag, _)) = for_sequences.iter().find(|(_, set)| *set) {
        bail!("{flag} is for sequences (--source, --thermal-dir or --bag)");
    }
    if a.image.is_some() && a.calib.is_some() {
        bail!("--calib goes with --thermal or --thermal-dir, not with --image");
    }
    let frame = frame(&det, &a)?;
    let t1 = Instant::now();
    let out = det.detect(&frame, &params)?;
    if a.verbose {
        eprintln!(
            "utm: {} on {}; load {:.0} ms, detect {:.0} ms, input {:?}",
            if det.is_utm() { "UTM" } else { "YOLOv5" },
            det.backend_name(),
            (t1 - t0).as_secs_f64() * 1e3,
            t1.elapsed().as_secs_f64() * 1e3,
            out.input.shape()
        );
    }
    print_detections(&out.detections, a.json)?;
    if a.profile {
        eprintln!("{}", det.profile(&frame, &params, 3)?);
    }
    if let Some(path) = &a.save_txt {
        let (w, h) = (f64::from(out.letterbox.orig.0), f64::from(out.letterbox.orig.1));
        let preds: Vec<PredBox> = out.detections.iter().map(PredBox::from).collect();
        std::fs::write(path, files::prediction_text(&preds, w, h)).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &a.save {
        let pic = frame.picture();
        let mut pic = if det.is_utm() { draw::pseudo_rgb_display(&pic) } else { pic };
        draw::annotate(&mut pic, &out.detections);
        pic.save(path).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &a.save_uncertainty {
        let u = out.uncertainty.as_ref().context("--save-uncertainty needs a UTM checkpoint")?;
        let (w, h) = (out.input.shape()[3] as u32, out.input.shape()[2] as u32);
        let pic = draw::heatmaps(&[&u.thermal_variance, &u.radar_variance], w, h);
        pic.save(path).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &a.dump {
        let raw = out.raw.as_ref().context("the decoded output was not kept")?;
        let mut tensors = vec![("input", &out.input), ("raw", raw)];
        if let Some(u) = &out.uncertainty {
            tensors.extend(u.maps().map(|(kind, map)| (kind.name(), map)));
        }
        dump::write(path, &tensors)?;
    }
    Ok(())
}

fn print_detections(dets: &[utm::Detection], json: bool) -> Result<()> {
    if json {
        let rows: Vec<serde_json::Value> = dets.iter().map(detection_json).collect();
        return emit(&format!("{}\n", serde_json::to_string_pretty(&rows)?));
    }
    emit(&detection_lines(dets))
}
