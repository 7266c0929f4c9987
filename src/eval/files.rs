//! YOLO text files: labels `class cx cy w h` and predictions `class cx cy w h conf` (as YOLOv5's
//! `--save-txt --save-conf` and `utm detect --save-txt` write them), all normalised to the image
//! size; and the folders of a dataset (`images/`, `labels/`).

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::metrics::{GtBox, PredBox};
use crate::error::{Result, UtmError};

fn bad(path: &Path, line: usize, reason: impl Into<String>) -> UtmError {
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
            return Err(bad(path, i + 1, format!("{} fields, expected {} ({want})", fields.len(), 5 + extra)));
        }
        let class = fields[0].parse::<f64>().ok().filter(|c| *c >= 0.0 && c.fract() == 0.0 && *c < 1e6);
        let class = class.ok_or_else(|| bad(path, i + 1, format!("class `{}` is not a non-negative integer", fields[0])))?;
        let mut v = [0.0f64; 5];
        for (k, f) in fields[1..].iter().enumerate() {
            v[k] = f.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| bad(path, i + 1, format!("`{f}` is not a number")))?;
        }
        let [cx, cy, w, h, conf] = v;
        if w < 0.0 || h < 0.0 {
            return Err(bad(path, i + 1, "negative box size"));
        }
        rows.push((class as usize, [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0], conf));
    }
    Ok(rows)
}

fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| UtmError::io(path, e))?;
    String::from_utf8(bytes).map_err(|_| bad(path, 0, "not UTF-8 text"))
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

/// The images of a dataset folder (`DIR/images/*.{png,jpg,jpeg,tif,tiff}`) with their label
/// files (`DIR/labels/STEM.txt`, which may be absent), in name order.
pub fn dataset_images(dir: &Path) -> Result<Vec<(PathBuf, PathBuf)>> {
    let images = stems(&dir.join("images"), &["png", "jpg", "jpeg", "tif", "tiff"])?;
    if images.is_empty() {
        return Err(bad(&dir.join("images"), 0, "no images (png, jpg, tif) in this folder"));
    }
    Ok(images.into_iter().map(|(stem, p)| (p, dir.join("labels").join(format!("{stem}.txt")))).collect())
}

/// The class index of `person` in a YOLO dataset's `DIR/data.yaml` (`names: [...]` as a flow list
/// or a block list, or a `{index: name}` map); None without a data.yaml. A data.yaml whose names
/// lack `person` is an error: its labels are of something else.
pub fn person_class(dir: &Path) -> Result<Option<usize>> {
    let path = dir.join("data.yaml");
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(None) };
    let names = yaml_names(&text).ok_or_else(|| bad(&path, 0, "no `names:` list"))?;
    match names.iter().position(|n| n == "person") {
        Some(i) => Ok(Some(i)),
        None => Err(bad(&path, 0, format!("no `person` among the names {names:?}"))),
    }
}

/// The `names` of a data.yaml, without a YAML parser: `names: [a, 'b']`, a block list of
/// `- a` lines, or a block map of `0: a` lines.
fn yaml_names(text: &str) -> Option<Vec<String>> {
    let unquote = |s: &str| s.trim().trim_matches(|c| c == '\'' || c == '"').to_string();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        let Some(rest) = line.trim_start().strip_prefix("names:") else { continue };
        let rest = rest.trim();
        if let Some(list) = rest.strip_prefix('[') {
            return Some(list.trim_end_matches(']').split(',').map(unquote).filter(|s| !s.is_empty()).collect());
        }
        let block = lines.take_while(|l| l.starts_with([' ', '\t', '-'])).map(str::trim);
        return Some(block.map(|l| l.strip_prefix('-').map(unquote).unwrap_or_else(|| unquote(l.split_once(':').map_or(l, |(_, v)| v)))).collect());
    }
    None
}

/// The conditions `utm simulate` recorded for an image of a dataset folder
/// (`DIR/meta/STEM.json`, its `"conditions"` list); None where the image has no meta file or
/// the file no such list (datasets from elsewhere).
pub fn read_conditions(dir: &Path, image: &Path) -> Result<Option<Vec<String>>> {
    let stem = image.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let path = dir.join("meta").join(format!("{stem}.json"));
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(None) };
    let meta: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(&path, e.line(), format!("not JSON: {e}")))?;
    let Some(list) = meta.get("conditions") else { return Ok(None) };
    let names = list.as_array().and_then(|a| a.iter().map(|v| v.as_str().map(str::to_string)).collect::<Option<Vec<_>>>());
    names.map(Some).ok_or_else(|| bad(&path, 0, "`conditions` is not a list of names"))
}

/// Label and prediction files paired by name: every stem found in either folder.
pub fn paired_files(labels: &Path, predictions: &Path) -> Result<Vec<(String, PathBuf, PathBuf)>> {
    let mut names: BTreeSet<String> = stems(labels, &["txt"])?.into_iter().map(|(s, _)| s).collect();
    names.extend(stems(predictions, &["txt"])?.into_iter().map(|(s, _)| s));
    if names.is_empty() {
        return Err(bad(labels, 0, "no .txt files in the label or prediction folder"));
    }
    Ok(names.into_iter().map(|n| (n.clone(), labels.join(format!("{n}.txt")), predictions.join(format!("{n}.txt")))).collect())
}

#[cfg(test)]
mod tests {
    use super::yaml_names;

    #[test]
    fn data_yaml_names_in_each_layout() {
        let want = Some(vec!["dog".to_string(), "person".to_string()]);
        assert_eq!(yaml_names("nc: 2\nnames: ['dog', 'person']\n"), want);
        assert_eq!(yaml_names("names:\n  - dog\n  - \"person\"\ntrain: x\n"), want);
        assert_eq!(yaml_names("names:\n  0: dog\n  1: person\n"), want);
        assert_eq!(yaml_names("train: ../images\n"), None);
    }
}
