//! Settings validation, scenario names, metadata and the truth files.

use pns_sim::{
    STEPS_HEADER, Scenario, SimError, SimOutput, SimSettings, Simulator, TRUTH_HEADER, TruthWriter,
};

fn rejected(change: impl FnOnce(&mut SimSettings), field: &str) {
    let mut s = SimSettings::default();
    change(&mut s);
    match s.validate() {
        Err(SimError::InvalidSetting { name, .. }) => assert_eq!(name, field),
        other => panic!("{field}: {other:?}"),
    }
    assert!(Simulator::new(Scenario::Stadium, &s, 0).is_err());
}

#[test]
fn defaults_are_valid() {
    assert_eq!(SimSettings::default().validate(), Ok(()));
}

#[test]
fn nonsense_settings_are_rejected_with_their_name() {
    rejected(|s| s.rate_hz = -100.0, "rate_hz");
    rejected(|s| s.rate_hz = f64::NAN, "rate_hz");
    rejected(|s| s.truth_rate_hz = 0.0, "truth_rate_hz");
    rejected(|s| s.truth_rate_hz = 1000.0, "truth_rate_hz");
    rejected(|s| s.gait.cadence_hz = 0.0, "gait.cadence_hz");
    rejected(|s| s.gait.speed_max_mps = 1.0, "gait.speed_max_mps");
    rejected(
        |s| s.gait.step_duration_std_pct = -1.0,
        "gait.step_duration_std_pct",
    );
    rejected(|s| s.route.stadium_laps = 0, "route.stadium_laps");
    rejected(|s| s.route.stair_rise_m = 2.0, "route.stair_rise_m");
    rejected(|s| s.gyro.bias_tau_s = 0.0, "gyro.bias_tau_s");
    rejected(
        |s| s.mag.soft_iron = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        "mag.soft_iron",
    );
    rejected(
        |s| s.mag.soft_iron = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        "mag.soft_iron",
    );
    rejected(|s| s.mag.inclination_deg = 95.0, "mag.inclination_deg");
    rejected(|s| s.baro.rate_hz = 0.0, "baro.rate_hz");
    rejected(|s| s.gnss.rate_hz = -1.0, "gnss.rate_hz");
    rejected(|s| s.reference_lat_deg = 91.0, "reference_lat_deg");
    let mut s = SimSettings::default();
    s.rate_hz = -1.0;
    let text = s.validate().unwrap_err().to_string();
    assert!(text.contains("rate_hz") && text.contains("-1"), "{text}");
}

#[test]
fn scenario_names_parse_and_print() {
    for s in Scenario::ALL {
        assert_eq!(s.to_string().parse::<Scenario>().unwrap(), s);
    }
    assert_eq!("Stadium".parse::<Scenario>().unwrap(), Scenario::Stadium);
    assert_eq!("commute".parse::<Scenario>().unwrap(), Scenario::Commute);
    let err = "moon".parse::<Scenario>().unwrap_err().to_string();
    assert!(
        err.contains("moon") && err.contains("stadium, urban, indoor, commute"),
        "{err}"
    );
}

#[test]
fn metadata_names_the_run_and_its_reference() {
    let sim = Simulator::new(Scenario::Urban, &SimSettings::default(), 17).unwrap();
    let m = sim.metadata();
    assert_eq!(m.declination_deg, Some(2.5));
    assert_eq!(m.reference_lat_deg, Some(46.5191));
    assert_eq!(m.reference_lon_deg, Some(6.5668));
    assert_eq!(m.reference_alt_m, Some(400.0));
    let get = |k: &str| {
        m.entries
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.as_str())
    };
    assert_eq!(get("source"), Some("pns-sim"));
    assert_eq!(get("scenario"), Some("urban"));
    assert_eq!(get("seed"), Some("17"));
    assert_eq!(get("rate_hz"), Some("100"));
    assert_eq!(get("declination_deg"), Some("2.5"));
    assert_eq!(get("reference_lat_deg"), Some("46.5191"));
    assert_eq!(get("reference_lon_deg"), Some("6.5668"));
    assert_eq!(get("reference_alt_m"), Some("400"));
}

#[test]
fn baro_and_gnss_rows_fall_at_their_rates() {
    let sim = Simulator::new(Scenario::Stadium, &SimSettings::default(), 1).unwrap();
    let rows: Vec<SimOutput> = sim.take(1000).collect();
    for (k, o) in rows.iter().enumerate() {
        assert_eq!(o.sample.pressure_pa.is_some(), k % 4 == 0, "row {k}");
        assert_eq!(o.sample.gnss.is_some(), k % 100 == 0, "row {k}");
    }
}

#[test]
fn truth_writer_writes_10_hz_truth_and_every_step() {
    let mut settings = SimSettings::default();
    settings.route.stadium_laps = 1;
    let sim = Simulator::new(Scenario::Stadium, &settings, 2).unwrap();
    let steps = sim.true_steps().len();
    let samples = sim.len();
    let mut truth = Vec::new();
    let mut step_file = Vec::new();
    let mut w = sim.truth_writer(&mut truth, &mut step_file);
    for o in sim {
        w.push(&o).unwrap();
    }
    w.finish().unwrap();
    let truth = String::from_utf8(truth).unwrap();
    let step_file = String::from_utf8(step_file).unwrap();
    let lines: Vec<&str> = truth.lines().collect();
    assert_eq!(lines[0], "t_s,east_m,north_m,up_m,heading_deg");
    assert_eq!(lines[0], TRUTH_HEADER);
    assert_eq!(lines.len() - 1, samples.div_ceil(10));
    assert!(
        lines[1].starts_with("0.0,0.0000,0.0000,0.0000,15.0000"),
        "{}",
        lines[1]
    );
    assert!(lines[2].starts_with("0.1,"), "{}", lines[2]);
    let slines: Vec<&str> = step_file.lines().collect();
    assert_eq!(slines[0], "t_s,index,east_m,north_m,up_m,length_m,in_place");
    assert_eq!(slines[0], STEPS_HEADER);
    assert_eq!(slines.len() - 1, steps);
    let first: Vec<&str> = slines[1].split(',').collect();
    assert_eq!(first.len(), 7);
    assert_eq!(first[1], "0");
    assert_eq!(first[6], "true");
    assert!(slines.last().unwrap().ends_with(",false"));
    // default writer: 10 Hz too
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut w = TruthWriter::new(&mut a, &mut b);
    for o in Simulator::new(Scenario::Stadium, &settings, 2)
        .unwrap()
        .take(25)
    {
        w.push(&o).unwrap();
    }
    w.finish().unwrap();
    assert_eq!(String::from_utf8(a).unwrap().lines().count(), 1 + 3);
}

#[test]
fn the_truth_rate_is_a_setting() {
    let mut settings = SimSettings::default();
    settings.truth_rate_hz = 2.0;
    let sim = Simulator::new(Scenario::Indoor, &settings, 1).unwrap();
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut w = sim.truth_writer(&mut a, &mut b);
    for o in sim.take(1000) {
        w.push(&o).unwrap();
    }
    w.finish().unwrap();
    let text = String::from_utf8(a).unwrap();
    let times: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(
        times,
        [
            "0.0", "0.5", "1.0", "1.5", "2.0", "2.5", "3.0", "3.5", "4.0", "4.5", "5.0", "5.5",
            "6.0", "6.5", "7.0", "7.5", "8.0", "8.5", "9.0", "9.5"
        ]
    );
}

#[test]
fn an_empty_writer_still_writes_headers() {
    let mut a = Vec::new();
    let mut b = Vec::new();
    TruthWriter::new(&mut a, &mut b).finish().unwrap();
    assert_eq!(String::from_utf8(a).unwrap(), format!("{TRUTH_HEADER}\n"));
    assert_eq!(String::from_utf8(b).unwrap(), format!("{STEPS_HEADER}\n"));
}

#[test]
fn other_rates_work() {
    let mut settings = SimSettings::default();
    settings.rate_hz = 250.0;
    settings.truth_rate_hz = 5.0;
    settings.route.stadium_laps = 1;
    let sim = Simulator::new(Scenario::Stadium, &settings, 1).unwrap();
    assert_eq!(sim.sample_period_ns(), 4_000_000);
    assert_eq!(sim.truth_period_ns(), 200_000_000);
    let g = sim.sensor_truth().gravity_mps2;
    let n = sim.len();
    let rows: Vec<SimOutput> = sim.collect();
    assert_eq!(rows.len(), n);
    let acc: f64 = rows[..2000]
        .iter()
        .map(|o| -o.sample.acc_mps2[2])
        .sum::<f64>()
        / 2000.0;
    assert!((acc - g).abs() < 0.05);
}
