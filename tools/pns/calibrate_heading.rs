//! `pns calibrate mag` and `pns calibrate attitude`: the compass
//! calibrations a user runs, written into the user profile.
//!
//! - `mag`: record a turn on the spot (two slow turns) or a walked circle;
//!   the horizontal calibration of eq. (1.6) (with the cross term, or the
//!   paper's four parameters) is fitted to it, or, where the recording
//!   covers enough attitudes, the full 3-D hard/soft-iron ellipsoid.
//! - `attitude`: walk a closed loop (or a walk with a truth file); the
//!   per-person pitch and roll offsets (paper §1, dynamic calibration) that
//!   make it close are fitted and stored.

use crate::CliError;
use clap::{Args, ValueEnum};
use pns_acquisition::{AcquisitionStage, SourceSpec};
use pns_config::{LoadedConfig, PnsConfig, update_profile};
use pns_heading_core::attitude::{Attitude, LowPass3};
use pns_heading_core::calibration::{HorizontalModel, fit_horizontal_with};
use pns_heading_core::compass::tilt_compensate;
use pns_heading_core::dynamic::{StepSample, from_closed_loop, from_known_azimuths};
use pns_heading_core::ellipsoid::fit_ellipsoid;
use pns_heading_core::{AzimuthSource, HeadingEstimator};
use std::path::{Path, PathBuf};

/// The model `pns calibrate mag` fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MagModel {
    /// The paper's four parameters (X_sf, Y_sf, X0, Y0).
    Paper,
    /// The four parameters and the cross term (default).
    Ellipse,
    /// The full 3-D hard and soft iron (needs many attitudes).
    Ellipsoid,
}

/// `pns calibrate mag`.
#[derive(Debug, Clone, Args)]
pub struct MagArgs {
    /// The calibration recording (CSV v1): a turn on the spot or a walked circle.
    #[arg(long, value_name = "FILE")]
    pub input: PathBuf,
    /// The user profile to write (created when missing).
    #[arg(long, value_name = "FILE")]
    pub profile: PathBuf,
    /// The model to fit.
    #[arg(long, value_enum, default_value_t = MagModel::Ellipse)]
    pub model: MagModel,
    /// Largest relative radius residual accepted.
    #[arg(long, default_value_t = 0.05)]
    pub max_residual: f64,
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// `pns calibrate attitude`.
#[derive(Debug, Clone, Args)]
pub struct AttitudeArgs {
    /// The calibration walk (CSV v1): a closed loop, or any walk with `--truth`.
    #[arg(long, value_name = "FILE")]
    pub input: PathBuf,
    /// The user profile to write (created when missing; its compass calibration is used).
    #[arg(long, value_name = "FILE")]
    pub profile: PathBuf,
    /// A truth file with the walking direction (`t_s,...,heading_deg`, as `pns sim` writes).
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

fn load(config: Option<&Path>, profile: &Path) -> Result<LoadedConfig, CliError> {
    let existing = profile.exists().then_some(profile);
    LoadedConfig::load_with_profile(config, existing).map_err(CliError::from)
}

fn open(input: &Path, config: &PnsConfig) -> Result<AcquisitionStage, CliError> {
    if !input.is_file() {
        return Err(CliError(format!("{}: no such file", input.display())));
    }
    AcquisitionStage::open(
        &SourceSpec::Replay {
            path: input.to_path_buf(),
        },
        config,
        None,
    )
    .map_err(CliError::from)
}

fn table(values: &[(&str, f64)]) -> toml::Table {
    values
        .iter()
        .map(|(k, v)| ((*k).to_owned(), toml::Value::Float(*v)))
        .collect()
}

/// Runs `pns calibrate mag`.
pub fn mag(args: &MagArgs) -> Result<i32, CliError> {
    let loaded = load(args.config.as_deref(), &args.profile)?;
    let config = &loaded.config;
    let mut source = open(&args.input, config)?;
    let shown = args.input.display().to_string();
    let mut lowpass = LowPass3::new(config.heading.attitude_tau_s);
    let mut last_t = None;
    let mut horizontal = Vec::new();
    let mut raw = Vec::new();
    while let Some(row) = source.next_row().map_err(CliError::from)? {
        let imu = row.imu;
        if imu.status != 0 {
            continue;
        }
        let dt = last_t.map_or(0.01, |t: u64| {
            (imu.header.sensor_time_ns.saturating_sub(t) as f64 * 1e-9).min(0.2)
        });
        last_t = Some(imu.header.sensor_time_ns);
        let f = lowpass.update(nalgebra::Vector3::from(imu.acc_mps2), dt);
        let b = nalgebra::Vector3::from(imu.mag_ut);
        raw.push(b);
        if let Some(a) = Attitude::from_specific_force(&f) {
            horizontal.push(tilt_compensate(&b, &a));
        }
    }
    let origin = |e: String| CliError(format!("{shown}: {e}"));
    let section: (&[&str], toml::Table, String) = match args.model {
        MagModel::Ellipsoid => {
            let fit = fit_ellipsoid(&raw, args.max_residual).map_err(|e| origin(e.to_string()))?;
            let c = fit.calibration;
            let mut t = toml::Table::new();
            t.insert("enabled".into(), toml::Value::Boolean(true));
            t.insert(
                "offset_ut".into(),
                toml::Value::Array(c.offset_ut.iter().map(|v| toml::Value::Float(*v)).collect()),
            );
            t.insert(
                "matrix".into(),
                toml::Value::Array(
                    c.matrix
                        .iter()
                        .map(|row| {
                            toml::Value::Array(row.iter().map(|v| toml::Value::Float(*v)).collect())
                        })
                        .collect(),
                ),
            );
            (
                &["heading", "iron"],
                t,
                format!(
                    "3-D hard iron ({:.2}, {:.2}, {:.2}) µT, residual {:.2} %, attitude spread {:.3}",
                    c.offset_ut[0],
                    c.offset_ut[1],
                    c.offset_ut[2],
                    100.0 * fit.residual,
                    fit.coverage
                ),
            )
        }
        model => {
            let model = if model == MagModel::Paper {
                HorizontalModel::Paper
            } else {
                HorizontalModel::Ellipse
            };
            let fit = fit_horizontal_with(&horizontal, args.max_residual, model)
                .map_err(|e| origin(e.to_string()))?;
            let c = fit.calibration;
            (
                &["heading", "calibration"],
                table(&[
                    ("x_sf", c.x_sf),
                    ("y_sf", c.y_sf),
                    ("x0_ut", c.x0_ut),
                    ("y0_ut", c.y0_ut),
                    ("xy", c.xy),
                ]),
                format!(
                    "X_sf {:.4}, Y_sf {:.4}, X0 {:.2} µT, Y0 {:.2} µT, XY {:.4}; residual {:.2} % over {:.0}° of turn",
                    c.x_sf,
                    c.y_sf,
                    c.x0_ut,
                    c.y0_ut,
                    c.xy,
                    100.0 * fit.residual,
                    fit.coverage_deg
                ),
            )
        }
    };
    let (path, values, description) = section;
    update_profile(&args.profile, path, values).map_err(CliError::from)?;
    // A fitted calibration replaces the automatic one of a run.
    update_profile(
        &args.profile,
        &["heading"],
        [("auto_calibration".to_owned(), toml::Value::Boolean(false))]
            .into_iter()
            .collect(),
    )
    .map_err(CliError::from)?;
    eprintln!(
        "pns calibrate mag: {description}; wrote {}",
        args.profile.display()
    );
    Ok(0)
}

/// Truth walking direction by time, from a `truth.csv`.
fn truth_headings(path: &Path) -> Result<Vec<(u64, f64)>, CliError> {
    let shown = path.display().to_string();
    let mut reader = csv::Reader::from_path(path).map_err(|e| CliError(format!("{shown}: {e}")))?;
    let headers = reader
        .headers()
        .map_err(|e| CliError(format!("{shown}: {e}")))?
        .clone();
    let t = headers.iter().position(|h| h == "t_s");
    let h = headers.iter().position(|h| h == "heading_deg");
    let (Some(t), Some(h)) = (t, h) else {
        return Err(CliError(format!(
            "{shown}: needs the columns t_s and heading_deg"
        )));
    };
    let mut out = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.map_err(|e| CliError(format!("{shown}:{}: {e}", line + 2)))?;
        let parse = |i: usize| record.get(i).and_then(|v| v.parse::<f64>().ok());
        if let (Some(ts), Some(hd)) = (
            record
                .get(t)
                .and_then(pns_acquisition_core::csv_v1::parse_seconds_to_ns),
            parse(h),
        ) {
            out.push((ts, hd.to_radians()));
        }
    }
    Ok(out)
}

/// Runs `pns calibrate attitude`.
pub fn attitude(args: &AttitudeArgs) -> Result<i32, CliError> {
    let loaded = load(args.config.as_deref(), &args.profile)?;
    let config = &loaded.config;
    let mut source = open(&args.input, config)?;
    let shown = args.input.display().to_string();
    let mut settings = config.heading;
    // The offsets act on the compass: fit them on the compass alone, from
    // zero offsets.
    settings.azimuth_source = AzimuthSource::Compass;
    settings.pitch_offset_deg = 0.0;
    settings.roll_offset_deg = 0.0;
    if let Some(d) = source.metadata().declination_deg {
        settings.declination_deg = d;
    }
    let declination = settings.declination_deg.to_radians();
    let mut estimator = HeadingEstimator::new(settings).map_err(CliError::from)?;
    let mut steps = Vec::new();
    let mut times = Vec::new();
    while let Some(row) = source.next_row().map_err(CliError::from)? {
        // As the heading stage does: the row's status bits count (a
        // saturated or invalid sample is not a valid one).
        let update = estimator.update(&pns_heading::convert::imu_input(&row.imu));
        if let Some(step) = update.step
            && !step.flags.turning_on_spot
        {
            let h = update.heading;
            steps.push(StepSample {
                azimuth_rad: step.azimuth_rad,
                magnetic_azimuth_rad: h.compass_azimuth_rad - declination,
                tan_inclination: h.inclination_rad.tan().abs(),
                length_m: 0.7,
            });
            times.push(step.step.t_ns);
        }
    }
    let offsets = match &args.truth {
        Some(truth) => {
            let truth = truth_headings(truth)?;
            let azimuths: Vec<f64> = times
                .iter()
                .map(|t| {
                    let k = truth
                        .partition_point(|(ts, _)| ts < t)
                        .min(truth.len().saturating_sub(1));
                    truth.get(k).map_or(0.0, |(_, h)| *h)
                })
                .collect();
            from_known_azimuths(&steps, &azimuths)
        }
        None => from_closed_loop(&steps),
    }
    .map_err(|e| CliError(format!("{shown}: {e}")))?;
    update_profile(
        &args.profile,
        &["heading"],
        table(&[
            ("pitch_offset_deg", offsets.pitch_deg),
            ("roll_offset_deg", offsets.roll_deg),
        ]),
    )
    .map_err(CliError::from)?;
    eprintln!(
        "pns calibrate attitude: {} steps; pitch offset {:.2}°, roll offset {:.2}° (residual {:.2}); wrote {}",
        steps.len(),
        offsets.pitch_deg,
        offsets.roll_deg,
        offsets.residual,
        args.profile.display()
    );
    Ok(0)
}
