//! Pipelined detection over a sequence of frames ([`Detector::run_stream`]): a preparing thread
//! pulls the next frames from the source (decoding files, projecting radar clouds) and letterboxes
//! them while the detector runs the current one, at most [`AHEAD`] frames ahead; results come back
//! in the source's order. On a GPU the host's decoding overlaps the device's compute; on the CPU
//! reference the preparing thread shares the cores with the model.

use std::sync::mpsc::{sync_channel, Receiver};
use std::thread::JoinHandle;
use web_time::Instant;

use crate::detector::{DetectParams, Detections, Detector};
use crate::error::{Result, UtmError};
use crate::pre::{Frame, Prepared};

/// Frames prepared ahead of the one the detector runs: one (double buffering: the next frame is
/// made while the current one runs, and handed over when it is done). More would only add
/// latency when the source is faster than the detector.
pub const AHEAD: usize = 1;

/// One frame's result in a stream.
#[derive(Debug)]
pub struct StreamFrame {
    /// The frame as the source gave it (for drawing the detections on it).
    pub frame: Frame,
    /// What the detector found on it.
    pub detections: Detections,
    /// When the source began making this frame: `started.elapsed()` is its latency so far.
    pub started: Instant,
}

type Ready<T> = (T, Instant, Result<(Frame, Prepared)>);

/// The iterator [`Detector::run_stream`] returns: `(tag, result)` per source item, in order.
pub struct Stream<'d, T> {
    det: &'d mut Detector,
    params: DetectParams,
    ready: Option<Receiver<Ready<T>>>,
    worker: Option<JoinHandle<()>>,
}

impl Detector {
    /// Detect on every frame of `frames`, pipelined: items are `(tag, frame)` where the tag is
    /// anything the caller wants back with the result (a name, a timestamp), and the frame an
    /// error where the source could not make it (that item's result is then that error, and the
    /// stream goes on). The source runs on its own thread, so reading and decoding files inside
    /// it overlaps detection. An error only when no thread can be started.
    ///
    /// ```no_run
    /// use utm::{DetectParams, Detector, Device, Frame};
    /// let mut det = Detector::shipped(Device::Auto)?;
    /// let files = vec!["a.png", "b.png"];
    /// let frames = files.into_iter().map(|f| (f, Frame::from_path(f.as_ref())));
    /// for (name, result) in det.run_stream(frames, &DetectParams::default())? {
    ///     println!("{name}: {} people", result?.detections.detections.len());
    /// }
    /// # Ok::<(), utm::UtmError>(())
    /// ```
    pub fn run_stream<T, I>(&mut self, frames: I, params: &DetectParams) -> Result<Stream<'_, T>>
    where
        T: Send + 'static,
        I: IntoIterator<Item = (T, Result<Frame>)>,
        I::IntoIter: Send + 'static,
    {
        let spec = self.input_spec();
        let size = params.size;
        // A rendezvous channel: the prepared frame waits in the thread's hand, no queue behind it.
        let (tx, rx) = sync_channel::<Ready<T>>(AHEAD - 1);
        let mut source = frames.into_iter();
        let worker = std::thread::Builder::new().name("utm-prepare".into()).spawn(move || {
            loop {
                let started = Instant::now();
                let Some((tag, frame)) = source.next() else { break };
                let prepared = frame.and_then(|f| spec.prepare(&f, size).map(|p| (f, p)));
                if tx.send((tag, started, prepared)).is_err() {
                    break; // the stream was dropped
                }
            }
        });
        let worker = worker.map_err(|e| UtmError::Backend(format!("cannot start the frame-preparing thread: {e}")))?;
        Ok(Stream { det: self, params: *params, ready: Some(rx), worker: Some(worker) })
    }
}

impl<T> Iterator for Stream<'_, T> {
    type Item = (T, Result<StreamFrame>);

    fn next(&mut self) -> Option<Self::Item> {
        match self.ready.as_ref()?.recv() {
            Ok((tag, started, Ok((frame, prepared)))) => {
                let result = self.det.detect_prepared(prepared, &self.params).map(|detections| StreamFrame { frame, detections, started });
                Some((tag, result))
            }
            Ok((tag, _, Err(e))) => Some((tag, Err(e))),
            Err(_) => {
                // The source is exhausted, or panicked: its panic is the caller's, as if it ran here.
                self.ready = None;
                if let Some(Err(panic)) = self.worker.take().map(JoinHandle::join) {
                    std::panic::resume_unwind(panic);
                }
                None
            }
        }
    }
}

impl<T> Drop for Stream<'_, T> {
    fn drop(&mut self) {
        self.ready = None; // a worker waiting to hand over a frame stops
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}
