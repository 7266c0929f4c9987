//! PyTorch `.pt` checkpoints read as data, without Python or torch: what `torch.save` writes since
//! torch 1.6 (a zip of `data.pkl` and one record per storage) and what YOLOv5 and UTM training
//! put in it (a dict holding the model object, its EMA, the training options and epoch).
//!
//! - `archive`: the zip container, its storages and the tensors the pickle rebuilds from them;
//! - [`pickle`]: the pickle program run as a stack machine that builds values and calls nothing;
//! - `yolo`: from the unpickled dict to a `state_dict` and the metadata of docs/model.md
//!   section 1 (config, stride, names and the UTM settings).
//!
//! [`read`] turns the bytes of a `.pt` file into an [`Imported`] checkpoint; [`is_torch_file`]
//! recognises one by its content.

mod archive;
pub mod pickle;
mod yolo;

pub use yolo::{Imported, Source};

use thiserror::Error;

/// Why a `.pt` file could not be read as a checkpoint.
#[derive(Debug, Error)]
pub enum TorchError {
    /// A file in torch's legacy serialization (before torch 1.6, or `_use_new_zipfile_serialization=False`).
    #[error("a legacy torch.save file ({0}); load it with torch and save it again with torch >= 1.6 (the default zip format)")]
    Legacy(&'static str),

    /// The zip container is damaged or incomplete.
    #[error("the zip container is unreadable ({0}); the file may be truncated")]
    Container(String),

    /// A record the format requires is absent (`data.pkl`, a storage).
    #[error("the archive has no record `{0}`")]
    MissingRecord(String),

    /// The pickle program uses an opcode the reader does not know.
    #[error("the pickle uses opcode {} (0x{opcode:02x}) at byte {offset}, which the reader does not handle", opcode_name(*opcode))]
    UnknownOpcode {
        /// The opcode byte.
        opcode: u8,
        /// Byte offset of the opcode in the pickle program (`data.pkl`).
        offset: usize,
    },

    /// The pickle calls a function the reader does not build as data; nothing is ever executed.
    #[error("the pickle calls `{name}` at byte {offset}, which the reader does not know (it runs nothing from a file)")]
    UnknownGlobal {
        /// The callable, as `module.name`.
        name: String,
        /// Byte offset of the opcode in the pickle program (`data.pkl`).
        offset: usize,
    },

    /// The pickle program is malformed.
    #[error("the pickle is malformed at byte {offset}: {reason}")]
    Pickle {
        /// Byte offset of the opcode in the pickle program (`data.pkl`).
        offset: usize,
        /// What is wrong.
        reason: String,
    },

    /// A storage record is missing, short, or a tensor reaches past it.
    #[error("storage `{key}`: {reason}")]
    Storage {
        /// The storage's record key (its record is `data/KEY`).
        key: String,
        /// What is wrong.
        reason: String,
    },

    /// The file holds no model the engine can take.
    #[error("no model in the file: {0}")]
    NoModel(String),

    /// The file holds a bare `state_dict`, which says nothing of the graph it belongs to.
    #[error("the file holds only a state_dict ({0} tensors) and no model yaml: import it with `utm import FILE --config model.yaml -o OUT.safetensors`")]
    NeedsConfig(usize),

    /// The model object lacks something the checkpoint needs, or holds it in a form not understood.
    #[error("the model object's {what}: {reason}")]
    Model {
        /// What is at fault: an attribute (`yaml`, `stride`, `names`, a UTM setting) or a module or
        /// tensor path (`model.0.conv`).
        what: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// Whether `bytes` look like a file `torch.save` wrote: a zip archive, or the legacy formats
/// (recognised so that they are refused with a reason rather than read as safetensors).
pub fn is_torch_file(bytes: &[u8]) -> bool {
    bytes.starts_with(b"PK\x03\x04") || legacy_kind(bytes).is_some()
}

/// Read the bytes of a `.pt` file. `config` is the model yaml (as JSON) for a file that holds
/// only a `state_dict`; a full training checkpoint carries its own.
pub fn read(bytes: &[u8], config: Option<&serde_json::Value>) -> Result<Imported, TorchError> {
    if let Some(kind) = legacy_kind(bytes) {
        return Err(TorchError::Legacy(kind));
    }
    let archive = archive::Archive::open(bytes)?;
    let top = archive.unpickle()?;
    yolo::import(&archive, &top, config)
}

/// The legacy format a file is in, if it is one: a tar of `storages`, `tensors` and `pickle`
/// (torch < 0.4), or a pickle stream starting with torch's magic number (0.4 to 1.5).
fn legacy_kind(bytes: &[u8]) -> Option<&'static str> {
    // PROTO 2, LONG1 of 10 bytes: 0x1950a86a20f9469cfc6c, torch's legacy magic number.
    const MAGIC: [u8; 14] = [0x80, 0x02, 0x8a, 0x0a, 0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19];
    if bytes.starts_with(&MAGIC) {
        Some("pickle stream with storages appended, torch 0.4 to 1.5")
    } else if bytes.len() > 262 && &bytes[257..262] == b"ustar" {
        Some("tar archive, torch before 0.4")
    } else {
        None
    }
}

/// The name pickle gives an opcode byte, for messages.
fn opcode_name(op: u8) -> &'static str {
    match op {
        b'i' => "INST",
        b'o' => "OBJ",
        b'S' => "STRING",
        b'V' => "UNICODE",
        b'.' => "STOP",
        0x82 => "EXT1",
        0x83 => "EXT2",
        0x84 => "EXT4",
        0x97 => "NEXT_BUFFER",
        0x98 => "READONLY_BUFFER",
        _ => "an unassigned byte",
    }
}
