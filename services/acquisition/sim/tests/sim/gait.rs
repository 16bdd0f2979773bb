//! Gait physics: heel-strike peaks at the true steps, and the sensors are
//! consistent with the truth (the accelerometer integrates to the true
//! trajectory, the gyroscope to the true attitude).

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use pns_sim::{Activity, Scenario, SimOutput, SimSettings, Simulator};

/// Perfect inertial sensors.
fn perfect(rate_hz: f64) -> SimSettings {
    let mut s = SimSettings::default();
    s.variation.enabled = false;
    s.rate_hz = rate_hz;
    s.accel.noise_mps2 = 0.0;
    s.accel.bias_std_mps2 = 0.0;
    s.gyro.noise_density_dps_per_rthz = 0.0;
    s.gyro.turn_on_bias_std_dps = 0.0;
    s.gyro.bias_instability_dps = 0.0;
    s.gyro.scale_factor_std_pct = 0.0;
    s.gyro.cross_axis_std_pct = 0.0;
    s.gyro.temperature_coeff_dps_per_c = 0.0;
    s.gyro.earth_rate = false;
    s
}

fn attitude(o: &SimOutput) -> Rotation3<f64> {
    Rotation3::from_euler_angles(
        o.truth.roll_deg.to_radians(),
        o.truth.pitch_deg.to_radians(),
        o.truth.yaw_deg.to_radians(),
    )
}

/// Vertical specific force minus gravity, m/s² (positive = pushed up).
fn vertical(o: &SimOutput, g: f64) -> f64 {
    -o.sample.acc_mps2[2] - g
}

#[test]
fn every_walking_step_has_its_heel_strike_peak_near_the_true_step() {
    for (scenario, seed) in [
        (Scenario::Stadium, 1),
        (Scenario::Urban, 2),
        (Scenario::Indoor, 3),
    ] {
        let sim = Simulator::new(scenario, &SimSettings::default(), seed).unwrap();
        let g = sim.sensor_truth().gravity_mps2;
        let period = sim.sample_period_ns();
        let steps = sim.true_steps().to_vec();
        // The steps that start and end a walk are shorter than the usual
        // one, and rise, fall and strike less.
        let usual = sim.usual_step_m();
        let rows: Vec<SimOutput> = sim.collect();
        let at = |t_ns: u64| (t_ns / period) as usize;
        let mut checked = 0;
        let mut in_place_peaks = Vec::new();
        let mut walking_peaks = Vec::new();
        for w in steps.windows(3) {
            let [prev, step, next] = w else {
                unreachable!()
            };
            let k = at(step.t_ns);
            let activity = rows[k].truth.activity;
            // Step window: half-way to the neighbours.
            let lo = at(step.t_ns - (step.t_ns - prev.t_ns) / 2);
            let hi = at(step.t_ns + (next.t_ns - step.t_ns) / 2);
            let near = at(step.t_ns - 100_000_000)..=at(step.t_ns + 100_000_000);
            let peak = rows[near]
                .iter()
                .map(|o| vertical(o, g))
                .fold(f64::MIN, f64::max);
            let window = rows[lo..=hi]
                .iter()
                .map(|o| vertical(o, g))
                .fold(f64::MIN, f64::max);
            if step.in_place {
                in_place_peaks.push(peak);
                continue;
            }
            // Steady level walking: both neighbours are walking steps too,
            // all three near the usual length (a U-turn's slow steps, 0.8
            // of it, land softly).
            let steady = !prev.in_place
                && !next.in_place
                && [prev, step, next].iter().all(|s| s.length_m > 0.85 * usual)
                && next.t_ns - step.t_ns < 800_000_000
                && step.t_ns - prev.t_ns < 800_000_000
                && activity == Activity::Walking
                && rows[at(prev.t_ns)].truth.activity == Activity::Walking
                && rows[at(next.t_ns)].truth.activity == Activity::Walking;
            if !steady {
                continue;
            }
            walking_peaks.push(peak);
            assert!(peak > 2.0, "{scenario}: step {} peak {peak}", step.index);
            assert!(
                peak >= window,
                "{scenario}: step {} peak {peak} < window max {window}",
                step.index
            );
            checked += 1;
        }
        assert!(checked > 400, "{scenario}: {checked} steps checked");
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        if !in_place_peaks.is_empty() {
            assert!(
                mean(&in_place_peaks) < 0.5 * mean(&walking_peaks),
                "in place {} vs walking {}",
                mean(&in_place_peaks),
                mean(&walking_peaks)
            );
        }
        let wp = mean(&walking_peaks);
        println!(
            "{scenario}: {checked} steps, mean peak {wp:.2}, in place {:.2}",
            if in_place_peaks.is_empty() {
                0.0
            } else {
                mean(&in_place_peaks)
            }
        );
        // The vertical amplitude follows the walker's pendulum: a short
        // leg and long steps rise 8 cm and land hard.
        assert!(
            wp > 3.0 && wp < 8.0,
            "{scenario}: mean heel-strike peak {wp}"
        );
    }
}

#[test]
fn stairs_up_push_harder_than_level_walking_and_stairs_down_land_harder() {
    let sim = Simulator::new(Scenario::Indoor, &SimSettings::default(), 4).unwrap();
    let g = sim.sensor_truth().gravity_mps2;
    let rows: Vec<SimOutput> = sim.collect();
    let stairs: Vec<&SimOutput> = rows
        .iter()
        .filter(|o| o.truth.activity == Activity::Stairs)
        .collect();
    assert!(stairs.len() > 2 * 18 * 50, "{} stair samples", stairs.len());
    let up_max = stairs
        .iter()
        .filter(|o| o.truth.t_ns < 200_000_000_000)
        .map(|o| vertical(o, g))
        .fold(f64::MIN, f64::max);
    let down_max = stairs
        .iter()
        .filter(|o| o.truth.t_ns > 200_000_000_000)
        .map(|o| vertical(o, g))
        .fold(f64::MIN, f64::max);
    println!("stairs up max {up_max:.2} down max {down_max:.2}");
    assert!(up_max > 3.0, "{up_max}");
    assert!(down_max > 4.5, "{down_max}");
}

/// Strapdown integration of perfect accelerometer data with the true
/// attitude reproduces the true trajectory: the specific force is the
/// second derivative of the truth position, minus gravity.
#[test]
fn the_accelerometer_integrates_to_the_true_trajectory() {
    let settings = perfect(400.0);
    let sim = Simulator::new(Scenario::Indoor, &settings, 8).unwrap();
    let g = sim.sensor_truth().gravity_mps2;
    let dt = sim.sample_period_ns() as f64 * 1e-9;
    // From the last standstill before walking (velocity zero) through 110 s
    // of corridors, corners and the staircase up.
    let rows: Vec<SimOutput> = sim.collect();
    let start = rows
        .iter()
        .rposition(|o| o.truth.activity != Activity::Walking && o.truth.t_ns < 60_000_000_000)
        .unwrap();
    let window = &rows[start..start + (110.0 / dt) as usize];
    assert!(window.iter().any(|o| o.truth.activity == Activity::Stairs));
    let accel_enu = |o: &SimOutput| {
        let f_ned = attitude(o) * Vector3::from(o.sample.acc_mps2);
        let a_ned = f_ned + Vector3::new(0.0, 0.0, g);
        Vector3::new(a_ned.y, a_ned.x, -a_ned.z)
    };
    let first = window.first().unwrap();
    let mut p = Vector3::new(first.truth.east_m, first.truth.north_m, first.truth.up_m);
    let mut v = Vector3::zeros();
    let mut a_prev = accel_enu(first);
    let mut worst_h: f64 = 0.0;
    let mut worst_v: f64 = 0.0;
    for o in &window[1..] {
        let a = accel_enu(o);
        let v_next = v + (a + a_prev) * (0.5 * dt);
        p += (v + v_next) * (0.5 * dt) + (a_prev - a) * (dt * dt / 12.0);
        v = v_next;
        a_prev = a;
        let truth = Vector3::new(o.truth.east_m, o.truth.north_m, o.truth.up_m);
        let e = p - truth;
        worst_h = worst_h.max(e.x.hypot(e.y));
        worst_v = worst_v.max(e.z.abs());
    }
    let walked = {
        let last = window.last().unwrap();
        (last.truth.east_m - first.truth.east_m).hypot(last.truth.north_m - first.truth.north_m)
    };
    println!(
        "accel integration: walked {walked:.1} m, horizontal {worst_h:.4} m, vertical {worst_v:.4} m"
    );
    assert!(walked > 40.0, "walked {walked} m");
    assert!(
        worst_h < 0.01,
        "horizontal error {worst_h} m after {walked} m"
    );
    assert!(worst_v < 0.01, "vertical error {worst_v} m");
}

/// Integrating perfect gyro data from the true initial attitude reproduces
/// the true attitude, through the calibration turns and walking.
#[test]
fn the_gyroscope_integrates_to_the_true_attitude() {
    let settings = perfect(200.0);
    let sim = Simulator::new(Scenario::Indoor, &settings, 2).unwrap();
    let dt = sim.sample_period_ns() as f64 * 1e-9;
    let rows: Vec<SimOutput> = sim.take((150.0 / dt) as usize).collect();
    let first = rows.first().unwrap();
    let mut q = UnitQuaternion::from_rotation_matrix(&attitude(first));
    let mut prev = Vector3::from(first.sample.gyro_radps);
    let mut worst: f64 = 0.0;
    for o in &rows[1..] {
        let w = Vector3::from(o.sample.gyro_radps);
        // second-order (mid-point rate + coning) update in the body frame
        let mid = (w + prev) * 0.5;
        let coning = prev.cross(&w) * (dt * dt / 12.0);
        q *= UnitQuaternion::from_scaled_axis(mid * dt + coning);
        prev = w;
        let truth = UnitQuaternion::from_rotation_matrix(&attitude(o));
        worst = worst.max(q.angle_to(&truth).to_degrees());
    }
    println!("gyro integration: worst {worst:.5}°");
    assert!(worst < 0.02, "attitude error {worst}°");
}

#[test]
fn the_waist_oscillates_a_few_centimetres_around_the_level_path() {
    let sim = Simulator::new(Scenario::Stadium, &SimSettings::default(), 5).unwrap();
    let ups: Vec<f64> = sim
        .filter(|o| o.truth.activity == Activity::Walking)
        .map(|o| o.truth.up_m)
        .collect();
    let max = ups.iter().copied().fold(f64::MIN, f64::max);
    let min = ups.iter().copied().fold(f64::MAX, f64::min);
    println!("vertical span {:.3}", max - min);
    assert!(
        max - min > 0.02 && max - min < 0.10,
        "vertical span {}",
        max - min
    );
}
