//! CSV v1 recordings (`../shared/DESIGN.md` §5): one row per IMU sample,
//! columns by name, `#` lines are comments and `# key: value` lines carry
//! metadata. Required columns `t_s,ax,ay,az,gx,gy,gz,mx,my,mz`; optional
//! `pressure_pa`, `gnss_lat,gnss_lon,gnss_alt,gnss_hacc` (on fix rows) and
//! the PNS extensions `gnss_vacc,gnss_speed,gnss_course,temperature_c`.
//! Extra columns are ignored.
//!
//! Reading and writing are exact: times are decimal seconds parsed to
//! integer nanoseconds, values are printed in Rust's shortest round-trip
//! form, so a simulated walk written and read back is bit-identical.

use crate::sample::{GnssFix, Metadata, RawSample};
use std::io::{Read, Write};

/// Columns every CSV v1 file has.
pub const REQUIRED_COLUMNS: [&str; 10] =
    ["t_s", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"];

/// The header PNS writes.
pub const HEADER: &str = "t_s,ax,ay,az,gx,gy,gz,mx,my,mz,pressure_pa,gnss_lat,gnss_lon,gnss_alt,gnss_hacc,gnss_vacc,gnss_speed,gnss_course,temperature_c";

/// Why a file cannot be read at all.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The stream failed.
    #[error("{origin}: {source}")]
    Io {
        /// File name.
        origin: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// No header row.
    #[error("{origin}: no header row (CSV v1 needs one: {})", REQUIRED_COLUMNS.join(","))]
    MissingHeader {
        /// File name.
        origin: String,
    },
    /// A required column is missing from the header.
    #[error("{origin}:{line}: header lacks the required column {column:?}")]
    MissingColumn {
        /// File name.
        origin: String,
        /// Header line number.
        line: u64,
        /// Missing column.
        column: &'static str,
    },
    /// A bad row in a file read with [`BadRows::Reject`].
    #[error("{origin}:{}: {}", .row.line, .row.kind)]
    Rejected {
        /// File name.
        origin: String,
        /// The first bad row.
        row: RowError,
    },
    /// A `# key: value` line whose value a replay would use is not a
    /// number, not finite, out of range or not UTF-8 text: the file is
    /// refused rather than replayed somewhere else.
    #[error("{origin}:{line}: metadata {key:?}: {reason}")]
    BadMetadata {
        /// File name.
        origin: String,
        /// 1-based line number of the comment.
        line: u64,
        /// The key.
        key: String,
        /// What is wrong with its value.
        reason: String,
    },
}

/// What is wrong with one row (or, for an optional field, why it was ignored).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RowErrorKind {
    /// Fewer fields than the header names.
    #[error("row has {found} fields, the header names {expected}")]
    MissingFields {
        /// Fields found.
        found: usize,
        /// Fields in the header.
        expected: usize,
    },
    /// A required value is empty.
    #[error("column {0:?} is empty")]
    Empty(&'static str),
    /// A value is not a number.
    #[error("column {column:?}: {value:?} is not a number")]
    NotANumber {
        /// Column.
        column: &'static str,
        /// Text found.
        value: String,
    },
    /// A value is NaN or infinite.
    #[error("column {0:?} is not finite")]
    NotFinite(&'static str),
    /// A value is not UTF-8 text.
    #[error("column {0:?} is not UTF-8 text")]
    NotText(&'static str),
    /// The time does not increase.
    #[error("time {} s does not increase (previous good row {} s)", format_ns_as_seconds(*.t_ns), format_ns_as_seconds(*.previous_ns))]
    TimeNotIncreasing {
        /// This row's time, ns.
        t_ns: u64,
        /// The previous good row's time, ns.
        previous_ns: u64,
    },
    /// The time jumps ahead and the next row goes on from before the jump:
    /// this row is the outlier (a real gap is confirmed by the next row).
    #[error("time {} s jumps ahead of the rows around it (previous good row {}, next row {} s)", format_ns_as_seconds(*.t_ns), .previous_ns.map_or_else(|| "none".to_owned(), |p| format!("{} s", format_ns_as_seconds(p))), format_ns_as_seconds(*.next_ns))]
    TimeOutlier {
        /// This row's time, ns.
        t_ns: u64,
        /// The previous good row's time, ns (none for the first row).
        previous_ns: Option<u64>,
        /// The next row's time, ns.
        next_ns: u64,
    },
    /// A GNSS fix with only some of its position columns.
    #[error("incomplete GNSS fix: {0}")]
    IncompleteFix(&'static str),
    /// The CSV layer failed.
    #[error("unreadable row: {0}")]
    Unreadable(String),
}

/// One bad row (or ignored field): its 1-based line number and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}: {kind}")]
pub struct RowError {
    /// 1-based line number in the file.
    pub line: u64,
    /// What is wrong.
    pub kind: RowErrorKind,
}

/// What to do with bad rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum BadRows {
    /// Skip them, count them and report them.
    #[default]
    Skip,
    /// Refuse the file at the first one.
    Reject,
}

/// Largest |latitude| of a reference point, degrees. At a pole the local
/// tangent plane has no east (its east scale cos(lat) is 0: `90` gave
/// longitudes of 1e11); within 11 km of one (|lat| > 89.9°) a 100 m walk
/// already spans more than 3° of longitude and the plane's lat/lon are no
/// longer a pedestrian's track. Refused beyond.
pub const MAX_REFERENCE_LAT_DEG: f64 = 89.9;

/// Range of a reference height, m (below the Dead Sea shore to above any summit).
pub const REFERENCE_ALT_RANGE_M: (f64, f64) = (-1000.0, 10_000.0);

/// Why a metadata value a replay would use is unusable; None when it is fine.
/// Shared with the importers' command-line flags.
pub fn metadata_value_problem(key: &str, value: f64) -> Option<String> {
    if !value.is_finite() {
        return Some(format!("{value} is not finite"));
    }
    let (lo, hi, what) = match key {
        "declination_deg" => (-180.0, 180.0, "-180..=180°"),
        "reference_lat_deg" => (
            -MAX_REFERENCE_LAT_DEG,
            MAX_REFERENCE_LAT_DEG,
            "|lat| <= 89.9°: a pole has no east",
        ),
        "reference_lon_deg" => (-180.0, 180.0, "-180..=180°"),
        "reference_alt_m" => (
            REFERENCE_ALT_RANGE_M.0,
            REFERENCE_ALT_RANGE_M.1,
            "-1000..=10000 m",
        ),
        "rate_hz" if value > 0.0 => return None,
        "rate_hz" => return Some(format!("{value} is not a positive rate")),
        _ => return None,
    };
    (!(lo..=hi).contains(&value)).then(|| format!("{value} is out of range ({what})"))
}

/// The number of a `key: text` metadata entry a replay uses: `Ok(None)`
/// for a key it does not use, the reason when the text is unusable.
/// Shared with the importers, whose metadata ends up in such a line.
pub fn used_metadata_number(key: &str, text: &str) -> Result<Option<f64>, String> {
    if !USED_METADATA.contains(&key) {
        return Ok(None);
    }
    let number = text
        .parse::<f64>()
        .map_err(|_| format!("{text:?} is not a number"))?;
    match metadata_value_problem(key, number) {
        Some(reason) => Err(reason),
        None => Ok(Some(number)),
    }
}

/// The metadata keys a replay uses: a bad value of one of these refuses the file.
const USED_METADATA: [&str; 5] = [
    "declination_deg",
    "reference_lat_deg",
    "reference_lon_deg",
    "reference_alt_m",
    "rate_hz",
];

#[derive(Debug, Clone, Copy)]
struct Columns {
    required: [usize; 10],
    pressure: Option<usize>,
    lat: Option<usize>,
    lon: Option<usize>,
    alt: Option<usize>,
    hacc: Option<usize>,
    vacc: Option<usize>,
    speed: Option<usize>,
    course: Option<usize>,
    temperature: Option<usize>,
    count: usize,
}

/// The fields of one data row, and the optional fields it ignored.
struct Fields<'a> {
    record: &'a csv::ByteRecord,
    ignored: &'a mut Vec<RowErrorKind>,
}

/// The text of a field (one pair of enclosing double quotes removed: the
/// reader does not interpret quotes, so that a stray one cannot swallow the
/// rows after it).
fn field_text(record: &csv::ByteRecord, index: usize) -> Result<&str, ()> {
    let bytes = record.get(index).unwrap_or_default();
    let bytes = match bytes {
        [b'"', inner @ .., b'"'] => inner,
        other => other,
    };
    std::str::from_utf8(bytes).map(str::trim).map_err(|_| ())
}

/// A number: present, a number, finite.
fn number_of(text: &str, name: &'static str) -> Result<f64, RowErrorKind> {
    if text.is_empty() {
        return Err(RowErrorKind::Empty(name));
    }
    let value = text.parse::<f64>().map_err(|_| RowErrorKind::NotANumber {
        column: name,
        value: text.to_owned(),
    })?;
    if value.is_finite() {
        Ok(value)
    } else {
        Err(RowErrorKind::NotFinite(name))
    }
}

impl Fields<'_> {
    fn text(&self, index: usize, name: &'static str) -> Result<&str, RowErrorKind> {
        field_text(self.record, index).map_err(|()| RowErrorKind::NotText(name))
    }

    /// A required number: present, a number, finite.
    fn number(&self, index: usize, name: &'static str) -> Result<f64, RowErrorKind> {
        number_of(self.text(index, name)?, name)
    }

    /// An optional number, None when the column is absent or the field
    /// empty, or an error when the field is there and bad.
    fn try_optional(
        &self,
        index: Option<usize>,
        name: &'static str,
    ) -> Result<Option<f64>, RowErrorKind> {
        let Some(i) = index else { return Ok(None) };
        let text = self.text(i, name)?;
        if text.is_empty() {
            Ok(None)
        } else {
            number_of(text, name).map(Some)
        }
    }

    /// An optional number; a bad one is ignored (counted) as if missing.
    fn optional(&mut self, index: Option<usize>, name: &'static str) -> Option<f64> {
        self.try_optional(index, name).unwrap_or_else(|kind| {
            self.ignored.push(kind);
            None
        })
    }

    /// The GNSS fix of the row: none when its position columns
    /// (`gnss_lat,gnss_lon,gnss_hacc`, required as a group) are all empty;
    /// a bad or missing one of them drops the fix (counted), not the row.
    fn fix(&mut self, c: &Columns) -> Option<GnssFix> {
        let lat = self.try_optional(c.lat, "gnss_lat");
        let lon = self.try_optional(c.lon, "gnss_lon");
        let hacc = self.try_optional(c.hacc, "gnss_hacc");
        let (lat_deg, lon_deg, hacc_m) = match (lat, lon, hacc) {
            (Ok(None), Ok(None), Ok(None)) => {
                // No fix: a bad value in its other columns is still a bad
                // field, counted like any other.
                for (index, name) in [
                    (c.alt, "gnss_alt"),
                    (c.vacc, "gnss_vacc"),
                    (c.speed, "gnss_speed"),
                    (c.course, "gnss_course"),
                ] {
                    let _ = self.optional(index, name);
                }
                return None;
            }
            (Ok(Some(lat)), Ok(Some(lon)), Ok(Some(hacc))) => (lat, lon, hacc),
            (lat, lon, hacc) => {
                let first_problem = [
                    (lat, "no gnss_lat"),
                    (lon, "no gnss_lon"),
                    (hacc, "no gnss_hacc"),
                ]
                .into_iter()
                .find_map(|(value, missing)| match value {
                    Err(kind) => Some(kind),
                    Ok(None) => Some(RowErrorKind::IncompleteFix(missing)),
                    Ok(Some(_)) => None,
                });
                if let Some(kind) = first_problem {
                    self.ignored.push(kind);
                }
                return None;
            }
        };
        let mut or_nan = |index, name| self.optional(index, name).unwrap_or(f64::NAN);
        Some(GnssFix {
            lat_deg,
            lon_deg,
            alt_m: or_nan(c.alt, "gnss_alt"),
            hacc_m,
            vacc_m: or_nan(c.vacc, "gnss_vacc"),
            speed_mps: or_nan(c.speed, "gnss_speed"),
            course_deg: or_nan(c.course, "gnss_course"),
        })
    }
}

/// A record read ahead: the next data row, or the error reading it.
enum Ahead {
    Row(u64, csv::ByteRecord),
    Failed(CsvError),
}

/// A forward step of more than this many sample periods is a gap (or an
/// outlier): it does not move the reader's estimate of the sample period.
pub const TIME_JUMP_PERIODS: u64 = 10;

/// Streaming CSV v1 reader.
pub struct Reader<R: Read> {
    origin: String,
    records: csv::ByteRecordsIntoIter<R>,
    columns: Columns,
    metadata: Metadata,
    ahead: Option<Ahead>,
    last_t_ns: Option<u64>,
    period_ns: Option<u64>,
    policy: BadRows,
    rejected: Vec<RowError>,
    rejected_count: u64,
    ignored: Vec<RowError>,
    ignored_count: u64,
    row_ignored: Vec<RowErrorKind>,
}

/// Bad rows (and ignored fields) kept for the report; the counts cover all of them.
const MAX_KEPT_ROW_ERRORS: usize = 100;

impl<R: Read> Reader<R> {
    /// Reads the header and the metadata comments before the first data row.
    /// `origin` names the file in every message.
    pub fn new(input: R, origin: &str, policy: BadRows) -> Result<Self, CsvError> {
        let records = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .quoting(false)
            .trim(csv::Trim::All)
            .from_reader(input)
            .into_byte_records();
        let mut reader = Self {
            origin: origin.to_owned(),
            records,
            columns: Columns {
                required: [0; 10],
                pressure: None,
                lat: None,
                lon: None,
                alt: None,
                hacc: None,
                vacc: None,
                speed: None,
                course: None,
                temperature: None,
                count: 0,
            },
            metadata: Metadata::default(),
            ahead: None,
            last_t_ns: None,
            period_ns: None,
            policy,
            rejected: Vec::new(),
            rejected_count: 0,
            ignored: Vec::new(),
            ignored_count: 0,
            row_ignored: Vec::new(),
        };
        let mut header = None;
        while let Some((line, record)) = reader.next_record()? {
            if is_comment(&record) {
                reader.take_metadata(line, &record)?;
            } else if header.is_none() {
                header = Some((line, record));
            } else {
                reader.ahead = Some(Ahead::Row(line, record));
                break;
            }
        }
        let (line, header) = header.ok_or_else(|| CsvError::MissingHeader {
            origin: origin.to_owned(),
        })?;
        reader.columns = reader.columns_of(line, &header)?;
        // The file's nominal rate, when it gives one, is the period the
        // first rows are judged by (without it, the first two rows alone
        // cannot say which of them is out of step).
        reader.period_ns = reader.nominal_rate_hz().map(|hz| (1e9 / hz).round() as u64);
        Ok(reader)
    }

    /// The file's declared sample rate (`# rate_hz`), when it gives one
    /// (checked positive when read).
    pub fn nominal_rate_hz(&self) -> Option<f64> {
        self.metadata
            .entries
            .iter()
            .find(|(k, _)| k == "rate_hz")
            .and_then(|(_, v)| v.parse::<f64>().ok())
            .filter(|hz| hz.is_finite() && *hz > 0.0)
    }

    /// The metadata found before the first data row.
    pub fn metadata(&self) -> &Metadata {
        &self.metadata
    }

    /// Rows skipped so far as bad.
    pub fn rejected_count(&self) -> u64 {
        self.rejected_count
    }

    /// The first bad rows (up to 100), for the report.
    pub fn rejected(&self) -> &[RowError] {
        &self.rejected
    }

    /// Bad optional fields (pressure, temperature, GNSS extras, a fix's
    /// position) of good rows, read as missing.
    pub fn ignored_count(&self) -> u64 {
        self.ignored_count
    }

    /// The first ignored fields (up to 100), for the report.
    pub fn ignored(&self) -> &[RowError] {
        &self.ignored
    }

    fn next_record(&mut self) -> Result<Option<(u64, csv::ByteRecord)>, CsvError> {
        match self.records.next() {
            None => Ok(None),
            Some(Ok(record)) => {
                let line = record.position().map_or(0, |p| p.line());
                Ok(Some((line, record)))
            }
            Some(Err(e)) => {
                let line = e.position().map_or(0, |p| p.line());
                if let csv::ErrorKind::Io(io) = e.kind() {
                    return Err(CsvError::Io {
                        origin: self.origin.clone(),
                        source: std::io::Error::new(io.kind(), io.to_string()),
                    });
                }
                // Keep the stream going: an unreadable row is a bad row.
                let mut record = csv::ByteRecord::new();
                record.push_field(UNREADABLE);
                record.push_field(e.to_string().as_bytes());
                Ok(Some((line, record)))
            }
        }
    }

    /// The next data row (comments after the first data row are skipped).
    fn next_data_row(&mut self) -> Result<Option<(u64, csv::ByteRecord)>, CsvError> {
        match self.ahead.take() {
            Some(Ahead::Row(line, record)) => return Ok(Some((line, record))),
            Some(Ahead::Failed(e)) => return Err(e),
            None => {}
        }
        while let Some((line, record)) = self.next_record()? {
            if !is_comment(&record) {
                return Ok(Some((line, record)));
            }
        }
        Ok(None)
    }

    /// The time of the next data row, read ahead (None at the end, or when
    /// that row has no readable time).
    fn time_ahead(&mut self) -> Option<u64> {
        if self.ahead.is_none() {
            self.ahead = match self.next_data_row() {
                Ok(Some((line, record))) => Some(Ahead::Row(line, record)),
                Ok(None) => None,
                Err(e) => Some(Ahead::Failed(e)),
            };
        }
        match &self.ahead {
            Some(Ahead::Row(_, record)) => {
                let [it, ..] = self.columns.required;
                field_text(record, it).ok().and_then(parse_seconds_to_ns)
            }
            _ => None,
        }
    }

    /// A `# key: value` line. Keys the replay uses must have a usable
    /// value; other lines are kept as text (non-UTF-8 bytes replaced).
    fn take_metadata(&mut self, line: u64, record: &csv::ByteRecord) -> Result<(), CsvError> {
        let bytes = record.iter().collect::<Vec<&[u8]>>().join(&b","[..]);
        let Some(colon) = bytes.iter().position(|b| *b == b':') else {
            return Ok(());
        };
        let (key, value) = bytes.split_at(colon);
        let value = value.get(1..).unwrap_or_default();
        let key = String::from_utf8_lossy(key);
        let key = key.trim_start_matches('#').trim();
        if key.is_empty() || key.contains(' ') {
            return Ok(()); // prose, not metadata
        }
        let bad = |reason: String| CsvError::BadMetadata {
            origin: self.origin.clone(),
            line,
            key: key.to_owned(),
            reason,
        };
        let used = USED_METADATA.contains(&key);
        let text = match std::str::from_utf8(value) {
            Ok(text) => text.trim().to_owned(),
            Err(_) if used => return Err(bad("the value is not UTF-8 text".to_owned())),
            Err(_) => String::from_utf8_lossy(value).trim().to_owned(),
        };
        if let Some(number) = used_metadata_number(key, &text).map_err(bad)? {
            let m = &mut self.metadata;
            match key {
                "declination_deg" => m.declination_deg = Some(number),
                "reference_lat_deg" => m.reference_lat_deg = Some(number),
                "reference_lon_deg" => m.reference_lon_deg = Some(number),
                "reference_alt_m" => m.reference_alt_m = Some(number),
                _ => {}
            }
        }
        self.metadata.entries.push((key.to_owned(), text));
        Ok(())
    }

    fn columns_of(&self, line: u64, header: &csv::ByteRecord) -> Result<Columns, CsvError> {
        let find = |name: &str| header.iter().position(|h| h == name.as_bytes());
        let mut required = [0; 10];
        for (slot, name) in required.iter_mut().zip(REQUIRED_COLUMNS) {
            *slot = find(name).ok_or_else(|| CsvError::MissingColumn {
                origin: self.origin.clone(),
                line,
                column: name,
            })?;
        }
        Ok(Columns {
            required,
            pressure: find("pressure_pa"),
            lat: find("gnss_lat"),
            lon: find("gnss_lon"),
            alt: find("gnss_alt"),
            hacc: find("gnss_hacc"),
            vacc: find("gnss_vacc"),
            speed: find("gnss_speed"),
            course: find("gnss_course"),
            temperature: find("temperature_c"),
            count: header.len(),
        })
    }

    /// Whether a row at `t_ns`, whose next row at `next_ns` lies between
    /// the last good row and it, is the outlier: the one of the two further
    /// from where the next sample was due (last good row + period: the
    /// file's `# rate_hz`, else measured). Without a period yet (the first
    /// two rows of a file without `# rate_hz`), the row ahead of its
    /// successor is.
    fn is_outlier(&self, t_ns: u64, next_ns: u64) -> bool {
        match (self.last_t_ns, self.period_ns) {
            (Some(last), Some(period)) => {
                let due = last.saturating_add(period);
                t_ns.abs_diff(due) >= next_ns.abs_diff(due)
            }
            _ => true,
        }
    }

    /// The next good row; bad rows are skipped and counted, or end the
    /// stream with [`CsvError::Rejected`] under [`BadRows::Reject`].
    pub fn next_sample(&mut self) -> Option<Result<RawSample, CsvError>> {
        loop {
            let (line, record) = match self.next_data_row() {
                Ok(Some(next)) => next,
                Ok(None) => return None,
                Err(e) => return Some(Err(e)),
            };
            self.row_ignored.clear();
            let mut parsed = parse(
                &self.columns,
                self.last_t_ns,
                &record,
                &mut self.row_ignored,
            );
            let t_ns = parsed.as_ref().map_or(0, |s| s.t_ns);
            // One row read ahead: a time the next row does not go on from
            // (it falls back between the last good row and this one) is
            // an outlier, unless the next row is the one out of step. A real
            // gap is confirmed by the next row continuing after it.
            if parsed.is_ok()
                && let Some(next_ns) = self.time_ahead()
                && next_ns < t_ns
                && self.last_t_ns.is_none_or(|last| next_ns > last)
                && self.is_outlier(t_ns, next_ns)
            {
                parsed = Err(RowErrorKind::TimeOutlier {
                    t_ns,
                    previous_ns: self.last_t_ns,
                    next_ns,
                });
            }
            match parsed {
                Ok(sample) => {
                    if let Some(last) = self.last_t_ns {
                        let dt = sample.t_ns.saturating_sub(last);
                        self.period_ns = Some(match self.period_ns {
                            None => dt,
                            Some(p) if dt > TIME_JUMP_PERIODS.saturating_mul(p) => p,
                            Some(p) => p.saturating_mul(7).saturating_add(dt) / 8,
                        });
                    }
                    self.last_t_ns = Some(sample.t_ns);
                    for kind in self.row_ignored.drain(..) {
                        self.ignored_count += 1;
                        if self.ignored.len() < MAX_KEPT_ROW_ERRORS {
                            self.ignored.push(RowError { line, kind });
                        }
                    }
                    return Some(Ok(sample));
                }
                Err(kind) => {
                    let row = RowError { line, kind };
                    if self.policy == BadRows::Reject {
                        return Some(Err(CsvError::Rejected {
                            origin: self.origin.clone(),
                            row,
                        }));
                    }
                    self.rejected_count += 1;
                    if self.rejected.len() < MAX_KEPT_ROW_ERRORS {
                        self.rejected.push(row);
                    }
                }
            }
        }
    }
}

/// Marks a record the CSV layer could not read.
const UNREADABLE: &[u8] = b"\x00unreadable";

/// One data row; bad optional fields go into `ignored`.
fn parse(
    c: &Columns,
    last_t_ns: Option<u64>,
    record: &csv::ByteRecord,
    ignored: &mut Vec<RowErrorKind>,
) -> Result<RawSample, RowErrorKind> {
    if record.get(0) == Some(UNREADABLE) {
        let why = record.get(1).unwrap_or_default();
        return Err(RowErrorKind::Unreadable(
            String::from_utf8_lossy(why).into_owned(),
        ));
    }
    let needed = c.required.iter().copied().max().unwrap_or(0) + 1;
    if record.len() < needed {
        return Err(RowErrorKind::MissingFields {
            found: record.len(),
            expected: c.count,
        });
    }
    let mut row = Fields { record, ignored };
    let [it, iax, iay, iaz, igx, igy, igz, imx, imy, imz] = c.required;
    let t_text = row.text(it, "t_s")?;
    if t_text.is_empty() {
        return Err(RowErrorKind::Empty("t_s"));
    }
    let t_ns = parse_seconds_to_ns(t_text).ok_or_else(|| RowErrorKind::NotANumber {
        column: "t_s",
        value: t_text.to_owned(),
    })?;
    if let Some(previous) = last_t_ns
        && t_ns <= previous
    {
        return Err(RowErrorKind::TimeNotIncreasing {
            t_ns,
            previous_ns: previous,
        });
    }
    let acc_mps2 = [
        row.number(iax, "ax")?,
        row.number(iay, "ay")?,
        row.number(iaz, "az")?,
    ];
    let gyro_radps = [
        row.number(igx, "gx")?,
        row.number(igy, "gy")?,
        row.number(igz, "gz")?,
    ];
    let mag_ut = [
        row.number(imx, "mx")?,
        row.number(imy, "my")?,
        row.number(imz, "mz")?,
    ];
    Ok(RawSample {
        t_ns,
        acc_mps2,
        gyro_radps,
        mag_ut,
        pressure_pa: row.optional(c.pressure, "pressure_pa"),
        temperature_c: row
            .optional(c.temperature, "temperature_c")
            .unwrap_or(f64::NAN),
        gnss: row.fix(c),
    })
}

impl<R: Read> Iterator for Reader<R> {
    type Item = Result<RawSample, CsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_sample()
    }
}

fn is_comment(record: &csv::ByteRecord) -> bool {
    record.get(0).is_some_and(|f| f.starts_with(b"#"))
}

/// Decimal seconds to integer nanoseconds, exactly for up to nine decimals
/// (more are rounded); also accepts exponent notation. Strict: digits with
/// at most one dot and digits on at least one side of it (`30.0.5` and
/// `30..5` are not times).
pub fn parse_seconds_to_ns(text: &str) -> Option<u64> {
    let plain = text.bytes().all(|b| b.is_ascii_digit() || b == b'.');
    if plain {
        let (whole, frac) = text.split_once('.').unwrap_or((text, ""));
        if (whole.is_empty() && frac.is_empty()) || frac.contains('.') {
            return None;
        }
        let whole: u64 = if whole.is_empty() {
            0
        } else {
            whole.parse().ok()?
        };
        let mut frac_ns: u64 = 0;
        let mut digits = 0;
        let mut round_up = false;
        for (i, b) in frac.bytes().enumerate() {
            let d = u64::from(b - b'0');
            if i < 9 {
                frac_ns = frac_ns * 10 + d;
                digits += 1;
            } else if i == 9 {
                round_up = d >= 5;
            }
        }
        for _ in digits..9 {
            frac_ns *= 10;
        }
        return whole
            .checked_mul(1_000_000_000)?
            .checked_add(frac_ns + u64::from(round_up));
    }
    let seconds: f64 = text.parse().ok()?;
    if !(0.0..=1.8e10).contains(&seconds) {
        return None;
    }
    Some((seconds * 1e9).round() as u64)
}

/// Nanoseconds as exact decimal seconds (trailing zeros trimmed, at least one decimal).
pub fn format_ns_as_seconds(t_ns: u64) -> String {
    let whole = t_ns / 1_000_000_000;
    let frac = t_ns % 1_000_000_000;
    let mut text = format!("{whole}.{frac:09}");
    while text.ends_with('0') && !text.ends_with(".0") {
        text.pop();
    }
    text
}

/// Writes CSV v1 in PNS's header order.
pub struct Writer<W: Write> {
    out: W,
    line: String,
}

impl<W: Write> Writer<W> {
    /// Writes the header and one `# key: value` line per metadata entry.
    pub fn new(mut out: W, metadata: &Metadata) -> std::io::Result<Self> {
        writeln!(out, "{HEADER}")?;
        for (key, value) in &metadata.entries {
            writeln!(out, "# {key}: {value}")?;
        }
        Ok(Self {
            out,
            line: String::with_capacity(256),
        })
    }

    /// Writes one row.
    pub fn write(&mut self, s: &RawSample) -> std::io::Result<()> {
        use std::fmt::Write as _;
        let line = &mut self.line;
        line.clear();
        line.push_str(&format_ns_as_seconds(s.t_ns));
        for v in s.acc_mps2.iter().chain(&s.gyro_radps).chain(&s.mag_ut) {
            let _ = write!(line, ",{v}");
        }
        let optional = |line: &mut String, v: Option<f64>| {
            line.push(',');
            if let Some(v) = v.filter(|v| v.is_finite()) {
                let _ = write!(line, "{v}");
            }
        };
        optional(line, s.pressure_pa);
        let g = s.gnss.as_ref();
        optional(line, g.map(|g| g.lat_deg));
        optional(line, g.map(|g| g.lon_deg));
        optional(line, g.map(|g| g.alt_m));
        optional(line, g.map(|g| g.hacc_m));
        optional(line, g.map(|g| g.vacc_m));
        optional(line, g.map(|g| g.speed_mps));
        optional(line, g.map(|g| g.course_deg));
        optional(line, Some(s.temperature_c));
        line.push('\n');
        self.out.write_all(line.as_bytes())
    }

    /// Flushes and returns the stream.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_all(text: &str, policy: BadRows) -> (Vec<RawSample>, Reader<&[u8]>) {
        let mut reader = Reader::new(text.as_bytes(), "test.csv", policy).unwrap();
        let mut rows = Vec::new();
        while let Some(row) = reader.next_sample() {
            rows.push(row.unwrap());
        }
        (rows, reader)
    }

    const GOOD: &str =
        "t_s,ax,ay,az,gx,gy,gz,mx,my,mz,pressure_pa,gnss_lat,gnss_lon,gnss_alt,gnss_hacc
# converted from somewhere, with a comma
# declination_deg: 4.00
# reference_lat_deg: 49.461316433
0.0000,-6.2,-1.0,-8.26,-0.08,-0.7,0.5,45.5,-2.2,34.1,,,,,
0.0201,-8.5,0.2,-8.3,0.19,-0.5,0.3,45.7,-2.4,34.1,97622.73,,,,
0.0400,-7.9,0.04,-7.2,0.42,-0.3,-0.03,46.1,-2.5,34.3,,49.4613,11.1109,300.5,12.0
";

    #[test]
    fn reads_rows_metadata_and_optional_columns() {
        let (rows, reader) = read_all(GOOD, BadRows::Reject);
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[1].t_ns, 20_100_000);
        assert_eq!(rows[1].pressure_pa, Some(97622.73));
        assert_eq!(rows[0].pressure_pa, None);
        let fix = rows[2].gnss.unwrap();
        assert_eq!(fix.lat_deg, 49.4613);
        assert_eq!(fix.hacc_m, 12.0);
        assert!(fix.speed_mps.is_nan());
        assert_eq!(reader.metadata().declination_deg, Some(4.0));
        assert_eq!(reader.metadata().reference_lat_deg, Some(49.461316433));
        assert_eq!(reader.metadata().reference_lon_deg, None);
        assert_eq!(reader.rejected_count(), 0);
    }

    #[test]
    fn bad_rows_are_reported_with_their_line_number() {
        let text = "t_s,ax,ay,az,gx,gy,gz,mx,my,mz
0.00,0,0,-9.8,0,0,0,20,0,40
0.01,0,0,-9.8,0,0,0,20,0,40
0.02,0,0,NaN,0,0,0,20,0,40
0.02,0,0,-9.8,0,0,0,20,0,40
0.015,0,0,-9.8,0,0,0,20,0,40
0.03,0,0,-9.8,0,0
0.04,0,0,-9.8,0,x,0,20,0,40
0.05,0,0,-9.8,0,0,0,20,0,40
";
        let (rows, reader) = read_all(text, BadRows::Skip);
        // A rejected row does not move time on: line 5 (0.02 s again) is good.
        let times: Vec<u64> = rows.iter().map(|r| r.t_ns).collect();
        assert_eq!(times, vec![0, 10_000_000, 20_000_000, 50_000_000]);
        assert_eq!(reader.rejected_count(), 4);
        let lines: Vec<u64> = reader.rejected().iter().map(|r| r.line).collect();
        assert_eq!(lines, vec![4, 6, 7, 8]);
        assert!(matches!(
            reader.rejected()[0].kind,
            RowErrorKind::NotFinite("az")
        ));
        assert_eq!(
            reader.rejected()[1].to_string(),
            "line 6: time 0.015 s does not increase (previous good row 0.02 s)"
        );
        assert!(matches!(
            reader.rejected()[2].kind,
            RowErrorKind::MissingFields { .. }
        ));
        assert!(matches!(
            reader.rejected()[3].kind,
            RowErrorKind::NotANumber { column: "gy", .. }
        ));

        let mut strict = Reader::new(text.as_bytes(), "walk.csv", BadRows::Reject).unwrap();
        let err = strict.find_map(Result::err).unwrap();
        let message = err.to_string();
        assert!(message.starts_with("walk.csv:4:"), "{message}");
        assert!(message.contains("az"), "{message}");
    }

    #[test]
    fn missing_header_or_column_is_an_error_naming_the_file() {
        let err = Reader::new("# only a comment\n".as_bytes(), "empty.csv", BadRows::Skip)
            .err()
            .unwrap();
        assert!(err.to_string().contains("empty.csv"));
        let err = Reader::new(
            "t_s,ax,ay,az\n0,0,0,0\n".as_bytes(),
            "short.csv",
            BadRows::Skip,
        )
        .err()
        .unwrap();
        assert_eq!(
            err.to_string(),
            "short.csv:1: header lacks the required column \"gx\""
        );
    }

    #[test]
    fn seconds_parse_exactly_to_nanoseconds() {
        assert_eq!(parse_seconds_to_ns("0"), Some(0));
        assert_eq!(parse_seconds_to_ns("12.34"), Some(12_340_000_000));
        assert_eq!(parse_seconds_to_ns(".5"), Some(500_000_000));
        assert_eq!(parse_seconds_to_ns("1.0000000005"), Some(1_000_000_001));
        assert_eq!(parse_seconds_to_ns("1e-3"), Some(1_000_000));
        assert_eq!(parse_seconds_to_ns("-1"), None);
        assert_eq!(parse_seconds_to_ns("abc"), None);
        assert_eq!(format_ns_as_seconds(12_340_000_000), "12.34");
        assert_eq!(format_ns_as_seconds(5_000_000_000), "5.0");
        assert_eq!(format_ns_as_seconds(1), "0.000000001");
    }

    const HEAD: &str = "t_s,ax,ay,az,gx,gy,gz,mx,my,mz,pressure_pa,gnss_lat,gnss_lon,gnss_alt,gnss_hacc,temperature_c\n";

    /// `n` good rows at 100 Hz from `t0_cs` centiseconds, with `f(k)` as
    /// the tail (pressure_pa..temperature_c) of row k.
    fn rows_text(t0_cs: u64, n: u64, tail: impl Fn(u64) -> String) -> String {
        (0..n)
            .map(|k| {
                let t = t0_cs + k;
                format!(
                    "{}.{:02},0,0,-9.8,0,0,0,20,0,40,{}\n",
                    t / 100,
                    t % 100,
                    tail(k)
                )
            })
            .collect()
    }

    #[test]
    fn a_bad_optional_field_is_ignored_and_counted_not_the_row() {
        let text = format!(
            "{HEAD}{}",
            rows_text(0, 5, |k| match k {
                1 => ",,,,,nan".to_owned(),
                2 => "x,,,,,21".to_owned(),
                3 => ",46.5,6.5,inf,3.0,21".to_owned(),
                _ => "97000,,,,,21".to_owned(),
            })
        );
        let (rows, reader) = read_all(&text, BadRows::Reject);
        assert_eq!(rows.len(), 5);
        assert_eq!(reader.rejected_count(), 0);
        assert_eq!(reader.ignored_count(), 3);
        assert!(rows[1].temperature_c.is_nan());
        assert_eq!(rows[2].pressure_pa, None);
        assert_eq!(rows[2].temperature_c, 21.0);
        let fix = rows[3].gnss.unwrap();
        assert_eq!((fix.lat_deg, fix.hacc_m), (46.5, 3.0));
        assert!(fix.alt_m.is_nan());
        let lines: Vec<String> = reader.ignored().iter().map(ToString::to_string).collect();
        assert_eq!(
            lines,
            [
                "line 3: column \"temperature_c\" is not finite",
                "line 4: column \"pressure_pa\": \"x\" is not a number",
                "line 5: column \"gnss_alt\" is not finite",
            ]
        );
    }

    #[test]
    fn a_bad_fix_position_drops_the_fix_not_the_imu_row() {
        let text = format!(
            "{HEAD}{}",
            rows_text(0, 4, |k| match k {
                0 => ",nan,6.5,400,3.0,".to_owned(),
                1 => ",46.5,,400,3.0,".to_owned(),
                2 => ",46.5,6.5,400,bad,".to_owned(),
                _ => ",46.5,6.5,400,3.0,".to_owned(),
            })
        );
        let (rows, reader) = read_all(&text, BadRows::Reject);
        assert_eq!(rows.len(), 4);
        assert_eq!(reader.rejected_count(), 0);
        assert_eq!(reader.ignored_count(), 3);
        assert!(rows[..3].iter().all(|r| r.gnss.is_none()));
        assert!(rows[3].gnss.is_some());
        assert_eq!(
            reader.ignored()[1].to_string(),
            "line 3: incomplete GNSS fix: no gnss_lon"
        );
    }

    #[test]
    fn a_nan_temperature_on_every_row_rejects_nothing() {
        let text = format!("{HEAD}{}", rows_text(0, 200, |_| ",,,,,nan".to_owned()));
        let (rows, reader) = read_all(&text, BadRows::Skip);
        assert_eq!((rows.len(), reader.rejected_count()), (200, 0));
        assert_eq!(reader.ignored_count(), 200);
    }

    #[test]
    fn seconds_with_more_than_one_dot_are_not_a_time() {
        for bad in ["30.0.5", "30..5", "..", ".", "1.2.3.4", "30.", "0.5."] {
            let expected = if bad == "30." {
                Some(30_000_000_000)
            } else {
                None
            };
            assert_eq!(parse_seconds_to_ns(bad), expected, "{bad:?}");
        }
        assert_eq!(parse_seconds_to_ns("3e1"), Some(30_000_000_000));
        let text = format!(
            "{}{}",
            HEAD,
            "30.00,0,0,-9.8,0,0,0,20,0,40,,,,,,\n30.0.5,0,0,-9.8,0,0,0,20,0,40,,,,,,\n30..5,0,0,-9.8,0,0,0,20,0,40,,,,,,\n30.01,0,0,-9.8,0,0,0,20,0,40,,,,,,\n"
        );
        let (rows, reader) = read_all(&text, BadRows::Skip);
        assert_eq!(rows.len(), 2);
        assert_eq!(reader.rejected_count(), 2);
        assert_eq!(
            reader.rejected()[0].to_string(),
            "line 3: column \"t_s\": \"30.0.5\" is not a number"
        );
    }

    #[test]
    fn the_nominal_rate_judges_the_first_rows() {
        // 0, 0.02 (out of step), 0.01, 0.03 … at a declared 50 Hz: 0.02 is
        // the row due, 0.01 the odd one; at 100 Hz it is the other way.
        let rows = |rate: &str| {
            let mut text = format!("{HEAD}# rate_hz: {rate}\n");
            for t in ["0.0", "0.02", "0.01", "0.03", "0.04", "0.05"] {
                text.push_str(&format!("{t},0,0,-9.8,0,0,0,20,0,40,,,,,,\n"));
            }
            let (rows, reader) = read_all(&text, BadRows::Skip);
            assert_eq!(reader.rejected_count(), 1, "{rate} Hz");
            rows.iter().map(|r| r.t_ns / 10_000_000).collect::<Vec<_>>()
        };
        assert_eq!(rows("50"), [0, 2, 3, 4, 5]);
        assert_eq!(rows("100"), [0, 1, 3, 4, 5]);
    }

    #[test]
    fn one_time_far_ahead_is_the_row_rejected_not_the_rows_after_it() {
        // Rows at 30 s and on; line 2 + 50 says 3630 s.
        let mut lines: Vec<String> = rows_text(3000, 200, |_| ",,,,,".to_owned())
            .lines()
            .map(str::to_owned)
            .collect();
        lines[50] = lines[50].replacen("30.50", "3630", 1);
        let text = format!("{HEAD}{}\n", lines.join("\n"));
        let (rows, reader) = read_all(&text, BadRows::Skip);
        assert_eq!(rows.len(), 199);
        assert_eq!(reader.rejected_count(), 1);
        assert_eq!(
            reader.rejected()[0].to_string(),
            "line 52: time 3630.0 s jumps ahead of the rows around it (previous good row 30.49 s, next row 30.51 s)"
        );
        // Refused at that line under Reject.
        let mut strict = Reader::new(text.as_bytes(), "walk.csv", BadRows::Reject).unwrap();
        let message = strict.find_map(Result::err).unwrap().to_string();
        assert!(
            message.starts_with("walk.csv:52: time 3630.0 s jumps ahead"),
            "{message}"
        );
        // The first row as the outlier.
        let mut lines: Vec<String> = rows_text(3000, 20, |_| ",,,,,".to_owned())
            .lines()
            .map(str::to_owned)
            .collect();
        lines[0] = lines[0].replacen("30.00", "3630", 1);
        let text = format!("{HEAD}{}\n", lines.join("\n"));
        let (rows, reader) = read_all(&text, BadRows::Skip);
        assert_eq!((rows.len(), reader.rejected_count()), (19, 1));
        assert_eq!(reader.rejected()[0].line, 2);
    }

    #[test]
    fn a_real_gap_is_confirmed_by_the_rows_after_it() {
        let text = format!(
            "{HEAD}{}{}",
            rows_text(3000, 50, |_| ",,,,,".to_owned()),
            rows_text(363_000, 50, |_| ",,,,,".to_owned())
        );
        let (rows, reader) = read_all(&text, BadRows::Reject);
        assert_eq!((rows.len(), reader.rejected_count()), (100, 0));
        assert_eq!(rows[50].t_ns, 3_630_000_000_000);
        // A gap at the very end has no row after it: taken as a gap.
        let text = format!(
            "{HEAD}{}3630,0,0,-9.8,0,0,0,20,0,40,,,,,,\n",
            rows_text(3000, 50, |_| ",,,,,".to_owned())
        );
        let (rows, _) = read_all(&text, BadRows::Reject);
        assert_eq!(rows.len(), 51);
    }

    #[test]
    fn bad_metadata_the_replay_uses_is_refused_with_file_line_and_key() {
        for (line, expected) in [
            (
                "# reference_lat_deg: 95",
                "metadata \"reference_lat_deg\": 95 is out of range",
            ),
            (
                "# reference_lat_deg: 90",
                "metadata \"reference_lat_deg\": 90 is out of range",
            ),
            (
                "# reference_lat_deg: -89.95",
                "metadata \"reference_lat_deg\": -89.95 is out of range",
            ),
            (
                "# reference_lon_deg: 1000",
                "metadata \"reference_lon_deg\": 1000 is out of range",
            ),
            (
                "# declination_deg: 1e309",
                "metadata \"declination_deg\": inf is not finite",
            ),
            (
                "# declination_deg: nan",
                "metadata \"declination_deg\": NaN is not finite",
            ),
            (
                "# declination_deg: east",
                "metadata \"declination_deg\": \"east\" is not a number",
            ),
            (
                "# reference_alt_m: 1e6",
                "metadata \"reference_alt_m\": 1000000 is out of range",
            ),
            (
                "# rate_hz: -100",
                "metadata \"rate_hz\": -100 is not a positive rate",
            ),
        ] {
            let text = format!(
                "{HEAD}# source: test\n{line}\n{}",
                rows_text(0, 3, |_| ",,,,,".to_owned())
            );
            let err = Reader::new(text.as_bytes(), "walk.csv", BadRows::Skip).err();
            let message = err.map(|e| e.to_string()).unwrap_or_default();
            assert!(
                message.starts_with(&format!("walk.csv:3: {expected}")),
                "{line}: {message:?}"
            );
        }
        let text = format!(
            "{HEAD}# reference_lat_deg: 89.9\n# reference_lon_deg: -180\n# note: anything, nan\n{}",
            rows_text(0, 3, |_| ",,,,,".to_owned())
        );
        let (_, reader) = read_all(&text, BadRows::Reject);
        assert_eq!(reader.metadata().reference_lat_deg, Some(89.9));
        assert_eq!(reader.metadata().reference_lon_deg, Some(-180.0));
    }

    #[test]
    fn a_non_utf8_comment_keeps_the_metadata_after_it() {
        let mut bytes = HEAD.as_bytes().to_vec();
        bytes.extend_from_slice(b"# recorded by caf\xe9 logger\n# note: \xff\xfe\n");
        bytes.extend_from_slice(
            b"# declination_deg: 2.5\n# reference_lat_deg: 46.5\n# reference_lon_deg: 6.5\n",
        );
        bytes.extend_from_slice(rows_text(0, 3, |_| ",,,,,".to_owned()).as_bytes());
        let mut reader = Reader::new(bytes.as_slice(), "t.csv", BadRows::Reject).unwrap();
        assert_eq!(reader.metadata().declination_deg, Some(2.5));
        assert_eq!(reader.metadata().reference_lat_deg, Some(46.5));
        assert_eq!(reader.metadata().reference_lon_deg, Some(6.5));
        assert_eq!(reader.by_ref().filter(Result::is_ok).count(), 3);
        // A needed value that is not text is refused, with its line.
        let mut bytes = HEAD.as_bytes().to_vec();
        bytes.extend_from_slice(b"# declination_deg: 2.\xb05\n");
        bytes.extend_from_slice(rows_text(0, 3, |_| ",,,,,".to_owned()).as_bytes());
        let message = Reader::new(bytes.as_slice(), "t.csv", BadRows::Reject)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert_eq!(
            message,
            "t.csv:2: metadata \"declination_deg\": the value is not UTF-8 text"
        );
    }

    #[test]
    fn a_non_utf8_byte_in_a_data_row_rejects_that_row() {
        let mut bytes = HEAD.as_bytes().to_vec();
        bytes.extend_from_slice(rows_text(0, 2, |_| ",,,,,".to_owned()).as_bytes());
        bytes.extend_from_slice(b"0.02,0,0,-9.8,0,0,0,2\xff0,0,40,,,,,,\n");
        bytes.extend_from_slice(b"0.03,0,0,-9.8,0,0,0,20,0,40,,,,,,2\xff1\n");
        bytes.extend_from_slice(rows_text(4, 2, |_| ",,,,,".to_owned()).as_bytes());
        let mut reader = Reader::new(bytes.as_slice(), "t.csv", BadRows::Skip).unwrap();
        let rows: Vec<RawSample> = reader.by_ref().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 5);
        assert_eq!(reader.rejected_count(), 1);
        assert_eq!(
            reader.rejected()[0].to_string(),
            "line 4: column \"mx\" is not UTF-8 text"
        );
        // In an optional field: that field is ignored.
        assert_eq!(reader.ignored_count(), 1);
        assert!(rows[2].temperature_c.is_nan());
    }

    #[test]
    fn a_stray_quote_does_not_swallow_the_rows_after_it() {
        let mut lines: Vec<String> = rows_text(0, 10, |_| ",,,,,".to_owned())
            .lines()
            .map(str::to_owned)
            .collect();
        lines[3] = lines[3].replacen("-9.8", "-9\"8", 1);
        let text = format!("{HEAD}{}\n", lines.join("\n"));
        let (rows, reader) = read_all(&text, BadRows::Skip);
        assert_eq!((rows.len(), reader.rejected_count()), (9, 1));
        // A value in one pair of quotes is still read.
        let text = format!("{HEAD}\"0.5\",0,0,\"-9.8\",0,0,0,20,0,40,,,,,,\n");
        let (rows, _) = read_all(&text, BadRows::Reject);
        assert_eq!(rows[0].acc_mps2[2], -9.8);
    }

    /// How one row of a file is corrupted.
    #[derive(Debug, Clone)]
    enum Corruption {
        /// Replaced by random bytes (no line break: it stays one line).
        Bytes(Vec<u8>),
        /// One field replaced by a huge, non-finite or odd number.
        Field(usize, &'static str),
        /// Its time set to another row's (a duplicate, or far away).
        Time(u64),
        /// Its time swapped with the next row's.
        Swap,
    }

    fn corruption() -> impl proptest::strategy::Strategy<Value = Corruption> {
        use proptest::prelude::*;
        let bytes = proptest::collection::vec(
            any::<u8>().prop_filter("one line", |b| *b != b'\n' && *b != b'\r'),
            0..80,
        );
        let value = proptest::sample::select(vec![
            "1e20", "1e308", "-1e308", "1e309", "NaN", "nan", "inf", "-inf", "", "x", "0x10", "1e",
            "--1", "30.0.5", "30..5", "\"", "\"1", "#",
        ]);
        prop_oneof![
            bytes.prop_map(Corruption::Bytes),
            (0usize..19, value).prop_map(|(i, v)| Corruption::Field(i, v)),
            (0u64..400).prop_map(Corruption::Time),
            Just(Corruption::Swap),
        ]
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config {
            cases: 300,
            rng_seed: proptest::test_runner::RngSeed::Fixed(18),
            failure_persistence: None,
            ..proptest::test_runner::Config::default()
        })]

        /// One corrupted row of a generated file: the reader does not
        /// panic, rejects at most that row (a timestamp: at most one
        /// neighbour as well) and reads every other row as written.
        #[test]
        fn one_corrupted_row_costs_at_most_that_row(
            n in 3usize..200,
            at in 0usize..200,
            how in corruption(),
            fixes in proptest::bool::ANY,
        ) {
            let at = at % n;
            let rows: Vec<RawSample> = (0..n as u64).map(|k| RawSample {
                t_ns: 5_000_000_000 + k * 10_000_000,
                acc_mps2: [0.25 * k as f64, -1.5, -9.75],
                gyro_radps: [0.01, -0.02, 0.03 * k as f64],
                mag_ut: [20.5, -3.0, 42.0 + k as f64],
                temperature_c: 21.5,
                pressure_pa: (k % 4 == 0).then_some(97_000.0 + k as f64),
                gnss: (fixes && k % 10 == 0).then(|| GnssFix::position_only(46.5, 6.5, 400.0, 3.0)),
            }).collect();
            let mut writer = Writer::new(Vec::new(), &Metadata::default()).unwrap();
            for r in &rows { writer.write(r).unwrap(); }
            let bytes = writer.finish().unwrap();
            let mut lines: Vec<Vec<u8>> = bytes.split(|b| *b == b'\n').map(<[u8]>::to_vec).collect();
            // lines[0] is the header, row k is lines[k + 1].
            let time_of = |line: &[u8]| line.split(|b| *b == b',').next().unwrap_or_default().to_vec();
            let with_time = |line: &[u8], t: &[u8]| {
                let rest = line.iter().position(|b| *b == b',').map_or(&[][..], |i| &line[i..]);
                [t, rest].concat()
            };
            let mut may_differ = vec![at];
            match &how {
                Corruption::Bytes(b) => lines[at + 1] = b.clone(),
                Corruption::Field(i, v) => {
                    let mut fields: Vec<Vec<u8>> = lines[at + 1].split(|b| *b == b',').map(<[u8]>::to_vec).collect();
                    fields[*i] = v.as_bytes().to_vec();
                    lines[at + 1] = fields.join(&b","[..]);
                }
                Corruption::Time(other) => {
                    let t = format_ns_as_seconds(5_000_000_000 + other * 10_000_000 + if *other >= 300 { 3_600_000_000_000 } else { 0 });
                    lines[at + 1] = with_time(&lines[at + 1], t.as_bytes());
                    may_differ.push(at + 1);
                }
                Corruption::Swap if at + 1 < n => {
                    let (a, b) = (time_of(&lines[at + 1]), time_of(&lines[at + 2]));
                    lines[at + 1] = with_time(&lines[at + 1], &b);
                    lines[at + 2] = with_time(&lines[at + 2], &a);
                    may_differ.push(at + 1);
                }
                Corruption::Swap => {}
            }
            let text = lines.join(&b"\n"[..]);
            let mut reader = Reader::new(text.as_slice(), "p.csv", BadRows::Skip).unwrap();
            let read: Vec<RawSample> = reader.by_ref().map(Result::unwrap).collect();
            let timestamps = matches!(how, Corruption::Time(_) | Corruption::Swap);
            proptest::prop_assert!(reader.rejected_count() <= if timestamps { 2 } else { 1 },
                "{} rejected: {:?}", reader.rejected_count(), reader.rejected());
            // Every row that may not differ is read, identically and in
            // order; besides them, at most the corrupted ones are read.
            let expected: Vec<String> = rows.iter().enumerate()
                .filter(|(k, _)| !may_differ.contains(k))
                .map(|(_, r)| format!("{r:?}"))
                .collect();
            let mut matched = 0;
            let mut extra = 0;
            for r in &read {
                if expected.get(matched).is_some_and(|e| *e == format!("{r:?}")) {
                    matched += 1;
                } else {
                    extra += 1;
                }
            }
            proptest::prop_assert_eq!(matched, expected.len(), "{:?} at {}: read {:?}", how, at, read.len());
            proptest::prop_assert!(extra <= may_differ.len());
        }
    }

    proptest::proptest! {
        #[test]
        fn written_rows_read_back_bit_identical(
            t0 in 0u64..1_000_000_000_000,
            dt in 1u64..100_000_000,
            v in proptest::array::uniform9(-1e4f64..1e4),
            p in proptest::option::of(50_000f64..110_000.0),
            fix in proptest::option::of((-90f64..90.0, -180f64..180.0, 0.1f64..50.0)),
        ) {
            let rows: Vec<RawSample> = (0..3).map(|k| RawSample {
                t_ns: t0 + k * dt,
                acc_mps2: [v[0], v[1], v[2]],
                gyro_radps: [v[3], v[4], v[5]],
                mag_ut: [v[6], v[7], v[8]],
                temperature_c: if k == 1 { f64::NAN } else { 21.5 },
                pressure_pa: p,
                gnss: fix.map(|(lat, lon, hacc)| GnssFix {
                    lat_deg: lat, lon_deg: lon, alt_m: 400.25, hacc_m: hacc,
                    vacc_m: f64::NAN, speed_mps: 1.25, course_deg: 359.5,
                }),
            }).collect();
            let metadata = Metadata {
                entries: vec![("declination_deg".into(), "2.5".into())],
                ..Metadata::default()
            };
            let mut writer = Writer::new(Vec::new(), &metadata).unwrap();
            for r in &rows { writer.write(r).unwrap(); }
            let bytes = writer.finish().unwrap();
            let (back, reader) = read_all(std::str::from_utf8(&bytes).unwrap(), BadRows::Reject);
            proptest::prop_assert_eq!(reader.metadata().declination_deg, Some(2.5));
            proptest::prop_assert_eq!(back.len(), 3);
            for (a, b) in rows.iter().zip(&back) {
                proptest::prop_assert_eq!(a.t_ns, b.t_ns);
                proptest::prop_assert_eq!(a.acc_mps2, b.acc_mps2);
                proptest::prop_assert_eq!(a.gyro_radps, b.gyro_radps);
                proptest::prop_assert_eq!(a.mag_ut, b.mag_ut);
                proptest::prop_assert_eq!(a.pressure_pa, b.pressure_pa);
                proptest::prop_assert_eq!(a.temperature_c.to_bits(), b.temperature_c.to_bits());
                proptest::prop_assert_eq!(a.gnss.map(|g| (g.lat_deg, g.lon_deg, g.hacc_m, g.speed_mps)),
                                          b.gnss.map(|g| (g.lat_deg, g.lon_deg, g.hacc_m, g.speed_mps)));
            }
        }
    }
}
