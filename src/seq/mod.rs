//! Recorded sequences from folders: every picture of a folder in name order, or raw thermal frames
//! and radar clouds paired by time (each thermal frame takes the cloud nearest in time within a
//! maximum skew; frames without one run with an empty radar channel). [`SeqItem::frame`] makes
//! each one's [`Frame`], so a sequence feeds [`crate::Detector::run_stream`].

pub mod stamp;

use std::path::{Path, PathBuf};

use crate::error::{Result, UtmError};
use crate::pre::{Calibration, Frame, Palette};

/// Extensions of pictures and thermal frames.
const PICTURES: [&str; 5] = ["png", "jpg", "jpeg", "tif", "tiff"];
/// Extensions of radar clouds.
const CLOUDS: [&str; 2] = ["csv", "pcd"];

/// One frame of a sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SeqItem {
    /// The frame's file name.
    pub name: String,
    /// The thermal frame's (or picture's) stamp in nanoseconds, when known.
    pub stamp_ns: Option<u64>,
    /// The picture or thermal frame.
    pub path: PathBuf,
    /// The paired radar cloud and its stamp (sensor sequences; None: no cloud within the skew).
    pub radar: Option<(PathBuf, u64)>,
}

/// Files of `dir` with one of `exts` (case-insensitive), sorted by name; `index.csv` is not one.
fn files(dir: &Path, exts: &[&str]) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| UtmError::io(dir, e))?;
    let mut out = Vec::new();
    for e in entries {
        let path = e.map_err(|e| UtmError::io(dir, e))?.path();
        let ext = path.extension().and_then(|x| x.to_str()).map(str::to_ascii_lowercase);
        if path.is_file() && ext.is_some_and(|x| exts.contains(&x.as_str())) {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

fn name_of(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// Every picture of `dir` (PNG, JPEG, TIFF) in name order, stamped from `index.csv` or the name
/// where either gives one.
pub fn pictures(dir: &Path) -> Result<Vec<SeqItem>> {
    let paths = files(dir, &PICTURES)?;
    if paths.is_empty() {
        return Err(UtmError::Dataset { path: dir.display().to_string(), line: None, reason: "holds no PNG, JPEG or TIFF picture".into() });
    }
    let index = stamp::read_index(dir)?.unwrap_or_default();
    let stamp = |p: &Path| index.iter().find(|(_, q)| q == p).map(|(s, _)| *s).or_else(|| stamp::stamp_from_name(p));
    Ok(paths.into_iter().map(|p| SeqItem { name: name_of(&p), stamp_ns: stamp(&p), radar: None, path: p }).collect())
}

/// The stamped files of a sensor folder, in time order: from its `index.csv`, else every file
/// with one of `exts`, each of which must carry a stamp in its name.
fn stamped(dir: &Path, exts: &[&str]) -> Result<Vec<(u64, PathBuf)>> {
    let mut rows = match stamp::read_index(dir)? {
        Some(rows) => rows,
        None => files(dir, exts)?
            .into_iter()
            .map(|p| match stamp::stamp_from_name(&p) {
                Some(s) => Ok((s, p)),
                None => Err(UtmError::Dataset {
                    path: p.display().to_string(),
                    line: None,
                    reason: "its name carries no timestamp (S.F seconds, S_NNNNNNNNN, or 16+ digit nanoseconds) and the folder has no index.csv".into(),
                }),
            })
            .collect::<Result<_>>()?,
    };
    if rows.is_empty() {
        return Err(UtmError::Dataset { path: dir.display().to_string(), line: None, reason: format!("holds no {} file", exts.join("/")) });
    }
    rows.sort();
    Ok(rows)
}

/// Thermal frames of `thermal_dir` paired with the radar clouds of `radar_dir`: each frame takes
/// the cloud nearest in time when it lies within `max_skew_ns`.
pub fn sensor_pairs(thermal_dir: &Path, radar_dir: &Path, max_skew_ns: u64) -> Result<Vec<SeqItem>> {
    let frames = stamped(thermal_dir, &PICTURES)?;
    let clouds = stamped(radar_dir, &CLOUDS)?;
    Ok(frames
        .into_iter()
        .map(|(t, path)| {
            let radar = nearest(&clouds, t).filter(|(s, _)| s.abs_diff(t) <= max_skew_ns).map(|(s, p)| (p.clone(), *s));
            SeqItem { name: name_of(&path), stamp_ns: Some(t), path, radar }
        })
        .collect())
}

/// The entry of `sorted` (by stamp) nearest to `t` (the earlier one on a tie).
pub(crate) fn nearest<T>(sorted: &[(u64, T)], t: u64) -> Option<&(u64, T)> {
    let i = sorted.partition_point(|(s, _)| *s < t);
    let after = sorted.get(i);
    let before = i.checked_sub(1).and_then(|j| sorted.get(j));
    match (before, after) {
        (Some(b), Some(a)) => Some(if t - b.0 <= a.0 - t { b } else { a }),
        (b, a) => b.or(a),
    }
}

/// How a sequence's pictures become frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Reading {
    /// The thermal pictures' palette (colour pictures are turned back into grey through it).
    pub palette: Palette,
    /// Pictures without radar partners are thermal frames ([`Frame::from_thermal`]), not pseudo-RGB.
    pub thermal_only: bool,
}

impl SeqItem {
    /// This item's frame: the picture (pseudo-RGB, or with `read.thermal_only` a thermal frame
    /// with an empty radar channel), or the thermal frame with its paired cloud (none: an empty
    /// radar channel) projected through `calib`.
    pub fn frame(&self, calib: Option<&Calibration>, read: Reading) -> Result<Frame> {
        let Some(calib) = calib else {
            return if read.thermal_only { Frame::from_thermal_path(&self.path, read.palette) } else { Frame::from_path(&self.path) };
        };
        Frame::from_calibrated_files(&self.path, self.radar.as_ref().map(|(p, _)| p.as_path()), calib, read.palette)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_cloud_within_the_skew() {
        let clouds: Vec<(u64, PathBuf)> = [100, 200, 300].iter().map(|&s| (s, PathBuf::from(format!("{s}")))).collect();
        let at = |t| nearest(&clouds, t).map(|(s, _)| *s);
        assert_eq!(at(0), Some(100));
        assert_eq!(at(149), Some(100));
        assert_eq!(at(150), Some(100), "a tie takes the earlier cloud");
        assert_eq!(at(151), Some(200));
        assert_eq!(at(1000), Some(300));
        assert_eq!(nearest::<()>(&[], 5), None);
    }
}
