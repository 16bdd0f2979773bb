//! The built-in walk simulator: the default sensor source, and the ground
//! truth every algorithm of PNS is tested against.
//!
//! At [`Simulator::new`] a scenario is laid out as a route (legs with
//! smooth curvature and slope) and a step schedule (heel strikes with
//! drawn durations and lengths); then each IMU sample evaluates continuous
//! functions of time, so position, velocity, acceleration, attitude and
//! rates are consistent with each other:
//!
//! - position = mean path P(s(t)) + gait oscillation of the waist (exact
//!   double integral of the acceleration templates, see `gait`);
//! - attitude R_nb = Rz(yaw)·Ry(pitch)·Rx(roll) (body FRD to NED) with
//!   yaw = walking direction + misalignment + hip sway, pitch/roll =
//!   mounting offsets + sway + lean into turns + standing sway;
//! - accelerometer f = R_nbᵀ(a − g), g = (0, 0, g) NED, g from the WGS84
//!   Somigliana formula at the reference latitude with the free-air
//!   correction at the reference height (≈ 9.8067 m/s² by default);
//! - gyroscope ω = vee(log(R(t−h)ᵀR(t+h)))/(2h) + Earth rate, then errors;
//! - magnetometer m = S·Mᵀ·R_nbᵀ(B_earth + B_dipoles) + h + n (soft iron S,
//!   axis misalignment M, hard iron h).
//!
//! Every seed is its own unit (iron, mounting, misalignment, gyro), walker
//! and GNSS receiver, drawn by `[sim.variation]` (see `variation`); the
//! settings' fixed values are the unit when it is disabled.
//!
//! Pure and deterministic: the same settings, scenario and seed give
//! bitwise identical outputs; independent random streams per subsystem.

mod gait;
mod gnss;
mod magnetic;
mod rng;
mod route;
mod scenario;
mod sensors;
mod settings;
mod smooth;
mod truth;
mod variation;

pub use scenario::Scenario;
pub use settings::{
    AccelSettings, BaroSettings, GaitSettings, GnssSettings, GyroSettings, MagSettings,
    MountingSettings, RouteSettings, SimSettings, TemperatureSettings,
};
pub use truth::{Activity, STEPS_HEADER, TRUTH_HEADER, TruthState, TruthStep, TruthWriter};
pub use variation::{
    Drawn, DrawnReceiver, DrawnUnit, DrawnWalker, STEP_LENGTH_PER_HEIGHT, UnitVariation,
};

use gait::Gait;
use gnss::{LocalFrame, Receiver};
use magnetic::{Environment, earth_field_ned};
use nalgebra::{Rotation3, Vector3};
use pns_acquisition_core::sample::{Metadata, RawSample};
use rng::{Stream, stream};
use route::{Doing, Geometry, Timeline};
use scenario::{LegKind, Sky, SkyZone};
use sensors::{Accel, Barometer, Gyro, Magnetometer, Thermometer};
use smooth::wrap_deg;

/// Why a simulator cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A setting is out of its physical range.
    #[error("invalid simulator setting {name}: {reason}")]
    InvalidSetting {
        /// The field, dotted (`gait.cadence_hz`).
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The scenario name is not known.
    #[error("unknown scenario {name:?} (valid: {valid})")]
    UnknownScenario {
        /// What was asked for.
        name: String,
        /// The valid names, comma separated.
        valid: String,
    },
    /// The settings make a route that cannot be simulated.
    #[error("invalid route: {reason}")]
    InvalidRoute {
        /// Why.
        reason: String,
    },
}

/// One IMU sample with its truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOutput {
    /// What the sensors report.
    pub sample: RawSample,
    /// What really happened at `sample.t_ns`.
    pub truth: TruthState,
    /// A heel strike happened in (t − period, t].
    pub step: Option<TruthStep>,
}

/// The true sensor parameters a calibration or estimator should recover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorTruth {
    /// Gyro turn-on bias, rad/s (the slowly varying part is in
    /// [`TruthState::gyro_bias_radps`]).
    pub gyro_turn_on_bias_radps: [f64; 3],
    /// Gyro I + M (scale factors and cross-axis terms), rows.
    pub gyro_gain: [[f64; 3]; 3],
    /// Accelerometer bias, m/s².
    pub accel_bias_mps2: [f64; 3],
    /// Hard iron, µT (body frame).
    pub hard_iron_ut: [f64; 3],
    /// Soft iron, rows.
    pub soft_iron: [[f64; 3]; 3],
    /// Magnetometer axes against the body axes, (roll, pitch, yaw) degrees.
    pub mag_misalignment_deg: [f64; 3],
    /// Mounting pitch of the unit on the walker (nose up positive), degrees.
    pub mounting_pitch_deg: f64,
    /// Mounting roll (right side down positive), degrees.
    pub mounting_roll_deg: f64,
    /// Yaw of the unit's x axis against the walking direction, degrees.
    pub mounting_yaw_deg: f64,
    /// Earth field, NED, µT.
    pub earth_field_ned_ut: [f64; 3],
    /// Gravity magnitude used, m/s².
    pub gravity_mps2: f64,
    /// Earth rotation rate in NED, rad/s (zeros when disabled).
    pub earth_rate_ned_radps: [f64; 3],
}

/// Half-interval of the central difference that gives the body rate, s.
const RATE_H_S: f64 = 1e-4;

/// WGS84 normal gravity (Somigliana) at a latitude, with the free-air
/// correction for the height, m/s².
fn gravity(lat_deg: f64, alt_m: f64) -> f64 {
    let s2 = lat_deg.to_radians().sin().powi(2);
    let g0 = 9.780_325_335_9 * (1.0 + 0.001_931_852_652_41 * s2)
        / (1.0 - 0.006_694_379_990_13 * s2).sqrt();
    g0 - 3.086e-6 * alt_m
}

/// Earth rotation rate in NED at the reference latitude, rad/s (zeros when
/// the gyro model leaves it out).
fn earth_rate_ned(settings: &SimSettings) -> Vector3<f64> {
    let lat = settings.reference_lat_deg.to_radians();
    let omega = 7.292_115e-5;
    if settings.gyro.earth_rate {
        Vector3::new(omega * lat.cos(), 0.0, -omega * lat.sin())
    } else {
        Vector3::zeros()
    }
}

/// Standing sway: two incommensurate sinusoids per axis with drawn phases.
#[derive(Debug, Clone)]
struct Posture {
    amp_rad: f64,
    phases: [[f64; 2]; 3],
}

impl Posture {
    const FREQ_HZ: [[f64; 2]; 3] = [[0.071, 0.23], [0.13, 0.31], [0.17, 0.43]];

    fn draw(settings: &SimSettings, seed: u64) -> Self {
        let mut posture_rng = stream(seed, Stream::Posture);
        let mut phase = || posture_rng.uniform(0.0, std::f64::consts::TAU);
        Posture {
            amp_rad: settings.gait.standing_sway_deg.to_radians(),
            phases: [[phase(), phase()], [phase(), phase()], [phase(), phase()]],
        }
    }

    fn at(&self, t: f64) -> [f64; 3] {
        let mut out = [0.0; 3];
        for ((o, ph), f) in out.iter_mut().zip(&self.phases).zip(&Self::FREQ_HZ) {
            *o = self.amp_rad
                * (0.7 * (std::f64::consts::TAU * f[0] * t + ph[0]).sin()
                    + 0.3 * (std::f64::consts::TAU * f[1] * t + ph[1]).sin());
        }
        out
    }
}

/// Everything that does not change while the walk runs.
#[derive(Debug, Clone)]
struct World {
    geometry: Geometry,
    timeline: Timeline,
    gait: Gait,
    environment: Environment,
    sky_default: Sky,
    sky_zones: Vec<SkyZone>,
    earth_field_ned: Vector3<f64>,
    earth_rate_ned: Vector3<f64>,
    gravity: f64,
    mount: [f64; 3],
    turn_lean: f64,
    posture: Posture,
}

/// Kinematics of the unit at one instant.
#[derive(Debug, Clone, Copy)]
struct Kinematics {
    s: f64,
    position_enu: [f64; 3],
    accel_enu: [f64; 3],
    velocity_en: [f64; 2],
    heading: f64,
    attitude: [f64; 3],
}

impl World {
    /// Lays out the scenario's route, step schedule and magnetic
    /// environment, and draws the standing sway.
    fn new(scenario: Scenario, settings: &SimSettings, seed: u64) -> Result<Self, SimError> {
        let plan = scenario.plan(settings);
        let mut route_rng = stream(seed, Stream::Route);
        let mut amp_rng = stream(seed, Stream::GaitAmplitude);
        let (geometry, timeline) = route::build(&plan, settings, &mut route_rng, &mut amp_rng)?;
        let mag = &settings.mag;
        let earth_field_ned =
            earth_field_ned(mag.intensity_ut, mag.inclination_deg, mag.declination_deg);
        let environment = if mag.disturbances && mag.disturbance_scale > 0.0 {
            let earth_dir_enu =
                Vector3::new(earth_field_ned.y, earth_field_ned.x, -earth_field_ned.z).normalize();
            let mut env_rng = stream(
                mag.environment_seed ^ (scenario.place() as u64) << 56,
                Stream::Environment,
            );
            Environment::generate(
                &plan.dipoles,
                &geometry,
                &earth_dir_enu,
                mag.disturbance_scale,
                &mut env_rng,
            )
        } else {
            Environment::default()
        };
        Ok(World {
            gait: Gait::new(&settings.gait),
            environment,
            sky_default: plan.sky_default,
            sky_zones: plan.sky_zones,
            earth_field_ned,
            earth_rate_ned: earth_rate_ned(settings),
            gravity: gravity(settings.reference_lat_deg, settings.reference_alt_m),
            mount: [
                settings.mounting.yaw_misalignment_deg.to_radians(),
                settings.mounting.pitch_deg.to_radians(),
                settings.mounting.roll_deg.to_radians(),
            ],
            turn_lean: settings.gait.turn_lean,
            posture: Posture::draw(settings, seed),
            geometry,
            timeline,
        })
    }

    /// The heel strikes of the schedule, where they happen.
    fn true_steps(&self) -> Vec<TruthStep> {
        self.timeline
            .steps
            .iter()
            .enumerate()
            .map(|(i, st)| {
                let p = self.geometry.at(st.s);
                TruthStep {
                    index: i as u64,
                    t_ns: (st.t * 1e9).round() as u64,
                    east_m: p.en[0],
                    north_m: p.en[1],
                    up_m: p.up[0],
                    length_m: st.length,
                    in_place: st.in_place,
                }
            })
            .collect()
    }

    fn sky(&self, s: f64) -> Sky {
        self.sky_zones
            .iter()
            .find(|z| s >= z.s0_m && s <= z.s1_m)
            .map_or(self.sky_default, |z| z.sky)
    }

    /// (yaw, pitch, roll) from the pieces both kinematics and rates need.
    fn attitude(&self, t: f64, psi: f64, kappa: f64, ds: f64, sway: [f64; 3]) -> [f64; 3] {
        let post = self.posture.at(t);
        let lean = self.turn_lean * (kappa * ds * ds / self.gravity).atan();
        [
            psi + self.mount[0] + sway[0] + post[0],
            self.mount[1] + sway[1] + post[1],
            self.mount[2] + sway[2] + lean + post[2],
        ]
    }

    fn attitude_at(&self, t: f64) -> [f64; 3] {
        let [s, ds, _] = self.timeline.s_at(t);
        let point = self.geometry.at(s);
        let psi = point.heading[0] + self.timeline.spot_at(t)[0];
        let g = self.gait.eval(&self.timeline.episodes, t, false);
        self.attitude(t, psi, point.heading[1], ds, g.sway)
    }

    /// Body rate (without the Earth's), rad/s: the central difference of
    /// the attitude.
    fn body_rate(&self, t: f64) -> Vector3<f64> {
        let r_minus = rotation(self.attitude_at(t - RATE_H_S));
        let r_plus = rotation(self.attitude_at(t + RATE_H_S));
        (r_minus.transpose() * r_plus).scaled_axis() / (2.0 * RATE_H_S)
    }

    /// What the walker is doing at t, at route distance s.
    fn activity(&self, t: f64, s: f64) -> Activity {
        let stairs = matches!(
            self.geometry.kind(s),
            Some(LegKind::StairsUp | LegKind::StairsDown)
        );
        match self.timeline.doing(t) {
            Doing::Standing => Activity::Standing,
            Doing::TurningOnSpot => Activity::TurningOnSpot,
            Doing::Walking if stairs => Activity::Stairs,
            Doing::Walking => Activity::Walking,
        }
    }

    fn kinematics(&self, t: f64) -> Kinematics {
        let [s, ds, dds] = self.timeline.s_at(t);
        let point = self.geometry.at(s);
        let [psi_g, kappa, dkappa] = point.heading;
        let [spot, dspot, ddspot] = self.timeline.spot_at(t);
        let psi = psi_g + spot;
        let dpsi = kappa * ds + dspot;
        let ddpsi = dkappa * ds * ds + kappa * dds + ddspot;
        let g = self.gait.eval(&self.timeline.episodes, t, true);
        let (sn, cs) = psi.sin_cos();
        let fwd = [sn, cs];
        let right = [cs, -sn];
        let [xf, xr, xu] = g.offset;
        let mut position = [point.en[0], point.en[1], point.up[0] + xu[0]];
        let mut accel = [0.0, 0.0, point.up[2] * ds * ds + point.up[1] * dds + xu[2]];
        for (i, (f, r)) in fwd.iter().zip(&right).enumerate() {
            let p = f * xf[0] + r * xr[0];
            let a = f * dds
                + r * kappa * ds * ds
                + f * xf[2]
                + r * xr[2]
                + 2.0 * dpsi * (r * xf[1] - f * xr[1])
                + ddpsi * (r * xf[0] - f * xr[0])
                - dpsi * dpsi * (f * xf[0] + r * xr[0]);
            if let (Some(pp), Some(aa)) = (position.get_mut(i), accel.get_mut(i)) {
                *pp += p;
                *aa = a;
            }
        }
        Kinematics {
            s,
            position_enu: position,
            accel_enu: accel,
            velocity_en: [fwd[0] * ds, fwd[1] * ds],
            heading: psi,
            attitude: self.attitude(t, psi, kappa, ds, g.sway),
        }
    }
}

fn rotation([yaw, pitch, roll]: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(roll, pitch, yaw)
}

/// Mutable sensor state.
#[derive(Debug, Clone)]
struct Sensors {
    gyro: Gyro,
    accel: Accel,
    mag: Magnetometer,
    baro: Barometer,
    thermometer: Thermometer,
    gnss: Receiver,
}

impl Sensors {
    /// Draws every sensor's parameters and gives each its noise stream.
    fn new(settings: &SimSettings, seed: u64) -> Self {
        let mut gyro_params = stream(seed, Stream::GyroParams);
        let mut accel_params = stream(seed, Stream::AccelParams);
        let frame = LocalFrame::new(
            settings.reference_lat_deg,
            settings.reference_lon_deg,
            settings.reference_alt_m,
        );
        Self {
            gyro: Gyro::new(
                &settings.gyro,
                settings.rate_hz,
                &mut gyro_params,
                stream(seed, Stream::GyroNoise),
            ),
            accel: Accel::new(
                &settings.accel,
                &mut accel_params,
                stream(seed, Stream::AccelNoise),
            ),
            mag: Magnetometer::new(&settings.mag, stream(seed, Stream::MagNoise)),
            baro: Barometer::new(&settings.baro, stream(seed, Stream::Baro)),
            thermometer: Thermometer::new(&settings.temperature, stream(seed, Stream::Temperature)),
            gnss: Receiver::new(
                &settings.gnss,
                frame,
                [stream(seed, Stream::Gnss), stream(seed, Stream::Multipath)],
            ),
        }
    }
}

/// The walk simulator: an iterator of IMU samples with their truth.
#[derive(Debug, Clone)]
pub struct Simulator {
    scenario: Scenario,
    seed: u64,
    /// As given.
    settings: SimSettings,
    /// In force: as given, with the scenario's and the seed's draws in place.
    in_force: SimSettings,
    drawn: Option<Drawn>,
    world: World,
    sensors: Sensors,
    steps: Vec<TruthStep>,
    period_ns: u64,
    samples: u64,
    k: u64,
    step_cursor: usize,
    baro_period_ns: u64,
    next_baro_ns: u64,
    gnss_period_ns: u64,
    next_gnss_ns: u64,
}

/// The settings in force for `seed` (checked) and what was drawn for it.
fn in_force(given: &SimSettings, seed: u64) -> Result<(SimSettings, Option<Drawn>), SimError> {
    if !given.variation.enabled {
        return Ok((given.clone(), None));
    }
    let drawn = given.variation.draw(seed);
    let settings = drawn.apply(given);
    settings.validate().map_err(|e| match e {
        SimError::InvalidSetting { name, reason } => SimError::InvalidSetting {
            name,
            reason: format!("{reason} (as [sim.variation] drew it for seed {seed})"),
        },
        other => other,
    })?;
    Ok((settings, Some(drawn)))
}

/// Nanoseconds of one period at `rate_hz` (rounded).
fn period_ns(rate_hz: f64) -> u64 {
    (1e9 / rate_hz).round().max(1.0) as u64
}

impl Simulator {
    /// Lays out the scenario and draws every per-run parameter from `seed`.
    pub fn new(scenario: Scenario, given: &SimSettings, seed: u64) -> Result<Self, SimError> {
        given.validate()?;
        let (settings, drawn) = in_force(&scenario.settings(given), seed)?;
        let world = World::new(scenario, &settings, seed)?;
        let steps = world.true_steps();
        let period = period_ns(settings.rate_hz);
        let samples = ((world.timeline.end_t * 1e9) / period as f64)
            .ceil()
            .max(1.0) as u64;
        let mut sensors = Sensors::new(&settings, seed);
        if let Some(d) = &drawn {
            let unit = &d.unit;
            sensors
                .gyro
                .set_unit(unit.gyro_turn_on_bias_dps, unit.gyro_scale_factor_pct);
        }
        Ok(Self {
            scenario,
            seed,
            settings: given.clone(),
            world,
            sensors,
            steps,
            period_ns: period,
            samples,
            k: 0,
            step_cursor: 0,
            baro_period_ns: period_ns(settings.baro.rate_hz),
            next_baro_ns: 0,
            gnss_period_ns: period_ns(settings.gnss.rate_hz),
            next_gnss_ns: 0,
            in_force: settings,
            drawn,
        })
    }

    /// What a recording of this run says about itself: the run, its
    /// reference and, when drawn, the true unit, walker and receiver.
    pub fn metadata(&self) -> Metadata {
        let s = &self.in_force;
        let mut entries = vec![
            ("source".into(), "pns-sim".into()),
            ("scenario".into(), self.scenario.name().into()),
            ("seed".into(), self.seed.to_string()),
            ("rate_hz".into(), s.rate_hz.to_string()),
            ("declination_deg".into(), s.mag.declination_deg.to_string()),
            ("reference_lat_deg".into(), s.reference_lat_deg.to_string()),
            ("reference_lon_deg".into(), s.reference_lon_deg.to_string()),
            ("reference_alt_m".into(), s.reference_alt_m.to_string()),
            (
                "calibration_turn".into(),
                s.route.calibration_turn.to_string(),
            ),
            ("gnss_velocity".into(), s.gnss.velocity.to_string()),
        ];
        entries.extend(self.drawn.iter().flat_map(Drawn::metadata));
        Metadata {
            declination_deg: Some(s.mag.declination_deg),
            reference_lat_deg: Some(s.reference_lat_deg),
            reference_lon_deg: Some(s.reference_lon_deg),
            reference_alt_m: Some(s.reference_alt_m),
            entries,
        }
    }

    /// IMU sample period, ns (1e9 / rate, rounded).
    pub fn sample_period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Nominal end of the scenario: last sample time + period, ns.
    pub fn duration_ns(&self) -> u64 {
        self.samples.saturating_mul(self.period_ns)
    }

    /// Period of the truth.csv rows, ns (from `truth_rate_hz`).
    pub fn truth_period_ns(&self) -> u64 {
        period_ns(self.in_force.truth_rate_hz)
    }

    /// A [`TruthWriter`] with truth rows at this run's `truth_rate_hz`.
    pub fn truth_writer<W: std::io::Write>(&self, truth: W, steps: W) -> TruthWriter<W> {
        TruthWriter::with_period_ns(truth, steps, self.truth_period_ns())
    }

    /// The whole precomputed step schedule, in time order.
    pub fn true_steps(&self) -> &[TruthStep] {
        &self.steps
    }

    /// The walker's usual step, m: the median length of the steps that
    /// move (those that start and end a walk, or turn a corner, are
    /// shorter). 0 for a run without one.
    pub fn usual_step_m(&self) -> f64 {
        let mut lengths: Vec<f64> = self
            .steps
            .iter()
            .filter(|s| !s.in_place)
            .map(|s| s.length_m)
            .collect();
        lengths.sort_by(f64::total_cmp);
        lengths.get(lengths.len() / 2).copied().unwrap_or(0.0)
    }

    /// Nominal horizontal distance walked, m (= sum of the step lengths).
    pub fn route_length_m(&self) -> f64 {
        self.world.geometry.length_m
    }

    /// The scenario being walked.
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The settings as given to [`Simulator::new`].
    pub fn settings(&self) -> &SimSettings {
        &self.settings
    }

    /// The settings in force: as given, with what the scenario fixes and
    /// what was drawn for the seed in place (the truth of every setting).
    pub fn settings_in_force(&self) -> &SimSettings {
        &self.in_force
    }

    /// The unit, walker and receiver drawn for this seed; `None` when
    /// `variation.enabled` is false (the fixed settings are in force).
    pub fn drawn(&self) -> Option<&Drawn> {
        self.drawn.as_ref()
    }

    /// The sensor parameters drawn for this run (what calibrations should find).
    pub fn sensor_truth(&self) -> SensorTruth {
        let rows = |m: &nalgebra::Matrix3<f64>| {
            [
                [m.m11, m.m12, m.m13],
                [m.m21, m.m22, m.m23],
                [m.m31, m.m32, m.m33],
            ]
        };
        let v = |v: &Vector3<f64>| [v.x, v.y, v.z];
        SensorTruth {
            gyro_turn_on_bias_radps: v(&self.sensors.gyro.turn_on_bias),
            gyro_gain: rows(&self.sensors.gyro.gain),
            accel_bias_mps2: v(&self.sensors.accel.bias),
            hard_iron_ut: v(&self.sensors.mag.hard_iron),
            soft_iron: rows(&self.sensors.mag.soft_iron),
            mag_misalignment_deg: self.in_force.mag.misalignment_deg,
            mounting_pitch_deg: self.in_force.mounting.pitch_deg,
            mounting_roll_deg: self.in_force.mounting.roll_deg,
            mounting_yaw_deg: self.in_force.mounting.yaw_misalignment_deg,
            earth_field_ned_ut: v(&self.world.earth_field_ned),
            gravity_mps2: self.world.gravity,
            earth_rate_ned_radps: v(&self.world.earth_rate_ned),
        }
    }

    /// Field of the environment (without the Earth), ENU µT, at an ENU point.
    pub fn disturbance_enu_ut(&self, east_m: f64, north_m: f64, up_m: f64) -> [f64; 3] {
        self.world.environment.field_enu([east_m, north_m, up_m])
    }

    fn sample_at(&mut self, t_ns: u64) -> SimOutput {
        let t = t_ns as f64 * 1e-9;
        let w = &self.world;
        let kin = w.kinematics(t);
        let rt = rotation(kin.attitude).transpose();
        let true_rate = w.body_rate(t) + rt * w.earth_rate_ned;
        let [ae, an, au] = kin.accel_enu;
        let specific_force = rt * Vector3::new(an, ae, -au - w.gravity);
        let [pe, pn, pu] = kin.position_enu;
        let dip_enu = Vector3::from(w.environment.field_enu(kin.position_enu));
        let field_ned = w.earth_field_ned + Vector3::new(dip_enu.y, dip_enu.x, -dip_enu.z);
        let field_body = rt * field_ned;
        let activity = w.activity(t, kin.s);
        let sky = w.sky(kin.s);

        let sensors = &mut self.sensors;
        let delta_temp = sensors.thermometer.delta(t);
        let (gyro, bias) = sensors.gyro.measure(&true_rate, delta_temp);
        let acc = sensors.accel.measure(&specific_force);
        let mag = sensors.mag.measure(&field_body);
        let temperature_c = sensors.thermometer.measure(t);
        let pressure_pa = self.baro_at(t_ns, t, pu);
        let gnss_available = self.sensors.gnss.track(t, sky);
        let gnss = if t_ns >= self.next_gnss_ns {
            self.next_gnss_ns = self.next_gnss_ns.saturating_add(self.gnss_period_ns);
            self.sensors
                .gnss
                .epoch(gnss_available, sky, kin.position_enu, kin.velocity_en)
        } else {
            None
        };
        let [yaw, pitch, roll] = kin.attitude;
        SimOutput {
            sample: RawSample {
                t_ns,
                acc_mps2: [acc.x, acc.y, acc.z],
                gyro_radps: [gyro.x, gyro.y, gyro.z],
                mag_ut: [mag.x, mag.y, mag.z],
                temperature_c,
                pressure_pa,
                gnss,
            },
            truth: TruthState {
                t_ns,
                east_m: pe,
                north_m: pn,
                up_m: pu,
                heading_deg: wrap_deg(kin.heading.to_degrees()),
                yaw_deg: wrap_deg(yaw.to_degrees()),
                pitch_deg: pitch.to_degrees(),
                roll_deg: roll.to_degrees(),
                activity,
                gnss_available,
                disturbance_ut: dip_enu.norm(),
                gyro_bias_radps: [bias.x, bias.y, bias.z],
            },
            step: self.step_at(t_ns),
        }
    }

    /// A barometer reading at height `up_m` over the reference when one is
    /// due at `t_ns`.
    fn baro_at(&mut self, t_ns: u64, t: f64, up_m: f64) -> Option<f64> {
        if self.in_force.baro.enabled && t_ns >= self.next_baro_ns {
            self.next_baro_ns = self.next_baro_ns.saturating_add(self.baro_period_ns);
            Some(
                self.sensors
                    .baro
                    .measure(t, self.in_force.reference_alt_m + up_m),
            )
        } else {
            None
        }
    }

    /// The heel strike in (t − period, t], if any.
    fn step_at(&mut self, t_ns: u64) -> Option<TruthStep> {
        let mut step = None;
        while let Some(st) = self.steps.get(self.step_cursor) {
            if st.t_ns > t_ns {
                break;
            }
            if t_ns - st.t_ns < self.period_ns {
                step = Some(*st);
            }
            self.step_cursor += 1;
        }
        step
    }
}

impl Iterator for Simulator {
    type Item = SimOutput;

    fn next(&mut self) -> Option<SimOutput> {
        if self.k >= self.samples {
            return None;
        }
        let t_ns = self.k.checked_mul(self.period_ns)?;
        self.k += 1;
        Some(self.sample_at(t_ns))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = usize::try_from(self.samples.saturating_sub(self.k)).unwrap_or(usize::MAX);
        (left, Some(left))
    }
}

impl ExactSizeIterator for Simulator {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_near_lausanne_is_standard() {
        let g = gravity(46.5191, 400.0);
        assert!((g - 9.8067).abs() < 0.001, "{g}");
    }
}
