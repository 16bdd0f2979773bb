//! Any CSV log, mapped by a small TOML file: which columns hold which
//! sensor, in which units and axes, and in which file when every sensor
//! has its own. Streams are asynchronous: in one wide file a sensor's
//! sample is on the rows where its cells are filled (empty cells: no
//! sample), and every stream may have its own time column and file.
//!
//! ```toml
//! # defaults for every stream
//! delimiter = ","           # one character, or "tab"
//! comment = "#"             # lines starting with it are skipped
//! header = true             # the first other line names the columns
//! time = "t"                # a column name, or its 0-based index
//! time_unit = "ms"          # s, ms, us or ns
//! start_at_zero = true      # the first accelerometer sample is t = 0
//! axes = "-z,x,-y"          # FRD x, y, z as signed device axes
//! # device_to_frd = [[0, 0, -1], [1, 0, 0], [0, -1, 0]]   # or the matrix
//!
//! [metadata]                # written as `# key: value`
//! declination_deg = 1.47
//!
//! [acc]
//! columns = ["ax", "ay", "az"]
//! unit = "m/s2"             # m/s2 or g
//! [gyro]
//! file = "gyro.csv"         # beside the main file; default: the main file
//! columns = [1, 2, 3]
//! unit = "deg/s"            # rad/s or deg/s
//! [mag]
//! columns = ["mx", "my", "mz"]
//! unit = "uT"               # uT, nT, mT or gauss
//! scale = 1.0               # times the unit (e.g. relative units × local field)
//! [pressure]                # optional
//! column = "p"
//! unit = "hPa"              # Pa, hPa, mbar or kPa
//! [gnss]                    # optional; alt, speed and course may be left out
//! lat = "lat"
//! lon = "lon"
//! hacc = "acc"
//! ```

mod read;

use super::merge::{Series, Streams, merge};
use super::{AxisMap, BadRows, ImportError, ImportReport, Imported, StreamCounts, set_metadata};
use pns_acquisition_core::GnssFix;
use read::{Read1, read_file};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// A column: its header name or its 0-based index.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum Column {
    /// By header name.
    Name(String),
    /// By 0-based position.
    Index(usize),
}

impl std::fmt::Display for Column {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Column::Name(n) => write!(f, "{n:?}"),
            Column::Index(i) => write!(f, "#{i}"),
        }
    }
}

/// Where a stream's samples are and how its file is laid out; unset
/// fields take the mapping's top-level values.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    /// The file, relative to the main file's directory; default: the main file.
    pub file: Option<PathBuf>,
    /// Field delimiter: one character, or `tab`.
    pub delimiter: Option<String>,
    /// Lines starting with this are comments.
    pub comment: Option<String>,
    /// The first non-comment line names the columns.
    pub header: Option<bool>,
    /// The time column.
    pub time: Option<Column>,
    /// Unit of the time column: `s`, `ms`, `us` or `ns`.
    pub time_unit: Option<String>,
}

/// Declares a stream's mapping: its own fields, then the [`Layout`] fields
/// every stream may set for itself (file, delimiter, comment, header, time
/// column and unit), and `layout()` to read them as one.
macro_rules! stream {
    (
        $(#[$doc:meta])*
        $name:ident { $($(#[$fdoc:meta])* $field:ident: $ty:ty,)* }
    ) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            $($(#[$fdoc])* pub $field: $ty,)*
            /// Own file.
            pub file: Option<PathBuf>,
            /// Own delimiter.
            pub delimiter: Option<String>,
            /// Own comment marker.
            pub comment: Option<String>,
            /// Own header flag.
            pub header: Option<bool>,
            /// Own time column.
            pub time: Option<Column>,
            /// Own time unit.
            pub time_unit: Option<String>,
        }

        impl $name {
            /// Where this stream's samples are, as the mapping set it.
            fn layout(&self) -> Layout {
                Layout {
                    file: self.file.clone(),
                    delimiter: self.delimiter.clone(),
                    comment: self.comment.clone(),
                    header: self.header,
                    time: self.time.clone(),
                    time_unit: self.time_unit.clone(),
                }
            }
        }
    };
}

stream! {
    /// A three-axis sensor.
    VectorStream {
        /// Device x, y, z columns.
        columns: [Column; 3],
        /// Unit of the values.
        unit: Option<String>,
        /// Extra factor applied after the unit.
        scale: Option<f64>,
    }
}

stream! {
    /// The barometer.
    PressureStream {
        /// The pressure column.
        column: Column,
        /// Its unit: `Pa`, `hPa`, `mbar`, `kPa`.
        unit: Option<String>,
    }
}

stream! {
    /// GNSS fixes.
    GnssStream {
        /// Latitude, degrees.
        lat: Column,
        /// Longitude, degrees.
        lon: Column,
        /// Horizontal accuracy (1-sigma), m.
        hacc: Column,
        /// Height, m.
        alt: Option<Column>,
        /// Ground speed, m/s.
        speed: Option<Column>,
        /// Course over ground, degrees.
        course: Option<Column>,
    }
}

/// The mapping file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mapping {
    /// Default field delimiter (`,`).
    pub delimiter: Option<String>,
    /// Default comment marker (`#`).
    pub comment: Option<String>,
    /// Default header flag (true).
    pub header: Option<bool>,
    /// Default time column.
    pub time: Option<Column>,
    /// Default time unit (`s`).
    pub time_unit: Option<String>,
    /// Subtract the first accelerometer time from every time (default true).
    pub start_at_zero: Option<bool>,
    /// FRD x, y, z as signed device axes, e.g. `-z,x,-y`.
    pub axes: Option<String>,
    /// Or the device-to-FRD matrix, row by row.
    pub device_to_frd: Option<[[f64; 3]; 3]>,
    /// `# key: value` lines of the output.
    #[serde(default)]
    pub metadata: BTreeMap<String, toml::Value>,
    /// Accelerometer.
    pub acc: VectorStream,
    /// Gyroscope.
    pub gyro: VectorStream,
    /// Magnetometer.
    pub mag: VectorStream,
    /// Barometer.
    pub pressure: Option<PressureStream>,
    /// GNSS.
    pub gnss: Option<GnssStream>,
}

impl Mapping {
    /// Parses a mapping; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ImportError> {
        toml::from_str(text).map_err(|e| ImportError::Mapping {
            origin: origin.to_owned(),
            reason: e.to_string(),
        })
    }

    /// The axis mapping (identity when none is given).
    pub fn axis_map(&self, origin: &str) -> Result<AxisMap, ImportError> {
        let err = |e: super::AxisMapError| ImportError::Mapping {
            origin: origin.to_owned(),
            reason: e.to_string(),
        };
        match (&self.axes, &self.device_to_frd) {
            (Some(_), Some(_)) => Err(ImportError::Mapping {
                origin: origin.to_owned(),
                reason: "give either axes or device_to_frd, not both".to_owned(),
            }),
            (Some(a), None) => AxisMap::parse(a).map_err(err),
            (None, Some(m)) => AxisMap::from_matrix(*m).map_err(err),
            (None, None) => Ok(AxisMap::IDENTITY),
        }
    }
}

/// Where the importer finds the files a mapping names.
pub trait Files {
    /// Opens `file` (None: the main file); the name used in messages with it.
    fn open(&self, file: Option<&Path>) -> std::io::Result<(String, Box<dyn Read + '_>)>;

    /// The name of `file` in messages.
    fn name(&self, file: Option<&Path>) -> String;
}

/// Files on disk: the main file and others beside it.
#[derive(Debug, Clone)]
pub struct Directory {
    /// The file named on the command line.
    pub main: PathBuf,
}

impl Files for Directory {
    fn open(&self, file: Option<&Path>) -> std::io::Result<(String, Box<dyn Read + '_>)> {
        let path = match file {
            None => self.main.clone(),
            Some(f) if f.is_absolute() => f.to_path_buf(),
            Some(f) => self
                .main
                .parent()
                .map_or_else(|| f.to_path_buf(), |d| d.join(f)),
        };
        let name = path.display().to_string();
        let reader = std::fs::File::open(&path)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{name}: {e}")))?;
        Ok((name, Box::new(std::io::BufReader::new(reader))))
    }

    fn name(&self, file: Option<&Path>) -> String {
        match file {
            None => self.main.display().to_string(),
            Some(f) => f.display().to_string(),
        }
    }
}

/// Files in memory (tests, tools that already hold the text).
#[derive(Debug, Clone, Default)]
pub struct InMemory {
    /// The main file's name and text.
    pub main: (String, String),
    /// Other files by name.
    pub others: BTreeMap<PathBuf, String>,
}

impl Files for InMemory {
    fn open(&self, file: Option<&Path>) -> std::io::Result<(String, Box<dyn Read + '_>)> {
        match file {
            None => Ok((self.main.0.clone(), Box::new(self.main.1.as_bytes()))),
            Some(f) => self
                .others
                .get(f)
                .map(|t| {
                    (
                        f.display().to_string(),
                        Box::new(t.as_bytes()) as Box<dyn Read>,
                    )
                })
                .ok_or_else(|| {
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        format!("{}: no such file", f.display()),
                    )
                }),
        }
    }

    fn name(&self, file: Option<&Path>) -> String {
        match file {
            None => self.main.0.clone(),
            Some(f) => f.display().to_string(),
        }
    }
}

/// Which stream a layout feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Acc,
    Gyro,
    Mag,
    Pressure,
    Gnss,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Acc => "acc",
            Kind::Gyro => "gyro",
            Kind::Mag => "mag",
            Kind::Pressure => "pressure",
            Kind::Gnss => "gnss",
        }
    }
}

/// A stream resolved against the defaults.
#[derive(Debug, Clone)]
struct Plan {
    kind: Kind,
    file: Option<PathBuf>,
    delimiter: u8,
    comment: Option<u8>,
    header: bool,
    time: Column,
    time_scale: f64,
    /// Value columns (3 for vectors, 1 for pressure; GNSS: lat, lon, hacc, alt, speed, course).
    columns: Vec<Option<Column>>,
    /// Factor on the values (vectors, pressure).
    scale: f64,
}

fn unit_factor(kind: &str, unit: Option<&str>, origin: &str) -> Result<f64, ImportError> {
    let u = unit.map(|u| u.trim().to_ascii_lowercase());
    let factor = match (kind, u.as_deref()) {
        ("acc", None | Some("m/s2" | "m/s^2" | "mps2")) => Some(1.0),
        ("acc", Some("g")) => Some(9.806_65),
        ("gyro", None | Some("rad/s" | "radps")) => Some(1.0),
        ("gyro", Some("deg/s" | "dps" | "°/s")) => Some(core::f64::consts::PI / 180.0),
        ("mag", None | Some("ut" | "µt" | "microtesla")) => Some(1.0),
        ("mag", Some("nt")) => Some(1e-3),
        ("mag", Some("mt")) => Some(1e3),
        ("mag", Some("g" | "gauss")) => Some(100.0),
        ("mag", Some("mg" | "milligauss")) => Some(0.1),
        ("pressure", None | Some("pa")) => Some(1.0),
        ("pressure", Some("hpa" | "mbar")) => Some(100.0),
        ("pressure", Some("kpa")) => Some(1000.0),
        ("pressure", Some("bar")) => Some(1e5),
        ("time", None | Some("s")) => Some(1.0),
        ("time", Some("ms")) => Some(1e-3),
        ("time", Some("us" | "µs")) => Some(1e-6),
        ("time", Some("ns")) => Some(1e-9),
        _ => None,
    };
    factor.ok_or_else(|| ImportError::Mapping {
        origin: origin.to_owned(),
        reason: format!(
            "{kind}: unknown unit {:?}",
            unit.unwrap_or_default().to_owned()
        ),
    })
}

fn one_byte(what: &str, text: Option<&str>, default: u8, origin: &str) -> Result<u8, ImportError> {
    match text {
        None => Ok(default),
        Some("tab" | "\\t" | "\t") => Ok(b'\t'),
        Some(t) if t.len() == 1 => Ok(t.as_bytes().first().copied().unwrap_or(default)),
        Some(t) => Err(ImportError::Mapping {
            origin: origin.to_owned(),
            reason: format!("{what} must be one character, got {t:?}"),
        }),
    }
}

impl Mapping {
    #[allow(clippy::too_many_arguments)]
    fn plan(
        &self,
        kind: Kind,
        layout: Layout,
        columns: Vec<Option<Column>>,
        unit: Option<&str>,
        scale: Option<f64>,
        origin: &str,
    ) -> Result<Plan, ImportError> {
        let delimiter = one_byte(
            "delimiter",
            layout.delimiter.as_deref().or(self.delimiter.as_deref()),
            b',',
            origin,
        )?;
        let comment = match layout.comment.as_deref().or(self.comment.as_deref()) {
            Some("") => None,
            other => Some(one_byte("comment", other, b'#', origin)?),
        };
        let time =
            layout
                .time
                .or_else(|| self.time.clone())
                .ok_or_else(|| ImportError::Mapping {
                    origin: origin.to_owned(),
                    reason: format!("{}: no time column (set `time`)", kind.name()),
                })?;
        let time_scale = unit_factor(
            "time",
            layout.time_unit.as_deref().or(self.time_unit.as_deref()),
            origin,
        )?;
        let scale = unit_factor(kind.name(), unit, origin)? * scale.unwrap_or(1.0);
        if !(scale.is_finite() && scale != 0.0) {
            return Err(ImportError::Mapping {
                origin: origin.to_owned(),
                reason: format!("{}: scale must be finite and non-zero", kind.name()),
            });
        }
        Ok(Plan {
            kind,
            file: layout.file,
            delimiter,
            comment,
            header: layout.header.or(self.header).unwrap_or(true),
            time,
            time_scale,
            columns,
            scale,
        })
    }

    fn plans(&self, origin: &str) -> Result<Vec<Plan>, ImportError> {
        let vector = |kind: Kind, s: &VectorStream| {
            let layout = s.layout();
            let columns = s.columns.iter().cloned().map(Some).collect();
            self.plan(kind, layout, columns, s.unit.as_deref(), s.scale, origin)
        };
        let mut plans = vec![
            vector(Kind::Acc, &self.acc)?,
            vector(Kind::Gyro, &self.gyro)?,
            vector(Kind::Mag, &self.mag)?,
        ];
        if let Some(p) = &self.pressure {
            let layout = p.layout();
            plans.push(self.plan(
                Kind::Pressure,
                layout,
                vec![Some(p.column.clone())],
                p.unit.as_deref(),
                None,
                origin,
            )?);
        }
        if let Some(g) = &self.gnss {
            let layout = g.layout();
            let columns = vec![
                Some(g.lat.clone()),
                Some(g.lon.clone()),
                Some(g.hacc.clone()),
                g.alt.clone(),
                g.speed.clone(),
                g.course.clone(),
            ];
            plans.push(self.plan(Kind::Gnss, layout, columns, None, None, origin)?);
        }
        Ok(plans)
    }
}

/// Imports the files a mapping names. `origin` names the mapping in errors.
pub fn import(
    files: &dyn Files,
    mapping: &Mapping,
    origin: &str,
    axes: Option<AxisMap>,
    policy: BadRows,
) -> Result<Imported, ImportError> {
    let axes = match axes {
        Some(a) => a,
        None => mapping.axis_map(origin)?,
    };
    let plans = mapping.plans(origin)?;
    let mut report = ImportReport::default();
    let read = read_all(files, &plans, policy, &mut report)?;
    let take = |kind: Kind| -> Vec<(f64, Vec<f64>)> {
        read.get(&(kind as u8))
            .map(|r| r.samples.clone())
            .unwrap_or_default()
    };
    let (acc, gyro, mag) = (take(Kind::Acc), take(Kind::Gyro), take(Kind::Mag));
    let main_name = files.name(None);
    for (samples, stream) in [
        (&acc, "accelerometer"),
        (&gyro, "gyroscope"),
        (&mag, "magnetometer"),
    ] {
        if samples.is_empty() {
            return Err(ImportError::MissingStream {
                file: main_name,
                stream,
            });
        }
    }
    let start = if mapping.start_at_zero.unwrap_or(true) {
        acc.first().map_or(0.0, |s| s.0)
    } else {
        0.0
    };
    let (pressure, gnss) = (take(Kind::Pressure), take(Kind::Gnss));
    let streams = Streams {
        acc: vectors(&acc, start),
        gyro: vectors(&gyro, start),
        mag: vectors(&mag, start),
        pressure: pressure
            .iter()
            .filter_map(|(t, v)| v.first().map(|p| (t - start, *p)))
            .collect(),
        gnss: fixes(&gnss, start),
    };
    if streams.acc.iter().any(|(t, _)| *t < 0.0) {
        return Err(ImportError::Mapping {
            origin: origin.to_owned(),
            reason: "accelerometer times are negative: set start_at_zero = true".to_owned(),
        });
    }
    let (rows, counts) = merge(&streams, &axes);
    if rows.is_empty() {
        return Err(ImportError::NoOverlap { file: main_name });
    }
    report.samples = StreamCounts {
        acc: acc.len() as u64,
        gyro: gyro.len() as u64,
        mag: mag.len() as u64,
        pressure: pressure.len() as u64,
        gnss: gnss.len() as u64,
    };
    report.merge = counts;
    let metadata = metadata(mapping, origin, &main_name, &axes)?;
    Ok(Imported {
        rows,
        metadata,
        report,
    })
}

/// Reads every stream; streams sharing a file are read together, in one pass.
fn read_all(
    files: &dyn Files,
    plans: &[Plan],
    policy: BadRows,
    report: &mut ImportReport,
) -> Result<BTreeMap<u8, Read1>, ImportError> {
    let mut read: BTreeMap<u8, Read1> = BTreeMap::new();
    let mut done = vec![false; plans.len()];
    for (i, plan) in plans.iter().enumerate() {
        if done.get(i).copied().unwrap_or(true) {
            continue;
        }
        let group: Vec<&Plan> = plans
            .iter()
            .enumerate()
            .filter(|(j, p)| !done.get(*j).copied().unwrap_or(true) && p.file == plan.file)
            .map(|(_, p)| p)
            .collect();
        for (j, p) in plans.iter().enumerate() {
            if p.file == plan.file
                && let Some(d) = done.get_mut(j)
            {
                *d = true;
            }
        }
        read_file(files, &group, policy, report, &mut read)?;
    }
    Ok(read)
}

/// Three-axis samples, times shifted by `start`.
fn vectors(s: &[(f64, Vec<f64>)], start: f64) -> Series<[f64; 3]> {
    s.iter()
        .filter_map(|(t, v)| match v.as_slice() {
            [x, y, z, ..] => Some((t - start, [*x, *y, *z])),
            _ => None,
        })
        .collect()
}

/// GNSS fixes (lat, lon, hacc, alt, speed, course), times shifted by `start`.
fn fixes(s: &[(f64, Vec<f64>)], start: f64) -> Series<GnssFix> {
    s.iter()
        .filter_map(|(t, v)| match v.as_slice() {
            [lat, lon, hacc, alt, speed, course] => Some((
                t - start,
                GnssFix {
                    lat_deg: *lat,
                    lon_deg: *lon,
                    alt_m: *alt,
                    hacc_m: *hacc,
                    vacc_m: f64::NAN,
                    speed_mps: *speed,
                    course_deg: *course,
                },
            )),
            _ => None,
        })
        .collect()
}

/// The recording's metadata: where it came from, its axes, and the
/// mapping's own `[metadata]` keys.
fn metadata(
    mapping: &Mapping,
    origin: &str,
    main_name: &str,
    axes: &AxisMap,
) -> Result<pns_acquisition_core::Metadata, ImportError> {
    let mut metadata = pns_acquisition_core::Metadata::default();
    set_metadata(
        &mut metadata,
        "source",
        format!("{main_name} mapped by {origin}"),
    );
    set_metadata(&mut metadata, "device_to_frd", axes.describe());
    for (key, value) in &mapping.metadata {
        let text = match value {
            toml::Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        if key.is_empty() || key.contains(char::is_whitespace) || key.contains(':') {
            return Err(ImportError::Mapping {
                origin: origin.to_owned(),
                reason: format!("metadata key {key:?} must be one word"),
            });
        }
        // What a replay of the output would refuse, refused here.
        if let Err(reason) = pns_acquisition_core::csv_v1::used_metadata_number(key, text.trim()) {
            return Err(ImportError::Mapping {
                origin: origin.to_owned(),
                reason: format!("metadata {key:?}: {reason}"),
            });
        }
        set_metadata(&mut metadata, key, text);
    }
    Ok(metadata)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]
    use super::*;

    const MAPPING: &str = r#"
time = "time_ms"
time_unit = "ms"
axes = "y,x,-z"
[metadata]
declination_deg = 2.5
[acc]
columns = ["ax", "ay", "az"]
unit = "g"
[gyro]
columns = ["gx", "gy", "gz"]
unit = "deg/s"
[mag]
file = "mag.txt"
delimiter = "tab"
header = false
time = 0
time_unit = "s"
columns = [1, 2, 3]
unit = "nT"
[pressure]
column = "p"
unit = "hPa"
"#;

    fn files(main: &str, mag: &str) -> InMemory {
        InMemory {
            main: ("walk.csv".to_owned(), main.to_owned()),
            others: [(PathBuf::from("mag.txt"), mag.to_owned())]
                .into_iter()
                .collect(),
        }
    }

    const MAG: &str = "# t\tx\ty\tz\n1.0\t20000\t0\t40000\n2.0\t20000\t0\t40000\n";

    #[test]
    fn columns_units_axes_and_files_are_mapped() {
        let main = "time_ms,ax,ay,az,gx,gy,gz,p\n\
                    1000,0,0,1,,,,\n\
                    1005,,,,90,0,0,\n\
                    1010,0.1,0,1,,,,1013.25\n\
                    1015,,,,0,0,0,\n\
                    1020,0,0,1,,,,\n";
        let mapping = Mapping::parse(MAPPING, "map.toml").unwrap();
        let out = import(&files(main, MAG), &mapping, "map.toml", None, BadRows::Skip).unwrap();
        let rows = &out.rows;
        // Acc at 0, 10, 20 ms; the gyro spans 5..15 ms: only the middle row.
        assert_eq!(rows.len(), 1, "{:?}", out.report);
        assert_eq!(out.report.merge.outside_span, 2);
        let r = &rows[0];
        assert_eq!(r.t_ns, 10_000_000);
        // FRD = (y, x, -z) of the device: acc (0.1 g, 0, 1 g).
        assert!((r.acc_mps2[1] - 0.980_665).abs() < 1e-9);
        assert!((r.acc_mps2[2] + 9.806_65).abs() < 1e-9);
        // Half-way between 90 °/s and 0 on device x → FRD y.
        assert!((r.gyro_radps[1] - 45f64.to_radians()).abs() < 1e-9);
        // The magnetometer's own file, time unit and units (nT).
        assert_eq!(out.report.samples.mag, 2);
        assert!((r.mag_ut[1] - 20.0).abs() < 1e-9 && (r.mag_ut[2] + 40.0).abs() < 1e-9);
        assert_eq!(r.pressure_pa, Some(101_325.0));
        assert_eq!(out.metadata.declination_deg, Some(2.5));
    }

    #[test]
    fn metadata_a_replay_would_refuse_is_refused_naming_the_mapping() {
        for (line, says) in [
            (
                "declination_deg = inf",
                "metadata \"declination_deg\": inf is not finite",
            ),
            (
                "reference_lat_deg = 95.0",
                "metadata \"reference_lat_deg\": 95 is out of range",
            ),
            (
                "reference_lon_deg = \"east\"",
                "metadata \"reference_lon_deg\": \"east\" is not a number",
            ),
        ] {
            let text = MAPPING.replace("declination_deg = 2.5", line);
            let mapping = Mapping::parse(&text, "map.toml").unwrap();
            let main = "time_ms,ax,ay,az,gx,gy,gz,p\n1000,0,0,1,,,,\n1005,,,,90,0,0,\n\
                        1010,0.1,0,1,,,,\n1015,,,,0,0,0,\n1020,0,0,1,,,,\n";
            let e = import(&files(main, MAG), &mapping, "map.toml", None, BadRows::Skip)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("map.toml") && e.contains(says), "{line}: {e}");
        }
    }

    #[test]
    fn bad_cells_are_reported_with_line_numbers() {
        let main = "time_ms,ax,ay,az,gx,gy,gz,p\n\
                    0,0,0,1,0,0,0,\n\
                    10,0,0,NaN,0,0,0,\n\
                    20,0,0,1,0,x,0,\n\
                    20,0,0,1,0,0,0,\n\
                    15,0,0,1,0,0,0,\n\
                    30,0,0\n\
                    40,0,0,1,0,0,0,\n";
        let mag = "0\t20000\t0\t40000\n0.05\t20000\t0\t40000\n";
        let mapping = Mapping::parse(MAPPING, "map.toml").unwrap();
        let out = import(&files(main, mag), &mapping, "map.toml", None, BadRows::Skip).unwrap();
        let lines: Vec<(u64, &str)> = out
            .report
            .bad
            .kept
            .iter()
            .map(|b| (b.line, b.reason.as_str()))
            .collect();
        // Line 5 repeats 20 ms for the acc (its line 4 was good) but is the
        // gyro's first good 20 ms; line 6 goes back for both.
        let numbers: Vec<u64> = lines.iter().map(|l| l.0).collect();
        assert_eq!(numbers, vec![3, 4, 5, 6, 6, 7], "{lines:?}");
        assert!(lines[0].1.contains("acc value is not finite"), "{lines:?}");
        assert!(
            lines[1].1.contains("gyro value is not a number"),
            "{lines:?}"
        );
        assert!(
            lines[2].1.contains("acc time") && lines[2].1.contains("repeats"),
            "{lines:?}"
        );
        assert!(
            lines[3].1.contains("acc time") && lines[3].1.contains("goes back"),
            "{lines:?}"
        );
        assert!(
            lines[4].1.contains("gyro time") && lines[4].1.contains("goes back"),
            "{lines:?}"
        );
        assert!(lines[5].1.contains("truncated"), "{lines:?}");
        assert_eq!(out.report.bad.count, 6);
        assert_eq!(out.rows.len(), 3);
        let err = import(
            &files(main, mag),
            &mapping,
            "map.toml",
            None,
            BadRows::Reject,
        )
        .unwrap_err()
        .to_string();
        assert!(err.starts_with("walk.csv:3: "), "{err}");
    }

    #[test]
    fn mapping_mistakes_name_the_mapping() {
        let err = Mapping::parse("[acc]\ncolumns = [\"a\"]\n", "m.toml").unwrap_err();
        assert!(err.to_string().starts_with("m.toml: "), "{err}");
        let bad_unit = MAPPING.replace("unit = \"g\"", "unit = \"furlongs\"");
        let mapping = Mapping::parse(&bad_unit, "m.toml").unwrap();
        let err = import(&files("", MAG), &mapping, "m.toml", None, BadRows::Skip).unwrap_err();
        assert!(err.to_string().contains("furlongs"), "{err}");
        let missing = "time_ms,ax,ay,az,gx,gy,gz\n0,0,0,1,0,0,0\n";
        let renamed = MAPPING.replace("\"p\"", "\"pressure\"");
        let mapping = Mapping::parse(&renamed, "m.toml").unwrap();
        let err = import(
            &files(missing, MAG),
            &mapping,
            "m.toml",
            None,
            BadRows::Skip,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("no column named \"pressure\""), "{err}");
        let mirrored = MAPPING.replace("y,x,-z", "y,x,z");
        let mapping = Mapping::parse(&mirrored, "m.toml").unwrap();
        let err = import(
            &files(missing, MAG),
            &mapping,
            "m.toml",
            None,
            BadRows::Skip,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("not a rotation"), "{err}");
    }
}
