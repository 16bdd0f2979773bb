//! `pns eval`: scoring PNS against ground truth.
//!
//! - `pns eval --truth DIR --track track.csv [--json]` scores a track
//!   against the truth in DIR (the formats of `../shared/data` and of
//!   `pns sim`; see [`pns_datasets::truth_eval`]); a track that covers too
//!   little of the truth (a truncated run) fails: exit 1, the reasons on
//!   stderr and in the JSON (`failed`, `failures`, `coverage`).
//! - `pns eval heading` runs the simulator scenarios through every way of
//!   making the azimuth — compass only, gyro only and each fused bias
//!   method — side by side, over many seeds (each its own unit and
//!   walker), with and without a calibration turn, and prints per
//!   scenario, turn and method the median and the worst seed of the
//!   heading RMS, the RMS once settled, the share inside 2σ and the
//!   end-point error.
//! - `pns eval nav` runs the whole pipeline on the simulator over many
//!   seeds and scores its track against the truth (`crate::nav_eval`).

use crate::CliError;
use crate::heading_eval::{Method, SETTLED_TURNING_DEG, SETTLED_WALKING_S, evaluate_methods};
use crate::heading_stats::{OfSeed, SeedScore, Summary, summarize};
use clap::{Args, Subcommand, ValueEnum};
use pns_config::LoadedConfig;
use pns_heading_core::HeadingSettings;
use pns_sim::{Scenario, SimSettings};
use std::path::{Path, PathBuf};

/// `pns eval`.
#[derive(Debug, Clone, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct EvalArgs {
    /// A simulator evaluation instead of a track.
    #[command(subcommand)]
    pub command: Option<EvalCommand>,
    /// Directory with the ground truth (truth-ipin.csv, truth-tyrex.csv,
    /// truth-ipol.json, or pns sim's truth.csv and truth-steps.csv).
    #[arg(long, value_name = "DIR", requires = "track")]
    pub truth: Option<PathBuf>,
    /// The track.csv to score.
    #[arg(long, value_name = "FILE", requires = "truth")]
    pub track: Option<PathBuf>,
    /// JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The evaluations.
#[derive(Debug, Clone, Subcommand)]
pub enum EvalCommand {
    /// Heading methods side by side on the simulator.
    Heading(GridArgs),
    /// The whole pipeline on the simulator, scored against the truth, over many seeds.
    Nav(GridArgs),
}

/// `pns eval heading` and `pns eval nav`: which walks of the simulator.
#[derive(Debug, Clone, Args)]
pub struct GridArgs {
    /// stadium, urban, indoor, commute or all.
    #[arg(long, default_value = "all")]
    pub scenario: String,
    /// First seed; `--seeds N` runs N seeds from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seeds per scenario and turn (each its own unit, walker and receiver;
    /// the table shows their median and the worst).
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// With or without the calibration turn at the start, or both (sets
    /// `[sim.route] calibration_turn`; commute is always without).
    #[arg(long, value_enum, default_value_t = TurnArg::Both)]
    pub turn: TurnArg,
    /// Walks evaluated at once (default: the available parallelism; the
    /// results do not depend on it).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Configuration file.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// User profile.
    #[arg(long, value_name = "FILE")]
    pub profile: Option<PathBuf>,
    /// JSON lines instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `--turn`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TurnArg {
    /// A calibration turn on the spot after the first standstill.
    With,
    /// Switched on and walked.
    Without,
    /// Both, one after the other.
    Both,
}

/// Runs `pns eval`.
pub fn run(args: &EvalArgs) -> Result<i32, CliError> {
    match (&args.command, &args.truth, &args.track) {
        (Some(EvalCommand::Heading(a)), _, _) => heading(a),
        (Some(EvalCommand::Nav(a)), _, _) => crate::nav_eval::run(a),
        (None, Some(truth), Some(track)) => against_truth(truth, track, args.json),
        _ => Err(CliError(
            "pns eval: give --truth DIR --track FILE, or a subcommand (pns eval heading, pns eval nav)"
                .to_owned(),
        )),
    }
}

fn against_truth(truth: &Path, track: &Path, json: bool) -> Result<i32, CliError> {
    let evaluation = pns_datasets::truth_eval::evaluate(truth, track).map_err(CliError)?;
    if json {
        let text = serde_json::to_string_pretty(&evaluation).map_err(CliError::from)?;
        println!("{text}");
    } else {
        print!("{}", evaluation.to_text());
    }
    if evaluation.failed {
        // The scores are printed, but they are not the walk's: say so where
        // a script looks (the exit status) and a person reads (stderr).
        for failure in &evaluation.failures {
            eprintln!("pns eval: FAILED: {}: {failure}", track.display());
        }
        return Ok(EXIT_EVAL_FAILED);
    }
    Ok(0)
}

/// Exit status of `pns eval --truth` when the track covers too little of
/// the truth to be scored (2 stays the usage and input errors').
pub const EXIT_EVAL_FAILED: i32 = 1;

/// What [`GridArgs`] ask for, resolved.
pub struct Grid {
    /// The configuration (and profile).
    pub config: pns_config::PnsConfig,
    /// The scenario and turn blocks.
    pub cells: Vec<Cell>,
    /// The seeds of each block.
    pub seeds: std::ops::Range<u64>,
    /// Walks at once.
    pub workers: usize,
}

impl GridArgs {
    /// Loads the configuration and lays out the blocks and seeds.
    pub fn grid(&self) -> Result<Grid, CliError> {
        let loaded =
            LoadedConfig::load_with_profile(self.config.as_deref(), self.profile.as_deref())
                .map_err(CliError::from)?;
        let scenarios: Vec<Scenario> = if self.scenario == "all" {
            Scenario::ALL.to_vec()
        } else {
            vec![self.scenario.parse().map_err(CliError::from)?]
        };
        Ok(Grid {
            config: loaded.config,
            cells: cells(&scenarios, self.turn),
            seeds: self.seed..self.seed.saturating_add(self.seeds.max(1)),
            workers: self.jobs.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
            }),
        })
    }
}

fn heading(args: &GridArgs) -> Result<i32, CliError> {
    let Grid {
        config,
        cells,
        seeds,
        workers,
    } = args.grid()?;
    let config = &config;
    let results =
        run_grid(&cells, seeds.clone(), &config.sim, &config.heading, workers).map_err(CliError)?;
    for (cell, per_method) in cells.iter().zip(&results) {
        if !args.json {
            println!("{}", cell_title(cell, &seeds));
            println!("{}", table_header());
        }
        for (method, scores) in Method::ALL.iter().zip(per_method) {
            let summary = summarize(scores);
            if args.json {
                println!("{}", json_line(cell, *method, &seeds, &summary));
            } else {
                println!("{}", table_row(*method, &summary));
            }
        }
        if !args.json {
            println!();
        }
    }
    Ok(0)
}

/// One block of the table: a scenario with or without the calibration turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cell {
    /// The scenario.
    pub scenario: Scenario,
    /// With the calibration turn.
    pub turn: bool,
}

/// The blocks `--turn` asks for, scenario by scenario (a scenario that
/// fixes its turn appears once, with its own).
pub fn cells(scenarios: &[Scenario], turn: TurnArg) -> Vec<Cell> {
    let turns: &[bool] = match turn {
        TurnArg::With => &[true],
        TurnArg::Without => &[false],
        TurnArg::Both => &[true, false],
    };
    let mut out = Vec::new();
    for &scenario in scenarios {
        match scenario.calibration_turn() {
            Some(fixed) => out.push(Cell {
                scenario,
                turn: fixed,
            }),
            None => out.extend(turns.iter().map(|&turn| Cell { scenario, turn })),
        }
    }
    out
}

/// Every cell × seed, each walk simulated once for every method, over
/// `workers` threads; per cell, per method (in [`Method::ALL`] order), the
/// scores of the seeds in order. The first error (in job order) wins.
pub fn run_grid(
    cells: &[Cell],
    seeds: std::ops::Range<u64>,
    sim: &SimSettings,
    heading: &HeadingSettings,
    workers: usize,
) -> Result<Vec<Vec<Vec<SeedScore>>>, String> {
    let jobs: Vec<(usize, u64)> = (0..cells.len())
        .flat_map(|c| seeds.clone().map(move |seed| (c, seed)))
        .collect();
    let outcomes = parallel_map(&jobs, workers, |&(c, seed)| {
        let cell = cells.get(c).ok_or("no such cell")?;
        let mut settings = sim.clone();
        settings.route.calibration_turn = cell.turn;
        evaluate_methods(cell.scenario, seed, &settings, heading, &Method::ALL)
    });
    let mut grid = vec![vec![Vec::new(); Method::ALL.len()]; cells.len()];
    for (&(c, seed), outcome) in jobs.iter().zip(outcomes) {
        let scores = outcome?;
        if let Some(per_method) = grid.get_mut(c) {
            for (slot, (score, _)) in per_method.iter_mut().zip(scores) {
                slot.push(SeedScore { seed, score });
            }
        }
    }
    Ok(grid)
}

/// `f` over `items` on up to `workers` scoped threads, results in the
/// items' order (whichever thread computed them).
pub fn parallel_map<T: Sync, R: Send>(
    items: &[T],
    workers: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let workers = workers.clamp(1, items.len().max(1));
    let mut done: Vec<(usize, R)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else {
                            return mine;
                        };
                        mine.push((i, f(item)));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

fn cell_title(cell: &Cell, seeds: &std::ops::Range<u64>) -> String {
    format!(
        "{}, {} calibration turn, {} seed(s) from {} (azimuth of walk against the truth, walking steps)",
        cell.scenario,
        if cell.turn { "with" } else { "without" },
        seeds.end - seeds.start,
        seeds.start
    )
}

fn table_header() -> String {
    format!(
        "{:<19} {:>22} {:>7} {:>7} {:>22} {:>24}\n{:<19} {:>7} {:>14} {:>7} {:>7} {:>7} {:>14} {:>8} {:>15}",
        "",
        "RMS °, whole walk",
        format!("≥{:.0} min", SETTLED_WALKING_S / 60.0),
        format!("≥{SETTLED_TURNING_DEG:.0}°"),
        "inside 2σ",
        "end error m",
        "method",
        "median",
        "worst (seed)",
        "median",
        "median",
        "median",
        "min (seed)",
        "median",
        "worst (seed)",
    )
}

/// `value (seed)`, or a dash.
pub(crate) fn of_seed(x: Option<OfSeed>, scale: f64, decimals: usize) -> String {
    x.map_or_else(
        || "-".to_owned(),
        |x| format!("{:.*} ({})", decimals, x.value * scale, x.seed),
    )
}

fn table_row(method: Method, s: &Summary) -> String {
    format!(
        "{:<19} {:>7.2} {:>14} {:>7.2} {:>7.2} {:>6.0}% {:>14} {:>8.2} {:>15}",
        method.name(),
        s.rms_median_deg,
        of_seed(s.rms_worst, 1.0, 2),
        s.rms_after_walking_median_deg,
        s.rms_after_turning_median_deg,
        100.0 * s.inside_median,
        of_seed(s.inside_min, 100.0, 0).replacen(' ', "% ", 1),
        s.end_error_median_m,
        of_seed(s.end_error_worst, 1.0, 1),
    )
}

fn json_line(
    cell: &Cell,
    method: Method,
    seeds: &std::ops::Range<u64>,
    s: &Summary,
) -> serde_json::Value {
    let value = |x: Option<OfSeed>| x.map(|x| x.value);
    let seed = |x: Option<OfSeed>| x.map(|x| x.seed);
    serde_json::json!({
        "scenario": cell.scenario.to_string(),
        "calibration_turn": cell.turn,
        "method": method.name(),
        "seeds": s.seeds,
        "first_seed": seeds.start,
        "heading_rms_median_deg": s.rms_median_deg,
        "heading_rms_worst_deg": value(s.rms_worst),
        "heading_rms_worst_seed": seed(s.rms_worst),
        "rms_after_walking_s": SETTLED_WALKING_S,
        "rms_after_walking_median_deg": s.rms_after_walking_median_deg,
        "rms_after_turning_deg": SETTLED_TURNING_DEG,
        "rms_after_turning_median_deg": s.rms_after_turning_median_deg,
        "inside_two_sigma_median": s.inside_median,
        "inside_two_sigma_min": value(s.inside_min),
        "inside_two_sigma_min_seed": seed(s.inside_min),
        "end_error_median_m": s.end_error_median_m,
        "end_error_worst_m": value(s.end_error_worst),
        "end_error_worst_seed": seed(s.end_error_worst),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_commute_is_always_without_a_turn_and_the_others_as_asked() {
        let all = cells(&Scenario::ALL, TurnArg::Both);
        assert_eq!(all.len(), 7);
        assert_eq!(
            all.iter()
                .filter(|c| c.scenario == Scenario::Commute)
                .count(),
            1
        );
        for turn in [TurnArg::With, TurnArg::Without] {
            let some = cells(&[Scenario::Urban, Scenario::Commute], turn);
            assert_eq!(
                some,
                [
                    Cell {
                        scenario: Scenario::Urban,
                        turn: turn == TurnArg::With
                    },
                    Cell {
                        scenario: Scenario::Commute,
                        turn: false
                    }
                ]
            );
        }
    }

    #[test]
    fn parallel_results_do_not_depend_on_the_thread_count() {
        let items: Vec<u64> = (0..57).collect();
        let f = |x: &u64| x.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(7);
        let one = parallel_map(&items, 1, f);
        for workers in [2, 3, 8, 100] {
            assert_eq!(parallel_map(&items, workers, f), one);
        }
        assert_eq!(one.len(), 57);
        assert!(parallel_map(&[] as &[u64], 4, f).is_empty());
    }
}
