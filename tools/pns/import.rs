//! `pns import`: logs other tools wrote, turned into CSV v1 for `pns replay`.
//!
//! - `pns import ipin LOGFILE --axes upright --out input.csv [--landmarks truth-ipin.csv]`
//! - `pns import csv FILE --mapping map.toml --out input.csv`
//!
//! The parsing lives in `pns_datasets::import`; this is the command line:
//! axis mappings from flags or a mapping file, the report on stderr.

use crate::CliError;
use clap::{Args, Subcommand};
use pns_datasets::import::{
    AxisMap, BadRows, ImportReport, Imported, ipin,
    mapped_csv::{self, Directory, Mapping},
};
use std::path::{Path, PathBuf};

/// `pns import`.
#[derive(Debug, Clone, Args)]
pub struct ImportArgs {
    /// The log's format.
    #[command(subcommand)]
    pub command: ImportCommand,
}

/// The formats.
#[derive(Debug, Clone, Subcommand)]
pub enum ImportCommand {
    /// An IPIN-competition logfile (ACCE;… GYRO;… MAGN;… PRES;… GNSS;… POSI;… lines).
    Ipin(IpinArgs),
    /// Any CSV (one file or one per sensor) mapped by a TOML file.
    Csv(CsvArgs),
}

/// How the phone's axes become FRD.
#[derive(Debug, Clone, Args)]
pub struct AxesArgs {
    /// FRD x, y, z as signed device axes (e.g. `-z,x,-y`), a matrix
    /// `r00,r01,r02;r10,…` (frd = M·device), or a preset: `upright` (phone
    /// held upright in front of the chest, screen to the user: -z,x,-y),
    /// `flat` (held flat, screen up, top forward: y,x,-z).
    #[arg(long, value_name = "AXES", allow_hyphen_values = true)]
    pub axes: Option<String>,
    /// A file with the mapping: TOML (`axes = "-z,x,-y"` or
    /// `device_to_frd = [[…],[…],[…]]`) or JSON with `device_to_frd` (as `truth-meta.json`).
    #[arg(long, value_name = "FILE", conflicts_with = "axes")]
    pub axes_file: Option<PathBuf>,
}

/// `pns import ipin`.
#[derive(Debug, Clone, Args)]
pub struct IpinArgs {
    /// The logfile.
    pub logfile: PathBuf,
    /// The CSV v1 file to write.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Axes.
    #[command(flatten)]
    pub axes: AxesArgs,
    /// Also write the POSI landmarks as truth-ipin.csv (east/north from the first).
    #[arg(long, value_name = "FILE")]
    pub landmarks: Option<PathBuf>,
    /// Magnetic declination, degrees east (default: World Magnetic Model
    /// at the start point on the logfile's date).
    #[arg(long, value_name = "DEG", allow_hyphen_values = true, value_parser = declination_deg)]
    pub declination_deg: Option<f64>,
    /// Start point latitude (default: the first POSI landmark).
    #[arg(
        long,
        value_name = "DEG",
        requires = "reference_lon",
        allow_hyphen_values = true,
        value_parser = reference_lat_deg
    )]
    pub reference_lat: Option<f64>,
    /// Start point longitude.
    #[arg(
        long,
        value_name = "DEG",
        requires = "reference_lat",
        allow_hyphen_values = true,
        value_parser = reference_lon_deg
    )]
    pub reference_lon: Option<f64>,
    /// Start point height, m.
    #[arg(
        long,
        value_name = "M",
        requires = "reference_lat",
        allow_hyphen_values = true,
        value_parser = reference_alt_m
    )]
    pub reference_alt: Option<f64>,
    /// Write no start point (not even the first landmark).
    #[arg(long, conflicts_with = "reference_lat")]
    pub no_reference: bool,
    /// Leave the GNSS fixes out.
    #[arg(long)]
    pub no_gnss: bool,
    /// Refuse the file at the first bad line (default: skip, count, report).
    #[arg(long)]
    pub strict: bool,
}

/// A flag's value as the CSV v1 metadata `key` it becomes: a finite number
/// in that key's range (what a replay would refuse is refused here).
fn metadata_number(key: &str, text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    match pns_acquisition_core::csv_v1::metadata_value_problem(key, value) {
        Some(problem) => Err(problem),
        None => Ok(value),
    }
}

fn declination_deg(text: &str) -> Result<f64, String> {
    metadata_number("declination_deg", text)
}

fn reference_lat_deg(text: &str) -> Result<f64, String> {
    metadata_number("reference_lat_deg", text)
}

fn reference_lon_deg(text: &str) -> Result<f64, String> {
    metadata_number("reference_lon_deg", text)
}

fn reference_alt_m(text: &str) -> Result<f64, String> {
    metadata_number("reference_alt_m", text)
}

/// `pns import csv`.
#[derive(Debug, Clone, Args)]
pub struct CsvArgs {
    /// The (main) CSV file; files the mapping names are beside it.
    pub file: PathBuf,
    /// The TOML mapping (columns, units, axes, time).
    #[arg(long, value_name = "FILE")]
    pub mapping: PathBuf,
    /// The CSV v1 file to write.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Axes (over the mapping's).
    #[command(flatten)]
    pub axes: AxesArgs,
    /// Refuse the file at the first bad line.
    #[arg(long)]
    pub strict: bool,
}

/// Runs `pns import`.
pub fn run(args: &ImportArgs) -> Result<i32, CliError> {
    match &args.command {
        ImportCommand::Ipin(a) => import_ipin(a),
        ImportCommand::Csv(a) => import_csv(a),
    }
}

fn read_text(path: &Path) -> Result<String, CliError> {
    std::fs::read_to_string(path).map_err(|e| CliError(format!("{}: {e}", path.display())))
}

/// The axis mapping the flags give, if any.
pub fn axes_of(args: &AxesArgs) -> Result<Option<AxisMap>, CliError> {
    if let Some(text) = &args.axes {
        let text = match text.as_str() {
            "upright" => "-z,x,-y",
            "flat" => "y,x,-z",
            other => other,
        };
        return AxisMap::parse(text)
            .map(Some)
            .map_err(|e| CliError(format!("--axes: {e}")));
    }
    let Some(path) = &args.axes_file else {
        return Ok(None);
    };
    let text = read_text(path)?;
    let origin = path.display().to_string();
    let bad = |reason: String| CliError(format!("{origin}: {reason}"));
    let is_json = path.extension().is_some_and(|e| e == "json");
    let (axes, matrix): (Option<String>, Option<[[f64; 3]; 3]>) = if is_json {
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let matrix = value
            .get("device_to_frd")
            .map(|m| serde_json::from_value(m.clone()))
            .transpose()
            .map_err(|e| bad(format!("device_to_frd: {e}")))?;
        (None, matrix)
    } else {
        #[derive(serde::Deserialize)]
        struct AxesFile {
            axes: Option<String>,
            device_to_frd: Option<[[f64; 3]; 3]>,
        }
        let file: AxesFile = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        (file.axes, file.device_to_frd)
    };
    let map = match (axes, matrix) {
        (Some(a), None) => AxisMap::parse(&a),
        (None, Some(m)) => AxisMap::from_matrix(m),
        (Some(_), Some(_)) => return Err(bad("give axes or device_to_frd, not both".to_owned())),
        (None, None) => return Err(bad("no axes or device_to_frd in it".to_owned())),
    };
    map.map(Some).map_err(|e| bad(e.to_string()))
}

fn policy(strict: bool) -> BadRows {
    if strict {
        BadRows::Reject
    } else {
        BadRows::Skip
    }
}

fn write_out(imported: &Imported, out: &Path) -> Result<(), CliError> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        pns_formats::output::create_dir_all(dir)
            .map_err(|e| CliError(format!("{}: {e}", dir.display())))?;
    }
    let io = |e: std::io::Error| CliError(format!("{}: {e}", out.display()));
    let file = pns_formats::output::create_file(out).map_err(io)?;
    imported
        .write_csv_v1(std::io::BufWriter::new(file))
        .map_err(io)?;
    Ok(())
}

/// Bad lines shown on stderr (all are counted; the report keeps 100).
const SHOWN_BAD_LINES: usize = 20;

fn print_report(what: &str, report: &ImportReport, out: &Path) {
    let s = &report.samples;
    let m = &report.merge;
    eprintln!(
        "pns import {what}: {} rows to {} (samples: {} acc, {} gyro, {} mag, {} pressure, {} gnss); \
         {} bad lines skipped, {} acc samples outside the gyro/mag span, {} rows across gaps, \
         {} repeated fixes, {} other lines",
        m.rows,
        out.display(),
        s.acc,
        s.gyro,
        s.mag,
        s.pressure,
        s.gnss,
        report.bad.count,
        m.outside_span,
        m.across_gaps,
        report.repeated_fixes,
        report.ignored_lines,
    );
    for bad in report.bad.kept.iter().take(SHOWN_BAD_LINES) {
        eprintln!("  {bad}");
    }
    if report.bad.count > SHOWN_BAD_LINES as u64 {
        eprintln!("  … and {} more", report.bad.count - SHOWN_BAD_LINES as u64);
    }
}

fn import_ipin(args: &IpinArgs) -> Result<i32, CliError> {
    let axes = axes_of(&args.axes)?.ok_or_else(|| {
        CliError(
            "pns import ipin: give --axes (upright, flat, -z,x,-y, a matrix) or --axes-file"
                .to_owned(),
        )
    })?;
    let reference = match (args.no_reference, args.reference_lat, args.reference_lon) {
        (true, _, _) => ipin::StartReference::None,
        (false, Some(lat_deg), Some(lon_deg)) => ipin::StartReference::Given {
            lat_deg,
            lon_deg,
            alt_m: args.reference_alt.unwrap_or(f64::NAN),
        },
        _ => ipin::StartReference::FirstLandmark,
    };
    let options = ipin::IpinOptions {
        axes,
        bad_rows: policy(args.strict),
        reference,
        declination_deg: args.declination_deg,
        without_gnss: args.no_gnss,
    };
    let origin = args.logfile.display().to_string();
    let file =
        std::fs::File::open(&args.logfile).map_err(|e| CliError(format!("{origin}: {e}")))?;
    let out =
        ipin::import(std::io::BufReader::new(file), &origin, &options).map_err(CliError::from)?;
    write_out(&out.imported, &args.out)?;
    if let Some(path) = &args.landmarks {
        let io = |e: std::io::Error| CliError(format!("{}: {e}", path.display()));
        let file = pns_formats::output::create_file(path).map_err(io)?;
        out.write_landmarks(std::io::BufWriter::new(file))
            .and_then(|mut w| std::io::Write::flush(&mut w))
            .map_err(io)?;
    }
    print_report("ipin", &out.imported.report, &args.out);
    Ok(0)
}

fn import_csv(args: &CsvArgs) -> Result<i32, CliError> {
    let origin = args.mapping.display().to_string();
    let mapping = Mapping::parse(&read_text(&args.mapping)?, &origin).map_err(CliError::from)?;
    let axes = axes_of(&args.axes)?;
    let files = Directory {
        main: args.file.clone(),
    };
    let imported = mapped_csv::import(&files, &mapping, &origin, axes, policy(args.strict))
        .map_err(CliError::from)?;
    write_out(&imported, &args.out)?;
    print_report("csv", &imported.report, &args.out);
    Ok(0)
}
