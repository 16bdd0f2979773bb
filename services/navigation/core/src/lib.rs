//! Navigation for PNS as pure code, the paper's *factual* approach: each
//! step moves the position by a modelled step length along the azimuth of
//! walk; GNSS fixes and the barometer aid it; every solution carries its
//! sigma and the paper's reliability indicators. Time comes in as data; no
//! IPC, clocks or files.
//!
//! - [`step_model`]: the calibrated step model (frequency and variance) and
//!   Weinberg's, their calibration from a known distance;
//! - [`filter`]: the per-step Kalman filter (position, step scale, azimuth
//!   error, GNSS error) and its GNSS update;
//! - [`baro`]: barometric altitude, calibration, floors, stairs;
//! - [`reliability`]: Tables 1 and 2 and the external reliability (Figure 8);
//! - [`Navigator`]: puts them together, validates every input.

pub mod baro;
pub mod filter;
pub mod geodesy;
pub mod reliability;
pub mod step_model;

use baro::{Altimeter, BaroOutcome, BaroSettings};
use filter::{PositionFilter, Update};
use geodesy::Reference;
use reliability::{ExternalReliability, ReliabilityInputs};
use step_model::{FeatureSmoother, StepModelSettings, model_length};

/// A setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// The named setting is outside the stated range.
    #[error("navigation setting {0} is out of range (expected {1})")]
    OutOfRange(&'static str, &'static str),
}

/// GNSS aiding settings (`[navigation.gnss]`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct GnssSettings {
    /// Fuse GNSS fixes (default true).
    pub enabled: bool,
    /// Horizontal 1-sigma of the white (fix-to-fix) part of a fix's error, m (default 0.5);
    /// the rest of its hacc is slowly varying.
    pub white_sigma_m: f64,
    /// Correlation time of the slowly varying part, s (default 300: the
    /// satellites' geometry); it also decorrelates with the distance walked.
    pub correlation_s: f64,
    /// Distance over which the slowly varying part decorrelates, m
    /// (default 30: multipath changes as the receiver moves; at rest it
    /// does not, and a minute of fixes standing still is one fix's worth).
    pub correlation_m: f64,
    /// Gate on the squared Mahalanobis distance of a fix (2 dof; default 16 ≈ 99.97 %).
    pub gate_chi2: f64,
    /// Gate on the step scale's departure from its prior, as far as the
    /// fixes taught it (1 dof; default 16: 4σ, 99.994 %); beyond it the
    /// scale goes back to its prior.
    pub scale_gate_chi2: f64,
    /// Fixes with a larger hacc are not used, m (default 50).
    pub max_hacc_m: f64,
    /// Two consecutive fixes implying a faster walk are an impossible jump, m/s (default 10).
    pub max_speed_mps: f64,
    /// After this many fixes rejected in a row that agree with each other
    /// (no jump between them), the position is taken to be wrong and
    /// re-initialised on them (default 3).
    pub reset_after_rejections: u32,
    /// A fix fused within this interval counts as satellites available (Table 2), s (default 5).
    pub recent_s: f64,
    /// A GNSS course counts as a GPS azimuth (Table 1) above this speed, m/s (default 0.8).
    pub course_min_speed_mps: f64,
    /// Use GNSS heights to calibrate the barometer (default true).
    pub use_height: bool,
}

impl Default for GnssSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            white_sigma_m: 0.5,
            correlation_s: 300.0,
            correlation_m: 30.0,
            gate_chi2: 16.0,
            scale_gate_chi2: 16.0,
            max_hacc_m: 50.0,
            max_speed_mps: 10.0,
            reset_after_rejections: 3,
            recent_s: 5.0,
            course_min_speed_mps: 0.8,
            use_height: true,
        }
    }
}

impl GnssSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        for (v, name) in [
            (self.white_sigma_m, "gnss.white_sigma_m"),
            (self.correlation_s, "gnss.correlation_s"),
            (self.correlation_m, "gnss.correlation_m"),
            (self.gate_chi2, "gnss.gate_chi2"),
            (self.scale_gate_chi2, "gnss.scale_gate_chi2"),
            (self.max_hacc_m, "gnss.max_hacc_m"),
            (self.max_speed_mps, "gnss.max_speed_mps"),
            (self.recent_s, "gnss.recent_s"),
            (self.course_min_speed_mps, "gnss.course_min_speed_mps"),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(OutOfRange(name, "> 0"));
            }
        }
        if self.reset_after_rejections < 2 {
            return Err(OutOfRange("gnss.reset_after_rejections", ">= 2"));
        }
        Ok(())
    }
}

/// Navigation settings, in human units (`[navigation]`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct NavSettings {
    /// Correlation time of the azimuth error of walk, s (default 60): a
    /// compass deviation or an undetected disturbance lasts many steps.
    pub azimuth_correlation_s: f64,
    /// A gyro bias update younger than this is recent (Table 1), s (default
    /// 120, the paper's gyro bridging limit).
    pub recent_bias_update_s: f64,
    /// An upstream input gap lowers the reliability for this long, s of sensor time (default 5).
    pub input_gap_hold_s: f64,
    /// Step length model (the user profile calibrates it).
    pub step_model: StepModelSettings,
    /// GNSS aiding.
    pub gnss: GnssSettings,
    /// Barometric altitude.
    pub baro: BaroSettings,
}

impl Default for NavSettings {
    fn default() -> Self {
        Self {
            azimuth_correlation_s: 60.0,
            recent_bias_update_s: 120.0,
            input_gap_hold_s: 5.0,
            step_model: StepModelSettings::default(),
            gnss: GnssSettings::default(),
            baro: BaroSettings::default(),
        }
    }
}

impl NavSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        if !(self.azimuth_correlation_s > 0.0 && self.azimuth_correlation_s.is_finite()) {
            return Err(OutOfRange("azimuth_correlation_s", "> 0 s"));
        }
        if !(self.recent_bias_update_s > 0.0) {
            return Err(OutOfRange("recent_bias_update_s", "> 0 s"));
        }
        if !(self.input_gap_hold_s >= 0.0 && self.input_gap_hold_s < 3600.0) {
            return Err(OutOfRange("input_gap_hold_s", "0..3600 s"));
        }
        self.step_model.validate()?;
        self.gnss.validate()?;
        self.baro.validate()
    }
}

/// Azimuth source of a step (mirrors the heading's modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AzimuthMode {
    /// No azimuth yet.
    #[default]
    Initialising,
    /// Compass.
    Compass,
    /// Gyroscope bridge.
    GyroBridge,
    /// GNSS course.
    Gnss,
}

/// One step from heading fusion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInput {
    /// Time of the step, ns.
    pub t_ns: u64,
    /// Time since the previous step, s (0 for the first of a bout).
    pub duration_s: f64,
    /// Variance of the vertical specific force over the step, (m/s²)².
    pub acc_variance_m2ps4: f64,
    /// Peak-to-peak vertical specific force over the step, m/s².
    pub acc_peak_to_peak_mps2: f64,
    /// Azimuth of walk, rad, true north.
    pub azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub sigma_azimuth_rad: f64,
    /// Seconds since the last gyro bias update.
    pub since_bias_update_s: f64,
    /// Largest azimuth error the disturbance detection would miss, rad.
    pub undetectable_azimuth_rad: f64,
    /// Azimuth source.
    pub mode: AzimuthMode,
    /// The compass was disturbed.
    pub disturbed: bool,
    /// A step on the spot (turning in place): no displacement.
    pub on_spot: bool,
    /// A step in a turn as on the spot would be: undone if the turn is
    /// found to be on the spot.
    pub pivot: bool,
}

/// A GNSS fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssInput {
    /// Time of the fix, ns.
    pub t_ns: u64,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Height, m.
    pub alt_m: f64,
    /// Horizontal accuracy (1-sigma), m.
    pub hacc_m: f64,
    /// Vertical accuracy (1-sigma), m; NaN when unknown.
    pub vacc_m: f64,
    /// Ground speed, m/s; NaN when unknown.
    pub speed_mps: f64,
    /// Course over ground, degrees; NaN when unknown.
    pub course_deg: f64,
    /// The receiver has a horizontal fix.
    pub has_fix: bool,
    /// The fix has a height (3-D).
    pub has_height: bool,
    /// Acquisition flagged the fix as invalid.
    pub flagged_invalid: bool,
}

/// How far the upstream processes can be trusted (from the supervisor's health).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Trust {
    /// Heading fusion and its inputs are trustworthy.
    pub heading: bool,
    /// The barometer input is trustworthy.
    pub baro: bool,
}

impl Default for Trust {
    fn default() -> Self {
        Self {
            heading: true,
            baro: true,
        }
    }
}

/// Flags of a solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NavFlags {
    /// Latitude/longitude are valid.
    pub latlon_valid: bool,
    /// A GNSS fix was fused since the previous solution.
    pub gnss_updated: bool,
    /// A GNSS fix was rejected since the previous solution.
    pub gnss_rejected: bool,
    /// A pressure was rejected since the previous solution.
    pub baro_rejected: bool,
    /// The height comes from the barometer.
    pub baro_altitude: bool,
    /// The azimuth was disturbed at this step.
    pub disturbed: bool,
    /// The step was on stairs (horizontal length of a tread).
    pub stairs: bool,
    /// The floor changed at this step.
    pub floor_changed: bool,
    /// The step was on the spot (no displacement).
    pub on_spot: bool,
    /// The step's inputs were not usable; fallbacks were used.
    pub step_invalid: bool,
    /// The dead-reckoning inputs are not trustworthy (health).
    pub untrusted: bool,
    /// Fixes disagreed so long that the position was re-initialised on them.
    pub gnss_reset: bool,
    /// The step scale the fixes taught was beyond the gate of its prior
    /// (`scale_gate_chi2`), and went back to it.
    pub scale_reset: bool,
}

/// Counters of rejected inputs, since the start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NavCounters {
    /// GNSS fixes fused.
    pub gnss_accepted: u32,
    /// GNSS fixes rejected (invalid, impossible jump, outlier).
    pub gnss_rejected: u32,
    /// Pressures rejected (invalid, spike).
    pub baro_rejected: u32,
    /// Steps with unusable inputs.
    pub steps_invalid: u32,
}

/// The navigation solution after a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavState {
    /// Time, ns.
    pub t_ns: u64,
    /// Steps so far.
    pub steps: u64,
    /// East, m.
    pub east_m: f64,
    /// North, m.
    pub north_m: f64,
    /// Up, m.
    pub up_m: f64,
    /// Latitude, degrees (with a reference).
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Height, m.
    pub alt_m: f64,
    /// 1-sigma east, m.
    pub sigma_east_m: f64,
    /// 1-sigma north, m.
    pub sigma_north_m: f64,
    /// Covariance east-north, m².
    pub cov_east_north_m2: f64,
    /// 1-sigma up, m (NaN without an altitude source).
    pub sigma_up_m: f64,
    /// Distance walked, m.
    pub distance_m: f64,
    /// Azimuth of the last step (after the GNSS-estimated correction), rad.
    pub azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub sigma_azimuth_rad: f64,
    /// Length of the last step, m.
    pub step_length_m: f64,
    /// Step scale estimated by GNSS (1 = the model).
    pub step_scale: f64,
    /// Its 1-sigma.
    pub step_scale_sigma: f64,
    /// Redundancy number (Table 1), %.
    pub redundancy_pct: f64,
    /// Planimetric reliability (Table 2), %.
    pub reliability_plan_pct: f64,
    /// Altimetric reliability (Table 2), %.
    pub reliability_alt_pct: f64,
    /// External reliability, horizontal, m.
    pub external_reliability_m: f64,
    /// External reliability, east component, m.
    pub external_reliability_east_m: f64,
    /// External reliability, north component, m.
    pub external_reliability_north_m: f64,
    /// Seconds since the last fused GNSS fix (NaN: none yet).
    pub since_gnss_s: f64,
    /// Seconds since the barometer's last calibration (NaN: none).
    pub since_baro_calibration_s: f64,
    /// Floor, 0 at the start.
    pub floor: i32,
    /// Azimuth source of the last step.
    pub mode: AzimuthMode,
    /// Flags.
    pub flags: NavFlags,
    /// Counters.
    pub counters: NavCounters,
}

/// The last valid fix received, for the impossible-jump test.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SeenFix {
    t_ns: u64,
    east_m: f64,
    north_m: f64,
    hacc_m: f64,
}

/// The last step, to place a fix that falls between steps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LastStep {
    t_ns: u64,
    duration_s: f64,
    length_m: f64,
    azimuth_rad: f64,
}

/// A navigator's solution at its last step: what a restarted navigation
/// process carries on from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct NavResume {
    /// Sensor time of that step, ns.
    pub t_ns: u64,
    /// East of the start point, m.
    pub east_m: f64,
    /// North, m.
    pub north_m: f64,
    /// Up, m.
    pub up_m: f64,
    /// 1-sigma east, m.
    pub sigma_east_m: f64,
    /// 1-sigma north, m.
    pub sigma_north_m: f64,
    /// Distance walked, m.
    pub distance_m: f64,
    /// Steps counted.
    pub steps: u64,
    /// Step-length scale learned from GNSS, with its 1-sigma.
    pub step_scale: (f64, f64),
}

/// Dead reckoning by steps with GNSS and barometer aiding.
#[derive(Debug, Clone)]
pub struct Navigator {
    settings: NavSettings,
    reference: Option<Reference>,
    reference_alt_known: bool,
    filter: PositionFilter,
    altimeter: Altimeter,
    features: FeatureSmoother,
    external: ExternalReliability,
    last_event_ns: Option<u64>,
    last_step: Option<LastStep>,
    last_azimuth: Option<(f64, f64)>,
    seen_fix: Option<SeenFix>,
    last_fused_ns: Option<u64>,
    last_height_ns: Option<u64>,
    last_height_fused_ns: Option<u64>,
    last_course_ns: Option<u64>,
    rejected_in_row: u32,
    model_distance_m: f64,
    /// The pivot steps walked just before, undone if the turn is found to
    /// be on the spot.
    pivots: Pivots,
    /// Up to calibrate the barometer to at its first pressure (a resume).
    resume_up: Option<(f64, f64)>,
    pending: NavFlags,
    state: NavState,
}

const MAX_SIGMA_AZIMUTH_RAD: f64 = std::f64::consts::PI;

/// Pivot steps in a row that can still be undone: a turn on the spot is
/// known as such a few steps into it (`turn_on_spot_deg`).
const MAX_PIVOTS: usize = 8;

/// Pivots further apart than this are not one turn's (the heading ends a
/// turn after a second without one), s.
const PIVOT_GAP_S: f64 = 2.0;

/// The displacements (east, north, m) still in the position, and the
/// modelled lengths, of the pivot steps walked in a row just before.
#[derive(Debug, Clone, Copy, Default)]
struct Pivots {
    steps: [(f64, f64, f64); MAX_PIVOTS],
    len: usize,
    last_ns: u64,
    /// More than `MAX_PIVOTS` in a row: no turn on the spot, none undone.
    overflow: bool,
}

impl Pivots {
    /// Forgets pivots that a gap of more than `PIVOT_GAP_S` before
    /// `t_ns` separates from this step's turn.
    fn expire(&mut self, t_ns: u64) {
        if self.len > 0 && t_ns.saturating_sub(self.last_ns) as f64 * 1e-9 > PIVOT_GAP_S {
            *self = Self::default();
        }
    }

    /// A fix corrected the position: of each pivot's displacement, the
    /// share `kept` (east, north) is still in it.
    fn corrected(&mut self, kept: (f64, f64)) {
        for s in &mut self.steps {
            s.0 *= kept.0;
            s.1 *= kept.1;
        }
    }

    fn push(&mut self, t_ns: u64, step: (f64, f64, f64)) {
        self.last_ns = t_ns;
        match self.steps.get_mut(self.len) {
            Some(slot) if !self.overflow => {
                *slot = step;
                self.len += 1;
            }
            _ => self.overflow = true,
        }
    }

    /// The steps to undo; forgets them.
    fn take(&mut self) -> impl Iterator<Item = (f64, f64, f64)> {
        let (steps, len) = (self.steps, if self.overflow { 0 } else { self.len });
        *self = Self::default();
        steps.into_iter().take(len)
    }
}

/// Azimuth sigma assumed for a step whose own is not usable, rad (20°).
const FALLBACK_SIGMA_AZIMUTH_RAD: f64 = 0.349_065_850_398_865_9;

impl Navigator {
    /// A navigator starting at the origin; `reference` gives lat/lon.
    pub fn new(settings: NavSettings, reference: Option<Reference>) -> Result<Self, SettingsError> {
        settings.validate()?;
        let mut nav = Self {
            settings,
            reference,
            reference_alt_known: reference.is_some_and(|r| r.alt_m.is_finite()),
            filter: PositionFilter::new(settings.step_model.scale_sigma()),
            altimeter: Altimeter::new(settings.baro),
            features: FeatureSmoother::default(),
            external: ExternalReliability::default(),
            last_event_ns: None,
            last_step: None,
            last_azimuth: None,
            seen_fix: None,
            last_fused_ns: None,
            last_height_ns: None,
            last_height_fused_ns: None,
            last_course_ns: None,
            rejected_in_row: 0,
            model_distance_m: 0.0,
            pivots: Pivots::default(),
            resume_up: None,
            pending: NavFlags::default(),
            state: NavState {
                step_scale: 1.0,
                step_scale_sigma: settings.step_model.scale_sigma(),
                sigma_up_m: f64::NAN,
                since_gnss_s: f64::NAN,
                since_baro_calibration_s: f64::NAN,
                ..NavState::default()
            },
        };
        nav.update_geodetic();
        Ok(nav)
    }

    /// The settings in use.
    pub fn settings(&self) -> &NavSettings {
        &self.settings
    }

    /// Carries on from a predecessor's last solution (after a restart):
    /// position with its sigma, distance, steps and the learnt step scale;
    /// the barometer is calibrated to its height at the first pressure.
    pub fn resume(&mut self, r: &NavResume) {
        let finite = [r.east_m, r.north_m, r.sigma_east_m, r.sigma_north_m]
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            return;
        }
        let (scale, scale_sigma) = r.step_scale;
        let scale = if scale.is_finite() && scale > 0.0 {
            scale
        } else {
            1.0
        };
        self.filter.resume(
            (r.east_m, r.north_m),
            (r.sigma_east_m.powi(2), r.sigma_north_m.powi(2)),
            (scale, scale_sigma),
        );
        self.model_distance_m = r.distance_m / scale;
        self.last_event_ns = Some(r.t_ns);
        let st = &mut self.state;
        st.t_ns = r.t_ns;
        st.east_m = r.east_m;
        st.north_m = r.north_m;
        st.up_m = r.up_m;
        st.distance_m = r.distance_m;
        st.steps = r.steps;
        self.resume_up = r.up_m.is_finite().then_some((r.up_m, 1.0));
        self.update_sigmas();
        self.update_geodetic();
    }

    /// Sets the reference point that gives latitude and longitude; its
    /// `alt_m` is NaN when the start's height is unknown.
    pub fn set_reference(&mut self, reference: Option<Reference>) {
        self.reference = reference.map(|r| Reference {
            alt_m: if r.alt_m.is_finite() { r.alt_m } else { 0.0 },
            ..r
        });
        self.reference_alt_known = reference.is_some_and(|r| r.alt_m.is_finite());
        self.update_geodetic();
    }

    /// The reference point in use.
    pub fn reference(&self) -> Option<Reference> {
        self.reference
    }

    /// The current solution.
    pub fn state(&self) -> &NavState {
        &self.state
    }

    /// The step model currently estimated: the settings' model times the
    /// GNSS-estimated scale, and its 1-sigma (fraction).
    pub fn estimated_step_model(&self) -> (StepModelSettings, f64) {
        let (scale, sigma) = self.filter.scale();
        let mut m = self.settings.step_model;
        m.frequency_m_per_hz *= scale;
        m.variance_m_per_m2ps4 *= scale;
        m.offset_m *= scale;
        m.weinberg_k *= scale;
        m.constant_length_m *= scale;
        (m, sigma)
    }

    fn update_geodetic(&mut self) {
        if let Some(r) = self.reference {
            let (lat, lon) = r.to_lat_lon(self.state.east_m, self.state.north_m);
            self.state.lat_deg = lat;
            self.state.lon_deg = lon;
            self.state.alt_m = r.alt_m + self.state.up_m;
            self.state.flags.latlon_valid = true;
        }
    }

    /// Lets the Gauss-Markov errors evolve up to `t_ns`.
    fn elapse(&mut self, t_ns: u64) {
        if let Some(last) = self.last_event_ns {
            if t_ns <= last {
                return;
            }
            let dt = (t_ns - last) as f64 * 1e-9;
            self.filter.elapse(
                dt,
                self.settings.azimuth_correlation_s,
                self.settings.gnss.correlation_s,
            );
        }
        self.last_event_ns = Some(t_ns);
    }

    fn recent(&self, t_ns: u64, since: Option<u64>, window_s: f64) -> bool {
        since.is_some_and(|s| t_ns.saturating_sub(s) as f64 * 1e-9 <= window_s)
    }

    /// A pressure sample.
    pub fn on_baro(&mut self, t_ns: u64, pressure_pa: f64, flagged_invalid: bool) {
        if !self.settings.baro.enabled {
            return;
        }
        if self
            .altimeter
            .on_pressure(t_ns, pressure_pa, flagged_invalid)
            == BaroOutcome::Rejected
        {
            self.state.counters.baro_rejected = self.state.counters.baro_rejected.saturating_add(1);
            self.pending.baro_rejected = true;
        } else if let Some((up, sigma)) = self.resume_up.take() {
            self.altimeter.calibrate(t_ns, up, sigma);
        }
    }

    /// A known height at `t_ns` (m above the reference, 1-sigma `sigma_m`):
    /// calibrates the barometer at a known point.
    pub fn calibrate_altitude(&mut self, t_ns: u64, alt_m: f64, sigma_m: f64) {
        let base = self.reference.map_or(0.0, |r| r.alt_m);
        self.altimeter.calibrate(t_ns, alt_m - base, sigma_m);
    }

    fn reject_fix(&mut self) {
        self.state.counters.gnss_rejected = self.state.counters.gnss_rejected.saturating_add(1);
        self.pending.gnss_rejected = true;
    }

    /// A GNSS fix: validated, gated and fused.
    pub fn on_gnss(&mut self, fix: &GnssInput) {
        let g = self.settings.gnss;
        if !g.enabled || !fix.has_fix {
            return;
        }
        let valid = !fix.flagged_invalid
            && fix.lat_deg.is_finite()
            && fix.lon_deg.is_finite()
            && fix.lat_deg.abs() <= 90.0
            && fix.lon_deg.abs() <= 180.0
            && fix.hacc_m.is_finite()
            && fix.hacc_m > 0.0
            && fix.hacc_m <= g.max_hacc_m;
        if !valid {
            self.reject_fix();
            return;
        }
        self.elapse(fix.t_ns);
        let reference = match self.reference {
            Some(r) => r,
            None => {
                // No start position known: the first fix places the start.
                let here = Reference {
                    lat_deg: fix.lat_deg,
                    lon_deg: fix.lon_deg,
                    alt_m: 0.0,
                };
                let (e, n) = self.filter.position();
                let (lat, lon) = here.to_lat_lon(-e, -n);
                let height_known = fix.has_height && fix.alt_m.is_finite();
                let r = Reference {
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: if height_known {
                        fix.alt_m - self.state.up_m
                    } else {
                        0.0
                    },
                };
                self.reference = Some(r);
                self.reference_alt_known = height_known;
                self.filter.shift(0.0, 0.0, fix.hacc_m * fix.hacc_m / 2.0);
                self.seen_fix = Some(SeenFix {
                    t_ns: fix.t_ns,
                    east_m: e,
                    north_m: n,
                    hacc_m: fix.hacc_m,
                });
                self.last_fused_ns = Some(fix.t_ns);
                self.state.counters.gnss_accepted += 1;
                self.pending.gnss_updated = true;
                self.pivots = Pivots::default();
                self.update_geodetic();
                return;
            }
        };
        let (e, n) = reference.to_east_north(fix.lat_deg, fix.lon_deg);
        if !(e.is_finite() && n.is_finite()) {
            self.reject_fix();
            return;
        }
        // Two fixes further apart than a walker can go are a jump.
        let jump = self.seen_fix.is_some_and(|s| {
            let dt = fix.t_ns.saturating_sub(s.t_ns) as f64 * 1e-9;
            let d = (e - s.east_m).hypot(n - s.north_m);
            d > g.max_speed_mps * dt + 3.0 * (s.hacc_m + fix.hacc_m)
        });
        self.seen_fix = Some(SeenFix {
            t_ns: fix.t_ns,
            east_m: e,
            north_m: n,
            hacc_m: fix.hacc_m,
        });
        if jump {
            // A jump breaks the chain of fixes that agree with each other.
            self.rejected_in_row = 0;
            self.reject_fix();
            return;
        }
        // Where the walker is now: part of a step beyond the last one.
        let (offset_e, offset_n) = match self.last_step {
            Some(s) if s.duration_s > 0.0 && fix.t_ns > s.t_ns => {
                let frac = ((fix.t_ns - s.t_ns) as f64 * 1e-9 / s.duration_s).min(1.0);
                let d = frac * s.length_m;
                (d * s.azimuth_rad.sin(), d * s.azimuth_rad.cos())
            }
            _ => (0.0, 0.0),
        };
        let offset = offset_e.hypot(offset_n);
        let white = (g.white_sigma_m * g.white_sigma_m / 2.0 + (0.3 * offset).powi(2)).sqrt();
        let correlated =
            ((fix.hacc_m * fix.hacc_m - g.white_sigma_m * g.white_sigma_m).max(0.01) / 2.0).sqrt();
        let z = (e - offset_e, n - offset_n);
        let backup = self.filter.clone();
        let mut outcome = self.filter.gnss(z, correlated, white, g.gate_chi2);
        if matches!(outcome, Update::Rejected(_))
            && self.rejected_in_row + 1 >= g.reset_after_rejections
        {
            let (pe, pn) = self.filter.position();
            let miss = (z.0 - pe).powi(2) + (z.1 - pn).powi(2);
            if miss <= (3.0 * fix.hacc_m).powi(2) {
                // The fixes agree with each other, not with the filter, by
                // no more than their own accuracy allows: what the filter
                // was too sure of is the receiver's slowly varying error
                // (indoors it wanders by metres over a minute), not the
                // position. Snapping the position onto them would carry
                // the receiver's error into the track and its sigma.
                self.filter.inflate_gnss_error(miss);
                outcome = self.filter.gnss(z, correlated, white, g.gate_chi2);
            } else {
                // Further off than any of them claims to be: the position
                // is what is wrong.
                self.filter.inflate_position(miss + fix.hacc_m * fix.hacc_m);
                outcome = self.filter.gnss(z, correlated, white, f64::INFINITY);
                self.pending.gnss_reset = true;
            }
        }
        if !self.filter.is_healthy() {
            self.filter = backup;
            outcome = Update::Rejected(f64::NAN);
        }
        match outcome {
            Update::Accepted(_) => {
                self.rejected_in_row = 0;
                self.last_fused_ns = Some(fix.t_ns);
                self.check_scale(g.scale_gate_chi2);
                // Of the pivots walked before this fix, it corrected its share.
                self.pivots.corrected(self.filter.kept_by_last_fix());
                self.state.counters.gnss_accepted =
                    self.state.counters.gnss_accepted.saturating_add(1);
                self.pending.gnss_updated = true;
                self.external.reset();
                if fix.speed_mps.is_finite()
                    && fix.speed_mps >= g.course_min_speed_mps
                    && fix.course_deg.is_finite()
                {
                    self.last_course_ns = Some(fix.t_ns);
                }
                self.gnss_height(fix, &reference);
            }
            Update::Rejected(_) => {
                self.rejected_in_row = self.rejected_in_row.saturating_add(1);
                self.reject_fix();
            }
        }
        let (pe, pn) = self.filter.position();
        self.state.east_m = pe;
        self.state.north_m = pn;
        self.update_sigmas();
        self.update_geodetic();
    }

    /// The paper's two travelled distances, dead reckoning and GNSS, must
    /// agree within what the step model's prior allows. Were the model
    /// right, the scale's departure from its prior would be χ²(1) on the
    /// variance the fixes took off it; beyond `gate_chi2` (4σ by default)
    /// the fixes are what is wrong (an indoor receiver lags and moves less
    /// than the walker, steadily, fix after fix), and what they taught of
    /// the scale is dropped.
    fn check_scale(&mut self, gate_chi2: f64) {
        let prior = (1.0, self.settings.step_model.scale_sigma());
        if self
            .filter
            .scale_departure(prior)
            .is_some_and(|d| d > gate_chi2)
        {
            self.filter.reset_scale(prior);
            self.pending.scale_reset = true;
        }
    }

    /// A turn is known to be on the spot only `turn_on_spot_deg` into it;
    /// the pivot steps walked in a row just before its first step on the
    /// spot (none more than `PIVOT_GAP_S` apart) were on the spot too, and
    /// are undone then, less what fixes corrected since. The filter keeps
    /// the variance they added, and what they taught the scale; they stay
    /// counted.
    fn follow_pivots(&mut self, step: &StepInput, length_m: f64, azimuth_rad: f64, model_m: f64) {
        self.pivots.expire(step.t_ns);
        if step.on_spot {
            for (de, dn, model) in self.pivots.take() {
                self.filter.shift(-de, -dn, 0.0);
                self.model_distance_m -= model;
            }
        } else if step.pivot && length_m > 0.0 {
            let (s, c) = azimuth_rad.sin_cos();
            self.pivots
                .push(step.t_ns, (length_m * s, length_m * c, model_m));
        } else {
            self.pivots = Pivots::default();
        }
    }

    fn gnss_height(&mut self, fix: &GnssInput, reference: &Reference) {
        let g = self.settings.gnss;
        if !(g.use_height
            && self.reference_alt_known
            && fix.has_height
            && fix.alt_m.is_finite()
            && fix.vacc_m.is_finite()
            && fix.vacc_m > 0.0)
        {
            return;
        }
        // Heights a few seconds apart share most of their error: each one
        // counts for the fraction of a correlation time it covers.
        let dt = self.last_height_ns.map_or(g.correlation_s, |t| {
            fix.t_ns.saturating_sub(t) as f64 * 1e-9
        });
        self.last_height_ns = Some(fix.t_ns);
        let inflation = (g.correlation_s / dt.max(1e-3)).max(1.0).sqrt();
        if self.altimeter.gnss_up(
            fix.t_ns,
            fix.alt_m - reference.alt_m,
            fix.vacc_m * inflation,
            g.gate_chi2,
        ) {
            self.last_height_fused_ns = Some(fix.t_ns);
        }
    }

    fn update_sigmas(&mut self) {
        let (ve, vn, cen) = self.filter.position_covariance();
        self.state.sigma_east_m = ve.max(0.0).sqrt();
        self.state.sigma_north_m = vn.max(0.0).sqrt();
        self.state.cov_east_north_m2 = cen;
        let (scale, sigma) = self.filter.scale();
        self.state.step_scale = scale;
        self.state.step_scale_sigma = sigma;
    }

    /// Advances by one step; `trust` says whether the upstream processes
    /// are healthy (the supervisor's view).
    pub fn on_step(&mut self, step: &StepInput, trust: Trust) -> NavState {
        self.elapse(step.t_ns);
        let settings = self.settings;
        let mut flags = NavFlags {
            latlon_valid: false,
            ..self.pending
        };
        self.pending = NavFlags::default();

        let (features, features_ok) = self.features.features(
            &settings.step_model,
            step.duration_s,
            step.acc_variance_m2ps4,
            step.acc_peak_to_peak_mps2,
        );
        let stairs = !step.on_spot && self.altimeter.on_stairs();
        let model = if step.on_spot {
            0.0
        } else if stairs {
            settings.step_model.stair_length_m / self.filter.scale().0.max(0.5)
        } else {
            model_length(&settings.step_model, &features)
        };
        let azimuth_ok = step.azimuth_rad.is_finite();
        let (azimuth, sigma) = if azimuth_ok {
            let sigma = if step.sigma_azimuth_rad.is_finite() && step.sigma_azimuth_rad >= 0.0 {
                step.sigma_azimuth_rad.min(MAX_SIGMA_AZIMUTH_RAD)
            } else {
                FALLBACK_SIGMA_AZIMUTH_RAD
            };
            (step.azimuth_rad, sigma)
        } else {
            let (a, s) = self.last_azimuth.unwrap_or((0.0, MAX_SIGMA_AZIMUTH_RAD));
            (a, s.max(FALLBACK_SIGMA_AZIMUTH_RAD))
        };
        let sigma_ok = step.sigma_azimuth_rad.is_finite() && step.sigma_azimuth_rad >= 0.0;
        if azimuth_ok {
            self.last_azimuth = Some((azimuth, sigma));
        }
        flags.step_invalid = !(features_ok && azimuth_ok && sigma_ok);
        if flags.step_invalid {
            self.state.counters.steps_invalid = self.state.counters.steps_invalid.saturating_add(1);
        }

        let (length, used_azimuth) = if model > 0.0 {
            let backup = self.filter.clone();
            let out = self.filter.step(
                model,
                azimuth,
                sigma,
                settings.step_model.random_sigma_pct / 100.0,
            );
            self.filter.walked(out.0.abs(), settings.gnss.correlation_m);
            if self.filter.is_healthy() {
                out
            } else {
                self.filter = backup;
                (0.0, azimuth)
            }
        } else {
            (0.0, azimuth + self.filter.azimuth_correction().0)
        };
        if length > 0.0 {
            self.model_distance_m += model;
            self.external
                .add_step(length, used_azimuth, step.undetectable_azimuth_rad);
            self.last_step = Some(LastStep {
                t_ns: step.t_ns,
                duration_s: if step.duration_s.is_finite() && step.duration_s > 0.0 {
                    step.duration_s
                } else {
                    1.0 / features.frequency_hz
                },
                length_m: length,
                azimuth_rad: used_azimuth,
            });
        } else {
            self.last_step = None;
        }
        self.follow_pivots(step, length, used_azimuth, model);

        // Table 1 from what the heading says about this step.
        let t = step.t_ns;
        let disturbed = step.disturbed
            || matches!(
                step.mode,
                AzimuthMode::GyroBridge | AzimuthMode::Initialising
            );
        let recent_bias = step.since_bias_update_s.is_finite()
            && step.since_bias_update_s >= 0.0
            && step.since_bias_update_s <= settings.recent_bias_update_s
            && step.mode != AzimuthMode::Initialising;
        let gnss_azimuth = step.mode == AzimuthMode::Gnss
            || self.recent(t, self.last_course_ns, settings.gnss.recent_s);
        let redundancy = if trust.heading {
            reliability::redundancy_pct(disturbed, recent_bias, gnss_azimuth)
        } else {
            reliability::redundancy_pct(true, false, gnss_azimuth)
        };
        let (scale, scale_sigma) = self.filter.scale();
        let inputs = ReliabilityInputs {
            satellites: self.recent(t, self.last_fused_ns, settings.gnss.recent_s),
            satellite_height: self.recent(t, self.last_height_fused_ns, settings.gnss.recent_s),
            step_model_calibrated: settings.step_model.calibrated
                || scale_sigma <= settings.step_model.calibrated_scale_sigma_pct / 100.0,
            azimuth_redundancy_pct: redundancy,
            barometer_calibrated: self.altimeter.calibration_valid(t),
            dead_reckoning_trusted: trust.heading,
            barometer_trusted: trust.baro,
        };

        let st = &mut self.state;
        st.t_ns = t;
        st.steps += 1;
        let (e, n) = self.filter.position();
        st.east_m = e;
        st.north_m = n;
        // The best estimate of the distance walked applies today's scale to
        // every step: the person's scale did not change, our knowledge did.
        st.distance_m = scale * self.model_distance_m;
        st.azimuth_rad = used_azimuth.rem_euclid(std::f64::consts::TAU);
        st.sigma_azimuth_rad = sigma;
        st.step_length_m = length;
        st.step_scale = scale;
        st.step_scale_sigma = scale_sigma;
        st.redundancy_pct = redundancy;
        st.reliability_plan_pct = reliability::planimetric_pct(&inputs);
        st.reliability_alt_pct = reliability::altimetric_pct(&inputs);
        st.external_reliability_m = self.external.horizontal_m();
        st.external_reliability_east_m = self.external.east_m();
        st.external_reliability_north_m = self.external.north_m();
        st.since_gnss_s = self
            .last_fused_ns
            .map_or(f64::NAN, |f| t.saturating_sub(f) as f64 * 1e-9);
        st.since_baro_calibration_s = self.altimeter.since_calibration_s(t).unwrap_or(f64::NAN);
        st.mode = step.mode;
        match self.altimeter.up() {
            Some((up, sigma_up)) => {
                st.up_m = up;
                st.sigma_up_m = sigma_up;
                flags.baro_altitude = true;
            }
            None => st.sigma_up_m = f64::NAN,
        }
        let (floor, changed) = self.altimeter.floor();
        st.floor = floor;
        flags.floor_changed = changed;
        flags.stairs = stairs;
        flags.disturbed = step.disturbed;
        flags.on_spot = step.on_spot;
        flags.untrusted = !trust.heading || !trust.baro;
        st.flags = flags;
        self.update_sigmas();
        self.update_geodetic();
        self.state
    }
}

#[cfg(test)]
mod tests;
