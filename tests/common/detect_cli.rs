//! `utm detect` over a sequence from the tests: its JSON Lines, and detections compared exactly
//! between the CLI's JSON and the library.

use std::process::Command;

/// `utm detect ARGS --device cpu --json`, which must succeed: its JSON lines and stderr.
pub fn json_lines(args: &[&str]) -> (Vec<serde_json::Value>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_utm")).arg("detect").args(args).args(["--device", "cpu", "--json"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "utm detect: {stderr}");
    let lines = String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).expect("one JSON object a line")).collect();
    (lines, stderr)
}

/// (class, score, box) of a JSON detection list, compared exactly with [`rows`].
pub fn rows_json(v: &serde_json::Value) -> Vec<(u64, f32, [f32; 4])> {
    let f = |d: &serde_json::Value, k: &str| d[k].as_f64().unwrap() as f32;
    v.as_array().unwrap().iter().map(|d| (d["class_id"].as_u64().unwrap(), f(d, "score"), [f(d, "x1"), f(d, "y1"), f(d, "x2"), f(d, "y2")])).collect()
}

/// (class, score, box) of a library result.
pub fn rows(d: &[utm::Detection]) -> Vec<(u64, f32, [f32; 4])> {
    d.iter().map(|d| (d.class_id as u64, d.score, [d.x1, d.y1, d.x2, d.y2])).collect()
}
