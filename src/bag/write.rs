//! Writing a ROS 2 bag: an MCAP file with the `ros2` profile, zstd-compressed chunks, CDR
//! messages and each channel's `ros2msg` schema (so any MCAP reader decodes it), messages written
//! as they come (readers order them by log time through the file's index).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use super::read::BagMessage;
use super::schemas::Schema;
use crate::error::{Result, UtmError};

/// The QoS a rosbag2 recorder notes for a topic (reliable, volatile; `/tf_static` transient
/// local, as tf2's static broadcaster offers it), so `ros2 bag play` republishes alike.
fn qos(topic: &str) -> String {
    let durability = if topic == "/tf_static" { 1 } else { 2 };
    format!(
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: {durability}\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n"
    )
}

/// A bag being written; [`BagWriter::finish`] writes its index (a bag not finished has none, and
/// readers that need one refuse it).
pub struct BagWriter {
    path: String,
    mcap: mcap::Writer<BufWriter<File>>,
    channels: HashMap<String, u16>,
    sequence: u32,
}

impl BagWriter {
    /// Create (or truncate) the bag file at `path`: MCAP with the `ros2` profile and
    /// zstd-compressed chunks.
    pub fn create(path: &Path) -> Result<BagWriter> {
        let file = File::create(path).map_err(|e| UtmError::io(path, e))?;
        let options = mcap::WriteOptions::new().profile("ros2").library(concat!("utm ", env!("CARGO_PKG_VERSION"))).compression(Some(mcap::Compression::Zstd));
        let mcap = options.create(BufWriter::new(file)).map_err(|e| output(path, e))?;
        Ok(BagWriter { path: path.display().to_string(), mcap, channels: HashMap::new(), sequence: 0 })
    }

    fn failed(&self, e: mcap::McapError) -> UtmError {
        UtmError::Output { path: self.path.clone(), reason: e.to_string() }
    }

    /// The channel of `topic`, added with its schema on first use.
    /// `schema`: name, encoding and definition, None for a schemaless channel.
    fn channel(&mut self, topic: &str, schema: Option<(&str, &str, &[u8])>) -> Result<u16> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema_id = match schema {
            Some((name, encoding, definition)) => self.mcap.add_schema(name, encoding, definition).map_err(|e| self.failed(e))?,
            None => 0,
        };
        let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), qos(topic))]);
        let id = self.mcap.add_channel(schema_id, topic, "cdr", &metadata).map_err(|e| self.failed(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write_on(&mut self, channel_id: u16, log_time: u64, data: &[u8]) -> Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader { channel_id, sequence: self.sequence, log_time, publish_time: log_time };
        self.mcap.write_to_known_channel(&header, data).map_err(|e| self.failed(e))
    }

    /// Write a CDR message of type `schema` on `topic`, logged at `log_time` (nanoseconds).
    pub fn write(&mut self, topic: &str, schema: Schema, log_time: u64, data: &[u8]) -> Result<()> {
        let id = self.channel(topic, Some((schema.0, "ros2msg", schema.definition().as_bytes())))?;
        self.write_on(id, log_time, data)
    }

    /// Copy a message read from another bag, with its channel's schema.
    pub fn copy(&mut self, m: &BagMessage) -> Result<()> {
        let schema = m.channel.schema.as_ref().map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]));
        let id = self.channel(m.topic(), schema)?;
        self.write_on(id, m.log_time, &m.data)
    }

    /// Write the summary and index, and flush the file.
    pub fn finish(mut self) -> Result<()> {
        self.mcap.finish().map_err(|e| self.failed(e))?;
        let path = self.path.clone();
        let mut file = self.mcap.into_inner();
        std::io::Write::flush(&mut file).map_err(|e| UtmError::io(Path::new(&path), e))
    }
}

fn output(path: &Path, e: mcap::McapError) -> UtmError {
    UtmError::Output { path: path.display().to_string(), reason: e.to_string() }
}
