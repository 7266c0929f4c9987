//! `utm detect --source DIR` and `--thermal-dir T --radar-dir R --calib C`: a recorded sequence,
//! pipelined ([`utm::Detector::run_stream`]) with a writing thread, so decoding frame N+1,
//! detecting frame N and writing frame N-1 overlap. JSON Lines (`--json`) or a line per frame on
//! stdout, annotated pictures and YOLO txt per frame, a progress bar on a terminal, and a summary
//! on stderr (frames, frames without radar, bad frames, detections, latency percentiles,
//! throughput).

use std::io::Write;
use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use utm::eval::{files, PredBox};
use utm::pre::Calibration;
use utm::seq::SeqItem;
use utm::{draw, DetectParams, Detector, StreamFrame};

use crate::output::{detection_json, detection_lines, progress};

/// What a sequence run writes.
pub struct SeqOutputs {
    pub json: bool,
    pub save_dir: Option<PathBuf>,
    pub save_txt_dir: Option<PathBuf>,
    pub skip_bad: bool,
    /// Radar pairing was asked for (`--thermal-dir`): frames without a cloud are counted.
    pub paired: bool,
}

/// What the writer counted.
#[derive(Default)]
struct Tally {
    frames: usize,
    without_radar: usize,
    bad: usize,
    detections: usize,
    latencies: Vec<Duration>,
}

type Done = (SeqItem, utm::Result<StreamFrame>);

pub fn run(det: &mut Detector, items: Vec<SeqItem>, calib: Option<Calibration>, params: &DetectParams, out: SeqOutputs) -> Result<()> {
    for dir in [&out.save_dir, &out.save_txt_dir].into_iter().flatten() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let t0 = Instant::now();
    let bar = progress(items.len() as u64, "detecting");
    let source = items.into_iter().map(move |item| {
        let frame = item.frame(calib.as_ref());
        (item, frame)
    });
    let (tx, rx) = sync_channel::<Done>(utm::stream::AHEAD);
    let is_utm = det.is_utm();
    let writer_bar = bar.clone();
    let writer = std::thread::spawn(move || write_all(rx, &out, is_utm, &writer_bar));
    for (item, result) in det.run_stream(source, params)? {
        if tx.send((item, result)).is_err() {
            break; // the writer stopped on an error: it is reported below
        }
    }
    drop(tx);
    let written = writer.join();
    bar.finish_and_clear();
    let tally = written.map_err(|_| anyhow::anyhow!("the writing thread panicked"))??;
    eprintln!("utm: {}", summary(&tally, t0.elapsed()));
    Ok(())
}

/// Write each frame's outputs in order; stop at the first bad frame unless `skip_bad`.
fn write_all(rx: Receiver<Done>, out: &SeqOutputs, is_utm: bool, bar: &indicatif::ProgressBar) -> Result<Tally> {
    let mut tally = Tally::default();
    let stdout = std::io::stdout();
    for (item, result) in rx {
        let done = match result {
            Ok(done) => done,
            Err(e) if out.skip_bad => {
                tally.bad += 1;
                bar.suspend(|| eprintln!("utm: skipped frame {}: {e}", item.name));
                bar.inc(1);
                continue;
            }
            Err(e) => return Err(anyhow::Error::new(e).context(format!("frame {}", item.name))),
        };
        let text = frame_text(&item, &done, out.json);
        let written = bar.suspend(|| stdout.lock().write_all(text.as_bytes()).and_then(|()| stdout.lock().flush()));
        if let Err(e) = written
            && e.kind() != std::io::ErrorKind::BrokenPipe
        {
            return Err(e.into());
        }
        save_files(&item, &done, out, is_utm)?;
        tally.frames += 1;
        tally.detections += done.detections.detections.len();
        tally.without_radar += usize::from(out.paired && item.radar.is_none());
        tally.latencies.push(done.started.elapsed());
        bar.inc(1);
    }
    Ok(tally)
}

/// The frame's JSON line, or its name and detections as text.
fn frame_text(item: &SeqItem, done: &StreamFrame, json: bool) -> String {
    let dets = &done.detections.detections;
    if json {
        let row = serde_json::json!({
            "frame": item.name,
            "stamp_ns": item.stamp_ns,
            "radar_stamp_ns": item.radar.as_ref().map(|(_, s)| *s),
            "detections": dets.iter().map(detection_json).collect::<Vec<_>>(),
        });
        return format!("{row}\n");
    }
    format!("{}: {}", item.name, detection_lines(dets))
}

fn save_files(item: &SeqItem, done: &StreamFrame, out: &SeqOutputs, is_utm: bool) -> Result<()> {
    let stem = std::path::Path::new(&item.name).file_stem().map_or_else(|| item.name.clone(), |s| s.to_string_lossy().into_owned());
    let dets = &done.detections.detections;
    if let Some(dir) = &out.save_dir {
        let pic = done.frame.picture();
        let mut pic = if is_utm { draw::pseudo_rgb_display(&pic) } else { pic };
        draw::annotate(&mut pic, dets);
        let path = dir.join(format!("{stem}.png"));
        pic.save(&path).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(dir) = &out.save_txt_dir {
        let (w, h) = done.detections.letterbox.orig;
        let preds: Vec<PredBox> = dets.iter().map(PredBox::from).collect();
        let path = dir.join(format!("{stem}.txt"));
        std::fs::write(&path, files::prediction_text(&preds, f64::from(w), f64::from(h))).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// `p`-th percentile (nearest rank) of sorted durations, in milliseconds.
fn percentile_ms(sorted: &[Duration], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted[rank.min(sorted.len()) - 1].as_secs_f64() * 1e3
}

fn summary(t: &Tally, wall: Duration) -> String {
    let mut lat = t.latencies.clone();
    lat.sort();
    format!(
        "{} frames ({} without radar, {} bad skipped), {} detections; latency p50 {:.1} ms, p90 {:.1} ms, p99 {:.1} ms; {:.2} frames/s",
        t.frames,
        t.without_radar,
        t.bad,
        t.detections,
        percentile_ms(&lat, 50.0),
        percentile_ms(&lat, 90.0),
        percentile_ms(&lat, 99.0),
        t.frames as f64 / wall.as_secs_f64().max(1e-9)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_take_the_nearest_rank() {
        let d: Vec<Duration> = (1..=100).map(Duration::from_millis).collect();
        assert_eq!(percentile_ms(&d, 50.0), 50.0);
        assert_eq!(percentile_ms(&d, 99.0), 99.0);
        assert_eq!(percentile_ms(&d[..1], 90.0), 1.0);
        assert_eq!(percentile_ms(&[], 50.0), 0.0);
    }
}
