//! NMEA 0183 from a GNSS receiver read directly (the fallback when there is
//! no gpsd): the GGA, RMC, GSA and GST sentences of one epoch assembled into
//! a fix.
//!
//! Sentences are parsed by the `nmea` crate (checksum checked, no heap).
//! A fix is emitted on each GGA (position, altitude, satellites), taking
//! speed and course from the RMC, and accuracy from the GST, of the same
//! epoch or the one before (receivers send them in different orders;
//! accuracy and velocity change slowly). Without a GST, the horizontal
//! accuracy is HDOP × UERE. A receiver that sends no GGA gets its fixes
//! from RMC, without altitude, once a whole epoch passed without a GGA. Sentences PNS does not use are ignored; a
//! bad checksum or a garbled sentence is an error the caller counts.

use crate::sample::GnssFix;
use chrono::NaiveTime;
use nmea::sentences::{FixType, GgaData, GsaData, GstData, RmcData};
use nmea::{Error as NmeaCrateError, ParseResult};
use std::fmt;

/// Metres per second in a knot.
const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;
/// How far apart (ms) two sentences may be and still describe one epoch.
const EPOCH_TOLERANCE_MS: i64 = 1_000;

/// A fix assembled from one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NmeaFix {
    /// The fix (2D fixes have a NaN altitude).
    pub fix: GnssFix,
    /// Satellites used (0 when unknown).
    pub satellites: u32,
}

/// A sentence that could not be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NmeaError {
    /// The checksum does not match.
    Checksum {
        /// Computed over the sentence.
        calculated: u8,
        /// Written after `*`.
        found: u8,
    },
    /// Not NMEA, or a field does not parse.
    Malformed(String),
}

impl fmt::Display for NmeaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NmeaError::Checksum { calculated, found } => write!(
                f,
                "checksum {found:02X} does not match the sentence ({calculated:02X})"
            ),
            NmeaError::Malformed(why) => write!(f, "malformed sentence: {why}"),
        }
    }
}

impl std::error::Error for NmeaError {}

#[derive(Debug, Clone, Copy)]
struct Velocity {
    time: Option<NaiveTime>,
    speed_mps: f64,
    course_deg: f64,
}

#[derive(Debug, Clone, Copy)]
struct Dops {
    hdop: f64,
    vdop: f64,
    fix_3d: bool,
}

#[derive(Debug, Clone, Copy)]
struct Errors {
    time: Option<NaiveTime>,
    lat_sd_m: f64,
    lon_sd_m: f64,
    alt_sd_m: f64,
}

/// Assembles fixes from a stream of sentences.
#[derive(Debug, Clone)]
pub struct Assembler {
    uere_m: f64,
    velocity: Option<Velocity>,
    dops: Option<Dops>,
    errors: Option<Errors>,
    /// RMC epochs since the last GGA (RMC carries the fix only when GGA never comes).
    rmc_without_gga: u32,
    sentences: u64,
    rejected: u64,
}

fn same_epoch(a: Option<NaiveTime>, b: Option<NaiveTime>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => (a - b).num_milliseconds().abs() <= EPOCH_TOLERANCE_MS,
        _ => false,
    }
}

fn f(v: Option<f32>) -> f64 {
    v.map_or(f64::NAN, f64::from)
}

impl Assembler {
    /// An assembler; `uere_m` (user equivalent range error, 1-sigma, m)
    /// turns a DOP into an accuracy when the receiver sends no GST.
    pub fn new(uere_m: f64) -> Self {
        Self {
            uere_m,
            velocity: None,
            dops: None,
            errors: None,
            rmc_without_gga: 0,
            sentences: 0,
            rejected: 0,
        }
    }

    /// Sentences accepted so far.
    pub fn sentences(&self) -> u64 {
        self.sentences
    }

    /// Sentences rejected (checksum, garbled) so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Takes one line (`$GPGGA,...*hh`, line ending optional); returns the
    /// fix it completes, if any.
    pub fn push(&mut self, line: &str) -> Result<Option<NmeaFix>, NmeaError> {
        let line = line.trim();
        if line.is_empty() {
            return Ok(None);
        }
        let parsed = match nmea::parse_str(line) {
            Ok(p) => p,
            Err(NmeaCrateError::DisabledSentence | NmeaCrateError::Unsupported(_)) => {
                return Ok(None);
            }
            Err(NmeaCrateError::ChecksumMismatch { calculated, found }) => {
                self.rejected += 1;
                return Err(NmeaError::Checksum { calculated, found });
            }
            Err(e) => {
                self.rejected += 1;
                return Err(NmeaError::Malformed(format!("{e:?}")));
            }
        };
        self.sentences += 1;
        Ok(match parsed {
            ParseResult::GGA(gga) => {
                self.rmc_without_gga = 0;
                self.on_gga(&gga)
            }
            ParseResult::RMC(rmc) => self.on_rmc(&rmc),
            ParseResult::GSA(gsa) => {
                self.on_gsa(&gsa);
                None
            }
            ParseResult::GST(gst) => {
                self.on_gst(&gst);
                None
            }
            _ => None,
        })
    }

    fn on_gsa(&mut self, gsa: &GsaData) {
        use nmea::sentences::gsa::GsaMode2;
        self.dops = match gsa.mode2 {
            GsaMode2::NoFix => None,
            mode => Some(Dops {
                hdop: f(gsa.hdop),
                vdop: f(gsa.vdop),
                fix_3d: mode == GsaMode2::Fix3D,
            }),
        };
    }

    fn on_gst(&mut self, gst: &GstData) {
        self.errors = Some(Errors {
            time: gst.time,
            lat_sd_m: f(gst.lat_sd),
            lon_sd_m: f(gst.long_sd),
            alt_sd_m: f(gst.alt_sd),
        });
    }

    fn on_rmc(&mut self, rmc: &RmcData) -> Option<NmeaFix> {
        use nmea::sentences::rmc::RmcStatusOfFix;
        if rmc.status_of_fix == RmcStatusOfFix::Invalid {
            self.velocity = None;
            return None;
        }
        let velocity = Velocity {
            time: rmc.fix_time,
            speed_mps: f(rmc.speed_over_ground) * MPS_PER_KNOT,
            course_deg: f(rmc.true_course),
        };
        let new_epoch = !self
            .velocity
            .is_some_and(|v| v.time.is_some() && v.time == rmc.fix_time);
        self.velocity = Some(velocity);
        if new_epoch {
            self.rmc_without_gga = self.rmc_without_gga.saturating_add(1);
        }
        if self.rmc_without_gga < 2 {
            return None;
        }
        let (lat, lon) = (rmc.lat?, rmc.lon?);
        let (hacc, _) = self.accuracy(rmc.fix_time, None);
        Some(NmeaFix {
            fix: GnssFix {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: f64::NAN,
                hacc_m: hacc,
                vacc_m: f64::NAN,
                speed_mps: velocity.speed_mps,
                course_deg: velocity.course_deg,
            },
            satellites: 0,
        })
    }

    /// Horizontal and vertical accuracy (1-sigma, m) at `time`: GST when it
    /// belongs to this epoch or the one before, else DOP × UERE.
    fn accuracy(&self, time: Option<NaiveTime>, hdop: Option<f64>) -> (f64, f64) {
        if let Some(e) = self.errors
            && same_epoch(e.time, time)
            && e.lat_sd_m.is_finite()
            && e.lon_sd_m.is_finite()
        {
            return (e.lat_sd_m.hypot(e.lon_sd_m), e.alt_sd_m);
        }
        let hdop = hdop
            .filter(|h| h.is_finite())
            .or(self.dops.map(|d| d.hdop))
            .unwrap_or(f64::NAN);
        let vdop = self.dops.map_or(f64::NAN, |d| d.vdop);
        (hdop * self.uere_m, vdop * self.uere_m)
    }

    fn on_gga(&self, gga: &GgaData) -> Option<NmeaFix> {
        if !gga.fix_type.is_some_and(FixType::is_valid) {
            return None;
        }
        let (lat, lon) = (gga.latitude?, gga.longitude?);
        let two_d = self.dops.is_some_and(|d| !d.fix_3d);
        // Height above the ellipsoid (WGS84, like lat/lon) when the geoid separation is given.
        let alt = match (gga.altitude, gga.geoid_separation) {
            _ if two_d => f64::NAN,
            (Some(h), Some(n)) => f64::from(h) + f64::from(n),
            (Some(h), None) => f64::from(h),
            _ => f64::NAN,
        };
        let (hacc, vacc) = self.accuracy(gga.fix_time, gga.hdop.map(f64::from));
        let velocity = self.velocity.filter(|v| same_epoch(v.time, gga.fix_time));
        Some(NmeaFix {
            fix: GnssFix {
                speed_mps: velocity.map_or(f64::NAN, |v| v.speed_mps),
                course_deg: velocity.map_or(f64::NAN, |v| v.course_deg),
                ..GnssFix::reported(lat, lon, alt, hacc, vacc)
            },
            satellites: gga.fix_satellites.unwrap_or(0),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;
    use approx::assert_relative_eq;

    /// `body` (between `$` and `*`) as a sentence with its checksum.
    fn sentence(body: &str) -> String {
        let sum = body.bytes().fold(0u8, |a, b| a ^ b);
        format!("${body}*{sum:02X}\r\n")
    }

    const GGA: &str = "GPGGA,100001.00,4631.1460,N,00634.0080,E,1,09,0.9,400.1,M,52.2,M,,";
    const RMC: &str = "GPRMC,100001.00,A,4631.1460,N,00634.0080,E,2.72,90.5,010326,,,A";
    const GSA: &str = "GPGSA,A,3,01,02,03,04,05,06,07,08,09,,,,1.6,0.9,1.3";
    const GST: &str = "GPGST,100001.00,1.5,3.0,2.0,45.0,2.4,1.8,4.0";

    #[test]
    fn one_epoch_gives_one_fix_with_gst_accuracy_and_rmc_velocity() {
        let mut a = Assembler::new(5.0);
        assert_eq!(a.push(&sentence(RMC)).unwrap(), None);
        assert_eq!(a.push(&sentence(GSA)).unwrap(), None);
        assert_eq!(a.push(&sentence(GST)).unwrap(), None);
        let fix = a.push(&sentence(GGA)).unwrap().unwrap();
        assert_relative_eq!(fix.fix.lat_deg, 46.5191, epsilon = 1e-9);
        assert_relative_eq!(fix.fix.lon_deg, 6.5668, epsilon = 1e-9);
        // Height above the ellipsoid: MSL height + geoid separation.
        assert_relative_eq!(fix.fix.alt_m, 452.3, epsilon = 1e-4);
        assert_relative_eq!(fix.fix.hacc_m, 3.0, epsilon = 1e-6); // hypot(2.4, 1.8)
        assert_relative_eq!(fix.fix.vacc_m, 4.0, epsilon = 1e-6);
        assert_relative_eq!(fix.fix.speed_mps, 2.72 * 1852.0 / 3600.0, epsilon = 1e-5);
        assert_relative_eq!(fix.fix.course_deg, 90.5, epsilon = 1e-5);
        assert_eq!(fix.satellites, 9);
        assert_eq!((a.sentences(), a.rejected()), (4, 0));
    }

    #[test]
    fn without_gst_the_accuracy_is_dop_times_uere() {
        let mut a = Assembler::new(5.0);
        a.push(&sentence(GSA)).unwrap();
        let fix = a.push(&sentence(GGA)).unwrap().unwrap();
        assert_relative_eq!(fix.fix.hacc_m, 4.5, epsilon = 1e-6); // 0.9 * 5
        assert_relative_eq!(fix.fix.vacc_m, 6.5, epsilon = 1e-6); // 1.3 * 5
        // No RMC of this epoch: velocity unknown.
        assert!(fix.fix.speed_mps.is_nan());
    }

    #[test]
    fn a_bad_checksum_is_rejected_and_counted() {
        let mut a = Assembler::new(5.0);
        let mut bad = sentence(GGA);
        bad.replace_range(8..9, "2"); // change a digit of the time, keep the checksum
        let err = a.push(&bad).unwrap_err();
        assert!(matches!(err, NmeaError::Checksum { .. }), "{err}");
        assert!(a.push("garbage").is_err());
        assert_eq!(a.rejected(), 2);
    }

    #[test]
    fn an_invalid_fix_and_unused_sentences_give_nothing() {
        let mut a = Assembler::new(5.0);
        let no_fix = "GPGGA,100002.00,,,,,0,00,99.9,,M,,M,,";
        assert_eq!(a.push(&sentence(no_fix)).unwrap(), None);
        let gsv = "GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00";
        assert_eq!(a.push(&sentence(gsv)).unwrap(), None);
        assert_eq!(a.push("").unwrap(), None);
    }

    #[test]
    fn a_receiver_without_gga_gets_fixes_from_rmc() {
        let mut a = Assembler::new(5.0);
        // The first RMC may precede its epoch's GGA: no fix yet.
        assert_eq!(a.push(&sentence(RMC)).unwrap(), None);
        let next = RMC.replace("100001.00", "100002.00");
        let fix = a.push(&sentence(&next)).unwrap().unwrap();
        assert_relative_eq!(fix.fix.lat_deg, 46.5191, epsilon = 1e-9);
        assert!(fix.fix.alt_m.is_nan());
        // Once a GGA comes, RMC only carries velocity.
        a.push(&sentence(GGA)).unwrap();
        let later = RMC.replace("100001.00", "100003.00");
        assert_eq!(a.push(&sentence(&later)).unwrap(), None);
    }

    #[test]
    fn a_2d_fix_has_no_altitude() {
        let mut a = Assembler::new(5.0);
        a.push(&sentence("GPGSA,A,2,01,02,03,,,,,,,,,,2.0,1.5,1.4"))
            .unwrap();
        let fix = a.push(&sentence(GGA)).unwrap().unwrap();
        assert!(fix.fix.alt_m.is_nan() && fix.fix.vacc_m.is_nan());
        assert_relative_eq!(fix.fix.hacc_m, 4.5, epsilon = 1e-6); // GGA's HDOP wins
    }
}
