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
//!
//! Coverage. Every score above is of the track where it has rows, so a
//! track that stops early (a run that broke off, a one-row track) would
//! score as well as or better than the whole one: its error has had less
//! time to grow. Each evaluation therefore says how much of the truth the
//! track covers ([`Coverage`]) and fails — `failed`, and `pns eval` exits
//! 1 — when the track's steps span less than [`MIN_TIME_COVERAGE`] of the
//! truth's walk, or (where the truth has steps) fewer than
//! [`MIN_STEPS_COVERED`] of the truth's steps have a track step within a
//! second. A good track covers nearly all of both (the first and last
//! step are at most a step away from the truth's); step-detector misses
//! and extra steps hardly move either, as a neighbouring step covers a
//! missed one.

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

/// Least share of the truth's walk that the track's steps (each widened
/// by [`STEP_MOVE_S`]) must span for its scores to count. 90 %: a whole
/// track misses at most a step at either end (real recordings: 97-100 %),
/// while a track cut anywhere past its first tenth is refused.
pub const MIN_TIME_COVERAGE: f64 = 0.9;

/// Least share of the truth's steps that must have a track step within
/// [`STEP_MOVE_S`] (truths with steps: the simulator's, IPOL's). Detector
/// misses leave neighbours that cover the missed step; a gap in the track
/// (rows lost in the middle, which the time span alone cannot see) does not.
pub const MIN_STEPS_COVERED: f64 = 0.9;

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

    /// Whether a row lies within `window_s` of `t_s`.
    fn has_row_near(&self, t_s: f64, window_s: f64) -> bool {
        let i = self.rows.partition_point(|r| r.t_s < t_s - window_s);
        self.rows.get(i).is_some_and(|r| r.t_s <= t_s + window_s)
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

/// How much of the truth a track covers.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Coverage {
    /// Start of the truth's walk the coverage is judged over, s (its first
    /// step, the protocol's start, the first landmark or capture sample).
    pub truth_from_s: f64,
    /// Its end, s.
    pub truth_to_s: f64,
    /// First step of the track, s (None: no rows).
    pub track_from_s: Option<f64>,
    /// Last step of the track, s.
    pub track_to_s: Option<f64>,
    /// Share of the truth's walk spanned by the track's steps, each
    /// widened by a second (0..1).
    pub time_span: f64,
    /// Steps of the truth over its walk (None: the truth has no steps).
    pub truth_steps: Option<u64>,
    /// Share of them with a track step within a second (0..1).
    pub steps_covered: Option<f64>,
    /// Steps the track counted over the truth's walk, over the truth's.
    pub steps_counted: Option<f64>,
}

impl Coverage {
    /// The coverage of `track` over the truth's walk `from_s..to_s` with
    /// the truth's step times `steps` (None: the truth has none).
    fn of(track: &Track, from_s: f64, to_s: f64, steps: Option<&[f64]>) -> Self {
        let first = track.rows.first().map(|r| r.t_s);
        let last = track.rows.last().map(|r| r.t_s);
        let time_span = match (first, last) {
            (Some(a), Some(b)) if to_s > from_s => {
                let covered = (b + STEP_MOVE_S).min(to_s) - (a - STEP_MOVE_S).max(from_s);
                (covered.max(0.0) / (to_s - from_s)).min(1.0)
            }
            // A truth of one instant: covered when a step is near it.
            (Some(_), Some(_)) => f64::from(u8::from(track.has_row_near(from_s, STEP_MOVE_S))),
            _ => 0.0,
        };
        let mut coverage = Self {
            truth_from_s: from_s,
            truth_to_s: to_s,
            track_from_s: first,
            track_to_s: last,
            time_span,
            ..Self::default()
        };
        if let Some(steps) = steps {
            let n = steps.len();
            coverage.truth_steps = Some(n as u64);
            if n > 0 {
                let near = steps
                    .iter()
                    .filter(|&&t| track.has_row_near(t, STEP_MOVE_S))
                    .count();
                coverage.steps_covered = Some(near as f64 / n as f64);
                let (_, counted) = track.walked(from_s - STEP_MOVE_S, to_s + STEP_MOVE_S);
                coverage.steps_counted = Some(counted as f64 / n as f64);
            }
        }
        coverage
    }

    /// Why the track covers too little of the truth to be scored (empty: it covers enough).
    pub fn failures(&self) -> Vec<String> {
        let mut out = Vec::new();
        let span = format!("{:.1}-{:.1} s", self.truth_from_s, self.truth_to_s);
        if !(self.time_span >= MIN_TIME_COVERAGE) {
            let track = match (self.track_from_s, self.track_to_s) {
                (Some(a), Some(b)) => format!("its steps run {a:.1}-{b:.1} s"),
                _ => "it has no steps".to_owned(),
            };
            out.push(format!(
                "the track covers {:.0}% of the truth's walk ({span}; {track}), at least {:.0}% is needed",
                100.0 * self.time_span,
                100.0 * MIN_TIME_COVERAGE
            ));
        }
        if let (Some(covered), Some(n)) = (self.steps_covered, self.truth_steps)
            && !(covered >= MIN_STEPS_COVERED)
        {
            out.push(format!(
                "only {:.0}% of the truth's {n} steps ({span}) have a track step within {STEP_MOVE_S:.0} s, at least {:.0}% is needed",
                100.0 * covered,
                100.0 * MIN_STEPS_COVERED
            ));
        }
        out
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
    /// How much of the truth the track covers.
    pub coverage: Coverage,
    /// The track covers too little of the truth for its scores to count
    /// (a truncated or broken run): `pns eval` exits 1.
    pub failed: bool,
    /// Why it failed (empty when it did not).
    pub failures: Vec<String>,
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
    ev.failures = ev.coverage.failures();
    ev.failed = !ev.failures.is_empty();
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
        let c = &self.coverage;
        out += &format!(
            "coverage of the truth's walk {:.1}-{:.1} s: time {:.0}%",
            c.truth_from_s,
            c.truth_to_s,
            100.0 * c.time_span
        );
        if let (Some(covered), Some(counted), Some(n)) =
            (c.steps_covered, c.steps_counted, c.truth_steps)
        {
            out += &format!(
                ", steps {:.0}% of {n} covered ({:.0}% counted)",
                100.0 * covered,
                100.0 * counted
            );
        }
        out += "\n";
        for note in &self.notes {
            out += &format!("note: {note}\n");
        }
        for failure in &self.failures {
            out += &format!("FAILED: {failure}\n");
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

    /// A simulator truth in a fresh directory: standing 10 s, then 100
    /// steps east, 0.7 m each, every 0.5 s, then standing until 70 s.
    fn sim_truth(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("pns-cover-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut truth = String::from("t_s,east_m,north_m,heading_deg\n");
        for k in 0..=700 {
            let t = k as f64 * 0.1;
            let east = (((t - 10.0) / 0.5).floor() + 1.0).clamp(0.0, 100.0) * 0.7;
            truth += &format!("{t:.1},{east:.3},0,90\n");
        }
        std::fs::write(dir.join("truth.csv"), truth).unwrap();
        let mut steps = String::from("t_s,length_m,in_place\n");
        for i in 0..100 {
            steps += &format!("{:.1},0.7,false\n", 10.0 + 0.5 * i as f64);
        }
        std::fs::write(dir.join("truth-steps.csv"), steps).unwrap();
        dir
    }

    /// A track.csv of the truth's steps `keep`, each 0.2 m long (a drift
    /// that grows with the walk, as dead reckoning's does).
    fn write_track(dir: &Path, keep: impl Iterator<Item = u64>) -> std::path::PathBuf {
        let mut text = String::from(
            "t_s,east_m,north_m,azimuth_deg,sigma_azimuth_deg,sigma_east_m,sigma_north_m,steps,distance_m\n",
        );
        for i in keep {
            let n = i + 1;
            let east = 0.72 * n as f64;
            text += &format!(
                "{:.2},{east:.3},{:.3},90,5,1,1,{n},{east:.3}\n",
                10.0 + 0.5 * i as f64,
                0.02 * n as f64
            );
        }
        let path = dir.join("track.csv");
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn a_whole_track_covers_the_truth_and_passes() {
        let dir = sim_truth("whole");
        let ev = evaluate(&dir, &write_track(&dir, 0..100)).unwrap();
        assert!(!ev.failed, "{:?}", ev.failures);
        assert!(ev.failures.is_empty());
        assert_eq!(ev.coverage.time_span, 1.0);
        assert_eq!(ev.coverage.steps_covered, Some(1.0));
        assert_eq!(ev.coverage.steps_counted, Some(1.0));
        assert_eq!(ev.coverage.truth_steps, Some(100));
        assert_eq!(
            (ev.coverage.truth_from_s, ev.coverage.truth_to_s),
            (10.0, 59.5)
        );
        // A step missed here and there is still covered by its neighbours.
        let ev = evaluate(&dir, &write_track(&dir, (0..100).filter(|i| i % 10 != 3))).unwrap();
        assert!(!ev.failed, "{:?}", ev.failures);
        assert_eq!(ev.coverage.steps_covered, Some(1.0));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_truncated_track_fails_however_well_it_scores() {
        let dir = sim_truth("cut");
        let whole = evaluate(&dir, &write_track(&dir, 0..100)).unwrap();
        let cut = evaluate(&dir, &write_track(&dir, 0..16)).unwrap();
        // What the coverage is for: the broken track scores better.
        assert!(cut.horizontal_p75_m.unwrap() < whole.horizontal_p75_m.unwrap());
        assert!(cut.failed);
        assert_eq!(cut.failures.len(), 2, "{:?}", cut.failures);
        assert!(
            cut.failures[0].starts_with(
                "the track covers 17% of the truth's walk (10.0-59.5 s; its steps run 10.0-17.5 s), at least 90% is needed"
            ),
            "{:?}",
            cut.failures
        );
        assert!(
            cut.failures[1].starts_with("only 18% of the truth's 100 steps"),
            "{:?}",
            cut.failures
        );
        assert!(cut.to_text().contains("FAILED: the track covers 17%"));
        let json = serde_json::to_value(&cut).unwrap();
        assert_eq!(json["failed"], true);
        assert_eq!(json["coverage"]["truth_steps"], 100);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_one_row_track_and_an_empty_one_fail() {
        let dir = sim_truth("one");
        let one = evaluate(&dir, &write_track(&dir, 50..51)).unwrap();
        assert!(one.failed, "{one:?}");
        assert!(one.coverage.time_span < 0.05, "{:?}", one.coverage);
        let none = evaluate(&dir, &write_track(&dir, 0..0)).unwrap();
        assert!(none.failed);
        assert!(
            none.failures[0].contains("it has no steps"),
            "{:?}",
            none.failures
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_track_with_its_middle_lost_fails_on_the_steps() {
        let dir = sim_truth("gap");
        // The first and last steps are there: the span is whole, the walk is not.
        let ev = evaluate(
            &dir,
            &write_track(&dir, (0..100).filter(|i| !(20..60).contains(i))),
        )
        .unwrap();
        assert_eq!(ev.coverage.time_span, 1.0);
        assert!(ev.failed);
        assert_eq!(ev.failures.len(), 1, "{:?}", ev.failures);
        assert!(
            ev.failures[0].starts_with("only 64% of the truth's 100 steps"),
            "{:?}",
            ev.failures
        );
        std::fs::remove_dir_all(&dir).unwrap();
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
