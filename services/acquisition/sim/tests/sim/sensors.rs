//! GNSS, barometer, temperature and the magnetic environment.

use super::run;
use nalgebra::{Rotation3, Vector3};
use pns_sim::{Activity, Scenario, SimOutput, SimSettings};

const LAT0: f64 = 46.5191;
const LON0: f64 = 6.5668;

/// Local east/north of a fix, m: WGS84 meridian and prime-vertical radii
/// at the reference latitude and height (400 m).
fn fix_en(lat: f64, lon: f64) -> (f64, f64) {
    let (a, e2) = (6_378_137.0, 6.694_379_990_14e-3);
    let s2 = LAT0.to_radians().sin().powi(2);
    let w = (1.0 - e2 * s2).sqrt();
    let m = a * (1.0 - e2) / (w * w * w) + 400.0;
    let n = a / w + 400.0;
    let north = (lat - LAT0).to_radians() * m;
    let east = (lon - LON0).to_radians() * n * LAT0.to_radians().cos();
    (east, north)
}

#[test]
fn gnss_accuracy_is_honest() {
    let settings = SimSettings::default();
    let mut inside = 0usize;
    let mut total = 0usize;
    let mut vertical_inside = 0usize;
    for (scenario, seed) in [
        (Scenario::Stadium, 1),
        (Scenario::Urban, 3),
        (Scenario::Urban, 4),
    ] {
        let (_, rows) = run(scenario, &settings, seed);
        for o in &rows {
            let Some(fix) = o.sample.gnss else { continue };
            let (e, n) = fix_en(fix.lat_deg, fix.lon_deg);
            let err = (e - o.truth.east_m).hypot(n - o.truth.north_m);
            total += 1;
            if err < 2.0 * fix.hacc_m {
                inside += 1;
            }
            if (fix.alt_m - 400.0 - o.truth.up_m).abs() < 2.0 * fix.vacc_m {
                vertical_inside += 1;
            }
            assert!((fix.vacc_m / fix.hacc_m - 1.5).abs() < 1e-9);
        }
    }
    let share = inside as f64 / total as f64;
    let vshare = vertical_inside as f64 / total as f64;
    println!("gnss: {share:.3} within 2 hacc, {vshare:.3} within 2 vacc, {total} fixes");
    assert!(total > 2200, "{total} fixes");
    assert!(
        share > 0.90 && share < 0.995,
        "{share} of fixes within 2·hacc"
    );
    assert!(
        vshare > 0.90 && vshare < 0.995,
        "{vshare} of fixes within 2·vacc"
    );
}

#[test]
fn gnss_is_noisier_in_town_and_has_outages() {
    let settings = SimSettings::default();
    let (_, stadium) = run(Scenario::Stadium, &settings, 5);
    let (sim, urban) = run(Scenario::Urban, &settings, 5);
    let mean_hacc = |rows: &[SimOutput]| {
        let h: Vec<f64> = rows
            .iter()
            .filter_map(|o| o.sample.gnss.map(|f| f.hacc_m))
            .collect();
        h.iter().sum::<f64>() / h.len() as f64
    };
    assert!(mean_hacc(&urban) > 1.8 * mean_hacc(&stadium));
    // one fix per second when available
    let fixes = stadium.iter().filter(|o| o.sample.gnss.is_some()).count();
    let seconds = sim.duration_ns() as f64 * 1e-9;
    let stadium_seconds = stadium.len() as f64 / 100.0;
    assert!(
        (fixes as f64 - stadium_seconds).abs() <= 1.0,
        "{fixes} fixes in {stadium_seconds} s"
    );
    // gaps between fixes in town: a ~60 s canyon and a ~150 s arcade
    let times: Vec<f64> = urban
        .iter()
        .filter(|o| o.sample.gnss.is_some())
        .map(|o| o.truth.t_ns as f64 * 1e-9)
        .collect();
    let mut gaps: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 5.0)
        .collect();
    gaps.sort_by(f64::total_cmp);
    let available =
        urban.iter().filter(|o| o.truth.gnss_available).count() as f64 / urban.len() as f64;
    println!("gaps {gaps:?}, available {available:.3}");
    assert_eq!(gaps.len(), 2, "gaps {gaps:?}");
    assert!(gaps[0] > 45.0 && gaps[0] < 90.0, "canyon {} s", gaps[0]);
    assert!(gaps[1] > 120.0 && gaps[1] < 200.0, "arcade {} s", gaps[1]);
    assert!(available > 0.6 && available < 0.85, "{available}");
    assert!(seconds > 900.0);
}

#[test]
fn gnss_speed_and_course_follow_the_walk() {
    let (_, rows) = run(Scenario::Stadium, &SimSettings::default(), 6);
    let mut still = (0, 0);
    let mut moving = (0, 0);
    for o in &rows {
        let Some(fix) = o.sample.gnss else { continue };
        match o.truth.activity {
            Activity::Standing => {
                still.0 += 1;
                if fix.course_deg.is_nan() {
                    still.1 += 1;
                }
            }
            Activity::Walking => {
                moving.0 += 1;
                let d = (fix.course_deg - o.truth.heading_deg + 540.0).rem_euclid(360.0) - 180.0;
                if d.abs() < 15.0 && fix.speed_mps > 0.8 && fix.speed_mps < 2.0 {
                    moving.1 += 1;
                }
            }
            _ => {}
        }
    }
    assert!(still.1 as f64 > 0.9 * still.0 as f64, "{still:?}");
    assert!(moving.1 as f64 > 0.95 * moving.0 as f64, "{moving:?}");
}

#[test]
fn positions_only_fixes_have_no_speed_or_course_and_the_same_positions() {
    let with = SimSettings::default();
    let mut without = with.clone();
    without.gnss.velocity = false;
    let (_, a) = run(Scenario::Stadium, &with, 6);
    let (_, b) = run(Scenario::Stadium, &without, 6);
    let mut fixes = 0;
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.sample.acc_mps2, y.sample.acc_mps2);
        match (x.sample.gnss, y.sample.gnss) {
            (Some(f), Some(g)) => {
                assert_eq!(
                    (f.lat_deg, f.lon_deg, f.alt_m),
                    (g.lat_deg, g.lon_deg, g.alt_m)
                );
                assert_eq!((f.hacc_m, f.vacc_m), (g.hacc_m, g.vacc_m));
                assert!(g.speed_mps.is_nan() && g.course_deg.is_nan(), "{g:?}");
                fixes += 1;
            }
            (None, None) => {}
            other => panic!("fixes differ at {} ns: {other:?}", x.sample.t_ns),
        }
    }
    assert!(fixes > 500, "{fixes} fixes");
}

/// Inverse of the standard atmosphere used by the simulator.
fn baro_height(p: f64) -> f64 {
    (1.0 - (p / 101_325.0).powf(1.0 / 5.255_88)) / 2.255_77e-5
}

#[test]
fn the_barometer_tracks_the_height_within_its_noise() {
    let (sim, rows) = run(Scenario::Indoor, &SimSettings::default(), 7);
    let baro: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|o| {
            o.sample
                .pressure_pa
                .map(|p| (baro_height(p) - 400.0, o.truth.up_m))
        })
        .collect();
    let seconds = sim.duration_ns() as f64 * 1e-9;
    assert!(
        (baro.len() as f64 - 25.0 * seconds).abs() <= 1.0,
        "{} baro samples",
        baro.len()
    );
    let residuals: Vec<f64> = baro.iter().map(|(h, up)| h - up).collect();
    let mean = residuals.iter().sum::<f64>() / residuals.len() as f64;
    let sd =
        (residuals.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / residuals.len() as f64).sqrt();
    // 3 Pa ≈ 0.25 m at 400 m
    assert!(mean.abs() < 0.05, "bias {mean} m");
    assert!(sd > 0.2 && sd < 0.3, "noise {sd} m");
    let upstairs: Vec<f64> = baro
        .iter()
        .filter(|(_, up)| *up > 3.0)
        .map(|(h, _)| *h)
        .collect();
    let h = upstairs.iter().sum::<f64>() / upstairs.len() as f64;
    assert!((h - 3.06).abs() < 0.1, "upper floor at {h} m");
}

#[test]
fn temperature_warms_up_slowly_from_25_c() {
    let (_, rows) = run(Scenario::Stadium, &SimSettings::default(), 8);
    let first: f64 = rows[..100]
        .iter()
        .map(|o| o.sample.temperature_c)
        .sum::<f64>()
        / 100.0;
    let last: f64 = rows[rows.len() - 100..]
        .iter()
        .map(|o| o.sample.temperature_c)
        .sum::<f64>()
        / 100.0;
    assert!((first - 25.0).abs() < 0.05, "{first}");
    assert!(last > 25.5 && last < 27.0, "{last}");
}

#[test]
fn disturbances_are_weak_at_the_stadium_strong_in_town_and_indoors() {
    let settings = SimSettings::default();
    let quantile = |rows: &[SimOutput], q: f64| {
        let mut d: Vec<f64> = rows.iter().map(|o| o.truth.disturbance_ut).collect();
        d.sort_by(f64::total_cmp);
        d[((d.len() - 1) as f64 * q) as usize]
    };
    let (_, stadium) = run(Scenario::Stadium, &settings, 1);
    assert!(quantile(&stadium, 1.0) < 1.0);
    let (_, urban) = run(Scenario::Urban, &settings, 1);
    assert!(
        quantile(&urban, 0.9) > 1.0,
        "urban p90 {}",
        quantile(&urban, 0.9)
    );
    assert!(
        quantile(&urban, 1.0) > 10.0,
        "urban max {}",
        quantile(&urban, 1.0)
    );
    let (_, indoor) = run(Scenario::Indoor, &settings, 1);
    let walking: Vec<SimOutput> = indoor
        .into_iter()
        .filter(|o| o.truth.activity == Activity::Walking)
        .collect();
    assert!(
        quantile(&walking, 0.5) > 5.0,
        "indoor median {}",
        quantile(&walking, 0.5)
    );
    assert!(quantile(&walking, 0.9) > 15.0 && quantile(&walking, 0.9) < 60.0);
}

#[test]
fn the_magnetometer_sees_exactly_earth_plus_disturbance_through_the_iron_model() {
    let settings = SimSettings {
        mag: pns_sim::MagSettings {
            noise_ut: 0.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let (sim, rows) = run(Scenario::Indoor, &settings, 2);
    let truth = sim.sensor_truth();
    let earth = Vector3::from(truth.earth_field_ned_ut);
    for o in rows.iter().step_by(13) {
        let r = Rotation3::from_euler_angles(
            o.truth.roll_deg.to_radians(),
            o.truth.pitch_deg.to_radians(),
            o.truth.yaw_deg.to_radians(),
        );
        let body = crate::calibrated(&truth, Vector3::from(o.sample.mag_ut));
        let disturbance_ned = r * body - earth;
        assert!((disturbance_ned.norm() - o.truth.disturbance_ut).abs() < 1e-6);
        let [e, n, u] = sim.disturbance_enu_ut(o.truth.east_m, o.truth.north_m, o.truth.up_m);
        assert!((disturbance_ned - Vector3::new(n, e, -u)).norm() < 1e-6);
    }
}
