//! `utm eval`: the paper's table for a checkpoint over a dataset folder (`--data`), or for saved
//! predictions against labels (`--labels` + `--predictions`); optionally the precision-recall plot,
//! bootstrap intervals (`--bootstrap`) and a paired comparison with a second checkpoint (`--baseline`);
//! several `--size`s compare input sizes on the same frames (`crate::sizes`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use utm::eval::bootstrap::{self, Difference, Interval, Paired, Spread};
use utm::eval::{self, files, ApMethod, ImageResult, Report};
use utm::NmsParams;

use crate::output::emit;
use crate::scoring::{Evaluated, Scorer};

#[derive(Args)]
pub struct EvalArgs {
    /// A dataset folder with images/ and labels/ (as `utm simulate` writes it, or real frames in
    /// YOLO layout), or a YOLOv5 data yaml (its --task split). Where the dataset's class names
    /// are not the checkpoint's, only its `person` boxes are scored, as class 0.
    #[arg(long, conflicts_with_all = ["labels", "predictions"], required_unless_present = "labels")]
    pub(crate) data: Option<PathBuf>,
    /// --data D.yaml: the split to evaluate (train, val or test), as YOLOv5's val.py --task.
    #[arg(long, default_value = "val", value_parser = ["train", "val", "test"])]
    pub(crate) task: String,
    /// Label folder (YOLO txt) to evaluate saved predictions against.
    #[arg(long, requires = "predictions")]
    pub(crate) labels: Option<PathBuf>,
    /// Prediction folder (YOLO txt with a confidence column, as `utm detect --save-txt` writes).
    #[arg(long, requires = "labels")]
    predictions: Option<PathBuf>,
    /// Checkpoint (default: the shipped UTM checkpoint).
    #[arg(long)]
    pub(crate) weights: Option<PathBuf>,
    /// Test-time MC dropout (UTM).
    #[arg(long)]
    pub(crate) mc: bool,
    /// MC passes T (default: the checkpoint's dropout_T); with --mc or --baseline-mc.
    #[arg(long)]
    pub(crate) samples: Option<usize>,
    /// Seed of the dropout masks.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u32,
    /// NMS confidence threshold.
    #[arg(long, default_value_t = NmsParams::EVAL.conf)]
    pub(crate) conf: f32,
    /// NMS IoU threshold.
    #[arg(long, default_value_t = NmsParams::EVAL.iou)]
    pub(crate) iou: f32,
    /// Maximum detections per image.
    #[arg(long, default_value_t = NmsParams::EVAL.max_det)]
    pub(crate) max_det: usize,
    /// Letterbox size (default: the checkpoint's training size, else 640). Several, comma-separated
    /// (`--size 320,480,640`): score the checkpoint at each on the same frames, a row per size with
    /// its GFLOPs per frame, and mAP50:95 per condition; which size suits a camera and its scenes.
    #[arg(long, value_delimiter = ',')]
    pub(crate) size: Vec<u32>,
    /// cpu (the fast CPU backend), reference (the CPU reference, the tests' oracle), gpu, or auto
    /// (a hardware GPU when there is one, else cpu).
    #[arg(long, default_value = "auto")]
    pub(crate) device: String,
    /// Threads of the CPU backends (default: UTM_THREADS, else the cores the process may use).
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// How the GPU stores activations and weights: f32, or f16 on adapters with SHADER_F16
    /// (arithmetic stays f32; see BENCHMARKS.md for the measured differences).
    #[arg(long, default_value = "f32")]
    pub(crate) precision: String,
    /// AP integration: coco (101-point, the default) or yolov5 (YOLOv5's trapezoid variant).
    #[arg(long, default_value = "coco")]
    pub(crate) ap_method: String,
    /// Print the report as JSON.
    #[arg(long)]
    pub(crate) json: bool,
    /// Write the precision-recall curve (PNG).
    #[arg(long)]
    pub(crate) plot: Option<PathBuf>,
    /// --data: the images are thermal frames (grey, 16-bit, or false colour: see --palette), run
    /// with an empty radar channel, instead of pseudo-RGB.
    #[arg(long, requires = "data")]
    pub(crate) thermal_only: bool,
    /// --data: empty every frame's radar channel (how UTM does when the radar returns nothing).
    #[arg(long, requires = "data")]
    pub(crate) no_radar: bool,
    /// --thermal-only: the pictures' palette (auto, white-hot, black-hot, spectra or iron).
    #[arg(long, default_value = "auto", requires = "thermal_only")]
    pub(crate) palette: String,
    /// Also write each image's predictions (YOLO txt with confidence) into this folder.
    #[arg(long, requires = "data")]
    pub(crate) save_txt: Option<PathBuf>,
    /// Resample the images this many times for 95% intervals of AP50 and mAP50:95 (percentile
    /// bootstrap, deterministic; 0: none). With --baseline the two share the resamples.
    #[arg(long, default_value_t = 0)]
    pub(crate) bootstrap: usize,
    /// --data: also run this checkpoint on the same frames, read the same way (dropout off unless
    /// --baseline-mc), and report the difference of the --weights model from it, overall and per
    /// condition.
    #[arg(long, requires = "data")]
    pub(crate) baseline: Option<PathBuf>,
    /// Run the --baseline checkpoint with test-time MC dropout (UTM; --samples and --seed as for
    /// --weights).
    #[arg(long, requires = "baseline")]
    baseline_mc: bool,
}

/// The seed of the bootstrap's draws (fixed, so the intervals of two runs can be compared).
const BOOTSTRAP_SEED: u32 = 0;

pub(crate) fn ap_method(s: &str) -> Result<ApMethod> {
    match s {
        "coco" => Ok(ApMethod::Coco101),
        "yolov5" => Ok(ApMethod::Yolov5),
        other => bail!("--ap-method `{other}` is not coco or yolov5"),
    }
}

fn run_saved(labels: &Path, predictions: &Path) -> Result<Evaluated> {
    let pairs = files::paired_files(labels, predictions)?;
    let mut results = Vec::with_capacity(pairs.len());
    for (_, l, p) in &pairs {
        results.push(ImageResult { labels: files::read_labels(l)?, preds: files::read_predictions(p)? });
    }
    Ok(Evaluated { results, conditions: None, what: format!("{} against {}", predictions.display(), labels.display()), input: None })
}

const HEAD: [&str; 12] = ["P", "R", "AP50", "AP65", "AP75", "AP95", "mAP50:95", "mF1_50", "mF1_65", "mF1_75", "mF1_95", "mmF1"];

pub(crate) fn head() -> String {
    HEAD.iter().map(|s| format!("{s:>9}")).collect()
}

pub(crate) fn values(r: &Report) -> String {
    let vals = [r.precision, r.recall, r.ap[0], r.ap[3], r.ap[5], r.ap[9], r.map50_95, r.f1[0], r.f1[3], r.f1[5], r.f1[9], r.mmf1];
    vals.iter().map(|x| format!("{x:>9.3}")).collect()
}

/// The paper's table: P, R, AP50, AP65, AP75, AP95, mAP50:95, mF1 at those IoUs, mmF1.
pub fn table(r: &Report) -> String {
    format!("{}\n{}", head(), values(r))
}

/// The same columns per condition, after the condition's name and image and label counts.
fn condition_table(overall: &Report, split: &[(String, Report)]) -> String {
    let mut out = format!("{:<18}{:>7}{:>7}{}\n", "condition", "images", "labels", head());
    for (name, r) in std::iter::once(("all", overall)).chain(split.iter().map(|(n, r)| (n.as_str(), r))) {
        out += &format!("{name:<18}{:>7}{:>7}{}\n", r.images, r.labels, values(r));
    }
    out
}

fn interval(i: &Interval) -> String {
    format!("[{:.3}, {:.3}]", i.low, i.high)
}

/// An interval of differences, signed.
fn signed(i: &Interval) -> String {
    format!("[{:+.3}, {:+.3}]", i.low, i.high)
}

/// The bootstrap line under a table.
fn spread_line(s: &Spread) -> String {
    format!("95% intervals over {} resamples of the images: AP50 {}, mAP50:95 {}\n", s.resamples, interval(&s.ap50), interval(&s.map50_95))
}

/// The comparison with the baseline.
fn difference_lines(d: Option<&Difference>, model: &Report, base: &Report) -> String {
    let mut out = format!("difference (--weights minus --baseline): AP50 {:+.3}, mAP50:95 {:+.3}\n", model.ap[0] - base.ap[0], model.map50_95 - base.map50_95);
    if let Some(d) = d {
        out += &format!(
            "paired over {} resamples: AP50 {}, mAP50:95 {}; --weights' mAP50:95 at least the baseline's in {:.1}% of them\n",
            d.resamples,
            signed(&d.ap50_interval),
            signed(&d.map50_95_interval),
            100.0 * d.share_at_least
        );
    }
    out
}

/// The baseline's run over the same frames, scored overall and per condition (where the dataset
/// records them), and (with --bootstrap) both models over the same resamples, overall and within
/// each condition.
struct Baseline {
    what: String,
    report: Report,
    paired: Option<Paired>,
    split: Option<Vec<(String, Report)>>,
    paired_split: Vec<(String, Paired)>,
}

fn baseline(a: &EvalArgs, dir: &Path, checkpoint: &Path, model: &[ImageResult], method: ApMethod) -> Result<Baseline> {
    let base = Scorer::open(a, dir, Some(checkpoint), a.baseline_mc, "--baseline: ")?.run(a.size.first().copied(), None)?;
    let report = eval::evaluate(&base.results, method);
    let paired = bootstrap::paired(model, &base.results, a.bootstrap, BOOTSTRAP_SEED, method);
    let split = base.conditions.as_ref().map(|c| eval::conditions::by_condition(&base.results, c, method));
    let paired_split = match &base.conditions {
        Some(c) => eval::conditions::paired_by_condition(model, &base.results, c, a.bootstrap, BOOTSTRAP_SEED, method),
        None => Vec::new(),
    };
    Ok(Baseline { what: base.what, report, paired, split, paired_split })
}

/// Per condition, the difference of the --weights model from the baseline in AP50 and mAP50:95,
/// with the paired interval of the latter and the share of resamples where the model is at least
/// as good (with --bootstrap).
fn condition_differences(model: &[(String, Report)], base: &Baseline) -> String {
    let Some(split) = &base.split else { return String::new() };
    let mut out = format!("\ndifference by condition (--weights minus --baseline):\n{:<18}{:>7}{:>9}{:>10}", "condition", "images", "AP50", "mAP50:95");
    if !base.paired_split.is_empty() {
        out += &format!("{:>20}{:>8}", "95% interval", "share");
    }
    out += "\n";
    for ((name, m), (_, b)) in model.iter().zip(split) {
        out += &format!("{name:<18}{:>7}{:>+9.3}{:>+10.3}", m.images, m.ap[0] - b.ap[0], m.map50_95 - b.map50_95);
        if let Some((_, p)) = base.paired_split.iter().find(|(n, _)| n == name) {
            out += &format!("{:>20}{:>7.1}%", signed(&p.difference.map50_95_interval), 100.0 * p.difference.share_at_least);
        }
        out += "\n";
    }
    out
}

/// A JSON object of values keyed by condition name, in the given order.
pub(crate) fn by_name<'a, T: serde::Serialize + 'a>(items: impl Iterator<Item = (&'a String, &'a T)>) -> serde_json::Value {
    items.map(|(name, value)| (name.clone(), serde_json::json!(value))).collect::<serde_json::Map<_, _>>().into()
}

pub fn run(a: EvalArgs) -> Result<()> {
    let method = ap_method(&a.ap_method)?;
    if a.samples.is_some() && !a.mc && !a.baseline_mc {
        bail!("--samples needs --mc or --baseline-mc");
    }
    if a.size.len() > 1 {
        return crate::sizes::run(&a, method);
    }
    let size = a.size.first().copied();
    let Evaluated { results, conditions, what, .. } = match (&a.data, &a.labels, &a.predictions) {
        (Some(d), _, _) => Scorer::open(&a, d, a.weights.as_deref(), a.mc, "")?.run(size, a.save_txt.as_deref())?,
        (None, Some(l), Some(p)) => run_saved(l, p)?,
        _ => bail!("give --data DIR, or --labels DIR with --predictions DIR"),
    };
    let curves = eval::class_curves(&results);
    let report = eval::report(&curves, &results, method);
    let split = conditions.map(|c| eval::conditions::by_condition(&results, &c, method));
    let base = match (&a.data, &a.baseline) {
        (Some(d), Some(b)) => Some(baseline(&a, d, b, &results, method)?),
        _ => None,
    };
    // With a baseline the paired resamples give this model's spread too (the same draws).
    let spread = match base.as_ref() {
        Some(b) => b.paired.map(|p| p.model),
        None => bootstrap::spread(&results, a.bootstrap, BOOTSTRAP_SEED, method),
    };
    if let Some(path) = &a.plot {
        let title = format!("precision-recall, {} images, {} labels", report.images, report.labels);
        eval::plot::pr_curve(&curves, &report, &title).save(path).with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        let mut v = serde_json::json!({ "evaluated": what, "ap_method": a.ap_method, "iou_thresholds": eval::IOU_THRESHOLDS, "report": report });
        if let Some(split) = &split {
            v["conditions"] = by_name(split.iter().map(|(name, r)| (name, r)));
        }
        if let Some(s) = &spread {
            v["bootstrap"] = serde_json::json!(s);
        }
        if let Some(b) = &base {
            let (spread, difference) = (b.paired.map(|p| p.baseline), b.paired.map(|p| p.difference));
            v["baseline"] = serde_json::json!({ "evaluated": b.what, "report": b.report, "bootstrap": spread, "difference": difference });
            if let Some(split) = &b.split {
                v["baseline"]["conditions"] = by_name(split.iter().map(|(name, r)| (name, r)));
            }
            if !b.paired_split.is_empty() {
                v["baseline"]["condition_differences"] = by_name(b.paired_split.iter().map(|(name, p)| (name, &p.difference)));
            }
        }
        emit(&format!("{}\n", serde_json::to_string_pretty(&v)?))?;
    } else {
        let counts = format!("{} images, {} labels, {} predictions", report.images, report.labels, report.predictions);
        emit(&format!("{what}\n{counts}\n{}\n", table(&report)))?;
        if let Some(s) = &spread {
            emit(&spread_line(s))?;
        }
        if let Some(split) = &split {
            emit(&format!("\nby condition (an image counts in each condition it has):\n{}", condition_table(&report, split)))?;
        }
        if let Some(b) = &base {
            emit(&format!("\nbaseline: {}\n{}\n", b.what, table(&b.report)))?;
            if let Some(p) = &b.paired {
                emit(&spread_line(&p.baseline))?;
            }
            emit(&difference_lines(b.paired.as_ref().map(|p| &p.difference), &report, &b.report))?;
            if let Some(split) = &split {
                emit(&condition_differences(split, b))?;
            }
        }
    }
    Ok(())
}
