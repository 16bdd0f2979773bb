//! Tests of the calibration while walking.

use super::*;
use nalgebra::Matrix2;

/// A unit's raw horizontal field at true magnetic azimuth `alpha`:
/// h = S·H·(cos α, −sin α) + o.
fn raw(alpha: f64, s: Matrix2<f64>, o: Vector2<f64>, h: f64) -> Horizontal {
    let v = s * Vector2::new(alpha.cos(), -alpha.sin()) * h + o;
    Horizontal {
        hx_ut: v.x,
        hy_ut: v.y,
    }
}

fn window(t_s: f64, raw: Horizontal, gyro_rad: f64) -> WindowField {
    WindowField {
        t_ns: (t_s * 1e9) as u64,
        raw,
        gyro_rad,
        vertical_ut: 42.0,
        bias_sigma_radps: 0.01f64.to_radians(),
        gyro_scale_sigma: 0.01,
        disturbed: false,
    }
}

/// Azimuth error of the fit's calibration at true azimuth `alpha`, rad.
fn error(fit: &WalkingCalibration, alpha: f64, s: Matrix2<f64>, o: Vector2<f64>) -> f64 {
    let h = raw(alpha, s, o, 21.6);
    wrap_pi(fit.calibration().apply(h).azimuth() - alpha)
}

/// A walk of legs at the given azimuths, `steps` windows each, gyro
/// offset by 1 rad from the truth.
fn walk(
    fit: &mut WalkingCalibration,
    legs: &[f64],
    steps: usize,
    s: Matrix2<f64>,
    o: Vector2<f64>,
) {
    let mut t = 0.0;
    for &alpha in legs {
        for _ in 0..steps {
            t += 0.5;
            fit.learn(&window(t, raw(alpha, s, o, 21.6), alpha + 1.0));
        }
    }
}

#[test]
fn before_any_turn_the_sigma_covers_the_prior_hard_iron() {
    let mut fit = WalkingCalibration::new(
        WalkingCalibrationSettings::default(),
        HorizontalCalibration::IDENTITY,
    );
    fit.set_expected_field(21.6, 42.3);
    let (s, o) = (Matrix2::identity(), Vector2::new(15.0, -10.0));
    walk(&mut fit, &[0.3], 40, s, o);
    let e = error(&fit, 0.3, s, o).abs();
    let sigma = fit.azimuth_sigma(raw(0.3, s, o, 21.6));
    assert!(e > 5f64.to_radians(), "a straight walk cannot tell: {e}");
    assert!(e < 2.0 * sigma, "error {e} sigma {sigma}");
    assert!(!fit.calibrated());
}

#[test]
fn walked_corners_recover_hard_and_soft_iron() {
    let mut fit = WalkingCalibration::new(
        WalkingCalibrationSettings::default(),
        HorizontalCalibration::IDENTITY,
    );
    fit.set_expected_field(21.6, 42.3);
    let s = Matrix2::new(1.07, 0.025, 0.025, 0.94);
    let o = Vector2::new(-18.0, 12.0);
    // Street corners and a U-turn: 0°, 90°, 180°, 270°, back.
    let legs = [0.0, 90.0, 180.0, 90.0, 0.0, 270.0, 180.0].map(|d: f64| (d + 20.0).to_radians());
    walk(&mut fit, &legs, 30, s, o);
    assert!(
        fit.calibrated(),
        "worst sigma {}",
        fit.worst_sigma().to_degrees()
    );
    let worst = (0..36)
        .map(|k| error(&fit, f64::from(k) * 10f64.to_radians(), s, o).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 1f64.to_radians(),
        "worst error {}°",
        worst.to_degrees()
    );
    // Within 2 % of the hard iron's size, per axis.
    let truth = -(s.try_inverse().unwrap() * o);
    let c = fit.calibration();
    assert!(
        (c.x0_ut - truth.x).abs() < 0.02 * o.norm(),
        "{c:?} vs {truth:?}"
    );
    assert!(
        (c.y0_ut - truth.y).abs() < 0.02 * o.norm(),
        "{c:?} vs {truth:?}"
    );
}

#[test]
fn a_passing_car_is_refused_once_the_fit_knows_the_field() {
    let mut fit = WalkingCalibration::new(
        WalkingCalibrationSettings::default(),
        HorizontalCalibration::IDENTITY,
    );
    let (s, o) = (Matrix2::identity(), Vector2::new(9.0, 4.0));
    let legs = [0.0, 90.0, 180.0, 270.0].map(|d: f64| d.to_radians());
    walk(&mut fit, &legs, 30, s, o);
    let before = fit.calibration();
    // A car alongside: 8 µT more across the walk for a few steps, the
    // vertical field barely moved.
    let mut t = 1000.0;
    for _ in 0..6 {
        t += 0.5;
        let mut h = raw(0.0, s, o, 21.6);
        h.hy_ut += 8.0;
        let learnt = fit.learn(&window(t, h, 1.0));
        assert_eq!(learnt, Learnt::Refused(Refusal::Innovation));
    }
    let after = fit.calibration();
    assert!((after.x0_ut - before.x0_ut).abs() < 1e-9);
    assert!((after.y0_ut - before.y0_ut).abs() < 1e-9);
}

#[test]
fn disturbed_or_vertical_windows_teach_nothing() {
    let mut fit = WalkingCalibration::new(
        WalkingCalibrationSettings::default(),
        HorizontalCalibration::IDENTITY,
    );
    let (s, o) = (Matrix2::identity(), Vector2::new(9.0, 4.0));
    walk(&mut fit, &[0.0], 10, s, o);
    let before = fit.calibration();
    let mut w = window(100.0, raw(2.0, s, o + Vector2::new(30.0, 0.0), 21.6), 3.0);
    w.disturbed = true;
    assert_eq!(fit.learn(&w), Learnt::Refused(Refusal::Disturbed));
    w.disturbed = false;
    w.vertical_ut = 30.0;
    assert_eq!(fit.learn(&w), Learnt::Refused(Refusal::Vertical));
    assert_eq!(fit.calibration(), before);
    assert_eq!(fit.refused(), 2);
}

#[test]
fn a_field_that_no_longer_fits_starts_the_fit_over() {
    let settings = WalkingCalibrationSettings {
        max_refusals: 5,
        ..WalkingCalibrationSettings::default()
    };
    let mut fit = WalkingCalibration::new(settings, HorizontalCalibration::IDENTITY);
    let (s, o) = (Matrix2::identity(), Vector2::new(9.0, 4.0));
    let legs = [0.0, 90.0, 180.0, 270.0].map(|d: f64| d.to_radians());
    walk(&mut fit, &legs, 30, s, o);
    assert!(fit.calibrated());
    let mut last = Learnt::Used;
    for k in 0..5 {
        last = fit.learn(&window(1000.0 + f64::from(k), raw(0.0, s, -o, 21.6), 1.0));
    }
    assert_eq!(last, Learnt::Restarted);
    assert_eq!(fit.restarts(), 1);
    assert!(!fit.calibrated());
}

#[test]
fn a_profile_calibration_is_the_starting_point() {
    let prior = HorizontalCalibration {
        x_sf: 1.05,
        y_sf: 0.96,
        x0_ut: 3.0,
        y0_ut: -2.0,
        xy: 0.01,
    };
    let fit = WalkingCalibration::new(WalkingCalibrationSettings::default(), prior);
    let c = fit.calibration();
    for (a, b) in [
        (c.x_sf, prior.x_sf),
        (c.y_sf, prior.y_sf),
        (c.x0_ut, prior.x0_ut),
        (c.y0_ut, prior.y0_ut),
        (c.xy, prior.xy),
    ] {
        assert!((a - b).abs() < 1e-9, "{c:?} vs {prior:?}");
    }
}

#[test]
fn a_hard_iron_stronger_than_the_field_is_found_from_one_course_and_said_so_before() {
    let mut fit = WalkingCalibration::new(
        WalkingCalibrationSettings::default(),
        HorizontalCalibration::IDENTITY,
    );
    fit.set_expected_field(21.6, 42.3);
    // 25 µT of hard iron: the uncalibrated compass is 100° off.
    let (s, o) = (Matrix2::identity(), Vector2::new(-20.0, 15.0));
    let alpha = 0.3;
    walk(&mut fit, &[alpha], 20, s, o);
    let before = error(&fit, alpha, s, o).abs();
    let sigma = fit.azimuth_sigma(raw(alpha, s, o, 21.6));
    assert!(before < 2.0 * sigma, "error {before} sigma {sigma}");
    assert!(fit.hypotheses() > 1);
    // One GNSS course on the straight walk (the gyro is 1 rad off).
    let learnt = fit.observe_azimuth(alpha + 1.0, alpha, 2f64.to_radians());
    assert_eq!(learnt, Learnt::Used);
    walk(&mut fit, &[alpha], 5, s, o);
    let after = error(&fit, alpha, s, o).abs();
    let sigma = fit.azimuth_sigma(raw(alpha, s, o, 21.6));
    assert!(after < 3f64.to_radians(), "error {}°", after.to_degrees());
    assert!(after < 2.0 * sigma, "error {after} sigma {sigma}");
}

#[test]
fn windows_that_share_their_error_teach_less_than_independent_ones() {
    let (s, o) = (Matrix2::identity(), Vector2::new(9.0, 4.0));
    let legs = [0.0, 90.0, 180.0, 270.0].map(|d: f64| d.to_radians());
    // 0.6 µT across the field on every window: the same sign ten windows
    // in a row (one street's field), or alternating (independent-looking).
    let worst_sigma = |run: usize| {
        let mut fit = WalkingCalibration::new(
            WalkingCalibrationSettings::default(),
            HorizontalCalibration::IDENTITY,
        );
        fit.set_expected_field(21.6, 42.3);
        let mut k = 0;
        for &alpha in &legs {
            for _ in 0..30 {
                k += 1;
                let mut h = raw(alpha, s, o, 21.6);
                h.hy_ut += if (k / run).is_multiple_of(2) {
                    0.6
                } else {
                    -0.6
                };
                fit.learn(&window(0.5 * k as f64, h, alpha + 1.0));
            }
        }
        fit.worst_sigma()
    };
    // Taken as independent both would leave the same sigma (0.63° against
    // 0.64°).
    let (shared, alternating) = (worst_sigma(10), worst_sigma(1));
    assert!(
        shared > 1.25 * alternating,
        "shared {}° alternating {}°",
        shared.to_degrees(),
        alternating.to_degrees()
    );
}

/// The soft and hard iron of the unit the course tests walk with.
fn course_unit() -> (Matrix2<f64>, Vector2<f64>) {
    (
        Matrix2::new(1.05, 0.02, 0.02, 0.96),
        Vector2::new(14.0, -9.0),
    )
}

/// Street corners with a GNSS course on every fifth window whose walking
/// direction the unit's compass sees `m_rad` off (its magnetometer's yaw
/// against the IMU): the fit with a misalignment prior of `prior_rad`.
fn corners_with_offset_courses(m_rad: f64, prior_rad: f64) -> WalkingCalibration {
    let mut fit = WalkingCalibration::new(
        WalkingCalibrationSettings::default(),
        HorizontalCalibration::IDENTITY,
    )
    .with_misalignment_prior(prior_rad);
    fit.set_expected_field(21.6, 42.3);
    let (s, o) = course_unit();
    let legs = [0.0, 90.0, 180.0, 90.0, 0.0, 270.0, 180.0].map(|d: f64| (d + 20.0).to_radians());
    let mut t = 0.0;
    for (k, alpha) in legs.iter().flat_map(|&a| [a; 30]).enumerate() {
        t += 0.5;
        fit.learn(&window(t, raw(alpha, s, o, 21.6), alpha + 1.0));
        if k % 5 == 0 {
            fit.observe_azimuth(alpha + 1.0, alpha - m_rad, 1f64.to_radians());
        }
    }
    fit
}

#[test]
fn courses_offset_by_the_misalignment_teach_it_and_leave_the_compass_right() {
    let (s, o) = course_unit();
    let m = 2.5f64.to_radians();
    let worst_error = |fit: &WalkingCalibration| {
        (0..36)
            .map(|k| error(fit, f64::from(k) * 10f64.to_radians(), s, o).abs())
            .fold(0.0, f64::max)
    };
    let fit = corners_with_offset_courses(m, 1.2f64.to_radians());
    let (learnt, sigma) = fit.misalignment();
    assert!(
        (learnt - m).abs() < 0.5f64.to_radians() && (learnt - m).abs() < 2.0 * sigma,
        "misalignment {}° ± {}°",
        learnt.to_degrees(),
        sigma.to_degrees()
    );
    assert!(
        worst_error(&fit) < 0.5f64.to_radians(),
        "worst error {}°",
        worst_error(&fit).to_degrees()
    );
    // Without the state the courses' constant bends the hard iron.
    let bent = corners_with_offset_courses(m, 0.0);
    assert!(
        worst_error(&bent) > 2.0 * worst_error(&fit),
        "{}° against {}°",
        worst_error(&bent).to_degrees(),
        worst_error(&fit).to_degrees()
    );
}
