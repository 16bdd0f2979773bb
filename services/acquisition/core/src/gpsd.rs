//! gpsd's JSON protocol, the standard Linux GNSS daemon: the command that
//! starts the report stream, and TPV (time-position-velocity) reports
//! turned into fixes.
//!
//! A client sends [`WATCH`] once connected; gpsd then sends one JSON object
//! per line (`VERSION`, `DEVICES`, `WATCH`, then `TPV`, `SKY`, ...).
//! [`Decoder::push`] takes one line. It parses into borrowed fields only and
//! ignores everything else, so a report costs no allocation. gpsd may send
//! several TPVs for one epoch as sentences arrive; one with the time of
//! the previous fix is a new fix only when its mode improved (2D → 3D).
//!
//! Accuracy (PNS wants 1-sigma): the receiver's own pseudorange statistics
//! when gpsd relays them (`GST`: latitude and longitude standard
//! deviations, of this epoch or the one before); otherwise gpsd's `eph`
//! (or `epx`/`epy`) and `epv`, which gpsd computes as DOP × a 95 % UERE
//! and so are halved (95 % ≈ 2 DRMS). Altitude: `altHAE` (above the WGS84
//! ellipsoid, like lat/lon) when present, else `alt`, else `altMSL`.

use crate::sample::GnssFix;
use serde::Deserialize;
use std::fmt;

/// Sent once after connecting: report in JSON from every device.
pub const WATCH: &str = "?WATCH={\"enable\":true,\"json\":true}\n";

/// gpsd's usual TCP port.
pub const DEFAULT_PORT: u16 = 2947;

#[derive(Deserialize)]
struct Report<'a> {
    #[serde(borrow)]
    class: &'a str,
    #[serde(borrow, default)]
    time: Option<&'a str>,
    #[serde(default)]
    mode: Option<u8>,
    #[serde(default)]
    lat: Option<f64>,
    #[serde(default)]
    lon: Option<f64>,
    #[serde(default, rename = "altHAE")]
    alt_hae: Option<f64>,
    #[serde(default)]
    alt: Option<f64>,
    #[serde(default, rename = "altMSL")]
    alt_msl: Option<f64>,
    #[serde(default)]
    eph: Option<f64>,
    #[serde(default)]
    epx: Option<f64>,
    #[serde(default)]
    epy: Option<f64>,
    #[serde(default)]
    epv: Option<f64>,
    #[serde(default)]
    speed: Option<f64>,
    #[serde(default)]
    track: Option<f64>,
    #[serde(default, rename = "uSat")]
    used_satellites: Option<u32>,
}

/// gpsd's GST report (same keys as TPV's position, different meaning).
#[derive(Deserialize)]
struct Gst<'a> {
    #[serde(borrow, default)]
    time: Option<&'a str>,
    #[serde(default)]
    lat: Option<f64>,
    #[serde(default)]
    lon: Option<f64>,
    #[serde(default)]
    alt: Option<f64>,
}

/// Seconds of the day in an ISO 8601 time (`2026-03-01T10:00:07.000Z`).
fn seconds_of_day(time: &str) -> Option<f64> {
    let clock = time.split_once('T')?.1.trim_end_matches('Z');
    let mut parts = clock.splitn(3, ':');
    let h: f64 = parts.next()?.parse().ok()?;
    let m: f64 = parts.next()?.parse().ok()?;
    let s: f64 = parts.next()?.parse().ok()?;
    Some(h * 3600.0 + m * 60.0 + s)
}

/// How far (s) a GST may be from a TPV and still describe its accuracy.
const GST_TOLERANCE_S: f64 = 1.5;
/// gpsd's DOP-based estimates are 95 % figures; this turns them into 1-sigma.
const GPSD_95_TO_SIGMA: f64 = 0.5;

#[derive(Debug, Clone, Copy)]
struct GstSigma {
    t_s: f64,
    horizontal_m: f64,
    vertical_m: f64,
}

/// A fix from one TPV report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsdFix {
    /// The fix (2D fixes have a NaN altitude).
    pub fix: GnssFix,
    /// Satellites used, from the latest SKY report (0 when unknown).
    pub satellites: u32,
}

/// What one line said.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A new fix.
    Fix(GpsdFix),
    /// A TPV without a usable fix (mode 0/1, or no position).
    NoFix,
    /// A TPV repeating the previous fix's time.
    Repeat,
    /// gpsd's greeting (`VERSION`): the connection is up.
    Version,
    /// Any other report.
    Other,
}

/// A line that is not a gpsd report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GpsdError(pub String);

impl fmt::Display for GpsdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "not a gpsd JSON report: {}", self.0)
    }
}

impl std::error::Error for GpsdError {}

/// Decodes the report stream of one connection.
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    last_time: [u8; 32],
    last_time_len: usize,
    last_mode: u8,
    satellites: u32,
    gst: Option<GstSigma>,
}

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

impl Decoder {
    /// A decoder for a fresh connection.
    pub fn new() -> Self {
        Self::default()
    }

    fn repeats_last(&self, time: &str) -> bool {
        self.last_time
            .get(..self.last_time_len)
            .is_some_and(|last| last == time.as_bytes())
    }

    fn remember(&mut self, time: &str) {
        let bytes = time.as_bytes();
        let n = bytes.len().min(self.last_time.len());
        if let (Some(dst), Some(src)) = (self.last_time.get_mut(..n), bytes.get(..n)) {
            dst.copy_from_slice(src);
        }
        self.last_time_len = n;
    }

    /// Takes one line of the stream (line ending optional).
    pub fn push(&mut self, line: &[u8]) -> Result<Event, GpsdError> {
        let line = line.trim_ascii();
        if line.is_empty() {
            return Ok(Event::Other);
        }
        let report: Report<'_> =
            serde_json::from_slice(line).map_err(|e| GpsdError(e.to_string()))?;
        match report.class {
            "VERSION" => Ok(Event::Version),
            "GST" => {
                let gst: Gst<'_> =
                    serde_json::from_slice(line).map_err(|e| GpsdError(e.to_string()))?;
                self.gst = match (
                    gst.time.and_then(seconds_of_day),
                    finite(gst.lat),
                    finite(gst.lon),
                ) {
                    (Some(t_s), Some(lat), Some(lon)) => Some(GstSigma {
                        t_s,
                        horizontal_m: lat.hypot(lon),
                        vertical_m: finite(gst.alt).unwrap_or(f64::NAN),
                    }),
                    _ => None,
                };
                Ok(Event::Other)
            }
            "SKY" => {
                if let Some(n) = report.used_satellites {
                    self.satellites = n;
                }
                Ok(Event::Other)
            }
            "TPV" => Ok(self.tpv(&report)),
            _ => Ok(Event::Other),
        }
    }

    /// A TPV report: a fix, a repeat of the last epoch, or no fix.
    fn tpv(&mut self, report: &Report<'_>) -> Event {
        let mode = report.mode.unwrap_or(0);
        let (Some(lat), Some(lon)) = (finite(report.lat), finite(report.lon)) else {
            return Event::NoFix;
        };
        if mode < 2 {
            return Event::NoFix;
        }
        if let Some(time) = report.time {
            if self.repeats_last(time) && mode <= self.last_mode {
                return Event::Repeat;
            }
            self.remember(time);
        }
        self.last_mode = mode;
        let gst = self.gst.filter(|g| {
            report
                .time
                .and_then(seconds_of_day)
                .is_some_and(|t| (t - g.t_s).abs() <= GST_TOLERANCE_S)
        });
        let alt = if mode >= 3 {
            finite(report.alt_hae)
                .or(finite(report.alt))
                .or(finite(report.alt_msl))
                .unwrap_or(f64::NAN)
        } else {
            f64::NAN
        };
        let hacc = gst.map(|g| g.horizontal_m).unwrap_or_else(|| {
            finite(report.eph)
                .or_else(|| Some(finite(report.epx)?.hypot(finite(report.epy)?)))
                .map_or(f64::NAN, |e| e * GPSD_95_TO_SIGMA)
        });
        let vacc = gst
            .map(|g| g.vertical_m)
            .filter(|v| v.is_finite())
            .or_else(|| finite(report.epv).map(|e| e * GPSD_95_TO_SIGMA))
            .unwrap_or(f64::NAN);
        Event::Fix(GpsdFix {
            fix: GnssFix {
                speed_mps: finite(report.speed).unwrap_or(f64::NAN),
                course_deg: finite(report.track).unwrap_or(f64::NAN),
                ..GnssFix::reported(lat, lon, alt, hacc, vacc)
            },
            satellites: self.satellites,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;

    const TPV: &str = r#"{"class":"TPV","device":"/dev/ttyUSB0","mode":3,"time":"2026-03-01T10:00:01.000Z","ept":0.005,"lat":46.519100,"lon":6.566800,"altHAE":452.3,"altMSL":400.1,"alt":400.1,"epx":3.1,"epy":4.2,"epv":7.5,"eph":5.0,"track":90.5,"speed":1.4,"climb":0.0,"eps":0.3,"ecefx":4345000.1}"#;

    #[test]
    fn a_tpv_report_becomes_a_fix() {
        let mut d = Decoder::new();
        let Event::Fix(f) = d.push(TPV.as_bytes()).unwrap() else {
            panic!("no fix");
        };
        assert_eq!((f.fix.lat_deg, f.fix.lon_deg), (46.5191, 6.5668));
        assert_eq!(f.fix.alt_m, 452.3);
        // gpsd's 95 % figures, halved.
        assert_eq!((f.fix.hacc_m, f.fix.vacc_m), (2.5, 3.75));
        assert_eq!((f.fix.speed_mps, f.fix.course_deg), (1.4, 90.5));
        // The same epoch again is not a second fix.
        assert_eq!(d.push(TPV.as_bytes()).unwrap(), Event::Repeat);
    }

    #[test]
    fn a_better_mode_for_the_same_epoch_is_a_new_fix() {
        let mut d = Decoder::new();
        let two_d = r#"{"class":"TPV","mode":2,"time":"2026-03-01T10:00:01.000Z","lat":46.5191,"lon":6.5668,"eph":17.1}"#;
        assert!(matches!(d.push(two_d.as_bytes()).unwrap(), Event::Fix(_)));
        assert_eq!(d.push(two_d.as_bytes()).unwrap(), Event::Repeat);
        let Event::Fix(f) = d.push(TPV.as_bytes()).unwrap() else {
            panic!("the 3D fix of the same epoch was dropped");
        };
        assert_eq!(f.fix.alt_m, 452.3);
    }

    #[test]
    fn gst_standard_deviations_give_the_accuracy_of_the_next_fixes() {
        let mut d = Decoder::new();
        let gst = r#"{"class":"GST","device":"/dev/pts/1","time":"2026-03-01T10:00:00.000Z","rms":1.5,"major":3.0,"minor":2.0,"orient":45.0,"lat":2.4,"lon":1.8,"alt":4.0}"#;
        assert_eq!(d.push(gst.as_bytes()).unwrap(), Event::Other);
        let Event::Fix(f) = d.push(TPV.as_bytes()).unwrap() else {
            panic!("no fix");
        };
        assert!(
            (f.fix.hacc_m - 3.0).abs() < 1e-12 && f.fix.vacc_m == 4.0,
            "{f:?}"
        );
        // Ten seconds later the GST no longer describes the fix.
        let later = TPV.replace("10:00:01", "10:00:11");
        let Event::Fix(f) = d.push(later.as_bytes()).unwrap() else {
            panic!("no fix");
        };
        assert_eq!(f.fix.hacc_m, 2.5);
        assert_eq!(seconds_of_day("2026-03-01T10:00:07.500Z"), Some(36_007.5));
        assert_eq!(seconds_of_day("garbage"), None);
    }

    #[test]
    fn older_gpsd_reports_without_eph_use_epx_and_epy() {
        let line = r#"{"class":"TPV","mode":2,"time":"x","lat":1.0,"lon":2.0,"alt":3.0,"epx":3.0,"epy":4.0}"#;
        let Event::Fix(f) = Decoder::new().push(line.as_bytes()).unwrap() else {
            panic!("no fix");
        };
        assert_eq!(f.fix.hacc_m, 2.5);
        // A 2D fix has no altitude.
        assert!(f.fix.alt_m.is_nan() && f.fix.vacc_m.is_nan());
    }

    #[test]
    fn reports_without_a_fix_and_other_classes_are_not_fixes() {
        let mut d = Decoder::new();
        for (line, event) in [
            (r#"{"class":"TPV","mode":1,"time":"t"}"#, Event::NoFix),
            (
                r#"{"class":"TPV","mode":1,"lat":1.0,"lon":2.0}"#,
                Event::NoFix,
            ),
            (
                r#"{"class":"VERSION","release":"3.22","rev":"3.22","proto_major":3,"proto_minor":14}"#,
                Event::Version,
            ),
            (
                r#"{"class":"DEVICES","devices":[{"class":"DEVICE","path":"/dev/pts/3"}]}"#,
                Event::Other,
            ),
            ("", Event::Other),
        ] {
            assert_eq!(d.push(line.as_bytes()).unwrap(), event, "{line}");
        }
        assert!(d.push(b"{\"class\":").is_err());
        assert!(d.push(b"$GPGGA,1,2,3").is_err());
    }

    #[test]
    fn sky_reports_give_the_satellites_of_later_fixes() {
        let mut d = Decoder::new();
        d.push(br#"{"class":"SKY","nSat":12,"uSat":9,"satellites":[{"PRN":1,"used":true}]}"#)
            .unwrap();
        let Event::Fix(f) = d.push(TPV.as_bytes()).unwrap() else {
            panic!("no fix");
        };
        assert_eq!(f.satellites, 9);
    }

    #[test]
    fn the_watch_command_asks_for_json() {
        assert!(WATCH.starts_with("?WATCH={") && WATCH.ends_with("}\n"));
        let body: serde_json::Value = serde_json::from_str(&WATCH[7..]).unwrap();
        assert_eq!(body["enable"], true);
        assert_eq!(body["json"], true);
    }
}
