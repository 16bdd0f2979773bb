//! At rest: gravity, gyro bias, and the Earth field through the iron model.

use nalgebra::Vector3;
use pns_sim::{Activity, Scenario, SimOutput, SimSettings, Simulator};

fn rest(scenario: Scenario, settings: &SimSettings, seed: u64) -> (Simulator, Vec<SimOutput>) {
    let sim = Simulator::new(scenario, settings, seed).unwrap();
    let rows: Vec<SimOutput> = sim
        .clone()
        .take_while(|o| o.truth.activity == Activity::Standing)
        .collect();
    (sim, rows)
}

fn mean3(rows: &[SimOutput], f: impl Fn(&SimOutput) -> [f64; 3]) -> Vector3<f64> {
    rows.iter()
        .fold(Vector3::zeros(), |acc, r| acc + Vector3::from(f(r)))
        / rows.len() as f64
}

#[test]
fn at_rest_the_accelerometer_measures_gravity() {
    for scenario in Scenario::ALL {
        for seed in [1, 2, 3] {
            let (sim, rows) = rest(scenario, &SimSettings::default(), seed);
            assert!(rows.len() >= 900, "{} rest samples", rows.len());
            let mean_norm = rows
                .iter()
                .map(|r| Vector3::from(r.sample.acc_mps2).norm())
                .sum::<f64>()
                / rows.len() as f64;
            assert!(
                (mean_norm - 9.81).abs() < 0.05,
                "{scenario}: |acc| {mean_norm}"
            );
            let g = sim.sensor_truth().gravity_mps2;
            assert!((mean_norm - g).abs() < 0.05);
            // level-ish and pointing up the body z axis (FRD: z down, f = −g)
            let m = mean3(&rows, |r| r.sample.acc_mps2);
            assert!(m.z < -9.6, "{m}");
        }
    }
}

#[test]
fn at_rest_the_gyro_measures_its_bias_and_the_earth_rate() {
    for seed in [4, 5, 6] {
        let (sim, rows) = rest(Scenario::Stadium, &SimSettings::default(), seed);
        let truth = sim.sensor_truth();
        let measured = mean3(&rows, |r| r.sample.gyro_radps);
        let bias = mean3(&rows, |r| r.truth.gyro_bias_radps);
        // What the body really turned (standing sway) over the window, and
        // the Earth rate in the body frame.
        let (first, last) = (rows.first().unwrap(), rows.last().unwrap());
        let span_s = (last.truth.t_ns - first.truth.t_ns) as f64 * 1e-9;
        let sway = Vector3::new(
            last.truth.roll_deg - first.truth.roll_deg,
            last.truth.pitch_deg - first.truth.pitch_deg,
            last.truth.yaw_deg - first.truth.yaw_deg,
        )
        .map(f64::to_radians)
            / span_s;
        let mid = rows.get(rows.len() / 2).unwrap();
        let r = nalgebra::Rotation3::from_euler_angles(
            mid.truth.roll_deg.to_radians(),
            mid.truth.pitch_deg.to_radians(),
            mid.truth.yaw_deg.to_radians(),
        );
        let earth = r.transpose() * Vector3::from(truth.earth_rate_ned_radps);
        let residual = measured - bias - sway - earth;
        assert!(
            residual.amax() < 0.012_f64.to_radians(),
            "seed {seed}: residual {:?} °/s",
            residual.map(f64::to_degrees)
        );
        // The bias is mostly the turn-on offset.
        let turn_on = Vector3::from(truth.gyro_turn_on_bias_radps);
        assert!((bias - turn_on).norm() < 0.3_f64.to_radians());
    }
}

#[test]
fn at_rest_the_calibrated_magnetometer_has_the_configured_inclination_and_intensity() {
    let settings = SimSettings::default();
    for scenario in Scenario::ALL {
        let (sim, rows) = rest(scenario, &settings, 9);
        let m = crate::calibrated(&sim.sensor_truth(), mean3(&rows, |r| r.sample.mag_ut));
        let down = -mean3(&rows, |r| r.sample.acc_mps2).normalize();
        let inclination = (m.dot(&down) / m.norm()).asin().to_degrees();
        // indoors the start is in a disturbed building: compare with the total field there
        let dist = rows
            .iter()
            .map(|r| r.truth.disturbance_ut)
            .fold(0.0, f64::max);
        if dist < 0.5 {
            assert!(
                (inclination - settings.mag.inclination_deg).abs() < 0.5,
                "{scenario}: inclination {inclination}"
            );
            assert!(
                (m.norm() / settings.mag.intensity_ut - 1.0).abs() < 0.01,
                "{scenario}: intensity {}",
                m.norm()
            );
        }
        // raw (uncalibrated) data is visibly off
        let raw = mean3(&rows, |r| r.sample.mag_ut);
        assert!((raw - m).norm() > 5.0);
    }
}
