//! YOLO text files: labels `class cx cy w h` and predictions `class cx cy w h conf` (as YOLOv5's
//! `--save-txt --save-conf` and `utm detect --save-txt` write them), all normalised to the image
//! size; and the per-image meta files of a simulated dataset.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::metrics::{GtBox, PredBox};
use crate::error::{Result, UtmError};

fn bad(path: &Path, line: Option<usize>, reason: impl Into<String>) -> UtmError {
    UtmError::Dataset { path: path.display().to_string(), line, reason: reason.into() }
}

/// Parse YOLO lines with `extra` columns after the box (0 for labels, 1 for the confidence).
fn parse_rows(text: &str, path: &Path, extra: usize) -> Result<Vec<(usize, [f64; 4], f64)>> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 5 + extra {
            let want = if extra == 0 { "class cx cy w h" } else { "class cx cy w h conf" };
            return Err(bad(path, Some(i + 1), format!("{} fields, expected {} ({want})", fields.len(), 5 + extra)));
        }
        let class = fields[0].parse::<f64>().ok().filter(|c| *c >= 0.0 && c.fract() == 0.0 && *c < 1e6);
        let class = class.ok_or_else(|| bad(path, Some(i + 1), format!("class `{}` is not a non-negative integer", fields[0])))?;
        let mut v = [0.0f64; 5];
        for (k, f) in fields[1..].iter().enumerate() {
            v[k] = f.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| bad(path, Some(i + 1), format!("`{f}` is not a number")))?;
        }
        let [cx, cy, w, h, conf] = v;
        if w < 0.0 || h < 0.0 {
            return Err(bad(path, Some(i + 1), "negative box size"));
        }
        rows.push((class as usize, [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0], conf));
    }
    Ok(rows)
}

fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| UtmError::io(path, e))?;
    String::from_utf8(bytes).map_err(|_| bad(path, None, "not UTF-8 text"))
}

/// Labels of one image (normalised xyxy); a missing file means no labels.
pub fn read_labels(path: &Path) -> Result<Vec<GtBox>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    Ok(parse_rows(&read_text(path)?, path, 0)?.into_iter().map(|(class, bbox, _)| GtBox { class, bbox }).collect())
}

/// Predictions of one image (normalised xyxy with confidence); a missing file means none.
pub fn read_predictions(path: &Path) -> Result<Vec<PredBox>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    Ok(parse_rows(&read_text(path)?, path, 1)?.into_iter().map(|(class, bbox, conf)| PredBox { class, bbox, conf }).collect())
}

/// Prediction lines for boxes in pixels of a `w` x `h` image.
pub fn prediction_text(preds: &[PredBox], w: f64, h: f64) -> String {
    let mut s = String::new();
    for p in preds {
        let [x1, y1, x2, y2] = p.bbox;
        let _ = writeln!(s, "{} {:.6} {:.6} {:.6} {:.6} {:.5}", p.class, (x1 + x2) / 2.0 / w, (y1 + y2) / 2.0 / h, (x2 - x1) / w, (y2 - y1) / h, p.conf);
    }
    s
}

fn stems(dir: &Path, exts: &[&str]) -> Result<BTreeSet<(String, PathBuf)>> {
    let entries = std::fs::read_dir(dir).map_err(|e| UtmError::io(dir, e))?;
    let mut out = BTreeSet::new();
    for e in entries {
        let p = e.map_err(|e| UtmError::io(dir, e))?.path();
        let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if let (Some(stem), Some(ext)) = (p.file_stem().and_then(|s| s.to_str()), ext)
            && exts.contains(&ext.as_str())
        {
            out.insert((stem.to_string(), p.clone()));
        }
    }
    Ok(out)
}

/// The conditions `utm simulate` recorded for an image in its meta file (the `"conditions"`
/// list of `meta/STEM.json`); None where there is no meta file or the file no such list
/// (datasets from elsewhere).
pub fn read_conditions(path: &Path) -> Result<Option<Vec<String>>> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(None) };
    let meta: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(path, Some(e.line()), format!("not JSON: {e}")))?;
    let Some(list) = meta.get("conditions") else { return Ok(None) };
    let names = list.as_array().and_then(|a| a.iter().map(|v| v.as_str().map(str::to_string)).collect::<Option<Vec<_>>>());
    names.map(Some).ok_or_else(|| bad(path, None, "`conditions` is not a list of names"))
}

/// Label and prediction files paired by name: every stem found in either folder.
pub fn paired_files(labels: &Path, predictions: &Path) -> Result<Vec<(String, PathBuf, PathBuf)>> {
    let mut names: BTreeSet<String> = stems(labels, &["txt"])?.into_iter().map(|(s, _)| s).collect();
    names.extend(stems(predictions, &["txt"])?.into_iter().map(|(s, _)| s));
    if names.is_empty() {
        return Err(bad(labels, None, "no .txt files in the label or prediction folder"));
    }
    Ok(names.into_iter().map(|n| (n.clone(), labels.join(format!("{n}.txt")), predictions.join(format!("{n}.txt")))).collect())
}
