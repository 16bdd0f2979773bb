//! The optional plot inputs navigation writes next to the track when asked
//! (`pns run --plot`): `heading.csv` at 10 Hz, `gnss.csv` per fix and
//! `covariance.csv` per step (the E/N covariance `track.csv` does not
//! carry, for the sigma ellipses). Both pipelines write them the same way,
//! from the samples navigation takes.

use pns_formats::{CovarianceWriter, GnssWriter, HeadingWriter};
use pns_msgs::{Gnss, Heading, Nav};
use pns_navigation_core::geodesy::Reference;
use std::path::Path;

/// Sensor-time period of the `heading.csv` rows, ns.
pub const HEADING_PERIOD_NS: u64 = 100_000_000;

/// Writes `heading.csv` and `gnss.csv`; the first I/O error is kept for
/// the end (nothing on the data path fails on it).
pub struct ExtrasWriter {
    heading: HeadingWriter,
    gnss: GnssWriter,
    covariance: CovarianceWriter,
    error: Option<std::io::Error>,
}

impl ExtrasWriter {
    /// Creates both files in `dir`.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        Ok(Self {
            heading: HeadingWriter::create(dir, HEADING_PERIOD_NS)?,
            gnss: GnssWriter::create(dir)?,
            covariance: CovarianceWriter::create(dir)?,
            error: None,
        })
    }

    /// One heading sample.
    pub fn on_heading(&mut self, h: &Heading) {
        if let Err(e) = self.heading.write(h) {
            self.error.get_or_insert(e);
        }
    }

    /// One GNSS fix, placed in the navigation frame of `reference`.
    pub fn on_gnss(&mut self, g: &Gnss, reference: Option<Reference>) {
        let en = reference.map(|r| r.to_east_north(g.lat_deg, g.lon_deg));
        if let Err(e) = self.gnss.write(g, en) {
            self.error.get_or_insert(e);
        }
    }

    /// One navigation solution (a step).
    pub fn on_nav(&mut self, n: &Nav) {
        if let Err(e) = self.covariance.write(n) {
            self.error.get_or_insert(e);
        }
    }

    /// Flushes; the first error, if any.
    pub fn finish(self) -> std::io::Result<()> {
        let flushed = self
            .heading
            .finish()
            .and(self.gnss.finish())
            .and(self.covariance.finish());
        match self.error {
            Some(e) => Err(e),
            None => flushed,
        }
    }
}
