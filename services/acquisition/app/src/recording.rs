//! The `recording:FILE` source: the raw input topics (session, imu, baro,
//! gnss) of a `.pnsrec` file, published again as acquisition published
//! them, so that the downstream stages reproduce the recorded run.
//!
//! The recorder drains its subscribers topic by topic, so the file order
//! across topics is not the publish order. Each input topic therefore gets
//! its own cursor over the file, and rows are rebuilt by sensor time: every
//! IMU sample is a row, a barometer sample or GNSS fix joins the first row
//! at or after its own time (as acquisition published them with their row).
//! Memory stays constant whatever the length of the recording.

use pns_formats::pnsrec::{self, LayoutError, PnsrecError, Reader};
use pns_msgs::{Baro, Gnss, Header, Imu, Message, Session, Topic};
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

/// Why a recording cannot be used as a source.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file cannot be opened.
    #[error("{path}: {source}")]
    Open {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a readable recording (names the record and offset).
    #[error(transparent)]
    Format(#[from] PnsrecError),
    /// An input topic was recorded with another layout.
    #[error("{path}: {source}")]
    Layout {
        /// The file.
        path: String,
        /// Which topic differs and how.
        source: LayoutError,
    },
    /// The recording has no IMU samples to replay.
    #[error("{path}: the recording has no imu topic; nothing to replay")]
    NoImu {
        /// The file.
        path: String,
    },
}

/// One input topic's samples, in file order, end-of-stream markers skipped.
struct Cursor<M: Message> {
    reader: Reader<BufReader<File>>,
    id: u16,
    pending: Option<M>,
}

impl<M: Message> Cursor<M> {
    fn open(path: &Path, shown: &str) -> Result<Option<Self>, RecordingError> {
        let file = File::open(path).map_err(|source| RecordingError::Open {
            path: shown.to_owned(),
            source,
        })?;
        let reader = Reader::new(BufReader::new(file), shown)?;
        let id =
            reader
                .header()
                .check_layout(M::TOPIC)
                .map_err(|source| RecordingError::Layout {
                    path: shown.to_owned(),
                    source,
                })?;
        Ok(id.map(|id| Self {
            reader,
            id,
            pending: None,
        }))
    }

    fn peek(&mut self) -> Result<Option<&M>, RecordingError> {
        while self.pending.is_none() {
            let Some(record) = self.reader.next_record()? else {
                return Ok(None);
            };
            if record.topic_id != self.id {
                continue;
            }
            // The size was checked against the header, which matches this build.
            if let Some(sample) = record.decode::<M>()
                && !sample.header().is_end_of_stream()
            {
                self.pending = Some(sample);
            }
        }
        Ok(self.pending.as_ref())
    }

    fn next(&mut self) -> Result<Option<M>, RecordingError> {
        self.peek()?;
        Ok(self.pending.take())
    }

    /// The next sample when its sensor time is at most `t_ns`.
    fn next_until(&mut self, t_ns: u64) -> Result<Option<M>, RecordingError> {
        match self.peek()? {
            Some(m) if m.header().sensor_time_ns <= t_ns => Ok(self.pending.take()),
            _ => Ok(None),
        }
    }
}

/// Only the sensor time survives: the runtime stamps sequence, origin and
/// publish times again.
fn fresh<M: Message>(mut m: M) -> M {
    let t = m.header().sensor_time_ns;
    *m.header_mut() = Header {
        sensor_time_ns: t,
        ..Header::default()
    };
    m
}

/// An IMU sample with the barometer sample and GNSS fix that came with it.
pub type RecordedRow = (Imu, Option<Baro>, Option<Gnss>);

/// The input topics of a recording, as rows.
pub struct RecordingSource {
    session: Option<Session>,
    imu: Cursor<Imu>,
    baro: Option<Cursor<Baro>>,
    gnss: Option<Cursor<Gnss>>,
}

impl RecordingSource {
    /// Opens `path` and checks the layouts of the input topics.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let shown = path.display().to_string();
        let imu = Cursor::<Imu>::open(path, &shown)?.ok_or_else(|| RecordingError::NoImu {
            path: shown.clone(),
        })?;
        let session = match Cursor::<Session>::open(path, &shown)? {
            Some(mut c) => c.next()?.map(fresh),
            None => None,
        };
        Ok(Self {
            session,
            imu,
            baro: Cursor::open(path, &shown)?,
            gnss: Cursor::open(path, &shown)?,
        })
    }

    /// The recorded session (header cleared), when there was one.
    pub fn session(&self) -> Option<Session> {
        self.session
    }

    /// The next row: an IMU sample with the barometer sample and GNSS fix
    /// that came with it; None at the end.
    pub fn next_row(&mut self) -> Result<Option<RecordedRow>, RecordingError> {
        let Some(imu) = self.imu.next()? else {
            return Ok(None);
        };
        let t = imu.header.sensor_time_ns;
        let baro = match self.baro.as_mut() {
            Some(c) => c.next_until(t)?.map(fresh),
            None => None,
        };
        let gnss = match self.gnss.as_mut() {
            Some(c) => c.next_until(t)?.map(fresh),
            None => None,
        };
        Ok(Some((fresh(imu), baro, gnss)))
    }
}

/// True when `path` starts with the `.pnsrec` magic (false when unreadable).
pub fn is_recording_file(path: &Path) -> bool {
    use std::io::Read as _;
    let mut magic = [0u8; pnsrec::MAGIC.len()];
    File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok_and(|()| pnsrec::has_magic(&magic))
}

/// The topics a recording source reads.
pub const INPUT_TOPICS: [Topic; 4] = [Topic::Session, Topic::Imu, Topic::Baro, Topic::Gnss];
