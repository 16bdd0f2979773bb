//! The truth formats, one scorer each: IPIN landmarks, Tyrex motion
//! capture, the IPOL gait protocol and `pns sim`'s truth files.

use super::{
    Coverage, Evaluation, Heading, Horizontal, MainMetric, Track, distance, percentile, read_table,
    rms, share, wrap_deg,
};
use std::path::Path;

/// IPIN: surveyed landmarks, east/north from landmark 1, walked on at `t_s`.
pub(super) fn ipin(dir: &Path, track: &Track, ev: &mut Evaluation) -> Result<(), String> {
    let path = dir.join("truth-ipin.csv");
    let rows = read_table(&path, &["t_s", "east_m", "north_m", "floor"])?;
    let landmarks: Vec<(f64, f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| match r.as_slice() {
            [Some(t), Some(e), Some(n), floor] => Some((*t, *e, *n, floor.unwrap_or(0.0))),
            _ => None,
        })
        .collect();
    let Some(&(t0, e0, n0, _)) = landmarks.first() else {
        return Err(format!("{}: no landmarks", path.display()));
    };
    // Same start point: the track where it is at the first landmark's time is that landmark.
    let (te, tn, _, _) = track.at(t0);
    let (de, dn) = (e0 - te, n0 - tn);
    ev.alignment = format!(
        "translated so that the track at the first landmark ({t0:.1} s) is on it (shift E {de:+.2} m, N {dn:+.2} m); not rotated (landmarks are east/north)"
    );
    let mut h = Horizontal::default();
    for &(t, e, n, _) in landmarks.iter().skip(1) {
        let (pe, pn, se, sn) = track.at(t);
        h.add((pe + de, pn + dn, se, sn), (e, n));
    }
    h.fill(ev);
    ev.end_error_m = h.errors.last().copied();
    let t1 = landmarks.last().map_or(t0, |l| l.0);
    let (walked, steps) = track.walked(t0, t1);
    let polyline: f64 = landmarks
        .windows(2)
        .map(|w| match w {
            [a, b] => (b.1 - a.1).hypot(b.2 - a.2),
            _ => 0.0,
        })
        .sum();
    distance(ev, walked, Some(polyline));
    ev.steps = steps;
    ev.coverage = Coverage::of(track, t0, t1, None);
    let first_floor = landmarks.first().map_or(0.0, |l| l.3);
    if landmarks.iter().any(|l| l.3 != first_floor) {
        ev.notes.push(
            "floors change: the horizontal error leaves out the competition's 15 m per wrong floor"
                .to_owned(),
        );
    }
    ev.notes.push(
        "truth distance is the polyline through the landmarks (a lower bound of the path walked); landmark times are manual (~0.5-1 m floor)".to_owned(),
    );
    ev.notes.push(
        "2DRMS uses the track's own sigma, which includes what it grew before the first landmark"
            .to_owned(),
    );
    ev.main_metric = ev.horizontal_p75_m.map(|v| MainMetric {
        name: "horizontal_p75_m",
        value: v,
        unit: "m",
    });
    Ok(())
}

/// One motion-capture sample: t_s, east_m, north_m, yaw_fwd_deg, walk_dir_deg.
type CaptureSample = (f64, f64, f64, Option<f64>, Option<f64>);

/// Tyrex: 60 Hz motion capture in a room, east/north/up and true north.
pub(super) fn tyrex(dir: &Path, track: &Track, ev: &mut Evaluation) -> Result<(), String> {
    let path = dir.join("truth-tyrex.csv");
    let truth = read_capture(&path)?;
    let first_step = track.rows.first().map_or(0.0, |r| r.t_s);
    // The first valid sample before the walk's first step (the start point).
    let Some(&(ta, ea, na, _, _)) = truth
        .iter()
        .rev()
        .find(|s| s.0 <= first_step)
        .or_else(|| truth.first())
    else {
        return Err(format!(
            "{}: no valid motion-capture sample",
            path.display()
        ));
    };
    let (te, tn, _, _) = track.at(ta);
    let (de, dn) = (ea - te, na - tn);
    ev.alignment = format!(
        "translated so that the track at {ta:.2} s (the last valid capture before the first step) is on the capture; not rotated (the capture is east/north, true north)"
    );
    let nearest = |t: f64| nearest(&truth, t);
    let mut h = Horizontal::default();
    let mut heading = Heading::default();
    let mut walk = Vec::new();
    for row in &track.rows {
        let Some((_, e, n, yaw, dir)) = nearest(row.t_s) else {
            continue;
        };
        h.add(
            (
                row.east_m + de,
                row.north_m + dn,
                row.sigma_east_m,
                row.sigma_north_m,
            ),
            (e, n),
        );
        if let Some(y) = yaw {
            heading.add(row, y);
        }
        if let Some(w) = dir {
            walk.push(wrap_deg(row.azimuth_deg - w));
        }
    }
    h.fill(ev);
    heading.fill(
        ev,
        "yaw_fwd_deg: azimuth of the unit's x axis (PNS takes the walking direction to be the x axis: mounting_yaw_deg, no GNSS misalignment indoors)",
    );
    ev.walk_direction_rms_deg = rms(&walk);
    if let (Some(last), Some(end)) = (track.rows.last(), truth.last()) {
        let t = last.t_s.min(end.0);
        if let Some((_, e, n, _, _)) = nearest(t).or(Some(*end)) {
            let (pe, pn, _, _) = track.at(t);
            ev.end_error_m = Some((pe + de - e).hypot(pn + dn - n));
        }
    }
    let truth_distance = captured_path_m(&truth);
    let (t0, t1) = (
        truth.first().map_or(0.0, |s| s.0),
        truth.last().map_or(0.0, |s| s.0),
    );
    let (walked, steps) = track.walked(t0, t1);
    distance(ev, walked, Some(truth_distance));
    ev.steps = steps;
    ev.coverage = Coverage::of(track, t0, t1, None);
    ev.notes.push(
        "truth distance is the captured path of the phone (hand and thigh motion lengthen it)"
            .to_owned(),
    );
    ev.main_metric = ev.heading_rms_deg.map(|v| MainMetric {
        name: "heading_rms_deg",
        value: v,
        unit: "°",
    });
    Ok(())
}

/// The valid samples of a Tyrex truth file.
fn read_capture(path: &Path) -> Result<Vec<CaptureSample>, String> {
    let rows = read_table(
        path,
        &[
            "t_s",
            "valid",
            "east_m",
            "north_m",
            "yaw_fwd_deg",
            "walk_dir_deg",
        ],
    )?;
    // (t, east, north, yaw, walk direction), valid samples only.
    Ok(rows
        .iter()
        .filter_map(|r| match r.as_slice() {
            [Some(t), Some(v), Some(e), Some(n), yaw, walk] if *v > 0.5 => {
                Some((*t, *e, *n, *yaw, *walk))
            }
            _ => None,
        })
        .collect())
}

/// The capture sample nearest a time, if within one capture interval.
fn nearest(truth: &[CaptureSample], t: f64) -> Option<CaptureSample> {
    let i = truth.partition_point(|s| s.0 < t);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|k| truth.get(k))
        .filter(|s| (s.0 - t).abs() <= 0.02)
        .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
        .copied()
}

/// Length of the captured path, m.
fn captured_path_m(truth: &[CaptureSample]) -> f64 {
    truth
        .windows(2)
        .filter_map(|w| match w {
            // Consecutive valid samples only (gaps are untracked stretches).
            [a, b] if b.0 - a.0 < 0.05 => Some((b.1 - a.1).hypot(b.2 - a.2)),
            _ => None,
        })
        .sum()
}

#[derive(Debug, serde::Deserialize)]
struct IpolTruth {
    t_walk_start_s: f64,
    t_walk_end_s: f64,
    t_uturn_start_s: f64,
    t_uturn_end_s: f64,
    path_length_m: f64,
    out_leg_m: f64,
    heading_change_deg: f64,
    n_footsteps: u64,
    /// Hand-checked footsteps, `[lift, strike]` s: the walk starts with the
    /// first lift and ends with the last strike.
    left_foot_events_s: Vec<[f64; 2]>,
    right_foot_events_s: Vec<[f64; 2]>,
}

/// JSON as Python writes it: bare `NaN`, `Infinity` and `-Infinity` (not
/// JSON) become `null`; strings are left alone.
pub fn python_json(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            rest = rest.get(c.len_utf8()..).unwrap_or_default();
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        let token = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t));
        if let Some(t) = token {
            out.push_str("null");
            rest = rest.get(t.len()..).unwrap_or_default();
        } else {
            out.push(c);
            rest = rest.get(c.len_utf8()..).unwrap_or_default();
        }
    }
    out
}

/// Circular mean of azimuths, degrees.
fn circular_mean_deg(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0u32);
    for v in values {
        s += v.to_radians().sin();
        c += v.to_radians().cos();
        n += 1;
    }
    (n > 0).then(|| s.atan2(c).to_degrees())
}

/// IPOL: walk 10 m, U-turn, walk back; hand-checked footsteps.
pub(super) fn ipol(dir: &Path, track: &Track, ev: &mut Evaluation) -> Result<(), String> {
    let path = dir.join("truth-ipol.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let truth: IpolTruth = serde_json::from_str(&python_json(&text))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    ev.alignment = "none: the walkway has no surveyed frame; scored are loop closure (back at the start), the out-leg length, distance, steps and the U-turn angle".to_owned();
    let (sx, sy, _, _) = track.at(truth.t_walk_start_s);
    let (ux, uy, use_, usn) = track.at(0.5 * (truth.t_uturn_start_s + truth.t_uturn_end_s));
    let (ex, ey, ese, esn) = track.at(truth.t_walk_end_s + 1.0);
    let closure = (ex - sx).hypot(ey - sy);
    ev.end_error_m = Some(closure);
    // Checkpoints: the U-turn (out_leg_m from the start, any direction) and the end.
    let out_error = ((ux - sx).hypot(uy - sy) - truth.out_leg_m).abs();
    ev.checkpoints = 2;
    let errors = [out_error, closure];
    ev.horizontal_p50_m = percentile(&errors, 50.0);
    ev.horizontal_p75_m = percentile(&errors, 75.0);
    ev.horizontal_p95_m = percentile(&errors, 95.0);
    ev.horizontal_max_m = percentile(&errors, 100.0);
    ev.position_inside_two_sigma = share(&[
        out_error <= 2.0 * use_.hypot(usn),
        closure <= 2.0 * ese.hypot(esn),
    ]);
    let leg = |a: f64, b: f64| {
        circular_mean_deg(
            track
                .rows
                .iter()
                .filter(|r| r.t_s > a && r.t_s < b)
                .map(|r| r.azimuth_deg),
        )
    };
    let out = leg(truth.t_walk_start_s, truth.t_uturn_start_s);
    let back = leg(truth.t_uturn_end_s, truth.t_walk_end_s + 1.0);
    if let (Some(o), Some(b)) = (out, back) {
        ev.turn_error_deg = Some(wrap_deg(b - o - truth.heading_change_deg).abs());
    }
    // Every step of the recording counts: a phantom step while standing is an error too.
    let last = track.rows.last();
    let (walked, steps) = last.map_or((0.0, 0), |r| (r.distance_m, r.steps));
    distance(ev, walked, Some(truth.path_length_m));
    ev.steps = steps;
    ev.truth_steps = Some(truth.n_footsteps);
    ev.step_count_error = Some(steps as i64 - truth.n_footsteps as i64);
    let walk_end_s = truth.t_walk_end_s + 1.0;
    let walk_steps = track
        .rows
        .iter()
        .take_while(|r| r.t_s <= walk_end_s)
        .map(|r| r.steps)
        .max()
        .unwrap_or(0);
    let walk_footsteps = truth
        .left_foot_events_s
        .iter()
        .chain(&truth.right_foot_events_s)
        .filter(|[_, strike]| *strike <= walk_end_s)
        .count() as u64;
    let mut strikes: Vec<f64> = truth
        .left_foot_events_s
        .iter()
        .chain(&truth.right_foot_events_s)
        .map(|[_, strike]| *strike)
        .filter(|t| (truth.t_walk_start_s..=truth.t_walk_end_s).contains(t))
        .collect();
    strikes.sort_by(f64::total_cmp);
    ev.coverage = Coverage::of(
        track,
        truth.t_walk_start_s,
        truth.t_walk_end_s,
        Some(&strikes),
    );
    ev.walk_steps = Some(walk_steps);
    ev.walk_footsteps = Some(walk_footsteps);
    ev.walk_step_count_error = Some(walk_steps as i64 - walk_footsteps as i64);
    // The walked distance over the protocol's walk: what the steps before
    // its first heel strike (a shuffle, a phantom step while standing) and
    // after it ended moved is not the path's. A step is given out at its
    // acceleration peak, which may come a little before the hand-marked
    // contact: the walk's own start from a quarter second before it.
    let distance_by = |t_s: f64| {
        track
            .rows
            .iter()
            .take_while(|r| r.t_s <= t_s)
            .map(|r| r.distance_m)
            .fold(0.0, f64::max)
    };
    let walk_distance = distance_by(walk_end_s) - distance_by(truth.t_walk_start_s - 0.25);
    ev.walk_distance_m = Some(walk_distance);
    ev.walk_distance_error_pct = (truth.path_length_m > 0.0)
        .then(|| 100.0 * (walk_distance - truth.path_length_m) / truth.path_length_m);
    ev.notes.push(
        "U-turn checkpoint: error of the distance from the start (the direction is unknown)"
            .to_owned(),
    );
    // The main metric is the loop closure: the walk ends where it began,
    // so it is the position error at a point whose truth is exact. The
    // distance is scored too, but on its own it only compares two
    // uncalibrated step lengths (a person's stride is not in the defaults).
    ev.main_metric = ev.end_error_m.map(|v| MainMetric {
        name: "loop_closure_m",
        value: v,
        unit: "m",
    });
    Ok(())
}

/// The simulator's truth at `t`: east and north linearly between two
/// samples, the heading of the one before.
fn sim_truth_at(truth: &[(f64, f64, f64, f64)], t: f64) -> Option<(f64, f64, f64)> {
    let i = truth.partition_point(|s| s.0 <= t);
    match (i.checked_sub(1).and_then(|k| truth.get(k)), truth.get(i)) {
        (Some(a), Some(b)) if b.0 > a.0 => {
            let w = (t - a.0) / (b.0 - a.0);
            Some((a.1 + (b.1 - a.1) * w, a.2 + (b.2 - a.2) * w, a.3))
        }
        (Some(a), _) => Some((a.1, a.2, a.3)),
        (None, Some(b)) => Some((b.1, b.2, b.3)),
        (None, None) => None,
    }
}

/// The mean hacc of the fixes in the run's `input.csv` (when there is
/// one, and it has fixes), and the p95 over it.
fn fixes_hacc(input: &Path, ev: &mut Evaluation) -> Result<(), String> {
    if !input.is_file() {
        return Ok(());
    }
    let hacc: Vec<f64> = read_table(input, &["gnss_hacc"])?
        .into_iter()
        .filter_map(|r| r.first().copied().flatten())
        .collect();
    if !hacc.is_empty() {
        let mean = hacc.iter().sum::<f64>() / hacc.len() as f64;
        ev.gnss_mean_hacc_m = Some(mean);
        ev.horizontal_p95_over_hacc = ev.horizontal_p95_m.map(|p| p / mean);
    }
    Ok(())
}

/// `pns sim`: truth.csv at the truth rate, truth-steps.csv per step.
pub(super) fn sim(dir: &Path, track: &Track, ev: &mut Evaluation) -> Result<(), String> {
    let rows = read_table(
        &dir.join("truth.csv"),
        &["t_s", "east_m", "north_m", "heading_deg"],
    )?;
    let truth: Vec<(f64, f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| match r.as_slice() {
            [Some(t), Some(e), Some(n), Some(h)] => Some((*t, *e, *n, *h)),
            _ => None,
        })
        .collect();
    ev.alignment = "none: the simulator's frame is PNS's (start point, true north)".to_owned();
    let at = |t: f64| sim_truth_at(&truth, t);
    let steps_path = dir.join("truth-steps.csv");
    let true_steps = if steps_path.is_file() {
        read_table(&steps_path, &["t_s", "length_m", "in_place"])?
    } else {
        Vec::new()
    };
    let in_place_near = |t: f64| {
        true_steps.iter().any(|s| match s.as_slice() {
            [Some(ts), _, Some(p)] => (ts - t).abs() < 0.3 && *p > 0.5,
            _ => false,
        })
    };
    let mut h = Horizontal::default();
    let mut heading = Heading::default();
    for row in &track.rows {
        let Some((e, n, hd)) = at(row.t_s) else {
            continue;
        };
        h.add(
            (row.east_m, row.north_m, row.sigma_east_m, row.sigma_north_m),
            (e, n),
        );
        // Walking only: the truth moves, and the step is not one on the spot.
        let moving = match (at(row.t_s - 0.5), at(row.t_s + 0.5)) {
            (Some(a), Some(b)) => (b.0 - a.0).hypot(b.1 - a.1) > 0.3,
            _ => false,
        };
        if moving && !in_place_near(row.t_s) {
            heading.add(row, hd);
        }
    }
    h.fill(ev);
    heading.fill(ev, "heading_deg of truth.csv while walking");
    if let (Some(last), Some(end)) = (track.rows.last(), truth.last()) {
        ev.end_error_m = Some((last.east_m - end.1).hypot(last.north_m - end.2));
    }
    fixes_hacc(&dir.join("input.csv"), ev)?;
    let truth_length: f64 = true_steps
        .iter()
        .filter_map(|s| match s.as_slice() {
            [_, Some(l), _] => Some(*l),
            _ => None,
        })
        .sum();
    let last = track.rows.last();
    distance(
        ev,
        last.map_or(0.0, |r| r.distance_m),
        (!true_steps.is_empty()).then_some(truth_length),
    );
    ev.steps = last.map_or(0, |r| r.steps);
    if !true_steps.is_empty() {
        ev.truth_steps = Some(true_steps.len() as u64);
        ev.step_count_error = Some(ev.steps as i64 - true_steps.len() as i64);
    }
    // The walk is from the truth's first step to its last (standing before
    // and after is no walk to cover); without steps, the whole truth.
    let mut step_times: Vec<f64> = true_steps
        .iter()
        .filter_map(|s| s.first().copied().flatten())
        .collect();
    step_times.sort_by(f64::total_cmp);
    let (from, to) = match (step_times.first(), step_times.last()) {
        (Some(a), Some(b)) => (*a, *b),
        _ => (
            truth.first().map_or(0.0, |s| s.0),
            truth.last().map_or(0.0, |s| s.0),
        ),
    };
    ev.coverage = Coverage::of(
        track,
        from,
        to,
        (!step_times.is_empty()).then_some(step_times.as_slice()),
    );
    ev.main_metric = ev.horizontal_p75_m.map(|v| MainMetric {
        name: "horizontal_p75_m",
        value: v,
        unit: "m",
    });
    Ok(())
}
