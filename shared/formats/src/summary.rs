//! `summary.json`: the run in numbers.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Latency percentiles of one stage, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Samples timed.
    pub count: u64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest.
    pub max_us: f64,
}

/// A stretch of time a process spent in one health state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateSpan {
    /// Start, s from the supervisor's start.
    pub t_s: f64,
    /// The state (`ok`, `late`, `stalled`, `dead`, `restarted`, ...).
    pub state: String,
}

/// One process of the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ProcessSummary {
    /// OS process id (the last one, after restarts).
    pub pid: u32,
    /// Every pid it ran as.
    pub pids: Vec<u32>,
    /// Restarts.
    pub restarts: u32,
    /// Exit status of the last instance (None: still running when the run ended, or killed).
    pub exit_code: Option<i32>,
    /// How each instance that did not finish its stream ended, in order
    /// (`panicked (status 101)`, `killed by SIGKILL`, `crashed (SIGSEGV)`).
    pub deaths: Vec<String>,
    /// Final health state.
    pub final_state: String,
    /// State changes over the run.
    pub states: Vec<StateSpan>,
    /// Seconds spent in each state.
    pub time_in_state_s: BTreeMap<String, f64>,
    /// Times the process was seen in each state (health counts).
    pub state_counts: BTreeMap<String, u64>,
    /// Times its input topic missed its deadline (paced runs).
    pub deadline_misses: u64,
    /// Largest lag behind acquisition seen, in sensor samples (heading:
    /// queueing; navigation: also the step detector's confirmation delay).
    pub max_lag_samples: u64,
    /// Input samples taken.
    pub samples_in: u64,
    /// Samples published.
    pub samples_out: u64,
    /// Samples lost or undeliverable.
    pub samples_dropped: u64,
    /// End-to-end latency of what it publishes.
    pub latency: LatencySummary,
    /// CPU time (user + system) of all its instances, s: the kernel's
    /// count, taken as each instance is reaped (the supervisor's own: its
    /// process's at the end). Absent when not measured (in-process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_s: Option<f64>,
    /// Peak resident memory of its largest instance, KiB (`VmHWM`, read
    /// once a second while it runs; the supervisor's own `ru_maxrss`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_kib: Option<u64>,
}

/// `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Format identifier.
    pub format: String,
    /// The source (`sim:stadium`, `replay:FILE`, `live`).
    pub source: String,
    /// `multi-process` or `in-process`.
    pub pipeline: String,
    /// `lossless` or `live`.
    pub delivery: String,
    /// Distance walked, m.
    pub distance_m: f64,
    /// Steps counted.
    pub steps: u64,
    /// Of those, steps on the spot (counted, no displacement: a turn on
    /// the spot, the calibration turn's).
    pub steps_on_spot: u64,
    /// Sensor time covered, s.
    pub duration_s: f64,
    /// Final east, m.
    pub end_east_m: f64,
    /// Final north, m.
    pub end_north_m: f64,
    /// Final up, m.
    pub end_up_m: f64,
    /// IMU samples read from the source.
    pub samples_in: u64,
    /// Samples lost anywhere in the pipeline.
    pub samples_dropped: u64,
    /// Input rows rejected as bad.
    pub rows_rejected: u64,
    /// The first rejected rows, with file and line.
    pub rejected_rows: Vec<String>,
    /// Bad optional fields (pressure, temperature, GNSS extras, a fix's
    /// position) of good rows, read as missing instead of rejecting the row.
    pub fields_ignored: u64,
    /// Per process.
    pub processes: BTreeMap<String, ProcessSummary>,
    /// What the aiding did with its inputs (none of them is lost silently).
    pub aiding: AidingSummary,
    /// Which step length model the steps' lengths came from.
    pub step_model: StepModelSummary,
    /// The compass calibration at the end of the run.
    pub calibration: CalibrationSummary,
    /// End-to-end latency per stage (origin acquisition stamp → the stage's publish).
    pub latency: BTreeMap<String, LatencySummary>,
    /// Wall-clock duration of the run, s.
    pub wall_time_s: f64,
}

/// Counts of the navigation's inputs it used or refused, from its last sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AidingSummary {
    /// GNSS fixes fused.
    pub gnss_accepted: u32,
    /// GNSS fixes rejected (invalid, impossible jumps, outliers).
    pub gnss_rejected: u32,
    /// Pressures rejected (invalid, spikes).
    pub baro_rejected: u32,
    /// Steps with unusable inputs.
    pub steps_invalid: u32,
}

/// How many steps took their length from which model, from the
/// navigation's last sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StepModelSummary {
    /// Steps whose length came from the inverted pendulum.
    pub pendulum: u32,
    /// Steps whose length came from the fallback model (the pendulum did
    /// not fit the unit's motion, or another model is configured).
    pub fallback: u32,
}

/// The compass calibration of heading fusion's last sample, by name.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationSummary {
    /// `uncalibrated`, `calibrating` or `calibrated`.
    pub state: String,
    /// Where the calibration comes from: `none`, `turn`, `profile`,
    /// `online` or `resumed`.
    pub source: String,
    /// Why it is not (or no longer) known: `none`, `no_data`,
    /// `turn_refused`, `diverged` or `disabled`.
    pub reason: String,
    /// RMS residual of the fit it rests on, µT (null when unknown).
    pub residual_ut: f64,
    /// Samples it rests on (step windows learnt while walking; the
    /// magnetometer samples of a turn).
    pub samples: u32,
    /// Largest azimuth 1-sigma it leaves at any heading, degrees (null when unknown).
    pub sigma_deg: f64,
}

impl CalibrationSummary {
    /// The wire report, by name.
    pub fn from_wire(r: &pns_msgs::CalibrationReport) -> Self {
        use pns_msgs::{calibration_reason, calibration_source, calibration_state};
        Self {
            state: calibration_state::name(r.state).to_owned(),
            source: calibration_source::name(r.source).to_owned(),
            reason: calibration_reason::name(r.reason).to_owned(),
            residual_ut: r.residual_ut,
            samples: r.samples,
            sigma_deg: r.sigma_rad.to_degrees(),
        }
    }
}

impl Default for CalibrationSummary {
    /// What a run that never gave a heading out says: uncalibrated, zeros.
    fn default() -> Self {
        Self::from_wire(&pns_msgs::CalibrationReport::default())
    }
}

impl Summary {
    /// The format this writer produces.
    pub const FORMAT: &'static str = "pns-summary/1";

    /// Takes the walk's totals from the navigation's last sample.
    pub fn take_last_nav(&mut self, nav: &pns_msgs::Nav) {
        self.distance_m = nav.distance_m;
        self.steps = nav.steps;
        self.steps_on_spot = u64::from(nav.steps_on_spot);
        self.end_east_m = nav.east_m;
        self.end_north_m = nav.north_m;
        self.end_up_m = nav.up_m;
        self.aiding = AidingSummary {
            gnss_accepted: nav.gnss_accepted,
            gnss_rejected: nav.gnss_rejected,
            baro_rejected: nav.baro_rejected,
            steps_invalid: nav.steps_invalid,
        };
        self.step_model = StepModelSummary {
            pendulum: nav.steps_pendulum,
            fallback: nav.steps_fallback,
        };
    }

    /// Takes the compass calibration from heading fusion's last report.
    pub fn take_calibration(&mut self, report: &pns_msgs::CalibrationReport) {
        self.calibration = CalibrationSummary::from_wire(report);
    }

    /// Writes `summary.json` into `dir`.
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let path = dir.join("summary.json");
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| std::io::Error::other(format!("{}: {e}", path.display())))?;
        crate::output::write(&path, text + "\n")
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;
    use pns_msgs::{CalibrationReport, calibration_reason, calibration_source, calibration_state};

    fn json(summary: &Summary) -> serde_json::Value {
        serde_json::to_value(summary).unwrap()
    }

    #[test]
    fn the_calibration_object_names_the_state_source_and_reason() {
        let mut summary = Summary::default();
        summary.take_calibration(&CalibrationReport {
            state: calibration_state::CALIBRATED,
            source: calibration_source::TURN,
            reason: calibration_reason::NONE,
            samples: 800,
            residual_ut: 0.5,
            sigma_rad: 1.5_f64.to_radians(),
        });
        let c = &json(&summary)["calibration"];
        assert_eq!(c["state"], "calibrated");
        assert_eq!(c["source"], "turn");
        assert_eq!(c["reason"], "none");
        assert_eq!(c["samples"], 800);
        assert_eq!(c["residual_ut"], 0.5);
        assert!(
            (c["sigma_deg"].as_f64().unwrap() - 1.5).abs() < 1e-12,
            "{c}"
        );
        assert_eq!(c.as_object().unwrap().len(), 6, "{c}");

        summary.take_calibration(&CalibrationReport {
            state: calibration_state::CALIBRATING,
            source: calibration_source::NONE,
            reason: calibration_reason::TURN_REFUSED,
            residual_ut: f64::NAN,
            ..CalibrationReport::default()
        });
        let c = &json(&summary)["calibration"];
        assert_eq!(c["state"], "calibrating");
        assert_eq!(c["reason"], "turn_refused");
        assert!(c["residual_ut"].is_null(), "NaN is null: {c}");
    }

    #[test]
    fn a_run_without_heading_output_is_uncalibrated() {
        let c = &json(&Summary::default())["calibration"];
        assert_eq!(c["state"], "uncalibrated");
        assert_eq!(c["source"], "none");
        assert_eq!(c["reason"], "none");
    }

    #[test]
    fn the_calibration_is_added_beside_every_existing_field() {
        let v = json(&Summary::default());
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        for key in [
            "format",
            "source",
            "pipeline",
            "delivery",
            "distance_m",
            "steps",
            "steps_on_spot",
            "duration_s",
            "end_east_m",
            "end_north_m",
            "end_up_m",
            "samples_in",
            "samples_dropped",
            "rows_rejected",
            "rejected_rows",
            "fields_ignored",
            "processes",
            "aiding",
            "latency",
            "wall_time_s",
            "calibration",
        ] {
            assert!(keys.contains(&key), "{key} missing from {keys:?}");
        }
    }
}
