//! The one typed error of the library: every failure on user input (checkpoints, images, point clouds,
//! calibrations, options) is a variant here that names what is wrong.

use thiserror::Error;

/// Everything the library can fail with. No library path panics on user input.
#[derive(Debug, Error)]
pub enum UtmError {
    /// Reading a file failed.
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },

    /// The checkpoint is not a readable safetensors file (bad header, truncated data, huge header, ...).
    #[error("checkpoint is not a valid safetensors file: {0}")]
    CheckpointFormat(String),

    /// A PyTorch `.pt` file could not be read as a checkpoint (`path` None: read from memory).
    #[error("{}PyTorch checkpoint: {error}", path.as_ref().map(|p| format!("{p}: ")).unwrap_or_default())]
    Torch {
        path: Option<String>,
        #[source]
        error: crate::checkpoint::torch::TorchError,
    },

    /// A `__metadata__` entry is missing or malformed.
    #[error("checkpoint metadata `{key}`: {reason}")]
    Metadata { key: String, reason: String },

    /// The model config (`config` metadata) describes a graph the engine cannot build.
    #[error("model config: {0}")]
    Config(String),

    /// A tensor the model needs is not in the checkpoint.
    #[error("checkpoint is missing tensor `{0}`")]
    MissingTensor(String),

    /// A tensor has the wrong shape.
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    ShapeMismatch { name: String, expected: Vec<usize>, found: Vec<usize> },

    /// A tensor has a dtype the engine does not read as weights.
    #[error("tensor `{name}` has dtype {found}, expected F32, F16 or BF16")]
    UnsupportedDtype { name: String, found: String },

    /// A weight tensor holds NaN or infinity.
    #[error("tensor `{name}` holds a non-finite value at flat index {index}")]
    NonFinite { name: String, index: usize },

    /// An input tensor or option is unusable (wrong shape, size not a multiple of 32, ...).
    #[error("invalid input: {0}")]
    Input(String),

    /// An image could not be decoded or has an unsupported layout.
    #[error("image `{path}`: {reason}")]
    Image { path: String, reason: String },

    /// A radar point cloud is malformed (`line` is 0 when the problem is not tied to a line).
    #[error("point cloud `{path}`{}: {reason}", line_suffix(*line))]
    PointCloud { path: String, line: usize, reason: String },

    /// A calibration file is malformed or physically invalid.
    #[error("calibration `{path}`: {reason}")]
    Calibration { path: String, reason: String },

    /// The requested compute backend cannot be used.
    #[error("backend unavailable: {0}")]
    Backend(String),

    /// The GPU reported an error (validation, out of memory, device lost) or a limit was exceeded.
    #[error("GPU: {0}")]
    Gpu(String),

    /// A dataset file (YOLO labels or predictions) or folder is malformed (`line` 0: not tied to a line).
    #[error("dataset `{path}`{}: {reason}", line_suffix(*line))]
    Dataset { path: String, line: usize, reason: String },

    /// A ROS 2 bag (MCAP) is unreadable, lacks a topic, or holds a message utm cannot decode:
    /// `topic` is empty and `index` None for the container itself; `index` counts the topic's
    /// messages from 0 in log-time order.
    #[error("bag `{path}`{}: {reason}", bag_place(topic, *index))]
    Bag { path: String, topic: String, index: Option<usize>, reason: String },

    /// Writing an output (dump, picture) failed.
    #[error("output `{path}`: {reason}")]
    Output { path: String, reason: String },
}

fn line_suffix(line: usize) -> String {
    if line == 0 { String::new() } else { format!(" line {line}") }
}

fn bag_place(topic: &str, index: Option<usize>) -> String {
    match (topic.is_empty(), index) {
        (true, _) => String::new(),
        (false, None) => format!(" topic {topic}"),
        (false, Some(i)) => format!(" topic {topic} message {i}"),
    }
}

/// The library's result type.
pub type Result<T> = std::result::Result<T, UtmError>;

impl UtmError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        UtmError::Io { path: path.display().to_string(), error: source }
    }
}
