//! Plausibility checks: a bad reading keeps its slot in the stream and
//! carries status bits saying what is wrong, so nothing downstream panics
//! and nothing is silently lost.

use crate::sample::{GnssFix, RawSample};

/// `Imu::status` bits (mirrors `pns_msgs::imu_status`; the app maps them).
pub mod status {
    /// Accelerometer invalid.
    pub const ACC_INVALID: u32 = 1 << 0;
    /// Gyroscope invalid.
    pub const GYRO_INVALID: u32 = 1 << 1;
    /// Magnetometer invalid.
    pub const MAG_INVALID: u32 = 1 << 2;
    /// A sensor at its range.
    pub const SATURATED: u32 = 1 << 3;
    /// The sample follows a time gap.
    pub const TIME_GAP: u32 = 1 << 4;
}

/// Largest specific force taken as a real reading, m/s² (16 g): an
/// accelerometer at or beyond it is clipped.
pub const ACC_RANGE_MPS2: f64 = 16.0 * 9.80665;
/// Largest angular rate taken as a real reading, rad/s (2000 °/s).
pub const GYRO_RANGE_RADPS: f64 = 2000.0 * core::f64::consts::PI / 180.0;
/// Largest field taken as a real reading, µT.
pub const MAG_RANGE_UT: f64 = 4900.0;

/// How far beyond its range a calibrated reading can still come from a real
/// sensor: calibration rescales and offsets a clipped raw value (scale
/// factors of a few %, a magnetometer's hard-iron offset up to ~10 % of its
/// range), so a real output stays below 1.25 × the range. Beyond that no
/// sensor of the kind produced it (a corrupted file, a unit mix-up): the
/// reading is invalid, not saturated.
pub const RANGE_MARGIN: f64 = 1.25;

/// What one sensor's reading is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reading {
    /// Within the range.
    Ok,
    /// At or beyond the range, within [`RANGE_MARGIN`]: clipped.
    Saturated,
    /// Non-finite, or beyond what any real sensor outputs.
    Invalid,
}

fn reading(v: &[f64; 3], range: f64) -> Reading {
    if v.iter()
        .any(|x| !x.is_finite() || x.abs() > range * RANGE_MARGIN)
    {
        Reading::Invalid
    } else if v.iter().any(|x| x.abs() >= range) {
        Reading::Saturated
    } else {
        Reading::Ok
    }
}

/// Status bits of an IMU sample; `gap` when it follows a time gap.
///
/// A reading beyond [`RANGE_MARGIN`] × its range is INVALID for its sensor
/// (`az = 1e20` must not reach attitude or step detection). At its range:
/// - accelerometer: SATURATED, still used: the clip bounds the error (a
///   heel strike beyond 16 g reads 16 g, still the peak a step detector
///   looks for), and dropping it would drop the strongest steps;
/// - gyroscope: SATURATED (heading fusion does not integrate it: a clipped
///   rate loses the part of the turn beyond the range);
/// - magnetometer: MAG_INVALID, not SATURATED: a field at 4900 µT is ~100×
///   the Earth's and carries no heading; averaged into a step's mean field
///   it would pull the compass off, and the SATURATED bit would also cost
///   the (good) gyroscope reading.
pub fn imu_status(s: &RawSample, gap: bool) -> u32 {
    let acc = match reading(&s.acc_mps2, ACC_RANGE_MPS2) {
        Reading::Ok => 0,
        Reading::Saturated => status::SATURATED,
        Reading::Invalid => status::ACC_INVALID,
    };
    let gyro = match reading(&s.gyro_radps, GYRO_RANGE_RADPS) {
        Reading::Ok => 0,
        Reading::Saturated => status::SATURATED,
        Reading::Invalid => status::GYRO_INVALID,
    };
    let mag = match reading(&s.mag_ut, MAG_RANGE_UT) {
        Reading::Ok => 0,
        Reading::Saturated | Reading::Invalid => status::MAG_INVALID,
    };
    acc | gyro | mag | if gap { status::TIME_GAP } else { 0 }
}

/// IMU sample rates the pipeline supports, Hz. Below 20 Hz a heel strike
/// (a vertical peak ~0.1 s wide at 1.5-2.5 steps/s) falls between samples
/// and step detection misses steps, below 5 Hz heading fusion takes every
/// sample as following a gap (> 0.2 s) and detects none; 20 Hz is also the
/// simulator's lowest rate, and 10 kHz its highest (the rates the pipeline
/// is run at in its tests).
pub const SUPPORTED_RATE_HZ: (f64, f64) = (20.0, 10_000.0);

/// Why an IMU sample rate is outside [`SUPPORTED_RATE_HZ`]; None when inside.
pub fn rate_problem(rate_hz: f64) -> Option<String> {
    let (lo, hi) = SUPPORTED_RATE_HZ;
    if !rate_hz.is_finite() || rate_hz <= 0.0 {
        Some("is not a positive rate".to_owned())
    } else if rate_hz < lo {
        Some(format!(
            "is below the supported {lo}..{hi} Hz: step detection needs at least {lo} Hz, expect few or no steps"
        ))
    } else if rate_hz > hi {
        Some(format!(
            "is above the supported {lo}..{hi} Hz: expect the pipeline to fall behind"
        ))
    } else {
        None
    }
}

/// True when a pressure reading is physically possible at the surface (300..1100 hPa).
pub fn pressure_plausible(p_pa: f64) -> bool {
    p_pa.is_finite() && (30_000.0..=110_000.0).contains(&p_pa)
}

/// True when a fix is usable: coordinates in range, positive finite accuracy.
pub fn fix_plausible(f: &GnssFix) -> bool {
    f.lat_deg.is_finite()
        && f.lon_deg.is_finite()
        && f.lat_deg.abs() <= 90.0
        && f.lon_deg.abs() <= 180.0
        && f.hacc_m.is_finite()
        && f.hacc_m > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> RawSample {
        RawSample {
            t_ns: 0,
            acc_mps2: [0.0, 0.0, -9.81],
            gyro_radps: [0.0; 3],
            mag_ut: [20.0, 0.0, 40.0],
            temperature_c: 20.0,
            pressure_pa: None,
            gnss: None,
        }
    }

    #[test]
    fn a_clean_sample_has_no_status() {
        assert_eq!(imu_status(&sample(), false), 0);
    }

    #[test]
    fn each_fault_sets_its_bit() {
        let mut s = sample();
        s.gyro_radps[1] = f64::NAN;
        s.acc_mps2[0] = 160.0;
        assert_eq!(
            imu_status(&s, true),
            status::GYRO_INVALID | status::SATURATED | status::TIME_GAP
        );
        s = sample();
        s.mag_ut[2] = f64::INFINITY;
        assert_eq!(imu_status(&s, false), status::MAG_INVALID);
    }

    #[test]
    fn a_reading_no_sensor_can_output_is_invalid_for_its_sensor() {
        for (value, sensor) in [(1e20, 2), (1e308, 0), (-1e308, 2)] {
            let mut s = sample();
            if let Some(x) = s.acc_mps2.get_mut(sensor) {
                *x = value;
            }
            assert_eq!(imu_status(&s, false), status::ACC_INVALID, "acc {value}");
        }
        let mut s = sample();
        s.gyro_radps[2] = 1e20;
        assert_eq!(imu_status(&s, false), status::GYRO_INVALID);
        s = sample();
        s.mag_ut[0] = 1e20;
        assert_eq!(imu_status(&s, false), status::MAG_INVALID);
    }

    #[test]
    fn a_reading_at_its_range_is_saturated_and_a_field_there_unusable() {
        let mut s = sample();
        s.acc_mps2[2] = -ACC_RANGE_MPS2;
        assert_eq!(imu_status(&s, false), status::SATURATED);
        // Just inside the margin: still a (clipped, calibrated) reading.
        s.acc_mps2[2] = -ACC_RANGE_MPS2 * RANGE_MARGIN;
        assert_eq!(imu_status(&s, false), status::SATURATED);
        s = sample();
        s.gyro_radps[0] = GYRO_RANGE_RADPS;
        assert_eq!(imu_status(&s, false), status::SATURATED);
        s = sample();
        s.mag_ut[1] = MAG_RANGE_UT;
        assert_eq!(imu_status(&s, false), status::MAG_INVALID);
    }

    #[test]
    fn rates_outside_the_supported_range_are_named() {
        assert_eq!(rate_problem(100.0), None);
        assert_eq!(rate_problem(20.0), None);
        assert!(rate_problem(1.0).is_some_and(|p| p.contains("below the supported 20..10000 Hz")));
        assert!(rate_problem(20_000.0).is_some_and(|p| p.contains("above")));
        assert!(rate_problem(f64::NAN).is_some());
    }

    #[test]
    fn implausible_aiding_is_recognised() {
        assert!(pressure_plausible(96_000.0));
        assert!(!pressure_plausible(0.0));
        assert!(!pressure_plausible(f64::NAN));
        let fix = GnssFix::position_only(46.5, 6.5, 400.0, 3.0);
        assert!(fix_plausible(&fix));
        assert!(!fix_plausible(&GnssFix {
            hacc_m: f64::NAN,
            ..fix
        }));
        assert!(!fix_plausible(&GnssFix {
            lat_deg: 95.0,
            ..fix
        }));
    }
}
