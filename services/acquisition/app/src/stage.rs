//! The transport-free acquisition stage: source rows in, wire samples out.

use crate::convert;
use crate::live::{LiveError, LivePull, LiveSource};
use crate::recording::{RecordingError, RecordingSource};
use crate::source::{InputFile, InputFileError, SourceSpec, check_input_file};
use pns_acquisition_core::csv_v1::{self, CsvError};
use pns_acquisition_core::geomag::{CalendarDate, earth_field};
use pns_acquisition_core::{Metadata, RawSample};
use pns_config::PnsConfig;
use pns_msgs::{Baro, Gnss, Header, Imu, Session, imu_status, source_kind};
use pns_sim::{SimError, Simulator};
use std::fs::File;
use std::io::BufReader;
use std::time::Duration;

/// Why acquisition cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum AcquisitionError {
    /// The recording cannot be opened.
    #[error("{path}: {source}")]
    Open {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The recording's path names no file of the right kind (a
    /// directory, a device, a FIFO where a file is needed).
    #[error(transparent)]
    Input(#[from] InputFileError),
    /// The recording is unusable (header, a rejected row, I/O).
    #[error(transparent)]
    Csv(#[from] CsvError),
    /// The simulator refused its settings.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// A `.pnsrec` recording is unusable (layout, truncation, corruption).
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// A live sensor cannot be set up or read.
    #[error("live source: {0}")]
    Live(#[from] LiveError),
}

/// What [`AcquisitionStage::pull`] brought.
// Boxing the row would allocate per sample; the enum lives on the stack.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pull {
    /// The next row.
    Row(SourceRow),
    /// No sample within the wait (live sensors only).
    Idle,
    /// The source ended (or the duration is over).
    End,
}

/// What a source yields: raw readings to convert, or wire samples as
/// recorded (status bits included).
#[allow(clippy::large_enum_variant)]
enum Next {
    Raw(RawSample, Extra),
    Wire(Imu, Option<Baro>, Option<Gnss>),
    Idle,
    End,
}

/// Beyond a raw sample: what a live sensor adds.
#[derive(Debug, Clone, Copy, Default)]
struct Extra {
    saturated: bool,
    satellites: u32,
}

/// One row as wire samples; headers carry sensor time only (the runtime
/// stamps origin and publish times).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceRow {
    /// Sensor time, ns.
    pub t_ns: u64,
    /// The IMU sample.
    pub imu: Imu,
    /// A barometer sample that arrived with it.
    pub baro: Option<Baro>,
    /// A GNSS fix that arrived with it.
    pub gnss: Option<Gnss>,
}

enum Source {
    Sim(Box<Simulator>),
    Csv(Box<csv_v1::Reader<BufReader<File>>>),
    Recording(Box<RecordingSource>),
    Live(Box<LiveSource>),
}

/// Metadata of a recording, from its session sample.
fn recording_metadata(session: Option<&Session>) -> Metadata {
    let finite = |v: f64| Some(v).filter(|v| v.is_finite());
    let Some(s) = session else {
        return Metadata::default();
    };
    let mut entries = vec![("source".to_owned(), "pns-record".to_owned())];
    for (key, value) in [
        ("rate_hz", s.imu_rate_hz),
        ("declination_deg", s.declination_deg),
        ("reference_lat_deg", s.reference_lat_deg),
        ("reference_lon_deg", s.reference_lon_deg),
        ("reference_alt_m", s.reference_alt_m),
    ] {
        if value.is_finite() {
            entries.push((key.to_owned(), value.to_string()));
        }
    }
    Metadata {
        declination_deg: finite(s.declination_deg),
        reference_lat_deg: finite(s.reference_lat_deg),
        reference_lon_deg: finite(s.reference_lon_deg),
        reference_alt_m: finite(s.reference_alt_m),
        entries,
    }
}

/// A source just opened, with what describes it.
struct Opened {
    source: Source,
    metadata: Metadata,
    kind: u32,
    nominal_rate_hz: f64,
}

impl Opened {
    fn sim(
        scenario: pns_sim::Scenario,
        seed: u64,
        config: &PnsConfig,
    ) -> Result<Self, AcquisitionError> {
        let sim = Simulator::new(scenario, &config.sim, seed)?;
        Ok(Self {
            metadata: sim.metadata(),
            nominal_rate_hz: 1e9 / sim.sample_period_ns() as f64,
            source: Source::Sim(Box::new(sim)),
            kind: source_kind::SIMULATOR,
        })
    }

    fn replay(path: &std::path::Path, config: &PnsConfig) -> Result<Self, AcquisitionError> {
        let shown = path.display().to_string();
        if check_input_file(path, "a CSV v1 file", true)? == InputFile::Fifo {
            // Opening it blocks until a writer comes: say why nothing happens.
            tracing::info!(
                "{shown}: a FIFO: reading CSV v1 as a stream, waiting for its writer; the run ends when the writer closes it"
            );
        }
        let file = File::open(path).map_err(|source| AcquisitionError::Open {
            path: shown.clone(),
            source,
        })?;
        let reader =
            csv_v1::Reader::new(BufReader::new(file), &shown, config.acquisition.bad_rows)?;
        let metadata = reader.metadata().clone();
        let rate = reader.nominal_rate_hz().unwrap_or(f64::NAN);
        Ok(Self {
            source: Source::Csv(Box::new(reader)),
            metadata,
            kind: source_kind::RECORDING,
            nominal_rate_hz: rate,
        })
    }

    fn recording(path: &std::path::Path) -> Result<Self, AcquisitionError> {
        // Each input topic reads the file with a cursor of its own: a file, not a stream.
        check_input_file(path, "a .pnsrec file", false)?;
        let recording = RecordingSource::open(path)?;
        let session = recording.session();
        Ok(Self {
            nominal_rate_hz: session.map_or(f64::NAN, |s| s.imu_rate_hz),
            metadata: recording_metadata(session.as_ref()),
            source: Source::Recording(Box::new(recording)),
            kind: source_kind::RECORDING,
        })
    }

    fn live(config: &PnsConfig) -> Result<Self, AcquisitionError> {
        let live = LiveSource::open(&config.live)?;
        let l = &config.live;
        Ok(Self {
            nominal_rate_hz: live.nominal_rate_hz(),
            metadata: Metadata {
                declination_deg: l.declination_deg,
                reference_lat_deg: l.reference_lat_deg,
                reference_lon_deg: l.reference_lon_deg,
                reference_alt_m: l.reference_alt_m,
                entries: Vec::new(),
            },
            source: Source::Live(Box::new(live)),
            kind: source_kind::LIVE,
        })
    }
}

/// Reads a source and turns its rows into wire samples.
pub struct AcquisitionStage {
    source: Source,
    describe: String,
    metadata: Metadata,
    kind: u32,
    nominal_rate_hz: f64,
    gap_periods: f64,
    wmm_date: String,
    duration_ns: Option<u64>,
    first_t_ns: Option<u64>,
    last_t_ns: Option<u64>,
    mean_dt_ns: f64,
    samples: u64,
    finished: bool,
    /// The first intervals between rows, ns, for the measured rate.
    first_dts_ns: [u64; RATE_INTERVALS],
    /// Why the source's rate is unsupported, once known (logged once).
    rate_warning: Option<String>,
    rate_checked: bool,
}

/// Intervals whose median is the measured sample rate of a source
/// without a nominal one.
const RATE_INTERVALS: usize = 16;

impl AcquisitionStage {
    /// Opens the source; with `duration_s`, stops after that much sensor time.
    pub fn open(
        spec: &SourceSpec,
        config: &PnsConfig,
        duration_s: Option<f64>,
    ) -> Result<Self, AcquisitionError> {
        let Opened {
            source,
            metadata,
            kind,
            nominal_rate_hz,
        } = match spec {
            SourceSpec::Sim { scenario, seed } => Opened::sim(*scenario, *seed, config)?,
            SourceSpec::Replay { path } => Opened::replay(path, config)?,
            SourceSpec::Recording { path } => Opened::recording(path)?,
            SourceSpec::Live => Opened::live(config)?,
        };
        Ok(Self {
            source,
            describe: spec.describe(),
            metadata,
            kind,
            nominal_rate_hz,
            gap_periods: config.acquisition.gap_periods,
            wmm_date: config.acquisition.wmm_date.clone(),
            duration_ns: duration_s.map(|d| (d.max(0.0) * 1e9) as u64),
            first_t_ns: None,
            last_t_ns: None,
            mean_dt_ns: if nominal_rate_hz.is_finite() {
                1e9 / nominal_rate_hz
            } else {
                0.0
            },
            samples: 0,
            finished: false,
            first_dts_ns: [0; RATE_INTERVALS],
            rate_warning: None,
            rate_checked: false,
        }
        .with_nominal_rate_checked())
    }

    /// A nominal rate (`# rate_hz`, a recording's session, a live
    /// sensor's setting) is checked at once; otherwise the rate is
    /// measured over the first rows.
    fn with_nominal_rate_checked(mut self) -> Self {
        if self.nominal_rate_hz.is_finite() {
            self.check_rate(self.nominal_rate_hz, "nominal");
        }
        self
    }

    fn check_rate(&mut self, rate_hz: f64, how: &str) {
        self.rate_checked = true;
        if let Some(problem) = pns_acquisition_core::checks::rate_problem(rate_hz) {
            let source = self.describe.trim_start_matches("replay:");
            let warning = format!("{source}: sample rate {rate_hz:.3} Hz ({how}) {problem}");
            tracing::warn!("{warning}");
            self.rate_warning = Some(warning);
        }
    }

    /// Records the interval before the `index`-th row (from 1); with
    /// enough of them, checks their median rate.
    fn measure_rate(&mut self, index: u64, dt_ns: u64) {
        if self.rate_checked {
            return;
        }
        let Some(slot) = index
            .checked_sub(1)
            .and_then(|i| usize::try_from(i).ok())
            .and_then(|i| self.first_dts_ns.get_mut(i))
        else {
            return;
        };
        *slot = dt_ns;
        if index == RATE_INTERVALS as u64 {
            let mut dts = self.first_dts_ns;
            dts.sort_unstable();
            let median = dts.get(RATE_INTERVALS / 2).copied().unwrap_or(0);
            let rate = if median > 0 {
                1e9 / median as f64
            } else {
                f64::NAN
            };
            self.check_rate(rate, "measured over the first rows");
        }
    }

    /// Why the source's sample rate is outside the supported range (logged
    /// as a warning when found).
    pub fn rate_warning(&self) -> Option<&str> {
        self.rate_warning.as_deref()
    }

    /// The source, as in `summary.json`.
    pub fn describe(&self) -> &str {
        &self.describe
    }

    /// The source's metadata.
    pub fn metadata(&self) -> &Metadata {
        &self.metadata
    }

    /// The `session` sample describing the source (NaN where unknown).
    /// Where the reference point is known, the World Magnetic Model gives
    /// the expected field and, when the source has none, the declination.
    pub fn session(&self) -> Session {
        // A recording replays the session it recorded (its expected field
        // came from the recording build's World Magnetic Model).
        if let Source::Recording(r) = &self.source
            && let Some(recorded) = r.session()
        {
            return Session {
                source: self.kind,
                ..recorded
            };
        }
        let m = &self.metadata;
        let nan = f64::NAN;
        let earth = match (m.reference_lat_deg, m.reference_lon_deg) {
            (Some(lat), Some(lon)) => {
                let date = m
                    .entries
                    .iter()
                    .find(|(k, _)| k == "date")
                    .and_then(|(_, v)| CalendarDate::parse(v))
                    .or_else(|| CalendarDate::parse(&self.wmm_date));
                date.and_then(|d| earth_field(lat, lon, m.reference_alt_m.unwrap_or(0.0), d))
            }
            _ => None,
        };
        Session {
            header: Header::default(),
            declination_deg: m
                .declination_deg
                .or(earth.map(|e| e.declination_deg))
                .unwrap_or(nan),
            reference_lat_deg: m.reference_lat_deg.unwrap_or(nan),
            reference_lon_deg: m.reference_lon_deg.unwrap_or(nan),
            reference_alt_m: m.reference_alt_m.unwrap_or(nan),
            imu_rate_hz: self.nominal_rate_hz,
            expected_field_ut: earth.map_or(nan, |e| e.intensity_ut),
            expected_inclination_deg: earth.map_or(nan, |e| e.inclination_deg),
            source: self.kind,
            reserved: 0,
        }
    }

    /// IMU samples read so far.
    pub fn samples_read(&self) -> u64 {
        self.samples
    }

    /// Sensor time from the first to the last sample read, ns.
    pub fn span_ns(&self) -> u64 {
        match (self.first_t_ns, self.last_t_ns) {
            (Some(a), Some(b)) => b.saturating_sub(a),
            _ => 0,
        }
    }

    /// Time of the first sample, once read.
    pub fn first_t_ns(&self) -> Option<u64> {
        self.first_t_ns
    }

    /// True for live sensors (paced by the hardware).
    pub fn is_live(&self) -> bool {
        matches!(self.source, Source::Live(_))
    }

    /// Rows of a recording skipped as bad; for live sensors, the scans
    /// rejected (truncated, time not advancing), which stay in the stream
    /// flagged invalid.
    pub fn rows_rejected(&self) -> u64 {
        match &self.source {
            Source::Csv(r) => r.rejected_count(),
            Source::Live(l) => l.rejected(),
            Source::Sim(_) | Source::Recording(_) => 0,
        }
    }

    /// Bad optional fields of good rows of a recording, read as missing.
    pub fn fields_ignored(&self) -> u64 {
        match &self.source {
            Source::Csv(r) => r.ignored_count(),
            Source::Sim(_) | Source::Recording(_) | Source::Live(_) => 0,
        }
    }

    /// Row errors of the file as `file:line: reason`.
    fn located(&self, errors: &[pns_acquisition_core::csv_v1::RowError]) -> Vec<String> {
        let file = self.describe.trim_start_matches("replay:");
        errors
            .iter()
            .map(|e| format!("{file}:{}: {}", e.line, e.kind))
            .collect()
    }

    /// The first ignored fields, as `file:line: reason`.
    pub fn ignored_fields(&self) -> Vec<String> {
        match &self.source {
            Source::Csv(r) => self.located(r.ignored()),
            Source::Sim(_) | Source::Recording(_) | Source::Live(_) => Vec::new(),
        }
    }

    /// The first rejected rows, as `file:line: reason`.
    pub fn rejected_rows(&self) -> Vec<String> {
        match &self.source {
            Source::Csv(r) => self.located(r.rejected()),
            Source::Live(l) => l.rejected_messages().to_vec(),
            Source::Sim(_) | Source::Recording(_) => Vec::new(),
        }
    }

    /// Lists the rejected rows in `dir`/`rejected-rows.txt` (nothing when
    /// there are none); a failure is logged, not fatal.
    pub fn write_rejected_rows(&self, dir: &std::path::Path) {
        let ignored = self.ignored_fields();
        for field in ignored.iter().take(10) {
            tracing::warn!("ignored {field} (read as missing)");
        }
        if self.fields_ignored() > 10 {
            tracing::warn!(
                "{} bad optional fields ignored in all",
                self.fields_ignored()
            );
        }
        let rows = self.rejected_rows();
        if rows.is_empty() {
            return;
        }
        for row in rows.iter().take(10) {
            tracing::warn!("rejected {row}");
        }
        let path = dir.join(pns_formats::REJECTED_ROWS_FILE);
        let text = rows.join("\n") + "\n";
        if let Err(e) = pns_formats::output::write(&path, text) {
            tracing::warn!("{}: {e}", path.display());
        }
    }

    fn next_sample(&mut self, wait: Duration) -> Result<Next, AcquisitionError> {
        let plain =
            |raw: Option<RawSample>| raw.map_or(Next::End, |r| Next::Raw(r, Extra::default()));
        match &mut self.source {
            Source::Sim(sim) => Ok(plain(sim.next().map(|o| o.sample))),
            Source::Csv(reader) => Ok(plain(reader.next_sample().transpose()?)),
            Source::Recording(r) => Ok(r
                .next_row()?
                .map_or(Next::End, |(imu, baro, gnss)| Next::Wire(imu, baro, gnss))),
            Source::Live(live) => Ok(match live.pull(wait)? {
                LivePull::Sample(s) => Next::Raw(
                    s.raw,
                    Extra {
                        saturated: s.saturated,
                        satellites: s.satellites,
                    },
                ),
                LivePull::End => Next::End,
                LivePull::Idle => Next::Idle,
            }),
        }
    }

    /// Skips the rows up to `t_ns` (what a predecessor already published,
    /// on a restart); returns the first row after it.
    pub fn skip_through(&mut self, t_ns: u64) -> Result<Option<SourceRow>, AcquisitionError> {
        while let Some(row) = self.next_row()? {
            if row.t_ns > t_ns {
                return Ok(Some(row));
            }
        }
        Ok(None)
    }

    /// The next row, or None at the end of the source (or of the duration).
    /// A live source is waited for as long as it takes.
    pub fn next_row(&mut self) -> Result<Option<SourceRow>, AcquisitionError> {
        loop {
            match self.pull(Duration::from_millis(100))? {
                Pull::Row(row) => return Ok(Some(row)),
                Pull::End => return Ok(None),
                Pull::Idle => {}
            }
        }
    }

    /// The next row, waiting at most `wait` for a live sensor.
    pub fn pull(&mut self, wait: Duration) -> Result<Pull, AcquisitionError> {
        if self.finished {
            return Ok(Pull::End);
        }
        let next = match self.next_sample(wait)? {
            Next::Idle => return Ok(Pull::Idle),
            Next::End => {
                self.finished = true;
                return Ok(Pull::End);
            }
            next => next,
        };
        let t_ns = match &next {
            Next::Raw(raw, _) => raw.t_ns,
            Next::Wire(imu, ..) => imu.header.sensor_time_ns,
            Next::Idle | Next::End => return Ok(Pull::Idle),
        };
        let first = *self.first_t_ns.get_or_insert(t_ns);
        if let Some(limit) = self.duration_ns
            && t_ns.saturating_sub(first) > limit
        {
            self.finished = true;
            return Ok(Pull::End);
        }
        let gap = match self.last_t_ns {
            Some(last) => {
                self.measure_rate(self.samples, t_ns.saturating_sub(last));
                let dt = t_ns.saturating_sub(last) as f64;
                let gap = self.mean_dt_ns > 0.0 && dt > self.gap_periods * self.mean_dt_ns;
                if !gap {
                    // Follow a drifting rate (recordings without a nominal one).
                    self.mean_dt_ns = if self.mean_dt_ns > 0.0 {
                        0.99 * self.mean_dt_ns + 0.01 * dt
                    } else {
                        dt
                    };
                }
                gap
            }
            None => false,
        };
        self.last_t_ns = Some(t_ns);
        self.samples += 1;
        Ok(Pull::Row(match next {
            Next::Raw(raw, extra) => {
                let mut imu = convert::imu(&raw, gap);
                if extra.saturated {
                    imu.status |= imu_status::SATURATED;
                }
                SourceRow {
                    t_ns,
                    imu,
                    baro: raw
                        .pressure_pa
                        .map(|p| convert::baro(raw.t_ns, p, raw.temperature_c)),
                    gnss: raw.gnss.as_ref().map(|f| Gnss {
                        satellites: extra.satellites,
                        ..convert::gnss(raw.t_ns, f)
                    }),
                }
            }
            // Recorded samples carry their status bits (a gap included) already.
            Next::Wire(imu, baro, gnss) => SourceRow {
                t_ns,
                imu,
                baro,
                gnss,
            },
            Next::Idle | Next::End => return Ok(Pull::Idle),
        }))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]
    use super::*;

    /// A CSV v1 file of `n` rows every `dt_ms`, with extra `comments`.
    fn csv_file(name: &str, comments: &str, n: u64, dt_ms: u64) -> std::path::PathBuf {
        let path =
            std::env::temp_dir().join(format!("pns-stage-{}-{name}.csv", std::process::id()));
        let mut text = format!("{}\n{comments}", csv_v1::HEADER);
        for k in 0..n {
            let t = k * dt_ms;
            text += &format!(
                "{}.{:03},0,0,-9.8,0,0,0,20,0,40,,,,,,,,,\n",
                t / 1000,
                t % 1000
            );
        }
        std::fs::write(&path, text).unwrap();
        path
    }

    fn drain(path: &std::path::Path) -> AcquisitionStage {
        let spec = SourceSpec::Replay {
            path: path.to_owned(),
        };
        let mut stage = AcquisitionStage::open(&spec, &PnsConfig::default(), None).unwrap();
        while stage.next_row().unwrap().is_some() {}
        std::fs::remove_file(path).unwrap();
        stage
    }

    #[test]
    fn a_1_hz_file_is_warned_about_naming_the_file_and_its_rate() {
        let path = csv_file("1hz", "", 40, 1000);
        let stage = drain(&path);
        let warning = stage.rate_warning().unwrap();
        assert!(
            warning.starts_with(&format!(
                "{}: sample rate 1.000 Hz (measured over the first rows) is below the supported 20..10000 Hz",
                path.display()
            )),
            "{warning}"
        );
    }

    #[test]
    fn a_nominal_rate_out_of_range_is_warned_about_at_open() {
        let path = csv_file("nominal", "# rate_hz: 2\n", 3, 10);
        let spec = SourceSpec::Replay { path: path.clone() };
        let stage = AcquisitionStage::open(&spec, &PnsConfig::default(), None).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(
            stage
                .rate_warning()
                .is_some_and(|w| w.contains("sample rate 2.000 Hz (nominal) is below")),
            "{:?}",
            stage.rate_warning()
        );
    }

    #[test]
    fn a_100_hz_file_has_no_rate_warning() {
        let stage = drain(&csv_file("100hz", "", 40, 10));
        assert_eq!(stage.rate_warning(), None);
    }
}
