//! Every seed is its own unit, walker and receiver; the same seed the same
//! one; with `variation.enabled = false` the fixed settings.

use pns_sim::{Activity, Scenario, SensorTruth, SimSettings, Simulator};

fn truth(settings: &SimSettings, seed: u64) -> (Simulator, SensorTruth) {
    let sim = Simulator::new(Scenario::Stadium, settings, seed).unwrap();
    let truth = sim.sensor_truth();
    (sim, truth)
}

fn inside(value: f64, half: f64) -> bool {
    value.is_finite() && value.abs() <= half
}

#[test]
fn two_hundred_seeds_are_two_hundred_units_inside_the_stated_ranges() {
    let settings = SimSettings::default();
    let mut hard_irons = Vec::new();
    for seed in 0..200 {
        let (sim, t) = truth(&settings, seed);
        assert!(t.hard_iron_ut.iter().all(|&h| inside(h, 20.0)), "{t:?}");
        for (i, row) in t.soft_iron.iter().enumerate() {
            for (j, &s) in row.iter().enumerate() {
                let half = if i == j { 0.08 } else { 0.03 };
                let ideal = if i == j { 1.0 } else { 0.0 };
                assert!(inside(s - ideal, half), "seed {seed}: soft iron {row:?}");
                assert_eq!(s, t.soft_iron[j][i], "seed {seed}: soft iron not symmetric");
            }
        }
        assert!(inside(t.mounting_pitch_deg, 5.0) && inside(t.mounting_roll_deg, 5.0));
        assert!(t.mag_misalignment_deg.iter().all(|&a| inside(a, 2.0)));
        let bias_dps = t.gyro_turn_on_bias_radps.map(f64::to_degrees);
        assert!(bias_dps.iter().all(|&b| inside(b, 0.5)), "{bias_dps:?}");
        for (i, row) in t.gyro_gain.iter().enumerate() {
            assert!(inside(row[i] - 1.0, 0.01), "seed {seed}: gyro gain {row:?}");
        }
        let s = sim.settings_in_force();
        assert!((1.65..=2.0).contains(&s.gait.cadence_hz));
        let speed = 0.5 * (s.gait.speed_min_mps + s.gait.speed_max_mps);
        assert!((1.0..=1.7).contains(&speed), "seed {seed}: {speed} m/s");
        assert!((1.5..=3.0).contains(&s.gnss.open_sky_sigma_m));
        assert!((3.0..=6.0).contains(&s.gnss.urban_sigma_m));
        assert!((15.0..=60.0).contains(&s.gnss.correlation_time_s));
        hard_irons.push(t.hard_iron_ut);
    }
    // No two seeds share a unit.
    for (i, a) in hard_irons.iter().enumerate() {
        assert!(hard_irons[i + 1..].iter().all(|b| b != a), "seed {i}");
    }
    // The spread is the stated one, not a sliver of it.
    let max = hard_irons
        .iter()
        .flatten()
        .fold(0.0_f64, |m, h| m.max(h.abs()));
    assert!(max > 19.0, "largest hard iron {max} µT");
}

#[test]
fn the_same_seed_is_the_same_unit_walker_and_receiver() {
    let settings = SimSettings::default();
    let (a, ta) = truth(&settings, 31);
    let (b, tb) = truth(&settings, 31);
    assert_eq!(ta, tb);
    assert_eq!(a.drawn(), b.drawn());
    assert_eq!(a.settings_in_force(), b.settings_in_force());
    assert_eq!(a.metadata(), b.metadata());
    let (_, other) = truth(&settings, 32);
    assert_ne!(ta.hard_iron_ut, other.hard_iron_ut);
    assert_ne!(ta.gyro_turn_on_bias_radps, other.gyro_turn_on_bias_radps);
}

#[test]
fn without_variation_the_fixed_settings_are_the_unit() {
    let mut settings = SimSettings::default();
    settings.variation.enabled = false;
    for seed in [1, 2, 3] {
        let (sim, t) = truth(&settings, seed);
        assert!(sim.drawn().is_none());
        assert_eq!(sim.settings_in_force(), &settings);
        assert_eq!(t.hard_iron_ut, settings.mag.hard_iron_ut);
        assert_eq!(t.soft_iron, settings.mag.soft_iron);
        assert_eq!(t.mag_misalignment_deg, settings.mag.misalignment_deg);
        assert_eq!(t.mounting_pitch_deg, settings.mounting.pitch_deg);
        assert_eq!(t.mounting_roll_deg, settings.mounting.roll_deg);
        let metadata = sim.metadata();
        assert!(
            metadata
                .entries
                .iter()
                .all(|(k, _)| !k.starts_with("true_"))
        );
    }
}

#[test]
fn the_draws_leave_the_other_streams_as_they_were() {
    let varied = SimSettings::default();
    let mut fixed = varied.clone();
    fixed.variation.enabled = false;
    let (_, a) = truth(&varied, 4);
    let (_, b) = truth(&fixed, 4);
    assert_eq!(a.accel_bias_mps2, b.accel_bias_mps2);
    // the gyro's cross-axis terms are still the gyro settings' draws
    for i in 0..3 {
        for j in 0..3 {
            if i != j {
                assert_eq!(a.gyro_gain[i][j], b.gyro_gain[i][j]);
            }
        }
    }
    assert_ne!(a.gyro_turn_on_bias_radps, b.gyro_turn_on_bias_radps);
}

#[test]
fn the_unit_stands_at_its_drawn_mounting_and_the_metadata_says_so() {
    let settings = SimSettings::default();
    for seed in [5, 6] {
        let (sim, t) = truth(&settings, seed);
        let rest: Vec<_> = sim
            .clone()
            .take_while(|o| o.truth.activity == Activity::Standing)
            .collect();
        let n = rest.len() as f64;
        let pitch = rest.iter().map(|o| o.truth.pitch_deg).sum::<f64>() / n;
        let roll = rest.iter().map(|o| o.truth.roll_deg).sum::<f64>() / n;
        assert!(
            (pitch - t.mounting_pitch_deg).abs() < 0.3,
            "{pitch} vs {t:?}"
        );
        assert!((roll - t.mounting_roll_deg).abs() < 0.3, "{roll} vs {t:?}");
        let metadata = sim.metadata();
        let get = |k: &str| -> Vec<f64> {
            let (_, v) = metadata.entries.iter().find(|(key, _)| key == k).unwrap();
            v.split(' ').map(|x| x.parse().unwrap()).collect()
        };
        let hard = get("true_hard_iron_ut");
        for (m, h) in hard.iter().zip(t.hard_iron_ut) {
            assert!((m - h).abs() < 1e-5, "{hard:?} vs {:?}", t.hard_iron_ut);
        }
        assert!((get("true_mounting_roll_deg")[0] - t.mounting_roll_deg).abs() < 1e-5);
        assert_eq!(get("true_soft_iron").len(), 9);
        let walker = sim.drawn().unwrap().walker;
        assert!((get("walker_height_m")[0] - walker.height_m).abs() < 1e-5);
    }
}

#[test]
fn a_drawn_walker_walks_at_its_own_cadence() {
    let settings = SimSettings::default();
    let mut cadences = Vec::new();
    for seed in [7, 8, 9, 10] {
        let sim = Simulator::new(Scenario::Stadium, &settings, seed).unwrap();
        let drawn = sim.drawn().unwrap().walker;
        let steps: Vec<_> = sim.true_steps().iter().filter(|s| !s.in_place).collect();
        let span_s = (steps.last().unwrap().t_ns - steps[0].t_ns) as f64 * 1e-9;
        let cadence = (steps.len() - 1) as f64 / span_s;
        // the legs' speeds spread around the usual one, and with them the cadence
        assert!(
            (cadence / drawn.cadence_hz - 1.0).abs() < 0.06,
            "seed {seed}: {cadence} Hz walked, {} drawn",
            drawn.cadence_hz
        );
        cadences.push(cadence);
    }
    let spread = cadences.iter().fold(f64::MIN, |m, &c| m.max(c))
        - cadences.iter().fold(f64::MAX, |m, &c| m.min(c));
    assert!(spread > 0.02, "{cadences:?}");
}
