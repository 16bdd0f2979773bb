use pns_acquisition_core::sim::*;

#[test]
fn explore() {
    for sc in Scenario::ALL {
        let t0 = std::time::Instant::now();
        let sim = Simulator::new(sc, &SimSettings::default(), 7).unwrap();
        let steps = sim.true_steps().to_vec();
        let len = sim.route_length_m();
        let dur = sim.duration_ns();
        let outs: Vec<SimOutput> = sim.collect();
        let el = t0.elapsed();
        let sum_len: f64 = steps.iter().map(|s| s.length_m).sum();
        let last = outs.last().unwrap();
        let maxdist = outs.iter().map(|o| o.truth.disturbance_ut).fold(0.0, f64::max);
        let mut d: Vec<f64> = outs.iter().filter(|o| o.truth.activity == Activity::Walking).map(|o| o.truth.disturbance_ut).collect();
        d.sort_by(f64::total_cmp);
        let med = d.get(d.len() / 2).copied().unwrap_or(0.0);
        let p90 = d.get(d.len() * 9 / 10).copied().unwrap_or(0.0);
        let gnss = outs.iter().filter(|o| o.sample.gnss.is_some()).count();
        let maxup = outs.iter().map(|o| o.truth.up_m).fold(f64::MIN, f64::max);
        println!("{sc}: {:?} samples {} dur {} s len {len:.2} sum {sum_len:.2} steps {} end ({:.2},{:.2},{:.2}) maxdist {maxdist:.2} med {med:.2} p90 {p90:.2} gnss {gnss} maxup {maxup:.3}",
            el, outs.len(), dur as f64 * 1e-9, steps.len(), last.truth.east_m, last.truth.north_m, last.truth.up_m);
        let mut min_acc = f64::MAX; let mut max_acc = f64::MIN;
        for o in &outs { let a = o.sample.acc_mps2; let n = (a[0]*a[0]+a[1]*a[1]+a[2]*a[2]).sqrt(); min_acc = min_acc.min(n); max_acc = max_acc.max(n); }
        let maxg = outs.iter().map(|o| o.sample.gyro_radps[2].abs().to_degrees()).fold(0.0, f64::max);
        println!("  |acc| range {min_acc:.2}..{max_acc:.2}, max |gz| {maxg:.1} dps");
    }
}
