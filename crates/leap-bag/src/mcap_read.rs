//! Streaming, recovering read of an MCAP file: every message of every intact record, resuming
//! after damage at the next readable chunk.
//!
//! Why a linear (not indexed) read: the indexed reader needs the summary section at the end of
//! the file, which is exactly what a bag cut short by a crash or a full disk lacks. The linear
//! walk goes from the start, one top-level record at a time, so memory stays bounded by one
//! chunk. Chunk CRCs are checked (by mcap's own linear reader, fed one chunk) before any message
//! of a chunk is used, so a corrupted chunk is rejected whole instead of feeding garbage to the
//! decoder.
//!
//! Why resume: a flipped block in the middle of a long recording (a bad sector, a torn copy)
//! should cost the minutes it hit, not the hours after it. A damaged record whose length field
//! is intact is stepped over; one whose header is garbage makes the reader scan forward for the
//! next chunk that parses and passes its CRC (a nonzero CRC is required there, so stray bytes
//! cannot pass as a chunk). Each skipped byte range is reported with the reason, and the rows on
//! both sides of it become separate runs downstream (the time gap splits them).

use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::{op, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use mcap::sans_io::LinearReaderOptions;
use serde::{Deserialize, Serialize};

use crate::error::BagError;

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Opcode (1 byte) and record length (u64).
const RECORD_HEADER: u64 = 9;
/// A corrupt length field must not make the reader allocate the whole address space.
const RECORD_LENGTH_LIMIT: u64 = 1 << 30;
/// The fixed part of a chunk body before its compression string: start and end time, uncompressed
/// size, uncompressed CRC.
const CHUNK_FIXED: usize = 8 + 8 + 8 + 4;

/// A channel as the importer needs it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    pub topic: String,
    pub message_encoding: String,
    /// Schema name, e.g. `geometry_msgs/msg/WrenchStamped` ("" without a schema).
    pub schema_name: String,
    pub schema_encoding: String,
}

/// A byte range of the file that was not used, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkippedRange {
    /// File offset of the first byte skipped.
    pub offset: u64,
    pub bytes: u64,
    pub reason: String,
}

/// How far the read got.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReadSummary {
    /// The file ended with a footer and the closing magic, and every record was intact.
    pub complete: bool,
    pub file_bytes: u64,
    /// Bytes examined before the reader stopped (all of them for a complete or resumed file).
    pub bytes_read: u64,
    pub messages: u64,
    /// Why reading stopped before the end of the data, when it did: messages after this point are
    /// lost (a file cut short).
    pub stopped_by: Option<String>,
    /// Damaged stretches stepped over; reading resumed after each.
    #[serde(default)]
    pub skipped: Vec<SkippedRange>,
    /// Messages on channels never declared (a damaged file can lose channel records).
    pub messages_on_unknown_channels: u64,
    /// MCAP metadata records (name -> key/value), e.g. rosbag2's `serialized_metadata`.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

impl ReadSummary {
    /// Bytes in skipped ranges.
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped.iter().map(|s| s.bytes).sum()
    }
}

/// Random access to the file (or the bytes standing in for it) with the I/O error already
/// naming it.
struct File<'p, R> {
    path: &'p Path,
    f: R,
    len: u64,
}

impl<R: Read + Seek> File<'_, R> {
    fn io(&self, e: std::io::Error) -> BagError {
        BagError::Io {
            path: self.path.to_path_buf(),
            source: e,
        }
    }

    /// Up to `n` bytes at `offset` (fewer at the end of the file).
    fn read_at(&mut self, offset: u64, n: u64) -> Result<Vec<u8>, BagError> {
        let n = n.min(self.len.saturating_sub(offset));
        let mut buf = vec![0u8; n as usize];
        self.f
            .seek(SeekFrom::Start(offset))
            .map_err(|e| BagError::Io {
                path: self.path.to_path_buf(),
                source: e,
            })?;
        self.f.read_exact(&mut buf).map_err(|e| self.io(e))?;
        Ok(buf)
    }
}

/// The records inside one chunk record (`opcode`, body), all or nothing: mcap's linear reader
/// checks the CRC before decompressing and parsing.
fn chunk_records(record: &[u8]) -> Result<Vec<(u8, Vec<u8>)>, String> {
    chunk_sizes_plausible(record)?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT as usize),
    );
    let mut fed = false;
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(_) => {
                if fed {
                    // End of the record: say EOF without reserving the bytes asked for (a
                    // corrupt inner length asked for up to the 1 GiB record limit).
                    reader.notify_read(0);
                } else {
                    reader.insert(record.len()).copy_from_slice(record);
                    reader.notify_read(record.len());
                    fed = true;
                }
            }
            LinearReadEvent::Record { opcode, data } => out.push((opcode, data.to_vec())),
        }
    }
    Ok(out)
}

/// Largest expansion accepted for a compressed chunk, beyond [`CHUNK_UNCOMPRESSED_FLOOR`].
const MAX_CHUNK_EXPANSION: u64 = 1000;
/// Any chunk may declare up to this many uncompressed bytes.
const CHUNK_UNCOMPRESSED_FLOOR: u64 = 8 << 20;

/// Checks the sizes mcap's reader would trust: a compressed chunk's declared uncompressed size,
/// and that an uncompressed chunk's inner records exactly fill its records section.
/// mcap's reader trusts an inner record's length and underflows its remaining-bytes count when
/// one runs past the section (an overflow panic in debug builds, a wrapped count in release).
fn chunk_sizes_plausible(record: &[u8]) -> Result<(), String> {
    let body = record.get(RECORD_HEADER as usize..).unwrap_or_default();
    let Some(clen) = body.get(CHUNK_FIXED..CHUNK_FIXED + 4) else {
        return Ok(()); // too short for a chunk: mcap reports it
    };
    let clen = u32::from_le_bytes(clen.try_into().expect("4 bytes")) as usize;
    let comp_at = CHUNK_FIXED + 4;
    if clen > 0 {
        // Compressed: mcap reserves the declared uncompressed size before decompressing, so a
        // corrupt size field must not be taken at its word. Real chunks are a few MiB and
        // compress far less than 1000x.
        let usize_field = u64::from_le_bytes(body[16..24].try_into().expect("8 bytes"));
        let compressed = (body.len() as u64).saturating_sub((comp_at + clen + 8) as u64);
        let limit = MAX_CHUNK_EXPANSION
            .saturating_mul(compressed)
            .max(CHUNK_UNCOMPRESSED_FLOOR);
        if usize_field > limit {
            return Err(format!(
                "chunk claims {usize_field} uncompressed bytes from {compressed} compressed \
                 (more than {MAX_CHUNK_EXPANSION}x and {CHUNK_UNCOMPRESSED_FLOOR} bytes)"
            ));
        }
        return Ok(());
    }
    let Some(rl) = body.get(comp_at..comp_at + 8) else {
        return Ok(());
    };
    let records_len = u64::from_le_bytes(rl.try_into().expect("8 bytes"));
    let records = &body[comp_at + 8..];
    if records_len > records.len() as u64 {
        return Err(format!(
            "records section of {records_len} bytes, the chunk holds {}",
            records.len()
        ));
    }
    let records = &records[..records_len as usize];
    let mut at = 0usize;
    while at < records.len() {
        let Some(len) = records.get(at + 1..at + 9) else {
            return Err(format!(
                "inner record header at byte {at} runs past the chunk's records"
            ));
        };
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes"));
        match (at as u64 + RECORD_HEADER).checked_add(len) {
            Some(end) if end <= records.len() as u64 => at = end as usize,
            _ => {
                return Err(format!(
                    "inner record at byte {at} claims {len} bytes, past the chunk's records"
                ))
            }
        }
    }
    Ok(())
}

/// Whether `body` starts like a chunk's body of `len` bytes: a known compression and a records
/// length that adds up; `require_crc` refuses chunks without a CRC (used when resynchronising).
fn plausible_chunk(body_head: &[u8], len: u64, require_crc: bool) -> bool {
    if body_head.len() < CHUNK_FIXED + 4 {
        return false;
    }
    let crc = u32::from_le_bytes(body_head[24..28].try_into().expect("4 bytes"));
    if require_crc && crc == 0 {
        return false;
    }
    let clen = u32::from_le_bytes(body_head[28..32].try_into().expect("4 bytes")) as usize;
    if clen > 16 || body_head.len() < CHUNK_FIXED + 4 + clen + 8 {
        return false;
    }
    let comp = &body_head[32..32 + clen];
    if !matches!(comp, b"" | b"zstd" | b"lz4") {
        return false;
    }
    let rl = u64::from_le_bytes(body_head[32 + clen..40 + clen].try_into().expect("8 bytes"));
    rl.checked_add((CHUNK_FIXED + 4 + clen + 8) as u64) == Some(len)
}

/// Offset of the next chunk at or after `from` that parses and passes its (nonzero) CRC.
fn resync<R: Read + Seek>(file: &mut File<'_, R>, from: u64) -> Result<Option<u64>, BagError> {
    const BLOCK: u64 = 1 << 20;
    let mut base = from;
    while base + RECORD_HEADER < file.len {
        let block = file.read_at(base, BLOCK)?;
        for (i, &b) in block.iter().enumerate() {
            if b != op::CHUNK {
                continue;
            }
            let at = base + i as u64;
            let head = file.read_at(at, RECORD_HEADER + 64)?;
            if head.len() < RECORD_HEADER as usize {
                continue;
            }
            let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
            if len > RECORD_LENGTH_LIMIT || at + RECORD_HEADER + len > file.len {
                continue;
            }
            if !plausible_chunk(&head[RECORD_HEADER as usize..], len, true) {
                continue;
            }
            let record = file.read_at(at, RECORD_HEADER + len)?;
            if chunk_records(&record).is_ok() {
                return Ok(Some(at));
            }
        }
        base += BLOCK;
    }
    Ok(None)
}

/// Reads every recoverable message in file order and hands it to `on_message` with its channel,
/// log time (ns) and payload. An error from `on_message` aborts the read and is returned.
pub fn read_messages(
    path: &Path,
    on_message: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), BagError>,
) -> Result<ReadSummary, BagError> {
    let io_err = |e| BagError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let f = std::fs::File::open(path).map_err(io_err)?;
    let file_bytes = f.metadata().map_err(io_err)?.len();
    read_messages_from(f, file_bytes, path, on_message)
}

/// [`read_messages`] over a bag already in memory (a fuzzer's input, a download); `path` only
/// names the bag in errors and reports.
pub fn read_messages_from_bytes(
    bytes: &[u8],
    path: &Path,
    on_message: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), BagError>,
) -> Result<ReadSummary, BagError> {
    read_messages_from(
        std::io::Cursor::new(bytes),
        bytes.len() as u64,
        path,
        on_message,
    )
}

fn read_messages_from<R: Read + Seek>(
    f: R,
    file_bytes: u64,
    path: &Path,
    mut on_message: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), BagError>,
) -> Result<ReadSummary, BagError> {
    let mut file = File {
        path,
        f,
        len: file_bytes,
    };
    let magic = file.read_at(0, 8)?;
    if magic.as_slice() != MAGIC {
        return Err(BagError::NotMcap {
            path: path.to_path_buf(),
            message: format!(
                "the first {} bytes are not the MCAP magic (89 4D 43 41 50 30 0D 0A)",
                magic.len()
            ),
        });
    }
    let mut summary = ReadSummary {
        file_bytes,
        bytes_read: 8,
        ..Default::default()
    };
    let mut state = Channels::default();
    let mut saw_footer = false;
    let mut at = 8u64;
    while at < file_bytes {
        // One top-level record: a chunk's inner records, or the record itself.
        let head = file.read_at(at, RECORD_HEADER + 64)?;
        let damage = if head.len() < RECORD_HEADER as usize {
            Err(Damage::Truncated(format!(
                "file ends inside a record header at byte {at}"
            )))
        } else {
            let top = head[0];
            let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
            let end = at.saturating_add(RECORD_HEADER).saturating_add(len);
            if !(op::HEADER..=op::DATA_END).contains(&top) {
                Err(Damage::Garbage(format!(
                    "unknown record opcode {top:#04x} at byte {at}"
                )))
            } else if len > RECORD_LENGTH_LIMIT {
                Err(Damage::Garbage(format!(
                    "record at byte {at} claims {len} bytes"
                )))
            } else if end > file_bytes {
                Err(Damage::Truncated(format!(
                    "file ends inside a record (opcode {top:#04x}, {len} bytes) at byte {at}"
                )))
            } else {
                let record = file.read_at(at, RECORD_HEADER + len)?;
                let parsed = if top == op::CHUNK {
                    chunk_records(&record).map_err(|e| format!("chunk at byte {at}: {e}"))
                } else {
                    Ok(vec![(top, record[RECORD_HEADER as usize..].to_vec())])
                };
                match parsed {
                    Ok(records) => {
                        for (opcode, body) in &records {
                            match state.handle(*opcode, body, &mut summary, &mut on_message)? {
                                Handled::Footer => saw_footer = true,
                                Handled::Ok => {}
                                Handled::Unparseable(e) => {
                                    // A chunk's other records are still good (its CRC held), so
                                    // only a record outside chunks counts its bytes as skipped.
                                    summary.skipped.push(SkippedRange {
                                        offset: at,
                                        bytes: if top == op::CHUNK { 0 } else { end - at },
                                        reason: format!(
                                            "unparseable record (opcode {opcode:#04x}) in the record at byte {at}: {e}"
                                        ),
                                    });
                                }
                            }
                        }
                        Ok(end)
                    }
                    Err(e) => Err(Damage::Bad { end, why: e }),
                }
            }
        };
        match damage {
            Ok(end) => {
                at = end;
                summary.bytes_read = at;
                if saw_footer {
                    break;
                }
            }
            Err(Damage::Bad { end, why }) => {
                // The length field held: step over the record.
                summary.skipped.push(SkippedRange {
                    offset: at,
                    bytes: end - at,
                    reason: why,
                });
                at = end;
                summary.bytes_read = at;
            }
            Err(Damage::Garbage(why)) | Err(Damage::Truncated(why)) => {
                match resync(&mut file, at + 1)? {
                    Some(next) => {
                        summary.skipped.push(SkippedRange {
                            offset: at,
                            bytes: next - at,
                            reason: format!("{why}; resumed at the chunk at byte {next}"),
                        });
                        at = next;
                        summary.bytes_read = at;
                    }
                    None => {
                        summary.bytes_read = file_bytes;
                        summary.stopped_by = Some(why);
                        break;
                    }
                }
            }
        }
    }
    if saw_footer {
        // The footer is not the end: the closing magic follows it. Without it the file was cut
        // in its last bytes (every record is in, but a copy is incomplete and `complete` must
        // not claim otherwise).
        let tail = file.read_at(at, 8)?;
        if tail.as_slice() != MAGIC {
            summary.stopped_by = Some(format!(
                "file ends without the closing MCAP magic after the footer (byte {at}; {} of its \
                 8 bytes present, cut short?)",
                tail.len()
            ));
        }
    }
    summary.complete = saw_footer && summary.stopped_by.is_none() && summary.skipped.is_empty();
    if !saw_footer && summary.stopped_by.is_none() {
        summary.stopped_by = Some("file ends without an MCAP footer".into());
    }
    Ok(summary)
}

enum Damage {
    /// A record whose header is readable but whose content is not (bad CRC, bad compression).
    Bad { end: u64, why: String },
    /// A record header that cannot be right (unknown opcode, absurd length).
    Garbage(String),
    /// A record running past the end of the file: a cut, unless a valid chunk follows.
    Truncated(String),
}

enum Handled {
    Ok,
    Footer,
    Unparseable(String),
}

/// Walks the length-prefixed fields of a record body, checking that each fits in what is left.
struct LengthWalk<'a> {
    rest: Option<&'a [u8]>,
}

impl<'a> LengthWalk<'a> {
    fn new(body: &'a [u8]) -> Self {
        Self { rest: Some(body) }
    }

    fn fixed(mut self, n: usize) -> Self {
        self.rest = self.rest.and_then(|r| r.get(n..));
        self
    }

    /// A u32 length, then that many bytes (MCAP strings and byte arrays).
    fn bytes_u32(mut self) -> Self {
        self.rest = self.rest.and_then(|r| {
            let n = u32::from_le_bytes(r.get(..4)?.try_into().ok()?) as usize;
            r.get(4..)?.get(n..)
        });
        self
    }

    fn string(self) -> Self {
        self.bytes_u32()
    }

    /// A u32 byte length, then string keys and values filling exactly that many bytes.
    fn string_map(mut self) -> Self {
        self.rest = self.rest.and_then(|r| {
            let n = u32::from_le_bytes(r.get(..4)?.try_into().ok()?) as usize;
            let (mut map, after) = (r.get(4..)?.get(..n)?, r.get(4 + n..)?);
            while !map.is_empty() {
                map = LengthWalk::new(map).string().string().rest?;
            }
            Some(after)
        });
        self
    }

    fn ok(&self) -> bool {
        self.rest.is_some()
    }
}

/// Schemas and channels seen so far (they come before the messages that use them).
#[derive(Default)]
struct Channels {
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, ChannelInfo>,
}

impl Channels {
    fn handle(
        &mut self,
        opcode: u8,
        body: &[u8],
        summary: &mut ReadSummary,
        on_message: &mut impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), BagError>,
    ) -> Result<Handled, BagError> {
        // Only the records used below are parsed; mcap's parser reserves a string's claimed
        // length before reading it, so their length prefixes are checked against the record
        // first (a 7 kB bag once asked for 1.9 GB).
        let lengths_fit = match opcode {
            op::SCHEMA => LengthWalk::new(body)
                .fixed(2)
                .string()
                .string()
                .bytes_u32()
                .ok(),
            op::CHANNEL => LengthWalk::new(body)
                .fixed(4)
                .string()
                .string()
                .string_map()
                .ok(),
            op::METADATA => LengthWalk::new(body).string().string_map().ok(),
            op::MESSAGE | op::FOOTER => true,
            _ => return Ok(Handled::Ok),
        };
        if !lengths_fit {
            return Ok(Handled::Unparseable(
                "a length field runs past the end of the record".into(),
            ));
        }
        let record = match mcap::parse_record(opcode, body) {
            Ok(r) => r,
            Err(e) => return Ok(Handled::Unparseable(e.to_string())),
        };
        match record {
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                let (schema_name, schema_encoding) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        message_encoding: c.message_encoding,
                        schema_name,
                        schema_encoding,
                    },
                );
            }
            Record::Message { header, data } => match self.channels.get(&header.channel_id) {
                Some(ch) => {
                    summary.messages += 1;
                    on_message(ch, header.log_time, &data)?;
                }
                None => summary.messages_on_unknown_channels += 1,
            },
            Record::Metadata(m) => {
                summary.metadata.insert(m.name, m.metadata);
            }
            Record::Footer(_) => return Ok(Handled::Footer),
            _ => {}
        }
        Ok(Handled::Ok)
    }
}
