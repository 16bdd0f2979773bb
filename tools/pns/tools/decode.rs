//! The decoded view of every topic: what `pns echo` prints (text and
//! JSON), what `pns schema` describes and what `pns export --format mcap`
//! writes.
//!
//! The wire layouts are `repr(C)` with radians, bare numbers for enums
//! and bit words for flags; a view has every field named with its unit
//! suffix (`azimuth_deg`, `gyro_dps`, `acc_mps2`, `t_s`), angles in
//! degrees, enumerated values by name (`"mode": "gyro"`, from the names
//! `pns-msgs` declares with the values) and flag words as lists of the
//! names of their bits (`"flags": ["DISTURBED"]`; a bit this build does
//! not know as `BIT_n`). A number that is not finite (NaN: unknown) is
//! `null`. The JSON Schema of a view is generated from the same structs
//! (`schemars`), so it cannot drift from what is printed.

use pns_msgs::{
    Baro, CalibrationReport, Gnss, Header, Heading, Health, Heartbeat, HopBreakdown, Imu, Message,
    Nav, ResumeState, Session, Step, nav_flags,
};
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::Serialize;

mod schema;
mod text;
mod tree;

pub use schema::{mcap_schema, schema};
pub use text::{UNITLESS, UNITS, to_text};
use tree::Node;

/// A sample type with its decoded view.
pub trait Decode: Message {
    /// The view (field order is print order).
    type View: Serialize + JsonSchema;
    /// This sample's view.
    fn decode(&self) -> Self::View;
}

/// One decoded sample as a JSON object: the topic's name, then its view.
#[derive(Serialize)]
pub struct Line<'a, V: Serialize> {
    /// The topic.
    pub topic: &'a str,
    /// The sample.
    #[serde(flatten)]
    pub view: &'a V,
}

/// The decoded JSON of `sample` (one object, with its `topic`).
pub fn to_json<M: Decode>(sample: &M) -> Result<Vec<u8>, serde_json::Error> {
    serde_json::to_vec(&Line {
        topic: M::TOPIC.name(),
        view: &sample.decode(),
    })
}

/// The decoded JSON of `sample` as the MCAP export writes it: as
/// [`to_json`], but an unknown value (a `null`, or an array with one) is
/// left out instead, as [`mcap_schema`] describes it. JSON Schema readers
/// that take one type per field (Foxglove's reads `"type": "number"`, not
/// `["number", "null"]`) then read every channel.
pub fn to_mcap_json<M: Decode>(sample: &M) -> Result<Vec<u8>, serde_json::Error> {
    let node: Node = serde_json::from_slice(&to_json(sample)?)?;
    serde_json::to_vec(&node.without_nulls())
}

fn real(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn deg(rad: f64) -> Option<f64> {
    real(rad.to_degrees())
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn reals<const N: usize>(x: [f64; N], scale: f64) -> [Option<f64>; N] {
    x.map(|v| real(v * scale))
}

/// The names of `known` bits, then `BIT_n` for each bit of `unknown`.
fn flag_list(known: impl Iterator<Item = &'static str>, unknown: u64) -> Vec<String> {
    let mut names: Vec<String> = known.map(str::to_owned).collect();
    names.extend(
        (0..64)
            .filter(|i| unknown & (1u64 << i) != 0)
            .map(|i| format!("BIT_{i}")),
    );
    names
}

macro_rules! flags {
    ($module:ident, $bits:expr) => {{
        let bits = $bits;
        flag_list(
            pns_msgs::$module::names(bits),
            u64::from(bits & !pns_msgs::$module::DEFINED),
        )
    }};
}

fn flag_list_schema(names: &[&str]) -> Schema {
    json_schema!({
        "type": "array",
        "uniqueItems": true,
        "items": {
            "type": "string",
            "anyOf": [
                { "type": "string", "enum": names },
                { "type": "string", "pattern": "^BIT_[0-9]+$" }
            ]
        }
    })
}

fn value_schema(names: &[&str]) -> Schema {
    let mut all = names.to_vec();
    all.push("unknown");
    json_schema!({ "type": "string", "enum": all })
}

/// `fn $name(&mut SchemaGenerator) -> Schema` for the flag word or the
/// enumerated values of module `$module` of `pns-msgs`.
macro_rules! word_schema {
    ($name:ident, flags $module:ident) => {
        fn $name(_: &mut SchemaGenerator) -> Schema {
            let names: Vec<&str> = pns_msgs::$module::NAMES.iter().map(|(_, n)| *n).collect();
            flag_list_schema(&names)
        }
    };
    ($name:ident, values $module:ident) => {
        fn $name(_: &mut SchemaGenerator) -> Schema {
            let names: Vec<&str> = pns_msgs::$module::NAMES.iter().map(|(_, n)| *n).collect();
            value_schema(&names)
        }
    };
}

word_schema!(header_flags_schema, flags header_flags);
word_schema!(imu_status_schema, flags imu_status);
word_schema!(aiding_status_schema, flags aiding_status);
word_schema!(heading_flags_schema, flags heading_flags);
word_schema!(nav_flags_schema, flags nav_flags);
word_schema!(health_flags_schema, flags health_flags);
word_schema!(system_flags_schema, flags system_flags);
word_schema!(resume_valid_schema, flags resume_valid);
word_schema!(source_kind_schema, values source_kind);
word_schema!(fix_type_schema, values fix_type);
word_schema!(heading_mode_schema, values heading_mode);
word_schema!(calibration_state_schema, values calibration_state);
word_schema!(calibration_source_schema, values calibration_source);
word_schema!(calibration_reason_schema, values calibration_reason);
word_schema!(process_schema, values process);
word_schema!(run_state_schema, values run_state);
word_schema!(health_state_schema, values health_state);

/// The common header, decoded.
#[derive(Debug, Serialize, JsonSchema)]
pub struct HeaderView {
    /// Per-publisher sequence number, from 0, without gaps.
    pub seq: u64,
    /// Time of the measurement on the sensor's timeline, s from the start of the run.
    pub t_s: f64,
    /// The same, ns.
    pub sensor_time_ns: u64,
    /// CLOCK_MONOTONIC when acquisition read the raw sample this one derives from, ns.
    pub origin_ns: u64,
    /// CLOCK_MONOTONIC when this sample was published, ns.
    pub publish_ns: u64,
    /// Header flags (END_OF_STREAM: the stream ends here, the sample carries no data).
    #[schemars(schema_with = "header_flags_schema")]
    pub flags: Vec<String>,
}

fn header(h: &Header) -> HeaderView {
    HeaderView {
        seq: h.seq,
        t_s: seconds(h.sensor_time_ns),
        sensor_time_ns: h.sensor_time_ns,
        origin_ns: h.origin_ns,
        publish_ns: h.publish_ns,
        flags: flags!(header_flags, h.flags),
    }
}

/// What the running source says about itself, published
/// once before the first sample. Null where unknown.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SessionView {
    /// Common header (sensor time: the first sample's).
    pub header: HeaderView,
    /// Magnetic declination, degrees east.
    pub declination_deg: Option<f64>,
    /// Latitude of the start point, degrees (WGS84).
    pub reference_lat_deg: Option<f64>,
    /// Longitude of the start point, degrees (WGS84).
    pub reference_lon_deg: Option<f64>,
    /// Height of the start point, m.
    pub reference_alt_m: Option<f64>,
    /// Nominal IMU sample rate, Hz.
    pub imu_rate_hz: Option<f64>,
    /// Expected Earth field magnitude at the reference point (World Magnetic Model), µT.
    pub expected_field_ut: Option<f64>,
    /// Expected field inclination there, degrees.
    pub expected_inclination_deg: Option<f64>,
    /// The kind of source.
    #[schemars(schema_with = "source_kind_schema")]
    pub source: &'static str,
}

impl Decode for Session {
    type View = SessionView;
    fn decode(&self) -> SessionView {
        SessionView {
            header: header(&self.header),
            declination_deg: real(self.declination_deg),
            reference_lat_deg: real(self.reference_lat_deg),
            reference_lon_deg: real(self.reference_lon_deg),
            reference_alt_m: real(self.reference_alt_m),
            imu_rate_hz: real(self.imu_rate_hz),
            expected_field_ut: real(self.expected_field_ut),
            expected_inclination_deg: real(self.expected_inclination_deg),
            source: pns_msgs::source_kind::name(self.source),
        }
    }
}

/// Accelerometer, gyroscope and magnetometer sample, body
/// frame FRD (x forward, y right, z down).
#[derive(Debug, Serialize, JsonSchema)]
pub struct ImuView {
    /// Common header.
    pub header: HeaderView,
    /// Specific force x, y, z, m/s²; at rest and level (0, 0, -9.81).
    pub acc_mps2: [Option<f64>; 3],
    /// Angular rate x, y, z, degrees/s.
    pub gyro_dps: [Option<f64>; 3],
    /// Magnetic field x, y, z, µT.
    pub mag_ut: [Option<f64>; 3],
    /// Sensor temperature, °C (null when unknown).
    pub temperature_c: Option<f64>,
    /// What is wrong with the sample (empty: nothing).
    #[schemars(schema_with = "imu_status_schema")]
    pub status: Vec<String>,
}

impl Decode for Imu {
    type View = ImuView;
    fn decode(&self) -> ImuView {
        ImuView {
            header: header(&self.header),
            acc_mps2: reals(self.acc_mps2, 1.0),
            gyro_dps: reals(self.gyro_radps, 1f64.to_degrees()),
            mag_ut: reals(self.mag_ut, 1.0),
            temperature_c: real(self.temperature_c),
            status: flags!(imu_status, self.status),
        }
    }
}

/// Barometer sample.
#[derive(Debug, Serialize, JsonSchema)]
pub struct BaroView {
    /// Common header.
    pub header: HeaderView,
    /// Static pressure, Pa.
    pub pressure_pa: Option<f64>,
    /// Sensor temperature, °C (null when unknown).
    pub temperature_c: Option<f64>,
    /// What is wrong with the reading (empty: nothing).
    #[schemars(schema_with = "aiding_status_schema")]
    pub status: Vec<String>,
}

impl Decode for Baro {
    type View = BaroView;
    fn decode(&self) -> BaroView {
        BaroView {
            header: header(&self.header),
            pressure_pa: real(self.pressure_pa),
            temperature_c: real(self.temperature_c),
            status: flags!(aiding_status, self.status),
        }
    }
}

/// One GNSS fix.
#[derive(Debug, Serialize, JsonSchema)]
pub struct GnssView {
    /// Common header.
    pub header: HeaderView,
    /// WGS84 latitude, degrees.
    pub lat_deg: Option<f64>,
    /// WGS84 longitude, degrees.
    pub lon_deg: Option<f64>,
    /// Height, m.
    pub alt_m: Option<f64>,
    /// Horizontal accuracy (1-sigma), m.
    pub hacc_m: Option<f64>,
    /// Vertical accuracy (1-sigma), m; null when unknown.
    pub vacc_m: Option<f64>,
    /// Ground speed, m/s; null when unknown.
    pub speed_mps: Option<f64>,
    /// Course over ground, degrees clockwise from true north; null when unknown.
    pub course_deg: Option<f64>,
    /// Fix type.
    #[schemars(schema_with = "fix_type_schema")]
    pub fix_type: &'static str,
    /// Satellites used (0 when unknown).
    pub satellites: u32,
    /// What is wrong with the fix (empty: nothing).
    #[schemars(schema_with = "aiding_status_schema")]
    pub status: Vec<String>,
}

impl Decode for Gnss {
    type View = GnssView;
    fn decode(&self) -> GnssView {
        GnssView {
            header: header(&self.header),
            lat_deg: real(self.lat_deg),
            lon_deg: real(self.lon_deg),
            alt_m: real(self.alt_m),
            hacc_m: real(self.hacc_m),
            vacc_m: real(self.vacc_m),
            speed_mps: real(self.speed_mps),
            course_deg: real(self.course_deg),
            fix_type: pns_msgs::fix_type::name(self.fix_type),
            satellites: self.satellites,
            status: flags!(aiding_status, self.status),
        }
    }
}

/// The compass calibration: how far it has come and what it rests on.
#[derive(Debug, Serialize, JsonSchema)]
pub struct CalibrationView {
    /// How far the calibration has come.
    #[schemars(schema_with = "calibration_state_schema")]
    pub state: &'static str,
    /// Where the calibration in use comes from.
    #[schemars(schema_with = "calibration_source_schema")]
    pub source: &'static str,
    /// Why it is not (or no longer) known.
    #[schemars(schema_with = "calibration_reason_schema")]
    pub reason: &'static str,
    /// Samples it rests on (step windows learnt while walking; magnetometer samples of a turn).
    pub samples: u32,
    /// RMS residual of its fit, µT.
    pub residual_ut: Option<f64>,
    /// Largest azimuth 1-sigma it leaves at any heading, degrees.
    pub sigma_deg: Option<f64>,
}

fn calibration(c: &CalibrationReport) -> CalibrationView {
    use pns_msgs::{calibration_reason, calibration_source, calibration_state};
    CalibrationView {
        state: calibration_state::name(c.state),
        source: calibration_source::name(c.source),
        reason: calibration_reason::name(c.reason),
        samples: c.samples,
        residual_ut: real(c.residual_ut),
        sigma_deg: deg(c.sigma_rad),
    }
}

/// The fused heading, per IMU sample. Azimuths clockwise
/// from true north.
#[derive(Debug, Serialize, JsonSchema)]
pub struct HeadingView {
    /// Common header.
    pub header: HeaderView,
    /// Fused azimuth of the unit, degrees.
    pub azimuth_deg: Option<f64>,
    /// 1-sigma of the fused azimuth, degrees.
    pub sigma_azimuth_deg: Option<f64>,
    /// Tilt-compensated compass azimuth, degrees (declination applied).
    pub compass_azimuth_deg: Option<f64>,
    /// 1-sigma of the compass azimuth, degrees.
    pub compass_sigma_deg: Option<f64>,
    /// Gyro-integrated azimuth, degrees.
    pub gyro_azimuth_deg: Option<f64>,
    /// 1-sigma of the gyro azimuth, degrees.
    pub gyro_sigma_deg: Option<f64>,
    /// Estimated bias of the vertical gyro, degrees/s.
    pub gyro_bias_dps: Option<f64>,
    /// 1-sigma of the bias, degrees/s.
    pub gyro_bias_sigma_dps: Option<f64>,
    /// Pitch, degrees (positive nose up).
    pub pitch_deg: Option<f64>,
    /// Roll, degrees (positive right side down).
    pub roll_deg: Option<f64>,
    /// Magnitude of the measured field (calibrated), µT.
    pub field_norm_ut: Option<f64>,
    /// RMS of the field magnitude over the last three steps, µT.
    pub field_rms_ut: Option<f64>,
    /// Time since the last gyro bias update, s.
    pub since_bias_update_s: Option<f64>,
    /// Redundancy number of the azimuth (paper, Table 1), %.
    pub redundancy_pct: Option<f64>,
    /// Every step up to this sensor time (inclusive) has been published, ns.
    pub steps_complete_ns: u64,
    /// Which source carries the azimuth.
    #[schemars(schema_with = "heading_mode_schema")]
    pub mode: &'static str,
    /// Heading flags.
    #[schemars(schema_with = "heading_flags_schema")]
    pub flags: Vec<String>,
    /// The compass calibration.
    pub calibration: CalibrationView,
}

impl Decode for Heading {
    type View = HeadingView;
    fn decode(&self) -> HeadingView {
        HeadingView {
            header: header(&self.header),
            azimuth_deg: deg(self.azimuth_rad),
            sigma_azimuth_deg: deg(self.sigma_azimuth_rad),
            compass_azimuth_deg: deg(self.compass_azimuth_rad),
            compass_sigma_deg: deg(self.compass_sigma_rad),
            gyro_azimuth_deg: deg(self.gyro_azimuth_rad),
            gyro_sigma_deg: deg(self.gyro_sigma_rad),
            gyro_bias_dps: deg(self.gyro_bias_radps),
            gyro_bias_sigma_dps: deg(self.gyro_bias_sigma_radps),
            pitch_deg: deg(self.pitch_rad),
            roll_deg: deg(self.roll_rad),
            field_norm_ut: real(self.field_norm_ut),
            field_rms_ut: real(self.field_rms_ut),
            since_bias_update_s: real(self.since_bias_update_s),
            redundancy_pct: real(self.redundancy_pct),
            steps_complete_ns: self.steps_complete_ns,
            mode: pns_msgs::heading_mode::name(self.mode),
            flags: flags!(heading_flags, self.flags),
            calibration: calibration(&self.calibration()),
        }
    }
}

/// One detected step (header sensor time: the time of the step).
#[derive(Debug, Serialize, JsonSchema)]
pub struct StepView {
    /// Common header.
    pub header: HeaderView,
    /// Step number, from 0.
    pub index: u64,
    /// Time since the previous step, s.
    pub duration_s: Option<f64>,
    /// Step frequency, Hz.
    pub frequency_hz: Option<f64>,
    /// Variance of the vertical specific force over the step, (m/s²)².
    pub acc_variance_m2ps4: Option<f64>,
    /// Peak-to-peak vertical specific force over the step, m/s².
    pub acc_peak_to_peak_mps2: Option<f64>,
    /// Vertical excursion of the unit over the step, m; null when it could not be measured.
    pub vertical_excursion_m: Option<f64>,
    /// Azimuth of walk for this step, degrees clockwise from true north.
    pub azimuth_deg: Option<f64>,
    /// 1-sigma of the azimuth of walk, degrees.
    pub sigma_azimuth_deg: Option<f64>,
    /// Mean pitch over the step, degrees.
    pub pitch_deg: Option<f64>,
    /// Mean roll over the step, degrees.
    pub roll_deg: Option<f64>,
    /// Redundancy number of the azimuth at this step, %.
    pub redundancy_pct: Option<f64>,
    /// Time since the last gyro bias update, at this step, s.
    pub since_bias_update_s: Option<f64>,
    /// Largest azimuth error the disturbance detection would not catch at this step, degrees.
    pub undetectable_azimuth_deg: Option<f64>,
    /// RMS rotation rate of the unit across the vertical over the last strides, degrees/s.
    pub tilt_rate_dps: Option<f64>,
    /// Which source carried the azimuth at this step.
    #[schemars(schema_with = "heading_mode_schema")]
    pub mode: &'static str,
    /// Heading flags at this step.
    #[schemars(schema_with = "heading_flags_schema")]
    pub flags: Vec<String>,
}

impl Decode for Step {
    type View = StepView;
    fn decode(&self) -> StepView {
        StepView {
            header: header(&self.header),
            index: self.index,
            duration_s: real(self.duration_s),
            frequency_hz: real(self.frequency_hz),
            acc_variance_m2ps4: real(self.acc_variance_m2ps4),
            acc_peak_to_peak_mps2: real(self.acc_peak_to_peak_mps2),
            vertical_excursion_m: real(self.vertical_excursion_m),
            azimuth_deg: deg(self.azimuth_rad),
            sigma_azimuth_deg: deg(self.sigma_azimuth_rad),
            pitch_deg: deg(self.pitch_rad),
            roll_deg: deg(self.roll_rad),
            redundancy_pct: real(self.redundancy_pct),
            since_bias_update_s: real(self.since_bias_update_s),
            undetectable_azimuth_deg: deg(self.undetectable_azimuth_rad),
            tilt_rate_dps: deg(self.tilt_rate_radps),
            mode: pns_msgs::heading_mode::name(self.mode),
            flags: flags!(heading_flags, self.flags),
        }
    }
}

/// The navigation solution, per step.
#[derive(Debug, Serialize, JsonSchema)]
pub struct NavView {
    /// Common header.
    pub header: HeaderView,
    /// Steps counted so far.
    pub steps: u64,
    /// East of the start point, m.
    pub east_m: Option<f64>,
    /// North of the start point, m.
    pub north_m: Option<f64>,
    /// Up from the start point, m.
    pub up_m: Option<f64>,
    /// WGS84 latitude, degrees (null without a reference position: flag LATLON_VALID unset).
    pub lat_deg: Option<f64>,
    /// WGS84 longitude, degrees (null as the latitude).
    pub lon_deg: Option<f64>,
    /// Height, m (null as the latitude).
    pub alt_m: Option<f64>,
    /// 1-sigma east, m.
    pub sigma_east_m: Option<f64>,
    /// 1-sigma north, m.
    pub sigma_north_m: Option<f64>,
    /// 1-sigma up, m (null without an altitude source).
    pub sigma_up_m: Option<f64>,
    /// Distance walked, m.
    pub distance_m: Option<f64>,
    /// Azimuth of walk used for the last step, degrees clockwise from true north.
    pub azimuth_deg: Option<f64>,
    /// 1-sigma of that azimuth, degrees.
    pub sigma_azimuth_deg: Option<f64>,
    /// Length of the last step, m.
    pub step_length_m: Option<f64>,
    /// Redundancy number of the azimuth (Table 1), %.
    pub redundancy_pct: Option<f64>,
    /// Planimetric reliability indicator (Table 2), %.
    pub reliability_plan_pct: Option<f64>,
    /// Altimetric reliability indicator (Table 2), %.
    pub reliability_alt_pct: Option<f64>,
    /// External reliability: horizontal effect of the largest undetectable disturbance since the last absolute fix (Figure 8), m.
    pub external_reliability_m: Option<f64>,
    /// East component of the external reliability, m.
    pub external_reliability_east_m: Option<f64>,
    /// North component of the external reliability, m.
    pub external_reliability_north_m: Option<f64>,
    /// Covariance of east and north, m².
    pub cov_east_north_m2: Option<f64>,
    /// Scale of the step model estimated by GNSS (1: the model as calibrated).
    pub step_scale: Option<f64>,
    /// 1-sigma of that scale.
    pub step_scale_sigma: Option<f64>,
    /// Time since the last fused GNSS fix, s (null: none yet).
    pub since_gnss_s: Option<f64>,
    /// Time since the barometer was last calibrated, s (null: never).
    pub since_baro_calibration_s: Option<f64>,
    /// Which source carried the azimuth.
    #[schemars(schema_with = "heading_mode_schema")]
    pub mode: &'static str,
    /// Navigation flags.
    #[schemars(schema_with = "nav_flags_schema")]
    pub flags: Vec<String>,
    /// What is not trustworthy in the dead-reckoning inputs (from the supervisor's health and the inputs' sequence numbers).
    #[schemars(schema_with = "health_flags_schema")]
    pub health_flags: Vec<String>,
    /// Floor from the barometer, 0 at the start.
    pub floor: i32,
    /// GNSS fixes fused so far.
    pub gnss_accepted: u32,
    /// GNSS fixes rejected so far (invalid, impossible jumps, outliers).
    pub gnss_rejected: u32,
    /// Pressures rejected so far (invalid, spikes).
    pub baro_rejected: u32,
    /// Steps with unusable inputs so far.
    pub steps_invalid: u32,
    /// Steps whose length came from the inverted pendulum so far.
    pub steps_pendulum: u32,
    /// Steps whose length came from the fallback model so far.
    pub steps_fallback: u32,
    /// Steps on the spot so far (counted, no displacement).
    pub steps_on_spot: u32,
}

impl Decode for Nav {
    type View = NavView;
    fn decode(&self) -> NavView {
        let geodetic = self.flags & nav_flags::LATLON_VALID != 0;
        let if_geodetic = |x: f64| real(x).filter(|_| geodetic);
        NavView {
            header: header(&self.header),
            steps: self.steps,
            east_m: real(self.east_m),
            north_m: real(self.north_m),
            up_m: real(self.up_m),
            lat_deg: if_geodetic(self.lat_deg),
            lon_deg: if_geodetic(self.lon_deg),
            alt_m: if_geodetic(self.alt_m),
            sigma_east_m: real(self.sigma_east_m),
            sigma_north_m: real(self.sigma_north_m),
            sigma_up_m: real(self.sigma_up_m),
            distance_m: real(self.distance_m),
            azimuth_deg: deg(self.azimuth_rad),
            sigma_azimuth_deg: deg(self.sigma_azimuth_rad),
            step_length_m: real(self.step_length_m),
            redundancy_pct: real(self.redundancy_pct),
            reliability_plan_pct: real(self.reliability_plan_pct),
            reliability_alt_pct: real(self.reliability_alt_pct),
            external_reliability_m: real(self.external_reliability_m),
            external_reliability_east_m: real(self.external_reliability_east_m),
            external_reliability_north_m: real(self.external_reliability_north_m),
            cov_east_north_m2: real(self.cov_east_north_m2),
            step_scale: real(self.step_scale),
            step_scale_sigma: real(self.step_scale_sigma),
            since_gnss_s: real(self.since_gnss_s),
            since_baro_calibration_s: real(self.since_baro_calibration_s),
            mode: pns_msgs::heading_mode::name(self.mode),
            flags: flags!(nav_flags, self.flags),
            health_flags: flags!(health_flags, self.health_flags),
            floor: self.floor,
            gnss_accepted: self.gnss_accepted,
            gnss_rejected: self.gnss_rejected,
            baro_rejected: self.baro_rejected,
            steps_invalid: self.steps_invalid,
            steps_pendulum: self.steps_pendulum,
            steps_fallback: self.steps_fallback,
            steps_on_spot: self.steps_on_spot,
        }
    }
}

/// What a restart of a process would resume from.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ResumeView {
    /// Which parts are set.
    #[schemars(schema_with = "resume_valid_schema")]
    pub valid: Vec<String>,
    /// Gyro bias, degrees/s.
    pub gyro_bias_dps: Option<f64>,
    /// Its 1-sigma, degrees/s.
    pub gyro_bias_sigma_dps: Option<f64>,
    /// Horizontal calibration: scale of Hx.
    pub cal_x_sf: Option<f64>,
    /// Scale of Hy.
    pub cal_y_sf: Option<f64>,
    /// Cross term.
    pub cal_xy: Option<f64>,
    /// Offset of Hx, µT.
    pub cal_x0_ut: Option<f64>,
    /// Offset of Hy, µT.
    pub cal_y0_ut: Option<f64>,
}

fn resume(r: &ResumeState) -> ResumeView {
    ResumeView {
        valid: flags!(resume_valid, r.valid),
        gyro_bias_dps: deg(r.gyro_bias_radps),
        gyro_bias_sigma_dps: deg(r.gyro_bias_sigma_radps),
        cal_x_sf: real(r.cal_x_sf),
        cal_y_sf: real(r.cal_y_sf),
        cal_xy: real(r.cal_xy),
        cal_x0_ut: real(r.cal_x0_ut),
        cal_y0_ut: real(r.cal_y0_ut),
    }
}

/// Where a stage's time goes on the hop into it, per sample that woke it:
/// median and 99th percentile, ns (0 where nothing was timed).
#[derive(Debug, Serialize, JsonSchema)]
pub struct BreakdownView {
    /// Upstream publish stamp → this stage awake, median, ns.
    pub wait_p50_ns: u32,
    /// The same, 99th percentile, ns.
    pub wait_p99_ns: u32,
    /// Awake → the sample in hand, median, ns.
    pub receive_p50_ns: u32,
    /// The same, 99th percentile, ns.
    pub receive_p99_ns: u32,
    /// Sample in hand → this stage's publish stamp, median, ns.
    pub compute_p50_ns: u32,
    /// The same, 99th percentile, ns.
    pub compute_p99_ns: u32,
    /// The wake-up calls after a publish, median, ns.
    pub notify_p50_ns: u32,
    /// The same, 99th percentile, ns.
    pub notify_p99_ns: u32,
}

fn breakdown(b: &HopBreakdown) -> BreakdownView {
    BreakdownView {
        wait_p50_ns: b.wait_p50_ns,
        wait_p99_ns: b.wait_p99_ns,
        receive_p50_ns: b.receive_p50_ns,
        receive_p99_ns: b.receive_p99_ns,
        compute_p50_ns: b.compute_p50_ns,
        compute_p99_ns: b.compute_p99_ns,
        notify_p50_ns: b.notify_p50_ns,
        notify_p99_ns: b.notify_p99_ns,
    }
}

/// Liveness and counters of one process.
#[derive(Debug, Serialize, JsonSchema)]
pub struct HeartbeatView {
    /// Common header (sensor time: the last input sample's).
    pub header: HeaderView,
    /// The process.
    #[schemars(schema_with = "process_schema")]
    pub process: &'static str,
    /// OS process id.
    pub pid: u32,
    /// What the process says of itself.
    #[schemars(schema_with = "run_state_schema")]
    pub state: &'static str,
    /// Bad optional fields of good input rows read as missing (acquisition).
    pub fields_ignored: u32,
    /// Main-loop iterations so far.
    pub loop_count: u64,
    /// Input samples taken.
    pub samples_in: u64,
    /// Samples published.
    pub samples_out: u64,
    /// Input samples lost or output samples that could not be delivered.
    pub samples_dropped: u64,
    /// Input rows rejected as invalid (acquisition), or samples flagged invalid (heading).
    pub rows_rejected: u64,
    /// Times its input topic missed its deadline (paced runs).
    pub deadline_misses: u64,
    /// Sequence number of the last sample taken from its main input.
    pub last_input_seq: u64,
    /// Median end-to-end latency (origin → this process's publish) over the run, ns.
    pub latency_p50_ns: u64,
    /// 99th percentile of that latency, ns.
    pub latency_p99_ns: u64,
    /// 99.9th percentile of that latency, ns.
    pub latency_p999_ns: u64,
    /// Largest latency over the run, ns.
    pub latency_max_ns: u64,
    /// Largest latency since the previous heartbeat, ns.
    pub latency_window_max_ns: u64,
    /// What a restart of this process would resume from.
    pub resume: ResumeView,
    /// Heading fusion: the compass calibration of its last sample.
    pub calibration: CalibrationView,
    /// Where its time goes on the hop into it.
    pub breakdown: BreakdownView,
}

impl Decode for Heartbeat {
    type View = HeartbeatView;
    fn decode(&self) -> HeartbeatView {
        HeartbeatView {
            header: header(&self.header),
            process: pns_msgs::process::name(self.process),
            pid: self.pid,
            state: pns_msgs::run_state::name(self.state),
            fields_ignored: self.fields_ignored,
            loop_count: self.loop_count,
            samples_in: self.samples_in,
            samples_out: self.samples_out,
            samples_dropped: self.samples_dropped,
            rows_rejected: self.rows_rejected,
            deadline_misses: self.deadline_misses,
            last_input_seq: self.last_input_seq,
            latency_p50_ns: self.latency_p50_ns,
            latency_p99_ns: self.latency_p99_ns,
            latency_p999_ns: self.latency_p999_ns,
            latency_max_ns: self.latency_max_ns,
            latency_window_max_ns: self.latency_window_max_ns,
            resume: resume(&self.resume),
            calibration: calibration(&self.calibration),
            breakdown: breakdown(&self.breakdown),
        }
    }
}

/// One process as the supervisor sees it.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ProcessHealthView {
    /// Its state.
    #[schemars(schema_with = "health_state_schema")]
    pub state: &'static str,
    /// Restarts so far.
    pub restarts: u32,
}

/// Every process, by name.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ProcessesView {
    /// Sensor acquisition.
    pub acquisition: ProcessHealthView,
    /// Heading fusion.
    pub heading: ProcessHealthView,
    /// Navigation.
    pub navigation: ProcessHealthView,
    /// The supervisor.
    pub supervisor: ProcessHealthView,
    /// The bridge to the team's link (`absent` unless enabled).
    pub bridge: ProcessHealthView,
}

// `ProcessesView` has one field per process.
const _: () = assert!(pns_msgs::process::COUNT == 5);

/// Per-process health as the supervisor sees it.
#[derive(Debug, Serialize, JsonSchema)]
pub struct HealthView {
    /// Common header (sensor time: acquisition's last heartbeat's).
    pub header: HeaderView,
    /// Every process.
    pub processes: ProcessesView,
    /// System flags.
    #[schemars(schema_with = "system_flags_schema")]
    pub flags: Vec<String>,
}

impl Decode for Health {
    type View = HealthView;
    fn decode(&self) -> HealthView {
        use pns_msgs::process;
        let of = |p: u32| {
            let i = p as usize;
            ProcessHealthView {
                state: pns_msgs::health_state::name(
                    self.states.get(i).copied().unwrap_or(u32::MAX),
                ),
                restarts: self.restarts.get(i).copied().unwrap_or(0),
            }
        };
        HealthView {
            header: header(&self.header),
            processes: ProcessesView {
                acquisition: of(process::ACQUISITION),
                heading: of(process::HEADING),
                navigation: of(process::NAVIGATION),
                supervisor: of(process::SUPERVISOR),
                bridge: of(process::BRIDGE),
            },
            flags: flags!(system_flags, self.flags),
        }
    }
}
#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]
    use super::*;
    use pns_msgs::{Topic, heading_flags, heading_mode};
    use serde_json::Value;

    /// A heading sample in gyro mode: an angle, a NaN, two named flag bits
    /// and one this build does not define.
    pub(super) fn heading() -> Heading {
        Heading {
            header: Header {
                seq: 7,
                sensor_time_ns: 12_340_000_000,
                ..Header::default()
            },
            azimuth_rad: std::f64::consts::FRAC_PI_2,
            sigma_azimuth_rad: f64::NAN,
            gyro_bias_radps: 0.001,
            mode: heading_mode::GYRO_BRIDGE,
            flags: heading_flags::DISTURBED | heading_flags::PIVOT | (1 << 20),
            ..Heading::default()
        }
    }

    #[test]
    fn angles_are_degrees_enums_and_flags_names_nan_null() {
        let json: Value = serde_json::from_slice(&to_json(&heading()).unwrap()).unwrap();
        assert_eq!(json["topic"], "heading");
        assert!((json["azimuth_deg"].as_f64().unwrap() - 90.0).abs() < 1e-12);
        assert!(json["sigma_azimuth_deg"].is_null());
        assert!((json["gyro_bias_dps"].as_f64().unwrap() - 0.001f64.to_degrees()).abs() < 1e-12);
        assert_eq!(json["mode"], "gyro");
        assert_eq!(
            json["flags"],
            serde_json::json!(["DISTURBED", "PIVOT", "BIT_20"])
        );
        assert_eq!(json["calibration"]["state"], "uncalibrated");
        assert_eq!(json["header"]["seq"], 7);
        assert!((json["header"]["t_s"].as_f64().unwrap() - 12.34).abs() < 1e-12);
        assert!(json.get("azimuth_rad").is_none());
    }

    #[test]
    fn nav_has_no_lat_lon_without_a_reference() {
        let mut nav = Nav {
            lat_deg: 46.5,
            lon_deg: 6.6,
            alt_m: 400.0,
            ..Nav::default()
        };
        let json: Value = serde_json::from_slice(&to_json(&nav).unwrap()).unwrap();
        assert!(
            json["lat_deg"].is_null() && json["alt_m"].is_null(),
            "{json}"
        );
        nav.flags = nav_flags::LATLON_VALID | nav_flags::ON_SPOT;
        let json: Value = serde_json::from_slice(&to_json(&nav).unwrap()).unwrap();
        assert_eq!(json["lat_deg"], 46.5);
        assert_eq!(
            json["flags"],
            serde_json::json!(["LATLON_VALID", "ON_SPOT"])
        );
    }

    #[test]
    fn health_names_every_process() {
        let health = Health {
            states: [1, 1, 3, 1, 8],
            restarts: [0, 2, 0, 0, 0],
            flags: pns_msgs::system_flags::PIPELINE_READY,
            ..Health::default()
        };
        let json: Value = serde_json::from_slice(&to_json(&health).unwrap()).unwrap();
        assert_eq!(json["processes"]["navigation"]["state"], "stalled");
        assert_eq!(json["processes"]["heading"]["restarts"], 2);
        assert_eq!(json["processes"]["bridge"]["state"], "absent");
        assert_eq!(json["flags"], serde_json::json!(["PIPELINE_READY"]));
    }

    #[test]
    fn the_mcap_form_leaves_unknown_values_out_and_its_schema_says_so() {
        let mut imu = Imu {
            acc_mps2: [0.1, f64::NAN, -9.81],
            temperature_c: f64::NAN,
            ..Imu::default()
        };
        imu.header.seq = 3;
        let json: Value = serde_json::from_slice(&to_mcap_json(&imu).unwrap()).unwrap();
        assert!(json.get("temperature_c").is_none(), "{json}");
        assert!(json.get("acc_mps2").is_none(), "{json}");
        assert_eq!(json["header"]["seq"], 3);
        assert_eq!(json["mag_ut"], serde_json::json!([0.0, 0.0, 0.0]));
        assert_eq!(json["status"], serde_json::json!([]));
        for topic in Topic::ALL {
            let schema = mcap_schema(topic);
            let text = schema.to_string();
            assert!(!text.contains("\"null\""), "{topic}: {text}");
            let required = schema["required"].as_array().unwrap();
            assert!(required.contains(&Value::from("header")), "{topic}");
        }
        let imu = mcap_schema(Topic::Imu);
        let required = imu["required"].as_array().unwrap();
        assert!(!required.contains(&Value::from("temperature_c")));
        assert!(!required.contains(&Value::from("acc_mps2")));
        assert_eq!(imu["properties"]["acc_mps2"]["items"]["type"], "number");
        assert_eq!(imu["properties"]["temperature_c"]["type"], "number");
    }
}
