//! One checkpoint opened over one dataset (`utm eval --data`), then run at one or several letterbox
//! sizes: the checkpoint, the dataset, its labels, conditions and calibration are read once, and
//! what concerns them alone (the checkpoint's notice, a depth scale the frames do not share) is
//! said once, however many sizes `crate::sizes` compares.

use std::path::Path;

use anyhow::{bail, Context, Result};
use utm::eval::dataset::{ClassMap, Dataset, Item};
use utm::eval::{files, GtBox, ImageResult, PredBox};
use utm::model::ForwardOptions;
use utm::{DetectParams, Detector, Device, Frame, Mc, McOptions, NmsParams, Palette};

use crate::eval::EvalArgs;
use crate::output::progress;
use crate::weights;

/// What was evaluated: each image's result, its conditions where the dataset records them, a
/// line saying what ran, and the first frame's network input (width, height) with its GFLOPs
/// (None: no model ran, or no frame).
pub(crate) struct Evaluated {
    pub(crate) results: Vec<ImageResult>,
    pub(crate) conditions: Option<Vec<Vec<String>>>,
    pub(crate) what: String,
    pub(crate) input: Option<((u32, u32), f64)>,
}

/// The dataset `--data` names: a folder, or a data yaml's `--task` split.
fn dataset(a: &EvalArgs, data: &Path) -> Result<Dataset> {
    if data.is_dir() {
        return Ok(Dataset::folder(data)?);
    }
    if !matches!(data.extension().and_then(|e| e.to_str()), Some("yaml" | "yml")) {
        bail!("--data {}: neither a dataset folder nor a .yaml file", data.display());
    }
    Ok(Dataset::from_yaml(data, &a.task)?)
}

/// Where the dataset's radar channel was made on another depth scale than the checkpoint was
/// trained on (its `calib.json` against the checkpoint's `max_range`), or its `calib.json` cannot
/// be read, what to tell the user: the scores would not be the checkpoint's.
fn depth_scale_warning(data: &Dataset, det: &Detector) -> Option<String> {
    let path = data.calib.as_deref()?.display();
    match data.calibration() {
        Ok(calib) => det.depth_warning(&calib?).map(|w| format!("{path}, the calibration these frames' radar channel was made with: {w}")),
        Err(e) => det.max_range().map(|_| format!("{e}; the frames' depth scale was not checked against the checkpoint's")),
    }
}

/// A checkpoint (`None`: the shipped UTM) opened over a dataset, with or without test-time
/// dropout, ready to run at any size.
pub(crate) struct Scorer<'a> {
    a: &'a EvalArgs,
    dir: &'a Path,
    checkpoint: Option<&'a Path>,
    det: Detector,
    data: Dataset,
    /// Per image, its labels in the checkpoint's classes; the same at every size.
    labels: Vec<Vec<GtBox>>,
    /// Per image, its conditions, where every image's `meta/` records them.
    conditions: Option<Vec<Vec<String>>>,
    classes: ClassMap,
    palette: Palette,
    mc: Mc,
    passes: Option<McOptions>,
    /// How warnings name this checkpoint (`--baseline: `), or empty.
    role: &'a str,
}

impl<'a> Scorer<'a> {
    /// Open `checkpoint` and the dataset `dir`, saying once what concerns them; `role` names the
    /// checkpoint in warnings where two are compared (`--baseline`), else is empty.
    pub(crate) fn open(a: &'a EvalArgs, dir: &'a Path, checkpoint: Option<&'a Path>, mc: bool, role: &'a str) -> Result<Self> {
        let device: Device = a.device.parse()?;
        let mut det = Detector::open(checkpoint, device)?;
        if let Some(n) = a.threads {
            det.set_threads(n)?;
        }
        if let Some(n) = det.notice() {
            eprintln!("utm: {role}{n}");
        }
        // --samples serves whichever of --weights and --baseline runs with MC dropout.
        let mc = Mc::from_flags(mc, a.samples.filter(|_| mc), a.seed)?;
        let passes = det.mc_passes(mc)?;
        let data = dataset(a, dir)?;
        if let Some(w) = (!a.thermal_only && !a.no_radar).then(|| depth_scale_warning(&data, &det)).flatten() {
            eprintln!("utm: warning: {role}{w}");
        }
        let classes = data.class_map(&det.model().names)?;
        let labels = data.items.iter().map(|i| Ok(classes.apply(files::read_labels(&i.label)?))).collect::<Result<_>>()?;
        // Split by condition only where every image records its conditions.
        let conditions = data.items.iter().map(|i| files::read_conditions(&i.meta)).collect::<utm::Result<Vec<_>>>()?.into_iter().collect();
        let palette = a.palette.parse()?;
        Ok(Scorer { a, dir, checkpoint, det, data, labels, conditions, classes, palette, mc, passes, role })
    }

    /// Run over every frame at letterbox `size` (`None`: the checkpoint's), saving each frame's
    /// predictions under `save_txt` where given.
    pub(crate) fn run(&mut self, size: Option<u32>, save_txt: Option<&Path>) -> Result<Evaluated> {
        let a = self.a;
        if let Some(w) = self.det.size_warning(size) {
            eprintln!("utm: warning: {}{w}", self.role);
        }
        let nms = NmsParams { conf: a.conf, iou: a.iou, max_det: a.max_det };
        let params = DetectParams { nms, size, mc: self.mc, keep_raw: false, precision: a.precision.parse()? };
        if let Some(out) = save_txt {
            std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        }
        let bar = progress(self.data.items.len() as u64, "evaluating");
        let mut results = Vec::with_capacity(self.data.items.len());
        let mut input = None;
        for (Item { image, .. }, labels) in self.data.items.iter().zip(&self.labels) {
            let frame = if a.thermal_only { Frame::from_thermal_path(image, self.palette)? } else { Frame::from_path(image)? };
            let frame = if a.no_radar { frame.without_radar() } else { frame };
            let out = self.det.detect(&frame, &params)?;
            input.get_or_insert(out.letterbox.input);
            let (w, h) = (f64::from(out.letterbox.orig.0), f64::from(out.letterbox.orig.1));
            let pixels: Vec<PredBox> = out.detections.iter().map(PredBox::from).collect();
            if let Some(dir) = save_txt {
                let stem = image.file_stem().and_then(|s| s.to_str()).unwrap_or("frame");
                let path = dir.join(format!("{stem}.txt"));
                std::fs::write(&path, files::prediction_text(&pixels, w, h)).with_context(|| format!("writing {}", path.display()))?;
            }
            let preds = pixels.iter().map(|p| PredBox { bbox: [p.bbox[0] / w, p.bbox[1] / h, p.bbox[2] / w, p.bbox[3] / h], ..*p }).collect();
            results.push(ImageResult { labels: labels.clone(), preds });
            bar.inc(1);
        }
        bar.finish_and_clear();
        let input = match input {
            Some((w, h)) => Some(((w, h), self.det.model().frame_cost(h as usize, w as usize, &ForwardOptions { mc: self.passes })?.conv_flops as f64 / 1e9)),
            None => None,
        };
        Ok(Evaluated { results, conditions: self.conditions.clone(), what: self.what(), input })
    }

    /// The line saying what ran: checkpoint, dataset, dropout, backend, how frames were read.
    fn what(&self) -> String {
        let a = self.a;
        let what = match self.checkpoint {
            Some(p) => p.display().to_string(),
            None => weights::DEFAULT_NAME.to_string(),
        };
        let read = match (a.thermal_only, a.no_radar) {
            (true, _) => format!(", thermal only, palette {}", self.palette),
            (false, true) => ", radar channel emptied".to_string(),
            _ => String::new(),
        };
        let mode = match self.passes {
            Some(m) => format!("MC dropout T={} seed {}", m.samples, m.seed),
            None => "dropout off".to_string(),
        };
        let on = if self.dir.is_dir() { self.dir.display().to_string() } else { format!("{} ({} split)", self.dir.display(), a.task) };
        let scored = match self.classes {
            ClassMap::AsIs => String::new(),
            ClassMap::PersonOnly(c) => format!(", only the dataset's person boxes (its class {c})"),
        };
        format!("{what} on {on} ({mode}, {}{read}{scored})", self.det.backend_name())
    }
}
