//! Wire layouts of every PNS topic.
//!
//! One shape for every sample: `#[repr(C)]`, `Copy`, fixed size, no
//! pointers, `ZeroCopySend` with a versioned type name (`pns::Imu/v1`), the
//! [`Header`] first, flags as `u32` bit fields, explicit padding and a
//! compile-time size assert. A reader built against another layout fails to
//! open the service instead of misreading bytes: bump the `/vN` of a type
//! whenever its layout changes.
//!
//! Every layout is also `bytemuck::Pod`: tools view a sample as its raw
//! bytes (`pns record`) and read it back (`pns replay`) without `unsafe`;
//! the derive fails to compile if a layout ever gains hidden padding.
//! `pns bench` sends the same bytes over its Unix-socket baseline.
//!
//! Units and frames are in the field names (`gyro_radps`, `mag_ut`,
//! `east_m`); angles on the wire are radians, azimuths clockwise from north
//! in [0, 2π). Timestamps are `u64` nanoseconds: `sensor_time_ns` on the
//! sensor's own timeline, the others on CLOCK_MONOTONIC.

use bytemuck::{Pod, Zeroable};
use core::fmt::Debug;
use core::mem::{align_of, size_of};
use iceoryx2::prelude::ZeroCopySend;

#[macro_use]
mod names;
mod topic;
pub use topic::{Message, Topic};

/// `Header::flags` bits.
pub mod header_flags {
    bits! { u32;
        /// The stream ends here; the sample carries no data.
        END_OF_STREAM = 1 << 0;
    }
}

/// Header flag: the stream ends here; the sample carries no data.
pub const FLAG_END_OF_STREAM: u32 = header_flags::END_OF_STREAM;

/// First field of every sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Header {
    /// Per-publisher sequence number, from 0, without gaps.
    pub seq: u64,
    /// Time of the measurement on the sensor's timeline, ns from the start of the run.
    pub sensor_time_ns: u64,
    /// CLOCK_MONOTONIC when acquisition read the raw sample this one derives from.
    pub origin_ns: u64,
    /// CLOCK_MONOTONIC when this sample was published.
    pub publish_ns: u64,
    /// `FLAG_*` bits.
    pub flags: u32,
    /// Explicit padding.
    pub reserved: u32,
}

impl Header {
    /// True on the end-of-stream marker.
    pub fn is_end_of_stream(&self) -> bool {
        self.flags & FLAG_END_OF_STREAM != 0
    }
}

/// `Session::source` values.
pub mod source_kind {
    values! {
        /// The built-in walk simulator.
        SIMULATOR = 0 => "simulator";
        /// A recording (CSV v1 or `.pnsrec`).
        RECORDING = 1 => "recording";
        /// Live sensors.
        LIVE = 2 => "live";
    }
}

/// What the running source says about itself, published once before the
/// first sample (history 1: a process that starts or restarts later still
/// gets it). NaN where unknown.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Session/v1")]
pub struct Session {
    /// Common header (`sensor_time_ns`: the first sample's time).
    pub header: Header,
    /// Magnetic declination, degrees east.
    pub declination_deg: f64,
    /// Latitude of the start point, degrees.
    pub reference_lat_deg: f64,
    /// Longitude of the start point, degrees.
    pub reference_lon_deg: f64,
    /// Height of the start point, m.
    pub reference_alt_m: f64,
    /// Nominal IMU sample rate, Hz.
    pub imu_rate_hz: f64,
    /// Expected Earth field magnitude at the reference point (World
    /// Magnetic Model), µT.
    pub expected_field_ut: f64,
    /// Expected field inclination there, degrees.
    pub expected_inclination_deg: f64,
    /// `source_kind` value.
    pub source: u32,
    /// Explicit padding.
    pub reserved: u32,
}

/// `Imu::status` bits: a sample that fails a plausibility check keeps its
/// slot in the stream and says what is wrong with it.
pub mod imu_status {
    bits! { u32;
        /// The accelerometer reading is missing, non-finite or implausible.
        ACC_INVALID = 1 << 0;
        /// The gyroscope reading is missing, non-finite or implausible.
        GYRO_INVALID = 1 << 1;
        /// The magnetometer reading is missing, non-finite or implausible.
        MAG_INVALID = 1 << 2;
        /// A sensor reached its measurement range.
        SATURATED = 1 << 3;
        /// The sample follows a gap in the sensor time (dropped packets).
        TIME_GAP = 1 << 4;
    }
}

/// Accelerometer, gyroscope and magnetometer sample, body frame FRD.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Imu/v1")]
pub struct Imu {
    /// Common header.
    pub header: Header,
    /// Specific force, m/s²; at rest and level (0, 0, -9.81).
    pub acc_mps2: [f64; 3],
    /// Angular rate, rad/s.
    pub gyro_radps: [f64; 3],
    /// Magnetic field, µT.
    pub mag_ut: [f64; 3],
    /// Sensor temperature, °C (NaN when unknown).
    pub temperature_c: f64,
    /// `imu_status` bits.
    pub status: u32,
    /// Explicit padding.
    pub reserved: u32,
}

/// `Baro::status` and `Gnss::status` bits.
pub mod aiding_status {
    bits! { u32;
        /// The reading is non-finite or outside the physical range.
        INVALID = 1 << 0;
    }
}

/// Barometer sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Baro/v1")]
pub struct Baro {
    /// Common header.
    pub header: Header,
    /// Static pressure, Pa.
    pub pressure_pa: f64,
    /// Sensor temperature, °C (NaN when unknown).
    pub temperature_c: f64,
    /// `aiding_status` bits.
    pub status: u32,
    /// Explicit padding.
    pub reserved: u32,
}

/// `Gnss::fix_type` values.
pub mod fix_type {
    values! {
        /// No fix.
        NONE = 0 => "none";
        /// Horizontal fix only.
        FIX_2D = 2 => "2d";
        /// Horizontal and vertical fix.
        FIX_3D = 3 => "3d";
    }
}

/// GNSS fix.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Gnss/v1")]
pub struct Gnss {
    /// Common header.
    pub header: Header,
    /// WGS84 latitude, degrees.
    pub lat_deg: f64,
    /// WGS84 longitude, degrees.
    pub lon_deg: f64,
    /// Height, m.
    pub alt_m: f64,
    /// Horizontal accuracy (1-sigma), m.
    pub hacc_m: f64,
    /// Vertical accuracy (1-sigma), m; NaN when unknown.
    pub vacc_m: f64,
    /// Ground speed, m/s; NaN when unknown.
    pub speed_mps: f64,
    /// Course over ground, degrees clockwise from true north; NaN when unknown.
    pub course_deg: f64,
    /// `fix_type` value.
    pub fix_type: u32,
    /// Satellites used (0 when unknown).
    pub satellites: u32,
    /// `aiding_status` bits.
    pub status: u32,
    /// Explicit padding.
    pub reserved: u32,
}

/// `Heading::mode`, `Step::mode` and `Nav::mode` values: which source carries the azimuth.
pub mod heading_mode {
    values! {
        /// No azimuth yet (standstill at start, calibration in progress).
        INITIALISING = 0 => "init";
        /// Compass azimuth, gyro bias kept calibrated by it.
        COMPASS = 1 => "compass";
        /// Compass disturbed: the gyroscope bridges from the last good azimuth.
        GYRO_BRIDGE = 2 => "gyro";
        /// GNSS course in use.
        GNSS = 3 => "gnss";
    }
}

/// `Heading::flags` and `Step::flags` bits.
pub mod heading_flags {
    bits! { u32;
        /// The magnetic field is disturbed (field RMS over three steps above the
        /// threshold, or compass and gyro rates disagree).
        DISTURBED = 1 << 0;
        /// The unit stands still.
        STANDSTILL = 1 << 1;
        /// A turn on the spot is in progress (calibration turn); steps in it do not advance the position.
        TURNING_ON_SPOT = 1 << 2;
        /// The compass calibration in use was fitted on this run.
        CALIBRATED = 1 << 3;
        /// The input sample was invalid; the output holds the last good state.
        INPUT_INVALID = 1 << 4;
        /// A step in a turn as on the spot would be (peak well below walking):
        /// on the spot, if the turn is found to be.
        PIVOT = 1 << 5;
    }
}

/// `Heading::calibration_state` (and [`CalibrationReport::state`]) values:
/// how far the compass calibration has come.
pub mod calibration_state {
    values! {
        /// No calibration is known: the compass sigma covers what an unknown
        /// hard iron can do.
        UNCALIBRATED = 0 => "uncalibrated";
        /// Being learnt while walking: the sigma shrinks with the headings seen.
        CALIBRATING = 1 => "calibrating";
        /// Known (`calibration_source` says from where).
        CALIBRATED = 2 => "calibrated";
    }
}

/// `Heading::calibration_source` (and [`CalibrationReport::source`]) values:
/// where the calibration in use comes from.
pub mod calibration_source {
    values! {
        /// None: the raw field (or what the walk has taught so far).
        NONE = 0 => "none";
        /// Fitted from a turn on the spot of this run.
        TURN = 1 => "turn";
        /// The user profile's.
        PROFILE = 2 => "profile";
        /// Learnt while walking.
        ONLINE = 3 => "online";
        /// Carried over from the heading process this one replaced (a restart).
        RESUMED = 4 => "resumed";
    }
}

/// `Heading::calibration_reason` (and [`CalibrationReport::reason`]) values:
/// why the calibration is not (or no longer) known.
pub mod calibration_reason {
    values! {
        /// Nothing to say: calibrated, or learning.
        NONE = 0 => "none";
        /// No clean window seen yet.
        NO_DATA = 1 => "no_data";
        /// A turn on the spot was refused (its fit's residual was too poor: a
        /// disturbed field, or no full turn in it).
        TURN_REFUSED = 2 => "turn_refused";
        /// The field stopped fitting the learnt calibration: learning started over.
        DIVERGED = 3 => "diverged";
        /// Learning while walking is disabled, and there is no static calibration.
        DISABLED = 4 => "disabled";
    }
}

/// Fused heading, per IMU sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Heading/v2")]
pub struct Heading {
    /// Common header.
    pub header: Header,
    /// Fused azimuth of the unit, rad, clockwise from true north.
    pub azimuth_rad: f64,
    /// 1-sigma of the fused azimuth, rad.
    pub sigma_azimuth_rad: f64,
    /// Tilt-compensated compass azimuth, rad, true north (declination applied).
    pub compass_azimuth_rad: f64,
    /// 1-sigma of the compass azimuth, rad.
    pub compass_sigma_rad: f64,
    /// Gyro-integrated azimuth, rad.
    pub gyro_azimuth_rad: f64,
    /// 1-sigma of the gyro azimuth, rad.
    pub gyro_sigma_rad: f64,
    /// Estimated bias of the vertical gyro, rad/s.
    pub gyro_bias_radps: f64,
    /// 1-sigma of the bias, rad/s.
    pub gyro_bias_sigma_radps: f64,
    /// Pitch, rad (positive nose up).
    pub pitch_rad: f64,
    /// Roll, rad (positive right side down).
    pub roll_rad: f64,
    /// Magnitude of the measured field (calibrated), µT.
    pub field_norm_ut: f64,
    /// RMS of the field magnitude over the last three steps, µT.
    pub field_rms_ut: f64,
    /// Seconds since the last gyro bias update.
    pub since_bias_update_s: f64,
    /// Redundancy number of the azimuth (paper, Table 1), %.
    pub redundancy_pct: f64,
    /// Every step up to this sensor time (ns, inclusive) has been published
    /// (the detector confirms a step after it): the watermark downstream.
    pub steps_complete_ns: u64,
    /// `heading_mode` value.
    pub mode: u32,
    /// `heading_flags` bits.
    pub flags: u32,
    /// `calibration_state` value of the compass calibration.
    pub calibration_state: u32,
    /// `calibration_source` value.
    pub calibration_source: u32,
    /// `calibration_reason` value.
    pub calibration_reason: u32,
    /// Samples the calibration rests on (step windows learnt while walking;
    /// magnetometer samples of a turn).
    pub calibration_samples: u32,
    /// RMS residual of the fit the calibration rests on, µT.
    pub calibration_residual_ut: f64,
    /// Largest azimuth 1-sigma the calibration leaves at any heading, rad.
    pub calibration_sigma_rad: f64,
}

impl Heading {
    /// The `calibration_*` fields together.
    pub fn calibration(&self) -> CalibrationReport {
        CalibrationReport {
            state: self.calibration_state,
            source: self.calibration_source,
            reason: self.calibration_reason,
            samples: self.calibration_samples,
            residual_ut: self.calibration_residual_ut,
            sigma_rad: self.calibration_sigma_rad,
        }
    }
}

/// One detected step; `header.sensor_time_ns` is the time of the step.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Step/v2")]
pub struct Step {
    /// Common header.
    pub header: Header,
    /// Step number, from 0.
    pub index: u64,
    /// Time since the previous step, s.
    pub duration_s: f64,
    /// Step frequency, Hz.
    pub frequency_hz: f64,
    /// Variance of the vertical specific force over the step, (m/s²)².
    pub acc_variance_m2ps4: f64,
    /// Peak-to-peak vertical specific force over the step, m/s².
    pub acc_peak_to_peak_mps2: f64,
    /// Vertical excursion of the unit over the step (the vertical specific
    /// force integrated twice, drift removed per step), m; NaN when it
    /// could not be measured.
    pub vertical_excursion_m: f64,
    /// Azimuth of walk for this step, rad, clockwise from true north.
    pub azimuth_rad: f64,
    /// 1-sigma of the azimuth of walk, rad.
    pub sigma_azimuth_rad: f64,
    /// Mean pitch over the step, rad.
    pub pitch_rad: f64,
    /// Mean roll over the step, rad.
    pub roll_rad: f64,
    /// Redundancy number of the azimuth at this step, %.
    pub redundancy_pct: f64,
    /// Seconds since the last gyro bias update, at this step.
    pub since_bias_update_s: f64,
    /// Largest azimuth error that the disturbance detection would not catch
    /// at this step, rad (drives the external reliability, Figure 8).
    pub undetectable_azimuth_rad: f64,
    /// RMS rotation rate of the unit across the vertical over the last
    /// strides, rad/s (a unit on the trunk tilts slowly, one in the hand or
    /// a pocket fast).
    pub tilt_rate_radps: f64,
    /// `heading_mode` value at this step.
    pub mode: u32,
    /// `heading_flags` bits at this step.
    pub flags: u32,
}

/// `Nav::flags` bits.
pub mod nav_flags {
    bits! { u32;
        /// `lat_deg`/`lon_deg`/`alt_m` are valid (a reference position is known).
        LATLON_VALID = 1 << 0;
        /// A GNSS fix was fused since the previous sample.
        GNSS_UPDATED = 1 << 1;
        /// The azimuth was disturbed at this step.
        DISTURBED = 1 << 2;
        /// The altitude comes from the barometer.
        BARO_ALTITUDE = 1 << 3;
        /// A GNSS fix was rejected (invalid, impossible jump, outlier) since the previous sample.
        GNSS_REJECTED = 1 << 4;
        /// A pressure was rejected (invalid, spike) since the previous sample.
        BARO_REJECTED = 1 << 5;
        /// The step was on stairs (the barometer saw the climb).
        STAIRS = 1 << 6;
        /// The floor changed at this step.
        FLOOR_CHANGED = 1 << 7;
        /// A step on the spot: counted, no displacement.
        ON_SPOT = 1 << 8;
        /// The step's inputs were not usable (non-finite); fallbacks were used.
        STEP_INVALID = 1 << 9;
        /// The dead-reckoning inputs are not trustworthy (see `health_flags`);
        /// the reliability indicators are lowered.
        UNTRUSTED = 1 << 10;
        /// GNSS fixes kept disagreeing with the position: it was re-initialised on them.
        GNSS_RESET = 1 << 11;
        /// The GNSS distance disagreed with the step model beyond the gate of
        /// its prior (`scale_gate_chi2`): the step scale went back to it.
        SCALE_RESET = 1 << 12;
        /// The step's length came from the inverted pendulum on its vertical
        /// excursion (unset: from the fallback model, a stair tread, or none).
        STEP_PENDULUM = 1 << 13;
        /// The fixes show the heading off by more than its sigma (the path
        /// walked along its azimuths is turned from theirs): the position
        /// takes its error to be as large as they show.
        HEADING_DOUBTED = 1 << 14;
    }
}

/// `Nav::health_flags` bits, folded from the supervisor's `health` topic
/// and the inputs' sequence numbers. In lossless delivery (replay, `--speed
/// max`) a late or stalled process delays data but loses none, so only
/// deaths, restarts and gaps count there.
pub mod health_flags {
    bits! { u32;
        /// Acquisition is late, stalled, dead, restarted or failed.
        ACQUISITION_DEGRADED = 1 << 0;
        /// Heading fusion is late, stalled, dead, restarted or failed.
        HEADING_DEGRADED = 1 << 1;
        /// Navigation itself was late, stalled or restarted.
        NAVIGATION_DEGRADED = 1 << 2;
        /// Input samples were lost upstream (sequence gaps), recently.
        INPUT_GAP = 1 << 3;
        /// No supervisor is watching (no `health` sample recently, live delivery).
        UNSUPERVISED = 1 << 4;
    }
}

/// Navigation solution, per step.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Nav/v3")]
pub struct Nav {
    /// Common header.
    pub header: Header,
    /// Steps counted so far.
    pub steps: u64,
    /// East of the start point, m.
    pub east_m: f64,
    /// North of the start point, m.
    pub north_m: f64,
    /// Up from the start point, m.
    pub up_m: f64,
    /// WGS84 latitude, degrees (valid with `nav_flags::LATLON_VALID`).
    pub lat_deg: f64,
    /// WGS84 longitude, degrees.
    pub lon_deg: f64,
    /// Height, m.
    pub alt_m: f64,
    /// 1-sigma east, m.
    pub sigma_east_m: f64,
    /// 1-sigma north, m.
    pub sigma_north_m: f64,
    /// 1-sigma up, m (NaN without an altitude source).
    pub sigma_up_m: f64,
    /// Distance walked, m.
    pub distance_m: f64,
    /// Azimuth of walk used for the last step, rad, true north.
    pub azimuth_rad: f64,
    /// 1-sigma of that azimuth, rad.
    pub sigma_azimuth_rad: f64,
    /// Length of the last step, m.
    pub step_length_m: f64,
    /// Redundancy number of the azimuth (Table 1), %.
    pub redundancy_pct: f64,
    /// Planimetric reliability indicator (Table 2), %.
    pub reliability_plan_pct: f64,
    /// Altimetric reliability indicator (Table 2), %.
    pub reliability_alt_pct: f64,
    /// External reliability: horizontal effect of the largest undetectable
    /// disturbance since the last absolute fix (Figure 8), m.
    pub external_reliability_m: f64,
    /// East component of the external reliability, m.
    pub external_reliability_east_m: f64,
    /// North component of the external reliability, m.
    pub external_reliability_north_m: f64,
    /// Covariance of east and north, m².
    pub cov_east_north_m2: f64,
    /// Scale of the step model estimated by GNSS (1: the model as calibrated).
    pub step_scale: f64,
    /// 1-sigma of that scale.
    pub step_scale_sigma: f64,
    /// Seconds since the last fused GNSS fix (NaN: none yet).
    pub since_gnss_s: f64,
    /// Seconds since the barometer was last calibrated (NaN: never).
    pub since_baro_calibration_s: f64,
    /// `heading_mode` value.
    pub mode: u32,
    /// `nav_flags` bits.
    pub flags: u32,
    /// `health_flags` bits.
    pub health_flags: u32,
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
    /// Steps whose length came from the fallback model so far (the
    /// pendulum did not fit the unit's motion, or is not the model).
    pub steps_fallback: u32,
    /// Steps on the spot so far (`nav_flags::ON_SPOT`: counted, no
    /// displacement; the calibration turn's).
    pub steps_on_spot: u32,
    /// Explicit padding.
    pub reserved: u32,
}

/// The PNS processes, as indices into `Health` arrays and `Heartbeat::process`.
pub mod process {
    // The names are as in `summary.json` and the service node names.
    values! {
        /// Sensor acquisition.
        ACQUISITION = 0 => "acquisition";
        /// Heading fusion.
        HEADING = 1 => "heading";
        /// Navigation.
        NAVIGATION = 2 => "navigation";
        /// Supervisor.
        SUPERVISOR = 3 => "supervisor";
        /// The bridge to the team's link (`pns bridge`; absent unless
        /// `[bridge] enabled` or `pns run --bridge`).
        BRIDGE = 4 => "bridge";
    }
    /// Number of processes.
    pub const COUNT: usize = 5;
    /// All processes, in index order.
    pub const ALL: [u32; COUNT] = [ACQUISITION, HEADING, NAVIGATION, SUPERVISOR, BRIDGE];
}

/// `Heartbeat::state` values: what a process says of itself.
pub mod run_state {
    values! {
        /// Opening its services.
        STARTING = 0 => "starting";
        /// Processing samples.
        RUNNING = 1 => "running";
        /// End of stream reached and every output published; about to exit.
        FINISHED = 2 => "finished";
        /// Stopping on a termination request.
        STOPPING = 3 => "stopping";
    }
}

/// `ResumeState::valid` bits: which parts of a resume state are set.
pub mod resume_valid {
    bits! { u64;
        /// `gyro_bias_radps` and its sigma.
        GYRO_BIAS = 1 << 0;
        /// The horizontal calibration (`cal_*`).
        CALIBRATION = 1 << 1;
    }
}

/// What a restarted process needs to carry on where its predecessor was,
/// beyond its inputs: heading fusion's gyro bias and the horizontal
/// calibration fitted during the run. Zero (`valid == 0`) for the others.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct ResumeState {
    /// `resume_valid` bits.
    pub valid: u64,
    /// Gyro bias, rad/s.
    pub gyro_bias_radps: f64,
    /// Its 1-sigma, rad/s.
    pub gyro_bias_sigma_radps: f64,
    /// Horizontal calibration: scale of Hx.
    pub cal_x_sf: f64,
    /// Scale of Hy.
    pub cal_y_sf: f64,
    /// Cross term.
    pub cal_xy: f64,
    /// Offset of Hx, µT.
    pub cal_x0_ut: f64,
    /// Offset of Hy, µT.
    pub cal_y0_ut: f64,
}

/// The compass calibration as heading fusion last gave it out (the
/// `calibration_*` fields of its last `heading` sample): what its
/// heartbeats carry, so that the supervisor can tell the state at the end
/// of a run (`summary.json`) without reading every heading sample. Zero
/// for the other processes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct CalibrationReport {
    /// `calibration_state` value.
    pub state: u32,
    /// `calibration_source` value.
    pub source: u32,
    /// `calibration_reason` value.
    pub reason: u32,
    /// Samples the calibration rests on.
    pub samples: u32,
    /// RMS residual of its fit, µT.
    pub residual_ut: f64,
    /// Largest azimuth 1-sigma it leaves at any heading, rad.
    pub sigma_rad: f64,
}

/// Where a stage's time goes on the hop into it, per sample that woke it
/// (a sample already queued behind another is not timed: its wait is
/// queueing, which the end-to-end latency shows): median and 99th
/// percentile, ns. Zero where nothing was timed.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct HopBreakdown {
    /// Upstream publish stamp → this stage awake (its wait returned, or its
    /// blocking receive did): the producer's send and wake-up calls, the
    /// kernel's wake-up and the scheduler.
    pub wait_p50_ns: u32,
    /// 99th percentile of the wait.
    pub wait_p99_ns: u32,
    /// Awake → the sample in hand (draining wake-ups, reading the queues).
    pub receive_p50_ns: u32,
    /// 99th percentile of the receive.
    pub receive_p99_ns: u32,
    /// Sample in hand → this stage's publish stamp of what it produced.
    pub compute_p50_ns: u32,
    /// 99th percentile of the compute.
    pub compute_p99_ns: u32,
    /// The wake-up calls after a publish (waking the readers).
    pub notify_p50_ns: u32,
    /// 99th percentile of the wake-up calls.
    pub notify_p99_ns: u32,
}

/// Liveness and counters of one process, once per sensor period while it
/// runs (published without a wake-up: the supervisor reads them on its tick).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Heartbeat/v4")]
pub struct Heartbeat {
    /// Common header (`sensor_time_ns`: the last input sample's sensor time).
    pub header: Header,
    /// `process` value.
    pub process: u32,
    /// OS process id.
    pub pid: u32,
    /// `run_state` value.
    pub state: u32,
    /// Bad optional fields of good input rows read as missing (acquisition;
    /// saturating). Was explicit padding, always 0: the layout is unchanged.
    pub fields_ignored: u32,
    /// Main-loop iterations so far.
    pub loop_count: u64,
    /// Input samples taken (acquisition: samples read from its source).
    pub samples_in: u64,
    /// Samples published.
    pub samples_out: u64,
    /// Input samples lost (sequence gaps, overflow) or output samples that could not be delivered.
    pub samples_dropped: u64,
    /// Input rows rejected as invalid (acquisition), or samples flagged invalid (heading).
    pub rows_rejected: u64,
    /// Times its input topic missed its deadline (paced runs).
    pub deadline_misses: u64,
    /// Sequence number of the last sample taken from its main input (a
    /// restarted successor counts what it missed from there).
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
    pub resume: ResumeState,
    /// Heading fusion: the compass calibration of its last sample.
    pub calibration: CalibrationReport,
    /// Where its time goes on the hop into it (refreshed with the latency
    /// percentiles).
    pub breakdown: HopBreakdown,
}

/// `Health::states` values: what the supervisor says of each process.
pub mod health_state {
    // The names are as in `summary.json`.
    values! {
        /// Not started yet, or starting.
        STARTING = 0 => "starting";
        /// Keeping up.
        OK = 1 => "ok";
        /// A deadline missed or latency above threshold.
        LATE = 2 => "late";
        /// No output for too long while alive (e.g. SIGSTOP).
        STALLED = 3 => "stalled";
        /// The process or its iceoryx2 node died.
        DEAD = 4 => "dead";
        /// Restarted after a death, not yet back to ok.
        RESTARTED = 5 => "restarted";
        /// Crashed repeatedly; given up on after back-off.
        FAILED = 6 => "failed";
        /// Finished its stream and exited normally.
        FINISHED = 7 => "finished";
        /// Not part of this run (the bridge, unless it is enabled).
        ABSENT = 8 => "absent";
    }
    /// Number of states.
    pub const COUNT: usize = 9;
}

/// `Health::flags` bits.
pub mod system_flags {
    bits! { u32;
        /// Every pipeline stage is connected to its inputs: acquisition may start.
        PIPELINE_READY = 1 << 0;
        /// The supervisor is shutting the system down.
        SHUTTING_DOWN = 1 << 1;
    }
}

/// Per-process health as the supervisor sees it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[type_name("pns::Health/v2")]
pub struct Health {
    /// Common header.
    pub header: Header,
    /// `health_state` per process, indexed by `process` value.
    pub states: [u32; process::COUNT],
    /// Restarts so far per process.
    pub restarts: [u32; process::COUNT],
    /// `system_flags` bits.
    pub flags: u32,
    /// Explicit padding.
    pub reserved: u32,
}

/// Every flag word of the layouts (the `u32` ones; `resume_valid` is
/// `u64`) with the names of its bits, by module name.
pub const FLAG_WORDS: &[(&str, &[(u32, &str)])] = &[
    ("header_flags", header_flags::NAMES),
    ("imu_status", imu_status::NAMES),
    ("aiding_status", aiding_status::NAMES),
    ("heading_flags", heading_flags::NAMES),
    ("nav_flags", nav_flags::NAMES),
    ("health_flags", health_flags::NAMES),
    ("system_flags", system_flags::NAMES),
];

/// One enumerated field: its module's name, its values with their names,
/// and its `name` function.
pub type ValueWord = (
    &'static str,
    &'static [(u32, &'static str)],
    fn(u32) -> &'static str,
);

/// Every enumerated field's values with their names, by module name.
pub const VALUE_WORDS: &[ValueWord] = &[
    ("source_kind", source_kind::NAMES, source_kind::name),
    ("fix_type", fix_type::NAMES, fix_type::name),
    ("heading_mode", heading_mode::NAMES, heading_mode::name),
    (
        "calibration_state",
        calibration_state::NAMES,
        calibration_state::name,
    ),
    (
        "calibration_source",
        calibration_source::NAMES,
        calibration_source::name,
    ),
    (
        "calibration_reason",
        calibration_reason::NAMES,
        calibration_reason::name,
    ),
    ("process", process::NAMES, process::name),
    ("run_state", run_state::NAMES, run_state::name),
    ("health_state", health_state::NAMES, health_state::name),
];

/// Every layout is exactly the sum of its fields (no hidden padding) and
/// 8-byte aligned; a change here is a wire change: bump the type's `/vN`.
const _: () = {
    assert!(size_of::<Header>() == 40);
    assert!(size_of::<Session>() == 104);
    assert!(size_of::<Imu>() == 128);
    assert!(size_of::<Baro>() == 64);
    assert!(size_of::<Gnss>() == 112);
    assert!(size_of::<Heading>() == 200);
    assert!(size_of::<Step>() == 160);
    assert!(size_of::<Nav>() == 288);
    assert!(size_of::<CalibrationReport>() == 32);
    assert!(size_of::<HopBreakdown>() == 32);
    assert!(size_of::<Heartbeat>() == 280);
    assert!(size_of::<Health>() == 88);
    assert!(align_of::<Imu>() == 8 && align_of::<Nav>() == 8 && align_of::<Health>() == 8);
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_a_versioned_pns_type_name() {
        for topic in Topic::ALL {
            let name = topic.type_name();
            assert!(name.starts_with("pns::"), "{name}");
            let version = name.rsplit_once("/v").map(|(_, v)| v);
            assert!(
                version.is_some_and(|v| !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit())),
                "{name}"
            );
        }
    }

    #[test]
    fn header_is_the_first_field() {
        let imu = Imu {
            header: Header {
                seq: 7,
                ..Header::default()
            },
            ..Imu::default()
        };
        let base = core::ptr::addr_of!(imu) as usize;
        assert_eq!(core::ptr::addr_of!(imu.header) as usize, base);
        assert_eq!(imu.header().seq, 7);
    }

    #[test]
    fn heading_v2_appends_the_calibration_after_the_v1_fields() {
        use core::mem::offset_of;
        assert_eq!(Heading::TYPE_NAME, "pns::Heading/v2");
        // The v1 fields keep their offsets; the calibration follows without
        // padding: four u32 (16 bytes) from the 8-aligned end of v1, then
        // the two f64.
        assert_eq!(offset_of!(Heading, flags), 164);
        assert_eq!(offset_of!(Heading, calibration_state), 168);
        assert_eq!(offset_of!(Heading, calibration_source), 172);
        assert_eq!(offset_of!(Heading, calibration_reason), 176);
        assert_eq!(offset_of!(Heading, calibration_samples), 180);
        assert_eq!(offset_of!(Heading, calibration_residual_ut), 184);
        assert_eq!(offset_of!(Heading, calibration_sigma_rad), 192);
        assert_eq!(size_of::<Heading>(), 200);
        assert_eq!(align_of::<Heading>(), 8);
        assert_eq!(Topic::Heading.payload_size(), 200);
    }

    #[test]
    fn calibration_values_have_distinct_names() {
        use std::collections::BTreeSet;
        let names = |name: fn(u32) -> &'static str, values: &[u32]| {
            let set: BTreeSet<&str> = values.iter().map(|v| name(*v)).collect();
            assert_eq!(set.len(), values.len(), "{set:?}");
            assert!(!set.contains("unknown"), "{set:?}");
            assert_eq!(name(99), "unknown");
            set
        };
        use calibration_reason as r;
        use calibration_source as src;
        use calibration_state as st;
        let states = names(
            st::name,
            &[st::UNCALIBRATED, st::CALIBRATING, st::CALIBRATED],
        );
        assert_eq!(
            states.into_iter().collect::<Vec<_>>(),
            ["calibrated", "calibrating", "uncalibrated"]
        );
        let sources = [
            src::NONE,
            src::TURN,
            src::PROFILE,
            src::ONLINE,
            src::RESUMED,
        ];
        assert_eq!(names(src::name, &sources).len(), 5);
        assert_eq!(src::name(src::TURN), "turn");
        let reasons = [
            r::NONE,
            r::NO_DATA,
            r::TURN_REFUSED,
            r::DIVERGED,
            r::DISABLED,
        ];
        assert_eq!(names(r::name, &reasons).len(), 5);
        assert_eq!(r::name(r::TURN_REFUSED), "turn_refused");
        // Zero is the state of a default (zeroed) sample.
        assert_eq!(
            st::name(Heading::default().calibration_state),
            "uncalibrated"
        );
    }

    #[test]
    fn every_defined_bit_has_one_name_and_is_one_bit() {
        use std::collections::BTreeSet;
        let mut words: Vec<(&str, Vec<(u64, &str)>)> = FLAG_WORDS
            .iter()
            .map(|(word, names)| {
                (
                    *word,
                    names.iter().map(|(b, n)| (u64::from(*b), *n)).collect(),
                )
            })
            .collect();
        words.push(("resume_valid", resume_valid::NAMES.to_vec()));
        let mut total = 0;
        for (word, names) in &words {
            assert!(!names.is_empty(), "{word}");
            let bits: BTreeSet<u64> = names.iter().map(|(b, _)| *b).collect();
            let texts: BTreeSet<&str> = names.iter().map(|(_, n)| *n).collect();
            assert_eq!(bits.len(), names.len(), "{word}: a bit twice");
            assert_eq!(texts.len(), names.len(), "{word}: a name twice");
            for (bit, name) in names {
                assert_eq!(bit.count_ones(), 1, "{word}::{name} is not one bit");
                assert!(
                    name.bytes()
                        .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == b'_'),
                    "{word}::{name}"
                );
            }
            total += names.len();
        }
        // Every bit the source declares is in a `bits!` list (and so has its
        // name): a `pub const` shifted bit outside one would have none.
        let source = include_str!("lib.rs");
        let shift = concat!(" = 1 ", "<< ");
        let stray: Vec<&str> = source
            .lines()
            .filter(|l| l.trim_start().starts_with("pub const") && l.contains(shift))
            .collect();
        assert!(stray.is_empty(), "bits outside a bits! list: {stray:?}");
        let listed = source.lines().filter(|l| l.contains(shift)).count();
        assert_eq!(listed, total, "a bits! list that FLAG_WORDS does not name");
        // Decoding: the names of the bits set, in order; the others are left.
        let flags = nav_flags::DISTURBED | nav_flags::ON_SPOT | (1 << 31);
        assert_eq!(
            nav_flags::names(flags).collect::<Vec<_>>(),
            ["DISTURBED", "ON_SPOT"]
        );
        assert_eq!(flags & !nav_flags::DEFINED, 1 << 31);
        assert_eq!(header_flags::END_OF_STREAM, FLAG_END_OF_STREAM);
    }

    #[test]
    fn every_value_has_one_name_and_undefined_ones_are_unknown() {
        use std::collections::BTreeSet;
        for (word, names, name) in VALUE_WORDS {
            let values: BTreeSet<u32> = names.iter().map(|(v, _)| *v).collect();
            let texts: BTreeSet<&str> = names.iter().map(|(_, n)| *n).collect();
            assert_eq!(values.len(), names.len(), "{word}: a value twice");
            assert_eq!(texts.len(), names.len(), "{word}: a name twice");
            assert!(!texts.contains("unknown"), "{word}");
            for (value, text) in *names {
                assert_eq!(name(*value), *text, "{word}");
            }
            assert_eq!(name(999), "unknown", "{word}");
        }
        assert_eq!(heading_mode::name(heading_mode::GYRO_BRIDGE), "gyro");
        assert_eq!(fix_type::name(fix_type::FIX_3D), "3d");
        assert_eq!(source_kind::name(source_kind::LIVE), "live");
        assert_eq!(run_state::name(run_state::RUNNING), "running");
        assert_eq!(process::NAMES.len(), process::COUNT);
        assert_eq!(health_state::NAMES.len(), health_state::COUNT);
    }

    #[test]
    fn end_of_stream_flag_round_trips() {
        let mut h = Header::default();
        assert!(!h.is_end_of_stream());
        h.flags |= FLAG_END_OF_STREAM;
        assert!(h.is_end_of_stream());
    }
}
