//! PNS configuration (`config/pns.toml`): every knob in human units with
//! its default, loaded and validated at start-up. Unknown keys are errors,
//! so a typo fails at boot with the file and line, not in the field.
//!
//! The algorithm settings are the cores' own settings structs; this crate
//! gathers them with the process-level ones.

pub use pns_acquisition_core::csv_v1::BadRows;
pub use pns_fleet::{BridgeSettings, FleetSettings, LinkSettings, RouterSettings};
pub use pns_heading_core::HeadingSettings;
pub use pns_navigation_core::NavSettings;
pub use pns_rt::{ProcessRt, RtSettings};
pub use pns_sim::SimSettings;
pub use pns_supervisor_core::SupervisorSettings;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod commented;

/// The shortest and the longest `[ipc] lossless_budget_ms`.
pub const LOSSLESS_BUDGET_MS: (u64, u64) = (100, 60_000);

/// The highest `sampling_frequency_hz` of a live IIO device.
const MAX_SAMPLING_FREQUENCY_HZ: f64 = 100_000.0;

/// The project's `config/pns.toml`, compiled in: the defaults when no file is given.
pub const EMBEDDED_PNS_CONFIG: &str = include_str!("../../../config/pns.toml");

/// Inter-process communication.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct IpcSettings {
    /// Prefix of every service name (`pns/` → `pns/imu`, `pns/heading`, ...).
    pub service_prefix: String,
    /// iceoryx2 configuration file, relative to this file; empty: the embedded `config/iceoryx2.toml`.
    pub iceoryx2_config: String,
    /// iceoryx2 domain (file prefix); empty: the one in the iceoryx2 configuration.
    pub domain: String,
    /// How long a lossless publisher waits for a full reader before skipping it, ms
    /// (100..60000: below, a reader merely descheduled for a moment loses samples).
    pub lossless_budget_ms: u64,
    /// Period of every process's heartbeat, ms (1..10000; one sensor period at 100 Hz: the supervisor judges stalls in sensor periods).
    pub heartbeat_period_ms: u64,
    /// How heading and navigation sleep on their input: `futex` (a named semaphore the writer posts; the fast one) or `event` (iceoryx2's event through a WaitSet).
    pub wakeup: Wakeup,
}

/// How a pipeline stage sleeps on its input (`[ipc] wakeup`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wakeup {
    /// A named semaphore (a futex in shared memory) the writer posts.
    Futex,
    /// iceoryx2's event (a Unix datagram) through the stage's WaitSet.
    Event,
}

impl Default for IpcSettings {
    fn default() -> Self {
        Self {
            service_prefix: "pns/".to_owned(),
            iceoryx2_config: String::new(),
            domain: String::new(),
            lossless_budget_ms: 10_000,
            heartbeat_period_ms: 10,
            wakeup: Wakeup::Futex,
        }
    }
}

/// Sensor acquisition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct AcquisitionSettings {
    /// Bad rows in a recording: `skip` (count and report them) or `reject` (refuse the file).
    pub bad_rows: BadRows,
    /// A sample more than this many nominal periods after the previous one is flagged as following a gap (above 1, at most 1000).
    pub gap_periods: f64,
    /// Date for the World Magnetic Model when a recording gives none
    /// (`# date: YYYY-MM-DD`), so that a replay gives the same answer every day.
    pub wmm_date: String,
}

impl Default for AcquisitionSettings {
    fn default() -> Self {
        Self {
            bad_rows: BadRows::Skip,
            gap_periods: 1.5,
            wmm_date: "2026-01-01".to_owned(),
        }
    }
}

/// One IIO device of the live source (`[[live.iio.devices]]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct IioDeviceSettings {
    /// The device: its `name` attribute (e.g. `bmi160`) or its directory (`iio:device0`).
    pub name: String,
    /// Sampling frequency to set, Hz (drivers round it; the value read back
    /// is the nominal rate); 0: leave it as it is; at most 100000.
    pub sampling_frequency_hz: f64,
    /// Trigger to attach (`trigger/current_trigger`, e.g. `bmi160-dev0`); empty: leave it.
    pub trigger: String,
    /// The device axes (with sign) that are the FRD x (forward), y (right)
    /// and z (down) axes of the accelerometer, e.g. `["x", "-y", "-z"]`.
    pub accel_axes: Vec<String>,
    /// The same for the gyroscope.
    pub anglvel_axes: Vec<String>,
    /// The same for the magnetometer (often rotated against the others).
    pub magn_axes: Vec<String>,
}

impl Default for IioDeviceSettings {
    fn default() -> Self {
        let identity = || vec!["x".to_owned(), "y".to_owned(), "z".to_owned()];
        Self {
            name: String::new(),
            sampling_frequency_hz: 0.0,
            trigger: String::new(),
            accel_axes: identity(),
            anglvel_axes: identity(),
            magn_axes: identity(),
        }
    }
}

/// Linux IIO sensors of the live source (`[live.iio]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct IioSettings {
    /// Where the IIO devices are listed (sysfs).
    pub sysfs_root: String,
    /// Where their character devices are (`<dev_dir>/iio:deviceN`).
    pub dev_dir: String,
    /// Kernel buffer per device, in scans (`buffer/length`): how long the
    /// acquisition process may be descheduled without losing samples.
    pub buffer_length: u32,
    /// Scans read per system call at most (the preallocated read buffer).
    pub read_scans: u32,
    /// The devices, as `[[live.iio.devices]]` tables (`name`,
    /// `sampling_frequency_hz`, `trigger`, `accel_axes`, `anglvel_axes`,
    /// `magn_axes`). The first one with an accelerometer clocks the IMU
    /// samples; the others' latest magnetometer, pressure and temperature
    /// values join them.
    pub devices: Vec<IioDeviceSettings>,
}

impl Default for IioSettings {
    fn default() -> Self {
        Self {
            sysfs_root: "/sys/bus/iio/devices".to_owned(),
            dev_dir: "/dev".to_owned(),
            buffer_length: 256,
            read_scans: 32,
            devices: Vec::new(),
        }
    }
}

/// Where live GNSS fixes come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GnssSource {
    /// No GNSS.
    None,
    /// gpsd's JSON protocol over TCP.
    Gpsd,
    /// NMEA 0183 read straight from a serial port.
    Nmea,
}

/// GNSS of the live source (`[live.gnss]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct LiveGnssSettings {
    /// `none`, `gpsd` or `nmea`.
    pub source: GnssSource,
    /// gpsd's host.
    pub gpsd_host: String,
    /// gpsd's TCP port.
    pub gpsd_port: u16,
    /// Giving up on a connection attempt after, ms (1..60000).
    pub connect_timeout_ms: u64,
    /// First wait before reconnecting to gpsd or reopening the serial port, ms; doubles per failure.
    pub reconnect_min_ms: u64,
    /// Longest wait between reconnection attempts, ms (at most 600000).
    pub reconnect_max_ms: u64,
    /// Serial port of an NMEA receiver.
    pub nmea_device: String,
    /// Its baud rate.
    pub nmea_baud: u32,
    /// User equivalent range error (1-sigma, m, 0..1000): NMEA accuracy = HDOP × UERE when the receiver sends no GST.
    pub uere_m: f64,
}

impl Default for LiveGnssSettings {
    fn default() -> Self {
        Self {
            source: GnssSource::None,
            gpsd_host: "127.0.0.1".to_owned(),
            gpsd_port: pns_acquisition_core::gpsd::DEFAULT_PORT,
            connect_timeout_ms: 1000,
            reconnect_min_ms: 250,
            reconnect_max_ms: 8000,
            nmea_device: "/dev/ttyS0".to_owned(),
            nmea_baud: 9600,
            uere_m: 5.0,
        }
    }
}

/// The live source (`pns run --source live`): IIO sensors and GNSS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct LiveSettings {
    /// Latitude of the start point, degrees (unset: unknown). With the
    /// longitude it gives the session its World Magnetic Model declination
    /// and expected field, and the track its lat/lon.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_lat_deg: Option<f64>,
    /// Longitude of the start point, degrees (unset: unknown).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_lon_deg: Option<f64>,
    /// Height of the start point, m (unset: unknown).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_alt_m: Option<f64>,
    /// Magnetic declination, degrees east (unset: from the World Magnetic
    /// Model at the reference point, else `[heading] declination_deg`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub declination_deg: Option<f64>,
    /// IIO sensors.
    pub iio: IioSettings,
    /// GNSS.
    pub gnss: LiveGnssSettings,
}

impl LiveSettings {
    /// Checks the values (device names, axis maps, rates, timeouts).
    pub fn validate(&self) -> Result<(), String> {
        for (key, value, limit) in [
            ("reference_lat_deg", self.reference_lat_deg, 90.0),
            ("reference_lon_deg", self.reference_lon_deg, 180.0),
            ("declination_deg", self.declination_deg, 180.0),
        ] {
            if value.is_some_and(|v| !(v.abs() <= limit)) {
                return Err(format!("live.{key} must be within ±{limit}"));
            }
        }
        if self.reference_alt_m.is_some_and(|v| !v.is_finite()) {
            return Err("live.reference_alt_m must be finite".to_owned());
        }
        let iio = &self.iio;
        if iio.buffer_length < 2 {
            return Err("live.iio.buffer_length must be at least 2 scans".to_owned());
        }
        if iio.read_scans == 0 || iio.read_scans > iio.buffer_length {
            return Err("live.iio.read_scans must be within 1..buffer_length".to_owned());
        }
        for (k, d) in iio.devices.iter().enumerate() {
            let here = format!("live.iio.devices[{k}]");
            if d.name.trim().is_empty() {
                return Err(format!("{here}.name is empty"));
            }
            if !(0.0..=MAX_SAMPLING_FREQUENCY_HZ).contains(&d.sampling_frequency_hz) {
                return Err(format!(
                    "{here}.sampling_frequency_hz must be 0 (leave it) or within 0..{MAX_SAMPLING_FREQUENCY_HZ} Hz"
                ));
            }
            for (key, axes) in [
                ("accel_axes", &d.accel_axes),
                ("anglvel_axes", &d.anglvel_axes),
                ("magn_axes", &d.magn_axes),
            ] {
                pns_acquisition_core::iio::AxisMap::parse(axes)
                    .map_err(|e| format!("{here}.{key}: {e}"))?;
            }
        }
        let g = &self.gnss;
        if g.reconnect_max_ms > 600_000 {
            return Err("live.gnss.reconnect_max_ms must be within 1..600000 ms".to_owned());
        }
        if g.reconnect_min_ms == 0 || g.reconnect_min_ms > g.reconnect_max_ms {
            return Err("live.gnss.reconnect_min_ms must be within 1..reconnect_max_ms".to_owned());
        }
        if !(1..=60_000).contains(&g.connect_timeout_ms) {
            return Err("live.gnss.connect_timeout_ms must be within 1..60000 ms".to_owned());
        }
        if !(g.uere_m > 0.0 && g.uere_m <= 1000.0) {
            return Err("live.gnss.uere_m must be within 0..1000 m (above 0)".to_owned());
        }
        if g.source == GnssSource::Gpsd && g.gpsd_host.trim().is_empty() {
            return Err("live.gnss.gpsd_host is empty".to_owned());
        }
        if g.source == GnssSource::Nmea && g.nmea_device.trim().is_empty() {
            return Err("live.gnss.nmea_device is empty".to_owned());
        }
        Ok(())
    }
}

/// Everything in `pns.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct PnsConfig {
    /// Inter-process communication: service prefix, iceoryx2 configuration and domain, delivery budgets.
    pub ipc: IpcSettings,
    /// Sensor acquisition: what to do with bad rows of a recording, time-gap detection.
    pub acquisition: AcquisitionSettings,
    /// The built-in walk simulator (the default source). Units are in the key names.
    pub sim: SimSettings,
    /// Heading fusion (paper sections 1 and 3): declination, attitude filter, compass, calibration, turns.
    pub heading: HeadingSettings,
    /// Navigation: step length, position, aiding.
    pub navigation: NavSettings,
    /// Supervisor: timing thresholds (in sensor periods), start and shutdown timeouts.
    pub supervisor: SupervisorSettings,
    /// The live source (`pns run --source live`): Linux IIO sensors and GNSS.
    /// config/wearable.toml is an example.
    pub live: LiveSettings,
    /// Real-time settings per process, applied at start (the defaults change
    /// nothing). With `required`, a refused setting stops the process.
    pub rt: RtSettings,
    /// The files and directories a run writes (track.csv, summary.json,
    /// plots, `.pnsrec` recordings...): a person's location history, so
    /// not readable by everyone. The umask still applies on top.
    pub output: OutputSettings,
    /// The unit on the team's link (`pns bridge`): its Zenoh keys
    /// `pns/<unit_id>/nav|health|heading`, encoding, rate limits and session.
    pub bridge: BridgeSettings,
    /// The command post (`pns fleet`): when a silent unit is lost, and its
    /// Zenoh session.
    pub fleet: FleetSettings,
    /// The team's router (`pns router`; units and command post in client
    /// mode connect to it): its Zenoh session.
    pub router: RouterSettings,
}

/// Permissions of the output files and directories (`[output]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct OutputSettings {
    /// Mode of every output file, an octal string (`"0640"`: the owner
    /// reads and writes, its group reads, others nothing). A file that
    /// exists already is narrowed to it, never widened.
    pub file_mode: String,
    /// Mode of the output directories a run creates, octal (`"0750"`);
    /// existing directories are left as they are.
    pub dir_mode: String,
    /// `pns run --out-root DIR`: how many run folders to keep under DIR
    /// (1..10000), the newest included; older ones that PNS created are
    /// removed when a run starts, anything else there is left alone.
    pub keep_runs: u32,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self {
            file_mode: "0640".to_owned(),
            dir_mode: "0750".to_owned(),
            keep_runs: 10,
        }
    }
}

/// An octal permission string (`"0640"`, `"640"`, `"0o640"`) as mode bits.
fn octal_mode(key: &str, text: &str) -> Result<u32, String> {
    let digits = text.strip_prefix("0o").unwrap_or(text);
    let bad = || format!("output.{key} {text:?} is not an octal mode from \"0000\" to \"0777\"");
    if digits.is_empty() || digits.len() > 4 {
        return Err(bad());
    }
    let mode = u32::from_str_radix(digits, 8).map_err(|_| bad())?;
    if mode > 0o777 {
        return Err(bad());
    }
    Ok(mode)
}

impl OutputSettings {
    /// The file mode as bits (the defaults' when unparsable: `validate` refuses those).
    pub fn file_mode_bits(&self) -> u32 {
        octal_mode("file_mode", &self.file_mode).unwrap_or(0o640)
    }

    /// The directory mode as bits.
    pub fn dir_mode_bits(&self) -> u32 {
        octal_mode("dir_mode", &self.dir_mode).unwrap_or(0o750)
    }

    /// Checks both modes: octal, permission bits only, and the owner can
    /// write its files and enter and write its directories (or no run
    /// could write its outputs).
    pub fn validate(&self) -> Result<(), String> {
        let file = octal_mode("file_mode", &self.file_mode)?;
        let dir = octal_mode("dir_mode", &self.dir_mode)?;
        if file & 0o600 != 0o600 {
            return Err(format!(
                "output.file_mode {:?} must let the owner read and write (0600 at least)",
                self.file_mode
            ));
        }
        if dir & 0o700 != 0o700 {
            return Err(format!(
                "output.dir_mode {:?} must let the owner list, enter and write (0700 at least)",
                self.dir_mode
            ));
        }
        if !(1..=KEEP_RUNS_MAX).contains(&self.keep_runs) {
            return Err(format!(
                "output.keep_runs = {} must be within 1..{KEEP_RUNS_MAX} runs",
                self.keep_runs
            ));
        }
        Ok(())
    }
}

/// The most run folders `[output] keep_runs` may keep.
const KEEP_RUNS_MAX: u32 = 10_000;

/// Why a configuration cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Read {
        /// File.
        path: String,
        /// I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or has unknown keys or wrong types.
    #[error("{origin}: {message}")]
    Parse {
        /// File.
        origin: String,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A value is out of range.
    #[error("{origin}: {message}")]
    Invalid {
        /// File.
        origin: String,
        /// Which setting and why.
        message: String,
    },
}

/// A loaded, validated configuration and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedConfig {
    /// The settings.
    pub config: PnsConfig,
    /// The file it came from; None for the embedded defaults.
    pub path: Option<PathBuf>,
    /// The user profile laid over it, if any.
    pub profile: Option<PathBuf>,
}

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.display().to_string(),
        source,
    })
}

fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>().map_err(|e| ConfigError::Parse {
        origin: origin.to_owned(),
        message: e.to_string(),
    })
}

/// Lays `over` onto `base`, table by table; values of `over` win.
fn overlay(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => overlay(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

impl LoadedConfig {
    /// Reads `path`, or the embedded defaults when None.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        Self::load_with_profile(path, None)
    }

    /// Reads `path` (or the embedded defaults) and lays the user profile
    /// `profile` over it. A profile is a partial configuration holding what
    /// is personal — compass calibration, attitude offsets, step model — in
    /// the same sections and keys as `pns.toml`; `pns calibrate` writes it.
    pub fn load_with_profile(
        path: Option<&Path>,
        profile: Option<&Path>,
    ) -> Result<Self, ConfigError> {
        let (text, origin) = match path {
            Some(p) => (read(p)?, p.display().to_string()),
            None => (
                EMBEDDED_PNS_CONFIG.to_owned(),
                "embedded config/pns.toml".to_owned(),
            ),
        };
        let config = match profile {
            None => PnsConfig::parse(&text, &origin)?,
            Some(profile) => {
                let shown = profile.display().to_string();
                let mut table = parse_table(&text, &origin)?;
                overlay(&mut table, parse_table(&read(profile)?, &shown)?);
                let merged = toml::to_string(&table).map_err(|e| ConfigError::Parse {
                    origin: shown.clone(),
                    message: e.to_string(),
                })?;
                PnsConfig::parse(&merged, &format!("{origin} with profile {shown}"))?
            }
        };
        Ok(Self {
            config,
            path: path.map(Path::to_path_buf),
            profile: profile.map(Path::to_path_buf),
        })
    }

    /// Human name of the origin, for messages.
    pub fn origin(&self) -> String {
        self.path.as_ref().map_or_else(
            || "embedded config/pns.toml".to_owned(),
            |p| p.display().to_string(),
        )
    }

    /// The iceoryx2 configuration file to load, resolved against this
    /// file's directory; None for the embedded one.
    pub fn iceoryx2_config_path(&self) -> Option<PathBuf> {
        let name = &self.config.ipc.iceoryx2_config;
        if name.is_empty() {
            return None;
        }
        let p = Path::new(name);
        if p.is_absolute() {
            return Some(p.to_path_buf());
        }
        let base = self
            .path
            .as_ref()
            .and_then(|f| f.parent().map(Path::to_path_buf))
            .unwrap_or_default();
        Some(base.join(p))
    }
}

impl PnsConfig {
    /// Parses and validates `text`; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: PnsConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        config.validate().map_err(|message| ConfigError::Invalid {
            origin: origin.to_owned(),
            message,
        })?;
        Ok(config)
    }

    /// Checks every section.
    pub fn validate(&self) -> Result<(), String> {
        if self.ipc.service_prefix.is_empty() {
            return Err("ipc.service_prefix must not be empty".to_owned());
        }
        if self.ipc.heartbeat_period_ms == 0 || self.ipc.heartbeat_period_ms > 10_000 {
            return Err("ipc.heartbeat_period_ms must be within 1..10000 ms".to_owned());
        }
        if !(LOSSLESS_BUDGET_MS.0..=LOSSLESS_BUDGET_MS.1).contains(&self.ipc.lossless_budget_ms) {
            return Err(format!(
                "ipc.lossless_budget_ms must be within {}..{} ms",
                LOSSLESS_BUDGET_MS.0, LOSSLESS_BUDGET_MS.1
            ));
        }
        if !(self.acquisition.gap_periods > 1.0 && self.acquisition.gap_periods <= 1000.0) {
            return Err(
                "acquisition.gap_periods must be within 1..1000 periods (above 1)".to_owned(),
            );
        }
        if pns_acquisition_core::geomag::CalendarDate::parse(&self.acquisition.wmm_date).is_none() {
            return Err(format!(
                "acquisition.wmm_date {:?} is not a YYYY-MM-DD date",
                self.acquisition.wmm_date
            ));
        }
        self.sim.validate().map_err(|e| format!("sim: {e}"))?;
        self.heading.validate().map_err(|e| e.to_string())?;
        self.navigation.validate().map_err(|e| e.to_string())?;
        self.supervisor.validate().map_err(|e| e.to_string())?;
        self.live.validate()?;
        self.rt.validate()?;
        self.output.validate()?;
        self.bridge.validate()?;
        self.fleet.validate()?;
        self.router.validate()?;
        Ok(())
    }

    /// The whole configuration as TOML, every key under the doc comment of
    /// its settings field (`pns config` prints it; `config/pns.toml` is the
    /// defaults' rendering).
    pub fn to_toml(&self) -> String {
        commented::render(self)
    }
}

/// Writes `values` into the table `section` (e.g. `["navigation",
/// "step_model"]`) of the profile at `path`, creating the file or the
/// table and keeping everything else in it.
pub fn update_profile(
    path: &Path,
    section: &[&str],
    values: toml::Table,
) -> Result<(), ConfigError> {
    let shown = path.display().to_string();
    let mut root = if path.exists() {
        parse_table(&read(path)?, &shown)?
    } else {
        toml::Table::new()
    };
    let mut table = &mut root;
    for name in section {
        let entry = table
            .entry((*name).to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            *entry = toml::Value::Table(toml::Table::new());
        }
        let toml::Value::Table(inner) = entry else {
            return Err(ConfigError::Invalid {
                origin: shown,
                message: format!("{name} is not a table"),
            });
        };
        table = inner;
    }
    overlay(table, values);
    let text = toml::to_string_pretty(&root).map_err(|e| ConfigError::Parse {
        origin: shown.clone(),
        message: e.to_string(),
    })?;
    // Check that the result still loads as a profile before replacing the file.
    let mut check = parse_table(EMBEDDED_PNS_CONFIG, "embedded config/pns.toml")?;
    overlay(&mut check, parse_table(&text, &shown)?);
    PnsConfig::parse(&toml::to_string(&check).unwrap_or_default(), &shown)?;
    std::fs::write(
        path,
        format!("# PNS user profile (written by pns calibrate)\n{text}"),
    )
    .map_err(|source| ConfigError::Read {
        path: shown,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_router_link_keeps_the_router_defaults_and_names_a_bad_key() {
        let partial =
            PnsConfig::parse("[router.link]\nmulticast_scouting = false\n", "team.toml").unwrap();
        assert_eq!(partial.router.link.mode, "router");
        assert_eq!(partial.router.link.listen, ["tcp/0.0.0.0:7447"]);
        assert!(!partial.router.link.multicast_scouting);
        let e = PnsConfig::parse(
            "[router.link]\nlisten = \"tcp/0.0.0.0:7447\"\n",
            "team.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("team.toml") && e.contains("router.link.listen"),
            "{e}"
        );
    }

    #[test]
    fn the_shipped_file_is_exactly_the_defaults() {
        // config/pns.toml documents every knob; it must not drift from the
        // code, neither in a value nor in a key nor in a comment.
        let rendered = PnsConfig::default().to_toml();
        let first_difference = EMBEDDED_PNS_CONFIG
            .lines()
            .zip(rendered.lines())
            .position(|(shipped, code)| shipped != code);
        assert!(
            EMBEDDED_PNS_CONFIG == rendered,
            "config/pns.toml is not what the code renders (first different line: {:?}); \
             regenerate it: cargo run -q -- config > config/pns.toml",
            first_difference.map(|i| i + 1)
        );
        let shipped = LoadedConfig::load(None).unwrap();
        assert_eq!(shipped.config, PnsConfig::default());
    }

    #[test]
    fn an_unknown_key_names_the_file_and_line() {
        let err = PnsConfig::parse("[heading]\ndeclination_dge = 2.0\n", "my.toml").unwrap_err();
        let message = err.to_string();
        assert!(message.starts_with("my.toml:"), "{message}");
        assert!(message.contains("declination_dge"), "{message}");
        assert!(message.contains("line 2"), "{message}");
    }

    #[test]
    fn an_out_of_range_value_is_refused() {
        let err = PnsConfig::parse("[heading]\nattitude_tau_s = -1.0\n", "my.toml").unwrap_err();
        assert!(err.to_string().contains("attitude_tau_s"), "{err}");
    }

    #[test]
    fn iceoryx2_path_is_relative_to_the_config_file() {
        let mut loaded = LoadedConfig::load(None).unwrap();
        assert_eq!(loaded.iceoryx2_config_path(), None);
        loaded.config.ipc.iceoryx2_config = "iceoryx2.toml".to_owned();
        loaded.path = Some(PathBuf::from("/etc/pns/pns.toml"));
        assert_eq!(
            loaded.iceoryx2_config_path(),
            Some(PathBuf::from("/etc/pns/iceoryx2.toml"))
        );
    }

    #[test]
    fn a_profile_overlays_the_configuration_and_keeps_the_rest() {
        let dir = std::env::temp_dir().join(format!("pns-config-profile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let profile = dir.join("me.toml");
        let _ = std::fs::remove_file(&profile);
        let mut values = toml::Table::new();
        values.insert("x0_ut".into(), toml::Value::Float(4.5));
        update_profile(&profile, &["heading", "calibration"], values).unwrap();
        let mut more = toml::Table::new();
        more.insert("mounting_yaw_deg".into(), toml::Value::Float(-2.0));
        update_profile(&profile, &["heading"], more).unwrap();
        let loaded = LoadedConfig::load_with_profile(None, Some(&profile)).unwrap();
        assert_eq!(loaded.config.heading.calibration.x0_ut, 4.5);
        assert_eq!(loaded.config.heading.mounting_yaw_deg, -2.0);
        assert_eq!(loaded.config.heading.calibration.x_sf, 1.0);
        assert_eq!(loaded.config.navigation, NavSettings::default());
        // A bad key in the profile is reported against the profile.
        std::fs::write(&profile, "[heading]\nmounting_yaw_dge = 1.0\n").unwrap();
        let err = LoadedConfig::load_with_profile(None, Some(&profile)).unwrap_err();
        assert!(err.to_string().contains("me.toml"), "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn output_modes_are_octal_strings_the_owner_can_use() {
        let c =
            PnsConfig::parse("[output]\nfile_mode = \"0600\"\ndir_mode = \"700\"\n", "x").unwrap();
        assert_eq!(
            (c.output.file_mode_bits(), c.output.dir_mode_bits()),
            (0o600, 0o700)
        );
        let defaults = OutputSettings::default();
        assert_eq!(
            (defaults.file_mode_bits(), defaults.dir_mode_bits()),
            (0o640, 0o750)
        );
        for (text, says) in [
            ("file_mode = \"640x\"", "not an octal mode"),
            ("file_mode = \"0644\"", ""),
            ("file_mode = \"1777\"", "not an octal mode"),
            ("file_mode = \"0888\"", "not an octal mode"),
            ("file_mode = \"\"", "not an octal mode"),
            ("file_mode = \"0440\"", "owner read and write"),
            ("dir_mode = \"0640\"", "list, enter and write"),
            ("keep_runs = 1", ""),
            ("keep_runs = 10000", ""),
            ("keep_runs = 0", "keep_runs = 0 must be within 1..10000"),
            (
                "keep_runs = 10001",
                "keep_runs = 10001 must be within 1..10000",
            ),
        ] {
            let result = PnsConfig::parse(&format!("[output]\n{text}\n"), "my.toml");
            match result {
                Ok(_) => assert!(says.is_empty(), "{text} was accepted"),
                Err(e) => {
                    let message = e.to_string();
                    assert!(
                        !says.is_empty() && message.contains(says),
                        "{text}: {message}"
                    );
                    assert!(message.starts_with("my.toml: output."), "{message}");
                }
            }
        }
        // Not a count of runs at all: the parser's error shows the line.
        for text in ["keep_runs = -1", "keep_runs = 2.5", "keep_runs = \"10\""] {
            let e = PnsConfig::parse(&format!("[output]\n{text}\n"), "my.toml").unwrap_err();
            assert!(e.to_string().contains(text), "{text}: {e}");
        }
    }

    #[test]
    fn a_partial_file_keeps_the_other_defaults() {
        let c = PnsConfig::parse("[ipc]\nservice_prefix = \"walk/\"\n", "x").unwrap();
        assert_eq!(c.ipc.service_prefix, "walk/");
        assert_eq!(c.heading, HeadingSettings::default());
    }
}
