//! Radar point clouds from the files users have: CSV (`x,y,z[,...]`, with or without a header) and
//! PCD (ASCII or binary). Points are `[x, y, z]` in the radar frame, metres; non-finite points (PCD's
//! "no return") are dropped.

use std::path::Path;

use crate::error::{Result, UtmError};

/// Read a point cloud, choosing the format from the extension (`.pcd`, otherwise CSV).
pub fn read_points(path: &Path) -> Result<Vec<[f32; 3]>> {
    let bytes = std::fs::read(path).map_err(|e| UtmError::io(path, e))?;
    parse_points(&bytes, &path.display().to_string())
}

/// A point cloud file's bytes, the format chosen by `name`'s extension (`.pcd`, otherwise CSV).
pub fn parse_points(bytes: &[u8], name: &str) -> Result<Vec<[f32; 3]>> {
    let is_pcd = Path::new(name).extension().is_some_and(|e| e.eq_ignore_ascii_case("pcd"));
    if is_pcd {
        parse_pcd(bytes, name)
    } else {
        parse_csv(bytes, name)
    }
}

fn err(path: &str, line: Option<usize>, reason: impl Into<String>) -> UtmError {
    UtmError::PointCloud { path: path.to_string(), line, reason: reason.into() }
}

fn finite(p: [f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// CSV with comma-separated columns; a first line that is not numeric is a header naming `x`, `y`,
/// `z` (any order, other columns ignored); without a header the first three columns are x, y, z.
pub fn parse_csv(bytes: &[u8], path: &str) -> Result<Vec<[f32; 3]>> {
    let text = std::str::from_utf8(bytes).map_err(|_| err(path, None, "not UTF-8 text"))?;
    let mut cols: Option<[usize; 3]> = None;
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let idx = match cols {
            Some(c) => c,
            None => {
                let numeric = fields.len() >= 3 && fields[..3].iter().all(|f| f.parse::<f32>().is_ok());
                let c = if numeric { [0, 1, 2] } else { header_columns(&fields, path, line_no)? };
                cols = Some(c);
                if !numeric {
                    continue;
                }
                c
            }
        };
        let mut p = [0.0f32; 3];
        for (k, &c) in idx.iter().enumerate() {
            let f = fields.get(c).ok_or_else(|| err(path, Some(line_no), format!("{} columns, need column {}", fields.len(), c + 1)))?;
            p[k] = f.parse().map_err(|_| err(path, Some(line_no), format!("`{f}` is not a number")))?;
        }
        if finite(p) {
            points.push(p);
        }
    }
    Ok(points)
}

fn header_columns(fields: &[&str], path: &str, line: usize) -> Result<[usize; 3]> {
    let find = |name: &str| {
        fields
            .iter()
            .position(|f| f.trim_matches('"').eq_ignore_ascii_case(name))
            .ok_or_else(|| err(path, Some(line), format!("header has no `{name}` column")))
    };
    Ok([find("x")?, find("y")?, find("z")?])
}

/// One PCD field: name, byte size, type letter (F, I, U) and count.
struct Field {
    name: String,
    size: usize,
    kind: char,
    count: usize,
}

/// PCD v0.7 with `DATA ascii` or `DATA binary` (little-endian).
pub fn parse_pcd(bytes: &[u8], path: &str) -> Result<Vec<[f32; 3]>> {
    let mut pos = 0;
    let mut line_no = 0;
    let mut kv: std::collections::HashMap<String, Vec<String>> = Default::default();
    let data_kind = loop {
        let end = bytes[pos..].iter().position(|b| *b == b'\n').map(|e| pos + e + 1).ok_or_else(|| err(path, Some(line_no + 1), "header ends before DATA"))?;
        line_no += 1;
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|_| err(path, Some(line_no), "header is not text"))?.trim();
        pos = end;
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let key = parts.next().unwrap_or_default().to_ascii_uppercase();
        let vals: Vec<String> = parts.map(str::to_string).collect();
        if key == "DATA" {
            break vals.first().cloned().unwrap_or_default();
        }
        kv.insert(key, vals);
    };
    let fields = pcd_fields(&kv, path)?;
    let n: usize = match kv.get("POINTS").and_then(|v| v.first()) {
        Some(s) => s.parse().map_err(|_| err(path, None, format!("POINTS `{s}` is not a count")))?,
        None => {
            let get = |k: &str| kv.get(k).and_then(|v| v.first()).and_then(|s| s.parse::<usize>().ok());
            get("WIDTH").zip(get("HEIGHT")).map(|(w, h)| w * h).ok_or_else(|| err(path, None, "neither POINTS nor WIDTH/HEIGHT"))?
        }
    };
    let xyz = ["x", "y", "z"].map(|c| fields.iter().position(|f| f.name == c));
    let xyz = match xyz {
        [Some(x), Some(y), Some(z)] => [x, y, z],
        _ => return Err(err(path, None, "FIELDS must include x, y and z")),
    };
    match data_kind.as_str() {
        "ascii" => pcd_ascii(&bytes[pos..], &fields, xyz, n, path, line_no),
        "binary" => pcd_binary(&bytes[pos..], &fields, xyz, n, path),
        other => Err(err(path, Some(line_no), format!("DATA `{other}` is not supported (ascii or binary)"))),
    }
}

fn pcd_fields(kv: &std::collections::HashMap<String, Vec<String>>, path: &str) -> Result<Vec<Field>> {
    let names = kv.get("FIELDS").ok_or_else(|| err(path, None, "no FIELDS line"))?;
    let nums = |key: &str, default: usize| -> Result<Vec<usize>> {
        match kv.get(key) {
            None => Ok(vec![default; names.len()]),
            Some(v) => v.iter().map(|s| s.parse().map_err(|_| err(path, None, format!("{key} `{s}` is not a number")))).collect(),
        }
    };
    let sizes = nums("SIZE", 4)?;
    let counts = nums("COUNT", 1)?;
    let types = kv.get("TYPE").cloned().unwrap_or_else(|| vec!["F".into(); names.len()]);
    if sizes.len() != names.len() || counts.len() != names.len() || types.len() != names.len() {
        return Err(err(path, None, "FIELDS, SIZE, TYPE and COUNT have different lengths"));
    }
    let mut out = Vec::new();
    for i in 0..names.len() {
        let kind = types[i].chars().next().unwrap_or('?').to_ascii_uppercase();
        let ok = matches!((kind, sizes[i]), ('F', 4 | 8) | ('I' | 'U', 1 | 2 | 4 | 8));
        if !ok || counts[i] == 0 {
            return Err(err(path, None, format!("field `{}`: TYPE {} SIZE {} COUNT {} is not supported", names[i], types[i], sizes[i], counts[i])));
        }
        out.push(Field { name: names[i].to_ascii_lowercase(), size: sizes[i], kind, count: counts[i] });
    }
    Ok(out)
}

fn pcd_ascii(body: &[u8], fields: &[Field], xyz: [usize; 3], n: usize, path: &str, line0: usize) -> Result<Vec<[f32; 3]>> {
    let text = std::str::from_utf8(body).map_err(|_| err(path, Some(line0 + 1), "ASCII data is not text"))?;
    // Column of each field's first value.
    let mut start = Vec::with_capacity(fields.len());
    let mut acc = 0;
    for f in fields {
        start.push(acc);
        acc += f.count;
    }
    let mut points = Vec::with_capacity(n);
    for (i, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate().take(n) {
        let vals: Vec<&str> = line.split_whitespace().collect();
        let line_no = line0 + 1 + i;
        if vals.len() != acc {
            return Err(err(path, Some(line_no), format!("{} values, the fields need {acc}", vals.len())));
        }
        let mut p = [0.0f32; 3];
        for k in 0..3 {
            let s = vals[start[xyz[k]]];
            p[k] = if s.eq_ignore_ascii_case("nan") { f32::NAN } else { s.parse().map_err(|_| err(path, Some(line_no), format!("`{s}` is not a number")))? };
        }
        points.push(p);
    }
    if points.len() != n {
        return Err(err(path, None, format!("POINTS says {n}, the data has {}", points.len())));
    }
    Ok(points.into_iter().filter(|p| finite(*p)).collect())
}

fn pcd_binary(body: &[u8], fields: &[Field], xyz: [usize; 3], n: usize, path: &str) -> Result<Vec<[f32; 3]>> {
    let mut offsets = Vec::with_capacity(fields.len());
    let mut record = 0;
    for f in fields {
        offsets.push(record);
        record += f.size * f.count;
    }
    let need = record.checked_mul(n).ok_or_else(|| err(path, None, "POINTS is too large"))?;
    if body.len() < need {
        return Err(err(path, None, format!("binary data holds {} bytes, {n} points of {record} bytes need {need}", body.len())));
    }
    let read = |bytes: &[u8], f: &Field| -> f32 {
        let mut b = [0u8; 8];
        b[..f.size].copy_from_slice(&bytes[..f.size]);
        match (f.kind, f.size) {
            ('F', 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            ('F', _) => f64::from_le_bytes(b) as f32,
            ('U', _) => u64::from_le_bytes(b) as f32,
            (_, s) => (i64::from_le_bytes(b) << (64 - 8 * s) >> (64 - 8 * s)) as f32,
        }
    };
    let mut points = Vec::with_capacity(n);
    for rec in body[..need].chunks_exact(record) {
        let p = xyz.map(|k| read(&rec[offsets[k]..], &fields[k]));
        if finite(p) {
            points.push(p);
        }
    }
    Ok(points)
}
