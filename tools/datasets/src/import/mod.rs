//! Importers: logs other tools wrote, turned into CSV v1 (`../shared/DESIGN.md`
//! §5) so that `pns replay` can run them.
//!
//! - [`ipin`]: IPIN-competition logfiles (`ACCE;…`, `GYRO;…`, `MAGN;…`,
//!   `PRES;…`, `GNSS;…` lines, the GetSensorData app's format);
//! - [`mapped_csv`]: any CSV (one file, or one per sensor) with a small
//!   TOML mapping of columns, axes and units.
//!
//! Both read every sensor as its own stream in the device's axes, then
//! [`merge`] puts them on the accelerometer's timeline the way CSV v1 wants
//! it: gyroscope and magnetometer linearly interpolated at each
//! accelerometer time, pressure and GNSS only on the first row at or after
//! their own time, axes turned into FRD by one [`AxisMap`].
//!
//! Bad input never panics and is never silently lost: a line that cannot
//! be used (truncated, not a number, NaN, a timestamp that does not
//! increase within its stream) is skipped, counted and listed with its
//! line number in the [`ImportReport`], or, with [`BadRows::Reject`],
//! refuses the file at the first one.

mod axes;
pub mod ipin;
pub mod mapped_csv;
pub mod merge;

pub use axes::{AxisMap, AxisMapError};
pub use pns_acquisition_core::csv_v1::BadRows;

use pns_acquisition_core::{Metadata, RawSample};

/// One unusable input line: where it is and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {reason}")]
pub struct BadLine {
    /// The file.
    pub file: String,
    /// 1-based line number.
    pub line: u64,
    /// What is wrong.
    pub reason: String,
}

/// Bad lines kept for the report; the count covers all of them.
pub const MAX_KEPT_BAD_LINES: usize = 100;

/// Why an import failed as a whole.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The mapping (flags or TOML file) is unusable.
    #[error("{origin}: {reason}")]
    Mapping {
        /// The file or flag.
        origin: String,
        /// Why.
        reason: String,
    },
    /// A stream the output needs has no usable sample.
    #[error("{file}: no usable {stream} samples")]
    MissingStream {
        /// The file.
        file: String,
        /// accelerometer, gyroscope or magnetometer.
        stream: &'static str,
    },
    /// The streams do not overlap in time: no row can be interpolated.
    #[error(
        "{file}: the accelerometer, gyroscope and magnetometer do not overlap in time (no row can be interpolated)"
    )]
    NoOverlap {
        /// The file.
        file: String,
    },
    /// A bad line under [`BadRows::Reject`].
    #[error("{0} (bad rows are rejected)")]
    Rejected(BadLine),
}

/// Bad lines found while reading, with a cap on the ones kept.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BadLines {
    /// Every bad line counted.
    pub count: u64,
    /// The first [`MAX_KEPT_BAD_LINES`] of them.
    pub kept: Vec<BadLine>,
}

impl BadLines {
    /// Counts `bad`, or returns it as the error under `Reject`.
    pub fn push(&mut self, bad: BadLine, policy: BadRows) -> Result<(), ImportError> {
        if policy == BadRows::Reject {
            return Err(ImportError::Rejected(bad));
        }
        self.count += 1;
        if self.kept.len() < MAX_KEPT_BAD_LINES {
            self.kept.push(bad);
        }
        Ok(())
    }
}

/// What an import read, dropped and wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImportReport {
    /// Samples read per stream: accelerometer, gyroscope, magnetometer, pressure, GNSS.
    pub samples: StreamCounts,
    /// Lines of other record types (Wi-Fi, light, orientation, ...), not used.
    pub ignored_lines: u64,
    /// GNSS records repeating the previous fix (same receiver time), not new samples.
    pub repeated_fixes: u64,
    /// Unusable lines, skipped.
    pub bad: BadLines,
    /// What the merge did.
    pub merge: merge::MergeCounts,
}

/// Samples per stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamCounts {
    /// Accelerometer.
    pub acc: u64,
    /// Gyroscope.
    pub gyro: u64,
    /// Magnetometer.
    pub mag: u64,
    /// Barometer.
    pub pressure: u64,
    /// GNSS fixes.
    pub gnss: u64,
}

/// An imported recording: CSV v1 rows and their metadata.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Imported {
    /// Rows on the accelerometer's timeline, FRD, SI.
    pub rows: Vec<RawSample>,
    /// The `# key: value` lines.
    pub metadata: Metadata,
    /// What happened.
    pub report: ImportReport,
}

impl Imported {
    /// Writes the rows as CSV v1.
    pub fn write_csv_v1<W: std::io::Write>(&self, out: W) -> std::io::Result<W> {
        let mut writer = pns_acquisition_core::csv_v1::Writer::new(out, &self.metadata)?;
        for row in &self.rows {
            writer.write(row)?;
        }
        writer.finish()
    }
}

/// Adds a `# key: value` entry, keeping the typed fields in step.
pub(crate) fn set_metadata(metadata: &mut Metadata, key: &str, value: String) {
    let number = value.parse::<f64>().ok().filter(|v| v.is_finite());
    match key {
        "declination_deg" => metadata.declination_deg = number,
        "reference_lat_deg" => metadata.reference_lat_deg = number,
        "reference_lon_deg" => metadata.reference_lon_deg = number,
        "reference_alt_m" => metadata.reference_alt_m = number,
        _ => {}
    }
    if let Some(entry) = metadata.entries.iter_mut().find(|(k, _)| k == key) {
        entry.1 = value;
    } else {
        metadata.entries.push((key.to_owned(), value));
    }
}

/// Seconds (as read, on the output's time base) to nanoseconds; None for
/// negative or non-finite times.
pub(crate) fn seconds_to_ns(t_s: f64) -> Option<u64> {
    if t_s.is_finite() && (0.0..1.8e10).contains(&t_s) {
        Some((t_s * 1e9).round() as u64)
    } else {
        None
    }
}
