//! The files PNS writes and outside tools read (`../shared/DESIGN.md` §5):
//! `track.csv` (one row per step, fixed header), `track.geojson` and
//! `summary.json`; the optional `heading.csv`, `gnss.csv` and `covariance.csv` for plots;
//! and the `.pnsrec` recording format. Writers stream: nothing grows with
//! the length of a walk; every file is created through [`output`], with
//! the configured modes. Importers of other tools' logs live outside the
//! runtime, in the `pns-datasets` tools crate.

mod extras;
pub mod output;
pub mod pnsrec;
mod resume;
mod summary;
mod track;

/// Where acquisition lists the rows of a recording it rejected, one
/// `file:line: reason` per line (the summary quotes it).
pub const REJECTED_ROWS_FILE: &str = "rejected-rows.txt";

pub use extras::{
    COVARIANCE_FILE, COVARIANCE_HEADER, CovarianceWriter, GNSS_FILE, GNSS_HEADER, GnssWriter,
    HEADING_FILE, HEADING_HEADER, HeadingWriter,
};
pub use resume::{HeadingResume, NavResume, Resume, heading_from_wire, heading_to_wire};
pub use summary::{
    AidingSummary, CalibrationSummary, LatencySummary, ProcessSummary, StateSpan, StepModelSummary,
    Summary,
};
pub use track::{TRACK_HEADER, TrackWriter};
