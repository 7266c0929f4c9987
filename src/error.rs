//! The one typed error of the library: every failure on user input (checkpoints, images, point
//! clouds, calibrations, recordings, settings) is a variant here that names what is wrong, and a
//! broken invariant of the library itself is [`UtmError::Internal`], never a panic.

use thiserror::Error;

/// Everything the library can fail with. No library path panics on user input.
#[derive(Debug, Error)]
pub enum UtmError {
    /// Reading a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file, as displayed.
        path: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },

    /// The checkpoint is not a readable safetensors file (bad header, truncated data, huge header, ...).
    #[error("checkpoint is not a valid safetensors file: {0}")]
    CheckpointFormat(String),

    /// A PyTorch `.pt` file could not be read as a checkpoint (`path` None: read from memory).
    #[error("{}PyTorch checkpoint: {error}", path.as_ref().map(|p| format!("{p}: ")).unwrap_or_default())]
    Torch {
        /// The `.pt` file; `None` when it was read from memory.
        path: Option<String>,
        /// What is wrong with it.
        #[source]
        error: crate::checkpoint::torch::TorchError,
    },

    /// A `__metadata__` entry is missing or malformed.
    #[error("checkpoint metadata `{key}`: {reason}")]
    Metadata {
        /// The `__metadata__` key.
        key: String,
        /// What is wrong with it.
        reason: String,
    },

    /// The model config (`config` metadata) describes a graph the engine cannot build; `layer`
    /// is the yaml row at fault, where there is one.
    #[error("model config{}: {reason}", layer.map(|l| format!(" layer {l}")).unwrap_or_default())]
    Config {
        /// The 0-based layer (yaml row) at fault; `None`: the graph as a whole.
        layer: Option<usize>,
        /// What is wrong.
        reason: String,
    },

    /// A tensor the model needs is not in the checkpoint.
    #[error("checkpoint is missing tensor `{0}`")]
    MissingTensor(String),

    /// A tensor has the wrong shape.
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    ShapeMismatch {
        /// The tensor's checkpoint key.
        name: String,
        /// The shape the model expects.
        expected: Vec<usize>,
        /// The shape the checkpoint holds.
        found: Vec<usize>,
    },

    /// A tensor has a dtype the engine does not read as weights.
    #[error("tensor `{name}` has dtype {found}, expected F32, F16 or BF16")]
    UnsupportedDtype {
        /// The tensor's checkpoint key.
        name: String,
        /// The dtype it has, as safetensors names it.
        found: String,
    },

    /// A weight tensor holds NaN or infinity.
    #[error("tensor `{name}` holds a non-finite value at flat index {index}")]
    NonFinite {
        /// The tensor's checkpoint key.
        name: String,
        /// Flat (row-major) index of the first non-finite element.
        index: usize,
    },

    /// A setting is out of its range or not one of its values (`name` as the front ends spell
    /// it: `conf`, `size`, `device`, `precision`, `palette`, `mc`, ...).
    #[error("{name}: {reason}")]
    Setting {
        /// The setting, as the front ends spell it.
        name: String,
        /// What is wrong with its value.
        reason: String,
    },

    /// An input frame or tensor is unusable (wrong shape, too small, non-finite, too large for
    /// the memory budget), or a call that does not apply to this detector.
    #[error("invalid input: {0}")]
    Input(String),

    /// Tensors handed to a backend operation do not fit it (a caller's shapes, not user data).
    #[error("tensor shapes: {0}")]
    Shape(String),

    /// An image could not be decoded or has an unsupported layout.
    #[error("image `{path}`: {reason}")]
    Image {
        /// The image file.
        path: String,
        /// What is wrong with it.
        reason: String,
    },

    /// A radar point cloud is malformed (`line`: where, when the problem is tied to a line).
    #[error("point cloud `{path}`{}: {reason}", line_suffix(*line))]
    PointCloud {
        /// The point cloud file.
        path: String,
        /// The 1-based line at fault; `None` when the problem is not tied to a line.
        line: Option<usize>,
        /// What is wrong.
        reason: String,
    },

    /// A calibration file is malformed or physically invalid.
    #[error("calibration `{path}`: {reason}")]
    Calibration {
        /// The calibration file, or where the calibration came from (a bag's topics).
        path: String,
        /// What is wrong with it.
        reason: String,
    },

    /// The requested compute backend cannot be used.
    #[error("backend unavailable: {0}")]
    Backend(String),

    /// The GPU reported an error (validation, out of memory, device lost) or a limit was exceeded.
    #[error("GPU: {0}")]
    Gpu(String),

    /// A dataset file (YOLO labels or predictions) or folder is malformed (`line`: where, when
    /// the problem is tied to a line).
    #[error("dataset `{path}`{}: {reason}", line_suffix(*line))]
    Dataset {
        /// The dataset file or folder.
        path: String,
        /// The 1-based line at fault; `None` when the problem is not tied to a line.
        line: Option<usize>,
        /// What is wrong.
        reason: String,
    },

    /// A ROS 2 bag (MCAP) is unreadable, lacks a topic, or holds a message utm cannot decode:
    /// `topic` None for the container itself; `index` counts the topic's messages from 0 in file
    /// order.
    #[error("bag `{path}`{}: {reason}", bag_place(topic.as_deref(), *index))]
    Bag {
        /// The bag (file or folder).
        path: String,
        /// The topic at fault; `None` for the container itself.
        topic: Option<String>,
        /// The message's 0-based index among the topic's messages in file order; `None` when not
        /// tied to one message.
        index: Option<usize>,
        /// What is wrong.
        reason: String,
    },

    /// Writing an output (dump, picture, bag) failed.
    #[error("output `{path}`: {reason}")]
    Output {
        /// The output being written.
        path: String,
        /// What went wrong.
        reason: String,
    },

    /// An invariant of the library itself does not hold: a bug, to be reported with the message.
    #[error("internal error (please report it): {0}")]
    Internal(String),
}

fn line_suffix(line: Option<usize>) -> String {
    line.map(|l| format!(" line {l}")).unwrap_or_default()
}

fn bag_place(topic: Option<&str>, index: Option<usize>) -> String {
    match (topic, index) {
        (None, _) => String::new(),
        (Some(t), None) => format!(" topic {t}"),
        (Some(t), Some(i)) => format!(" topic {t} message {i}"),
    }
}

/// The library's result type.
pub type Result<T> = std::result::Result<T, UtmError>;

impl UtmError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        UtmError::Io { path: path.display().to_string(), source }
    }

    /// A setting out of its range or values.
    pub(crate) fn setting(name: &str, reason: impl Into<String>) -> Self {
        UtmError::Setting { name: name.to_string(), reason: reason.into() }
    }

    /// The model config's `layer` (None: the graph as a whole) cannot be built.
    pub(crate) fn config(layer: Option<usize>, reason: impl Into<String>) -> Self {
        UtmError::Config { layer, reason: reason.into() }
    }
}
