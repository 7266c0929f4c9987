//! Evaluation the way the paper reports it (`utm eval`): the metrics of docs/model.md section 6, the
//! YOLO-format label and prediction files they are computed from, and the precision-recall plot.
//!
//! - [`metrics`]: matching, AP, F1, the table;
//! - [`dataset`]: a dataset's images, labels and classes, from a folder or a YOLOv5 data yaml;
//! - [`files`]: YOLO `class cx cy w h [conf]` text files and meta files;
//! - [`plot`]: the precision-recall curve as a PNG;
//! - [`conditions`]: the table split by the conditions a dataset records per image;
//! - [`bootstrap`]: percentile intervals over images, and paired differences between two models.

pub mod bootstrap;
pub mod conditions;
pub mod dataset;
pub mod files;
pub mod metrics;
pub mod plot;

pub use metrics::{class_curves, evaluate, mean_ap, ranked_curves, report, ApMethod, ClassCurve, GtBox, ImageResult, Matched, PredBox, Report, IOU_THRESHOLDS};
