use pns_acquisition_core::sim::*;
#[test]
fn dump() {
    let mut s = SimSettings::default();
    s.accel.noise_mps2 = 0.0;
    let sim = Simulator::new(Scenario::Stadium, &s, 7).unwrap();
    let g = sim.sensor_truth().gravity_mps2;
    let steps = sim.true_steps().to_vec();
    let first_walk = steps.iter().find(|st| !st.in_place).unwrap().t_ns;
    let rows: Vec<SimOutput> = sim.collect();
    let k0 = (first_walk / 10_000_000) as usize - 80;
    for o in &rows[k0..k0 + 400] {
        let v = -o.sample.acc_mps2[2] - g;
        let f = o.sample.acc_mps2[0] - 0.035 * g; // remove pitch projection roughly
        let l = o.sample.acc_mps2[1];
        let bar = |x: f64| {
            let n = ((x + 6.0) * 4.0).clamp(0.0, 60.0) as usize;
            format!(
                "{:>60}",
                "#".repeat(n.min(60)).chars().rev().collect::<String>()
            )
        };
        let mark = if o.step.is_some() { "HS" } else { "  " };
        println!(
            "{:7.2} {mark} v {:6.2} f {:6.2} l {:6.2} gz {:7.2} {}",
            o.truth.t_ns as f64 * 1e-9,
            v,
            f,
            l,
            o.sample.gyro_radps[2].to_degrees(),
            &bar(v)[30..]
        );
    }
}
