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
}

/// What is wrong with one row.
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
    /// The time does not increase.
    #[error("time {} s does not increase (previous good row {} s)", format_ns_as_seconds(*.t_ns), format_ns_as_seconds(*.previous_ns))]
    TimeNotIncreasing {
        /// This row's time, ns.
        t_ns: u64,
        /// The previous good row's time, ns.
        previous_ns: u64,
    },
    /// A GNSS fix with only some of its columns.
    #[error("incomplete GNSS fix: {0}")]
    IncompleteFix(&'static str),
    /// The CSV layer failed (e.g. invalid UTF-8 or quoting).
    #[error("unreadable row: {0}")]
    Unreadable(String),
}

/// One bad row: its 1-based line number and what is wrong.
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

/// The fields of one data row.
struct Fields<'a>(&'a csv::StringRecord);

impl Fields<'_> {
    fn text(&self, index: usize) -> &str {
        self.0.get(index).unwrap_or_default()
    }

    /// A required number: present, a number, finite.
    fn number(&self, index: usize, name: &'static str) -> Result<f64, RowErrorKind> {
        let text = self.text(index);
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

    /// An optional number: None when the column is absent or the field empty.
    fn optional(
        &self,
        index: Option<usize>,
        name: &'static str,
    ) -> Result<Option<f64>, RowErrorKind> {
        match index {
            Some(i) if !self.text(i).is_empty() => self.number(i, name).map(Some),
            _ => Ok(None),
        }
    }

    /// The GNSS fix of the row: none without a latitude, an error when the
    /// latitude comes without longitude or accuracy.
    fn fix(&self, c: &Columns) -> Result<Option<GnssFix>, RowErrorKind> {
        let Some(lat_deg) = self.optional(c.lat, "gnss_lat")? else {
            return Ok(None);
        };
        let lon_deg = self
            .optional(c.lon, "gnss_lon")?
            .ok_or(RowErrorKind::IncompleteFix("gnss_lat without gnss_lon"))?;
        let hacc_m = self
            .optional(c.hacc, "gnss_hacc")?
            .ok_or(RowErrorKind::IncompleteFix("gnss_lat without gnss_hacc"))?;
        let or_nan =
            |index, name| Ok::<f64, RowErrorKind>(self.optional(index, name)?.unwrap_or(f64::NAN));
        Ok(Some(GnssFix {
            lat_deg,
            lon_deg,
            alt_m: or_nan(c.alt, "gnss_alt")?,
            hacc_m,
            vacc_m: or_nan(c.vacc, "gnss_vacc")?,
            speed_mps: or_nan(c.speed, "gnss_speed")?,
            course_deg: or_nan(c.course, "gnss_course")?,
        }))
    }
}

/// Streaming CSV v1 reader.
pub struct Reader<R: Read> {
    origin: String,
    records: csv::StringRecordsIntoIter<R>,
    columns: Columns,
    metadata: Metadata,
    pending: Option<(u64, csv::StringRecord)>,
    last_t_ns: Option<u64>,
    policy: BadRows,
    rejected: Vec<RowError>,
    rejected_count: u64,
}

/// Bad rows kept for the report; the count covers all of them.
const MAX_KEPT_ROW_ERRORS: usize = 100;

impl<R: Read> Reader<R> {
    /// Reads the header and the metadata comments before the first data row.
    /// `origin` names the file in every message.
    pub fn new(input: R, origin: &str, policy: BadRows) -> Result<Self, CsvError> {
        let records = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(input)
            .into_records();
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
            pending: None,
            last_t_ns: None,
            policy,
            rejected: Vec::new(),
            rejected_count: 0,
        };
        let mut header = None;
        while let Some((line, record)) = reader.next_record()? {
            if is_comment(&record) {
                reader.take_metadata(&record);
            } else if header.is_none() {
                header = Some((line, record));
            } else {
                reader.pending = Some((line, record));
                break;
            }
        }
        let (line, header) = header.ok_or_else(|| CsvError::MissingHeader {
            origin: origin.to_owned(),
        })?;
        reader.columns = reader.columns_of(line, &header)?;
        Ok(reader)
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

    fn next_record(&mut self) -> Result<Option<(u64, csv::StringRecord)>, CsvError> {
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
                let mut record = csv::StringRecord::new();
                record.push_field("\u{0}unreadable");
                record.push_field(&e.to_string());
                Ok(Some((line, record)))
            }
        }
    }

    fn take_metadata(&mut self, record: &csv::StringRecord) {
        let text: Vec<&str> = record.iter().collect();
        let text = text.join(",");
        let Some((key, value)) = text.trim_start_matches('#').split_once(':') else {
            return;
        };
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() || key.contains(' ') {
            return; // prose, not metadata
        }
        let number = value.parse::<f64>().ok().filter(|v| v.is_finite());
        match key {
            "declination_deg" => self.metadata.declination_deg = number,
            "reference_lat_deg" => self.metadata.reference_lat_deg = number,
            "reference_lon_deg" => self.metadata.reference_lon_deg = number,
            "reference_alt_m" => self.metadata.reference_alt_m = number,
            _ => {}
        }
        self.metadata
            .entries
            .push((key.to_owned(), value.to_owned()));
    }

    fn columns_of(&self, line: u64, header: &csv::StringRecord) -> Result<Columns, CsvError> {
        let find = |name: &str| header.iter().position(|h| h == name);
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

    /// The next good row; bad rows are skipped and counted, or end the
    /// stream with [`CsvError::Rejected`] under [`BadRows::Reject`].
    pub fn next_sample(&mut self) -> Option<Result<RawSample, CsvError>> {
        loop {
            let (line, record) = match self.pending.take() {
                Some(pending) => pending,
                None => match self.next_record() {
                    Ok(Some(next)) => next,
                    Ok(None) => return None,
                    Err(e) => return Some(Err(e)),
                },
            };
            if is_comment(&record) {
                continue;
            }
            match self.parse(&record) {
                Ok(sample) => {
                    self.last_t_ns = Some(sample.t_ns);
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

    fn parse(&self, record: &csv::StringRecord) -> Result<RawSample, RowErrorKind> {
        if record.get(0) == Some("\u{0}unreadable") {
            return Err(RowErrorKind::Unreadable(
                record.get(1).unwrap_or_default().to_owned(),
            ));
        }
        let c = &self.columns;
        let needed = c.required.iter().copied().max().unwrap_or(0) + 1;
        if record.len() < needed {
            return Err(RowErrorKind::MissingFields {
                found: record.len(),
                expected: c.count,
            });
        }
        let row = Fields(record);
        let [it, iax, iay, iaz, igx, igy, igz, imx, imy, imz] = c.required;
        let t_text = row.text(it);
        if t_text.is_empty() {
            return Err(RowErrorKind::Empty("t_s"));
        }
        let t_ns = parse_seconds_to_ns(t_text).ok_or_else(|| RowErrorKind::NotANumber {
            column: "t_s",
            value: t_text.to_owned(),
        })?;
        if let Some(previous) = self.last_t_ns
            && t_ns <= previous
        {
            return Err(RowErrorKind::TimeNotIncreasing {
                t_ns,
                previous_ns: previous,
            });
        }
        let number = |index: usize, name: &'static str| row.number(index, name);
        Ok(RawSample {
            t_ns,
            acc_mps2: [number(iax, "ax")?, number(iay, "ay")?, number(iaz, "az")?],
            gyro_radps: [number(igx, "gx")?, number(igy, "gy")?, number(igz, "gz")?],
            mag_ut: [number(imx, "mx")?, number(imy, "my")?, number(imz, "mz")?],
            pressure_pa: row.optional(c.pressure, "pressure_pa")?,
            temperature_c: row
                .optional(c.temperature, "temperature_c")?
                .unwrap_or(f64::NAN),
            gnss: row.fix(c)?,
        })
    }
}

impl<R: Read> Iterator for Reader<R> {
    type Item = Result<RawSample, CsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_sample()
    }
}

fn is_comment(record: &csv::StringRecord) -> bool {
    record.get(0).is_some_and(|f| f.starts_with('#'))
}

/// Decimal seconds to integer nanoseconds, exactly for up to nine decimals
/// (more are rounded); also accepts exponent notation.
pub fn parse_seconds_to_ns(text: &str) -> Option<u64> {
    let plain = text.bytes().all(|b| b.is_ascii_digit() || b == b'.');
    if plain {
        let (whole, frac) = text.split_once('.').unwrap_or((text, ""));
        if whole.is_empty() && frac.is_empty() {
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
