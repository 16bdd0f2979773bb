//! Determinism is a contract: the same seed gives bitwise identical
//! output; another seed gives other noise and drawn parameters on the same
//! route geometry.

use pns_sim::{Scenario, SimOutput, SimSettings, Simulator};

/// Every number of an output, as bits (NaN-safe comparison).
fn bits(o: &SimOutput) -> Vec<u64> {
    let s = &o.sample;
    let mut v = vec![s.t_ns];
    v.extend(
        s.acc_mps2
            .iter()
            .chain(&s.gyro_radps)
            .chain(&s.mag_ut)
            .map(|x| x.to_bits()),
    );
    v.push(s.temperature_c.to_bits());
    v.push(s.pressure_pa.map_or(1, f64::to_bits));
    if let Some(g) = s.gnss {
        v.extend(
            [
                g.lat_deg,
                g.lon_deg,
                g.alt_m,
                g.hacc_m,
                g.vacc_m,
                g.speed_mps,
                g.course_deg,
            ]
            .map(f64::to_bits),
        );
    }
    let t = &o.truth;
    v.extend(
        [
            t.east_m,
            t.north_m,
            t.up_m,
            t.heading_deg,
            t.yaw_deg,
            t.pitch_deg,
            t.roll_deg,
            t.disturbance_ut,
        ]
        .map(f64::to_bits),
    );
    v.extend(t.gyro_bias_radps.map(f64::to_bits));
    v.push(t.gnss_available.into());
    if let Some(st) = o.step {
        v.extend([
            st.index,
            st.t_ns,
            st.east_m.to_bits(),
            st.length_m.to_bits(),
        ]);
    }
    v
}

#[test]
fn the_same_seed_gives_bitwise_identical_runs() {
    for scenario in Scenario::ALL {
        let a = Simulator::new(scenario, &SimSettings::default(), 42).unwrap();
        let b = Simulator::new(scenario, &SimSettings::default(), 42).unwrap();
        assert_eq!(a.true_steps(), b.true_steps());
        assert_eq!(a.metadata(), b.metadata());
        // the whole (shortest) indoor walk, the start of the others
        let limit = if scenario == Scenario::Indoor {
            usize::MAX
        } else {
            20_000
        };
        let mut n = 0;
        for (x, y) in a.zip(b).take(limit) {
            assert_eq!(bits(&x), bits(&y), "{scenario} at {} ns", x.sample.t_ns);
            n += 1;
        }
        assert!(n > 10_000);
    }
}

#[test]
fn other_seeds_change_noise_and_parameters_not_the_place() {
    let settings = SimSettings::default();
    for scenario in Scenario::ALL {
        let a = Simulator::new(scenario, &settings, 1).unwrap();
        let b = Simulator::new(scenario, &settings, 2).unwrap();
        assert_eq!(a.route_length_m(), b.route_length_m());
        assert_ne!(
            a.sensor_truth().gyro_turn_on_bias_radps,
            b.sensor_truth().gyro_turn_on_bias_radps
        );
        assert_ne!(a.true_steps(), b.true_steps());
        // the magnetic environment belongs to the place
        let probe = |s: &Simulator| s.disturbance_enu_ut(10.0, 20.0, 0.0);
        assert_eq!(probe(&a), probe(&b));
        let xa: Vec<SimOutput> = a.take(2000).collect();
        let xb: Vec<SimOutput> = b.take(2000).collect();
        let same = xa
            .iter()
            .zip(&xb)
            .filter(|(x, y)| x.sample.acc_mps2 == y.sample.acc_mps2)
            .count();
        assert_eq!(same, 0);
        // before the walk both stand at the start
        assert_eq!(xa[0].truth.east_m, xb[0].truth.east_m);
    }
}

#[test]
fn samples_are_evenly_timed_to_the_nanosecond() {
    let sim = Simulator::new(Scenario::Indoor, &SimSettings::default(), 3).unwrap();
    let period = sim.sample_period_ns();
    assert_eq!(period, 10_000_000);
    let duration = sim.duration_ns();
    let mut count = 0u64;
    let mut last = 0;
    for (k, o) in sim.enumerate() {
        assert_eq!(o.sample.t_ns, k as u64 * period);
        assert_eq!(o.truth.t_ns, o.sample.t_ns);
        last = o.sample.t_ns;
        count += 1;
    }
    assert_eq!(last + period, duration);
    assert_eq!(count * period, duration);
}
