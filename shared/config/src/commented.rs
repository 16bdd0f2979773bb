//! The configuration as `pns config` prints it and `config/pns.toml` ships
//! it: every key at its value under the doc comment of its settings field
//! (the `///` in the code, read at run time through
//! [`documented::DocumentedFields`]), each table under the doc of the field
//! that holds it. The docs live in one place, the code, and the shipped
//! file is compared with this rendering as a whole, so a missing, extra or
//! stale key or comment fails a test.

use crate::{
    AcquisitionSettings, IioDeviceSettings, IioSettings, IpcSettings, LiveGnssSettings,
    LiveSettings, OutputSettings, PnsConfig,
};
use documented::DocumentedFields;
use pns_heading_core as heading;
use pns_navigation_core as navigation;
use pns_rt::{ProcessRt, RtSettings};
use pns_sim as sim;
use pns_supervisor_core as supervisor;
use std::fmt::Write as _;

/// The first lines of the file.
const HEADER: &str = "\
# PNS configuration: every knob, in the units its name says, under the doc
# comment of its settings field. `pns config` prints it (the defaults, which
# config/pns.toml is; with --config FILE, the configuration in force).
# `pns run --config FILE` reads a copy of this file; keys left out keep the
# defaults, unknown keys are errors. Regenerate: `cargo run -q -- config > config/pns.toml`.
";

/// The field names and docs of one settings struct, in declaration order.
#[derive(Clone, Copy)]
struct Fields {
    names: &'static [&'static str],
    docs: &'static [&'static str],
}

impl Fields {
    fn of<T: DocumentedFields>() -> Self {
        Self {
            names: T::FIELD_NAMES,
            docs: T::FIELD_DOCS,
        }
    }

    fn doc(&self, name: &str) -> Option<&'static str> {
        let index = self.names.iter().position(|n| *n == name)?;
        self.docs.get(index).copied()
    }
}

/// The settings struct behind each table, by its dotted path.
fn fields(path: &str) -> Option<Fields> {
    Some(match path {
        "" => Fields::of::<PnsConfig>(),
        "ipc" => Fields::of::<IpcSettings>(),
        "acquisition" => Fields::of::<AcquisitionSettings>(),
        "sim" => Fields::of::<sim::SimSettings>(),
        "sim.route" => Fields::of::<sim::RouteSettings>(),
        "sim.gait" => Fields::of::<sim::GaitSettings>(),
        "sim.mounting" => Fields::of::<sim::MountingSettings>(),
        "sim.gyro" => Fields::of::<sim::GyroSettings>(),
        "sim.accel" => Fields::of::<sim::AccelSettings>(),
        "sim.mag" => Fields::of::<sim::MagSettings>(),
        "sim.baro" => Fields::of::<sim::BaroSettings>(),
        "sim.gnss" => Fields::of::<sim::GnssSettings>(),
        "sim.temperature" => Fields::of::<sim::TemperatureSettings>(),
        "sim.variation" => Fields::of::<sim::UnitVariation>(),
        "heading" => Fields::of::<heading::HeadingSettings>(),
        "heading.calibration" => Fields::of::<heading::HorizontalCalibration>(),
        "heading.iron" => Fields::of::<heading::IronCalibration>(),
        "heading.walking_calibration" => Fields::of::<heading::WalkingCalibrationSettings>(),
        "heading.disturbance" => Fields::of::<heading::DisturbanceSettings>(),
        "heading.bias" => Fields::of::<heading::BiasSettings>(),
        "heading.standstill" => Fields::of::<heading::StandstillSettings>(),
        "heading.gnss" => Fields::of::<heading::GnssCourseSettings>(),
        "heading.steps" => Fields::of::<heading::steps::StepSettings>(),
        "navigation" => Fields::of::<navigation::NavSettings>(),
        "navigation.step_model" => Fields::of::<navigation::step_model::StepModelSettings>(),
        "navigation.gnss" => Fields::of::<navigation::GnssSettings>(),
        "navigation.baro" => Fields::of::<navigation::baro::BaroSettings>(),
        "supervisor" => Fields::of::<supervisor::SupervisorSettings>(),
        "supervisor.restart" => Fields::of::<supervisor::RestartSettings>(),
        "live" => Fields::of::<LiveSettings>(),
        "live.iio" => Fields::of::<IioSettings>(),
        "live.iio.devices" => Fields::of::<IioDeviceSettings>(),
        "live.gnss" => Fields::of::<LiveGnssSettings>(),
        "rt" => Fields::of::<RtSettings>(),
        "rt.supervisor" | "rt.acquisition" | "rt.heading" | "rt.navigation" => {
            Fields::of::<ProcessRt>()
        }
        "output" => Fields::of::<OutputSettings>(),
        "bridge" => Fields::of::<pns_fleet::BridgeSettings>(),
        "fleet" => Fields::of::<pns_fleet::FleetSettings>(),
        "router" => Fields::of::<pns_fleet::RouterSettings>(),
        "bridge.link" | "fleet.link" | "router.link" => Fields::of::<pns_fleet::LinkSettings>(),
        _ => return None,
    })
}

/// `config` as commented TOML.
pub(crate) fn render(config: &PnsConfig) -> String {
    let table = toml::Table::try_from(config).unwrap_or_default();
    let mut out = String::from(HEADER);
    write_table(&mut out, &table, "", None, false);
    out
}

/// One table: its header under its doc, its keys under theirs (in the
/// struct's order; keys the struct does not name, if any, last), then its
/// sub-tables and arrays of tables (`[[path]]`, each element a table).
fn write_table(
    out: &mut String,
    table: &toml::Table,
    path: &str,
    doc: Option<&str>,
    element: bool,
) {
    let fields = fields(path);
    let declared = fields.map_or(&[][..], |f| f.names);
    let extra = table.keys().filter(|k| !declared.contains(&k.as_str()));
    let names: Vec<&str> = declared
        .iter()
        .copied()
        .chain(extra.map(String::as_str))
        .collect();
    let doc_of = |name: &str| fields.and_then(|f| f.doc(name));
    if !path.is_empty() {
        out.push('\n');
        write_comment(out, doc);
        let (open, close) = if element { ("[[", "]]") } else { ("[", "]") };
        let _ = writeln!(out, "{open}{path}{close}");
    }
    for name in &names {
        match table.get(*name) {
            Some(value) if tables_of(value).is_some() => {}
            Some(value) => {
                write_comment(out, doc_of(name));
                let _ = writeln!(out, "{name} = {value}");
            }
            None => {
                write_comment(out, doc_of(name));
                let _ = writeln!(out, "# {name}: unset");
            }
        }
    }
    for name in &names {
        let Some((tables, element)) = table.get(*name).and_then(tables_of) else {
            continue;
        };
        let sub_path = if path.is_empty() {
            (*name).to_owned()
        } else {
            format!("{path}.{name}")
        };
        for (i, sub) in tables.into_iter().enumerate() {
            // An array's doc once, above its first element.
            let doc = doc_of(name).filter(|_| i == 0);
            write_table(out, sub, &sub_path, doc, element);
        }
    }
}

/// The tables a value is written as: itself (a sub-table), or its elements
/// (a non-empty array of tables, `[[...]]`); None for a value written inline.
fn tables_of(value: &toml::Value) -> Option<(Vec<&toml::Table>, bool)> {
    match value {
        toml::Value::Table(table) => Some((vec![table], false)),
        toml::Value::Array(items) if !items.is_empty() => {
            let tables: Option<Vec<&toml::Table>> =
                items.iter().map(toml::Value::as_table).collect();
            tables.map(|t| (t, true))
        }
        _ => None,
    }
}

fn write_comment(out: &mut String, doc: Option<&str>) {
    for line in doc.unwrap_or_default().lines() {
        let line = line.trim_end();
        if line.is_empty() {
            out.push_str("#\n");
        } else {
            let _ = writeln!(out, "# {line}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The key or table a line of the rendering defines, if any.
    fn defines(line: &str) -> bool {
        !line.starts_with('#') && (line.starts_with('[') || line.contains(" = "))
    }

    #[test]
    fn every_key_and_table_has_a_comment() {
        let text = render(&PnsConfig::default());
        let mut previous = "";
        for line in text.lines() {
            if defines(line) {
                assert!(previous.starts_with('#'), "no comment above `{line}`");
            }
            previous = line;
        }
    }

    #[test]
    fn the_rendering_reads_back_as_the_same_settings() {
        let mut config = PnsConfig::default();
        config.live.reference_lat_deg = Some(46.5);
        config.live.iio.devices.push(crate::IioDeviceSettings {
            name: "bmi160".to_owned(),
            ..crate::IioDeviceSettings::default()
        });
        config.rt.heading.cpus = vec![1];
        let text = render(&config);
        assert!(text.contains("\n[[live.iio.devices]]\n"), "{text}");
        assert!(text.contains("\nname = \"bmi160\"\n"), "{text}");
        for config in [PnsConfig::default(), config] {
            let text = render(&config);
            assert_eq!(PnsConfig::parse(&text, "rendered").unwrap(), config);
        }
    }

    #[test]
    fn every_table_has_its_struct() {
        let table = toml::Table::try_from(PnsConfig::default()).unwrap();
        fn walk(table: &toml::Table, path: &str) {
            assert!(fields(path).is_some(), "no settings struct for [{path}]");
            for (name, value) in table {
                if let toml::Value::Table(sub) = value {
                    let sub_path = if path.is_empty() {
                        name.clone()
                    } else {
                        format!("{path}.{name}")
                    };
                    walk(sub, &sub_path);
                }
            }
        }
        walk(&table, "");
    }
}
