//! One MCAP file walked record by record in file order, every CRC it carries checked before the
//! content it covers is used:
//! - before the first message ([`check`]), the data section's CRC (in the `DataEnd` record, found
//!   from the footer: every byte from the file's start to that record) and the summary's (in the
//!   footer: from the end of the data section through the footer's offsets); where the data CRC
//!   fails, the chunks are checked at once to find which hold the damage, and a failure no
//!   chunk's CRC places is a damage that cannot be skipped;
//! - each chunk decompressed whole and checked against its `uncompressed_crc` before any of its
//!   messages is passed on.
//!
//! A chunk that fails is a [`Damage`] naming its offset, its time range and the messages it held
//! (from the message index records that follow it), and the walk goes on after it; a record that
//! runs past the end of the file ends the walk. A CRC of 0 means the writer stored none (some ROS
//! tools do); [`Integrity`] says which were there. Channels start from the summary's definitions
//! where it is intact, so a damaged chunk does not take with it the channels later chunks use.

use std::collections::VecDeque;
use std::sync::Arc;

use mcap::read::{parse_record, ChannelAccumulator, ChunkReader};
use mcap::records::{op, ChunkHeader, Record};

/// Opcode, then the body's length as a little-endian u64.
const RECORD_HEADER: usize = 9;
/// The footer record: opcode, length, summary start, summary offset start, summary CRC.
const FOOTER: usize = RECORD_HEADER + 20;
/// The DataEnd record: opcode, length, data section CRC.
const DATA_END: usize = RECORD_HEADER + 4;

/// Which CRCs a file carries (0 in the file: none).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Integrity {
    pub chunks: usize,
    /// Chunks whose writer stored no CRC.
    pub chunks_without_crc: usize,
    pub data_crc: bool,
    pub summary_crc: bool,
}

impl Integrity {
    /// What is not covered, as a sentence, or None when every CRC is there.
    pub fn gaps(&self) -> Option<String> {
        let mut missing = Vec::new();
        if self.chunks_without_crc > 0 {
            missing.push(format!("{} of its {} chunks", self.chunks_without_crc, self.chunks));
        }
        if !self.data_crc {
            missing.push("the data section".to_string());
        }
        if !self.summary_crc {
            missing.push("the summary".to_string());
        }
        (!missing.is_empty()).then(|| format!("its writer stored no CRC for {} (0); only the structural checks apply there", missing.join(", ")))
    }
}

/// A message read, with its channel.
pub struct RawMessage {
    pub log_time: u64,
    pub data: Vec<u8>,
    pub channel: Arc<mcap::Channel<'static>>,
}

/// A part of the file that cannot be used.
#[derive(Clone, Debug)]
pub struct Damage {
    /// What is wrong, naming the place (offset, time range).
    pub reason: String,
    /// Per channel topic, how many messages the part held (from the message indexes).
    pub held: Vec<(String, usize)>,
    /// Nothing more of this file is read.
    pub ends_file: bool,
    /// Whether the part can be left out and the rest used: false where the damage cannot be
    /// placed (the data CRC fails and no chunk's does).
    pub skippable: bool,
}

/// The upfront checks of a file: its CRCs, a damage found before any message is read, and the
/// summary's schemas and channels (so a chunk left out for damage does not take with it the
/// channel definitions later chunks rely on).
#[derive(Clone, Debug, Default)]
pub struct Check {
    pub integrity: Integrity,
    pub damage: Option<Damage>,
    summary: Option<Arc<mcap::Summary>>,
}

/// Check the data section's and the summary's CRCs of `data` (a whole file, magic checked by
/// the caller) and count the chunks that carry a CRC.
pub fn check(data: &[u8]) -> Check {
    let mut integrity = Integrity::default();
    let damage = check_sections(data, &mut integrity);
    // A summary that failed its CRC is not used; one that is not there or not readable neither.
    let summary = match &damage {
        None => mcap::Summary::read(data).ok().flatten().map(Arc::new),
        Some(_) => None,
    };
    Check { integrity, damage, summary }
}

/// What the walk gives.
pub enum Event {
    Message(RawMessage),
    Damaged(Damage),
}

/// The walk over one file.
pub struct Walker<'a> {
    data: &'a [u8],
    pos: usize,
    channels: ChannelAccumulator<'static>,
    queue: VecDeque<RawMessage>,
    /// A damage the upfront check found, reported first.
    pending: Option<Damage>,
    done: bool,
}

fn u64_at(data: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(data.get(at..at + 8)?.try_into().ok()?))
}

fn u32_at(data: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(data.get(at..at + 4)?.try_into().ok()?))
}

/// The record at `at`: its opcode, body range and end, or None where it runs past the data.
fn record_at(data: &[u8], at: usize) -> Option<(u8, std::ops::Range<usize>)> {
    let opcode = *data.get(at)?;
    let len = usize::try_from(u64_at(data, at + 1)?).ok()?;
    let start = at + RECORD_HEADER;
    let end = start.checked_add(len).filter(|&e| e <= data.len())?;
    Some((opcode, start..end))
}

fn seconds(ns: u64) -> String {
    format!("{:.3} s", ns as f64 / 1e9)
}

impl<'a> Walker<'a> {
    /// Walk `data` (the whole file, magic checked by the caller) after its upfront [`check`].
    pub fn new(data: &'a [u8], check: &Check) -> Self {
        let channels = check.summary.as_deref().map_or_else(ChannelAccumulator::default, ChannelAccumulator::from_summary);
        Walker { data, pos: mcap::MAGIC.len(), channels, queue: VecDeque::new(), pending: check.damage.clone(), done: false }
    }

    fn next_event(&mut self) -> Option<Event> {
        if let Some(d) = self.pending.take() {
            self.done |= d.ends_file;
            return Some(Event::Damaged(d));
        }
        if let Some(m) = self.queue.pop_front() {
            return Some(Event::Message(m));
        }
        while !self.done {
            let at = self.pos;
            let Some((opcode, body)) = record_at(self.data, at) else {
                self.done = true;
                let reason = format!("the record at offset {at} runs past the end of the file ({} bytes): the file is truncated or damaged", self.data.len());
                return Some(Event::Damaged(Damage { reason, held: Vec::new(), ends_file: true, skippable: true }));
            };
            self.pos = body.end;
            match opcode {
                op::DATA_END => self.done = true,
                op::CHUNK => {
                    if let Some(e) = self.chunk(at, body) {
                        return Some(e);
                    }
                }
                op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                    let record = match parse_record(opcode, &self.data[body]) {
                        Ok(r) => r.into_owned(),
                        Err(e) => return Some(self.broken(at, format!("a record that cannot be parsed: {e}"))),
                    };
                    match self.take(record) {
                        Ok(Some(m)) => return Some(Event::Message(m)),
                        Ok(None) => {}
                        Err(reason) => return Some(self.broken(at, reason)),
                    }
                }
                // Headers, indexes, attachments (not read), metadata, unknown records: skipped.
                _ => {}
            }
        }
        None
    }

    /// A record outside any chunk is damaged: nothing more of the file can be trusted.
    fn broken(&mut self, at: usize, reason: String) -> Event {
        self.done = true;
        Event::Damaged(Damage { reason: format!("offset {at}: {reason}"), held: Vec::new(), ends_file: true, skippable: true })
    }

    /// A schema or channel linked, or a message with its channel.
    fn take(&mut self, record: Record<'static>) -> Result<Option<RawMessage>, String> {
        match record {
            Record::Schema { header, data } => self.channels.add_schema(header, data).map(|_| None).map_err(|e| e.to_string()),
            Record::Channel(c) => self.channels.add_channel(c).map(|_| None).map_err(|e| e.to_string()),
            Record::Message { header, data } => match self.channels.get(header.channel_id) {
                Some(channel) => Ok(Some(RawMessage { log_time: header.log_time, data: data.into_owned(), channel })),
                None => Err(format!("a message on channel {}, which no channel record defines", header.channel_id)),
            },
            _ => Ok(None),
        }
    }

    /// Decode the chunk at `at` whole; queue its messages, or say why none of them can be used.
    fn chunk(&mut self, at: usize, body: std::ops::Range<usize>) -> Option<Event> {
        let header = match parse_record(op::CHUNK, &self.data[body.clone()]) {
            Ok(Record::Chunk { header, .. }) => Some(header),
            _ => None,
        };
        let records = chunk_records(&self.data[body]);
        let taken = records.and_then(|records| {
            let mut messages = Vec::new();
            for r in records {
                if let Some(m) = self.take(r)? {
                    messages.push(m);
                }
            }
            Ok(messages)
        });
        match taken {
            Ok(messages) => {
                self.queue.extend(messages);
                self.queue.pop_front().map(Event::Message)
            }
            Err(reason) => Some(Event::Damaged(self.chunk_damage(at, header.as_ref(), reason))),
        }
    }

    /// The damage of the chunk at `at`: where it is, its time range and what its message indexes
    /// (the records right after it) say it held.
    fn chunk_damage(&self, at: usize, header: Option<&ChunkHeader>, reason: String) -> Damage {
        let mut held: Vec<(String, usize)> = Vec::new();
        let mut next = self.pos;
        while let Some((op::MESSAGE_INDEX, body)) = record_at(self.data, next) {
            if let Ok(Record::MessageIndex(index)) = parse_record(op::MESSAGE_INDEX, &self.data[body.clone()]) {
                let topic = self.channels.get(index.channel_id).map_or_else(|| format!("channel {}", index.channel_id), |c| c.topic.clone());
                match held.iter_mut().find(|(t, _)| *t == topic) {
                    Some(slot) => slot.1 += index.records.len(),
                    None => held.push((topic, index.records.len())),
                }
            }
            next = body.end;
        }
        let span = header.map_or_else(String::new, |h| format!(", log times {}..{}", seconds(h.message_start_time), seconds(h.message_end_time)));
        Damage { reason: format!("the chunk at offset {at}{span} {reason}"), held, ends_file: false, skippable: true }
    }
}

/// The data section's and the summary's CRCs, and which chunks carry one.
fn check_sections(data: &[u8], integrity: &mut Integrity) -> Option<Damage> {
    let walked = count_chunk_crcs(data, integrity);
    // The footer says where the summary starts, and the DataEnd record lies just before it (or
    // before the footer when there is no summary); where it says otherwise (a damaged footer) the
    // records walked from the start find it. A file with neither is truncated: the walk reports
    // where, and only the chunks' own CRCs apply.
    let footer = data.len().checked_sub(mcap::MAGIC.len() + FOOTER).filter(|&f| data.ends_with(mcap::MAGIC) && data[f] == op::FOOTER);
    let is_data_end = |at: usize| data.get(at) == Some(&op::DATA_END) && u64_at(data, at + 1) == Some(4);
    let from_footer = footer.and_then(|f| {
        let summary_start = usize::try_from(u64_at(data, f + RECORD_HEADER)?).ok()?;
        if summary_start == 0 { f } else { summary_start }.checked_sub(DATA_END)
    });
    let data_end = from_footer.filter(|&at| is_data_end(at)).or(walked)?;
    let saved = u32_at(data, data_end + RECORD_HEADER)?;
    integrity.data_crc = saved != 0;
    if saved != 0 {
        let computed = crc32fast::hash(&data[..data_end]);
        if computed != saved {
            return explain_data_crc(data, data_end, saved, computed);
        }
    }
    let footer = footer.filter(|&f| f >= data_end + DATA_END)?;
    let saved = u32_at(data, footer + FOOTER - 4)?;
    integrity.summary_crc = saved != 0;
    let computed = crc32fast::hash(&data[data_end + DATA_END..footer + FOOTER - 4]);
    if saved != 0 && computed != saved {
        let reason = format!(
            "the summary section (offsets {}..{footer}) fails its CRC (stored {saved:08x}, computed {computed:08x}); utm does not use it",
            data_end + DATA_END
        );
        return Some(Damage { reason, held: Vec::new(), ends_file: false, skippable: true });
    }
    None
}

/// How many chunks there are and how many carry no CRC (read from their headers), and the
/// offset of the DataEnd record the records lead to.
fn count_chunk_crcs(data: &[u8], integrity: &mut Integrity) -> Option<usize> {
    let mut at = mcap::MAGIC.len();
    while let Some((opcode, body)) = record_at(data, at) {
        if opcode == op::CHUNK {
            integrity.chunks += 1;
            // Chunk body: start time, end time, uncompressed size (u64 each), uncompressed CRC.
            if u32_at(data, body.start + 24) == Some(0) {
                integrity.chunks_without_crc += 1;
            }
        }
        if opcode == op::DATA_END {
            return Some(at);
        }
        at = body.end;
    }
    None
}

/// The data CRC failed. If the records lead from the magic to the DataEnd record and some
/// chunk fails its own CRC, the walk reports that chunk where it meets it. Otherwise the damage
/// lies where only the data section's CRC reaches (a record's framing, a chunk header, a message
/// index, an unchunked message) and which messages it touches cannot be told.
fn explain_data_crc(data: &[u8], data_end: usize, saved: u32, computed: u32) -> Option<Damage> {
    let mut at = mcap::MAGIC.len();
    let mut bad_chunk = false;
    while at < data_end {
        let Some((opcode, body)) = record_at(data, at) else { break };
        bad_chunk |= opcode == op::CHUNK && chunk_records(&data[body.clone()]).is_err();
        at = body.end;
    }
    if at == data_end && bad_chunk {
        return None;
    }
    let place =
        if at == data_end { "a record outside the chunks' content (a chunk header, a message index, an unchunked message)" } else { "the records' framing" };
    let reason = format!("the data section fails its CRC (stored {saved:08x}, computed {computed:08x}) and no chunk's own CRC places the damage: {place} is damaged, and which messages it touches cannot be told");
    Some(Damage { reason, held: Vec::new(), ends_file: true, skippable: false })
}

/// A chunk's records, decompressed and checked against its CRC before any is returned.
fn chunk_records(body: &[u8]) -> Result<Vec<Record<'static>>, String> {
    let Ok(Record::Chunk { header, data }) = parse_record(op::CHUNK, body) else { return Err("has a header that cannot be parsed".into()) };
    let reader = ChunkReader::new(header, &data).map_err(|e| format!("cannot be decompressed: {e}"))?;
    let mut out = Vec::new();
    for r in reader {
        match r {
            Ok(r) => out.push(r.into_owned()),
            Err(mcap::McapError::BadChunkCrc { saved, calculated }) => {
                return Err(format!("fails its CRC (stored {saved:08x}, computed {calculated:08x})"));
            }
            Err(e) => return Err(format!("holds a damaged record: {e}")),
        }
    }
    Ok(out)
}

impl Iterator for Walker<'_> {
    type Item = Event;

    fn next(&mut self) -> Option<Event> {
        self.next_event()
    }
}
