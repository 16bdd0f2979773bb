//! `track.csv` and `track.geojson`, written step by step.

use pns_acquisition_core::csv_v1::format_ns_as_seconds;
use pns_msgs::{Nav, heading_mode, nav_flags};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// The `track.csv` header (the contract).
pub const TRACK_HEADER: &str = "t_s,east_m,north_m,up_m,lat_deg,lon_deg,alt_m,azimuth_deg,sigma_azimuth_deg,sigma_east_m,sigma_north_m,steps,distance_m,mode,disturbed,redundancy_pct,reliability_plan_pct,reliability_alt_pct,external_reliability_m,health_flags";

/// Appends `v` with `decimals` decimals and a comma, without the sign of a
/// zero: −0.0, and a value within half the last decimal of zero on the
/// negative side, print as "0.000", not "-0.000" (a track's bytes would
/// otherwise depend on a platform's last bit of rounding).
fn push_fixed(line: &mut String, v: f64, decimals: usize) {
    use std::fmt::Write as _;
    let start = line.len();
    let _ = write!(line, "{v:.decimals$}");
    let printed = line.get(start..).unwrap_or_default();
    if printed.starts_with('-') && printed.bytes().skip(1).all(|b| b == b'0' || b == b'.') {
        line.remove(start);
    }
    line.push(',');
}

/// A GeoJSON position.
#[derive(Debug, Clone, Copy)]
struct GeoPoint {
    lon_deg: f64,
    lat_deg: f64,
    alt_m: f64,
}

/// Writes `track.csv` and `track.geojson` into a directory.
pub struct TrackWriter {
    csv: BufWriter<File>,
    geojson: BufWriter<File>,
    with_coordinates: bool,
    points: u64,
    first: Option<GeoPoint>,
    last: Option<GeoPoint>,
    line: String,
}

fn create(dir: &Path, name: &str) -> std::io::Result<BufWriter<File>> {
    let path = dir.join(name);
    crate::output::create_file(&path)
        .map(BufWriter::new)
        .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))
}

impl TrackWriter {
    /// Creates both files in `dir` (which must exist). `geodetic`: the
    /// track has latitude and longitude (a reference point is known);
    /// without, the GeoJSON carries no geometry.
    pub fn create(dir: &Path, geodetic: bool) -> std::io::Result<Self> {
        let mut csv = create(dir, "track.csv")?;
        writeln!(csv, "{TRACK_HEADER}")?;
        let mut geojson = create(dir, "track.geojson")?;
        write!(
            geojson,
            "{{\"type\":\"FeatureCollection\",\"features\":[{{\"type\":\"Feature\",\"properties\":{{\"name\":\"pns track\"{}}},\"geometry\":",
            if geodetic {
                ""
            } else {
                ",\"note\":\"no reference position: the track is in track.csv east_m/north_m only\""
            }
        )?;
        if geodetic {
            write!(geojson, "{{\"type\":\"LineString\",\"coordinates\":[")?;
        } else {
            write!(geojson, "null")?;
        }
        Ok(Self {
            csv,
            geojson,
            with_coordinates: geodetic,
            points: 0,
            first: None,
            last: None,
            line: String::with_capacity(256),
        })
    }

    /// Carries on a track a previous navigation process was writing in
    /// `dir` (a restart): the complete rows of its `track.csv` stay and new
    /// ones follow; `track.geojson` is rebuilt from them. Without a previous
    /// track, as [`TrackWriter::create`].
    pub fn resume(dir: &Path, geodetic: bool) -> std::io::Result<Self> {
        let path = dir.join("track.csv");
        let annotate =
            |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
        let text = match std::fs::read_to_string(&path) {
            Ok(text) if text.starts_with(TRACK_HEADER) => text,
            Ok(_) | Err(_) => return Self::create(dir, geodetic),
        };
        // A process killed mid-line leaves a partial row: drop it. The
        // header is written again by `create`.
        let complete = text.rfind('\n').map_or("", |end| &text[..=end]);
        let rows = complete.split_once('\n').map_or("", |(_, rows)| rows);
        let mut writer = Self::create(dir, geodetic)?;
        writer.csv.write_all(rows.as_bytes()).map_err(annotate)?;
        for row in rows.lines() {
            let fields: Vec<&str> = row.split(',').collect();
            let number = |k: usize| fields.get(k).and_then(|v| v.parse::<f64>().ok());
            if let (Some(lat), Some(lon), Some(alt)) = (number(4), number(5), number(6)) {
                writer.point(GeoPoint {
                    lon_deg: lon,
                    lat_deg: lat,
                    alt_m: alt,
                })?;
            }
        }
        writer.csv.flush().map_err(annotate)?;
        Ok(writer)
    }

    fn point(&mut self, point: GeoPoint) -> std::io::Result<()> {
        if !self.with_coordinates {
            return Ok(());
        }
        let separator = if self.points == 0 { "" } else { "," };
        write!(
            self.geojson,
            "{separator}[{:.8},{:.8},{:.3}]",
            point.lon_deg, point.lat_deg, point.alt_m
        )?;
        self.points += 1;
        self.first.get_or_insert(point);
        self.last = Some(point);
        Ok(())
    }

    /// Appends one step's solution. Each row reaches the file at once (a
    /// row or two a second): a process killed mid-walk loses no step.
    pub fn write(&mut self, nav: &Nav) -> std::io::Result<()> {
        use std::fmt::Write as _;
        let geodetic = nav.flags & nav_flags::LATLON_VALID != 0;
        let line = &mut self.line;
        line.clear();
        line.push_str(&format_ns_as_seconds(nav.header.sensor_time_ns));
        line.push(',');
        for v in [nav.east_m, nav.north_m, nav.up_m] {
            push_fixed(line, v, 3);
        }
        if geodetic {
            push_fixed(line, nav.lat_deg, 8);
            push_fixed(line, nav.lon_deg, 8);
            push_fixed(line, nav.alt_m, 3);
        } else {
            line.push_str(",,,");
        }
        for v in [
            nav.azimuth_rad.to_degrees(),
            nav.sigma_azimuth_rad.to_degrees(),
            nav.sigma_east_m,
            nav.sigma_north_m,
        ] {
            push_fixed(line, v, 3);
        }
        let _ = write!(line, "{},", nav.steps);
        push_fixed(line, nav.distance_m, 3);
        let _ = write!(
            line,
            "{},{},",
            heading_mode::name(nav.mode),
            u8::from(nav.flags & nav_flags::DISTURBED != 0)
        );
        for v in [
            nav.redundancy_pct,
            nav.reliability_plan_pct,
            nav.reliability_alt_pct,
        ] {
            push_fixed(line, v, 1);
        }
        push_fixed(line, nav.external_reliability_m, 3);
        let _ = writeln!(line, "{}", nav.health_flags);
        self.csv.write_all(line.as_bytes())?;
        self.csv.flush()?;
        if geodetic {
            self.point(GeoPoint {
                lon_deg: nav.lon_deg,
                lat_deg: nav.lat_deg,
                alt_m: nav.alt_m,
            })?;
        }
        Ok(())
    }

    /// Closes the GeoJSON (start and end points added) and flushes both files.
    pub fn finish(mut self) -> std::io::Result<()> {
        if self.with_coordinates {
            write!(self.geojson, "]}}}}")?;
            for (name, point) in [("start", self.first), ("end", self.last)] {
                if let Some(GeoPoint {
                    lon_deg: lon,
                    lat_deg: lat,
                    alt_m: alt,
                }) = point
                {
                    write!(
                        self.geojson,
                        ",{{\"type\":\"Feature\",\"properties\":{{\"name\":\"{name}\"}},\"geometry\":{{\"type\":\"Point\",\"coordinates\":[{lon:.8},{lat:.8},{alt:.3}]}}}}"
                    )?;
                }
            }
        } else {
            write!(self.geojson, "}}")?;
        }
        writeln!(self.geojson, "]}}")?;
        self.geojson.flush()?;
        self.csv.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pns_msgs::Header;

    fn nav(k: u64, geodetic: bool) -> Nav {
        Nav {
            header: Header {
                sensor_time_ns: 1_000_000_000 + k * 550_000_000,
                ..Header::default()
            },
            steps: k + 1,
            east_m: k as f64 * 0.7,
            north_m: -(k as f64) * 0.1,
            lat_deg: 46.5 + k as f64 * 1e-6,
            lon_deg: 6.5,
            alt_m: 400.0,
            azimuth_rad: 1.5,
            sigma_azimuth_rad: 0.05,
            distance_m: (k + 1) as f64 * 0.75,
            mode: heading_mode::COMPASS,
            flags: if geodetic { nav_flags::LATLON_VALID } else { 0 } | nav_flags::DISTURBED,
            redundancy_pct: 50.0,
            health_flags: 2,
            ..Nav::default()
        }
    }

    fn geojson(dir: &std::path::Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("track.geojson")).unwrap()).unwrap()
    }

    /// A fresh directory with a `track.csv` of three steps (with a
    /// reference point), the writer still open.
    fn three_steps(name: &str) -> (std::path::PathBuf, TrackWriter) {
        let dir = temp_dir(name);
        let mut w = TrackWriter::create(&dir, true).unwrap();
        for k in 0..3 {
            w.write(&nav(k, true)).unwrap();
        }
        (dir, w)
    }

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("pns-formats-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_resumed_track_keeps_the_complete_rows_and_rebuilds_the_geojson() {
        let (dir, w) = three_steps("resume");
        // Killed: no finish, and half a row at the end.
        drop(w);
        let path = dir.join("track.csv");
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("2.65,1.4");
        std::fs::write(&path, text).unwrap();
        let mut w = TrackWriter::resume(&dir, true).unwrap();
        w.write(&nav(3, true)).unwrap();
        w.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows.len(), 5, "{text}");
        assert!(rows[3].starts_with("2.1,1.400,"), "{}", rows[3]);
        assert!(rows[4].starts_with("2.65,2.100,"), "{}", rows[4]);
        let geojson = geojson(&dir);
        let line = &geojson["features"][0]["geometry"]["coordinates"];
        assert_eq!(line.as_array().unwrap().len(), 4);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn track_csv_has_the_contract_header_and_one_row_per_step() {
        let (dir, w) = three_steps("csv");
        w.finish().unwrap();
        let text = std::fs::read_to_string(dir.join("track.csv")).unwrap();
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(header.join(","), TRACK_HEADER);
        let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 3);
        assert_eq!(&rows[1][0], "1.55");
        assert_eq!(&rows[1][1], "0.700");
        assert_eq!(&rows[1][13], "compass");
        assert_eq!(&rows[1][14], "1");
        assert_eq!(&rows[1][19], "2");
        let geojson = geojson(&dir);
        let features = geojson["features"].as_array().unwrap();
        assert_eq!(features.len(), 3);
        assert_eq!(
            features[0]["geometry"]["coordinates"]
                .as_array()
                .unwrap()
                .len(),
            3
        );
        assert_eq!(features[2]["properties"]["name"], "end");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn without_a_reference_lat_lon_are_empty_and_geojson_has_no_geometry() {
        let dir = temp_dir("local");
        let mut w = TrackWriter::create(&dir, false).unwrap();
        w.write(&nav(0, false)).unwrap();
        w.finish().unwrap();
        let text = std::fs::read_to_string(dir.join("track.csv")).unwrap();
        let row = text.lines().nth(1).unwrap();
        assert!(row.contains(",0.000,0.000,0.000,,,,"), "{row}");
        let geojson = geojson(&dir);
        assert!(geojson["features"][0]["geometry"].is_null());
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_value_that_rounds_to_zero_prints_unsigned_and_a_negative_one_keeps_its_sign() {
        let mut line = String::new();
        for v in [-1e-9, -0.0, -0.0004, -0.0006, 0.0004, -12.5] {
            push_fixed(&mut line, v, 3);
        }
        assert_eq!(line, "0.000,0.000,0.000,-0.001,0.000,-12.500,");
        line.clear();
        push_fixed(&mut line, -3e-10, 8);
        push_fixed(&mut line, -0.04, 1);
        assert_eq!(line, "0.00000000,0.0,");
    }
}
