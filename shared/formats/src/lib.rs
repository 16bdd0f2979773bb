//! The files PNS writes and outside tools read (`../shared/DESIGN.md` §5):
//! `track.csv` (one row per step, fixed header), `track.geojson` and
//! `summary.json`. Writers stream: nothing grows with the length of a walk.
//! [`import`] turns logs other tools wrote into CSV v1.

pub mod import;
mod summary;
mod track;

/// Where acquisition lists the rows of a recording it rejected, one
/// `file:line: reason` per line (the summary quotes it).
pub const REJECTED_ROWS_FILE: &str = "rejected-rows.txt";

pub use summary::{LatencySummary, ProcessSummary, StateSpan, Summary};
pub use track::{TRACK_HEADER, TrackWriter};
