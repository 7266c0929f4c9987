//! `utm eval --size 320,480,640`: one checkpoint scored at several letterbox sizes on the same
//! frames, a row per size with its GFLOPs per frame, and mAP50:95 per condition. Far people want
//! larger inputs, close ones smaller; this is how a user picks the size for a camera and its scenes.

use std::path::Path;

use anyhow::{bail, Result};
use utm::eval::{self, ApMethod, Report};

use crate::eval::{by_name, head, values, EvalArgs};
use crate::output::emit;
use crate::scoring::{Evaluated, Scorer};

/// One size's scores: the size asked, the first frame's network input and its GFLOPs, the report
/// and (where the dataset records conditions) the report per condition.
struct Scored {
    size: u32,
    input: Option<((u32, u32), f64)>,
    report: Report,
    split: Option<Vec<(String, Report)>>,
}

/// What a comparison of sizes cannot be combined with, as one readable line.
fn check(a: &EvalArgs) -> Result<&Path> {
    let Some(data) = a.data.as_deref() else { bail!("several --size values compare sizes on --data; give one with --labels") };
    let refused = [(a.baseline.is_some(), "--baseline"), (a.plot.is_some(), "--plot"), (a.save_txt.is_some(), "--save-txt"), (a.bootstrap > 0, "--bootstrap")];
    if let Some((_, flag)) = refused.iter().find(|(on, _)| *on) {
        bail!("{flag} goes with one --size (several compare sizes on --data only)");
    }
    let mut seen = Vec::new();
    for s in &a.size {
        if seen.contains(s) {
            bail!("--size lists {s} twice");
        }
        seen.push(*s);
    }
    Ok(data)
}

fn score(scorer: &mut Scorer, size: u32, method: ApMethod) -> Result<(Scored, String)> {
    let Evaluated { results, conditions, what, input } = scorer.run(Some(size), None)?;
    let report = eval::evaluate(&results, method);
    let split = conditions.map(|c| eval::conditions::by_condition(&results, &c, method));
    Ok((Scored { size, input, report, split }, what))
}

fn input_text(input: Option<((u32, u32), f64)>) -> (String, String) {
    match input {
        Some(((w, h), g)) => (format!("{w}x{h}"), format!("{g:.2}")),
        None => ("-".into(), "-".into()),
    }
}

/// The row per size, the best size by mAP50:95 and by AP50, and mAP50:95 per condition and size.
fn text(what: &str, rows: &[Scored]) -> String {
    let mut out = format!("{what}, at {} sizes\n{:<6}{:>10}{:>8}  {}\n", rows.len(), "size", "input", "GFLOP", head());
    for r in rows {
        let (input, gflops) = input_text(r.input);
        out += &format!("{:<6}{input:>10}{gflops:>8}  {}\n", r.size, values(&r.report));
    }
    let best = |key: fn(&Report) -> f64| rows.iter().max_by(|x, y| key(&x.report).total_cmp(&key(&y.report))).map_or(0, |r| r.size);
    out += &format!("best size by mAP50:95: {}, by AP50: {}\n", best(|r| r.map50_95), best(|r| r.ap[0]));
    let Some(first) = &rows[0].split else { return out };
    out += &format!("\nmAP50:95 by condition and size (an image counts in each condition it has):\n{:<18}{:>7}", "condition", "images");
    out += &rows.iter().map(|r| format!("{:>9}", r.size)).collect::<String>();
    out += "\n";
    // "all" first, then each condition; a size lacking a condition shows NaN.
    let lines = std::iter::once(("all", rows[0].report.images, None)).chain(first.iter().map(|(n, c)| (n.as_str(), c.images, Some(n))));
    for (name, images, condition) in lines {
        out += &format!("{name:<18}{images:>7}");
        for r in rows {
            let v = match condition {
                None => r.report.map50_95,
                Some(n) => r.split.iter().flatten().find(|(m, _)| m == n).map_or(f64::NAN, |(_, c)| c.map50_95),
            };
            out += &format!("{v:>9.3}");
        }
        out += "\n";
    }
    out
}

fn json(a: &EvalArgs, what: &str, rows: &[Scored]) -> serde_json::Value {
    let sizes: Vec<_> = rows
        .iter()
        .map(|r| {
            let mut v = serde_json::json!({ "size": r.size, "report": r.report });
            if let Some(((w, h), g)) = r.input {
                v["input"] = serde_json::json!([w, h]);
                v["gflops"] = serde_json::json!(g);
            }
            if let Some(split) = &r.split {
                v["conditions"] = by_name(split.iter().map(|(n, c)| (n, c)));
            }
            v
        })
        .collect();
    serde_json::json!({ "evaluated": what, "ap_method": a.ap_method, "iou_thresholds": eval::IOU_THRESHOLDS, "sizes": sizes })
}

/// Score `a.size`'s sizes in order and print them (text or `--json`).
pub fn run(a: &EvalArgs, method: ApMethod) -> Result<()> {
    let data = check(a)?;
    let mut scorer = Scorer::open(a, data, a.weights.as_deref(), a.mc, "")?;
    let mut rows = Vec::with_capacity(a.size.len());
    let mut what = String::new();
    for &size in &a.size {
        let (scored, w) = score(&mut scorer, size, method)?;
        what = w;
        rows.push(scored);
    }
    if a.json {
        emit(&format!("{}\n", serde_json::to_string_pretty(&json(a, &what, &rows))?))
    } else {
        emit(&text(&what, &rows))
    }
}
