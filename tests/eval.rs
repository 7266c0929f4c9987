//! The paper's metrics (docs/model.md section 6) on hand-made cases with known answers, and on a random
//! case against tests/data/metrics_random.json, which tests/data/metrics_reference.py computed
//! independently (numpy, following YOLOv5 val's and pycocotools' own algorithms).

mod common;

use utm::eval::metrics::{match_image, ClassCurve};
use utm::eval::{evaluate, files, ApMethod, GtBox, ImageResult, PredBox};

/// Metric values are exact up to float summation order.
const METRIC_TOL: f64 = 1e-9;

fn gt(bbox: [f64; 4]) -> GtBox {
    GtBox { class: 0, bbox }
}

fn pred(bbox: [f64; 4], conf: f64) -> PredBox {
    PredBox { class: 0, bbox, conf }
}

fn close(a: f64, b: f64, what: &str) {
    assert!((a - b).abs() <= METRIC_TOL, "{what}: {a} vs {b}");
}

#[test]
fn perfect_predictions_score_one() {
    let images: Vec<ImageResult> = (0..5)
        .map(|i| {
            let b = [10.0 * i as f64, 5.0, 10.0 * i as f64 + 40.0, 90.0];
            ImageResult { labels: vec![gt(b)], preds: vec![pred(b, 0.5 + 0.1 * i as f64)] }
        })
        .collect();
    let r = evaluate(&images, ApMethod::Coco101);
    for v in r.ap.iter().chain(&r.f1).chain([&r.precision, &r.recall, &r.map50_95, &r.mmf1]) {
        close(*v, 1.0, "perfect");
    }
    // YOLOv5's trapezoid closes the curve at (1, 0): its best is 0.995.
    let y = evaluate(&images, ApMethod::Yolov5);
    close(y.map50_95, 0.995, "yolov5 perfect");
}

#[test]
fn a_missed_label_halves_recall() {
    let images =
        vec![ImageResult { labels: vec![gt([0.0, 0.0, 50.0, 50.0]), gt([100.0, 100.0, 150.0, 180.0])], preds: vec![pred([0.0, 0.0, 50.0, 50.0], 0.9)] }];
    let r = evaluate(&images, ApMethod::Coco101);
    close(r.recall, 0.5, "recall");
    close(r.precision, 1.0, "precision");
    // Recall points 0, 0.01, ..., 0.50 have precision 1; the other 50 none.
    close(r.ap[0], 51.0 / 101.0, "AP50");
    close(r.f1[0], 2.0 / 3.0, "F1");
}

#[test]
fn a_duplicate_is_a_false_positive() {
    let b = [10.0, 10.0, 60.0, 110.0];
    let preds = vec![pred(b, 0.9), pred(b, 0.8)];
    assert_eq!(match_image(&[gt(b)], &preds), vec![[true; 10], [false; 10]]);
    let r = evaluate(&[ImageResult { labels: vec![gt(b)], preds }], ApMethod::Coco101);
    close(r.ap[0], 1.0, "AP50 (the duplicate ranks after full recall)");
    close(r.precision, 1.0, "P at best F1");
}

#[test]
fn iou_thresholds_are_inclusive_and_sharp() {
    let label = [0.0, 0.0, 100.0, 100.0];
    // pred [0, 0, 100, h] has IoU h / 100 with the label.
    for (h, passes) in [(50.01, 1), (49.99, 0), (75.01, 6), (74.99, 5), (95.0, 10), (94.99, 9)] {
        let c = match_image(&[gt(label)], &[pred([0.0, 0.0, 100.0, h], 0.5)]);
        let n = c[0].iter().filter(|x| **x).count();
        assert_eq!(n, passes, "IoU {}: true at {n} thresholds, expected {passes}", h / 100.0);
        assert!(c[0][..passes].iter().all(|x| *x), "the passing thresholds are the lowest ones");
    }
}

#[test]
fn a_label_taken_twice_goes_to_the_most_confident_without_fallback() {
    // Both predictions prefer label A; A goes to the more confident one, and the other does NOT
    // fall back to B (a greedy matcher would give it B: IoU 0.695 >= 0.5).
    let a = [0.0, 0.0, 100.0, 100.0];
    let b = [20.0, 0.0, 120.0, 100.0];
    let p1 = pred([5.0, 0.0, 105.0, 100.0], 0.9); // IoU A 0.905, B 0.739
    let p2 = pred([2.0, 0.0, 102.0, 100.0], 0.8); // IoU A 0.961, B 0.695
    let c = match_image(&[gt(a), gt(b)], &[p1, p2]);
    assert!(c[0][0] && !c[1][0], "{c:?}");
    // Other classes never match.
    let other = PredBox { class: 1, ..p2 };
    assert_eq!(match_image(&[gt(a)], &[other]), vec![[false; 10]]);
}

#[test]
fn confidence_ties_keep_dataset_order() {
    let b = [0.0, 0.0, 10.0, 10.0];
    let miss = ImageResult { labels: vec![], preds: vec![pred([50.0, 50.0, 60.0, 60.0], 0.7)] };
    let hit = ImageResult { labels: vec![gt(b)], preds: vec![pred(b, 0.7)] };
    // Ranked [false positive, true positive]: precision 0 then 0.5, recall reaches 1 at 0.5.
    close(evaluate(&[miss.clone(), hit.clone()], ApMethod::Coco101).ap[0], 0.5, "FP first");
    close(evaluate(&[hit, miss], ApMethod::Coco101).ap[0], 1.0, "TP first");
}

#[test]
fn nothing_predicted_scores_zero_and_unlabelled_classes_are_ignored() {
    let images = vec![ImageResult { labels: vec![gt([0.0, 0.0, 5.0, 5.0])], preds: vec![PredBox { class: 3, bbox: [0.0, 0.0, 5.0, 5.0], conf: 0.9 }] }];
    let r = evaluate(&images, ApMethod::Coco101);
    assert_eq!((r.map50_95, r.precision, r.recall, r.mmf1), (0.0, 0.0, 0.0, 0.0));
    let curve = ClassCurve { class: 0, labels: 1, conf: vec![], tp: vec![] };
    assert_eq!(curve.best_f1(0).0, 0.0);
}

#[test]
fn random_case_matches_the_independent_reference() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/metrics_random.json");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let rows = |x: &serde_json::Value| -> Vec<Vec<f64>> { serde_json::from_value(x.clone()).unwrap() };
    let images: Vec<ImageResult> = v["images"]
        .as_array()
        .unwrap()
        .iter()
        .map(|img| ImageResult {
            labels: rows(&img["labels"]).iter().map(|l| GtBox { class: l[0] as usize, bbox: [l[1], l[2], l[3], l[4]] }).collect(),
            preds: rows(&img["preds"]).iter().map(|p| PredBox { class: p[5] as usize, bbox: [p[0], p[1], p[2], p[3]], conf: p[4] }).collect(),
        })
        .collect();
    let e = &v["expected"];
    let list = |k: &str| -> Vec<f64> { serde_json::from_value(e[k].clone()).unwrap() };
    let coco = evaluate(&images, ApMethod::Coco101);
    let yolo = evaluate(&images, ApMethod::Yolov5);
    assert!(coco.labels > 100 && coco.predictions > 150, "a case of some size: {} labels, {} predictions", coco.labels, coco.predictions);
    for t in 0..10 {
        close(coco.ap[t], list("coco")[t], &format!("COCO AP at threshold {t}"));
        close(yolo.ap[t], list("yolov5")[t], &format!("YOLOv5 AP at threshold {t}"));
        close(coco.f1[t], list("f1")[t], &format!("F1 at threshold {t}"));
    }
    close(coco.precision, e["p"].as_f64().unwrap(), "P");
    close(coco.recall, e["r"].as_f64().unwrap(), "R");
}

#[test]
fn prediction_files_round_trip_and_bad_lines_name_themselves() {
    let dir = std::env::temp_dir().join(format!("utm-eval-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = pred([64.0, 51.2, 192.0, 256.0], 0.875);
    let path = dir.join("a.txt");
    std::fs::write(&path, files::prediction_text(&[p], 640.0, 512.0)).unwrap();
    let back = files::read_predictions(&path).unwrap();
    assert_eq!(back.len(), 1);
    let expect = [0.1, 0.1, 0.3, 0.5];
    for (got, want) in back[0].bbox.iter().zip(expect) {
        assert!((got - want).abs() < 1e-6, "{:?}", back[0].bbox);
    }
    std::fs::write(&path, "0 0.5 0.5 0.1 0.1 0.9\n0 0.5 zero 0.1 0.1 0.9\n").unwrap();
    let e = files::read_predictions(&path).unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("`zero` is not a number"), "{e}");
    std::fs::write(&path, "0 0.5 0.5 0.1 0.1\n").unwrap();
    let e = files::read_predictions(&path).unwrap_err().to_string();
    assert!(e.contains("5 fields, expected 6"), "{e}");
    assert!(files::read_labels(&dir.join("missing.txt")).unwrap().is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// `utm eval --device cpu --data DIR` with `extra` arguments, as the command line runs it.
fn utm_eval(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_utm")).args(["eval", "--device", "cpu", "--data", dir.to_str().unwrap()]).args(extra).output().unwrap()
}

/// A fresh simulated split of `frames` frames of seed `seed` (plain conditions) in a temporary
/// folder named by `tag` and this process.
fn sim_split(tag: &str, frames: u64, seed: u64) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("utm-eval-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    utm::sim::dataset::write_dataset(&dir, frames, seed, &utm::sim::dataset::rig(seed), &utm::sim::Mix::default(), 2, &|| {}).unwrap();
    dir
}

/// `utm eval --data` on a simulated split: a table per condition the frames' meta files record,
/// each over exactly the images that have it; a meta file that is not JSON is an error naming it.
#[test]
fn eval_splits_the_table_by_the_conditions_in_meta() {
    let dir = sim_split("cond", 8, 55);
    let eval = |extra: &[&str]| utm_eval(&dir, extra);
    let out = eval(&["--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut want = std::collections::BTreeMap::<String, u64>::new();
    for e in std::fs::read_dir(dir.join("meta")).unwrap() {
        let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap();
        for c in meta["conditions"].as_array().unwrap() {
            *want.entry(c.as_str().unwrap().to_string()).or_default() += 1;
        }
    }
    let got: std::collections::BTreeMap<String, u64> =
        v["conditions"].as_object().unwrap().iter().map(|(k, r)| (k.clone(), r["images"].as_u64().unwrap())).collect();
    assert!(!want.is_empty());
    assert_eq!(got, want);
    assert_eq!(v["report"]["images"], 8);
    let text = eval(&[]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("by condition") && text.lines().any(|l| l.starts_with("all ") && l.contains("     8")), "{text}");
    let (name, _) = want.iter().next().unwrap();
    assert!(text.lines().any(|l| l.starts_with(name.as_str())), "{text}");
    // A damaged meta file is an error naming it, not a silently smaller table.
    let first = std::fs::read_dir(dir.join("meta")).unwrap().next().unwrap().unwrap().path();
    std::fs::write(&first, "{ not json").unwrap();
    let bad = eval(&[]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains(first.file_name().unwrap().to_str().unwrap()), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A simulated split whose `calib.json` scales depth otherwise than the checkpoint learnt gets a
/// warning naming both scales (its radar channel reaches the network at another scale); frames
/// read without their radar, or on the checkpoint's own scale, get none; an unreadable
/// `calib.json` is said, and the scores still come. It is said once for several sizes, once per
/// checkpoint with `--baseline`, and for a data yaml beside the `calib.json` too.
#[test]
fn eval_warns_when_the_frames_radar_depth_is_on_another_scale() {
    let dir = sim_split("depth", 2, 56);
    let calib = dir.join("calib.json");
    let warned = |extra: &[&str]| {
        let out = utm_eval(&dir, extra);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stderr).lines().filter(|l| l.contains("warning")).collect::<Vec<_>>().join("\n")
    };
    assert_eq!(warned(&[]), "", "the simulator's 12 m frames on the shipped 12 m checkpoint");
    let text = std::fs::read_to_string(&calib).unwrap();
    assert!(text.contains("\"max_range\": 12.0"), "{text}");
    std::fs::write(&calib, text.replace("\"max_range\": 12.0", "\"max_range\": 50.0")).unwrap();
    let w = warned(&[]);
    assert!(w.contains("calib.json") && w.contains("max_range 12 m") && w.contains("50 m"), "{w}");
    assert_eq!(warned(&["--size", "320,416"]), w, "said once however many sizes are compared");
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/weights/utm-ugf.safetensors");
    let both = warned(&["--baseline", shipped]);
    assert!(both.lines().count() == 2 && both.lines().nth(1).unwrap().contains("--baseline: "), "{both}");
    let yaml = dir.join("split.yaml");
    std::fs::write(&yaml, "val: images\nnames: [person]\n").unwrap();
    let out = utm_eval(&yaml, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && err.contains("max_range 12 m") && err.contains("50 m"), "a data yaml's calib.json beside it is read too: {err}");
    assert_eq!(warned(&["--no-radar"]), "", "an emptied radar channel has no scale");
    std::fs::write(&calib, "{ not json").unwrap();
    let w = warned(&[]);
    assert!(w.contains("calib.json") && w.contains("not checked"), "{w}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--thermal-only`: false-colour pictures in YOLO layout score as the grey pseudo-RGB frames the
/// palette turns them into, and data.yaml's `person` class is the one scored.
#[test]
fn eval_reads_real_thermal_folders_through_their_palette_and_data_yaml() {
    let base = std::env::temp_dir().join(format!("utm-eval-thermal-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let sim = base.join("sim");
    utm::sim::dataset::write_dataset(&sim, 4, 56, &utm::sim::dataset::rig(56), &utm::sim::Mix::default(), 2, &|| {}).unwrap();
    let (real, grey) = (base.join("real"), base.join("grey"));
    for d in [&real, &grey] {
        std::fs::create_dir_all(d.join("images")).unwrap();
        std::fs::create_dir_all(d.join("labels")).unwrap();
    }
    std::fs::write(real.join("data.yaml"), "nc: 2\nnames: ['dog', 'person']\n").unwrap();
    for utm::eval::dataset::Item { image, label, .. } in utm::eval::dataset::Dataset::folder(&sim).unwrap().items {
        let name = image.file_name().unwrap();
        let thermal = image::open(sim.join("thermal8").join(name)).unwrap().to_luma8();
        let colour = utm::Palette::Spectra.to_colour(&thermal);
        colour.save(real.join("images").join(name)).unwrap();
        let utm::Frame::Picture(p) = utm::Frame::from_thermal(&utm::Palette::Spectra.to_grey(&colour)) else { unreachable!() };
        p.save(grey.join("images").join(name)).unwrap();
        // Each person as class 1, plus a "dog" (class 0) that must not count.
        let rows = std::fs::read_to_string(&label).unwrap();
        let people: String = rows.lines().map(|l| format!("1 {}\n", l.split_once(' ').unwrap().1)).collect();
        std::fs::write(real.join("labels").join(label.file_name().unwrap()), format!("0 0.1 0.1 0.05 0.05\n{people}")).unwrap();
        std::fs::write(grey.join("labels").join(label.file_name().unwrap()), rows).unwrap();
    }
    let weights = concat!(env!("CARGO_MANIFEST_DIR"), "/weights/tod.safetensors");
    let eval = |dir: &std::path::Path, extra: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_utm"))
            .args(["eval", "--device", "cpu", "--json", "--weights", weights, "--data", dir.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (ok, real_json, err) = eval(&real, &["--thermal-only"]);
    assert!(ok, "{err}");
    let (ok, grey_json, err) = eval(&grey, &[]);
    assert!(ok, "{err}");
    let r: serde_json::Value = serde_json::from_str(&real_json).unwrap();
    let g: serde_json::Value = serde_json::from_str(&grey_json).unwrap();
    assert_eq!(r["report"], g["report"], "the same frames, the same people, the same scores");
    assert!(r["evaluated"].as_str().unwrap().contains("thermal only, palette auto"), "{r}");
    std::fs::write(real.join("data.yaml"), "names: [dog, cat]\n").unwrap();
    let (ok, _, err) = eval(&real, &["--thermal-only"]);
    assert!(!ok && err.contains("data.yaml") && err.contains("person"), "{err}");
    let _ = std::fs::remove_dir_all(&base);
}

/// `--bootstrap` and `--baseline` (`--baseline-mc`): intervals that hold the table's figure, a
/// baseline scored as its own evaluation scores it (overall, per condition, and with MC dropout),
/// and a checkpoint against itself differing by exactly nothing.
#[test]
fn eval_compares_two_checkpoints_on_the_same_resampled_frames() {
    let dir = sim_split("paired", 12, 57);
    let weights = |name: &str| format!("{}/weights/{name}.safetensors", env!("CARGO_MANIFEST_DIR"));
    let eval = |extra: &[&str]| {
        let out = utm_eval(&dir, extra);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let json = |extra: &[&str]| -> serde_json::Value { serde_json::from_str(&eval(&[&["--json"], extra].concat())).unwrap() };
    let (ugf, tod) = (weights("utm-ugf"), weights("tod"));
    let v = json(&["--weights", &ugf, "--no-radar", "--baseline", &tod, "--bootstrap", "40"]);
    let alone = json(&["--weights", &tod]);
    assert_eq!(v["baseline"]["report"], alone["report"], "the baseline is scored as its own evaluation scores it");
    let (m, b) = (v["report"]["map50_95"].as_f64().unwrap(), alone["report"]["map50_95"].as_f64().unwrap());
    let d = &v["baseline"]["difference"];
    assert!((d["map50_95"].as_f64().unwrap() - (m - b)).abs() < 1e-12, "{d}");
    let (low, high) = (d["map50_95_interval"]["low"].as_f64().unwrap(), d["map50_95_interval"]["high"].as_f64().unwrap());
    assert!(low <= high && d["resamples"] == 40, "{d}");
    let s = &v["bootstrap"]["map50_95"];
    assert!(s["low"].as_f64().unwrap() <= m && m <= s["high"].as_f64().unwrap(), "{s} around {m}");
    let ugf_alone = json(&["--weights", &ugf, "--no-radar"]);
    let (split, base_split) = (ugf_alone["conditions"].as_object().unwrap(), &v["baseline"]["conditions"]);
    assert!(!split.is_empty() && *base_split == alone["conditions"], "the baseline's conditions are scored as alone: {base_split}");
    for (name, r) in split {
        let d = &v["baseline"]["condition_differences"][name];
        let want = r["map50_95"].as_f64().unwrap() - alone["conditions"][name]["map50_95"].as_f64().unwrap();
        assert!((d["map50_95"].as_f64().unwrap() - want).abs() < 1e-12 && d["resamples"] == 40, "{name}: {d} against {want}");
    }
    let mc = json(&["--weights", &tod, "--baseline", &ugf, "--baseline-mc", "--samples", "2"]);
    let ugf_mc = json(&["--weights", &ugf, "--mc", "--samples", "2"]);
    assert_eq!(mc["baseline"]["report"], ugf_mc["report"], "--baseline-mc runs the baseline as --mc runs it");
    assert!(mc["baseline"]["evaluated"].as_str().unwrap().contains("MC dropout T=2"), "{}", mc["baseline"]["evaluated"]);
    let lone = std::process::Command::new(env!("CARGO_BIN_EXE_utm")).args(["eval", "--data", dir.to_str().unwrap(), "--samples", "2"]).output().unwrap();
    assert!(!lone.status.success() && String::from_utf8_lossy(&lone.stderr).contains("--samples needs --mc"), "--samples alone is refused");
    let same = json(&["--weights", &tod, "--baseline", &tod, "--bootstrap", "20"]);
    let d = &same["baseline"]["difference"];
    assert_eq!((d["map50_95"].as_f64(), d["share_at_least"].as_f64()), (Some(0.0), Some(1.0)), "{d}");
    let text = eval(&["--weights", &tod, "--baseline", &tod, "--bootstrap", "20"]);
    assert!(text.contains("baseline: ") && text.contains("paired over 20 resamples") && text.contains("100.0%"), "{text}");
    assert!(text.contains("difference by condition") && text.contains("95% interval"), "{text}");
    let plain = eval(&["--weights", &tod]);
    assert!(!plain.contains("resamples") && !plain.contains("baseline"), "nothing extra unless asked: {plain}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A YOLOv5 data yaml (`path`, a split as a folder and as a `.txt` of `./` paths, `names`)
/// scores exactly as the dataset folder it lays out, per condition too; a split it lacks is an
/// error naming the yaml's keys.
#[test]
fn eval_reads_a_yolov5_data_yaml_as_its_folder() {
    let base = std::env::temp_dir().join(format!("utm-eval-yaml-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let sim = base.join("sim");
    utm::sim::dataset::write_dataset(&sim, 5, 58, &utm::sim::dataset::rig(58), &utm::sim::Mix::default(), 2, &|| {}).unwrap();
    // YOLOv5's layout: ROOT/images/test, ROOT/labels/test, and the meta files beside them.
    let root = base.join("datasets").join("fusion");
    let mut list = String::new();
    for (from, to) in [("images", "images/test"), ("labels", "labels/test"), ("meta", "meta/test")] {
        std::fs::create_dir_all(root.join(to)).unwrap();
        for e in std::fs::read_dir(sim.join(from)).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, root.join(to).join(p.file_name().unwrap())).unwrap();
            if from == "images" {
                list += &format!("./images/test/{}\n", p.file_name().unwrap().to_str().unwrap());
            }
        }
    }
    std::fs::write(root.join("val.txt"), list).unwrap();
    let yaml = base.join("fusion.yaml");
    std::fs::write(
        &yaml,
        "# as train_fusionc.py reads it\npath: datasets/fusion\ntrain: images/train\nval: val.txt\ntest: [images/test]\nnames:\n  0: person\n",
    )
    .unwrap();
    let weights = concat!(env!("CARGO_MANIFEST_DIR"), "/weights/tod.safetensors");
    let eval = |data: &std::path::Path, extra: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_utm"))
            .args(["eval", "--device", "cpu", "--json", "--weights", weights, "--data", data.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (ok, folder, err) = eval(&sim, &[]);
    assert!(ok, "{err}");
    let folder: serde_json::Value = serde_json::from_str(&folder).unwrap();
    for task in ["test", "val"] {
        let (ok, out, err) = eval(&yaml, &["--task", task]);
        assert!(ok, "{task}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["report"], folder["report"], "{task}");
        assert_eq!(v["conditions"], folder["conditions"], "{task}: conditions from meta/test");
        assert!(v["evaluated"].as_str().unwrap().contains(&format!("({task} split)")), "{v}");
    }
    assert!(folder["report"]["labels"].as_u64().unwrap() > 0, "the frames have people");
    let (ok, _, err) = eval(&yaml, &["--task", "train"]);
    assert!(!ok && err.contains("fusion.yaml") && err.contains("does not exist"), "{err}");
    std::fs::write(&yaml, "path: datasets/fusion\nval: val.txt\n").unwrap();
    let (ok, _, err) = eval(&yaml, &["--task", "test"]);
    assert!(!ok && err.contains("no `test` split") && err.contains("val"), "{err}");
    let _ = std::fs::remove_dir_all(&base);
}

/// `--size 320,640`: each size scored as a run at that one size scores it, in the order asked,
/// with the first frame's input and GFLOPs growing with the size; what a comparison of sizes
/// cannot take (a baseline, a size twice) is refused in one line.
#[test]
fn eval_compares_sizes_on_the_same_frames() {
    let dir = sim_split("sizes", 6, 61);
    let eval = |extra: &[&str]| utm_eval(&dir, extra);
    let json = |extra: &[&str]| -> serde_json::Value {
        let out = eval(&[&["--json"], extra].concat());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let both = json(&["--size", "320,256"]);
    let sizes = both["sizes"].as_array().unwrap();
    assert_eq!(sizes.iter().map(|s| s["size"].as_u64().unwrap()).collect::<Vec<_>>(), [320, 256]);
    for s in sizes {
        let alone = json(&["--size", &s["size"].to_string()]);
        assert_eq!(s["report"], alone["report"], "size {} scores as a run at that size alone", s["size"]);
        assert_eq!(s["conditions"], alone["conditions"]);
    }
    assert_eq!(sizes[0]["input"], serde_json::json!([320, 256]), "a 640x512 frame letterboxes to 320x256");
    assert!(sizes[0]["gflops"].as_f64().unwrap() > sizes[1]["gflops"].as_f64().unwrap(), "{both}");
    let text = String::from_utf8_lossy(&eval(&["--size", "320,256"]).stdout).into_owned();
    assert!(text.contains("at 2 sizes") && text.contains("best size by mAP50:95: ") && text.contains("by condition and size"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("320 ") && l.contains("320x256")), "{text}");
    let weights = format!("{}/weights/tod.safetensors", env!("CARGO_MANIFEST_DIR"));
    for (extra, says) in
        [(vec!["--size", "320,256", "--baseline", weights.as_str()], "--baseline goes with one --size"), (vec!["--size", "320,320"], "--size lists 320 twice")]
    {
        let out = eval(&extra);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says) && err.trim().lines().count() == 1, "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--baseline`'s own warnings name it: a baseline UGF run at a size its fusion was not trained
/// for (its checkpoint does not scale the fused feature) says so prefixed `--baseline: `, and the
/// --weights checkpoint, which scales it, says nothing.
#[test]
fn eval_names_the_baseline_in_its_size_warning() {
    let dir = sim_split("basesize", 1, 57);
    let ckpt = dir.join("ugf128.safetensors");
    let bytes = common::synth::tiny_utm_with_meta("spatial_variance_self_guidence", 3, |m| {
        m.insert("imgsz".into(), "128".into());
    });
    std::fs::write(&ckpt, bytes).unwrap();
    let out = utm_eval(&dir, &["--size", "160", "--baseline", ckpt.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let warnings: Vec<_> = err.lines().filter(|l| l.contains("warning")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(warnings[0].starts_with("utm: warning: --baseline: ") && warnings[0].contains("trained at size 128"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
