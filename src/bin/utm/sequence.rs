//! `utm detect --source DIR`, `--thermal-dir T --radar-dir R --calib C` and `--bag IN`: a recorded
//! sequence, pipelined ([`utm::Detector::run_stream`]) with a writing thread, so decoding frame
//! N+1, detecting frame N and writing frame N-1 overlap. JSON Lines (`--json`) or a line per frame
//! on stdout, annotated pictures and YOLO txt per frame, results into a bag (`--out`), a progress
//! bar on a terminal, and a summary on stderr (frames, frames without radar, bad frames,
//! detections, latency percentiles, throughput).

use std::io::Write;
use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use utm::bag::msgs::Header;
use utm::bag::{results, schemas, BagWriter};
use utm::eval::{files, PredBox};
use utm::{draw, DetectParams, Detector, Frame, StreamFrame};

use crate::output::{detection_json, detection_lines, progress};

/// The topics of results in a bag.
pub const DETECTIONS_TOPIC: &str = "/utm/detections";
pub const ANNOTATIONS_TOPIC: &str = "/utm/annotations";
pub const UNCERTAINTY_TOPICS: [&str; 2] = ["/utm/uncertainty/thermal", "/utm/uncertainty/radar"];

/// What a sequence run writes.
pub struct SeqOutputs {
    pub json: bool,
    pub save_dir: Option<PathBuf>,
    pub save_txt_dir: Option<PathBuf>,
    pub skip_bad: bool,
    /// Radar pairing was asked for (`--thermal-dir`, `--bag`): frames without a cloud are counted.
    pub paired: bool,
    /// Results bag (`--bag ... --out`), written for frames from a bag.
    pub bag: Option<BagWriter>,
    /// MC dropout is on: the variance maps go into the results bag.
    pub mc: bool,
    /// Bad messages already left out before the frames ran (clouds of a bag, a damaged end).
    pub skipped_before: usize,
}

/// What a frame is called in the output.
#[derive(Clone, Debug)]
pub enum FrameId {
    /// A file's name.
    Name(String),
    /// A bag message's index on the thermal topic.
    Index(usize),
}

/// One frame of a sequence as the writer sees it.
#[derive(Clone, Debug)]
pub struct Tag {
    pub frame: FrameId,
    pub stamp_ns: Option<u64>,
    pub radar_stamp_ns: Option<u64>,
    /// A bag's frame: the thermal image's header and log time, which its results take.
    pub bag: Option<(Option<Header>, u64)>,
}

impl Tag {
    fn stem(&self) -> String {
        match &self.frame {
            FrameId::Name(n) => std::path::Path::new(n).file_stem().map_or_else(|| n.clone(), |s| s.to_string_lossy().into_owned()),
            FrameId::Index(i) => format!("{i:06}"),
        }
    }

    fn json_id(&self) -> serde_json::Value {
        match &self.frame {
            FrameId::Name(n) => n.clone().into(),
            FrameId::Index(i) => (*i).into(),
        }
    }
}

impl std::fmt::Display for Tag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.frame {
            FrameId::Name(n) => write!(f, "{n}"),
            FrameId::Index(i) => write!(f, "{i}"),
        }
    }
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

type Done = (Tag, utm::Result<StreamFrame>);

/// Run `len` frames of `source` and write their outputs; the results bag, if any, comes back
/// unfinished (for the caller to add to and finish).
pub fn run<I>(det: &mut Detector, source: I, len: usize, params: &DetectParams, out: SeqOutputs) -> Result<Option<BagWriter>>
where
    I: Iterator<Item = (Tag, utm::Result<Frame>)> + Send + 'static,
{
    for dir in [&out.save_dir, &out.save_txt_dir].into_iter().flatten() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let t0 = Instant::now();
    let bar = progress(len as u64, "detecting");
    let (tx, rx) = sync_channel::<Done>(utm::stream::AHEAD);
    let is_utm = det.is_utm();
    let writer_bar = bar.clone();
    let writer = std::thread::spawn(move || write_all(rx, out, is_utm, &writer_bar));
    for (item, result) in det.run_stream(source, params)? {
        if tx.send((item, result)).is_err() {
            break; // the writer stopped on an error: it is reported below
        }
    }
    drop(tx);
    let written = writer.join();
    bar.finish_and_clear();
    let (tally, bag) = written.map_err(|_| anyhow::anyhow!("the writing thread panicked"))??;
    eprintln!("utm: {}", summary(&tally, t0.elapsed()));
    Ok(bag)
}

/// Write each frame's outputs in order; stop at the first bad frame unless `skip_bad`.
fn write_all(rx: Receiver<Done>, mut out: SeqOutputs, is_utm: bool, bar: &indicatif::ProgressBar) -> Result<(Tally, Option<BagWriter>)> {
    let mut tally = Tally { bad: out.skipped_before, ..Tally::default() };
    let stdout = std::io::stdout();
    for (item, result) in rx {
        let done = match result {
            Ok(done) => done,
            Err(e) if out.skip_bad => {
                tally.bad += 1;
                bar.suspend(|| eprintln!("utm: skipped frame {item}: {e}"));
                bar.inc(1);
                continue;
            }
            Err(e) => return Err(anyhow::Error::new(e).context(format!("frame {item}"))),
        };
        let text = frame_text(&item, &done, out.json);
        let written = bar.suspend(|| stdout.lock().write_all(text.as_bytes()).and_then(|()| stdout.lock().flush()));
        if let Err(e) = written
            && e.kind() != std::io::ErrorKind::BrokenPipe
        {
            return Err(e.into());
        }
        save_files(&item, &done, &out, is_utm)?;
        if let (Some(bag), Some((Some(header), log_time))) = (&mut out.bag, &item.bag) {
            write_results(bag, header, *log_time, &done, out.mc)?;
        }
        tally.frames += 1;
        tally.detections += done.detections.detections.len();
        tally.without_radar += usize::from(out.paired && item.radar_stamp_ns.is_none());
        tally.latencies.push(done.started.elapsed());
        bar.inc(1);
    }
    Ok((tally, out.bag))
}

/// A bag frame's results: its detections, their annotations, and with MC dropout the two
/// variance maps on the frame's pixels, all with the thermal image's header and log time.
fn write_results(bag: &mut BagWriter, header: &Header, log_time: u64, done: &StreamFrame, mc: bool) -> Result<()> {
    let dets = &done.detections.detections;
    bag.write(DETECTIONS_TOPIC, schemas::DETECTION2D_ARRAY, log_time, &results::write_detections(header, dets))?;
    bag.write(ANNOTATIONS_TOPIC, schemas::IMAGE_ANNOTATIONS, log_time, &results::write_annotations(header.stamp_ns, dets))?;
    if let (true, Some(u)) = (mc, &done.detections.uncertainty) {
        let lb = &done.detections.letterbox;
        for (topic, map) in UNCERTAINTY_TOPICS.iter().zip([&u.thermal_variance, &u.radar_variance]) {
            let values = results::map_on_frame(map, lb);
            bag.write(topic, schemas::IMAGE, log_time, &results::write_float_image(header, lb.orig.0, lb.orig.1, &values))?;
        }
    }
    Ok(())
}

/// The frame's JSON line, or its name and detections as text.
fn frame_text(item: &Tag, done: &StreamFrame, json: bool) -> String {
    let dets = &done.detections.detections;
    if json {
        let row = serde_json::json!({
            "frame": item.json_id(),
            "stamp_ns": item.stamp_ns,
            "radar_stamp_ns": item.radar_stamp_ns,
            "detections": dets.iter().map(detection_json).collect::<Vec<_>>(),
        });
        return format!("{row}\n");
    }
    format!("{item}: {}", detection_lines(dets))
}

fn save_files(item: &Tag, done: &StreamFrame, out: &SeqOutputs, is_utm: bool) -> Result<()> {
    let stem = item.stem();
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
