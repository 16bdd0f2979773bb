//! Source rows to wire samples: the one place acquisition maps units and
//! status bits onto `pns-msgs`.

use pns_acquisition_core::checks;
use pns_acquisition_core::{GnssFix, RawSample};
use pns_msgs::{Baro, Gnss, Header, Imu, aiding_status, fix_type, imu_status};

fn header(t_ns: u64) -> Header {
    Header {
        sensor_time_ns: t_ns,
        ..Header::default()
    }
}

fn imu_status_bits(core: u32) -> u32 {
    use checks::status as c;
    [
        (c::ACC_INVALID, imu_status::ACC_INVALID),
        (c::GYRO_INVALID, imu_status::GYRO_INVALID),
        (c::MAG_INVALID, imu_status::MAG_INVALID),
        (c::SATURATED, imu_status::SATURATED),
        (c::TIME_GAP, imu_status::TIME_GAP),
    ]
    .iter()
    .filter(|(from, _)| core & from != 0)
    .fold(0, |bits, (_, to)| bits | to)
}

/// The IMU part of a row.
pub fn imu(s: &RawSample, gap: bool) -> Imu {
    Imu {
        header: header(s.t_ns),
        acc_mps2: s.acc_mps2,
        gyro_radps: s.gyro_radps,
        mag_ut: s.mag_ut,
        temperature_c: s.temperature_c,
        status: imu_status_bits(checks::imu_status(s, gap)),
        reserved: 0,
    }
}

/// The barometer part of a row.
pub fn baro(t_ns: u64, pressure_pa: f64, temperature_c: f64) -> Baro {
    Baro {
        header: header(t_ns),
        pressure_pa,
        temperature_c,
        status: if checks::pressure_plausible(pressure_pa) {
            0
        } else {
            aiding_status::INVALID
        },
        reserved: 0,
    }
}

/// The GNSS part of a row.
pub fn gnss(t_ns: u64, f: &GnssFix) -> Gnss {
    Gnss {
        header: header(t_ns),
        lat_deg: f.lat_deg,
        lon_deg: f.lon_deg,
        alt_m: f.alt_m,
        hacc_m: f.hacc_m,
        vacc_m: f.vacc_m,
        speed_mps: f.speed_mps,
        course_deg: f.course_deg,
        fix_type: if f.alt_m.is_finite() {
            fix_type::FIX_3D
        } else {
            fix_type::FIX_2D
        },
        satellites: 0,
        status: if checks::fix_plausible(f) {
            0
        } else {
            aiding_status::INVALID
        },
        reserved: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn core_status_bits_map_onto_wire_bits() {
        let s = RawSample {
            t_ns: 5,
            acc_mps2: [0.0, 0.0, -9.81],
            gyro_radps: [f64::NAN, 0.0, 0.0],
            mag_ut: [20.0, 0.0, 40.0],
            temperature_c: 20.0,
            pressure_pa: None,
            gnss: None,
        };
        let m = imu(&s, true);
        assert_eq!(m.status, imu_status::GYRO_INVALID | imu_status::TIME_GAP);
        assert_eq!(m.header.sensor_time_ns, 5);
        assert_eq!(baro(5, 1.0, 20.0).status, aiding_status::INVALID);
        let fix = GnssFix::position_only(46.5, 6.5, f64::NAN, 4.0);
        let g = gnss(5, &fix);
        assert_eq!((g.fix_type, g.status), (fix_type::FIX_2D, 0));
    }
}
