//! Optional outputs of a run for plots and analysis (`pns run --plot`):
//! `heading.csv` (the fused heading over time, thinned), `gnss.csv`
//! (every fix navigation received, in its E/N frame) and `covariance.csv`
//! (per step, the E/N covariance for sigma ellipses). `track.csv` stays
//! the contract; these only add what it does not carry.

use pns_acquisition_core::csv_v1::format_ns_as_seconds;
use pns_msgs::{Gnss, Heading, Nav, aiding_status, heading_flags, heading_mode};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// File name of the heading over time.
pub const HEADING_FILE: &str = "heading.csv";
/// File name of the GNSS fixes.
pub const GNSS_FILE: &str = "gnss.csv";
/// The `heading.csv` header.
pub const HEADING_HEADER: &str = "t_s,azimuth_deg,sigma_azimuth_deg,compass_azimuth_deg,compass_sigma_deg,gyro_azimuth_deg,gyro_sigma_deg,gyro_bias_dps,gyro_bias_sigma_dps,pitch_deg,roll_deg,field_norm_ut,field_rms_ut,since_bias_update_s,redundancy_pct,mode,disturbed";
/// The `gnss.csv` header.
pub const GNSS_HEADER: &str = "t_s,lat_deg,lon_deg,east_m,north_m,hacc_m,valid";
/// File name of the per-step covariance.
pub const COVARIANCE_FILE: &str = "covariance.csv";
/// The `covariance.csv` header.
pub const COVARIANCE_HEADER: &str =
    "t_s,east_m,north_m,sigma_east_m,sigma_north_m,cov_east_north_m2";

/// Creates `dir/name` (its path in the error) and writes its header line.
fn create(dir: &Path, name: &str, header: &str) -> std::io::Result<BufWriter<File>> {
    let path = dir.join(name);
    let mut out = crate::output::create_file(&path)
        .map(BufWriter::new)
        .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
    writeln!(out, "{header}")?;
    Ok(out)
}

/// Writes `heading.csv`: one row per `period_ns` of sensor time, plus one
/// whenever the mode or the disturbed flag changes (segment edges exact).
pub struct HeadingWriter {
    out: BufWriter<File>,
    period_ns: u64,
    next_ns: Option<u64>,
    last_state: Option<(u32, bool)>,
    line: String,
}

impl HeadingWriter {
    /// Creates `dir/heading.csv`.
    pub fn create(dir: &Path, period_ns: u64) -> std::io::Result<Self> {
        let out = create(dir, HEADING_FILE, HEADING_HEADER)?;
        Ok(Self {
            out,
            period_ns: period_ns.max(1),
            next_ns: None,
            last_state: None,
            line: String::with_capacity(256),
        })
    }

    /// Takes one heading sample (end-of-stream markers are ignored).
    pub fn write(&mut self, h: &Heading) -> std::io::Result<()> {
        if h.header.is_end_of_stream() {
            return Ok(());
        }
        let t = h.header.sensor_time_ns;
        let state = (h.mode, h.flags & heading_flags::DISTURBED != 0);
        let due = self.next_ns.is_none_or(|n| t >= n);
        if !due && self.last_state == Some(state) {
            return Ok(());
        }
        if due {
            self.next_ns = Some(t - t % self.period_ns + self.period_ns);
        }
        self.last_state = Some(state);
        use std::fmt::Write as _;
        let deg = f64::to_degrees;
        let line = &mut self.line;
        line.clear();
        line.push_str(&format_ns_as_seconds(t));
        for v in [
            deg(h.azimuth_rad),
            deg(h.sigma_azimuth_rad),
            deg(h.compass_azimuth_rad),
            deg(h.compass_sigma_rad),
            deg(h.gyro_azimuth_rad),
            deg(h.gyro_sigma_rad),
            deg(h.gyro_bias_radps),
            deg(h.gyro_bias_sigma_radps),
            deg(h.pitch_rad),
            deg(h.roll_rad),
            h.field_norm_ut,
            h.field_rms_ut,
            h.since_bias_update_s,
            h.redundancy_pct,
        ] {
            if v.is_finite() {
                let _ = write!(line, ",{v:.5}");
            } else {
                line.push(',');
            }
        }
        let _ = writeln!(
            line,
            ",{},{}",
            heading_mode::name(h.mode),
            u8::from(state.1)
        );
        self.out.write_all(line.as_bytes())
    }

    /// Flushes.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Writes `gnss.csv`: every fix, with its E/N in the navigation frame
/// (empty without a reference point).
pub struct GnssWriter {
    out: BufWriter<File>,
}

impl GnssWriter {
    /// Creates `dir/gnss.csv`.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let out = create(dir, GNSS_FILE, GNSS_HEADER)?;
        Ok(Self { out })
    }

    /// Takes one fix; `east_north`: its position in the navigation frame.
    pub fn write(&mut self, g: &Gnss, east_north: Option<(f64, f64)>) -> std::io::Result<()> {
        if g.header.is_end_of_stream() {
            return Ok(());
        }
        let (e, n) = match east_north {
            Some((e, n)) if e.is_finite() && n.is_finite() => {
                (format!("{e:.3}"), format!("{n:.3}"))
            }
            _ => (String::new(), String::new()),
        };
        writeln!(
            self.out,
            "{},{:.9},{:.9},{e},{n},{:.2},{}",
            format_ns_as_seconds(g.header.sensor_time_ns),
            g.lat_deg,
            g.lon_deg,
            g.hacc_m,
            u8::from(g.status & aiding_status::INVALID == 0)
        )
    }

    /// Flushes.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Writes `covariance.csv`: one row per step, like `track.csv`.
pub struct CovarianceWriter {
    out: BufWriter<File>,
}

impl CovarianceWriter {
    /// Creates `dir/covariance.csv`.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let out = create(dir, COVARIANCE_FILE, COVARIANCE_HEADER)?;
        Ok(Self { out })
    }

    /// Takes one step's solution.
    pub fn write(&mut self, n: &Nav) -> std::io::Result<()> {
        if n.header.is_end_of_stream() {
            return Ok(());
        }
        writeln!(
            self.out,
            "{},{:.3},{:.3},{:.4},{:.4},{:.5}",
            format_ns_as_seconds(n.header.sensor_time_ns),
            n.east_m,
            n.north_m,
            n.sigma_east_m,
            n.sigma_north_m,
            n.cov_east_north_m2
        )
    }

    /// Flushes.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;
    use pns_msgs::Header;

    fn heading(t_ns: u64, mode: u32, flags: u32) -> Heading {
        Heading {
            header: Header {
                sensor_time_ns: t_ns,
                ..Header::default()
            },
            azimuth_rad: 1.0,
            gyro_bias_radps: 0.001,
            mode,
            flags,
            ..Heading::default()
        }
    }

    #[test]
    fn heading_is_thinned_but_keeps_every_change_of_state() {
        let dir = std::env::temp_dir().join(format!("pns-extras-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = HeadingWriter::create(&dir, 100_000_000).unwrap();
        // 1 s at 100 Hz, disturbed from 0.505 s to 0.705 s.
        for i in 0..100u64 {
            let t = i * 10_000_000;
            let disturbed = (51..71).contains(&i);
            let flags = if disturbed {
                heading_flags::DISTURBED
            } else {
                0
            };
            w.write(&heading(t, heading_mode::COMPASS, flags)).unwrap();
        }
        w.finish().unwrap();
        let text = std::fs::read_to_string(dir.join(HEADING_FILE)).unwrap();
        let rows: Vec<&str> = text.lines().skip(1).collect();
        assert_eq!(text.lines().next().unwrap(), HEADING_HEADER);
        // 10 thinned rows + the two edges of the disturbance.
        assert_eq!(rows.len(), 12, "{text}");
        assert!(
            rows.iter()
                .any(|r| r.starts_with("0.51,") && r.ends_with(",1"))
        );
        assert!(
            rows.iter()
                .any(|r| r.starts_with("0.71,") && r.ends_with(",0"))
        );
        let fields: Vec<&str> = rows[0].split(',').collect();
        assert_eq!(fields.len(), HEADING_HEADER.split(',').count());
        assert!((fields[1].parse::<f64>().unwrap() - 57.29578).abs() < 1e-4);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
