//! Wire samples to core types and back: the one place heading fusion maps
//! `pns-msgs` onto `pns-heading-core`.

use pns_heading_core::{
    CalibrationPhase, CalibrationReason, CalibrationSource, CalibrationStatus, CourseInput, Flags,
    HeadingEstimator, HeadingState, ImuInput, Mode, PositionInput, StepOutput,
};
use pns_msgs::{
    Gnss, Header, Heading, Imu, Step, aiding_status, calibration_reason, calibration_source,
    calibration_state, heading_flags, heading_mode, imu_status,
};

/// The core's input from an `imu` sample. A saturated sample makes the
/// gyroscope unusable (rates beyond its range are the ones that matter for
/// the azimuth) but not the accelerometer (its clip bounds the error). A
/// reading no real sensor can output, and a magnetometer at its range,
/// arrive as that sensor's INVALID bit (acquisition's checks), so that one
/// absurd sample reaches neither attitude nor step detection.
pub fn imu_input(imu: &Imu) -> ImuInput {
    let s = imu.status;
    ImuInput {
        t_ns: imu.header.sensor_time_ns,
        acc_mps2: imu.acc_mps2,
        gyro_radps: imu.gyro_radps,
        mag_ut: imu.mag_ut,
        acc_valid: s & imu_status::ACC_INVALID == 0,
        gyro_valid: s & (imu_status::GYRO_INVALID | imu_status::SATURATED) == 0,
        mag_valid: s & imu_status::MAG_INVALID == 0,
        after_gap: s & imu_status::TIME_GAP != 0,
    }
}

/// The core's view of a GNSS fix's course, when it has one.
pub fn course_input(g: &Gnss) -> Option<CourseInput> {
    let valid = g.status & aiding_status::INVALID == 0
        && g.course_deg.is_finite()
        && g.speed_mps.is_finite();
    valid.then(|| CourseInput {
        t_ns: g.header.sensor_time_ns,
        course_rad: g.course_deg.to_radians(),
        speed_mps: g.speed_mps,
    })
}

/// A fix's position, for the course of straight chords when the receiver
/// reports no course.
pub fn position_input(g: &Gnss) -> Option<PositionInput> {
    let valid = g.status & aiding_status::INVALID == 0
        && g.lat_deg.is_finite()
        && g.lon_deg.is_finite()
        && g.hacc_m > 0.0;
    valid.then_some(PositionInput {
        t_ns: g.header.sensor_time_ns,
        lat_deg: g.lat_deg,
        lon_deg: g.lon_deg,
        hacc_m: g.hacc_m,
    })
}

/// A fix to the estimator: the receiver's course when it has one, its
/// position otherwise (for the course of straight chords), nothing when it
/// is marked INVALID. The stage, the evaluation and the tests hand fixes
/// over through this one.
pub fn feed_gnss(estimator: &mut HeadingEstimator, g: &Gnss) {
    if let Some(course) = course_input(g) {
        estimator.on_course(course);
    } else if let Some(position) = position_input(g) {
        estimator.on_position(position);
    }
}

/// Wire code of a mode.
pub fn mode(m: Mode) -> u32 {
    match m {
        Mode::Initialising => heading_mode::INITIALISING,
        Mode::Compass => heading_mode::COMPASS,
        Mode::GyroBridge => heading_mode::GYRO_BRIDGE,
        Mode::Gnss => heading_mode::GNSS,
    }
}

/// Wire bits of the flags.
pub fn flags(f: &Flags) -> u32 {
    [
        (f.disturbed, heading_flags::DISTURBED),
        (f.standstill, heading_flags::STANDSTILL),
        (f.turning_on_spot, heading_flags::TURNING_ON_SPOT),
        (f.calibrated, heading_flags::CALIBRATED),
        (f.input_invalid, heading_flags::INPUT_INVALID),
        (f.pivot, heading_flags::PIVOT),
    ]
    .iter()
    .filter(|(set, _)| *set)
    .fold(0, |bits, (_, bit)| bits | bit)
}

/// Wire code of a calibration phase.
pub fn calibration_phase(p: CalibrationPhase) -> u32 {
    match p {
        CalibrationPhase::Uncalibrated => calibration_state::UNCALIBRATED,
        CalibrationPhase::Calibrating => calibration_state::CALIBRATING,
        CalibrationPhase::Calibrated => calibration_state::CALIBRATED,
    }
}

/// Wire code of a calibration source.
pub fn calibration_source(s: CalibrationSource) -> u32 {
    match s {
        CalibrationSource::None => calibration_source::NONE,
        CalibrationSource::Turn => calibration_source::TURN,
        CalibrationSource::Profile => calibration_source::PROFILE,
        CalibrationSource::Online => calibration_source::ONLINE,
        CalibrationSource::Resumed => calibration_source::RESUMED,
    }
}

/// Wire code of a calibration reason.
pub fn calibration_reason(r: CalibrationReason) -> u32 {
    match r {
        CalibrationReason::None => calibration_reason::NONE,
        CalibrationReason::NoData => calibration_reason::NO_DATA,
        CalibrationReason::TurnRefused => calibration_reason::TURN_REFUSED,
        CalibrationReason::Diverged => calibration_reason::DIVERGED,
        CalibrationReason::Disabled => calibration_reason::DISABLED,
    }
}

/// A `heading` sample; `from` is the header of the imu sample it derives from.
pub fn heading(s: &HeadingState, from: &Header) -> Heading {
    let c: &CalibrationStatus = &s.calibration;
    Heading {
        header: derived_header(from),
        azimuth_rad: s.azimuth_rad,
        sigma_azimuth_rad: s.sigma_azimuth_rad,
        compass_azimuth_rad: s.compass_azimuth_rad,
        compass_sigma_rad: s.compass_sigma_rad,
        gyro_azimuth_rad: s.gyro_azimuth_rad,
        gyro_sigma_rad: s.gyro_sigma_rad,
        gyro_bias_radps: s.gyro_bias_radps,
        gyro_bias_sigma_radps: s.gyro_bias_sigma_radps,
        pitch_rad: s.pitch_rad,
        roll_rad: s.roll_rad,
        field_norm_ut: s.field_norm_ut,
        field_rms_ut: s.field_rms_ut,
        since_bias_update_s: s.since_bias_update_s,
        redundancy_pct: s.redundancy_pct,
        steps_complete_ns: s.steps_complete_ns,
        mode: mode(s.mode),
        flags: flags(&s.flags),
        calibration_state: calibration_phase(c.phase),
        calibration_source: calibration_source(c.source),
        calibration_reason: calibration_reason(c.reason),
        calibration_samples: c.samples,
        calibration_residual_ut: c.residual_ut,
        calibration_sigma_rad: c.sigma_rad,
    }
}

/// A `steps` sample; its sensor time is the step's, its origin the
/// confirming imu sample's.
pub fn step(s: &StepOutput, from: &Header) -> Step {
    let d = &s.step;
    Step {
        header: Header {
            sensor_time_ns: d.t_ns,
            ..derived_header(from)
        },
        index: d.index,
        duration_s: d.duration_s,
        frequency_hz: if d.duration_s > 0.0 {
            1.0 / d.duration_s
        } else {
            0.0
        },
        acc_variance_m2ps4: d.variance_m2ps4,
        acc_peak_to_peak_mps2: d.peak_to_peak_mps2,
        vertical_excursion_m: d.vertical_excursion_m.unwrap_or(f64::NAN),
        azimuth_rad: s.azimuth_rad,
        sigma_azimuth_rad: s.sigma_azimuth_rad,
        pitch_rad: s.pitch_rad,
        roll_rad: s.roll_rad,
        redundancy_pct: s.redundancy_pct,
        since_bias_update_s: s.since_bias_update_s,
        undetectable_azimuth_rad: s.undetectable_azimuth_rad,
        tilt_rate_radps: s.tilt_rate_radps,
        mode: mode(s.mode),
        flags: flags(&s.flags),
    }
}

fn derived_header(from: &Header) -> Header {
    Header {
        sensor_time_ns: from.sensor_time_ns,
        origin_ns: from.origin_ns,
        ..Header::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_calibration_state_goes_into_every_heading_sample() {
        let state = HeadingState {
            azimuth_rad: 1.0,
            calibration: CalibrationStatus {
                phase: CalibrationPhase::Calibrated,
                source: CalibrationSource::Turn,
                reason: CalibrationReason::None,
                residual_ut: 0.25,
                samples: 812,
                sigma_rad: 0.01,
            },
            ..HeadingState::default()
        };
        let h = heading(&state, &Header::default());
        assert_eq!(h.calibration_state, calibration_state::CALIBRATED);
        assert_eq!(h.calibration_source, calibration_source::TURN);
        assert_eq!(h.calibration_reason, calibration_reason::NONE);
        assert_eq!(h.calibration_samples, 812);
        assert_eq!(h.calibration_residual_ut, 0.25);
        assert_eq!(h.calibration_sigma_rad, 0.01);
        assert_eq!(h.azimuth_rad, 1.0);
    }

    #[test]
    fn every_calibration_value_has_its_own_wire_code() {
        use CalibrationPhase as P;
        use CalibrationReason as R;
        use CalibrationSource as S;
        let phases = [P::Uncalibrated, P::Calibrating, P::Calibrated].map(calibration_phase);
        assert_eq!(
            phases.map(calibration_state::name),
            ["uncalibrated", "calibrating", "calibrated"]
        );
        let sources =
            [S::None, S::Turn, S::Profile, S::Online, S::Resumed].map(super::calibration_source);
        assert_eq!(
            sources.map(calibration_source::name),
            ["none", "turn", "profile", "online", "resumed"]
        );
        let reasons = [R::None, R::NoData, R::TurnRefused, R::Diverged, R::Disabled]
            .map(super::calibration_reason);
        assert_eq!(
            reasons.map(calibration_reason::name),
            ["none", "no_data", "turn_refused", "diverged", "disabled"]
        );
        // The default (what a core without a calibration gives) is the zeroed wire value.
        let h = heading(&HeadingState::default(), &Header::default());
        assert_eq!(
            (
                h.calibration_state,
                h.calibration_source,
                h.calibration_reason
            ),
            (0, 0, 0)
        );
    }
}
