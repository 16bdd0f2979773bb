//! Scoring a `track.csv` against ground truth: the truth formats of
//! `../shared/data` (IPIN landmarks, Tyrex motion capture, IPOL gait
//! protocol) and of `pns sim` (`truth.csv`, `truth-steps.csv`).
//!
//! Frames. A track starts at (0, 0) in east/north metres from the start
//! point, azimuths from true north. The truths have their own origins, so
//! the track is *translated* onto the truth at one instant (the alignment
//! each format states); it is never rotated: every truth here is
//! north-aligned (IPIN landmarks and Tyrex motion capture are east/north,
//! the simulator is PNS's own frame), and IPOL has no frame at all, so only
//! frame-free quantities are scored there (loop closure, distances, turn).
//!
//! Position between two steps: the track is held at a step until the last
//! second before the next one, then moved linearly, so a walker standing
//! at a landmark is where the last step put them.

mod truths;

use serde::Serialize;
use std::path::Path;
pub use truths::python_json;
use truths::{ipin, ipol, sim, tyrex};

/// One step of a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackRow {
    /// Time, s.
    pub t_s: f64,
    /// East, m.
    pub east_m: f64,
    /// North, m.
    pub north_m: f64,
    /// Azimuth of walk, degrees.
    pub azimuth_deg: f64,
    /// Its 1-sigma, degrees.
    pub sigma_azimuth_deg: f64,
    /// 1-sigma east, m.
    pub sigma_east_m: f64,
    /// 1-sigma north, m.
    pub sigma_north_m: f64,
    /// Steps so far.
    pub steps: u64,
    /// Distance so far, m.
    pub distance_m: f64,
}

/// A track in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    /// The steps.
    pub rows: Vec<TrackRow>,
}

/// Longest time a step takes: the track moves only in this last part of a
/// gap between two steps, s.
const STEP_MOVE_S: f64 = 1.0;

impl Track {
    /// Reads `track.csv` (columns by name).
    pub fn read(path: &Path) -> Result<Self, String> {
        let name = path.display().to_string();
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_path(path)
            .map_err(|e| format!("{name}: {e}"))?;
        let headers = reader
            .headers()
            .map_err(|e| format!("{name}: {e}"))?
            .clone();
        let column = |c: &str| {
            headers
                .iter()
                .position(|h| h == c)
                .ok_or_else(|| format!("{name}: no column {c:?} (is it a PNS track.csv?)"))
        };
        let cols = [
            column("t_s")?,
            column("east_m")?,
            column("north_m")?,
            column("azimuth_deg")?,
            column("sigma_azimuth_deg")?,
            column("sigma_east_m")?,
            column("sigma_north_m")?,
            column("steps")?,
            column("distance_m")?,
        ];
        let mut rows: Vec<TrackRow> = Vec::new();
        for (k, record) in reader.records().enumerate() {
            let line = k + 2;
            let record = record.map_err(|e| format!("{name}:{line}: {e}"))?;
            let mut v = [0.0; 9];
            for (slot, &c) in v.iter_mut().zip(&cols) {
                let text = record.get(c).unwrap_or_default();
                *slot = text
                    .parse::<f64>()
                    .map_err(|_| format!("{name}:{line}: {text:?} is not a number"))?;
            }
            let [
                t_s,
                east_m,
                north_m,
                azimuth_deg,
                sigma_azimuth_deg,
                sigma_east_m,
                sigma_north_m,
                steps,
                distance_m,
            ] = v;
            if rows.last().is_some_and(|r| t_s < r.t_s) {
                return Err(format!("{name}:{line}: time goes backwards"));
            }
            rows.push(TrackRow {
                t_s,
                east_m,
                north_m,
                azimuth_deg,
                sigma_azimuth_deg,
                sigma_east_m,
                sigma_north_m,
                steps: steps.max(0.0) as u64,
                distance_m,
            });
        }
        Ok(Self { rows })
    }

    /// Position (east, north) and its sigmas (east, north) at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64, f64, f64) {
        let i = self.rows.partition_point(|r| r.t_s <= t_s);
        let (Some(before), after) = (
            i.checked_sub(1).and_then(|k| self.rows.get(k)),
            self.rows.get(i),
        ) else {
            // Before the first step: at the start.
            let s = self
                .rows
                .first()
                .map_or((0.0, 0.0), |r| (r.sigma_east_m, r.sigma_north_m));
            return (0.0, 0.0, s.0, s.1);
        };
        let Some(after) = after else {
            return (
                before.east_m,
                before.north_m,
                before.sigma_east_m,
                before.sigma_north_m,
            );
        };
        let start = before.t_s.max(after.t_s - STEP_MOVE_S);
        let w = if t_s <= start || after.t_s <= start {
            0.0
        } else {
            (t_s - start) / (after.t_s - start)
        };
        let lerp = |a: f64, b: f64| a + (b - a) * w;
        (
            lerp(before.east_m, after.east_m),
            lerp(before.north_m, after.north_m),
            lerp(before.sigma_east_m, after.sigma_east_m),
            lerp(before.sigma_north_m, after.sigma_north_m),
        )
    }

    /// Distance walked and steps taken between two times.
    fn walked(&self, from_s: f64, to_s: f64) -> (f64, u64) {
        let at = |t: f64| {
            let i = self.rows.partition_point(|r| r.t_s <= t);
            i.checked_sub(1)
                .and_then(|k| self.rows.get(k))
                .map_or((0.0, 0), |r| (r.distance_m, r.steps))
        };
        let (d0, s0) = at(from_s);
        let (d1, s1) = at(to_s);
        (d1 - d0, s1.saturating_sub(s0))
    }
}

/// The quantity a recording is judged by.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MainMetric {
    /// Field name in this evaluation.
    pub name: &'static str,
    /// Its value (lower is better).
    pub value: f64,
    /// Unit.
    pub unit: &'static str,
}

/// The scores of one track against one truth.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Evaluation {
    /// `ipin`, `tyrex`, `ipol` or `sim`.
    pub truth_format: &'static str,
    /// The truth directory.
    pub truth: String,
    /// The track file.
    pub track: String,
    /// How the track was put into the truth's frame.
    pub alignment: String,
    /// Checkpoints scored for the horizontal error.
    pub checkpoints: usize,
    /// Horizontal error at the checkpoints: median, m.
    pub horizontal_p50_m: Option<f64>,
    /// 75th percentile, m (the IPIN competition's score, horizontal only).
    pub horizontal_p75_m: Option<f64>,
    /// 95th percentile, m.
    pub horizontal_p95_m: Option<f64>,
    /// Largest, m.
    pub horizontal_max_m: Option<f64>,
    /// Error at the end of the walk, m (IPOL: loop closure).
    pub end_error_m: Option<f64>,
    /// Share of checkpoints whose error is inside 2DRMS (2·√(σE²+σN²)) of the track.
    pub position_inside_two_sigma: Option<f64>,
    /// Simulator: the mean hacc of the fixes the run was given (its
    /// `input.csv`), m.
    pub gnss_mean_hacc_m: Option<f64>,
    /// Simulator: the horizontal p95 over that mean hacc (how well the
    /// track holds to what the fixes can give).
    pub horizontal_p95_over_hacc: Option<f64>,
    /// Azimuth-of-walk comparisons made.
    pub heading_checks: usize,
    /// RMS of the heading error, degrees (what the truth's heading is: see `heading_truth`).
    pub heading_rms_deg: Option<f64>,
    /// Mean heading error, degrees.
    pub heading_mean_deg: Option<f64>,
    /// 95th percentile of the absolute heading error, degrees.
    pub heading_p95_deg: Option<f64>,
    /// Share of heading errors inside 2σ of the track's azimuth sigma.
    pub heading_inside_two_sigma: Option<f64>,
    /// What the track's azimuth was compared with.
    pub heading_truth: Option<String>,
    /// Tyrex: RMS error against the walking direction (the unit's x axis
    /// is not the walking direction in a pocket or a swinging hand), degrees.
    pub walk_direction_rms_deg: Option<f64>,
    /// IPOL: error of the U-turn (180°) from the mean azimuths of the two legs, degrees.
    pub turn_error_deg: Option<f64>,
    /// Distance the track walked over the truth's span, m.
    pub distance_m: f64,
    /// Distance of the truth, m.
    pub truth_distance_m: Option<f64>,
    /// Track minus truth, m.
    pub distance_error_m: Option<f64>,
    /// The same, % of the truth.
    pub distance_error_pct: Option<f64>,
    /// Steps of the track (over the truth's span).
    pub steps: u64,
    /// Steps of the truth.
    pub truth_steps: Option<u64>,
    /// Track minus truth.
    pub step_count_error: Option<i64>,
    /// IPOL: steps of the track over the protocol's walk (to a second after
    /// its last heel strike, where the loop is closed).
    pub walk_steps: Option<u64>,
    /// IPOL: footsteps of the truth over the protocol's walk (some walkers
    /// go on moving after it: turns on the spot, shuffles).
    pub walk_footsteps: Option<u64>,
    /// IPOL: the track minus the truth over the protocol's walk.
    pub walk_step_count_error: Option<i64>,
    /// IPOL: distance the track walked over the protocol's walk (from its
    /// first heel strike to a second after its last), m.
    pub walk_distance_m: Option<f64>,
    /// IPOL: that distance against the protocol's path, % of the path.
    pub walk_distance_error_pct: Option<f64>,
    /// The recording's main metric.
    pub main_metric: Option<MainMetric>,
    /// Caveats of this evaluation.
    pub notes: Vec<String>,
}

/// Percentile (0..100) of `values`, linear between order statistics.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let pos = (p / 100.0).clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let (a, b) = (*v.get(lo)?, *v.get(hi)?);
    Some(a + (b - a) * (pos - lo as f64))
}

fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

fn rms(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        None
    } else {
        Some((values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt())
    }
}

fn share(flags: &[bool]) -> Option<f64> {
    if flags.is_empty() {
        None
    } else {
        Some(flags.iter().filter(|f| **f).count() as f64 / flags.len() as f64)
    }
}

/// Horizontal errors at checkpoints: (error, inside 2DRMS).
#[derive(Debug, Default)]
struct Horizontal {
    errors: Vec<f64>,
    inside: Vec<bool>,
}

impl Horizontal {
    fn add(&mut self, track: (f64, f64, f64, f64), truth: (f64, f64)) {
        let e = (track.0 - truth.0).hypot(track.1 - truth.1);
        self.errors.push(e);
        self.inside.push(e <= 2.0 * track.2.hypot(track.3));
    }

    fn fill(&self, ev: &mut Evaluation) {
        ev.checkpoints = self.errors.len();
        ev.horizontal_p50_m = percentile(&self.errors, 50.0);
        ev.horizontal_p75_m = percentile(&self.errors, 75.0);
        ev.horizontal_p95_m = percentile(&self.errors, 95.0);
        ev.horizontal_max_m = percentile(&self.errors, 100.0);
        ev.position_inside_two_sigma = share(&self.inside);
    }
}

/// Heading errors: (error, inside 2σ).
#[derive(Debug, Default)]
struct Heading {
    errors: Vec<f64>,
    inside: Vec<bool>,
}

impl Heading {
    fn add(&mut self, row: &TrackRow, truth_deg: f64) {
        let e = wrap_deg(row.azimuth_deg - truth_deg);
        self.errors.push(e);
        self.inside.push(e.abs() <= 2.0 * row.sigma_azimuth_deg);
    }

    fn fill(&self, ev: &mut Evaluation, what: &str) {
        ev.heading_checks = self.errors.len();
        ev.heading_rms_deg = rms(&self.errors);
        ev.heading_mean_deg = if self.errors.is_empty() {
            None
        } else {
            Some(self.errors.iter().sum::<f64>() / self.errors.len() as f64)
        };
        let abs: Vec<f64> = self.errors.iter().map(|e| e.abs()).collect();
        ev.heading_p95_deg = percentile(&abs, 95.0);
        ev.heading_inside_two_sigma = share(&self.inside);
        if !self.errors.is_empty() {
            ev.heading_truth = Some(what.to_owned());
        }
    }
}

fn distance(ev: &mut Evaluation, walked_m: f64, truth_m: Option<f64>) {
    ev.distance_m = walked_m;
    ev.truth_distance_m = truth_m;
    if let Some(t) = truth_m {
        ev.distance_error_m = Some(walked_m - t);
        ev.distance_error_pct = (t > 0.0).then(|| 100.0 * (walked_m - t) / t);
    }
}

/// Reads a CSV with a header into rows of named columns.
fn read_table(path: &Path, columns: &[&str]) -> Result<Vec<Vec<Option<f64>>>, String> {
    let name = path.display().to_string();
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .map_err(|e| format!("{name}: {e}"))?;
    let headers = reader
        .headers()
        .map_err(|e| format!("{name}: {e}"))?
        .clone();
    let index: Vec<usize> = columns
        .iter()
        .map(|c| {
            headers
                .iter()
                .position(|h| h == *c)
                .ok_or_else(|| format!("{name}: no column {c:?}"))
        })
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for (k, record) in reader.records().enumerate() {
        let record = record.map_err(|e| format!("{name}:{}: {e}", k + 2))?;
        rows.push(
            index
                .iter()
                .map(|&i| {
                    let text = record.get(i).unwrap_or_default();
                    match text {
                        "" => None,
                        "true" => Some(1.0),
                        "false" => Some(0.0),
                        t => t.parse::<f64>().ok().filter(|v| v.is_finite()),
                    }
                })
                .collect(),
        );
    }
    Ok(rows)
}

/// The truth formats, by the file that identifies them.
pub fn detect(dir: &Path) -> Option<&'static str> {
    [
        ("truth-ipin.csv", "ipin"),
        ("truth-tyrex.csv", "tyrex"),
        ("truth-ipol.json", "ipol"),
        ("truth.csv", "sim"),
    ]
    .into_iter()
    .find(|(file, _)| dir.join(file).is_file())
    .map(|(_, format)| format)
}

/// Scores `track` against the truth in `dir` (format detected from its files).
pub fn evaluate(dir: &Path, track_path: &Path) -> Result<Evaluation, String> {
    let track = Track::read(track_path)?;
    let format = detect(dir).ok_or_else(|| {
        format!(
            "{}: no truth found (truth-ipin.csv, truth-tyrex.csv, truth-ipol.json or truth.csv)",
            dir.display()
        )
    })?;
    let mut ev = Evaluation {
        truth_format: format,
        truth: dir.display().to_string(),
        track: track_path.display().to_string(),
        ..Evaluation::default()
    };
    match format {
        "ipin" => ipin(dir, &track, &mut ev)?,
        "tyrex" => tyrex(dir, &track, &mut ev)?,
        "ipol" => ipol(dir, &track, &mut ev)?,
        _ => sim(dir, &track, &mut ev)?,
    }
    if track.rows.is_empty() {
        ev.notes.push("the track has no steps".to_owned());
    }
    Ok(ev)
}

fn fmt(v: Option<f64>, digits: usize, unit: &str) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}{unit}"))
}

impl Evaluation {
    /// The human-readable report.
    pub fn to_text(&self) -> String {
        let pct =
            |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{:.0}%", 100.0 * v));
        let mut out = format!(
            "{} truth {}\ntrack {}\nalignment: {}\n",
            self.truth_format, self.truth, self.track, self.alignment
        );
        out += &format!(
            "horizontal error at {} checkpoints: p50 {}  p75 {}  p95 {}  max {}; end {}; inside 2DRMS {}\n",
            self.checkpoints,
            fmt(self.horizontal_p50_m, 2, " m"),
            fmt(self.horizontal_p75_m, 2, " m"),
            fmt(self.horizontal_p95_m, 2, " m"),
            fmt(self.horizontal_max_m, 2, " m"),
            fmt(self.end_error_m, 2, " m"),
            pct(self.position_inside_two_sigma),
        );
        if let (Some(hacc), Some(ratio)) = (self.gnss_mean_hacc_m, self.horizontal_p95_over_hacc) {
            out += &format!("the fixes' mean hacc {hacc:.2} m: p95 {ratio:.2} times it\n");
        }
        if self.heading_checks > 0 {
            out += &format!(
                "heading error at {} steps: rms {}  mean {}  p95 {}; inside 2σ {}\n  (truth: {})\n",
                self.heading_checks,
                fmt(self.heading_rms_deg, 1, "°"),
                fmt(self.heading_mean_deg, 1, "°"),
                fmt(self.heading_p95_deg, 1, "°"),
                pct(self.heading_inside_two_sigma),
                self.heading_truth.as_deref().unwrap_or("-"),
            );
        }
        if self.walk_direction_rms_deg.is_some() {
            out += &format!(
                "walking-direction error: rms {}\n",
                fmt(self.walk_direction_rms_deg, 1, "°")
            );
        }
        if self.turn_error_deg.is_some() {
            out += &format!("U-turn error: {}\n", fmt(self.turn_error_deg, 1, "°"));
        }
        out += &format!(
            "distance {:.2} m, truth {}, error {} ({}); steps {}, truth {}, error {}\n",
            self.distance_m,
            fmt(self.truth_distance_m, 2, " m"),
            fmt(self.distance_error_m, 2, " m"),
            fmt(self.distance_error_pct, 1, "%"),
            self.steps,
            self.truth_steps
                .map_or_else(|| "-".to_owned(), |s| s.to_string()),
            self.step_count_error
                .map_or_else(|| "-".to_owned(), |s| format!("{s:+}")),
        );
        if let (Some(steps), Some(truth), Some(error)) = (
            self.walk_steps,
            self.walk_footsteps,
            self.walk_step_count_error,
        ) {
            out += &format!("steps over the walk {steps}, truth {truth}, error {error:+}\n");
        }
        if let (Some(d), Some(e)) = (self.walk_distance_m, self.walk_distance_error_pct) {
            out += &format!("distance over the walk {d:.2} m, error {e:+.1}%\n");
        }
        if let Some(m) = &self.main_metric {
            out += &format!("main metric: {} = {:.2} {}\n", m.name, m.value, m.unit);
        }
        for note in &self.notes {
            out += &format!("note: {note}\n");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    fn row(t_s: f64, east_m: f64, steps: u64) -> TrackRow {
        TrackRow {
            t_s,
            east_m,
            north_m: 0.0,
            azimuth_deg: 90.0,
            sigma_azimuth_deg: 5.0,
            sigma_east_m: 1.0,
            sigma_north_m: 1.0,
            steps,
            distance_m: east_m,
        }
    }

    #[test]
    fn the_track_holds_at_a_step_then_moves_in_the_last_second() {
        let track = Track {
            rows: vec![row(1.0, 0.7, 1), row(5.0, 1.4, 2), row(5.5, 2.1, 3)],
        };
        assert_eq!(track.at(0.5).0, 0.0);
        assert_eq!(track.at(1.0).0, 0.7);
        assert_eq!(track.at(3.9).0, 0.7);
        assert!((track.at(4.5).0 - 1.05).abs() < 1e-12);
        assert!((track.at(5.25).0 - 1.75).abs() < 1e-12);
        assert_eq!(track.at(9.0).0, 2.1);
        assert_eq!(track.walked(0.0, 5.2), (1.4, 2));
    }

    #[test]
    fn python_json_loses_its_nans_but_not_its_strings() {
        let text = r#"{"a": NaN, "b": [-Infinity, 1.5], "c": "NaN \" Infinity"}"#;
        let v: serde_json::Value = serde_json::from_str(&python_json(text)).unwrap();
        assert!(v["a"].is_null() && v["b"][0].is_null());
        assert_eq!(v["b"][1], 1.5);
        assert_eq!(v["c"], "NaN \" Infinity");
    }

    #[test]
    fn ipol_counts_the_walks_steps_apart_from_what_came_after_it() {
        let dir = std::env::temp_dir().join(format!("pns-ipol-eval-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Three footsteps in the walk (it ends at 2.0 s), one shuffle at 9 s.
        let truth = r#"{"t_walk_start_s": 0.5, "t_walk_end_s": 2.0,
            "t_uturn_start_s": 1.0, "t_uturn_end_s": 1.5, "path_length_m": 2.0,
            "out_leg_m": 1.0, "heading_change_deg": 180.0, "n_footsteps": 4,
            "left_foot_events_s": [[0.5, 0.9], [1.6, 2.0]],
            "right_foot_events_s": [[1.0, 1.4], [8.6, 9.0]], "note": NaN}"#;
        std::fs::write(dir.join("truth-ipol.json"), truth).unwrap();
        let track = Track {
            rows: vec![
                row(1.0, 0.7, 1),
                row(1.5, 1.4, 2),
                row(2.1, 2.1, 3),
                row(2.9, 2.8, 4),
                row(3.5, 3.5, 5),
            ],
        };
        let mut ev = Evaluation::default();
        ipol(&dir, &track, &mut ev).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        // By 3.0 s (a second after the walk's last strike): 4 steps, 3 footsteps.
        assert_eq!((ev.walk_steps, ev.walk_footsteps), (Some(4), Some(3)));
        assert_eq!(ev.walk_step_count_error, Some(1));
        assert_eq!(ev.step_count_error, Some(1));
        assert!(
            ev.to_text()
                .contains("steps over the walk 4, truth 3, error +1")
        );
        // From before the walk's start (0.5 s: nothing walked) to 3.0 s,
        // 2.8 m of the protocol's 2 m path: +40 %.
        let walked = ev.walk_distance_m.unwrap();
        assert!((walked - 2.8).abs() < 1e-9, "{walked}");
        let error = ev.walk_distance_error_pct.unwrap();
        assert!((error - 40.0).abs() < 1e-9, "{error}");
        assert!(
            ev.to_text()
                .contains("distance over the walk 2.80 m, error +40.0%")
        );
    }

    #[test]
    fn percentiles_interpolate() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&v, 50.0), Some(2.5));
        assert_eq!(percentile(&v, 75.0), Some(3.25));
        assert_eq!(percentile(&v, 100.0), Some(4.0));
        assert_eq!(percentile(&[], 50.0), None);
        assert_eq!(wrap_deg(350.0 - 10.0), -20.0);
    }
}
