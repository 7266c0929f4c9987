//! `utm detect`: one frame in, detections out (text or JSON), optionally an annotated picture,
//! an uncertainty heatmap and a dump of the tensors.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use utm::eval::{files, PredBox};
use utm::{draw, dump, DetectParams, Device, Frame, NmsParams};

use crate::output::emit;
use crate::weights;

#[derive(Args)]
pub struct DetectArgs {
    /// Checkpoint (.safetensors state_dict with metadata; default: the shipped UTM checkpoint).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// A picture: pseudo-RGB (R radar, G = B thermal) for UTM, any photo for plain YOLOv5.
    #[arg(long, conflicts_with_all = ["thermal", "radar", "calib"])]
    image: Option<PathBuf>,
    /// Thermal frame (8- or 16-bit PNG or TIFF).
    #[arg(long, requires_all = ["radar", "calib"])]
    thermal: Option<PathBuf>,
    /// Radar point cloud (CSV x,y,z[,...] or PCD).
    #[arg(long, requires_all = ["thermal", "calib"])]
    radar: Option<PathBuf>,
    /// Calibration JSON (K, T, image_size, max_range).
    #[arg(long, requires_all = ["thermal", "radar"])]
    calib: Option<PathBuf>,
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
    /// cpu, gpu or auto.
    #[arg(long, default_value = "auto")]
    device: String,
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
    /// Write input, raw and (UTM) main_mean, main_var, aux_mean, aux_var, fused as safetensors.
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

fn frame(a: &DetectArgs) -> Result<Frame> {
    Ok(match (&a.image, &a.thermal, &a.radar, &a.calib) {
        (Some(img), ..) => Frame::from_path(img)?,
        (None, Some(t), Some(r), Some(c)) => Frame::from_sensor_files(t, r, c)?,
        _ => bail!("give --image, or --thermal with --radar and --calib"),
    })
}

pub fn run(a: DetectArgs) -> Result<()> {
    let device: Device = a.device.parse()?;
    let t0 = Instant::now();
    let mut det = weights::detector(a.weights.as_deref(), device)?;
    if let Some(n) = det.notice() {
        eprintln!("utm: {n}");
    }
    if let Some(w) = det.size_warning(a.size) {
        eprintln!("utm: warning: {w}");
    }
    let frame = frame(&a)?;
    let mc = if a.mc { Some(det.mc_options(a.samples, a.seed)?) } else { None };
    let nms = NmsParams { conf: a.conf, iou: a.iou, max_det: a.max_det };
    let params = DetectParams { nms, size: a.size, mc, keep_raw: a.dump.is_some(), precision: a.precision.parse()? };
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
        let pic = draw::heatmaps(&[&u.main_var, &u.aux_var], w, h);
        pic.save(path).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &a.dump {
        let raw = out.raw.as_ref().context("the decoded output was not kept")?;
        let mut tensors = vec![("input", &out.input), ("raw", raw)];
        if let Some(u) = &out.uncertainty {
            tensors.extend([
                ("main_mean", &u.main_mean),
                ("main_var", &u.main_var),
                ("aux_mean", &u.aux_mean),
                ("aux_var", &u.aux_var),
                ("fused", &u.fused),
            ]);
        }
        dump::write(path, &tensors)?;
    }
    Ok(())
}

fn print_detections(dets: &[utm::Detection], json: bool) -> Result<()> {
    if json {
        let rows: Vec<serde_json::Value> = dets
            .iter()
            .map(|d| {
                serde_json::json!({
                    "x1": d.x1, "y1": d.y1, "x2": d.x2, "y2": d.y2,
                    "score": d.score, "class": d.class, "name": d.name,
                })
            })
            .collect();
        return emit(&format!("{}\n", serde_json::to_string_pretty(&rows)?));
    }
    let mut text = format!("{} detection{}\n", dets.len(), if dets.len() == 1 { "" } else { "s" });
    for d in dets {
        text += &format!("{:<14} {:.3}  [{:.1}, {:.1}, {:.1}, {:.1}]\n", d.name, d.score, d.x1, d.y1, d.x2, d.y2);
    }
    emit(&text)
}
