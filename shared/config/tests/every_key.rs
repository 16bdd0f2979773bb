//! Every number of the configuration, driven from the rendered defaults
//! (so that a key added later is covered without being listed here): an
//! infinite, NaN, absurdly large, negative or zero value is refused with
//! a message naming the key, unless the key is listed below as taking it.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pns_config::PnsConfig;

/// Float keys that may be 0 (a duration of none, a rate or setting that
/// means "off" or "leave it"). Every other float key of a duration, period,
/// rate, timeout or budget must refuse 0.
const ZERO_ALLOWED: &[&str] = &[
    "sim.route.start_standstill_s",
    "sim.route.end_standstill_s",
    "sim.route.calibration_pause_s",
    "sim.route.urban_crossing_waits_s",
    "sim.variation.walker_crossing_wait_s",
    "heading.steps.smoothing_tau_s",
    "sim.gnss.reacquisition_s",
    "navigation.input_gap_hold_s",
    "live.iio.devices.sampling_frequency_hz",
    // 0: no rate limit, every sample on the team's link.
    "bridge.nav_rate_hz",
    "bridge.health_rate_hz",
    "bridge.heading_rate_hz",
];

/// Integer keys of a duration, period, rate, timeout or budget that may be 0.
const ZERO_ALLOWED_INT: &[&str] = &[
    "supervisor.restart.initial_delay_ms",
    "supervisor.restart.hold_ms",
];

/// A key of a duration, period, rate, timeout or budget, by its name (units
/// `_s`, `_ms`, `_hz`, `_periods`): never negative, never absurdly large.
fn is_time(key: &str) -> bool {
    let leaf = key.rsplit('.').next().unwrap_or(key);
    // `frequency_m_per_hz` is a slope, not a rate.
    let timed = ["_s", "_ms", "_hz", "_periods"]
        .iter()
        .any(|suffix| leaf.ends_with(suffix))
        || ["timeout", "period", "budget", "interval", "delay", "tau"]
            .iter()
            .any(|word| leaf.contains(word));
    timed && !leaf.contains("_per_")
}

/// The defaults as a TOML table, with one live IIO device so that its
/// keys are covered too.
fn defaults() -> toml::Table {
    let mut config = PnsConfig::default();
    config.live.iio.devices.push(pns_config::IioDeviceSettings {
        name: "bmi160".to_owned(),
        sampling_frequency_hz: 100.0,
        ..Default::default()
    });
    toml::to_string(&config).unwrap().parse().unwrap()
}

/// Every numeric leaf: its dotted key and whether it is a float.
fn numeric_keys(table: &toml::Table, prefix: &str, out: &mut Vec<(String, bool)>) {
    for (name, value) in table {
        let key = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        match value {
            toml::Value::Float(_) => out.push((key, true)),
            toml::Value::Integer(_) => out.push((key, false)),
            toml::Value::Table(t) => numeric_keys(t, &key, out),
            toml::Value::Array(items) => match items.first() {
                Some(toml::Value::Float(_)) => out.push((key, true)),
                Some(toml::Value::Table(t)) => numeric_keys(t, &key, out),
                // Arrays of arrays (matrices): their first element.
                Some(toml::Value::Array(row))
                    if matches!(row.first(), Some(toml::Value::Float(_))) =>
                {
                    out.push((key, true))
                }
                _ => {}
            },
            _ => {}
        }
    }
}

/// The first number at `key` (a scalar, the first of an array, the first
/// of the first row of a matrix, the key of the first table of an array).
fn slot<'a>(table: &'a mut toml::Table, key: &str) -> &'a mut toml::Value {
    let mut parts = key.split('.').peekable();
    let mut here = table;
    loop {
        let part = parts.next().unwrap();
        let value = here.get_mut(part).unwrap();
        let value = match value {
            toml::Value::Array(items) => {
                let first = items.first_mut().unwrap();
                match first {
                    toml::Value::Array(row) => row.first_mut().unwrap(),
                    other => other,
                }
            }
            other => other,
        };
        if parts.peek().is_none() {
            return value;
        }
        here = value.as_table_mut().unwrap();
    }
}

/// The verdict on the defaults with `key` set to `value`.
fn with(key: &str, value: toml::Value) -> Result<PnsConfig, String> {
    let mut table = defaults();
    *slot(&mut table, key) = value;
    let text = toml::to_string(&table).unwrap();
    PnsConfig::parse(&text, "test.toml").map_err(|e| e.to_string())
}

/// `key` with `value` is refused, naming the key.
fn refused(key: &str, value: toml::Value, problems: &mut Vec<String>) {
    let shown = value.to_string();
    let leaf = key.rsplit('.').next().unwrap_or(key);
    match with(key, value) {
        Ok(_) => problems.push(format!("{key} = {shown} is accepted")),
        Err(e) if !e.contains(leaf) => {
            problems.push(format!("{key} = {shown} is refused without naming it: {e}"))
        }
        Err(_) => {}
    }
}

#[test]
fn the_defaults_with_one_device_are_valid() {
    let text = toml::to_string(&defaults()).unwrap();
    PnsConfig::parse(&text, "test.toml").unwrap();
}

#[test]
fn every_float_key_refuses_infinity_and_nan() {
    let mut keys = Vec::new();
    numeric_keys(&defaults(), "", &mut keys);
    assert!(keys.len() > 200, "{} numeric keys", keys.len());
    let mut problems = Vec::new();
    for (key, _) in keys.iter().filter(|(_, float)| *float) {
        for value in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            refused(key, toml::Value::Float(value), &mut problems);
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn every_duration_period_rate_and_timeout_refuses_absurd_negative_and_zero_values() {
    let mut keys = Vec::new();
    numeric_keys(&defaults(), "", &mut keys);
    let timed: Vec<&(String, bool)> = keys.iter().filter(|(k, _)| is_time(k)).collect();
    assert!(timed.len() > 50, "{} time keys", timed.len());
    let mut problems = Vec::new();
    for (key, float) in timed {
        let (huge, negative, zero) = if *float {
            (
                toml::Value::Float(1e20),
                toml::Value::Float(-1.0),
                toml::Value::Float(0.0),
            )
        } else {
            (
                toml::Value::Integer(i64::MAX),
                toml::Value::Integer(-1),
                toml::Value::Integer(0),
            )
        };
        refused(key, huge, &mut problems);
        if *float {
            refused(key, negative, &mut problems);
        } else if with(key, negative).is_ok() {
            problems.push(format!("{key} = -1 is accepted"));
        }
        let zero_allowed = if *float {
            ZERO_ALLOWED.contains(&key.as_str())
        } else {
            ZERO_ALLOWED_INT.contains(&key.as_str())
        };
        if zero_allowed {
            if let Err(e) = with(key, zero) {
                problems.push(format!("{key} = 0 is listed as allowed but refused: {e}"));
            }
        } else {
            refused(key, zero, &mut problems);
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_exceptions_are_real_keys() {
    let mut keys = Vec::new();
    numeric_keys(&defaults(), "", &mut keys);
    for key in ZERO_ALLOWED.iter().chain(ZERO_ALLOWED_INT) {
        assert!(
            keys.iter().any(|(k, _)| k == key),
            "{key} is not a key of the configuration"
        );
    }
}

#[test]
fn a_start_timeout_of_infinity_names_the_key_and_its_range() {
    let e = with(
        "supervisor.start_timeout_s",
        toml::Value::Float(f64::INFINITY),
    )
    .unwrap_err();
    assert!(e.contains("supervisor.start_timeout_s"), "{e}");
    assert!(e.contains("0.1..600"), "{e}");
    let e = with("ipc.lossless_budget_ms", toml::Value::Integer(0)).unwrap_err();
    assert!(e.contains("ipc.lossless_budget_ms"), "{e}");
}
