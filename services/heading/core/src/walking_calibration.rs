//! The horizontal calibration of eq. (1.6) learnt while walking, and how
//! well it is known at every moment.
//!
//! A unit nobody turned on the spot still turns: corners, doors, U-turns.
//! Between two step windows the gyroscope says how far it turned, to a
//! fraction of a degree, whatever the compass says; so the field vectors of
//! the windows, placed at the gyro's relative azimuths, must lie on one
//! ellipse. The model of a clean window's raw horizontal field (tilt
//! compensated, before eq. 1.6) is
//!
//! ```text
//! h = (I + E)·R(g)·v + o,    R(g) = [[cos g, sin g], [−sin g, cos g]]
//! ```
//!
//! with `g` the gyro's relative azimuth, `v` the horizontal Earth field as
//! seen at g = 0 (its direction is the compass's unknown offset from the
//! gyro's, its length the horizontal intensity), `o` the hard iron and `E`
//! the symmetric soft-iron deformation (`ex`, `ey`, `exy`). An extended
//! Kalman filter on the seven numbers (v, o, E) starts from the profile's
//! calibration with a prior of what a unit of this class can have (a few
//! tens of µT of hard iron, a few per cent of soft iron), so that before
//! any turn the hard iron is as unknown as it really is. The gyro's drift
//! between windows (its bias sigma, its scale factor over the turn) is
//! process noise on `v`; the World Magnetic Model's horizontal intensity,
//! when known, is a constraint on |v| at the start.
//!
//! The filter gives the calibration (its mean) and, through the covariance
//! of (o, E), the 1-sigma of the azimuth a given raw field gets from it:
//! that sigma is what an uncalibrated compass honestly knows, and it
//! shrinks as the headings seen spread.
//!
//! Nothing disturbed is learnt: a window the caller's detection judged
//! disturbed, a window whose vertical field (heading-invariant for a unit
//! that stays level, whatever its hard iron) leaves its running reference,
//! and a window the filter's own innovation test refuses (χ², two degrees
//! of freedom) are counted and left out. A run of refusals means the field
//! no longer fits (the unit was moved on the belt, a long steel structure):
//! the fit starts over from the prior, and says why.

use crate::compass::{Horizontal, HorizontalCalibration};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector3};

type State = SVector<f64, 7>;
type Covariance = SMatrix<f64, 7, 7>;
type Jacobian = SMatrix<f64, 2, 7>;

/// Indices of the state: v (2), o (2), E (ex, ey, exy).
const V: usize = 0;
const O: usize = 2;
const E: usize = 4;

/// Azimuths at which the worst-heading sigma is evaluated.
const PROBE_HEADINGS: usize = 12;

/// Settings of the calibration while walking.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct WalkingCalibrationSettings {
    /// Learn the hard iron and the horizontal scale from ordinary walking
    /// while no static calibration (a turn on the spot, the profile's) is
    /// in use.
    pub enabled: bool,
    /// 1-sigma per horizontal axis of the hard iron of an uncalibrated unit
    /// of this class, µT (a belt unit: up to ±20 µT, sigma 12).
    pub hard_iron_prior_ut: f64,
    /// 1-sigma of each horizontal soft-iron term (two scales, one cross
    /// term) of an uncalibrated unit, %.
    pub soft_iron_prior_pct: f64,
    /// Noise of one step window's mean horizontal field about the model
    /// (tilt errors of walking, sensor noise), µT.
    pub window_noise_ut: f64,
    /// Scale-factor uncertainty of the gyroscope over a turn, %.
    pub gyro_scale_pct: f64,
    /// How long a gyro bias error stays the same, s: the relative azimuth's
    /// drift between windows grows with it.
    pub bias_correlation_s: f64,
    /// 1-sigma of the horizontal intensity about the World Magnetic
    /// Model's, % (local anomalies).
    pub field_sigma_pct: f64,
    /// The fit counts as calibrated once the azimuth sigma it gives is
    /// below this at every heading, degrees.
    pub calibrated_sigma_deg: f64,
    /// Innovation test of a window (χ², two degrees of freedom; 13.8 is
    /// 99.9 %).
    pub gate_chi2: f64,
    /// Largest departure of a window's vertical field from its running
    /// reference, µT: beyond it the window is disturbed.
    pub vertical_threshold_ut: f64,
    /// Largest change of the raw horizontal field from one window to the
    /// next while the gyro turned less than 3°, µT: beyond it the field,
    /// not the unit, moved (a steel structure, a car).
    pub steady_threshold_ut: f64,
    /// Windows refused in a row after which the fit starts over.
    pub max_refusals: u32,
}

impl Default for WalkingCalibrationSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            hard_iron_prior_ut: 12.0,
            soft_iron_prior_pct: 5.0,
            window_noise_ut: 0.7,
            gyro_scale_pct: 1.0,
            bias_correlation_s: 60.0,
            field_sigma_pct: 5.0,
            calibrated_sigma_deg: 1.5,
            gate_chi2: 13.8,
            vertical_threshold_ut: 3.0,
            steady_threshold_ut: 1.5,
            max_refusals: 30,
        }
    }
}

impl WalkingCalibrationSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        self.validate_model()?;
        self.validate_tests()
    }

    /// The prior and the noise model.
    fn validate_model(&self) -> Result<(), crate::SettingsError> {
        check(
            "walking_calibration.hard_iron_prior_ut",
            self.hard_iron_prior_ut,
            0.1,
            500.0,
            "0.1..500",
        )?;
        check(
            "walking_calibration.soft_iron_prior_pct",
            self.soft_iron_prior_pct,
            0.1,
            50.0,
            "0.1..50",
        )?;
        check(
            "walking_calibration.window_noise_ut",
            self.window_noise_ut,
            0.01,
            20.0,
            "0.01..20",
        )?;
        check(
            "walking_calibration.gyro_scale_pct",
            self.gyro_scale_pct,
            0.0,
            20.0,
            "0..20",
        )?;
        check(
            "walking_calibration.bias_correlation_s",
            self.bias_correlation_s,
            1.0,
            3600.0,
            "1..3600",
        )?;
        check(
            "walking_calibration.field_sigma_pct",
            self.field_sigma_pct,
            0.1,
            100.0,
            "0.1..100",
        )?;
        Ok(())
    }

    /// What the fit's tests judge by.
    fn validate_tests(&self) -> Result<(), crate::SettingsError> {
        check(
            "walking_calibration.calibrated_sigma_deg",
            self.calibrated_sigma_deg,
            0.1,
            30.0,
            "0.1..30",
        )?;
        check(
            "walking_calibration.gate_chi2",
            self.gate_chi2,
            2.0,
            1000.0,
            "2..1000",
        )?;
        check(
            "walking_calibration.vertical_threshold_ut",
            self.vertical_threshold_ut,
            0.1,
            100.0,
            "0.1..100",
        )?;
        check(
            "walking_calibration.steady_threshold_ut",
            self.steady_threshold_ut,
            0.1,
            100.0,
            "0.1..100",
        )?;
        if self.max_refusals == 0 {
            return Err(crate::SettingsError::OutOfRange(
                "walking_calibration.max_refusals",
                ">= 1",
            ));
        }
        Ok(())
    }
}

/// `value` within [low, high], or the setting `name` is out of `range`.
fn check(
    name: &'static str,
    value: f64,
    low: f64,
    high: f64,
    range: &'static str,
) -> Result<(), crate::SettingsError> {
    if value >= low && value <= high {
        Ok(())
    } else {
        Err(crate::SettingsError::OutOfRange(name, range))
    }
}

/// One clean-looking step window, as the fit sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowField {
    /// End of the window, ns.
    pub t_ns: u64,
    /// Mean raw horizontal field (tilt compensated, before eq. 1.6), µT.
    pub raw: Horizontal,
    /// Mean gyro azimuth, relative (any constant offset), rad.
    pub gyro_rad: f64,
    /// Mean vertical field in the level frame, µT.
    pub vertical_ut: f64,
    /// 1-sigma of the gyro bias the relative azimuth was integrated with, rad/s.
    pub bias_sigma_radps: f64,
    /// The caller's own disturbance detection judged the window disturbed.
    pub disturbed: bool,
}

/// Why a window was not learnt from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The caller's disturbance detection.
    Disturbed,
    /// The vertical field left its reference.
    Vertical,
    /// The field changed while the unit did not turn.
    Changed,
    /// The innovation test.
    Innovation,
    /// Not finite.
    Invalid,
}

/// What became of a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Learnt {
    /// Used.
    Used,
    /// Left out.
    Refused(Refusal),
    /// Left out, and the fit started over after too many in a row.
    Restarted,
}

/// The extended Kalman filter of the module's model.
#[derive(Debug, Clone)]
pub struct WalkingCalibration {
    settings: WalkingCalibrationSettings,
    prior: HorizontalCalibration,
    x: State,
    p: Covariance,
    started: bool,
    last: Option<(u64, f64)>,
    /// The previous window's raw field and gyro azimuth, used or not.
    previous: Option<(Vector2<f64>, f64)>,
    vertical_reference_ut: Option<f64>,
    expected_horizontal_ut: Option<f64>,
    expected_vertical_ut: Option<f64>,
    windows: u32,
    refusals_in_a_row: u32,
    refused: u64,
    restarts: u32,
    /// Mean square change of the raw field between windows the unit did
    /// not turn between (used or not), per axis, µT²: how rough the field
    /// is along the walk, whatever the calibration.
    roughness_ms: f64,
    /// Mean square residual of the used windows after their update
    /// (exponential, ~50 windows), µT².
    residual_ms: f64,
}

impl WalkingCalibration {
    /// A fit starting from `prior` (the profile's calibration).
    pub fn new(settings: WalkingCalibrationSettings, prior: HorizontalCalibration) -> Self {
        let mut fit = Self {
            settings,
            prior,
            x: State::zeros(),
            p: Covariance::zeros(),
            started: false,
            last: None,
            previous: None,
            vertical_reference_ut: None,
            expected_horizontal_ut: None,
            expected_vertical_ut: None,
            windows: 0,
            refusals_in_a_row: 0,
            refused: 0,
            restarts: 0,
            roughness_ms: 0.0,
            residual_ms: 0.0,
        };
        fit.restart();
        fit
    }

    /// Starts over from the prior.
    fn restart(&mut self) {
        let (a, c) = (matrix(&self.prior), offsets(&self.prior));
        let deformation = a.try_inverse().unwrap_or_else(Matrix2::identity);
        let o = -(deformation * c);
        let e = deformation - Matrix2::identity();
        self.x = State::zeros();
        self.x.fixed_rows_mut::<2>(O).copy_from(&o);
        self.x
            .fixed_rows_mut::<3>(E)
            .copy_from(&Vector3::new(e.m11, e.m22, 0.5 * (e.m12 + e.m21)));
        let (sigma_o, sigma_e) = (
            self.settings.hard_iron_prior_ut,
            self.settings.soft_iron_prior_pct / 100.0,
        );
        let mut diagonal = State::zeros();
        diagonal.fixed_rows_mut::<2>(O).fill(sigma_o * sigma_o);
        diagonal.fixed_rows_mut::<3>(E).fill(sigma_e * sigma_e);
        self.p = Covariance::from_diagonal(&diagonal);
        self.started = false;
        self.last = None;
        self.previous = None;
        self.vertical_reference_ut = None;
        self.windows = 0;
        self.refusals_in_a_row = 0;
        self.residual_ms = 0.0;
    }

    /// Starts over from a new prior (a turn on the spot, a restart's).
    pub fn reset_to(&mut self, prior: HorizontalCalibration) {
        self.prior = prior;
        self.restart();
    }

    /// The Earth's field here (World Magnetic Model): its horizontal
    /// intensity and its vertical component (down positive), µT.
    pub fn set_expected_field(&mut self, horizontal_ut: f64, vertical_ut: f64) {
        if horizontal_ut.is_finite() && horizontal_ut > 1.0 && vertical_ut.is_finite() {
            self.expected_horizontal_ut = Some(horizontal_ut);
            self.expected_vertical_ut = Some(vertical_ut);
        }
    }

    /// The vertical part of the hard iron, µT: what the clean windows'
    /// vertical field has beyond the World Magnetic Model's (0 until both
    /// are known). The horizontal calibration cannot see it, and the
    /// field magnitude the disturbance detection judges by needs it.
    pub fn vertical_offset_ut(&self) -> f64 {
        match (self.vertical_reference_ut, self.expected_vertical_ut) {
            (Some(seen), Some(expected)) => seen - expected,
            _ => 0.0,
        }
    }

    /// Windows the fit rests on.
    pub fn windows(&self) -> u32 {
        self.windows
    }

    /// Windows left out so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Times the fit started over after refusals in a row.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// RMS of the used windows' residuals, µT.
    pub fn residual_ut(&self) -> f64 {
        self.residual_ms.sqrt()
    }

    /// The calibration the fit gives: eq. (1.6) with the cross term,
    /// Cal(h) = (I + E)⁻¹·(h − o).
    pub fn calibration(&self) -> HorizontalCalibration {
        let a = self.inverse_deformation();
        let c = -(a * self.x.fixed_rows::<2>(O));
        HorizontalCalibration {
            x_sf: a.m11,
            y_sf: a.m22,
            x0_ut: c.x,
            y0_ut: c.y,
            xy: 0.5 * (a.m12 + a.m21),
        }
    }

    /// 1-sigma of the azimuth the calibration gives the raw field `raw`, rad.
    pub fn azimuth_sigma(&self, raw: Horizontal) -> f64 {
        let a = self.inverse_deformation();
        let u = a * (Vector2::new(raw.hx_ut, raw.hy_ut) - self.x.fixed_rows::<2>(O));
        self.sigma_at(&a, &u)
    }

    /// The largest azimuth sigma over every heading, rad: what "calibrated"
    /// is judged by.
    pub fn worst_sigma(&self) -> f64 {
        let a = self.inverse_deformation();
        let radius = self
            .expected_horizontal_ut
            .unwrap_or_else(|| self.field().norm().max(1.0));
        (0..PROBE_HEADINGS)
            .map(|k| {
                let angle = core::f64::consts::TAU * k as f64 / PROBE_HEADINGS as f64;
                let u = Vector2::new(angle.cos(), angle.sin()) * radius;
                self.sigma_at(&a, &u)
            })
            .fold(0.0, f64::max)
    }

    /// True once the worst-heading sigma is below the settings' threshold.
    pub fn calibrated(&self) -> bool {
        self.worst_sigma() < self.settings.calibrated_sigma_deg.to_radians()
    }

    /// Learns from one window.
    pub fn learn(&mut self, w: &WindowField) -> Learnt {
        if !(w.raw.hx_ut.is_finite()
            && w.raw.hy_ut.is_finite()
            && w.gyro_rad.is_finite()
            && w.vertical_ut.is_finite())
        {
            return self.refuse(Refusal::Invalid);
        }
        let h = Vector2::new(w.raw.hx_ut, w.raw.hy_ut);
        let previous = self.previous.replace((h, w.gyro_rad));
        if w.disturbed {
            return self.refuse(Refusal::Disturbed);
        }
        if let Some((h_before, g_before)) = previous
            && crate::angles::wrap_pi(w.gyro_rad - g_before).abs() < 3f64.to_radians()
        {
            let change = (h - h_before).norm();
            self.roughness_ms += (0.5 * change * change - self.roughness_ms) / 50.0;
            if change > self.settings.steady_threshold_ut {
                return self.refuse(Refusal::Changed);
            }
        }
        if let Some(reference) = self.vertical_reference_ut
            && (w.vertical_ut - reference).abs() > self.settings.vertical_threshold_ut
        {
            return self.refuse(Refusal::Vertical);
        }
        if !self.started {
            self.start(h, w.gyro_rad);
        } else {
            self.predict(w);
        }
        let (j, predicted) = self.jacobian(w.gyro_rad);
        let noise = self.noise_variance();
        let s = j * self.p * j.transpose() + Matrix2::identity() * noise;
        let Some(s_inv) = s.try_inverse() else {
            return self.refuse(Refusal::Invalid);
        };
        let innovation = h - predicted;
        let chi2 = (innovation.transpose() * s_inv * innovation).x;
        if self.started && !(chi2 <= self.settings.gate_chi2) {
            self.last = Some((w.t_ns, w.gyro_rad));
            return self.refuse(Refusal::Innovation);
        }
        self.correct(&j, &s_inv, innovation, noise);
        if !self.started {
            self.started = true;
            self.constrain_magnitude();
        } else {
            let (_, fitted) = self.jacobian(w.gyro_rad);
            self.residual_ms += ((h - fitted).norm_squared() - self.residual_ms) / 50.0;
        }
        self.vertical_reference_ut = Some(match self.vertical_reference_ut {
            Some(r) => r + (w.vertical_ut - r) / 20.0,
            None => w.vertical_ut,
        });
        self.last = Some((w.t_ns, w.gyro_rad));
        self.windows = self.windows.saturating_add(1);
        self.refusals_in_a_row = 0;
        Learnt::Used
    }

    /// An absolute magnetic azimuth of the unit (a GNSS course less the
    /// declination and the mounting yaw) at gyro azimuth `gyro_rad`, with
    /// its 1-sigma: the direction of v. With the gyro and the field's
    /// magnitude it makes the hard iron observable on a straight walk.
    /// Refused like a window when it disagrees beyond the innovation test.
    pub fn observe_azimuth(&mut self, gyro_rad: f64, azimuth_rad: f64, sigma_rad: f64) -> Learnt {
        if !(self.started && gyro_rad.is_finite() && azimuth_rad.is_finite() && sigma_rad > 0.0) {
            return Learnt::Refused(Refusal::Invalid);
        }
        let v = self.field();
        let n2 = v.norm_squared();
        if !(n2 > 1.0) {
            return Learnt::Refused(Refusal::Invalid);
        }
        // psi0 = atan2(-v_y, v_x); d psi0 = (v_y dv_x - v_x dv_y) / |v|^2.
        let predicted = (-v.y).atan2(v.x);
        let innovation = crate::angles::wrap_pi(azimuth_rad - gyro_rad - predicted);
        let j = along_v(Vector2::new(v.y, -v.x) / n2);
        let r = sigma_rad * sigma_rad;
        let s = (j * self.p * j.transpose()).x + r;
        if !(innovation * innovation / s <= self.settings.gate_chi2) {
            return self.refuse(Refusal::Innovation);
        }
        self.correct_scalar(&j, innovation, s, r);
        Learnt::Used
    }

    /// A window's noise variance per axis, µT²: the settings', or what the
    /// field shows when it is rougher (its change between windows without
    /// a turn, the used windows' residuals), the more so after each time
    /// the field stopped fitting: a field that is never quite clean
    /// teaches less, and says so.
    fn noise_variance(&self) -> f64 {
        let seen = self
            .settings
            .window_noise_ut
            .powi(2)
            .max(0.5 * self.residual_ms)
            .max(self.roughness_ms);
        seen * f64::from(1 + self.restarts.min(9)).powi(2)
    }

    fn refuse(&mut self, why: Refusal) -> Learnt {
        self.refused += 1;
        if !self.started {
            return Learnt::Refused(why);
        }
        self.refusals_in_a_row += 1;
        if self.refusals_in_a_row >= self.settings.max_refusals {
            self.restarts += 1;
            self.restart();
            return Learnt::Restarted;
        }
        Learnt::Refused(why)
    }

    /// The first window: v from it, with a covariance wide enough that the
    /// update itself ties v to the prior's (o, E).
    fn start(&mut self, h: Vector2<f64>, g: f64) {
        let a = self.inverse_deformation();
        let v = rotation(g).transpose() * (a * (h - self.x.fixed_rows::<2>(O)));
        self.x.fixed_rows_mut::<2>(V).copy_from(&v);
        let wide = (4.0 * (self.settings.hard_iron_prior_ut + v.norm())).powi(2);
        self.p.fixed_view_mut::<2, 2>(V, V).fill_diagonal(wide);
    }

    /// The gyro's drift since the last window, as noise on v's direction.
    fn predict(&mut self, w: &WindowField) {
        let Some((t_last, g_last)) = self.last else {
            return;
        };
        let dt = w.t_ns.saturating_sub(t_last) as f64 * 1e-9;
        let turned = crate::angles::wrap_pi(w.gyro_rad - g_last);
        let drift = w.bias_sigma_radps.powi(2) * self.settings.bias_correlation_s * dt
            + (self.settings.gyro_scale_pct / 100.0 * turned).powi(2);
        let v2 = self.field().norm_squared();
        let mut p_vv = self.p.fixed_view_mut::<2, 2>(V, V);
        p_vv += Matrix2::identity() * (v2 * drift);
    }

    /// The predicted field at gyro azimuth `g` and its Jacobian.
    fn jacobian(&self, g: f64) -> (Jacobian, Vector2<f64>) {
        let deformation = Matrix2::identity() + self.deformation();
        let r = rotation(g) * self.field();
        let predicted = deformation * r + self.x.fixed_rows::<2>(O);
        let mut j = Jacobian::zeros();
        j.fixed_view_mut::<2, 2>(0, V)
            .copy_from(&(deformation * rotation(g)));
        j.fixed_view_mut::<2, 2>(0, O).fill_diagonal(1.0);
        // ∂h/∂(ex, ey, exy) = [[r_x, 0, r_y], [0, r_y, r_x]].
        j.fixed_view_mut::<2, 3>(0, E)
            .copy_from(&SMatrix::<f64, 2, 3>::new(r.x, 0.0, r.y, 0.0, r.y, r.x));
        (j, predicted)
    }

    /// The update, Joseph form.
    fn correct(
        &mut self,
        j: &Jacobian,
        s_inv: &Matrix2<f64>,
        innovation: Vector2<f64>,
        noise: f64,
    ) {
        let k = self.p * j.transpose() * s_inv;
        self.x += k * innovation;
        self.joseph(&(k * j), &(k * k.transpose() * noise));
    }

    /// |v| is the World Magnetic Model's horizontal intensity, once.
    fn constrain_magnitude(&mut self) {
        let Some(expected) = self.expected_horizontal_ut else {
            return;
        };
        let v = self.field();
        let norm = v.norm();
        if !(norm > 1.0) {
            return;
        }
        let j = along_v(v / norm);
        let r = (self.settings.field_sigma_pct / 100.0 * expected).powi(2);
        let s = (j * self.p * j.transpose()).x + r;
        self.correct_scalar(&j, expected - norm, s, r);
    }

    /// A scalar update (innovation variance `s`, noise `r`), Joseph form.
    fn correct_scalar(&mut self, j: &SMatrix<f64, 1, 7>, innovation: f64, s: f64, r: f64) {
        let k = self.p * j.transpose() / s;
        self.x += k * innovation;
        self.joseph(&(k * j), &(k * k.transpose() * r));
    }

    /// P = (I − K·J)·P·(I − K·J)ᵀ + K·R·Kᵀ, kept symmetric.
    fn joseph(&mut self, kj: &Covariance, krk: &Covariance) {
        let a = Covariance::identity() - kj;
        let p = a * self.p * a.transpose() + krk;
        self.p = (p + p.transpose()) * 0.5;
    }

    fn field(&self) -> Vector2<f64> {
        self.x.fixed_rows::<2>(V).into_owned()
    }

    fn deformation(&self) -> Matrix2<f64> {
        let e = self.x.fixed_rows::<3>(E);
        Matrix2::new(e.x, e.z, e.z, e.y)
    }

    fn inverse_deformation(&self) -> Matrix2<f64> {
        (Matrix2::identity() + self.deformation())
            .try_inverse()
            .unwrap_or_else(Matrix2::identity)
    }

    /// σ(α) of the calibrated field `u` = A·(h − o): α = atan2(−u_y, u_x),
    /// dα = p·du with p = (u_y, −u_x)/|u|², du = −A·δo − A·δE·u.
    fn sigma_at(&self, a: &Matrix2<f64>, u: &Vector2<f64>) -> f64 {
        let n2 = u.norm_squared();
        if !(n2 > 1.0) {
            return core::f64::consts::PI;
        }
        let p = Vector2::new(u.y, -u.x) / n2;
        let pa = -(p.transpose() * a);
        let de = |du: Vector2<f64>| (pa * du).x;
        let j = SMatrix::<f64, 1, 5>::from_row_slice(&[
            pa.x,
            pa.y,
            de(Vector2::new(u.x, 0.0)),
            de(Vector2::new(0.0, u.y)),
            de(Vector2::new(u.y, u.x)),
        ]);
        let sub = self.p.fixed_view::<5, 5>(O, O);
        (j * sub * j.transpose())
            .x
            .max(0.0)
            .sqrt()
            .min(core::f64::consts::PI)
    }
}

/// A 1×7 Jacobian with `d` in its v columns.
fn along_v(d: Vector2<f64>) -> SMatrix<f64, 1, 7> {
    let mut j = SMatrix::<f64, 1, 7>::zeros();
    j.fixed_view_mut::<1, 2>(0, V).copy_from(&d.transpose());
    j
}

/// R(g) of the model.
fn rotation(g: f64) -> Matrix2<f64> {
    let (s, c) = g.sin_cos();
    Matrix2::new(c, s, -s, c)
}

fn matrix(c: &HorizontalCalibration) -> Matrix2<f64> {
    Matrix2::new(c.x_sf, c.xy, c.xy, c.y_sf)
}

fn offsets(c: &HorizontalCalibration) -> Vector2<f64> {
    Vector2::new(c.x0_ut, c.y0_ut)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angles::wrap_pi;

    /// A unit's raw horizontal field at true magnetic azimuth `alpha`:
    /// h = S·H·(cos α, −sin α) + o.
    fn raw(alpha: f64, s: Matrix2<f64>, o: Vector2<f64>, h: f64) -> Horizontal {
        let v = s * Vector2::new(alpha.cos(), -alpha.sin()) * h + o;
        Horizontal {
            hx_ut: v.x,
            hy_ut: v.y,
        }
    }

    fn window(t_s: f64, raw: Horizontal, gyro_rad: f64) -> WindowField {
        WindowField {
            t_ns: (t_s * 1e9) as u64,
            raw,
            gyro_rad,
            vertical_ut: 42.0,
            bias_sigma_radps: 0.01f64.to_radians(),
            disturbed: false,
        }
    }

    /// Azimuth error of the fit's calibration at true azimuth `alpha`, rad.
    fn error(fit: &WalkingCalibration, alpha: f64, s: Matrix2<f64>, o: Vector2<f64>) -> f64 {
        let h = raw(alpha, s, o, 21.6);
        wrap_pi(fit.calibration().apply(h).azimuth() - alpha)
    }

    /// A walk of legs at the given azimuths, `steps` windows each, gyro
    /// offset by 1 rad from the truth.
    fn walk(
        fit: &mut WalkingCalibration,
        legs: &[f64],
        steps: usize,
        s: Matrix2<f64>,
        o: Vector2<f64>,
    ) {
        let mut t = 0.0;
        for &alpha in legs {
            for _ in 0..steps {
                t += 0.5;
                fit.learn(&window(t, raw(alpha, s, o, 21.6), alpha + 1.0));
            }
        }
    }

    #[test]
    fn before_any_turn_the_sigma_covers_the_prior_hard_iron() {
        let mut fit = WalkingCalibration::new(
            WalkingCalibrationSettings::default(),
            HorizontalCalibration::IDENTITY,
        );
        fit.set_expected_field(21.6, 42.3);
        let (s, o) = (Matrix2::identity(), Vector2::new(15.0, -10.0));
        walk(&mut fit, &[0.3], 40, s, o);
        let e = error(&fit, 0.3, s, o).abs();
        let sigma = fit.azimuth_sigma(raw(0.3, s, o, 21.6));
        assert!(e > 5f64.to_radians(), "a straight walk cannot tell: {e}");
        assert!(e < 2.0 * sigma, "error {e} sigma {sigma}");
        assert!(!fit.calibrated());
    }

    #[test]
    fn walked_corners_recover_hard_and_soft_iron() {
        let mut fit = WalkingCalibration::new(
            WalkingCalibrationSettings::default(),
            HorizontalCalibration::IDENTITY,
        );
        fit.set_expected_field(21.6, 42.3);
        let s = Matrix2::new(1.07, 0.025, 0.025, 0.94);
        let o = Vector2::new(-18.0, 12.0);
        // Street corners and a U-turn: 0°, 90°, 180°, 270°, back.
        let legs =
            [0.0, 90.0, 180.0, 90.0, 0.0, 270.0, 180.0].map(|d: f64| (d + 20.0).to_radians());
        walk(&mut fit, &legs, 30, s, o);
        assert!(
            fit.calibrated(),
            "worst sigma {}",
            fit.worst_sigma().to_degrees()
        );
        let worst = (0..36)
            .map(|k| error(&fit, f64::from(k) * 10f64.to_radians(), s, o).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 1f64.to_radians(),
            "worst error {}°",
            worst.to_degrees()
        );
        // Within 2 % of the hard iron's size, per axis.
        let truth = -(s.try_inverse().unwrap() * o);
        let c = fit.calibration();
        assert!(
            (c.x0_ut - truth.x).abs() < 0.02 * o.norm(),
            "{c:?} vs {truth:?}"
        );
        assert!(
            (c.y0_ut - truth.y).abs() < 0.02 * o.norm(),
            "{c:?} vs {truth:?}"
        );
    }

    #[test]
    fn a_passing_car_is_refused_once_the_fit_knows_the_field() {
        let mut fit = WalkingCalibration::new(
            WalkingCalibrationSettings::default(),
            HorizontalCalibration::IDENTITY,
        );
        let (s, o) = (Matrix2::identity(), Vector2::new(9.0, 4.0));
        let legs = [0.0, 90.0, 180.0, 270.0].map(|d: f64| d.to_radians());
        walk(&mut fit, &legs, 30, s, o);
        let before = fit.calibration();
        // A car alongside: 8 µT more across the walk for a few steps, the
        // vertical field barely moved.
        let mut t = 1000.0;
        for _ in 0..6 {
            t += 0.5;
            let mut h = raw(0.0, s, o, 21.6);
            h.hy_ut += 8.0;
            let learnt = fit.learn(&window(t, h, 1.0));
            assert_eq!(learnt, Learnt::Refused(Refusal::Innovation));
        }
        let after = fit.calibration();
        assert!((after.x0_ut - before.x0_ut).abs() < 1e-9);
        assert!((after.y0_ut - before.y0_ut).abs() < 1e-9);
    }

    #[test]
    fn disturbed_or_vertical_windows_teach_nothing() {
        let mut fit = WalkingCalibration::new(
            WalkingCalibrationSettings::default(),
            HorizontalCalibration::IDENTITY,
        );
        let (s, o) = (Matrix2::identity(), Vector2::new(9.0, 4.0));
        walk(&mut fit, &[0.0], 10, s, o);
        let before = fit.calibration();
        let mut w = window(100.0, raw(2.0, s, o + Vector2::new(30.0, 0.0), 21.6), 3.0);
        w.disturbed = true;
        assert_eq!(fit.learn(&w), Learnt::Refused(Refusal::Disturbed));
        w.disturbed = false;
        w.vertical_ut = 30.0;
        assert_eq!(fit.learn(&w), Learnt::Refused(Refusal::Vertical));
        assert_eq!(fit.calibration(), before);
        assert_eq!(fit.refused(), 2);
    }

    #[test]
    fn a_field_that_no_longer_fits_starts_the_fit_over() {
        let settings = WalkingCalibrationSettings {
            max_refusals: 5,
            ..WalkingCalibrationSettings::default()
        };
        let mut fit = WalkingCalibration::new(settings, HorizontalCalibration::IDENTITY);
        let (s, o) = (Matrix2::identity(), Vector2::new(9.0, 4.0));
        let legs = [0.0, 90.0, 180.0, 270.0].map(|d: f64| d.to_radians());
        walk(&mut fit, &legs, 30, s, o);
        assert!(fit.calibrated());
        let mut last = Learnt::Used;
        for k in 0..5 {
            last = fit.learn(&window(1000.0 + f64::from(k), raw(0.0, s, -o, 21.6), 1.0));
        }
        assert_eq!(last, Learnt::Restarted);
        assert_eq!(fit.restarts(), 1);
        assert!(!fit.calibrated());
    }

    #[test]
    fn a_profile_calibration_is_the_starting_point() {
        let prior = HorizontalCalibration {
            x_sf: 1.05,
            y_sf: 0.96,
            x0_ut: 3.0,
            y0_ut: -2.0,
            xy: 0.01,
        };
        let fit = WalkingCalibration::new(WalkingCalibrationSettings::default(), prior);
        let c = fit.calibration();
        for (a, b) in [
            (c.x_sf, prior.x_sf),
            (c.y_sf, prior.y_sf),
            (c.x0_ut, prior.x0_ut),
            (c.y0_ut, prior.y0_ut),
            (c.xy, prior.xy),
        ] {
            assert!((a - b).abs() < 1e-9, "{c:?} vs {prior:?}");
        }
    }
}
