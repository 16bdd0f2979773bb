//! Navigation for PNS as pure code, the paper's *factual* approach: each
//! step moves the position by a step length along the azimuth of walk,
//! and the position's sigma grows with the azimuth and step-length sigmas.
//! Time comes in as data; no IPC, clocks or files.

pub mod geodesy;

use geodesy::Reference;

/// A setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// The named setting is outside the stated range.
    #[error("navigation setting {0} is out of range (expected {1})")]
    OutOfRange(&'static str, &'static str),
}

/// Navigation settings, in human units.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct NavSettings {
    /// Step length when no model applies, m.
    pub step_length_m: f64,
    /// 1-sigma of one step length, m.
    pub step_length_sigma_m: f64,
}

impl Default for NavSettings {
    fn default() -> Self {
        Self {
            step_length_m: 0.75,
            step_length_sigma_m: 0.05,
        }
    }
}

impl NavSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !(self.step_length_m > 0.1 && self.step_length_m < 2.5) {
            return Err(SettingsError::OutOfRange("step_length_m", "0.1..2.5 m"));
        }
        if !(self.step_length_sigma_m >= 0.0 && self.step_length_sigma_m < 1.0) {
            return Err(SettingsError::OutOfRange("step_length_sigma_m", "0..1 m"));
        }
        Ok(())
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
    /// Azimuth of walk, rad, true north.
    pub azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub sigma_azimuth_rad: f64,
    /// Redundancy number of the azimuth, %.
    pub redundancy_pct: f64,
    /// Azimuth source.
    pub mode: AzimuthMode,
    /// The compass was disturbed.
    pub disturbed: bool,
    /// A step on the spot (turning in place): no displacement.
    pub on_spot: bool,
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
    /// 1-sigma up, m.
    pub sigma_up_m: f64,
    /// Distance walked, m.
    pub distance_m: f64,
    /// Azimuth of the last step, rad.
    pub azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub sigma_azimuth_rad: f64,
    /// Length of the last step, m.
    pub step_length_m: f64,
    /// Redundancy number, %.
    pub redundancy_pct: f64,
    /// Planimetric reliability, %.
    pub reliability_plan_pct: f64,
    /// Altimetric reliability, %.
    pub reliability_alt_pct: f64,
    /// External reliability, m.
    pub external_reliability_m: f64,
    /// Azimuth source of the last step.
    pub mode: AzimuthMode,
    /// The last step was disturbed.
    pub disturbed: bool,
    /// Latitude/longitude are valid.
    pub latlon_valid: bool,
}

/// Dead reckoning by steps.
#[derive(Debug, Clone)]
pub struct Navigator {
    settings: NavSettings,
    reference: Option<Reference>,
    state: NavState,
    var_east: f64,
    var_north: f64,
    cov_en: f64,
}

impl Navigator {
    /// A navigator starting at the origin; `reference` gives lat/lon.
    pub fn new(settings: NavSettings, reference: Option<Reference>) -> Result<Self, SettingsError> {
        settings.validate()?;
        let mut nav = Self {
            settings,
            reference,
            state: NavState::default(),
            var_east: 0.0,
            var_north: 0.0,
            cov_en: 0.0,
        };
        nav.update_geodetic();
        Ok(nav)
    }

    /// Sets the reference point that gives latitude and longitude.
    pub fn set_reference(&mut self, reference: Option<Reference>) {
        self.reference = reference;
        self.update_geodetic();
    }

    /// The current solution.
    pub fn state(&self) -> &NavState {
        &self.state
    }

    fn update_geodetic(&mut self) {
        if let Some(r) = self.reference {
            let (lat, lon) = r.to_lat_lon(self.state.east_m, self.state.north_m);
            self.state.lat_deg = lat;
            self.state.lon_deg = lon;
            self.state.alt_m = r.alt_m + self.state.up_m;
            self.state.latlon_valid = true;
        }
    }

    /// Advances by one step.
    pub fn on_step(&mut self, step: &StepInput) -> NavState {
        let length = if step.on_spot {
            0.0
        } else {
            self.settings.step_length_m
        };
        let sigma_length = if step.on_spot {
            0.0
        } else {
            self.settings.step_length_sigma_m
        };
        let (s, c) = step.azimuth_rad.sin_cos();
        let st = &mut self.state;
        st.t_ns = step.t_ns;
        st.steps += 1;
        st.east_m += length * s;
        st.north_m += length * c;
        st.distance_m += length;
        // First-order propagation of d = L (sin α, cos α) with independent
        // σ_L and σ_α per step.
        let sa = step.sigma_azimuth_rad;
        let j_l = (s, c);
        let j_a = (length * c, -length * s);
        self.var_east += j_l.0 * j_l.0 * sigma_length * sigma_length + j_a.0 * j_a.0 * sa * sa;
        self.var_north += j_l.1 * j_l.1 * sigma_length * sigma_length + j_a.1 * j_a.1 * sa * sa;
        self.cov_en += j_l.0 * j_l.1 * sigma_length * sigma_length + j_a.0 * j_a.1 * sa * sa;
        st.sigma_east_m = self.var_east.sqrt();
        st.sigma_north_m = self.var_north.sqrt();
        st.azimuth_rad = step.azimuth_rad;
        st.sigma_azimuth_rad = step.sigma_azimuth_rad;
        st.step_length_m = length;
        st.redundancy_pct = step.redundancy_pct;
        st.mode = step.mode;
        st.disturbed = step.disturbed;
        self.update_geodetic();
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn step(azimuth_deg: f64) -> StepInput {
        StepInput {
            t_ns: 0,
            duration_s: 0.55,
            acc_variance_m2ps4: 2.0,
            azimuth_rad: azimuth_deg.to_radians(),
            sigma_azimuth_rad: 3f64.to_radians(),
            redundancy_pct: 50.0,
            mode: AzimuthMode::Compass,
            disturbed: false,
            on_spot: false,
        }
    }

    #[test]
    fn steps_east_then_north_end_at_the_corner() {
        let mut nav = Navigator::new(NavSettings::default(), None).unwrap();
        for _ in 0..10 {
            nav.on_step(&step(90.0));
        }
        for _ in 0..10 {
            nav.on_step(&step(0.0));
        }
        let s = nav.state();
        assert_abs_diff_eq!(s.east_m, 7.5, epsilon = 1e-9);
        assert_abs_diff_eq!(s.north_m, 7.5, epsilon = 1e-9);
        assert_abs_diff_eq!(s.distance_m, 15.0, epsilon = 1e-9);
        assert_eq!(s.steps, 20);
        assert!(!s.latlon_valid);
    }

    #[test]
    fn steps_on_the_spot_count_but_do_not_move() {
        let mut nav = Navigator::new(NavSettings::default(), None).unwrap();
        let s = nav.on_step(&StepInput {
            on_spot: true,
            ..step(45.0)
        });
        assert_eq!(s.steps, 1);
        assert_eq!((s.east_m, s.north_m, s.distance_m), (0.0, 0.0, 0.0));
    }

    #[test]
    fn walking_north_grows_the_cross_track_sigma_with_the_azimuth_sigma() {
        let mut nav = Navigator::new(NavSettings::default(), None).unwrap();
        for _ in 0..100 {
            nav.on_step(&step(0.0));
        }
        let s = nav.state();
        // East: 100 steps × 0.75 m × 3° each (independent): √100 · 0.75 · 0.0524.
        assert_abs_diff_eq!(
            s.sigma_east_m,
            10.0 * 0.75 * 3f64.to_radians(),
            epsilon = 1e-9
        );
        assert_abs_diff_eq!(s.sigma_north_m, 10.0 * 0.05, epsilon = 1e-9);
    }

    #[test]
    fn reference_gives_latitude_and_longitude() {
        let r = Reference {
            lat_deg: 46.5,
            lon_deg: 6.5,
            alt_m: 400.0,
        };
        let mut nav = Navigator::new(NavSettings::default(), Some(r)).unwrap();
        let s = nav.on_step(&step(0.0));
        assert!(s.latlon_valid);
        assert!(s.lat_deg > 46.5 && (s.lon_deg - 6.5).abs() < 1e-12);
    }
}
