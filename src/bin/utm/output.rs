//! What the commands print: stdout written in one piece (a closed pipe is not an error) and
//! progress bars on stderr.

use std::io::Write;

use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar on stderr for `n` steps of `what`.
pub fn progress(n: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(n);
    let style = ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({per_sec}, eta {eta})").expect("template");
    bar.set_style(style.progress_chars("=> "));
    bar.set_message(what.to_string());
    bar
}

/// Write to stdout; a closed pipe (`utm detect ... | head`) is not an error.
pub fn emit(text: &str) -> Result<()> {
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// One detection as `--json` prints it, keys in this order; `class` repeats `class_id` under the
/// name earlier versions printed.
pub fn detection_json(d: &utm::Detection) -> serde_json::Value {
    serde_json::json!({
        "x1": d.x1, "y1": d.y1, "x2": d.x2, "y2": d.y2,
        "score": d.score, "class_id": d.class_id, "name": d.name, "class": d.class_id,
    })
}

/// The detections as text: a count line, then one line each.
pub fn detection_lines(dets: &[utm::Detection]) -> String {
    let mut text = format!("{} detection{}\n", dets.len(), if dets.len() == 1 { "" } else { "s" });
    for d in dets {
        text += &format!("{:<14} {:.3}  [{:.1}, {:.1}, {:.1}, {:.1}]\n", d.name, d.score, d.x1, d.y1, d.x2, d.y2);
    }
    text
}
