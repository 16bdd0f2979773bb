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

/// Largest specific force taken as a real reading, m/s² (16 g).
pub const ACC_RANGE_MPS2: f64 = 16.0 * 9.80665;
/// Largest angular rate taken as a real reading, rad/s (2000 °/s).
pub const GYRO_RANGE_RADPS: f64 = 2000.0 * core::f64::consts::PI / 180.0;
/// Largest field taken as a real reading, µT.
pub const MAG_RANGE_UT: f64 = 4900.0;

fn vector_status(v: &[f64; 3], range: f64, invalid: u32) -> u32 {
    if v.iter().any(|x| !x.is_finite()) {
        invalid
    } else if v.iter().any(|x| x.abs() >= range) {
        status::SATURATED
    } else {
        0
    }
}

/// Status bits of an IMU sample; `gap` when it follows a time gap.
pub fn imu_status(s: &RawSample, gap: bool) -> u32 {
    vector_status(&s.acc_mps2, ACC_RANGE_MPS2, status::ACC_INVALID)
        | vector_status(&s.gyro_radps, GYRO_RANGE_RADPS, status::GYRO_INVALID)
        | vector_status(&s.mag_ut, MAG_RANGE_UT, status::MAG_INVALID)
        | if gap { status::TIME_GAP } else { 0 }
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
        s.acc_mps2[0] = 200.0;
        assert_eq!(
            imu_status(&s, true),
            status::GYRO_INVALID | status::SATURATED | status::TIME_GAP
        );
        s = sample();
        s.mag_ut[2] = f64::INFINITY;
        assert_eq!(imu_status(&s, false), status::MAG_INVALID);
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
