//! `.pnsrec`: every topic of a live system in one file (`pns record`), read
//! back by `pns replay`, the `recording:` source and `pns export`.
//!
//! The payloads are the raw fixed-layout bytes of the wire types (viewed
//! through `bytemuck`, no `unsafe`), so the header says which layout each
//! topic had: a build whose type name or size differs refuses the file
//! instead of misreading it. Layout, all header integers little-endian:
//!
//! ```text
//! file header   magic "\x89PNSREC\n" (8 bytes) | format version u32 |
//!               payload byte order u8 ('L' or 'B') | 3 reserved bytes |
//!               topic count u32 | per topic: id u16, size u32, align u32,
//!               name length u8, name, type-name length u8, type name |
//!               (version 2) CRC-32 u32 of the header after the magic
//! record        topic id u16 | reserved u16 (0) | payload length u32 |
//!               receive time u64 (recorder's CLOCK_MONOTONIC, ns) |
//!               CRC-32 u32 | reserved u32 (0) | payload
//! ```
//!
//! Version 2 (written since) checks its header with a CRC-32 of its own and
//! takes each record's CRC-32 over the record's first 16 bytes (topic id,
//! reserved, length, receive time) and then the payload;
//! version 1 took it over the payload alone, so a damaged receive time went
//! unseen. Both are read.
//!
//! The magic's high-bit first byte and trailing newline catch text-mode
//! mangling; the per-record length (always the topic's declared size, at
//! most [`MAX_PAYLOAD`]) and CRC catch corruption. One recorder writes
//! every record in the order it received them, stamped with a monotonic
//! clock, so receive times never go backwards: a record whose time does,
//! and a second file header where a record should start (two recordings
//! joined, `cat a.pnsrec b.pnsrec`), refuse the file like a corrupt
//! record. Every error names the file, the record number and its byte
//! offset.

use pns_msgs::{Message, Topic};
use std::io::{Read, Write};

/// First bytes of every recording.
pub const MAGIC: [u8; 8] = *b"\x89PNSREC\n";
/// The format version this build writes.
pub const FORMAT_VERSION: u32 = 2;
/// The oldest format version this build still reads (its CRC leaves the
/// record header out).
pub const OLDEST_READ_VERSION: u32 = 1;
/// Largest payload a record may carry, bytes (every PNS sample is far smaller).
pub const MAX_PAYLOAD: usize = 64 * 1024;
/// File extension of recordings.
pub const EXTENSION: &str = "pnsrec";
const RECORD_HEADER: usize = 24;
/// The record-header bytes that version 2's CRC covers (all but the CRC
/// and the reserved word after it).
const CRC_COVERED_HEADER: usize = 16;

/// The CRC of one record as `version` computes it.
fn record_crc(version: u32, head: &[u8], payload: &[u8]) -> u32 {
    let mut hasher = crc32fast::Hasher::new();
    if version >= 2 {
        hasher.update(head.get(..CRC_COVERED_HEADER).unwrap_or(head));
    }
    hasher.update(payload);
    hasher.finalize()
}

/// True when `bytes` (the start of a file) begin with the recording magic.
pub fn has_magic(bytes: &[u8]) -> bool {
    bytes.starts_with(&MAGIC)
}

/// Byte order of the payloads this build writes.
fn native_order() -> u8 {
    if cfg!(target_endian = "little") {
        b'L'
    } else {
        b'B'
    }
}

/// One topic as the recording build laid it out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicEntry {
    /// Id used by the records.
    pub id: u16,
    /// Topic name (`imu`, ...).
    pub name: String,
    /// Versioned type name (`pns::Imu/v1`).
    pub type_name: String,
    /// Payload size, bytes.
    pub size: u32,
    /// Payload alignment, bytes.
    pub align: u32,
}

impl TopicEntry {
    /// This build's entry for `topic` (its index in [`Topic::ALL`] as id).
    pub fn of(topic: Topic) -> Self {
        let id = Topic::ALL.iter().position(|t| *t == topic).unwrap_or(0);
        Self {
            id: u16::try_from(id).unwrap_or(u16::MAX),
            name: topic.name().to_owned(),
            type_name: topic.type_name().to_owned(),
            size: u32::try_from(topic.payload_size()).unwrap_or(u32::MAX),
            align: 8,
        }
    }
}

/// What a recording says about itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingHeader {
    /// Format version.
    pub version: u32,
    /// Payload byte order (`b'L'` or `b'B'`).
    pub byte_order: u8,
    /// The recorded topics.
    pub topics: Vec<TopicEntry>,
}

impl RecordingHeader {
    /// The entry of the topic named `name`.
    pub fn entry(&self, name: &str) -> Option<&TopicEntry> {
        self.topics.iter().find(|t| t.name == name)
    }

    fn entry_by_id(&self, id: u16) -> Option<&TopicEntry> {
        self.topics.iter().find(|t| t.id == id)
    }

    /// The record id of `topic` when it was recorded with this build's
    /// layout; `Ok(None)` when it was not recorded; an error naming the
    /// topic when its type name, size or byte order differ.
    pub fn check_layout(&self, topic: Topic) -> Result<Option<u16>, LayoutError> {
        let Some(entry) = self.entry(topic.name()) else {
            return Ok(None);
        };
        let size_here = u32::try_from(topic.payload_size()).unwrap_or(u32::MAX);
        if entry.type_name != topic.type_name()
            || entry.size != size_here
            || self.byte_order != native_order()
        {
            return Err(LayoutError {
                topic: topic.name().to_owned(),
                recorded: format!(
                    "{} ({} bytes, {})",
                    entry.type_name,
                    entry.size,
                    order_name(self.byte_order)
                ),
                here: format!(
                    "{} ({} bytes, {})",
                    topic.type_name(),
                    size_here,
                    order_name(native_order())
                ),
            });
        }
        Ok(Some(entry.id))
    }
}

fn order_name(order: u8) -> &'static str {
    match order {
        b'L' => "little-endian",
        b'B' => "big-endian",
        _ => "unknown byte order",
    }
}

/// A topic recorded with another layout than this build's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "topic {topic} was recorded as {recorded} but this build has {here}: the layouts differ, refusing to replay it"
)]
pub struct LayoutError {
    /// Topic name.
    pub topic: String,
    /// Type name, size and byte order in the recording.
    pub recorded: String,
    /// The same in this build.
    pub here: String,
}

/// Why a recording cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum PnsrecError {
    /// Not a recording at all.
    #[error("{origin}: not a PNS recording (no .pnsrec magic at byte 0)")]
    NotARecording {
        /// The file.
        origin: String,
    },
    /// Written by a newer format.
    #[error(
        "{origin}: .pnsrec format version {version}; this build reads versions {OLDEST_READ_VERSION} to {FORMAT_VERSION}"
    )]
    UnsupportedVersion {
        /// The file.
        origin: String,
        /// Its version.
        version: u32,
    },
    /// The header is damaged.
    #[error("{origin}: damaged header at byte {offset}: {reason}")]
    BadHeader {
        /// The file.
        origin: String,
        /// Where.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// The file ends inside a record.
    #[error(
        "{origin}: truncated: record {record} at byte {offset} needs {needed} bytes, the file ends after {got}"
    )]
    Truncated {
        /// The file.
        origin: String,
        /// Record number, from 0.
        record: u64,
        /// Byte offset of the record.
        offset: u64,
        /// Bytes the record needs.
        needed: usize,
        /// Bytes there were.
        got: usize,
    },
    /// A record is damaged.
    #[error("{origin}: corrupt record {record} at byte {offset}: {reason}")]
    Corrupt {
        /// The file.
        origin: String,
        /// Record number, from 0.
        record: u64,
        /// Byte offset of the record.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A record's receive time is before the previous record's: one
    /// recorder stamps them in order with a monotonic clock, so the file
    /// was put together from pieces or damaged.
    #[error(
        "{origin}: record {record} at byte {offset}: receive time {recv_ns} ns goes backwards (the record before it has {previous_ns} ns): not one recording in order (two joined?), refusing it"
    )]
    TimeBackwards {
        /// The file.
        origin: String,
        /// Record number, from 0.
        record: u64,
        /// Byte offset of the record.
        offset: u64,
        /// Its receive time, ns.
        recv_ns: u64,
        /// The previous record's, ns.
        previous_ns: u64,
    },
    /// A file header where a record should start: two recordings joined
    /// into one file.
    #[error(
        "{origin}: a second .pnsrec file header at byte {offset}, where record {record} should start: two recordings joined into one file (cat a.pnsrec b.pnsrec?); replay each on its own"
    )]
    SecondHeader {
        /// The file.
        origin: String,
        /// Record number, from 0, the header stands in for.
        record: u64,
        /// Byte offset of the second header.
        offset: u64,
    },
    /// Reading or writing failed.
    #[error("{origin}: {source}")]
    Io {
        /// The file.
        origin: String,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Writes a recording.
pub struct Writer<W: Write> {
    out: W,
    sizes: Vec<(u16, u32)>,
    records: u64,
    last_recv_ns: u64,
}

impl<W: Write> Writer<W> {
    /// Writes the header for every topic of this build.
    pub fn new(out: W) -> std::io::Result<Self> {
        let entries: Vec<TopicEntry> = Topic::ALL.into_iter().map(TopicEntry::of).collect();
        Self::with_entries(out, &entries)
    }

    /// Writes the header with the given entries (converters; tests that
    /// make a recording of another build).
    pub fn with_entries(mut out: W, entries: &[TopicEntry]) -> std::io::Result<Self> {
        let invalid = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, m);
        let mut header = Vec::with_capacity(512);
        header.extend(FORMAT_VERSION.to_le_bytes());
        header.extend([native_order(), 0, 0, 0]);
        let count = u32::try_from(entries.len()).map_err(|_| invalid("too many topics".into()))?;
        header.extend(count.to_le_bytes());
        for e in entries {
            header.extend(e.id.to_le_bytes());
            header.extend(e.size.to_le_bytes());
            header.extend(e.align.to_le_bytes());
            for text in [&e.name, &e.type_name] {
                let len = u8::try_from(text.len())
                    .map_err(|_| invalid(format!("name {text:?} is too long")))?;
                header.push(len);
                header.extend(text.as_bytes());
            }
        }
        let crc = crc32fast::hash(&header);
        out.write_all(&MAGIC)?;
        out.write_all(&header)?;
        out.write_all(&crc.to_le_bytes())?;
        Ok(Self {
            out,
            sizes: entries.iter().map(|e| (e.id, e.size)).collect(),
            records: 0,
            last_recv_ns: 0,
        })
    }

    /// Appends one record with raw payload bytes (their length must be
    /// the topic's declared size; `recv_ns` never before the previous
    /// record's, or the readers would refuse the file).
    pub fn write_raw(
        &mut self,
        topic_id: u16,
        recv_ns: u64,
        payload: &[u8],
    ) -> std::io::Result<()> {
        let declared = self.sizes.iter().find(|(id, _)| *id == topic_id);
        if declared.is_none_or(|(_, size)| *size as usize != payload.len()) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "record of topic id {topic_id}: {} bytes do not match its declared size",
                    payload.len()
                ),
            ));
        }
        if recv_ns < self.last_recv_ns {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "record {}: receive time {recv_ns} ns is before the previous record's {} ns",
                    self.records, self.last_recv_ns
                ),
            ));
        }
        let len = u32::try_from(payload.len()).unwrap_or(u32::MAX);
        let mut head = [0u8; RECORD_HEADER];
        head[0..2].copy_from_slice(&topic_id.to_le_bytes());
        head[4..8].copy_from_slice(&len.to_le_bytes());
        head[8..16].copy_from_slice(&recv_ns.to_le_bytes());
        let crc = record_crc(FORMAT_VERSION, &head, payload);
        head[16..20].copy_from_slice(&crc.to_le_bytes());
        self.out.write_all(&head)?;
        self.out.write_all(payload)?;
        self.records += 1;
        self.last_recv_ns = recv_ns;
        Ok(())
    }

    /// Appends one sample of this build, received at `recv_ns`.
    pub fn write<M: Message>(&mut self, recv_ns: u64, sample: &M) -> std::io::Result<()> {
        let id = TopicEntry::of(M::TOPIC).id;
        self.write_raw(id, recv_ns, bytemuck::bytes_of(sample))
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Flushes and returns the stream.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// One record, borrowed from the reader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordRef<'a> {
    /// Record number, from 0.
    pub index: u64,
    /// Byte offset of the record in the file.
    pub offset: u64,
    /// Topic id (see [`RecordingHeader::topics`]).
    pub topic_id: u16,
    /// When the recorder received it (its CLOCK_MONOTONIC), ns.
    pub recv_ns: u64,
    /// The raw payload.
    pub payload: &'a [u8],
}

impl RecordRef<'_> {
    /// The payload as `M` (None when its size is not `M`'s).
    pub fn decode<M: Message>(&self) -> Option<M> {
        decode(self.payload)
    }
}

/// Reads `payload` as an `M` (None when its size differs).
pub fn decode<M: Message>(payload: &[u8]) -> Option<M> {
    bytemuck::try_pod_read_unaligned(payload).ok()
}

/// Reads a recording record by record; the payload buffer is reused.
pub struct Reader<R: Read> {
    input: R,
    origin: String,
    header: RecordingHeader,
    offset: u64,
    record: u64,
    last_recv_ns: u64,
    buffer: Vec<u8>,
}

/// The `N` bytes of `bytes` at `at`.
fn le<const N: usize>(bytes: &[u8], at: usize) -> Option<[u8; N]> {
    bytes.get(at..at + N)?.try_into().ok()
}

/// Reads into `buf` until it is full or the input ends; the bytes read.
fn read_full<R: Read>(input: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        let Some(rest) = buf.get_mut(got..) else {
            break;
        };
        match input.read(rest) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

struct HeaderCursor<'a, R: Read> {
    input: &'a mut R,
    origin: &'a str,
    offset: u64,
    /// The header bytes read after the magic.
    crc: crc32fast::Hasher,
}

impl<R: Read> HeaderCursor<'_, R> {
    fn bytes<const N: usize>(&mut self, what: &str) -> Result<[u8; N], PnsrecError> {
        let mut buf = [0u8; N];
        let got = read_full(self.input, &mut buf).map_err(|source| PnsrecError::Io {
            origin: self.origin.to_owned(),
            source,
        })?;
        if got < N {
            return Err(PnsrecError::BadHeader {
                origin: self.origin.to_owned(),
                offset: self.offset + got as u64,
                reason: format!("the file ends inside the header ({what})"),
            });
        }
        self.offset += N as u64;
        self.crc.update(&buf);
        Ok(buf)
    }

    fn text(&mut self, what: &str) -> Result<String, PnsrecError> {
        let [len] = self.bytes::<1>(what)?;
        let at = self.offset;
        let mut buf = vec![0u8; usize::from(len)];
        let got = read_full(self.input, &mut buf).map_err(|source| PnsrecError::Io {
            origin: self.origin.to_owned(),
            source,
        })?;
        if got < buf.len() {
            return Err(PnsrecError::BadHeader {
                origin: self.origin.to_owned(),
                offset: at + got as u64,
                reason: format!("the file ends inside the header ({what})"),
            });
        }
        self.offset += buf.len() as u64;
        self.crc.update(&buf);
        String::from_utf8(buf).map_err(|_| PnsrecError::BadHeader {
            origin: self.origin.to_owned(),
            offset: at,
            reason: format!("{what} is not UTF-8"),
        })
    }
}

impl<R: Read> Reader<R> {
    /// Reads and checks the header; `origin` names the file in errors.
    pub fn new(mut input: R, origin: &str) -> Result<Self, PnsrecError> {
        let mut c = HeaderCursor {
            input: &mut input,
            origin,
            offset: 0,
            crc: crc32fast::Hasher::new(),
        };
        let mut magic = [0u8; 8];
        let got = read_full(c.input, &mut magic).map_err(|source| PnsrecError::Io {
            origin: origin.to_owned(),
            source,
        })?;
        if got < MAGIC.len() || magic != MAGIC {
            return Err(PnsrecError::NotARecording {
                origin: origin.to_owned(),
            });
        }
        c.offset = MAGIC.len() as u64;
        let version = u32::from_le_bytes(c.bytes::<4>("format version")?);
        if !(OLDEST_READ_VERSION..=FORMAT_VERSION).contains(&version) {
            return Err(PnsrecError::UnsupportedVersion {
                origin: origin.to_owned(),
                version,
            });
        }
        let [byte_order, _, _, _] = c.bytes::<4>("byte order")?;
        let count_at = c.offset;
        let count = u32::from_le_bytes(c.bytes::<4>("topic count")?);
        if count > 256 {
            return Err(PnsrecError::BadHeader {
                origin: origin.to_owned(),
                offset: count_at,
                reason: format!("{count} topics is implausible"),
            });
        }
        let mut topics: Vec<TopicEntry> = Vec::new();
        for _ in 0..count {
            let at = c.offset;
            let id = u16::from_le_bytes(c.bytes::<2>("topic id")?);
            let size = u32::from_le_bytes(c.bytes::<4>("topic size")?);
            let align = u32::from_le_bytes(c.bytes::<4>("topic alignment")?);
            let name = c.text("topic name")?;
            let type_name = c.text("type name")?;
            let bad = |reason: String| PnsrecError::BadHeader {
                origin: origin.to_owned(),
                offset: at,
                reason,
            };
            if size == 0 || size as usize > MAX_PAYLOAD {
                return Err(bad(format!(
                    "topic {name}: size {size} bytes is implausible"
                )));
            }
            if topics.iter().any(|t| t.id == id || t.name == name) {
                return Err(bad(format!("topic {name} (id {id}) appears twice")));
            }
            topics.push(TopicEntry {
                id,
                name,
                type_name,
                size,
                align,
            });
        }
        if version >= 2 {
            let at = c.offset;
            let expected = c.crc.clone().finalize();
            let crc = u32::from_le_bytes(c.bytes::<4>("header CRC")?);
            if crc != expected {
                return Err(PnsrecError::BadHeader {
                    origin: origin.to_owned(),
                    offset: at,
                    reason: "the header fails its CRC".to_owned(),
                });
            }
        }
        let offset = c.offset;
        Ok(Self {
            input,
            origin: origin.to_owned(),
            header: RecordingHeader {
                version,
                byte_order,
                topics,
            },
            offset,
            record: 0,
            last_recv_ns: 0,
            buffer: Vec::with_capacity(512),
        })
    }

    /// The header.
    pub fn header(&self) -> &RecordingHeader {
        &self.header
    }

    /// The file name used in errors.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The next record; `Ok(None)` at a clean end of file.
    pub fn next_record(&mut self) -> Result<Option<RecordRef<'_>>, PnsrecError> {
        let (record, offset) = (self.record, self.offset);
        let io = |source| PnsrecError::Io {
            origin: self.origin.clone(),
            source,
        };
        let mut head = [0u8; RECORD_HEADER];
        let got = read_full(&mut self.input, &mut head).map_err(io)?;
        if got == 0 {
            return Ok(None);
        }
        if got >= MAGIC.len() && has_magic(&head) {
            return Err(PnsrecError::SecondHeader {
                origin: self.origin.clone(),
                record,
                offset,
            });
        }
        let truncated = |needed: usize, got: usize| PnsrecError::Truncated {
            origin: self.origin.clone(),
            record,
            offset,
            needed,
            got,
        };
        if got < RECORD_HEADER {
            return Err(truncated(RECORD_HEADER, got));
        }
        let u16_at = |i: usize| le::<2>(&head, i).map_or(u16::MAX, u16::from_le_bytes);
        let u32_at = |i: usize| le::<4>(&head, i).map_or(u32::MAX, u32::from_le_bytes);
        let topic_id = u16_at(0);
        let len = u32_at(4) as usize;
        let recv_ns = le::<8>(&head, 8).map_or(0, u64::from_le_bytes);
        let crc = u32_at(16);
        let corrupt = |reason: String| PnsrecError::Corrupt {
            origin: self.origin.clone(),
            record,
            offset,
            reason,
        };
        if u16_at(2) != 0 || u32_at(20) != 0 {
            return Err(corrupt("reserved bytes are not zero".to_owned()));
        }
        let Some(entry) = self.header.entry_by_id(topic_id) else {
            return Err(corrupt(format!("topic id {topic_id} is not in the header")));
        };
        if len != entry.size as usize {
            return Err(corrupt(format!(
                "topic {} payload of {len} bytes, the header declares {}",
                entry.name, entry.size
            )));
        }
        self.buffer.resize(len, 0);
        let got =
            read_full(&mut self.input, &mut self.buffer).map_err(|source| PnsrecError::Io {
                origin: self.origin.clone(),
                source,
            })?;
        if got < len {
            return Err(truncated(RECORD_HEADER + len, RECORD_HEADER + got));
        }
        if record_crc(self.header.version, &head, &self.buffer) != crc {
            let what = if self.header.version >= 2 {
                "record"
            } else {
                "payload"
            };
            return Err(corrupt(format!(
                "topic {} {what} fails its CRC",
                entry.name
            )));
        }
        if recv_ns < self.last_recv_ns {
            return Err(PnsrecError::TimeBackwards {
                origin: self.origin.clone(),
                record,
                offset,
                recv_ns,
                previous_ns: self.last_recv_ns,
            });
        }
        self.last_recv_ns = recv_ns;
        self.offset += (RECORD_HEADER + len) as u64;
        self.record += 1;
        Ok(Some(RecordRef {
            index: record,
            offset,
            topic_id,
            recv_ns,
            payload: &self.buffer,
        }))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]
    use super::*;
    use pns_msgs::{Header, Imu, Nav};

    fn imu(seq: u64) -> Imu {
        Imu {
            header: Header {
                seq,
                sensor_time_ns: seq * 10_000_000,
                ..Header::default()
            },
            acc_mps2: [0.1, -0.2, -9.81],
            gyro_radps: [0.01, f64::NAN, -0.03],
            mag_ut: [20.0, -3.0, 42.0],
            temperature_c: 24.5,
            status: 3,
            reserved: 0,
        }
    }

    fn recording(samples: u64) -> Vec<u8> {
        let mut w = Writer::new(Vec::new()).unwrap();
        for i in 0..samples {
            w.write(100 + 2 * i, &imu(i)).unwrap();
            w.write(
                101 + 2 * i,
                &Nav {
                    east_m: i as f64,
                    ..Nav::default()
                },
            )
            .unwrap();
        }
        assert_eq!(w.records(), 2 * samples);
        w.finish().unwrap()
    }

    fn read_all(bytes: &[u8]) -> Result<Vec<(u16, u64, Vec<u8>)>, PnsrecError> {
        let mut r = Reader::new(bytes, "t.pnsrec")?;
        let mut out = Vec::new();
        while let Some(rec) = r.next_record()? {
            out.push((rec.topic_id, rec.recv_ns, rec.payload.to_vec()));
        }
        Ok(out)
    }

    #[test]
    fn samples_round_trip_bit_for_bit() {
        let bytes = recording(3);
        assert!(has_magic(&bytes));
        let mut r = Reader::new(bytes.as_slice(), "t.pnsrec").unwrap();
        assert_eq!(r.header().version, FORMAT_VERSION);
        assert_eq!(r.header().topics.len(), Topic::ALL.len());
        let imu_id = r.header().check_layout(Topic::Imu).unwrap().unwrap();
        let mut seen = 0;
        while let Some(rec) = r.next_record().unwrap() {
            if rec.topic_id == imu_id {
                let got: Imu = rec.decode().unwrap();
                let want = imu(seen);
                // NaN != NaN: compare the bytes.
                assert_eq!(bytemuck::bytes_of(&got), bytemuck::bytes_of(&want));
                assert_eq!(rec.recv_ns, 100 + 2 * seen);
                seen += 1;
            }
        }
        assert_eq!(seen, 3);
    }

    #[test]
    fn a_file_without_the_magic_is_not_a_recording() {
        let err = Reader::new(&b"t_s,ax,ay\n1,2,3\n"[..], "input.csv")
            .err()
            .unwrap();
        assert!(matches!(err, PnsrecError::NotARecording { .. }));
        assert!(err.to_string().contains("input.csv"), "{err}");
        assert!(Reader::new(&b""[..], "empty").is_err());
    }

    #[test]
    fn a_newer_format_version_is_refused() {
        let mut bytes = recording(1);
        bytes[8] = 3;
        let err = Reader::new(bytes.as_slice(), "t.pnsrec").err().unwrap();
        assert!(
            err.to_string()
                .contains("format version 3; this build reads versions 1 to 2"),
            "{err}"
        );
    }

    #[test]
    fn a_layout_change_is_refused_naming_the_topic() {
        let mut entries: Vec<TopicEntry> = Topic::ALL.into_iter().map(TopicEntry::of).collect();
        entries[1].type_name = "pns::Imu/v0".to_owned();
        entries[1].size = 120;
        let w = Writer::with_entries(Vec::new(), &entries).unwrap();
        let bytes = w.finish().unwrap();
        let r = Reader::new(bytes.as_slice(), "old.pnsrec").unwrap();
        let err = r.header().check_layout(Topic::Imu).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("topic imu"), "{text}");
        assert!(text.contains("pns::Imu/v0 (120 bytes"), "{text}");
        assert!(text.contains("pns::Imu/v1 (128 bytes"), "{text}");
        // The other topics are as in this build.
        assert!(r.header().check_layout(Topic::Nav).unwrap().is_some());
    }

    #[test]
    fn a_topic_that_was_not_recorded_is_none() {
        let entries = [TopicEntry::of(Topic::Nav)];
        let bytes = Writer::with_entries(Vec::new(), &entries)
            .unwrap()
            .finish()
            .unwrap();
        let r = Reader::new(bytes.as_slice(), "t.pnsrec").unwrap();
        assert_eq!(r.header().check_layout(Topic::Imu).unwrap(), None);
    }

    #[test]
    fn truncation_anywhere_is_reported_with_record_and_offset() {
        let bytes = recording(2);
        let full = read_all(&bytes).unwrap().len();
        assert_eq!(full, 4);
        let header_len = Reader::new(bytes.as_slice(), "t").unwrap().offset as usize;
        // Cut inside the header, then inside every part of the records.
        for cut in 1..bytes.len() {
            let result = read_all(&bytes[..cut]);
            if cut < header_len {
                assert!(result.is_err(), "cut at {cut}");
                continue;
            }
            let record_starts = [
                header_len,
                header_len + 24 + 128,
                header_len + 2 * 24 + 128 + size_of::<Nav>(),
                header_len + 3 * 24 + 2 * 128 + size_of::<Nav>(),
            ];
            if record_starts.contains(&cut) {
                assert!(result.is_ok(), "clean cut at {cut}");
                continue;
            }
            let err = result.err().unwrap_or_else(|| panic!("cut at {cut}"));
            let text = err.to_string();
            assert!(
                matches!(err, PnsrecError::Truncated { .. }),
                "cut at {cut}: {text}"
            );
            assert!(text.contains("t.pnsrec: truncated: record"), "{text}");
            assert!(text.contains("at byte"), "{text}");
        }
    }

    #[test]
    fn corruption_is_reported_with_record_and_offset() {
        let bytes = recording(2);
        let header_len = Reader::new(bytes.as_slice(), "t").unwrap().offset as usize;
        let second = header_len + 24 + 128;
        // A flipped payload bit.
        let mut flipped = bytes.clone();
        flipped[second + 24 + 50] ^= 0x10;
        let err = read_all(&flipped).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!("t.pnsrec: corrupt record 1 at byte {second}: topic nav record fails its CRC")
        );
        // An unknown topic id.
        let mut unknown = bytes.clone();
        unknown[second] = 99;
        let err = read_all(&unknown).unwrap_err();
        assert!(err.to_string().contains("topic id 99"), "{err}");
        // A length that is not the topic's.
        let mut long = bytes;
        long[second + 4] = 0xff;
        let err = read_all(&long).unwrap_err();
        let declared = format!("the header declares {}", size_of::<Nav>());
        assert!(err.to_string().contains(&declared), "{err}");
    }

    /// Byte offsets of the records of `recording(n)`.
    fn record_starts(bytes: &[u8]) -> Vec<usize> {
        let mut r = Reader::new(bytes, "t").unwrap();
        let mut starts = Vec::new();
        while let Some(rec) = r.next_record().unwrap() {
            starts.push(rec.offset as usize);
        }
        starts
    }

    /// Rewrites the receive time of the record at `at` and its version-2 CRC.
    fn restamp(bytes: &mut [u8], at: usize, recv_ns: u64) {
        bytes[at + 8..at + 16].copy_from_slice(&recv_ns.to_le_bytes());
        let len = u32::from_le_bytes(bytes[at + 4..at + 8].try_into().unwrap()) as usize;
        let payload = bytes[at + 24..at + 24 + len].to_vec();
        let crc = record_crc(2, &bytes[at..at + 24], &payload);
        bytes[at + 16..at + 20].copy_from_slice(&crc.to_le_bytes());
    }

    /// The same recording in version 1's layout (no header CRC), its
    /// records' CRCs left as version 2 computed them.
    fn without_header_crc(bytes: &[u8]) -> (Vec<u8>, Vec<usize>) {
        let first = record_starts(bytes)[0];
        let starts = record_starts(bytes).iter().map(|at| at - 4).collect();
        let mut v1 = [&bytes[..first - 4], &bytes[first..]].concat();
        v1[8..12].copy_from_slice(&1u32.to_le_bytes());
        (v1, starts)
    }

    /// The same recording as version 1 wrote it (no header CRC, the CRC of
    /// the payload alone).
    fn as_version_1(bytes: &[u8]) -> Vec<u8> {
        let (mut v1, starts) = without_header_crc(bytes);
        for at in starts {
            let len = u32::from_le_bytes(v1[at + 4..at + 8].try_into().unwrap()) as usize;
            let crc = crc32fast::hash(&v1[at + 24..at + 24 + len]);
            v1[at + 16..at + 20].copy_from_slice(&crc.to_le_bytes());
        }
        v1
    }

    #[test]
    fn a_damaged_header_fails_its_crc() {
        let mut bytes = recording(1);
        // A letter of a topic's type name.
        let at = bytes.windows(4).position(|w| w == b"pns:").unwrap() + 1;
        bytes[at] ^= 0x20;
        let err = read_all(&bytes).unwrap_err().to_string();
        assert!(
            err.contains("damaged header") && err.contains("the header fails its CRC"),
            "{err}"
        );
    }

    #[test]
    fn a_damaged_receive_time_fails_the_crc() {
        let mut bytes = recording(2);
        let second = record_starts(&bytes)[1];
        bytes[second + 10] ^= 0x01;
        let err = read_all(&bytes).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!("t.pnsrec: corrupt record 1 at byte {second}: topic nav record fails its CRC")
        );
    }

    #[test]
    fn a_receive_time_going_backwards_is_refused_with_record_and_offset() {
        let mut bytes = recording(2);
        let third = record_starts(&bytes)[2];
        // Record 1 was received at 101 ns; record 2 now says 50.
        restamp(&mut bytes, third, 50);
        let err = read_all(&bytes).unwrap_err();
        assert!(matches!(err, PnsrecError::TimeBackwards { .. }), "{err}");
        let text = err.to_string();
        assert!(
            text.starts_with(&format!(
                "t.pnsrec: record 2 at byte {third}: receive time 50 ns goes backwards (the record before it has 101 ns)"
            )),
            "{text}"
        );
        // The same time twice is in order (two topics drained at one instant).
        let mut same = recording(2);
        restamp(&mut same, third, 101);
        assert_eq!(read_all(&same).unwrap().len(), 4);
    }

    #[test]
    fn a_doubled_file_is_refused_at_its_second_header() {
        let one = recording(2);
        let doubled = [one.clone(), one.clone()].concat();
        let err = read_all(&doubled).unwrap_err();
        assert!(matches!(err, PnsrecError::SecondHeader { .. }), "{err}");
        assert_eq!(
            err.to_string(),
            format!(
                "t.pnsrec: a second .pnsrec file header at byte {}, where record 4 should start: two recordings joined into one file (cat a.pnsrec b.pnsrec?); replay each on its own",
                one.len()
            )
        );
        // A version 1 file doubled is refused the same way.
        let v1 = as_version_1(&one);
        let err = read_all(&[v1.clone(), v1].concat()).unwrap_err();
        assert!(matches!(err, PnsrecError::SecondHeader { .. }), "{err}");
    }

    #[test]
    fn version_1_files_still_read_and_their_times_are_checked() {
        let v2 = recording(2);
        let v1 = as_version_1(&v2);
        assert_eq!(Reader::new(v1.as_slice(), "t").unwrap().header().version, 1);
        assert_eq!(read_all(&v1).unwrap(), read_all(&v2).unwrap());
        // Version 1's CRC leaves the time out, so the time check catches it.
        let mut back = v1.clone();
        let third = record_starts(&v1)[2];
        back[third + 8..third + 16].copy_from_slice(&50u64.to_le_bytes());
        let err = read_all(&back).unwrap_err();
        assert!(matches!(err, PnsrecError::TimeBackwards { .. }), "{err}");
        // A version 2 CRC on a version 1 file is a corrupt record.
        let (mixed, _) = without_header_crc(&v2);
        let err = read_all(&mixed).unwrap_err();
        assert!(
            err.to_string().contains("topic imu payload fails its CRC"),
            "{err}"
        );
    }

    #[test]
    fn the_writer_refuses_a_receive_time_going_backwards() {
        let mut w = Writer::new(Vec::new()).unwrap();
        w.write(10, &imu(0)).unwrap();
        w.write(10, &imu(1)).unwrap();
        let err = w.write(9, &imu(2)).unwrap_err();
        assert!(
            err.to_string()
                .contains("before the previous record's 10 ns")
        );
        assert_eq!(w.records(), 2);
    }

    #[test]
    fn the_writer_refuses_a_payload_of_the_wrong_size() {
        let mut w = Writer::new(Vec::new()).unwrap();
        assert!(w.write_raw(1, 0, &[0u8; 12]).is_err());
        assert!(w.write_raw(77, 0, &[0u8; 128]).is_err());
    }
}
