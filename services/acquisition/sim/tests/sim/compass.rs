//! The paper's tilt-compensated compass, eqs. (1.1)-(1.2), applied to clean
//! simulated data recovers the magnetic azimuth of the unit's x axis: the
//! simulator's frames and signs agree with the formula.

use pns_sim::{Activity, Scenario, SimOutput, SimSettings, Simulator};

/// Iron-free, disturbance-free, noise-free sensors (the fixed mounting
/// offsets and sway kept; no unit drawn per seed).
fn clean() -> SimSettings {
    let mut s = SimSettings::default();
    s.variation.enabled = false;
    s.mag.hard_iron_ut = [0.0; 3];
    s.mag.soft_iron = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    s.mag.noise_ut = 0.0;
    s.mag.disturbances = false;
    s.accel.noise_mps2 = 0.0;
    s.accel.bias_std_mps2 = 0.0;
    s
}

/// Pitch and roll from a specific force (at rest: minus gravity).
fn tilt(f: [f64; 3]) -> (f64, f64) {
    let [fx, fy, fz] = f;
    let pitch = fx.atan2(fy.hypot(fz));
    let roll = (-fy).atan2(-fz);
    (pitch, roll)
}

/// The paper's eqs. (1.1)-(1.2): θ pitch, φ roll; azimuth = atan2(−Hy, Hx), degrees.
fn compass_deg(b: [f64; 3], pitch: f64, roll: f64) -> f64 {
    let [bx, by, bz] = b;
    let hx = bx * pitch.cos() + by * pitch.sin() * roll.sin() + bz * pitch.sin() * roll.cos();
    let hy = by * roll.cos() - bz * roll.sin();
    (-hy).atan2(hx).to_degrees()
}

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

fn mean(rows: &[SimOutput], f: impl Fn(&SimOutput) -> [f64; 3]) -> [f64; 3] {
    let mut m = [0.0; 3];
    for r in rows {
        for (a, b) in m.iter_mut().zip(f(r)) {
            *a += b / rows.len() as f64;
        }
    }
    m
}

/// Circular mean of angles in degrees.
fn mean_angle_deg(angles: impl Iterator<Item = f64>) -> f64 {
    let (s, c) = angles.fold((0.0, 0.0), |(s, c), a: f64| {
        (s + a.to_radians().sin(), c + a.to_radians().cos())
    });
    s.atan2(c).to_degrees()
}

#[test]
fn tilt_compensation_gives_the_magnetic_azimuth_sample_by_sample_with_true_attitude() {
    let settings = clean();
    let decl = settings.mag.declination_deg;
    let sim = Simulator::new(Scenario::Urban, &settings, 5).unwrap();
    let mut worst: f64 = 0.0;
    for out in sim.step_by(7) {
        let t = &out.truth;
        let az = compass_deg(
            out.sample.mag_ut,
            t.pitch_deg.to_radians(),
            t.roll_deg.to_radians(),
        );
        worst = worst.max(angle_diff_deg(az, t.yaw_deg - decl).abs());
    }
    assert!(worst < 1e-6, "worst error {worst}°");
}

#[test]
fn at_rest_with_mounting_offsets_the_accelerometer_tilt_gives_the_azimuth_within_a_degree() {
    for (pitch, roll, mis) in [(2.0, -3.0, 0.0), (8.0, 5.0, 30.0), (-6.0, 10.0, -100.0)] {
        let mut settings = clean();
        settings.mounting.pitch_deg = pitch;
        settings.mounting.roll_deg = roll;
        settings.mounting.yaw_misalignment_deg = mis;
        let decl = settings.mag.declination_deg;
        let rest: Vec<SimOutput> = Simulator::new(Scenario::Stadium, &settings, 11)
            .unwrap()
            .take_while(|o| o.truth.t_ns < 9_000_000_000)
            .collect();
        assert!(rest.iter().all(|o| o.truth.activity == Activity::Standing));
        let (p, r) = tilt(mean(&rest, |o| o.sample.acc_mps2));
        assert!(
            (p.to_degrees() - pitch).abs() < 0.3,
            "pitch {}",
            p.to_degrees()
        );
        assert!(
            (r.to_degrees() - roll).abs() < 0.3,
            "roll {}",
            r.to_degrees()
        );
        let az = compass_deg(mean(&rest, |o| o.sample.mag_ut), p, r);
        let truth = mean_angle_deg(rest.iter().map(|o| o.truth.yaw_deg)) - decl;
        assert!(
            angle_diff_deg(az, truth).abs() < 1.0,
            "azimuth {az} vs {truth}"
        );
    }
}

#[test]
fn while_walking_low_pass_tilt_compensation_tracks_the_azimuth_within_a_few_degrees() {
    let settings = clean();
    let decl = settings.mag.declination_deg;
    let rows: Vec<SimOutput> = Simulator::new(Scenario::Stadium, &settings, 3)
        .unwrap()
        .collect();
    // 2.2 s windows (two strides) while walking.
    let mut errors = Vec::new();
    for w in rows.chunks(220) {
        if !w.iter().all(|o| o.truth.activity == Activity::Walking) {
            continue;
        }
        let (p, r) = tilt(mean(w, |o| o.sample.acc_mps2));
        let az = compass_deg(mean(w, |o| o.sample.mag_ut), p, r);
        let truth = mean_angle_deg(w.iter().map(|o| o.truth.yaw_deg)) - decl;
        errors.push(angle_diff_deg(az, truth));
    }
    assert!(errors.len() > 300, "{} windows", errors.len());
    let worst = errors.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    let bias = errors.iter().sum::<f64>() / errors.len() as f64;
    println!("walking compass: bias {bias:.2}°, worst {worst:.2}°");
    assert!(worst < 4.0, "worst {worst}°");
}
