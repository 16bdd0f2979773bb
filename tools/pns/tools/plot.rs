//! `pns plot DIR`: a run's output directory as pictures, PNG and SVG.
//!
//! - `plot-track.{png,svg}`: the track in E/N (disturbed steps in red),
//!   1-sigma ellipses along it (rotated by the E/N covariance from
//!   `covariance.csv` when the run wrote it, axis-aligned from `track.csv`'s
//!   sigmas otherwise), the GNSS fixes (`gnss.csv`) and the truth
//!   (`truth.csv` beside the track, or `--truth FILE`).
//! - `plot-time.{png,svg}`: over time, the azimuth (fused, compass, truth),
//!   the gyro bias with its sigma, the reliability indicators and the
//!   external reliability with the position sigma; disturbed stretches are
//!   shaded.
//!
//! `track.csv` is enough for the track and the per-step curves; heading
//! and bias over time come from `heading.csv`, which `pns run --plot`
//! writes. Text goes through `ab_glyph` with DejaVu Sans compiled in, so
//! no font library or system font is needed.

use crate::CliError;
use clap::Args;
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// `pns plot`.
#[derive(Debug, Clone, Args)]
pub struct PlotArgs {
    /// The run's output directory (track.csv; heading.csv, gnss.csv,
    /// covariance.csv and truth.csv when present).
    pub dir: PathBuf,
    /// Truth to overlay (t_s, east_m, north_m[, heading_deg]); default: DIR/truth.csv.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
}

/// Runs `pns plot`.
pub fn run(args: &PlotArgs) -> Result<i32, CliError> {
    let written = plot_dir(&args.dir, args.truth.as_deref())?;
    eprintln!("pns plot: wrote {}", written.join(", "));
    Ok(0)
}

/// Columns of a CSV file by name; empty or unparsable fields are NaN,
/// `mode`-like text columns keep their text.
struct Table {
    path: String,
    columns: HashMap<String, Vec<String>>,
    rows: usize,
}

impl Table {
    fn read(path: &Path) -> Result<Self, CliError> {
        let shown = path.display().to_string();
        let mut reader = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .from_path(path)
            .map_err(|e| CliError(format!("{shown}: {e}")))?;
        let headers: Vec<String> = reader
            .headers()
            .map_err(|e| CliError(format!("{shown}: {e}")))?
            .iter()
            .map(str::to_owned)
            .collect();
        let mut columns: HashMap<String, Vec<String>> =
            headers.iter().map(|h| (h.clone(), Vec::new())).collect();
        let mut rows = 0;
        for (i, record) in reader.records().enumerate() {
            let record = record.map_err(|e| CliError(format!("{shown}: row {}: {e}", i + 2)))?;
            for (h, v) in headers.iter().zip(record.iter()) {
                if let Some(c) = columns.get_mut(h) {
                    c.push(v.to_owned());
                }
            }
            rows += 1;
        }
        Ok(Self {
            path: shown,
            columns,
            rows,
        })
    }

    fn has(&self, name: &str) -> bool {
        self.columns.contains_key(name)
    }

    fn f64s(&self, name: &str) -> Result<Vec<f64>, CliError> {
        let c = self
            .columns
            .get(name)
            .ok_or_else(|| CliError(format!("{}: no column {name:?}", self.path)))?;
        Ok(c.iter()
            .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
            .collect())
    }

    fn f64s_or_nan(&self, name: &str) -> Vec<f64> {
        self.f64s(name)
            .unwrap_or_else(|_| vec![f64::NAN; self.rows])
    }
}

/// What the plots show, from the files of one run.
struct RunData {
    t_s: Vec<f64>,
    east_m: Vec<f64>,
    north_m: Vec<f64>,
    sigma_east_m: Vec<f64>,
    sigma_north_m: Vec<f64>,
    cov_en_m2: Option<Vec<f64>>,
    azimuth_deg: Vec<f64>,
    disturbed: Vec<bool>,
    reliability_plan_pct: Vec<f64>,
    reliability_alt_pct: Vec<f64>,
    redundancy_pct: Vec<f64>,
    external_reliability_m: Vec<f64>,
    heading: Option<Table>,
    gnss: Option<(Vec<f64>, Vec<f64>)>,
    truth: Option<Table>,
}

fn load(dir: &Path, truth: Option<&Path>) -> Result<RunData, CliError> {
    let track_path = dir.join("track.csv");
    if !track_path.is_file() {
        return Err(CliError(format!(
            "{}: no such file (is {} a run's output directory?)",
            track_path.display(),
            dir.display()
        )));
    }
    let track = Table::read(&track_path)?;
    let optional = |name: &str| -> Result<Option<Table>, CliError> {
        let p = dir.join(name);
        if p.is_file() {
            Table::read(&p).map(Some)
        } else {
            Ok(None)
        }
    };
    let covariance = optional(pns_formats::COVARIANCE_FILE)?
        .filter(|c| c.rows == track.rows)
        .map(|c| c.f64s("cov_east_north_m2"))
        .transpose()?;
    let gnss = match optional(pns_formats::GNSS_FILE)? {
        Some(g) => Some((g.f64s("east_m")?, g.f64s("north_m")?)),
        None => None,
    };
    let truth = match truth {
        Some(p) => Some(Table::read(p)?),
        None => optional("truth.csv")?,
    };
    if let Some(t) = &truth {
        for c in ["t_s", "east_m", "north_m"] {
            if !t.has(c) {
                return Err(CliError(format!("{}: no column {c:?}", t.path)));
            }
        }
    }
    Ok(RunData {
        t_s: track.f64s("t_s")?,
        east_m: track.f64s("east_m")?,
        north_m: track.f64s("north_m")?,
        sigma_east_m: track.f64s("sigma_east_m")?,
        sigma_north_m: track.f64s("sigma_north_m")?,
        cov_en_m2: covariance,
        azimuth_deg: track.f64s("azimuth_deg")?,
        disturbed: track.f64s("disturbed")?.iter().map(|d| *d > 0.5).collect(),
        reliability_plan_pct: track.f64s("reliability_plan_pct")?,
        reliability_alt_pct: track.f64s("reliability_alt_pct")?,
        redundancy_pct: track.f64s("redundancy_pct")?,
        external_reliability_m: track.f64s("external_reliability_m")?,
        heading: optional(pns_formats::HEADING_FILE)?,
        gnss,
        truth,
    })
}

/// Renders every plot of `dir` into it; the files written.
pub fn plot_dir(dir: &Path, truth: Option<&Path>) -> Result<Vec<String>, CliError> {
    register_fonts()?;
    let data = load(dir, truth)?;
    let mut written = Vec::new();
    let draw_err = |path: &Path, e: String| CliError(format!("{}: {e}", path.display()));
    // Each figure as PNG, then as SVG.
    for (name, size, figure) in [
        ("plot-track", (1100, 1000), Figure::Track),
        ("plot-time", (1400, 1300), Figure::Time),
    ] {
        let svg = dir.join(format!("{name}.svg"));
        let png = dir.join(format!("{name}.png"));
        // The backends create their files themselves: create them first
        // with the output mode, which a truncating rewrite keeps.
        for path in [&png, &svg] {
            pns_formats::output::create_file(path).map_err(|e| draw_err(path, e.to_string()))?;
        }
        figure
            .draw(BitMapBackend::new(&png, size).into_drawing_area(), &data)
            .map_err(|e| draw_err(&png, e))?;
        figure
            .draw(SVGBackend::new(&svg, size).into_drawing_area(), &data)
            .map_err(|e| draw_err(&svg, e))?;
        written.extend([png, svg].map(|p| p.display().to_string()));
    }
    Ok(written)
}

fn register_fonts() -> Result<(), CliError> {
    for family in ["sans-serif", "serif", "monospace"] {
        plotters::style::register_font(family, FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| CliError("the embedded DejaVu Sans font is unusable".to_owned()))?;
    }
    Ok(())
}

/// Smallest and largest finite value of every series, padded by `pad`.
fn range<'a>(series: impl IntoIterator<Item = &'a [f64]>, pad: f64) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in series {
        for v in s.iter().filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    let margin = (hi - lo) * pad;
    (lo - margin, hi + margin)
}

/// Points of consecutive finite pairs, split where either is NaN or where
/// `wrap` says the step between two values jumps (an azimuth crossing 0/360).
fn runs(x: &[f64], y: &[f64], wrap: Option<f64>) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for (a, b) in x.iter().zip(y) {
        if !(a.is_finite() && b.is_finite()) {
            if current.len() > 1 {
                out.push(std::mem::take(&mut current));
            }
            current.clear();
            continue;
        }
        if let (Some(limit), Some(&(_, prev))) = (wrap, current.last())
            && (b - prev).abs() > limit
        {
            if current.len() > 1 {
                out.push(std::mem::take(&mut current));
            }
            current.clear();
        }
        current.push((*a, *b));
    }
    if current.len() > 1 {
        out.push(current);
    }
    out
}

/// Time spans where `flags` is true (from one sample to the next).
fn spans(t: &[f64], flags: &[bool]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start: Option<f64> = None;
    for (i, (ti, f)) in t.iter().zip(flags).enumerate() {
        match (start, *f) {
            (None, true) => start = Some(*ti),
            (Some(s), false) => {
                out.push((s, *ti));
                start = None;
            }
            _ => {}
        }
        if i + 1 == t.len()
            && let Some(s) = start
        {
            out.push((s, *ti));
        }
    }
    out
}

/// A 1-sigma ellipse of covariance [[se², c], [c, sn²]] around (e, n).
fn ellipse(e: f64, n: f64, se: f64, sn: f64, c: f64) -> Vec<(f64, f64)> {
    let (a, d) = (se * se, sn * sn);
    let mean = (a + d) / 2.0;
    let diff = ((a - d) / 2.0).hypot(c);
    let major = (mean + diff).max(0.0).sqrt();
    let minor = (mean - diff).max(0.0).sqrt();
    let angle = 0.5 * (2.0 * c).atan2(a - d);
    let (s, co) = angle.sin_cos();
    (0..=48)
        .map(|k| {
            let phi = f64::from(k) / 48.0 * std::f64::consts::TAU;
            let (x, y) = (major * phi.cos(), minor * phi.sin());
            (e + x * co - y * s, n + x * s + y * co)
        })
        .collect()
}

type DrawResult = Result<(), String>;

/// The two figures of a run.
#[derive(Debug, Clone, Copy)]
enum Figure {
    /// The track with its sigma ellipses, the truth and the GNSS fixes.
    Track,
    /// Azimuth, bias and reliability over time.
    Time,
}

impl Figure {
    fn draw<DB: DrawingBackend>(self, root: DrawingArea<DB, Shift>, d: &RunData) -> DrawResult {
        match self {
            Figure::Track => draw_track(root, d),
            Figure::Time => draw_time(root, d),
        }
    }
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The legend of a chart: the series labels in a framed white box.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    font_size: i32,
    position: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .label_font(("sans-serif", font_size))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(err)
}

fn draw_track<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, d: &RunData) -> DrawResult {
    root.fill(&WHITE).map_err(err)?;
    let truth = d
        .truth
        .as_ref()
        .map(|t| (t.f64s_or_nan("east_m"), t.f64s_or_nan("north_m")));
    let mut xs: Vec<&[f64]> = vec![&d.east_m];
    let mut ys: Vec<&[f64]> = vec![&d.north_m];
    if let Some((e, n)) = &truth {
        xs.push(e);
        ys.push(n);
    }
    if let Some((e, n)) = &d.gnss {
        xs.push(e);
        ys.push(n);
    }
    let (x0, x1) = range(xs, 0.08);
    let (y0, y1) = range(ys, 0.08);
    // Equal scales on both axes (the plot area is about square).
    let half = ((x1 - x0).max(y1 - y0)) / 2.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut chart = ChartBuilder::on(&root)
        .caption("PNS track (east/north, m)", ("sans-serif", 26))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(err)?;

    if let Some((e, n)) = &truth {
        for (i, run) in runs(e, n, None).into_iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(run, BLACK.mix(0.6).stroke_width(1)))
                .map_err(err)?;
            if i == 0 {
                s.label("truth")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.6)));
            }
        }
    }
    // 1-sigma ellipses, about 40 along the track.
    let every = (d.t_s.len() / 40).max(1);
    let mut labelled = false;
    for i in (0..d.t_s.len()).step_by(every) {
        let (Some(e), Some(n), Some(se), Some(sn)) = (
            d.east_m.get(i),
            d.north_m.get(i),
            d.sigma_east_m.get(i),
            d.sigma_north_m.get(i),
        ) else {
            continue;
        };
        let c = d
            .cov_en_m2
            .as_ref()
            .and_then(|c| c.get(i).copied())
            .filter(|c| c.is_finite())
            .unwrap_or(0.0);
        if !(e.is_finite() && n.is_finite() && se.is_finite() && sn.is_finite()) {
            continue;
        }
        let s = chart
            .draw_series(std::iter::once(PathElement::new(
                ellipse(*e, *n, *se, *sn, c),
                RGBColor(90, 120, 200).mix(0.7),
            )))
            .map_err(err)?;
        if !labelled {
            labelled = true;
            s.label("1σ ellipse")
                .legend(|(x, y)| Circle::new((x + 10, y), 6, RGBColor(90, 120, 200).mix(0.7)));
        }
    }
    // The track, disturbed steps in red.
    let mut normal_labelled = false;
    let mut disturbed_labelled = false;
    let n = d.t_s.len();
    let mut i = 0;
    while i + 1 < n {
        let state = d.disturbed.get(i + 1).copied().unwrap_or(false);
        let mut j = i + 1;
        while j + 1 < n && d.disturbed.get(j + 1).copied().unwrap_or(false) == state {
            j += 1;
        }
        let (Some(es), Some(ns)) = (d.east_m.get(i..=j), d.north_m.get(i..=j)) else {
            break;
        };
        let color = if state { RED } else { BLUE };
        for run in runs(es, ns, None) {
            let s = chart
                .draw_series(LineSeries::new(run, color.stroke_width(2)))
                .map_err(err)?;
            if state && !disturbed_labelled {
                disturbed_labelled = true;
                s.label("PNS, disturbed").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2))
                });
            } else if !state && !normal_labelled {
                normal_labelled = true;
                s.label("PNS").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2))
                });
            }
        }
        i = j;
    }
    if let Some((e, n)) = &d.gnss {
        let fixes: Vec<(f64, f64)> = e
            .iter()
            .zip(n)
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .map(|(a, b)| (*a, *b))
            .collect();
        if !fixes.is_empty() {
            chart
                .draw_series(
                    fixes
                        .iter()
                        .map(|p| Cross::new(*p, 4, RGBColor(0, 150, 0).stroke_width(1))),
                )
                .map_err(err)?
                .label("GNSS fix")
                .legend(|(x, y)| Cross::new((x + 10, y), 4, RGBColor(0, 150, 0)));
        }
    }
    if let (Some(e), Some(nn)) = (d.east_m.first(), d.north_m.first())
        && e.is_finite()
        && nn.is_finite()
    {
        chart
            .draw_series(std::iter::once(Circle::new((*e, *nn), 5, BLACK.filled())))
            .map_err(err)?
            .label("start")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    }
    legend(&mut chart, 16, SeriesLabelPosition::UpperLeft)?;
    root.present().map_err(err)
}

/// A curve of a time panel: label, colour, time, value, and the jump above
/// which the line breaks (azimuths wrapping at 0/360°).
type Curve<'a> = (&'a str, RGBColor, &'a [f64], &'a [f64], Option<f64>);

/// One time panel: curves, disturbed spans shaded.
struct Panel<'a> {
    title: &'a str,
    y_desc: &'a str,
    curves: Vec<Curve<'a>>,
    band: Option<(&'a [f64], Vec<f64>, Vec<f64>)>,
    fixed_y: Option<(f64, f64)>,
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel<'_>,
    t_range: (f64, f64),
    disturbed: &[(f64, f64)],
    note: Option<&str>,
) -> DrawResult {
    let mut ys: Vec<&[f64]> = p.curves.iter().map(|c| c.3).collect();
    if let Some((_, lo, hi)) = &p.band {
        ys.push(lo);
        ys.push(hi);
    }
    let (y0, y1) = p.fixed_y.unwrap_or_else(|| range(ys, 0.05));
    let mut chart = ChartBuilder::on(area)
        .caption(p.title, ("sans-serif", 20))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(t_range.0..t_range.1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(p.y_desc)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let shade = RED.mix(0.12);
    chart
        .draw_series(
            disturbed
                .iter()
                .map(|(a, b)| Rectangle::new([(*a, y0), (*b, y1)], shade.filled())),
        )
        .map_err(err)?;
    if let Some((t, lo, hi)) = &p.band {
        for (run_lo, run_hi) in runs(t, lo, None).into_iter().zip(runs(t, hi, None)) {
            let mut poly = run_lo;
            poly.extend(run_hi.into_iter().rev());
            chart
                .draw_series(std::iter::once(Polygon::new(poly, BLUE.mix(0.15))))
                .map_err(err)?;
        }
    }
    for (label, color, t, y, wrap) in &p.curves {
        for (i, run) in runs(t, y, *wrap).into_iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(run, color.stroke_width(2)))
                .map_err(err)?;
            if i == 0 {
                let c = *color;
                s.label(*label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
    }
    if let Some(note) = note {
        chart
            .draw_series(std::iter::once(Text::new(
                note.to_owned(),
                (t_range.0 + 0.02 * (t_range.1 - t_range.0), (y0 + y1) / 2.0),
                ("sans-serif", 18),
            )))
            .map_err(err)?;
    }
    if !p.curves.is_empty() {
        legend(&mut chart, 14, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

fn draw_time<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, d: &RunData) -> DrawResult {
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((4, 1));
    let heading = d.heading.as_ref();
    let h_t = heading.map(|h| h.f64s_or_nan("t_s"));
    let h_az = heading.map(|h| h.f64s_or_nan("azimuth_deg"));
    let h_compass = heading.map(|h| h.f64s_or_nan("compass_azimuth_deg"));
    let h_bias = heading.map(|h| h.f64s_or_nan("gyro_bias_dps"));
    let h_bias_sigma = heading.map(|h| h.f64s_or_nan("gyro_bias_sigma_dps"));
    let h_disturbed: Option<Vec<bool>> = heading.map(|h| {
        h.f64s_or_nan("disturbed")
            .iter()
            .map(|v| *v > 0.5)
            .collect()
    });
    let truth_t = d.truth.as_ref().map(|t| t.f64s_or_nan("t_s"));
    let truth_heading = d.truth.as_ref().filter(|t| t.has("heading_deg")).map(|t| {
        t.f64s_or_nan("heading_deg")
            .iter()
            .map(|h| h.rem_euclid(360.0))
            .collect::<Vec<f64>>()
    });

    let mut ts: Vec<&[f64]> = vec![&d.t_s];
    if let Some(t) = &h_t {
        ts.push(t);
    }
    let t_range = range(ts, 0.0);
    let disturbed = match (&h_t, &h_disturbed) {
        (Some(t), Some(f)) => spans(t, f),
        _ => spans(&d.t_s, &d.disturbed),
    };

    // Azimuth.
    let mut curves: Vec<Curve<'_>> = Vec::new();
    if let (Some(t), Some(c)) = (&h_t, &h_compass) {
        curves.push(("compass", RGBColor(0, 150, 0), t, c, Some(180.0)));
    }
    match (&h_t, &h_az) {
        (Some(t), Some(a)) => curves.push(("fused", BLUE, t, a, Some(180.0))),
        _ => curves.push((
            "azimuth of walk (per step)",
            BLUE,
            &d.t_s,
            &d.azimuth_deg,
            Some(180.0),
        )),
    }
    if let (Some(t), Some(h)) = (&truth_t, &truth_heading) {
        curves.push(("truth", BLACK, t, h, Some(180.0)));
    }
    let a = areas.first().ok_or("no drawing area")?;
    draw_panel(
        a,
        &Panel {
            title: "Azimuth (disturbed field shaded)",
            y_desc: "azimuth (°)",
            curves,
            band: None,
            fixed_y: Some((0.0, 360.0)),
        },
        t_range,
        &disturbed,
        None,
    )?;

    // Gyro bias.
    let a = areas.get(1).ok_or("no drawing area")?;
    match (&h_t, &h_bias, &h_bias_sigma) {
        (Some(t), Some(b), Some(s)) => {
            let lo: Vec<f64> = b.iter().zip(s).map(|(b, s)| b - s).collect();
            let hi: Vec<f64> = b.iter().zip(s).map(|(b, s)| b + s).collect();
            // The ±1σ band can start huge (initial bias sigma): bound the view by the estimate.
            let (y0, y1) = range([b.as_slice()], 0.5);
            draw_panel(
                a,
                &Panel {
                    title: "Gyro bias (±1σ band)",
                    y_desc: "bias (°/s)",
                    curves: vec![("gyro bias", RGBColor(150, 0, 150), t, b, None)],
                    band: Some((t, lo, hi)),
                    fixed_y: Some((y0, y1)),
                },
                t_range,
                &disturbed,
                None,
            )?;
        }
        _ => draw_panel(
            a,
            &Panel {
                title: "Gyro bias",
                y_desc: "bias (°/s)",
                curves: Vec::new(),
                band: None,
                fixed_y: Some((-1.0, 1.0)),
            },
            t_range,
            &disturbed,
            Some("no heading.csv in this directory: run with `pns run --plot`"),
        )?,
    }

    // Reliability indicators.
    let a = areas.get(2).ok_or("no drawing area")?;
    draw_panel(
        a,
        &Panel {
            title: "Reliability indicators (per step)",
            y_desc: "%",
            curves: vec![
                ("planimetric", BLUE, &d.t_s, &d.reliability_plan_pct, None),
                (
                    "altimetric",
                    RGBColor(0, 150, 0),
                    &d.t_s,
                    &d.reliability_alt_pct,
                    None,
                ),
                (
                    "redundancy",
                    RGBColor(200, 120, 0),
                    &d.t_s,
                    &d.redundancy_pct,
                    None,
                ),
            ],
            band: None,
            fixed_y: Some((0.0, 105.0)),
        },
        t_range,
        &disturbed,
        None,
    )?;

    // External reliability and position sigma.
    let sigma: Vec<f64> = d
        .sigma_east_m
        .iter()
        .zip(&d.sigma_north_m)
        .map(|(e, n)| e.hypot(*n))
        .collect();
    let a = areas.get(3).ok_or("no drawing area")?;
    draw_panel(
        a,
        &Panel {
            title: "External reliability and horizontal sigma (per step)",
            y_desc: "m",
            curves: vec![
                (
                    "external reliability",
                    RED,
                    &d.t_s,
                    &d.external_reliability_m,
                    None,
                ),
                ("horizontal sigma", BLUE, &d.t_s, &sigma, None),
            ],
            band: None,
            fixed_y: None,
        },
        t_range,
        &disturbed,
        None,
    )?;
    root.present().map_err(err)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    #[test]
    fn a_circle_covariance_gives_a_circle() {
        let pts = ellipse(1.0, 2.0, 3.0, 3.0, 0.0);
        for (x, y) in pts {
            assert!(((x - 1.0).hypot(y - 2.0) - 3.0).abs() < 1e-9);
        }
    }

    #[test]
    fn a_correlated_covariance_tilts_the_ellipse_along_the_diagonal() {
        // Var 5 along (1,1)/√2 and 1 across: cov [[3, 2], [2, 3]].
        let pts = ellipse(0.0, 0.0, 3f64.sqrt(), 3f64.sqrt(), 2.0);
        let far = pts.iter().map(|(x, y)| x.hypot(*y)).fold(0.0f64, f64::max);
        assert!((far - 5f64.sqrt()).abs() < 1e-3, "{far}");
        let (x, y) = pts[0];
        assert!(
            (x - y).abs() < 1e-9 && x > 0.0,
            "major axis on the diagonal: {x} {y}"
        );
    }

    #[test]
    fn azimuth_runs_break_at_the_wrap() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let a = [350.0, 355.0, 2.0, 5.0, f64::NAN];
        let r = runs(&t, &a, Some(180.0));
        assert_eq!(
            r,
            vec![
                vec![(0.0, 350.0), (1.0, 355.0)],
                vec![(2.0, 2.0), (3.0, 5.0)]
            ]
        );
    }

    #[test]
    fn spans_cover_each_disturbed_stretch() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let f = [false, true, true, false, true, true];
        assert_eq!(spans(&t, &f), vec![(1.0, 3.0), (4.0, 5.0)]);
    }
}
