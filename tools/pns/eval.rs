//! `pns eval`: scoring PNS against ground truth.
//!
//! - `pns eval --truth DIR --track track.csv [--json]` scores a track
//!   against the truth in DIR (the formats of `../shared/data` and of
//!   `pns sim`; see [`pns_datasets::truth_eval`]).
//! - `pns eval heading` runs the simulator scenarios through every way of
//!   making the azimuth — compass only, gyro only and each fused bias
//!   method — side by side in one run, and prints heading RMS and
//!   end-point errors.

use crate::CliError;
use crate::heading_eval::{Method, evaluate};
use clap::{Args, Subcommand};
use pns_config::LoadedConfig;
use pns_sim::Scenario;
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
    Heading(HeadingArgs),
}

/// `pns eval heading`.
#[derive(Debug, Clone, Args)]
pub struct HeadingArgs {
    /// stadium, urban, indoor or all.
    #[arg(long, default_value = "all")]
    pub scenario: String,
    /// First seed; `--seeds N` runs N seeds from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seeds per scenario (the table shows their mean).
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Configuration file (heading and simulator settings).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// User profile.
    #[arg(long, value_name = "FILE")]
    pub profile: Option<PathBuf>,
    /// JSON lines instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `pns eval`.
pub fn run(args: &EvalArgs) -> Result<i32, CliError> {
    match (&args.command, &args.truth, &args.track) {
        (Some(EvalCommand::Heading(a)), _, _) => heading(a),
        (None, Some(truth), Some(track)) => against_truth(truth, track, args.json),
        _ => Err(CliError(
            "pns eval: give --truth DIR --track FILE, or a subcommand (pns eval heading)"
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
    Ok(0)
}

fn heading(args: &HeadingArgs) -> Result<i32, CliError> {
    let loaded = LoadedConfig::load_with_profile(args.config.as_deref(), args.profile.as_deref())
        .map_err(CliError::from)?;
    let scenarios: Vec<Scenario> = if args.scenario == "all" {
        Scenario::ALL.to_vec()
    } else {
        vec![args.scenario.parse().map_err(CliError::from)?]
    };
    let seeds = args.seeds.max(1);
    for scenario in scenarios {
        if !args.json {
            println!(
                "{scenario}, {seeds} seed(s) from {}\n{:<20} {:>9} {:>9} {:>8} {:>11} {:>8}",
                args.seed, "method", "rms °", "max °", "in 2σ", "end err m", "end %"
            );
        }
        for method in Method::ALL {
            let mut sum = [0.0; 5];
            for seed in args.seed..args.seed + seeds {
                let (s, _) = evaluate(
                    scenario,
                    seed,
                    &loaded.config.sim,
                    &loaded.config.heading,
                    method,
                )
                .map_err(CliError)?;
                for (acc, v) in sum.iter_mut().zip([
                    s.heading_rms_deg,
                    s.heading_max_deg,
                    s.inside_two_sigma,
                    s.end_error_m,
                    100.0 * s.end_error_m / s.distance_m.max(1.0),
                ]) {
                    *acc += v / seeds as f64;
                }
            }
            let [rms, max, inside, end, end_pct] = sum;
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({
                        "scenario": scenario.to_string(), "method": method.name(), "seeds": seeds,
                        "heading_rms_deg": rms, "heading_max_deg": max, "inside_two_sigma": inside,
                        "end_error_m": end, "end_error_pct": end_pct,
                    })
                );
            } else {
                println!(
                    "{:<20} {:>9.2} {:>9.1} {:>7.0}% {:>11.2} {:>7.2}%",
                    method.name(),
                    rms,
                    max,
                    100.0 * inside,
                    end,
                    end_pct
                );
            }
        }
        if !args.json {
            println!();
        }
    }
    Ok(0)
}
