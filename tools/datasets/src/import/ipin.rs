//! IPIN-competition logfiles, as the GetSensorData Android app writes them
//! (IPIN 2020-2023 smartphone tracks): `%` header lines, then one record a
//! line, `TAG;AppTimestamp(s);SensorTimestamp(s);values…`:
//!
//! - `ACCE`, `GYRO`, `MAGN`: x, y, z (m/s², rad/s, µT) in the phone's axes;
//! - `PRES`: pressure, mbar;
//! - `GNSS`: latitude, longitude, altitude, bearing, accuracy, speed, …
//!   (the sensor timestamp is the fix's UTC time; the app logs most fixes twice);
//! - `POSI`: a ground-truth landmark (timestamp, counter, latitude,
//!   longitude, floor, building);
//! - anything else (Wi-Fi, light, orientation, sound, …) is not used.
//!
//! Time base. The sensor timestamps space the samples accurately; the app
//! timestamps share one clock across sensors but lag by a variable
//! delivery delay. Sensor times are moved onto the app clock by the 1st
//! percentile of `app − sensor` over the accelerometer samples (the
//! shortest delivery delay, robust to a few outliers), then the whole
//! recording by as much as makes the first accelerometer time non-negative.
//! GNSS fixes and landmarks carry app times only.

use super::merge::{Streams, merge};
use super::{
    AxisMap, BadLine, BadRows, ImportError, ImportReport, Imported, StreamCounts, set_metadata,
};
use pns_acquisition_core::GnssFix;
use std::io::BufRead;

/// The start point written as the recording's reference.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum StartReference {
    /// The first `POSI` landmark (the competition gives the start point).
    #[default]
    FirstLandmark,
    /// This point (degrees, metres; NaN height when unknown).
    Given {
        /// Latitude, degrees.
        lat_deg: f64,
        /// Longitude, degrees.
        lon_deg: f64,
        /// Height, m (NaN: unknown).
        alt_m: f64,
    },
    /// No reference.
    None,
}

/// How to import an IPIN logfile.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IpinOptions {
    /// Phone axes to FRD.
    pub axes: AxisMap,
    /// Skip and count bad lines, or refuse the file.
    pub bad_rows: BadRows,
    /// The start point.
    pub reference: StartReference,
    /// Magnetic declination, degrees east; None: from the World Magnetic
    /// Model at the reference on the logfile's date (when both are known).
    pub declination_deg: Option<f64>,
    /// Leave the GNSS fixes out.
    pub without_gnss: bool,
}

/// A ground-truth landmark (`POSI` line).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landmark {
    /// Time on the output's time base, s.
    pub t_s: f64,
    /// The logfile's counter.
    pub counter: u32,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Floor.
    pub floor: i32,
    /// Building.
    pub building: i32,
}

/// An imported logfile and its landmarks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IpinImport {
    /// The CSV v1 rows, metadata and report.
    pub imported: Imported,
    /// The `POSI` landmarks, in file order.
    pub landmarks: Vec<Landmark>,
    /// Phone model from the header.
    pub phone_model: Option<String>,
    /// Sensor time minus app time correction applied, s.
    pub sensor_to_app_s: f64,
    /// Shift that made the first accelerometer time non-negative, s.
    pub shift_s: f64,
}

/// Mean Earth radius of the landmarks' local east/north, m (equirectangular).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

impl IpinImport {
    /// Landmarks as `truth-ipin.csv`: `t_s,posi,lat_deg,lon_deg,floor,building,east_m,north_m`,
    /// east/north in metres from the first landmark.
    pub fn write_landmarks<W: std::io::Write>(&self, mut out: W) -> std::io::Result<W> {
        writeln!(
            out,
            "t_s,posi,lat_deg,lon_deg,floor,building,east_m,north_m"
        )?;
        let Some(first) = self.landmarks.first() else {
            return Ok(out);
        };
        let cos_lat = first.lat_deg.to_radians().cos();
        for l in &self.landmarks {
            let east = (l.lon_deg - first.lon_deg).to_radians() * cos_lat * EARTH_RADIUS_M;
            let north = (l.lat_deg - first.lat_deg).to_radians() * EARTH_RADIUS_M;
            writeln!(
                out,
                "{:.4},{},{:.9},{:.9},{},{},{:.3},{:.3}",
                l.t_s, l.counter, l.lat_deg, l.lon_deg, l.floor, l.building, east, north
            )?;
        }
        Ok(out)
    }
}

/// A record's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tag {
    Acc,
    Gyro,
    Mag,
    Pressure,
    Gnss,
    Posi,
}

impl Tag {
    fn of(text: &str) -> Option<Tag> {
        Some(match text {
            "ACCE" => Tag::Acc,
            "GYRO" => Tag::Gyro,
            "MAGN" => Tag::Mag,
            "PRES" => Tag::Pressure,
            "GNSS" => Tag::Gnss,
            "POSI" => Tag::Posi,
            _ => return None,
        })
    }

    /// Numeric fields after the tag that must be present.
    fn needed(self) -> usize {
        match self {
            Tag::Acc | Tag::Gyro | Tag::Mag => 5,
            Tag::Pressure => 3,
            Tag::Gnss => 8,
            Tag::Posi => 6,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Tag::Acc => "ACCE",
            Tag::Gyro => "GYRO",
            Tag::Mag => "MAGN",
            Tag::Pressure => "PRES",
            Tag::Gnss => "GNSS",
            Tag::Posi => "POSI",
        }
    }
}

/// Raw records of one stream: (app s, sensor s, values).
#[derive(Debug, Default)]
struct Raw {
    app: Vec<f64>,
    sensor: Vec<f64>,
    values: Vec<Vec<f64>>,
}

impl Raw {
    fn last_sensor(&self) -> Option<f64> {
        self.sensor.last().copied()
    }
}

struct Parser<'a> {
    origin: &'a str,
    policy: BadRows,
    report: ImportReport,
    acc: Raw,
    gyro: Raw,
    mag: Raw,
    pressure: Raw,
    gnss: Raw,
    posi: Raw,
    phone_model: Option<String>,
    date: Option<String>,
}

impl Parser<'_> {
    fn bad(&mut self, line: u64, reason: String) -> Result<(), ImportError> {
        let bad = BadLine {
            file: self.origin.to_owned(),
            line,
            reason,
        };
        self.report.bad.push(bad, self.policy)
    }

    fn header(&mut self, text: &str) {
        let body = text.trim_start_matches('%').trim();
        if let Some(model) = body.strip_prefix("Model:") {
            self.phone_model = Some(model.trim().to_owned());
        } else if let Some(date) = body.strip_prefix("Date of creation:") {
            self.date = parse_header_date(date);
        }
    }

    fn record(&mut self, line: u64, text: &str) -> Result<(), ImportError> {
        let fields: Vec<&str> = text.split(';').map(str::trim).collect();
        let Some(tag) = fields.first().and_then(|t| Tag::of(t)) else {
            self.report.ignored_lines += 1;
            return Ok(());
        };
        let numbers = match numbers(tag, fields.get(1..).unwrap_or_default()) {
            Ok(numbers) => numbers,
            Err(reason) => return self.bad(line, reason),
        };
        let (app, sensor) = match numbers.as_slice() {
            [a, s, ..] => (*a, *s),
            _ => return Ok(()),
        };
        let rest = numbers.get(2..).unwrap_or_default().to_vec();
        self.push(line, tag, app, sensor, rest)
    }

    /// Adds one record to its stream, unless it repeats a fix or its time
    /// does not increase.
    fn push(
        &mut self,
        line: u64,
        tag: Tag,
        app: f64,
        sensor: f64,
        rest: Vec<f64>,
    ) -> Result<(), ImportError> {
        let stream = match tag {
            Tag::Acc => &mut self.acc,
            Tag::Gyro => &mut self.gyro,
            Tag::Mag => &mut self.mag,
            Tag::Pressure => &mut self.pressure,
            Tag::Gnss => &mut self.gnss,
            Tag::Posi => {
                // POSI: timestamp, counter, lat, lon, floor, building.
                self.posi.app.push(app);
                self.posi.sensor.push(sensor);
                self.posi.values.push(rest);
                return Ok(());
            }
        };
        // GNSS times are the fix's UTC seconds; the app logs a fix again
        // until the next one arrives.
        if tag == Tag::Gnss
            && stream.last_sensor() == Some(sensor)
            && stream.values.last() == Some(&rest)
        {
            self.report.repeated_fixes += 1;
            return Ok(());
        }
        // A fix is placed at its app time, which must increase; its UTC
        // time may lag (a stale fix of another provider, logged late) and
        // is not a time axis.
        let (clock, time, previous) = if tag == Tag::Gnss {
            ("app", app, stream.app.last().copied())
        } else {
            ("sensor", sensor, stream.last_sensor())
        };
        if let Some(previous) = previous
            && time <= previous
        {
            let what = if time == previous {
                "repeats"
            } else {
                "goes back from"
            };
            return self.bad(
                line,
                format!(
                    "{} {clock} time {time} s {what} the previous one ({previous} s)",
                    tag.name()
                ),
            );
        }
        stream.app.push(app);
        stream.sensor.push(sensor);
        stream.values.push(rest);
        Ok(())
    }
}

/// The numbers a record of `tag` needs, or why its fields are unusable.
fn numbers(tag: Tag, values: &[&str]) -> Result<Vec<f64>, String> {
    let needed = tag.needed();
    if values.len() < needed {
        return Err(format!(
            "{} record has {} fields, needs at least {needed} (truncated line?)",
            tag.name(),
            values.len()
        ));
    }
    let mut numbers = Vec::with_capacity(needed);
    for (k, field) in values.iter().take(needed).enumerate() {
        match field.parse::<f64>() {
            Ok(v) if v.is_finite() => numbers.push(v),
            Ok(_) => {
                return Err(format!(
                    "{} field {} is not finite ({field})",
                    tag.name(),
                    k + 2
                ));
            }
            Err(_) => {
                return Err(format!(
                    "{} field {} is not a number: {field:?}",
                    tag.name(),
                    k + 2
                ));
            }
        }
    }
    Ok(numbers)
}

/// `Wed Jun 14 10:00:58 GMT+02:00 2023` → `2023-06-14`.
fn parse_header_date(text: &str) -> Option<String> {
    let parts: Vec<&str> = text.split_whitespace().collect();
    const MONTHS: [&str; 12] = [
        "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
    ];
    let month = parts
        .iter()
        .find_map(|p| MONTHS.iter().position(|m| p.starts_with(m)))?;
    let year: i32 = parts.last()?.parse().ok()?;
    let day: u32 = parts
        .iter()
        .skip_while(|p| !MONTHS.iter().any(|m| p.starts_with(m)))
        .nth(1)?
        .parse()
        .ok()?;
    Some(format!("{year:04}-{:02}-{day:02}", month + 1))
}

/// The `q` quantile (0..1) of `values`, linear between order statistics.
fn quantile(values: &mut [f64], q: f64) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        return None;
    }
    let pos = q.clamp(0.0, 1.0) * (n - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let (a, b) = (*values.get(lo)?, *values.get(hi)?);
    Some(a + (b - a) * (pos - lo as f64))
}

fn vectors(raw: &Raw, offset: f64) -> Vec<(f64, [f64; 3])> {
    raw.sensor
        .iter()
        .zip(&raw.values)
        .filter_map(|(t, v)| match v.as_slice() {
            [x, y, z, ..] => Some((t + offset, [*x, *y, *z])),
            _ => None,
        })
        .collect()
}

/// Reads an IPIN logfile from `input`; `origin` names it in every message.
pub fn import<R: BufRead>(
    input: R,
    origin: &str,
    options: &IpinOptions,
) -> Result<IpinImport, ImportError> {
    let parser = parse(input, origin, options.bad_rows)?;
    let missing = |stream| ImportError::MissingStream {
        file: origin.to_owned(),
        stream,
    };
    if parser.acc.sensor.is_empty() {
        return Err(missing("accelerometer (ACCE)"));
    }
    if parser.gyro.sensor.is_empty() {
        return Err(missing("gyroscope (GYRO)"));
    }
    if parser.mag.sensor.is_empty() {
        return Err(missing("magnetometer (MAGN)"));
    }
    let mut delays: Vec<f64> = parser
        .acc
        .app
        .iter()
        .zip(&parser.acc.sensor)
        .map(|(a, s)| a - s)
        .collect();
    let sensor_to_app = quantile(&mut delays, 0.01).unwrap_or(0.0);
    let first = parser.acc.sensor.first().copied().unwrap_or(0.0) + sensor_to_app;
    let shift = (-first).max(0.0);

    let streams = streams(&parser, sensor_to_app + shift, shift, options.without_gnss);
    let (rows, counts) = merge(&streams, &options.axes);
    if rows.is_empty() {
        return Err(ImportError::NoOverlap {
            file: origin.to_owned(),
        });
    }
    let landmarks = landmarks(&parser.posi, shift);
    let metadata = metadata(&parser, origin, options, &landmarks, sensor_to_app, shift);
    let mut report = parser.report;
    report.samples = StreamCounts {
        acc: parser.acc.sensor.len() as u64,
        gyro: parser.gyro.sensor.len() as u64,
        mag: parser.mag.sensor.len() as u64,
        pressure: parser.pressure.sensor.len() as u64,
        gnss: if options.without_gnss {
            0
        } else {
            parser.gnss.sensor.len() as u64
        },
    };
    report.merge = counts;
    Ok(IpinImport {
        imported: Imported {
            rows,
            metadata,
            report,
        },
        landmarks,
        phone_model: parser.phone_model,
        sensor_to_app_s: sensor_to_app,
        shift_s: shift,
    })
}

/// Reads every line: `%` headers, then the records of each stream.
fn parse<'a, R: BufRead>(
    mut input: R,
    origin: &'a str,
    policy: BadRows,
) -> Result<Parser<'a>, ImportError> {
    let mut parser = Parser {
        origin,
        policy,
        report: ImportReport::default(),
        acc: Raw::default(),
        gyro: Raw::default(),
        mag: Raw::default(),
        pressure: Raw::default(),
        gnss: Raw::default(),
        posi: Raw::default(),
        phone_model: None,
        date: None,
    };
    let mut buffer = Vec::new();
    let mut line = 0u64;
    loop {
        buffer.clear();
        let n = input
            .read_until(b'\n', &mut buffer)
            .map_err(|source| ImportError::Io {
                file: origin.to_owned(),
                source,
            })?;
        if n == 0 {
            break;
        }
        line += 1;
        // Wi-Fi names may be any bytes; the records PNS reads are ASCII.
        let text = String::from_utf8_lossy(&buffer);
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        if text.starts_with('%') {
            parser.header(text);
            continue;
        }
        parser.record(line, text)?;
    }
    Ok(parser)
}

/// The streams on the app clock: sensors at their sensor time plus
/// `offset`, GNSS fixes at their app time plus `shift`.
fn streams(parser: &Parser<'_>, offset: f64, shift: f64, without_gnss: bool) -> Streams {
    let mut streams = Streams {
        acc: vectors(&parser.acc, offset),
        gyro: vectors(&parser.gyro, offset),
        mag: vectors(&parser.mag, offset),
        pressure: parser
            .pressure
            .sensor
            .iter()
            .zip(&parser.pressure.values)
            .filter_map(|(t, v)| v.first().map(|mbar| (t + offset, mbar * 100.0)))
            .collect(),
        gnss: Vec::new(),
    };
    if !without_gnss {
        streams.gnss = parser
            .gnss
            .app
            .iter()
            .zip(&parser.gnss.values)
            .filter_map(|(t, v)| match v.as_slice() {
                // lat, lon, alt, bearing, accuracy, speed
                [lat, lon, alt, bearing, accuracy, speed, ..] => Some((
                    t + shift,
                    GnssFix {
                        lat_deg: *lat,
                        lon_deg: *lon,
                        alt_m: *alt,
                        hacc_m: *accuracy,
                        vacc_m: f64::NAN,
                        speed_mps: *speed,
                        course_deg: *bearing,
                    },
                )),
                _ => None,
            })
            .collect();
    }
    streams
}

/// The POSI records, at their app time plus `shift`.
fn landmarks(posi: &Raw, shift: f64) -> Vec<Landmark> {
    posi.app
        .iter()
        .zip(&posi.sensor)
        .zip(&posi.values)
        .filter_map(|((t, counter), v)| match v.as_slice() {
            [lat, lon, floor, building, ..] => Some(Landmark {
                t_s: t + shift,
                counter: *counter as u32,
                lat_deg: *lat,
                lon_deg: *lon,
                floor: *floor as i32,
                building: *building as i32,
            }),
            _ => None,
        })
        .collect()
}

/// The recording's metadata: its source, axes and time base, and the
/// date, declination and reference point when they are known.
fn metadata(
    parser: &Parser<'_>,
    origin: &str,
    options: &IpinOptions,
    landmarks: &[Landmark],
    sensor_to_app: f64,
    shift: f64,
) -> pns_acquisition_core::Metadata {
    let mut metadata = pns_acquisition_core::Metadata::default();
    let file_name = std::path::Path::new(origin)
        .file_name()
        .map_or_else(|| origin.to_owned(), |n| n.to_string_lossy().into_owned());
    set_metadata(
        &mut metadata,
        "source",
        match &parser.phone_model {
            Some(m) => format!("IPIN logfile {file_name} ({m})"),
            None => format!("IPIN logfile {file_name}"),
        },
    );
    set_metadata(&mut metadata, "device_to_frd", options.axes.describe());
    set_metadata(
        &mut metadata,
        "time_base",
        format!("app clock: sensor time {sensor_to_app:+.4} s, shifted {shift:.4} s"),
    );
    if let Some(date) = &parser.date {
        set_metadata(&mut metadata, "date", date.clone());
    }
    let reference = match options.reference {
        StartReference::FirstLandmark => {
            landmarks.first().map(|l| (l.lat_deg, l.lon_deg, f64::NAN))
        }
        StartReference::Given {
            lat_deg,
            lon_deg,
            alt_m,
        } => Some((lat_deg, lon_deg, alt_m)),
        StartReference::None => None,
    };
    let declination = options.declination_deg.or_else(|| {
        let (lat, lon, alt) = reference?;
        let date = pns_acquisition_core::geomag::CalendarDate::parse(parser.date.as_deref()?)?;
        let alt = if alt.is_finite() { alt } else { 0.0 };
        pns_acquisition_core::geomag::earth_field(lat, lon, alt, date).map(|f| f.declination_deg)
    });
    if let Some(d) = declination {
        set_metadata(&mut metadata, "declination_deg", format!("{d:.2}"));
    }
    if let Some((lat, lon, alt)) = reference {
        set_metadata(&mut metadata, "reference_lat_deg", format!("{lat:.9}"));
        set_metadata(&mut metadata, "reference_lon_deg", format!("{lon:.9}"));
        if alt.is_finite() {
            set_metadata(&mut metadata, "reference_alt_m", format!("{alt:.3}"));
        }
    }
    metadata
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]
    use super::*;

    const HEAD: &str = "% LogFile created by the 'GetSensorData' App for Android.
% Date of creation: Wed Jun 14 10:00:58 GMT+02:00 2023
% Model:                   \tSM-A520F
";

    fn lines(k: u32, t: f64) -> String {
        let s = 1000.0 + t;
        let a = t + 0.004 + 0.001 * f64::from(k % 3);
        format!(
            "GYRO;{a:.4};{:.4};0.1;0.2;0.3;3\nMAGN;{a:.4};{:.4};-2.1;-34.1;-45.4;0\nACCE;{a:.4};{s:.4};-1.0;8.26;6.2;3\n",
            s - 0.002,
            s - 0.001
        )
    }

    fn logfile(extra: &str) -> String {
        let mut text = HEAD.to_owned();
        for k in 0..100 {
            text.push_str(&lines(k, 0.02 * f64::from(k)));
            if k == 50 {
                text.push_str(extra);
            }
        }
        text.push_str("PRES;1.0;1001.0;976.2273;3\n");
        text.push_str("GNSS;1.1;1686729678.0;49.461269;11.111049;346.0;79.5;9.0;0.1;22;19\n");
        text.push_str("GNSS;1.2;1686729678.0;49.461269;11.111049;346.0;79.5;9.0;0.1;22;19\n");
        text.push_str("POSI;0.5;1;49.461316433032;11.110964442580;0;100\n");
        text.push_str("WIFI;1.3;1.3;eduroam;00:11;2412;-70\n");
        text
    }

    #[test]
    fn a_logfile_becomes_rows_on_the_accelerometer_timeline() {
        let options = IpinOptions {
            axes: AxisMap::parse("-z,x,-y").unwrap(),
            ..IpinOptions::default()
        };
        let out = import(logfile("").as_bytes(), "t.txt", &options).unwrap();
        let rows = &out.imported.rows;
        let report = &out.imported.report;
        // The last ACCE lies after the last GYRO and MAGN: nothing to interpolate.
        assert_eq!(rows.len(), 99, "{report:?}");
        assert_eq!(report.merge.outside_span, 1);
        assert_eq!(report.bad.count, 0);
        assert_eq!(report.repeated_fixes, 1);
        assert_eq!(report.ignored_lines, 1);
        assert_eq!(out.phone_model.as_deref(), Some("SM-A520F"));
        // Delivery delay: app - sensor = -1000 + 0.004 at its shortest.
        assert!((out.sensor_to_app_s - (-999.996)).abs() < 1e-6);
        assert_eq!(rows[0].acc_mps2, [-6.2, -1.0, -8.26]);
        assert!((rows[0].gyro_radps[0] + 0.3).abs() < 1e-12);
        assert_eq!(rows.iter().filter(|r| r.pressure_pa.is_some()).count(), 1);
        let p = rows.iter().find_map(|r| r.pressure_pa).unwrap();
        assert!((p - 97622.73).abs() < 1e-6);
        let fix = rows.iter().find_map(|r| r.gnss).unwrap();
        assert_eq!(fix.hacc_m, 9.0);
        assert_eq!(fix.course_deg, 79.5);
        let m = &out.imported.metadata;
        assert_eq!(m.reference_lat_deg, Some(49.461316433));
        assert!(
            m.entries
                .iter()
                .any(|(k, v)| k == "date" && v == "2023-06-14")
        );
        let d = m.declination_deg.unwrap();
        assert!((3.0..5.0).contains(&d), "Nuremberg 2023: {d}");
        assert_eq!(out.landmarks.len(), 1);
        let mut truth = Vec::new();
        out.write_landmarks(&mut truth).unwrap();
        let truth = String::from_utf8(truth).unwrap();
        assert!(truth.ends_with(",0,100,0.000,0.000\n"), "{truth}");
    }

    #[test]
    fn bad_lines_are_counted_with_their_line_numbers() {
        let bad = "ACCE;1.0;1001.0\nGYRO;1.0;1001.005;NaN;0;0;3\nMAGN;1.0;1001.005;x;0;0;0\nACCE;1.1;1000.5;0;0;9.8;3\nACCE;1.1;1001.0;0;0;9.8;3\n";
        let text = logfile(bad);
        let out = import(text.as_bytes(), "bad.txt", &IpinOptions::default()).unwrap();
        let report = &out.imported.report;
        assert_eq!(report.bad.count, 5, "{:?}", report.bad);
        // Header 3 lines, 51 blocks of 3 lines: the bad ones follow at 157...
        let numbers: Vec<u64> = report.bad.kept.iter().map(|b| b.line).collect();
        assert_eq!(numbers, vec![157, 158, 159, 160, 161]);
        let reasons: Vec<&str> = report.bad.kept.iter().map(|b| b.reason.as_str()).collect();
        assert!(reasons[0].contains("truncated"), "{}", reasons[0]);
        assert!(reasons[1].contains("not finite"), "{}", reasons[1]);
        assert!(reasons[2].contains("not a number"), "{}", reasons[2]);
        assert!(reasons[3].contains("goes back"), "{}", reasons[3]);
        assert!(reasons[4].contains("repeats"), "{}", reasons[4]);
        assert!(report.bad.kept[0].to_string().starts_with("bad.txt:157: "));
        assert_eq!(out.imported.rows.len(), 99);

        let strict = IpinOptions {
            bad_rows: BadRows::Reject,
            ..IpinOptions::default()
        };
        match import(text.as_bytes(), "bad.txt", &strict) {
            Err(ImportError::Rejected(b)) => assert_eq!(b.line, 157),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn missing_streams_are_errors_not_panics() {
        let text = format!("{HEAD}ACCE;0.1;1.0;0;0;9.8;3\n");
        let err = import(text.as_bytes(), "acc.txt", &IpinOptions::default()).unwrap_err();
        assert!(err.to_string().contains("gyroscope"), "{err}");
        let err = import(&b""[..], "empty.txt", &IpinOptions::default()).unwrap_err();
        assert!(err.to_string().starts_with("empty.txt"), "{err}");
        let garbage: Vec<u8> = (0..=255u8).cycle().take(5000).collect();
        assert!(import(&garbage[..], "garbage.bin", &IpinOptions::default()).is_err());
    }

    #[test]
    fn header_dates_parse() {
        assert_eq!(
            parse_header_date(" Wed Jun 14 10:00:58 GMT+02:00 2023").as_deref(),
            Some("2023-06-14")
        );
        assert_eq!(parse_header_date("yesterday"), None);
    }
}
