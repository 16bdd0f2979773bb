//! Route geometry and the step schedule.

use super::run;
use pns_sim::{Activity, Scenario, SimOutput, SimSettings, Simulator, TruthStep};

fn horizontal(a: &SimOutput, b: &SimOutput) -> f64 {
    (a.truth.east_m - b.truth.east_m).hypot(a.truth.north_m - b.truth.north_m)
}

#[test]
fn stadium_laps_are_400_m_and_the_route_closes() {
    let settings = SimSettings::default();
    let laps = f64::from(settings.route.stadium_laps);
    let (sim, rows) = run(Scenario::Stadium, &settings, 1);
    let lap = sim.route_length_m() / laps;
    assert!((lap - 400.0).abs() < 4.0, "lap {lap} m");
    let (first, last) = (rows.first().unwrap(), rows.last().unwrap());
    assert!(
        horizontal(first, last) < 1.0,
        "end {} m from the start",
        horizontal(first, last)
    );
    // The track is 2 × 36.8 m wide and 84.39 + 2 × 36.8 m long.
    let far = rows
        .iter()
        .map(|o| horizontal(first, o))
        .fold(0.0, f64::max);
    let diagonal = (2.0_f64 * 36.8).hypot(84.39 + 2.0 * 36.8);
    assert!(
        far < diagonal && far > 84.39 + 36.8,
        "farthest point {far} m"
    );
    // The distance along the truth positions of the steps matches the route.
    let steps = sim.true_steps();
    let along: f64 = steps
        .windows(2)
        .map(|w| (w[1].east_m - w[0].east_m).hypot(w[1].north_m - w[0].north_m))
        .sum();
    assert!((along - sim.route_length_m()).abs() < 0.5, "{along}");
}

#[test]
fn urban_is_a_1_3_km_walk_out_and_back() {
    let (sim, rows) = run(Scenario::Urban, &SimSettings::default(), 3);
    let length = sim.route_length_m();
    assert!((length - 1331.5).abs() < 15.0, "{length} m");
    let first = rows.first().unwrap();
    let last = rows.last().unwrap();
    // Back on the other side of the street.
    assert!(horizontal(first, last) < 3.0);
    let far = rows
        .iter()
        .map(|o| horizontal(first, o))
        .fold(0.0, f64::max);
    assert!(far > 300.0 && far < 665.0, "{far}");
    // Same streets back: the last leg is walked opposite to the first.
    let walking: Vec<&SimOutput> = rows
        .iter()
        .filter(|o| o.truth.activity == Activity::Walking)
        .collect();
    let out = walking[500].truth.heading_deg;
    let back = walking[walking.len() - 500].truth.heading_deg;
    assert!(
        ((back - out).rem_euclid(360.0) - 180.0).abs() < 1e-6,
        "{out}° then {back}°"
    );
}

#[test]
fn indoor_climbs_one_floor_and_comes_back_without_gnss() {
    let settings = SimSettings::default();
    let (sim, rows) = run(Scenario::Indoor, &settings, 4);
    let top = rows.iter().map(|o| o.truth.up_m).fold(f64::MIN, f64::max);
    let floor = f64::from(settings.route.indoor_stair_steps) * settings.route.stair_rise_m;
    assert!((top - floor).abs() < 0.1, "top {top} m, floor {floor} m");
    assert!(
        rows.iter()
            .all(|o| o.sample.gnss.is_none() && !o.truth.gnss_available)
    );
    let stair_steps: Vec<&TruthStep> = sim
        .true_steps()
        .windows(2)
        .filter(|w| (w[1].up_m - w[0].up_m).abs() > 0.08)
        .map(|w| &w[1])
        .collect();
    assert!(
        stair_steps.len() >= 2 * 17 && stair_steps.len() <= 2 * 19,
        "{} steps change floor height",
        stair_steps.len()
    );
    for s in &stair_steps {
        assert!(
            (s.length_m - settings.route.stair_going_m).abs() < 0.01,
            "{s:?}"
        );
    }
    let (first, last) = (rows.first().unwrap(), rows.last().unwrap());
    assert!(horizontal(first, last) < 0.5 && last.truth.up_m.abs() < 0.05);
    assert!(rows.iter().any(|o| o.truth.activity == Activity::Stairs));
    // Corridor legs 20-60 m: the walk takes a few minutes.
    let length = sim.route_length_m();
    assert!(length > 300.0 && length < 600.0, "{length}");
}

#[test]
fn step_lengths_add_up_to_the_route_and_match_the_step_positions() {
    for scenario in Scenario::ALL {
        let (sim, rows) = run(scenario, &SimSettings::default(), 5);
        let steps = sim.true_steps();
        let total: f64 = steps.iter().map(|s| s.length_m).sum();
        assert!(
            (total - sim.route_length_m()).abs() < 1e-6,
            "{scenario}: {total}"
        );
        for (i, s) in steps.iter().enumerate() {
            assert_eq!(s.index, i as u64);
            assert_eq!(s.in_place, s.length_m == 0.0);
        }
        for w in steps.windows(2) {
            let chord = (w[1].east_m - w[0].east_m).hypot(w[1].north_m - w[0].north_m);
            assert!(
                chord <= w[1].length_m + 1e-6,
                "{scenario}: chord {chord} > {:?}",
                w[1]
            );
            assert!(
                chord > w[1].length_m * 0.9 - 0.01,
                "{scenario}: chord {chord} vs {:?}",
                w[1]
            );
        }
        // The unit is within a few centimetres of the step position at the heel strike.
        let period = sim.sample_period_ns();
        for s in steps {
            let o = &rows[(s.t_ns / period) as usize];
            let d = (o.truth.east_m - s.east_m).hypot(o.truth.north_m - s.north_m);
            assert!(d < 0.06, "{scenario}: {d} m at step {}", s.index);
        }
        // Every step is reported exactly once, on the sample after it.
        let reported: Vec<TruthStep> = rows.iter().filter_map(|o| o.step).collect();
        assert_eq!(reported.as_slice(), steps);
        for o in rows.iter().filter(|o| o.step.is_some()) {
            let s = o.step.unwrap();
            assert!(s.t_ns <= o.truth.t_ns && o.truth.t_ns - s.t_ns < period);
        }
    }
}

#[test]
fn cadence_is_about_1_8_hz_with_the_configured_variability() {
    for (pct, seed) in [(3.0, 6), (6.0, 7)] {
        let mut settings = SimSettings::default();
        settings.gait.step_duration_std_pct = pct;
        settings.route.stadium_laps = 2;
        let (sim, rows) = run(Scenario::Stadium, &settings, seed);
        let period = sim.sample_period_ns();
        let walking =
            |s: &TruthStep| rows[(s.t_ns / period) as usize].truth.activity == Activity::Walking;
        let durations: Vec<f64> = sim
            .true_steps()
            .windows(2)
            .filter(|w| !w[0].in_place && !w[1].in_place && walking(&w[0]) && walking(&w[1]))
            .map(|w| (w[1].t_ns - w[0].t_ns) as f64 * 1e-9)
            .collect();
        assert!(durations.len() > 950, "{}", durations.len());
        let mut sorted = durations.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        assert!(
            (1.0 / median - 1.8).abs() < 0.1,
            "cadence {} Hz",
            1.0 / median
        );
        // Step-to-step changes: σ(Δ) = √2 σ when the cadence is steady.
        let rel: Vec<f64> = durations.windows(2).map(|w| w[1] / w[0] - 1.0).collect();
        let mean = rel.iter().sum::<f64>() / rel.len() as f64;
        let sd = (rel.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / rel.len() as f64).sqrt();
        let expected = std::f64::consts::SQRT_2 * pct / 100.0;
        assert!(
            (sd / expected - 1.0).abs() < 0.2,
            "step-to-step sd {sd} vs {expected}"
        );
        // Step lengths: speed / cadence, 1.2-1.6 m/s at ~1.8 Hz.
        let lengths: Vec<f64> = sim
            .true_steps()
            .iter()
            .filter(|s| !s.in_place)
            .map(|s| s.length_m)
            .collect();
        let mean_len = lengths.iter().sum::<f64>() / lengths.len() as f64;
        assert!(mean_len > 0.65 && mean_len < 0.88, "mean step {mean_len} m");
    }
}

#[test]
fn the_calibration_turn_is_two_slow_turns_on_the_spot() {
    let mut clean = SimSettings::default();
    clean.variation.enabled = false;
    clean.gyro.scale_factor_std_pct = 0.0;
    clean.gyro.cross_axis_std_pct = 0.0;
    clean.gyro.turn_on_bias_std_dps = 0.0;
    clean.gyro.bias_instability_dps = 0.0;
    clean.gyro.temperature_coeff_dps_per_c = 0.0;
    for (settings, tolerance_deg) in [(clean, 0.5_f64), (SimSettings::default(), 45.0)] {
        let turning = Scenario::ALL
            .into_iter()
            .filter(|s| s.calibration_turn() != Some(false));
        for scenario in turning {
            let sim = Simulator::new(scenario, &settings, 8).unwrap();
            let rows: Vec<SimOutput> = sim
                .clone()
                .take_while(|o| o.truth.t_ns < 60_000_000_000)
                .collect();
            let dt = sim.sample_period_ns() as f64 * 1e-9;
            let start = rows
                .iter()
                .position(|o| o.truth.activity == Activity::TurningOnSpot)
                .unwrap();
            let end = rows
                .iter()
                .position(|o| o.truth.activity == Activity::Walking)
                .unwrap();
            let turn: Vec<&SimOutput> = rows[start..end].iter().collect();
            // Up to the gait decaying after the turn, everything in between is turning or pausing.
            assert!(turn.iter().all(|o| matches!(
                o.truth.activity,
                Activity::TurningOnSpot | Activity::Standing
            )));
            let integral: f64 = turn
                .iter()
                .map(|o| o.sample.gyro_radps[2] * dt)
                .sum::<f64>()
                .to_degrees();
            assert!(
                (integral - 720.0).abs() < tolerance_deg.max(3.0),
                "{scenario}: {integral}°"
            );
            // The body z axis is tilted by the mounting: the yaw rate is
            // (ω_y sin φ + ω_z cos φ) / cos θ.
            let yaw: f64 = turn
                .iter()
                .map(|o| {
                    let [_, wy, wz] = o.sample.gyro_radps;
                    let (roll, pitch) = (
                        o.truth.roll_deg.to_radians(),
                        o.truth.pitch_deg.to_radians(),
                    );
                    (wy * roll.sin() + wz * roll.cos()) / pitch.cos() * dt
                })
                .sum::<f64>()
                .to_degrees();
            assert!(
                (yaw - 720.0).abs() < tolerance_deg,
                "{scenario}: yaw {yaw}°"
            );
            // Slow turns: ~25 °/s plateau plus sway.
            let busy: Vec<f64> = turn
                .iter()
                .filter(|o| o.truth.activity == Activity::TurningOnSpot)
                .map(|o| o.sample.gyro_radps[2].to_degrees())
                .collect();
            let mean_rate = busy.iter().sum::<f64>() / busy.len() as f64;
            assert!(mean_rate > 18.0 && mean_rate < 30.0, "{mean_rate} °/s");
            // Steps in place at about 1 Hz.
            let in_place = sim
                .true_steps()
                .iter()
                .filter(|s| s.in_place && s.t_ns < 60_000_000_000)
                .count();
            let turning_s = busy.len() as f64 * dt;
            let rate = in_place as f64 / turning_s;
            if scenario != Scenario::Indoor {
                assert!((rate - 1.0).abs() < 0.15, "{scenario}: {rate} steps/s");
            }
            // Back to the start heading.
            let h0 = rows[0].truth.heading_deg;
            let h1 = rows[end].truth.heading_deg;
            assert!(((h1 - h0 + 540.0) % 360.0 - 180.0).abs() < 1e-6);
        }
    }
}

#[test]
fn without_the_calibration_turn_the_walk_starts_after_the_standstill() {
    let mut settings = SimSettings::default();
    settings.route.calibration_turn = false;
    settings.route.start_standstill_s = 4.0;
    let (sim, rows) = run(Scenario::Stadium, &settings, 1);
    assert!(sim.true_steps().iter().all(|s| !s.in_place));
    let first_move = rows
        .iter()
        .position(|o| o.truth.activity != Activity::Standing)
        .unwrap();
    let t = rows[first_move].truth.t_ns as f64 * 1e-9;
    assert!((t - 4.0).abs() < 0.05, "{t}");
    let s = sim.true_steps().first().unwrap();
    assert!(s.t_ns > 4_300_000_000 && s.t_ns < 5_000_000_000);
}

#[test]
fn commute_is_the_urban_walk_switched_on_and_walked_with_positions_only() {
    // The settings ask for a calibration turn; the commute has none.
    let settings = SimSettings::default();
    assert!(settings.route.calibration_turn && settings.gnss.velocity);
    let (sim, rows) = run(Scenario::Commute, &settings, 3);
    let urban = Simulator::new(Scenario::Urban, &settings, 3).unwrap();
    assert_eq!(sim.route_length_m(), urban.route_length_m());
    assert!(
        rows.iter()
            .all(|o| o.truth.activity != Activity::TurningOnSpot)
    );
    assert!(sim.true_steps().iter().all(|s| !s.in_place));
    let first_move = rows
        .iter()
        .position(|o| o.truth.activity != Activity::Standing)
        .unwrap();
    let t = rows[first_move].truth.t_ns as f64 * 1e-9;
    assert!((t - settings.route.start_standstill_s).abs() < 0.05, "{t}");
    // Fixes, but none with a speed or a course.
    let fixes: Vec<_> = rows.iter().filter_map(|o| o.sample.gnss).collect();
    assert!(fixes.len() > 600, "{} fixes", fixes.len());
    assert!(
        fixes
            .iter()
            .all(|f| f.course_deg.is_nan() && f.speed_mps.is_nan() && f.hacc_m > 0.0)
    );
    // The same streets and the same parked cars as urban (to rounding: the
    // urban route's heading has the calibration turns' 720° in it).
    for o in rows.iter().step_by(997) {
        let (e, n, u) = (o.truth.east_m, o.truth.north_m, o.truth.up_m);
        let [a, b] = [&sim, &urban].map(|s| s.disturbance_enu_ut(e, n, u));
        let diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-9 * (1.0 + a[0].abs()), "{a:?} vs {b:?}");
    }
    let in_force = sim.settings_in_force();
    assert!(!in_force.route.calibration_turn && !in_force.gnss.velocity);
    let get = |k: &str| {
        let m = sim.metadata();
        m.entries
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(get("calibration_turn").as_deref(), Some("false"));
    assert_eq!(get("gnss_velocity").as_deref(), Some("false"));
    assert_eq!(get("scenario").as_deref(), Some("commute"));
}

#[test]
fn laps_and_scales_resize_the_routes() {
    let mut settings = SimSettings::default();
    settings.route.stadium_laps = 1;
    settings.route.urban_scale = 0.5;
    let stadium = Simulator::new(Scenario::Stadium, &settings, 1).unwrap();
    assert!((stadium.route_length_m() - 400.0).abs() < 0.01);
    let urban = Simulator::new(Scenario::Urban, &settings, 1).unwrap();
    assert!(urban.route_length_m() < 700.0);
}

/// The standing spells of a run longer than a second, (start, length), s.
fn standing_spells(rows: &[SimOutput]) -> Vec<(f64, f64)> {
    let mut spells = Vec::new();
    let mut since: Option<f64> = None;
    for o in rows {
        let t = o.sample.t_ns as f64 * 1e-9;
        match (o.truth.activity == Activity::Standing, since) {
            (true, None) => since = Some(t),
            (false, Some(s)) => {
                if t - s > 1.0 {
                    spells.push((s, t - s));
                }
                since = None;
            }
            _ => {}
        }
    }
    spells.extend(since.map(|s| {
        (
            s,
            rows.last().map_or(s, |o| o.sample.t_ns as f64 * 1e-9) - s,
        )
    }));
    spells
}

#[test]
fn the_urban_walker_waits_at_the_crossings_it_drew_and_walks_through_the_others() {
    let mut settings = SimSettings::default();
    settings.variation.enabled = false;
    settings.route.calibration_turn = false;
    settings.route.urban_crossing_waits_s = [12.0, 0.0, 20.0, 0.0, 0.0, 7.0];
    let (_, rows) = run(Scenario::Urban, &settings, 3);
    let spells = standing_spells(&rows);
    // The start's standstill, the three waits in their order, the end's.
    let lengths: Vec<f64> = spells.iter().map(|s| s.1).collect();
    assert_eq!(lengths.len(), 5, "{spells:?}");
    for (got, want) in lengths[1..4].iter().zip([12.0, 20.0, 7.0]) {
        assert!((got - want).abs() < 0.5, "{spells:?}");
    }
    // Drawn per walker: about half of the crossings, 5-30 s each.
    let drawn: Vec<f64> = (0..200)
        .flat_map(|seed| {
            SimSettings::default()
                .variation
                .draw(seed)
                .walker
                .crossing_waits_s
        })
        .collect();
    let waits: Vec<f64> = drawn.iter().copied().filter(|w| *w > 0.0).collect();
    let share = waits.len() as f64 / drawn.len() as f64;
    assert!((0.45..0.55).contains(&share), "{share}");
    assert!(waits.iter().all(|w| (5.0..=30.0).contains(w)));
}

#[test]
fn an_asymmetric_walker_steps_longer_and_slower_on_one_foot() {
    let mut settings = SimSettings::default();
    settings.variation.enabled = false;
    settings.gait.step_asymmetry_pct = 6.0;
    let sim = Simulator::new(Scenario::Stadium, &settings, 4).unwrap();
    let steps: Vec<&TruthStep> = sim.true_steps().iter().filter(|s| !s.in_place).collect();
    // Pairs of steady steps: each step against the next one.
    let ratios: Vec<f64> = steps
        .windows(2)
        .map(|w| w[0].length_m / w[1].length_m)
        .filter(|r| (0.8..1.25).contains(r))
        .collect();
    let (mut even, mut odd) = (Vec::new(), Vec::new());
    for (k, r) in ratios.iter().enumerate() {
        if k % 2 == 0 {
            even.push(*r)
        } else {
            odd.push(*r)
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // One foot's step over the other's is 1.06 one way and 1/1.06 the
    // other (3 % step-to-step noise on each).
    let (a, b) = (mean(&even), mean(&odd));
    let (long, short) = (a.max(b), a.min(b));
    assert!((long - 1.06).abs() < 0.015, "{long} {short}");
    assert!((short - 1.0 / 1.06).abs() < 0.015, "{long} {short}");
}
