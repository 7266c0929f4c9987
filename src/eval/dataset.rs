//! The images of a dataset with their label and meta files, from a folder (`DIR/images`,
//! `DIR/labels`, `DIR/meta`, as `utm simulate` writes) or from a YOLOv5 data yaml, resolved as
//! YOLOv5 resolves it: `path` the root, `train`/`val`/`test` each a folder (searched recursively),
//! a `.txt` list of image paths (`./` meaning the list's folder) or a list of those; an image's
//! label is the path with its last `/images/` turned into `/labels/` and the extension `.txt`.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::error::{Result, UtmError};
use crate::pre::calib::Calibration;

/// The picture formats YOLOv5 lists as images and utm decodes.
const DECODED: [&str; 5] = ["png", "jpg", "jpeg", "tif", "tiff"];
/// Picture formats YOLOv5 takes that utm does not decode: listing one is an error, not a skip.
const NOT_DECODED: [&str; 4] = ["bmp", "webp", "dng", "mpo"];

/// One image of a dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// The image file.
    pub image: PathBuf,
    /// YOLO txt; may not exist (an image without people).
    pub label: PathBuf,
    /// `utm simulate`'s per-frame JSON (conditions); may not exist.
    pub meta: PathBuf,
}

/// A dataset's images and, where it names them, its classes.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The images, sorted by path.
    pub items: Vec<Item>,
    /// The `names` of its data yaml.
    pub names: Option<Vec<String>>,
    /// Where the class names came from, for messages.
    pub yaml: Option<PathBuf>,
    /// The calibration its pseudo-RGB frames' radar channel was made with, where it has one
    /// (`utm simulate` writes it), read by [`Dataset::calibration`]: a folder's `DIR/calib.json`;
    /// a data yaml's `calib.json` in its root (`path`), else beside the yaml.
    pub calib: Option<PathBuf>,
}

fn bad(path: &Path, reason: impl Into<String>) -> UtmError {
    UtmError::Dataset { path: path.display().to_string(), line: None, reason: reason.into() }
}

fn extension(p: &Path) -> Option<String> {
    p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase)
}

/// `DIR/images/X` -> `DIR/{folder}/STEM.{ext}`, as YOLOv5's `img2label_paths` maps the last `images` component.
fn sibling(image: &Path, folder: &str, ext: &str) -> PathBuf {
    let parts: Vec<_> = image.components().collect();
    let mut out = PathBuf::new();
    let last_images = parts.iter().rposition(|c| c.as_os_str() == "images").filter(|&i| i + 1 < parts.len());
    for (i, c) in parts.iter().enumerate() {
        if Some(i) == last_images {
            out.push(folder)
        } else {
            out.push(c)
        }
    }
    out.with_extension(ext)
}

impl Item {
    fn of(image: PathBuf) -> Self {
        Item { label: sibling(&image, "labels", "txt"), meta: sibling(&image, "meta", "json"), image }
    }
}

impl Dataset {
    /// A dataset folder: `DIR/images/*`, its `DIR/data.yaml` names if present.
    pub fn folder(dir: &Path) -> Result<Self> {
        let images = dir.join("images");
        let mut found = Vec::new();
        let entries = std::fs::read_dir(&images).map_err(|e| UtmError::io(&images, e))?;
        for e in entries {
            let p = e.map_err(|e| UtmError::io(&images, e))?.path();
            if p.is_file() && extension(&p).is_some_and(|x| DECODED.contains(&x.as_str())) {
                found.push(p);
            }
        }
        if found.is_empty() {
            return Err(bad(&images, "no images (png, jpg, tif) in this folder"));
        }
        found.sort();
        let yaml = dir.join("data.yaml");
        let names = if yaml.is_file() { read_yaml(&yaml)?.get("names").map(|n| names(&yaml, n)).transpose()?.flatten() } else { None };
        if yaml.is_file() && names.is_none() {
            return Err(bad(&yaml, "no `names:` list"));
        }
        let calib = Some(dir.join("calib.json")).filter(|c| c.is_file());
        Ok(Dataset { items: found.into_iter().map(Item::of).collect(), names, yaml: yaml.is_file().then_some(yaml), calib })
    }

    /// The `task` split (`train`, `val` or `test`) of a YOLOv5 data yaml.
    pub fn from_yaml(path: &Path, task: &str) -> Result<Self> {
        let doc = read_yaml(path)?;
        let root = root(path, doc.get("path"))?;
        let Some(split) = doc.get(task).filter(|v| !v.is_null()) else {
            return Err(bad(path, format!("no `{task}` split (the yaml's keys: {})", keys(&doc))));
        };
        let sources: Vec<&str> = match split {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => {
                a.iter().map(|v| v.as_str().ok_or_else(|| bad(path, format!("`{task}` lists something that is not a path")))).collect::<Result<_>>()?
            }
            _ => return Err(bad(path, format!("`{task}` is neither a path nor a list of paths"))),
        };
        let mut images = Vec::new();
        for s in sources {
            let source = root.join(s);
            if !source.exists() {
                return Err(bad(path, format!("`{task}: {s}` is {}, which does not exist", source.display())));
            }
            collect(&source, &mut images)?;
        }
        images.sort();
        images.dedup();
        if images.is_empty() {
            return Err(bad(path, format!("the `{task}` split holds no images")));
        }
        let names = doc.get("names").map(|n| names(path, n)).transpose()?.flatten();
        let beside = path.parent().unwrap_or(Path::new("")).join("calib.json");
        let calib = [root.join("calib.json"), beside].into_iter().find(|c| c.is_file());
        Ok(Dataset { items: images.into_iter().map(Item::of).collect(), names, yaml: Some(path.to_path_buf()), calib })
    }

    /// The calibration the frames' radar channel was made with (`calib`), None where the
    /// dataset has none; a `calib.json` that is not a calibration is an error naming it.
    pub fn calibration(&self) -> Result<Option<Calibration>> {
        self.calib.as_deref().map(Calibration::from_file).transpose()
    }

    /// How this dataset's label classes are scored against a checkpoint's classes `model`.
    pub fn class_map(&self, model: &[String]) -> Result<ClassMap> {
        let (Some(names), Some(yaml)) = (&self.names, &self.yaml) else { return Ok(ClassMap::AsIs) };
        if names.as_slice() == model {
            return Ok(ClassMap::AsIs);
        }
        match names.iter().position(|n| n == "person") {
            Some(i) => Ok(ClassMap::PersonOnly(i)),
            None => Err(bad(yaml, format!("no `person` among the names {names:?}, which are not the checkpoint's either"))),
        }
    }
}

/// How a dataset's label classes meet the checkpoint's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClassMap {
    /// The same classes (or the dataset names none): indices compared as they are, as YOLOv5's val.py does.
    AsIs,
    /// Other classes, among them `person` at this index: only its boxes are scored, as class 0
    /// (a person detector on a dataset that also labels dogs).
    PersonOnly(usize),
}

impl ClassMap {
    /// The labels scored, in the checkpoint's class indices.
    pub fn apply(self, labels: Vec<super::GtBox>) -> Vec<super::GtBox> {
        match self {
            ClassMap::AsIs => labels,
            ClassMap::PersonOnly(c) => labels.into_iter().filter(|l| l.class == c).map(|l| super::GtBox { class: 0, ..l }).collect(),
        }
    }
}

fn read_yaml(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).map_err(|e| UtmError::io(path, e))?;
    let doc = crate::yaml::to_json(&text).map_err(|e| bad(path, format!("not YAML: {e}")))?;
    if !doc.is_object() {
        return Err(bad(path, "not a YAML mapping of keys"));
    }
    Ok(doc)
}

fn keys(doc: &Value) -> String {
    doc.as_object().map(|m| m.keys().cloned().collect::<Vec<_>>().join(", ")).unwrap_or_default()
}

/// The dataset root: `path` (relative to the yaml's folder, then to the current folder, then to
/// the yaml folder's parent, YOLOv5's repository root for its `data/*.yaml`), else the yaml's folder.
fn root(yaml: &Path, path: Option<&Value>) -> Result<PathBuf> {
    let here = yaml.parent().map(Path::to_path_buf).unwrap_or_default();
    let Some(p) = path.filter(|v| !v.is_null()) else { return Ok(here) };
    let p = PathBuf::from(p.as_str().ok_or_else(|| bad(yaml, "`path` is not a path"))?);
    if p.is_absolute() {
        return Ok(p);
    }
    let candidates = [here.join(&p), p.clone(), here.parent().map(|up| up.join(&p)).unwrap_or_default()];
    candidates
        .into_iter()
        .find(|c| c.is_dir())
        .ok_or_else(|| bad(yaml, format!("`path: {}` is not a folder beside the yaml, here, or one level up", p.display())))
}

/// The images under `source`: a folder (recursively), or a `.txt` of image paths.
fn collect(source: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if source.is_dir() {
        return walk(source, out, 0);
    }
    if !source.is_file() {
        return Err(bad(source, "does not exist"));
    }
    if extension(source).is_some_and(|e| DECODED.contains(&e.as_str())) {
        out.push(source.to_path_buf());
        return Ok(());
    }
    let text = std::fs::read_to_string(source).map_err(|e| UtmError::io(source, e))?;
    let parent = source.parent().unwrap_or(Path::new(""));
    for (i, line) in text.lines().map(str::trim).enumerate().filter(|(_, l)| !l.is_empty()) {
        let p = match line.strip_prefix("./") {
            Some(rest) => parent.join(rest),
            None if Path::new(line).is_absolute() || Path::new(line).exists() => PathBuf::from(line),
            None => parent.join(line),
        };
        let ext = extension(&p).unwrap_or_default();
        if NOT_DECODED.contains(&ext.as_str()) {
            return Err(UtmError::Dataset {
                path: source.display().to_string(),
                line: Some(i + 1),
                reason: format!("{} is a .{ext} picture, which utm does not decode (PNG, JPEG, TIFF)", p.display()),
            });
        }
        if DECODED.contains(&ext.as_str()) {
            out.push(p);
        }
    }
    Ok(())
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) -> Result<()> {
    if depth > 32 {
        return Err(bad(dir, "folders nested deeper than 32"));
    }
    for e in std::fs::read_dir(dir).map_err(|e| UtmError::io(dir, e))? {
        let p = e.map_err(|e| UtmError::io(dir, e))?.path();
        if p.is_dir() {
            walk(&p, out, depth + 1)?;
            continue;
        }
        let ext = extension(&p).unwrap_or_default();
        if NOT_DECODED.contains(&ext.as_str()) {
            return Err(bad(&p, format!("a .{ext} picture, which utm does not decode (PNG, JPEG, TIFF)")));
        }
        if DECODED.contains(&ext.as_str()) {
            out.push(p);
        }
    }
    Ok(())
}

/// `names` as a list (`[a, b]`) or an `{index: name}` map.
fn names(path: &Path, v: &Value) -> Result<Option<Vec<String>>> {
    let text = |v: &Value| v.as_str().map(str::to_string).or_else(|| v.as_i64().map(|i| i.to_string()));
    match v {
        Value::Null => Ok(None),
        Value::Array(a) => a.iter().map(|n| text(n).ok_or_else(|| bad(path, "`names` holds something that is not a name"))).collect::<Result<_>>().map(Some),
        Value::Object(m) => {
            let mut pairs = Vec::new();
            for (k, n) in m {
                let i: usize = k.parse().map_err(|_| bad(path, format!("`names` key `{k}` is not a class index")))?;
                pairs.push((i, text(n).ok_or_else(|| bad(path, "`names` holds something that is not a name"))?));
            }
            pairs.sort();
            if pairs.iter().enumerate().any(|(i, (k, _))| i != *k) {
                return Err(bad(path, "`names` indices are not 0, 1, 2, ..."));
            }
            Ok(Some(pairs.into_iter().map(|(_, n)| n).collect()))
        }
        _ => Err(bad(path, "`names` is neither a list nor a map")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_and_meta_replace_the_last_images_folder() {
        let i = Item::of(PathBuf::from("/d/images/x/images/a.b.jpg"));
        assert_eq!(i.label, PathBuf::from("/d/images/x/labels/a.b.txt"));
        assert_eq!(i.meta, PathBuf::from("/d/images/x/meta/a.b.json"));
        assert_eq!(Item::of(PathBuf::from("d/a.png")).label, PathBuf::from("d/a.txt"));
    }
}
