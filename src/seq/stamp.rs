//! Timestamps of recorded files, in nanoseconds: from an `index.csv` beside them (`stamp,path`)
//! or from the file's name. Names carry a stamp as their last number: `S.F` (seconds with a
//! fraction, e.g. `1699999999.123456`), `S_N` (seconds and nine digits of nanoseconds, as ROS
//! tools export), or an integer of 16 or more digits (nanoseconds, e.g. `1699999999123456789`).

use std::path::{Path, PathBuf};

use crate::error::{Result, UtmError};

/// A stamp in text: integer nanoseconds (16+ digits), or seconds with a fraction.
pub fn parse_stamp(text: &str) -> Option<u64> {
    let t = text.trim();
    if let Some((s, f)) = t.split_once('.') {
        return seconds(s, f);
    }
    (t.len() >= 16 && t.bytes().all(|b| b.is_ascii_digit())).then(|| t.parse().ok()).flatten()
}

/// `S` seconds and the fraction digits `F` as nanoseconds (beyond nine digits truncated).
fn seconds(s: &str, f: &str) -> Option<u64> {
    let digits = |x: &str| !x.is_empty() && x.bytes().all(|b| b.is_ascii_digit());
    if !digits(s) || !digits(f) {
        return None;
    }
    let frac: String = f.chars().chain(std::iter::repeat('0')).take(9).collect();
    s.parse::<u64>().ok()?.checked_mul(1_000_000_000)?.checked_add(frac.parse().ok()?)
}

/// The stamp a file's name carries, if any (see the module's patterns).
pub fn stamp_from_name(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    // The last run of digits, dots and underscores that starts and ends with a digit.
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end].rfind(|c: char| !(c.is_ascii_digit() || c == '.' || c == '_')).map_or(0, |i| i + 1);
    let token = stem[start..end].trim_start_matches(['.', '_']);
    if let Some((s, n)) = token.rsplit_once('_') {
        if n.len() == 9 && !s.contains(['_', '.']) {
            return seconds(s, n);
        }
        return parse_stamp(n);
    }
    parse_stamp(token)
}

/// The `index.csv` of `dir` (header `stamp,path`, paths relative to `dir`), if there is one.
pub fn read_index(dir: &Path) -> Result<Option<Vec<(u64, PathBuf)>>> {
    let path = dir.join("index.csv");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(UtmError::io(&path, e)),
    };
    let bad = |line: usize, reason: String| UtmError::Dataset { path: path.display().to_string(), line: Some(line), reason };
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || (i == 0 && line.starts_with("stamp")) {
            continue;
        }
        let (stamp, file) = line.split_once(',').ok_or_else(|| bad(i + 1, "expected `stamp,path`".into()))?;
        let stamp = parse_stamp(stamp).ok_or_else(|| bad(i + 1, format!("`{stamp}` is not a stamp (integer nanoseconds, or seconds with a fraction)")))?;
        rows.push((stamp, dir.join(file.trim())));
    }
    Ok(Some(rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_parse_from_text_and_names() {
        assert_eq!(parse_stamp("1699999999123456789"), Some(1_699_999_999_123_456_789));
        assert_eq!(parse_stamp("1699999999.5"), Some(1_699_999_999_500_000_000));
        assert_eq!(parse_stamp("12.0000000019"), Some(12_000_000_001));
        assert_eq!(parse_stamp("12345"), None, "a short integer is a frame number, not a stamp");
        assert_eq!(parse_stamp("1.2.3"), None);
        let name = |n: &str| stamp_from_name(Path::new(n));
        assert_eq!(name("thermal_1699999999123456789.png"), Some(1_699_999_999_123_456_789));
        assert_eq!(name("1699999999.250000.png"), Some(1_699_999_999_250_000_000));
        assert_eq!(name("frame-1699999999_000000042.pcd"), Some(1_699_999_999_000_000_042));
        assert_eq!(name("000042.png"), None);
        assert_eq!(name("cloud.csv"), None);
    }
}
