//! `pns eval nav`: the whole pipeline (acquisition, heading, navigation,
//! in process) on the simulator's scenarios over many seeds, each its own
//! unit, walker and GNSS receiver, scored against the truth at its
//! checkpoints. Per scenario and calibration turn: the median and the
//! worst seed of the horizontal p95 (in metres, and over the mean hacc of
//! the fixes the walk was given), the share of checkpoints inside 2DRMS,
//! the end error and the distance error (% of the walk).
//!
//! Each seed is simulated into a scratch directory (`input.csv` and its
//! truth, as `pns sim` writes them), run as `pns run --in-process` runs it,
//! scored as `pns eval --truth DIR --track track.csv` scores it, and the
//! directory removed.

use crate::CliError;
use crate::eval::{Cell, Grid, GridArgs, of_seed, parallel_map};
use crate::heading_stats::{OfSeed, extreme, median};
use pns_acquisition::SourceSpec;
use pns_config::PnsConfig;

/// How one seed's walk came out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavScore {
    /// The seed.
    pub seed: u64,
    /// Horizontal p95 at the checkpoints, m.
    pub p95_m: f64,
    /// That over the mean hacc of the walk's fixes (NaN without fixes).
    pub p95_over_hacc: f64,
    /// Share of checkpoints inside 2DRMS.
    pub inside: f64,
    /// End error, % of the truth's distance.
    pub end_error_pct: f64,
    /// Walked distance minus the truth's, % of the truth's.
    pub distance_error_pct: f64,
}

/// One cell across seeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavSummary {
    /// Seeds summarised.
    pub seeds: usize,
    /// Median and largest horizontal p95, m.
    pub p95_median_m: f64,
    /// The largest.
    pub p95_worst: Option<OfSeed>,
    /// Median and largest p95 over the mean hacc.
    pub p95_over_hacc_median: f64,
    /// The largest.
    pub p95_over_hacc_worst: Option<OfSeed>,
    /// Median and smallest share inside 2DRMS.
    pub inside_median: f64,
    /// The smallest.
    pub inside_min: Option<OfSeed>,
    /// Median and largest end error, %.
    pub end_error_median_pct: f64,
    /// The largest.
    pub end_error_worst: Option<OfSeed>,
    /// Median and largest |distance error|, %.
    pub distance_error_median_pct: f64,
    /// The largest.
    pub distance_error_worst: Option<OfSeed>,
}

/// The statistics of one cell's seeds.
pub fn summarize(scores: &[NavScore]) -> NavSummary {
    let med = |f: fn(&NavScore) -> f64| median(scores.iter().map(f));
    let worst =
        |f: fn(&NavScore) -> f64, largest| extreme(scores.iter().map(|s| (s.seed, f(s))), largest);
    NavSummary {
        seeds: scores.len(),
        p95_median_m: med(|s| s.p95_m),
        p95_worst: worst(|s| s.p95_m, true),
        p95_over_hacc_median: med(|s| s.p95_over_hacc),
        p95_over_hacc_worst: worst(|s| s.p95_over_hacc, true),
        inside_median: med(|s| s.inside),
        inside_min: worst(|s| s.inside, false),
        end_error_median_pct: med(|s| s.end_error_pct),
        end_error_worst: worst(|s| s.end_error_pct, true),
        distance_error_median_pct: med(|s| s.distance_error_pct.abs()),
        distance_error_worst: worst(|s| s.distance_error_pct.abs(), true),
    }
}

/// Simulates, runs and scores one seed of `cell`.
pub fn score_seed(cell: Cell, seed: u64, config: &PnsConfig) -> Result<NavScore, String> {
    let mut config = config.clone();
    config.sim.route.calibration_turn = cell.turn;
    let dir = std::env::temp_dir().join(format!(
        "pns-eval-nav-{}-{}-{}-{seed}",
        std::process::id(),
        cell.scenario,
        if cell.turn { "turn" } else { "noturn" }
    ));
    let scored = (|| {
        crate::write_sim(cell.scenario, &config.sim, seed, None, &dir).map_err(|e| e.0)?;
        let source = SourceSpec::Sim {
            scenario: cell.scenario,
            seed,
        };
        crate::inprocess::run(&config, &source, None, &dir).map_err(|e| e.to_string())?;
        pns_datasets::truth_eval::evaluate(&dir, &dir.join("track.csv"))
    })();
    let _ = std::fs::remove_dir_all(&dir);
    let ev = scored.map_err(|e| format!("{} seed {seed}: {e}", cell.scenario))?;
    let nan = f64::NAN;
    let truth_m = ev.truth_distance_m.filter(|d| *d > 0.0);
    Ok(NavScore {
        seed,
        p95_m: ev.horizontal_p95_m.unwrap_or(nan),
        p95_over_hacc: ev.horizontal_p95_over_hacc.unwrap_or(nan),
        inside: ev.position_inside_two_sigma.unwrap_or(nan),
        end_error_pct: match (ev.end_error_m, truth_m) {
            (Some(e), Some(d)) => 100.0 * e / d,
            _ => nan,
        },
        distance_error_pct: ev.distance_error_pct.unwrap_or(nan),
    })
}

/// Runs `pns eval nav`.
pub fn run(args: &GridArgs) -> Result<i32, CliError> {
    let Grid {
        config,
        cells,
        seeds,
        workers,
    } = args.grid()?;
    let jobs: Vec<(Cell, u64)> = cells
        .iter()
        .flat_map(|c| seeds.clone().map(move |seed| (*c, seed)))
        .collect();
    let outcomes = parallel_map(&jobs, workers, |&(cell, seed)| {
        score_seed(cell, seed, &config)
    });
    let mut by_cell: Vec<Vec<NavScore>> = vec![Vec::new(); cells.len()];
    for ((cell, _), outcome) in jobs.iter().zip(outcomes) {
        let score = outcome.map_err(CliError)?;
        if let Some(slot) = cells
            .iter()
            .position(|c| c == cell)
            .and_then(|i| by_cell.get_mut(i))
        {
            slot.push(score);
        }
    }
    if !args.json {
        println!(
            "navigation against the truth at its checkpoints, {} seed(s) from {}",
            seeds.end - seeds.start,
            seeds.start
        );
        println!("{}", table_header());
    }
    for (cell, scores) in cells.iter().zip(&by_cell) {
        let summary = summarize(scores);
        if args.json {
            println!("{}", json_line(cell, &seeds, &summary));
        } else {
            println!("{}", table_row(cell, &summary));
        }
    }
    Ok(0)
}

fn table_header() -> String {
    format!(
        "{:<22} {:>22} {:>22} {:>22} {:>22} {:>22}\n{:<22} {:>7} {:>14} {:>7} {:>14} {:>7} {:>14} {:>7} {:>14} {:>7} {:>14}",
        "",
        "p95 m",
        "p95 / mean hacc",
        "inside 2DRMS",
        "end error %",
        "|distance error| %",
        "scenario",
        "median",
        "worst (seed)",
        "median",
        "worst (seed)",
        "median",
        "min (seed)",
        "median",
        "worst (seed)",
        "median",
        "worst (seed)",
    )
}

/// A median, or a dash when no seed has one (no fixes indoors).
fn med(x: f64, scale: f64, decimals: usize) -> String {
    if x.is_finite() {
        format!("{:.*}", decimals, x * scale)
    } else {
        "-".to_owned()
    }
}

fn table_row(cell: &Cell, s: &NavSummary) -> String {
    format!(
        "{:<22} {:>7} {:>14} {:>7} {:>14} {:>7} {:>14} {:>7} {:>14} {:>7} {:>14}",
        format!(
            "{}, {} turn",
            cell.scenario,
            if cell.turn { "with" } else { "no" }
        ),
        med(s.p95_median_m, 1.0, 1),
        of_seed(s.p95_worst, 1.0, 1),
        med(s.p95_over_hacc_median, 1.0, 2),
        of_seed(s.p95_over_hacc_worst, 1.0, 2),
        med(s.inside_median, 100.0, 0),
        of_seed(s.inside_min, 100.0, 0),
        med(s.end_error_median_pct, 1.0, 2),
        of_seed(s.end_error_worst, 1.0, 2),
        med(s.distance_error_median_pct, 1.0, 2),
        of_seed(s.distance_error_worst, 1.0, 2),
    )
}

fn json_line(cell: &Cell, seeds: &std::ops::Range<u64>, s: &NavSummary) -> serde_json::Value {
    let value = |x: Option<OfSeed>| x.map(|x| x.value);
    let seed = |x: Option<OfSeed>| x.map(|x| x.seed);
    let finite = |x: f64| x.is_finite().then_some(x);
    serde_json::json!({
        "scenario": cell.scenario.to_string(),
        "calibration_turn": cell.turn,
        "seeds": s.seeds,
        "first_seed": seeds.start,
        "horizontal_p95_median_m": finite(s.p95_median_m),
        "horizontal_p95_worst_m": value(s.p95_worst),
        "horizontal_p95_worst_seed": seed(s.p95_worst),
        "p95_over_hacc_median": finite(s.p95_over_hacc_median),
        "p95_over_hacc_worst": value(s.p95_over_hacc_worst),
        "p95_over_hacc_worst_seed": seed(s.p95_over_hacc_worst),
        "inside_two_drms_median": finite(s.inside_median),
        "inside_two_drms_min": value(s.inside_min),
        "inside_two_drms_min_seed": seed(s.inside_min),
        "end_error_median_pct": finite(s.end_error_median_pct),
        "end_error_worst_pct": value(s.end_error_worst),
        "end_error_worst_seed": seed(s.end_error_worst),
        "distance_error_median_pct": finite(s.distance_error_median_pct),
        "distance_error_worst_pct": value(s.distance_error_worst),
        "distance_error_worst_seed": seed(s.distance_error_worst),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn score(seed: u64, p95: f64, inside: f64, distance: f64) -> NavScore {
        NavScore {
            seed,
            p95_m: p95,
            p95_over_hacc: p95 / 4.0,
            inside,
            end_error_pct: 0.1 * p95,
            distance_error_pct: distance,
        }
    }

    #[test]
    fn the_summary_names_the_worst_seed_and_the_least_honest() {
        let s = summarize(&[
            score(1, 4.0, 0.99, -2.0),
            score(2, 9.0, 0.80, 1.0),
            score(3, 5.0, 0.95, -7.0),
        ]);
        assert_eq!(s.seeds, 3);
        assert_eq!(s.p95_median_m, 5.0);
        assert_eq!(
            s.p95_worst,
            Some(OfSeed {
                value: 9.0,
                seed: 2
            })
        );
        assert_eq!(s.p95_over_hacc_median, 1.25);
        assert_eq!(
            s.inside_min,
            Some(OfSeed {
                value: 0.80,
                seed: 2
            })
        );
        // The distance error counts by its size, whichever its sign.
        assert_eq!(s.distance_error_median_pct, 2.0);
        assert_eq!(
            s.distance_error_worst,
            Some(OfSeed {
                value: 7.0,
                seed: 3
            })
        );
    }

    #[test]
    fn indoors_without_fixes_the_ratio_is_undefined_not_zero() {
        let mut indoor = score(1, 6.0, 0.9, 1.0);
        indoor.p95_over_hacc = f64::NAN;
        let s = summarize(&[indoor]);
        assert!(s.p95_over_hacc_median.is_nan());
        assert!(s.p95_over_hacc_worst.is_none());
        assert_eq!(med(s.p95_over_hacc_median, 1.0, 2), "-");
    }
}
