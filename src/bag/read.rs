//! Reading a ROS 2 bag: an `.mcap` file, or a rosbag2 folder holding one or several (split bags,
//! in the order its `metadata.yaml` lists them, else by name). Files are memory-mapped, so a bag
//! larger than memory is read page by page; messages come in the order the files hold them (a
//! topic's message index counts in that order from 0), every CRC the files carry checked before
//! the content it covers is used (`bag::walk`).

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use memmap2::Mmap;

use super::walk;
use crate::error::{Result, UtmError};

/// One message of a bag and its channel (topic, schema record).
pub struct BagMessage {
    /// When the recorder logged the message (MCAP's `log_time`), nanoseconds since the Unix
    /// epoch.
    pub log_time: u64,
    /// The message's bytes as the bag holds them (CDR, header included, on ROS 2 channels).
    pub data: Vec<u8>,
    /// The channel: its topic and schema (name, encoding, definition; kept for copying).
    pub channel: std::sync::Arc<mcap::Channel<'static>>,
    /// The message's place among its topic's messages in file order, from 0 (the messages of a
    /// damaged chunk count too, so an index names the same message in a damaged bag as in the
    /// intact one).
    pub index: usize,
}

impl BagMessage {
    /// The channel's topic.
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }

    /// The schema's name (`sensor_msgs/msg/Image`), empty for a schemaless channel.
    pub fn schema(&self) -> &str {
        self.channel.schema.as_ref().map_or("", |s| s.name.as_str())
    }
}

/// A part of a bag that cannot be used: the error naming it, and what it held.
#[derive(Debug)]
pub struct Damaged {
    /// The error naming the damaged part (file, what failed, the messages it held).
    pub error: UtmError,
    /// Per topic, the indexes of the messages it held (none where it held no messages, or where
    /// they are unknown: the rest of a file after a broken record).
    pub lost: Vec<(String, Range<usize>)>,
    /// Whether the rest of the bag may be used without it (`--skip-bad`); false where the
    /// damage cannot be placed.
    pub skippable: bool,
}

/// One file of a bag: mapped, with its upfront checks.
struct File {
    path: PathBuf,
    data: Mmap,
    check: walk::Check,
}

/// An opened bag: its files, mapped and checked.
pub struct Bag {
    path: String,
    files: Vec<File>,
}

impl Bag {
    /// Open an `.mcap` file or a rosbag2 folder; each file's data section and summary are
    /// checked against their CRCs here, before anything is read from them.
    pub fn open(path: &Path) -> Result<Bag> {
        let files = if path.is_dir() { folder_files(path)? } else { vec![path.to_path_buf()] };
        let files = files
            .into_iter()
            .map(|f| {
                let data = map(&f)?;
                let check = if data.starts_with(mcap::MAGIC) { walk::check(&data) } else { walk::Check::default() };
                Ok(File { path: f, data, check })
            })
            .collect::<Result<_>>()?;
        Ok(Bag { path: path.display().to_string(), files })
    }

    /// The bag's name in errors.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// An error about the container itself (not tied to a topic).
    pub(crate) fn error(&self, reason: String) -> UtmError {
        UtmError::Bag { path: self.path.clone(), topic: None, index: None, reason }
    }

    /// Per file, a sentence on the CRCs its writer did not store, where it left some out.
    pub fn integrity_gaps(&self) -> Vec<String> {
        self.files.iter().filter_map(|f| f.check.integrity.gaps().map(|g| format!("{}: {g}", name(&f.path)))).collect()
    }

    /// Every message, file by file, in file order. A damaged part (a chunk failing its CRC, a
    /// summary failing its own, the broken end of a file) is an item of its own; the walk goes
    /// on after a damaged chunk and ends a file at a broken record.
    pub fn messages(&self) -> impl Iterator<Item = std::result::Result<BagMessage, Damaged>> + '_ {
        let mut counts: HashMap<String, usize> = HashMap::new();
        self.files
            .iter()
            .flat_map(move |f| {
                let file = name(&f.path);
                let events: Box<dyn Iterator<Item = walk::Event> + '_> = if f.data.starts_with(mcap::MAGIC) {
                    Box::new(walk::Walker::new(&f.data, &f.check))
                } else {
                    let reason = format!("{file} is not an MCAP file (it does not start with MCAP's magic bytes)");
                    Box::new(std::iter::once(walk::Event::Damaged(walk::Damage { reason, held: Vec::new(), ends_file: true, skippable: false })))
                };
                events.map(move |e| (file.clone(), e))
            })
            .map(move |(file, e)| self.number(&mut counts, &file, e))
    }

    /// Give a message its index on its topic, or a damage the indexes it covers.
    fn number(&self, counts: &mut HashMap<String, usize>, file: &str, e: walk::Event) -> std::result::Result<BagMessage, Damaged> {
        match e {
            walk::Event::Message(m) => {
                let count = counts.entry(m.channel.topic.clone()).or_default();
                let index = *count;
                *count += 1;
                Ok(BagMessage { log_time: m.log_time, data: m.data, channel: m.channel, index })
            }
            walk::Event::Damaged(d) => {
                let lost: Vec<(String, Range<usize>)> = d
                    .held
                    .iter()
                    .map(|(topic, n)| {
                        let count = counts.entry(topic.clone()).or_default();
                        let range = *count..*count + n;
                        *count += n;
                        (topic.clone(), range)
                    })
                    .collect();
                let held = lost.iter().map(|(t, r)| format!("{t} messages {}..{}", r.start, r.end)).collect::<Vec<_>>();
                let held = if held.is_empty() { String::new() } else { format!(" (it held {})", held.join(", ")) };
                let prefix = if d.reason.starts_with(file) { String::new() } else { format!("{file}: ") };
                Err(Damaged { error: self.error(format!("{prefix}{}{held}", d.reason)), lost, skippable: d.skippable })
            }
        }
    }
}

fn name(path: &Path) -> String {
    path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

/// Map a file read-only. The bag must not be changed while it is read (a mapped file that
/// shrinks underneath is undefined behaviour for any reader of it; recorders only append to a
/// bag they are still writing, and utm reads closed ones).
fn map(path: &Path) -> Result<Mmap> {
    let file = std::fs::File::open(path).map_err(|e| UtmError::io(path, e))?;
    // SAFETY: read-only mapping of a file the process does not write; see above.
    unsafe { Mmap::map(&file) }.map_err(|e| UtmError::io(path, e))
}

/// The `.mcap` files of a rosbag2 folder: as `metadata.yaml` lists them under
/// `relative_file_paths`, else every `.mcap` file by name.
fn folder_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let bad = |reason: String| UtmError::Bag { path: dir.display().to_string(), topic: None, index: None, reason };
    let listed = match std::fs::read_to_string(dir.join("metadata.yaml")) {
        Ok(text) => listed_files(&text),
        Err(_) => Vec::new(),
    };
    let files: Vec<PathBuf> = if listed.is_empty() {
        let entries = std::fs::read_dir(dir).map_err(|e| UtmError::io(dir, e))?;
        let mut files: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "mcap")).collect();
        files.sort();
        files
    } else {
        listed.iter().map(|f| dir.join(f)).collect()
    };
    if files.is_empty() {
        return Err(bad("is a folder without an .mcap file (a rosbag2 folder of another storage, such as sqlite3, is not read)".into()));
    }
    if let Some(missing) = files.iter().find(|f| !f.is_file()) {
        return Err(bad(format!("metadata.yaml lists {}, which is not there", missing.display())));
    }
    Ok(files)
}

/// The `.mcap` entries of `relative_file_paths` in a rosbag2 `metadata.yaml` (a YAML list of
/// plain names, as rosbag2 writes it).
fn listed_files(yaml: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = None;
    for line in yaml.lines() {
        let indent = line.len() - line.trim_start().len();
        let t = line.trim();
        if t.starts_with("relative_file_paths:") {
            inside = Some(indent);
            continue;
        }
        let Some(base) = inside else { continue };
        match t.strip_prefix("- ") {
            Some(item) if indent >= base => {
                let item = item.trim().trim_matches(|c| c == '"' || c == '\'');
                if item.ends_with(".mcap") {
                    out.push(item.to_string());
                }
            }
            _ if t.is_empty() => {}
            _ => inside = None,
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_lists_the_split_files_in_order() {
        let yaml = "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  relative_file_paths:\n    - run_0.mcap\n    - \"run_1.mcap\"\n  duration:\n    nanoseconds: 5\n  files:\n    - path: run_0.mcap\n";
        assert_eq!(listed_files(yaml), ["run_0.mcap", "run_1.mcap"]);
        assert!(listed_files("version: 8\n").is_empty());
    }
}
