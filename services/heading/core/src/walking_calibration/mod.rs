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
//! A GNSS course is an absolute azimuth of v, offset by what the course
//! sees of the compass as a constant (the magnetometer's yaw against the
//! IMU, the mounting's and the declination's errors): an eighth state,
//! the misalignment m, that only courses observe. Without it a course's
//! constant would have to bend the hard iron once the walk's turns fix
//! v's direction; with it, the courses teach the walking direction from
//! the first straight, and the misalignment itself once the walk turns.
//!
//! The filter gives the calibration (its mean) and, through the covariance
//! of (o, E), the 1-sigma of the azimuth a given raw field gets from it:
//! that sigma is what an uncalibrated compass honestly knows, and it
//! shrinks as the headings seen spread.
//!
//! A hard iron as strong as the Earth's horizontal field leaves the first
//! windows' direction of v anywhere on the circle, and one filter
//! linearised far from the truth would end up confident and wrong. The
//! fit is therefore a mixture: from the first window, one filter per
//! sector of the circle (each started exactly at its own direction, its
//! weight how likely the prior makes the hard iron it implies), weighed
//! by every window and GNSS course after it. The calibration is the most
//! likely filter's; the sigma is the mixture's, so that it includes how
//! far the others' azimuths are while they are still likely.
//!
//! Nothing disturbed is learnt: a window the caller's detection judged
//! disturbed, a window whose vertical field (heading-invariant for a unit
//! that stays level, whatever its hard iron) leaves its running reference,
//! and a window the filter's own innovation test refuses (χ², two degrees
//! of freedom) are counted and left out. A run of refusals means the field
//! no longer fits (the unit was moved on the belt, a long steel structure):
//! the fit starts over, from the calibration it had with the prior's
//! sigma (doubtful now, not known to be wrong), and says why.

mod hypothesis;
mod settings;
#[cfg(test)]
mod tests;

pub use settings::WalkingCalibrationSettings;

use crate::angles::wrap_pi;
use crate::compass::{Horizontal, HorizontalCalibration};
use core::f64::consts::{PI, TAU};
use hypothesis::{Hypothesis, ScalarInnovation, Start, WindowInnovation};
use nalgebra::Vector2;

/// Azimuths at which the worst-heading sigma is evaluated.
const PROBE_HEADINGS: usize = 12;

/// Hypotheses of the mixture, one per sector of v's direction: 22.5°
/// sectors, over which the model is linear to a few per cent.
const HYPOTHESES: usize = 16;

/// 1-sigma of a hypothesis's direction at the start, as a share of its
/// sector: neighbours overlap, so the mixture covers the whole circle.
const SECTOR_SIGMA: f64 = 0.6;

/// Largest lag-one correlation of the windows' residuals taken into
/// account (a window then counts as 1/19 of an independent one).
const MAX_CORRELATION: f64 = 0.9;

/// A hypothesis less likely than the best by this much (ln; 1e-9) is
/// dropped: its azimuths no longer count in the sigma.
const DROP_LOG_WEIGHT: f64 = -20.7;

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
    /// 1-sigma of the gyro's scale factor (a fraction): a turn of θ moves
    /// the relative azimuth that much of θ off.
    pub gyro_scale_sigma: f64,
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

/// The vertical field of the clean windows: the recent reference a
/// window's must stay near (about 20 windows), and the mean of them all,
/// the Earth's vertical field plus the vertical hard iron (a constant, so
/// the long mean; the recent one follows floors and cars).
#[derive(Debug, Clone, Copy, Default)]
struct VerticalField {
    reference_ut: Option<f64>,
    sum_ut: f64,
    windows: u32,
}

impl VerticalField {
    /// Within `threshold_ut` of the reference, or no reference yet.
    fn agrees(&self, vertical_ut: f64, threshold_ut: f64) -> bool {
        self.reference_ut
            .is_none_or(|r| (vertical_ut - r).abs() <= threshold_ut)
    }

    fn learn(&mut self, vertical_ut: f64) {
        self.reference_ut = Some(match self.reference_ut {
            Some(r) => r + (vertical_ut - r) / 20.0,
            None => vertical_ut,
        });
        self.sum_ut += vertical_ut;
        self.windows = self.windows.saturating_add(1);
    }

    /// The mean over all clean windows, once there are `min_windows`, µT.
    fn mean_ut(&self, min_windows: u32) -> Option<f64> {
        (self.windows >= min_windows.max(1)).then(|| self.sum_ut / f64::from(self.windows))
    }
}

/// The calibration while walking: a mixture of extended Kalman filters of
/// the module's model.
#[derive(Debug, Clone)]
pub struct WalkingCalibration {
    settings: WalkingCalibrationSettings,
    prior: HorizontalCalibration,
    /// The misalignment's prior, rad: its mean (0, or what the fit had
    /// learnt before it started over) and its 1-sigma.
    misalignment_prior: (f64, f64),
    /// The prior alone until the first window, the mixture after it.
    hypotheses: [Option<Hypothesis>; HYPOTHESES],
    started: bool,
    last: Option<(u64, f64)>,
    /// The previous window's raw field and gyro azimuth, used or not.
    previous: Option<(Vector2<f64>, f64)>,
    vertical: VerticalField,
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
    /// The last used window's residual, µT.
    last_residual: Option<Vector2<f64>>,
    /// Mean product of consecutive used windows' residuals (exponential,
    /// ~50 windows), µT²: how much of a window's error the next one shares.
    residual_lag_ms: f64,
}

impl WalkingCalibration {
    /// A fit starting from `prior` (the profile's calibration).
    pub fn new(settings: WalkingCalibrationSettings, prior: HorizontalCalibration) -> Self {
        let mut fit = Self {
            settings,
            prior,
            misalignment_prior: (0.0, 0.0),
            hypotheses: [None; HYPOTHESES],
            started: false,
            last: None,
            previous: None,
            vertical: VerticalField::default(),
            expected_horizontal_ut: None,
            expected_vertical_ut: None,
            windows: 0,
            refusals_in_a_row: 0,
            refused: 0,
            restarts: 0,
            roughness_ms: 0.0,
            residual_ms: 0.0,
            last_residual: None,
            residual_lag_ms: 0.0,
        };
        fit.restart();
        fit
    }

    /// The same fit learning, from the courses, the unit's misalignment
    /// against the walking direction too, with a prior of `sigma_rad`
    /// about zero (0: none, the courses' constant part is the compass's).
    pub fn with_misalignment_prior(mut self, sigma_rad: f64) -> Self {
        self.misalignment_prior.1 = if sigma_rad.is_finite() {
            sigma_rad.abs()
        } else {
            0.0
        };
        self.restart();
        self
    }

    /// Starts over from the prior.
    fn restart(&mut self) {
        let prior = self.prior_hypothesis();
        self.hypotheses = [None; HYPOTHESES];
        if let Some(first) = self.hypotheses.first_mut() {
            *first = Some(prior);
        }
        self.started = false;
        self.last = None;
        self.previous = None;
        self.vertical = VerticalField::default();
        self.windows = 0;
        self.refusals_in_a_row = 0;
        self.residual_ms = 0.0;
        self.last_residual = None;
        self.residual_lag_ms = 0.0;
    }

    fn prior_hypothesis(&self) -> Hypothesis {
        Hypothesis::prior(
            &self.prior,
            self.misalignment_prior,
            self.settings.hard_iron_prior_ut,
            self.settings.soft_iron_prior_pct / 100.0,
        )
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
    /// vertical field has beyond the World Magnetic Model's, once
    /// `min_windows` have been seen (0 until then, and without the model).
    /// The horizontal calibration cannot see it, and the field magnitude
    /// the disturbance detection judges by needs it.
    pub fn vertical_offset_ut(&self, min_windows: u32) -> f64 {
        match (
            self.vertical.mean_ut(min_windows),
            self.expected_vertical_ut,
        ) {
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

    /// Hypotheses of the mixture still in play (1 before the first window
    /// and once the walk has told them apart).
    pub fn hypotheses(&self) -> usize {
        self.alive().count()
    }

    /// RMS of the used windows' residuals, µT.
    pub fn residual_ut(&self) -> f64 {
        self.residual_ms.sqrt()
    }

    fn alive(&self) -> impl Iterator<Item = &Hypothesis> {
        self.hypotheses.iter().flatten()
    }

    /// The most likely hypothesis.
    fn best(&self) -> Option<&Hypothesis> {
        self.alive()
            .max_by(|a, b| a.log_weight.total_cmp(&b.log_weight))
    }

    /// The calibration the fit gives: the most likely hypothesis's.
    pub fn calibration(&self) -> HorizontalCalibration {
        self.best().map_or(self.prior, Hypothesis::calibration)
    }

    /// 1-sigma of the azimuth the calibration gives the raw field `raw`,
    /// rad: every hypothesis's own sigma and its distance from the most
    /// likely one's azimuth, by weight.
    pub fn azimuth_sigma(&self, raw: Horizontal) -> f64 {
        let Some(best) = self.best() else {
            return PI;
        };
        let (centre, _) = best.azimuth(raw);
        let (mut total, mut variance) = (0.0, 0.0);
        for h in self.alive() {
            let w = (h.log_weight - best.log_weight).exp();
            let (alpha, sigma) = h.azimuth(raw);
            variance += w * (sigma * sigma + wrap_pi(alpha - centre).powi(2));
            total += w;
        }
        if total > 0.0 {
            (variance / total).sqrt().min(PI)
        } else {
            PI
        }
    }

    /// The unit's misalignment against the walking direction the courses
    /// have taught and its 1-sigma, rad: the unit's magnetic azimuth less
    /// the course's (with the nominal mounting), as the compass sees it.
    /// The most likely hypothesis's, its sigma the mixture's; the prior
    /// before the first window.
    pub fn misalignment(&self) -> (f64, f64) {
        let Some(best) = self.best().filter(|_| self.started) else {
            return self.misalignment_prior;
        };
        let (centre, _) = best.misalignment();
        let (mut total, mut variance) = (0.0, 0.0);
        for h in self.alive() {
            let w = (h.log_weight - best.log_weight).exp();
            let (m, sigma) = h.misalignment();
            variance += w * (sigma * sigma + wrap_pi(m - centre).powi(2));
            total += w;
        }
        if total > 0.0 {
            (centre, (variance / total).sqrt())
        } else {
            self.misalignment_prior
        }
    }

    /// The largest azimuth sigma over every heading, rad: what "calibrated"
    /// is judged by.
    pub fn worst_sigma(&self) -> f64 {
        let Some(best) = self.best() else {
            return PI;
        };
        let radius = self
            .expected_horizontal_ut
            .unwrap_or_else(|| best.field().norm().max(1.0));
        (0..PROBE_HEADINGS)
            .map(|k| {
                let angle = TAU * k as f64 / PROBE_HEADINGS as f64;
                let u = Vector2::new(angle.cos(), angle.sin()) * radius;
                self.azimuth_sigma(best.raw_of(u))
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
            && wrap_pi(w.gyro_rad - g_before).abs() < 3f64.to_radians()
        {
            let change = (h - h_before).norm();
            self.roughness_ms += (0.5 * change * change - self.roughness_ms) / 50.0;
            if change > self.settings.steady_threshold_ut {
                return self.refuse(Refusal::Changed);
            }
        }
        if !self.vertical_agrees(w.vertical_ut) {
            return self.refuse(Refusal::Vertical);
        }
        let noise = self.noise_variance();
        if self.started {
            self.predict(w);
            if let Err(why) = self.update(h, w.gyro_rad, noise) {
                self.last = Some((w.t_ns, w.gyro_rad));
                return self.refuse(why);
            }
            if let Some(r) = self.best().map(|best| best.residual(h, w.gyro_rad)) {
                self.residual_ms += (r.norm_squared() - self.residual_ms) / 50.0;
                if let Some(before) = self.last_residual.replace(r) {
                    self.residual_lag_ms += (r.dot(&before) - self.residual_lag_ms) / 50.0;
                }
            }
        } else {
            self.start(h, w.gyro_rad, noise);
        }
        self.vertical.learn(w.vertical_ut);
        self.last = Some((w.t_ns, w.gyro_rad));
        self.windows = self.windows.saturating_add(1);
        self.refusals_in_a_row = 0;
        Learnt::Used
    }

    /// A window's vertical field while a calibration from a turn or a
    /// profile is in use: the horizontal fit waits, but the vertical hard
    /// iron, which neither knows, is still learnt (the disturbance
    /// detection judges the field's magnitude by it).
    pub fn observe_vertical(&mut self, w: &WindowField) {
        if !w.disturbed && w.vertical_ut.is_finite() && self.vertical_agrees(w.vertical_ut) {
            self.vertical.learn(w.vertical_ut);
        }
    }

    fn vertical_agrees(&self, vertical_ut: f64) -> bool {
        self.vertical
            .agrees(vertical_ut, self.settings.vertical_threshold_ut)
    }

    /// An absolute magnetic azimuth of the unit as a course sees it (the
    /// GNSS course with the nominal mounting yaw, less the declination) at
    /// gyro azimuth `gyro_rad`, with its 1-sigma: the direction of v less
    /// the misalignment. With the gyro and the field's magnitude it makes
    /// the hard iron observable on a straight walk, and it weighs the
    /// hypotheses at once. Refused like a window when no hypothesis
    /// explains it.
    pub fn observe_azimuth(&mut self, gyro_rad: f64, azimuth_rad: f64, sigma_rad: f64) -> Learnt {
        if !(self.started && gyro_rad.is_finite() && azimuth_rad.is_finite() && sigma_rad > 0.0) {
            return Learnt::Refused(Refusal::Invalid);
        }
        let r = sigma_rad * sigma_rad;
        let mut observed: [Option<ScalarInnovation>; HYPOTHESES] = [None; HYPOTHESES];
        for (slot, h) in observed.iter_mut().zip(&self.hypotheses) {
            *slot = h.and_then(|h| h.azimuth_innovation(gyro_rad, azimuth_rad, r));
        }
        let least = observed
            .iter()
            .flatten()
            .map(ScalarInnovation::chi2)
            .fold(f64::INFINITY, f64::min);
        if !least.is_finite() {
            return Learnt::Refused(Refusal::Invalid);
        }
        if !(least <= self.settings.gate_chi2) {
            return self.refuse(Refusal::Innovation);
        }
        let gate = self.settings.gate_chi2;
        for (slot, o) in self.hypotheses.iter_mut().zip(&observed) {
            if let (Some(h), Some(o)) = (slot.as_mut(), o) {
                if o.chi2() <= gate {
                    h.correct_scalar(o);
                }
                h.log_weight -= 0.5 * (o.chi2().min(gate) + o.s.ln());
            }
        }
        self.normalise();
        Learnt::Used
    }

    /// A window's noise variance per axis, µT²: the settings', or what the
    /// field shows when it is rougher (its change between windows without
    /// a turn, the used windows' residuals), the more so after each time
    /// the field stopped fitting: a field that is never quite clean
    /// teaches less, and says so. Consecutive windows whose residuals
    /// agree (the same street's field, the same building's) are not
    /// independent: with a lag-one correlation ρ a window teaches
    /// (1 − ρ)/(1 + ρ) of what it would alone, so its variance grows by the
    /// inverse.
    fn noise_variance(&self) -> f64 {
        let seen = self
            .settings
            .window_noise_ut
            .powi(2)
            .max(0.5 * self.residual_ms)
            .max(self.roughness_ms);
        let rho = if self.residual_ms > 0.0 {
            (self.residual_lag_ms / self.residual_ms).clamp(0.0, MAX_CORRELATION)
        } else {
            0.0
        };
        seen * (1.0 + rho) / (1.0 - rho) * f64::from(1 + self.restarts.min(9)).powi(2)
    }

    fn refuse(&mut self, why: Refusal) -> Learnt {
        self.refused += 1;
        if !self.started {
            return Learnt::Refused(why);
        }
        self.refusals_in_a_row += 1;
        if self.refusals_in_a_row >= self.settings.max_refusals {
            self.restarts += 1;
            // Not back to the profile's: the field stopped fitting, which
            // makes this calibration and misalignment doubtful (the prior's
            // sigma), not wrong.
            self.prior = self.calibration();
            self.misalignment_prior.0 = self.misalignment().0;
            self.restart();
            return Learnt::Restarted;
        }
        Learnt::Refused(why)
    }

    /// The first window, `h` at gyro azimuth `g`: one hypothesis per
    /// sector of the direction its calibrated field may have (one sector
    /// on the prior's own), its length the World Magnetic Model's
    /// horizontal intensity when known.
    fn start(&mut self, h: Vector2<f64>, g: f64, noise: f64) {
        let prior = self.prior_hypothesis();
        let seen = prior.calibrated(Horizontal {
            hx_ut: h.x,
            hy_ut: h.y,
        });
        let length = self
            .expected_horizontal_ut
            .unwrap_or_else(|| seen.norm())
            .max(1.0);
        let sector = TAU / HYPOTHESES as f64;
        let start = Start {
            noise,
            direction_sigma_rad: SECTOR_SIGMA * sector,
            magnitude_variance: self
                .expected_horizontal_ut
                .map(|e| (self.settings.field_sigma_pct / 100.0 * e).powi(2)),
            hard_iron_sigma_ut: self.settings.hard_iron_prior_ut,
        };
        let first = seen.y.atan2(seen.x);
        for (k, slot) in self.hypotheses.iter_mut().enumerate() {
            let angle = first + sector * k as f64;
            let u = Vector2::new(angle.cos(), angle.sin()) * length;
            *slot = Some(prior.started(h, g, u, &start));
        }
        self.normalise();
        self.started = true;
    }

    /// The gyro's drift since the last window, as noise on v's direction:
    /// its bias's, and its scale factor's over the turn since then (each
    /// window is a fix of v, like a compass fix for the bias filter).
    fn predict(&mut self, w: &WindowField) {
        let Some((t_last, g_last)) = self.last else {
            return;
        };
        let dt = w.t_ns.saturating_sub(t_last) as f64 * 1e-9;
        let turned = wrap_pi(w.gyro_rad - g_last);
        let drift = w.bias_sigma_radps.powi(2) * self.settings.bias_correlation_s * dt
            + (w.gyro_scale_sigma * turned).powi(2);
        for h in self.hypotheses.iter_mut().flatten() {
            h.predict(drift);
        }
    }

    /// One window against every hypothesis. Refused when none explains it
    /// (the innovation test); otherwise each one that explains it learns
    /// from it, and all are weighed by how well they predicted it (a
    /// refusal costs at most the test's bound, so one odd window does not
    /// end the right hypothesis).
    fn update(&mut self, h: Vector2<f64>, g: f64, noise: f64) -> Result<(), Refusal> {
        let mut predicted: [Option<WindowInnovation>; HYPOTHESES] = [None; HYPOTHESES];
        for (slot, hypothesis) in predicted.iter_mut().zip(&self.hypotheses) {
            *slot = hypothesis.and_then(|x| x.window_innovation(h, g, noise));
        }
        let least = predicted
            .iter()
            .flatten()
            .map(|i| i.chi2)
            .fold(f64::INFINITY, f64::min);
        let gate = self.settings.gate_chi2;
        if !least.is_finite() {
            return Err(Refusal::Invalid);
        }
        if !(least <= gate) {
            return Err(Refusal::Innovation);
        }
        for (slot, i) in self.hypotheses.iter_mut().zip(&predicted) {
            match (slot.as_mut(), i) {
                (Some(x), Some(i)) => {
                    if i.chi2 <= gate {
                        x.correct(i, noise);
                    }
                    x.log_weight -= 0.5 * (i.chi2.min(gate) + i.log_det);
                }
                (Some(_), None) => *slot = None,
                _ => {}
            }
        }
        self.normalise();
        Ok(())
    }

    /// The best hypothesis's weight becomes 1 (ln 0); the unlikely ones go.
    fn normalise(&mut self) {
        let best = self
            .alive()
            .map(|h| h.log_weight)
            .fold(f64::NEG_INFINITY, f64::max);
        for slot in &mut self.hypotheses {
            if let Some(h) = slot {
                h.log_weight -= best;
                if !(h.log_weight > DROP_LOG_WEIGHT) {
                    *slot = None;
                }
            }
        }
        if self.best().is_none() {
            self.restart();
        }
    }
}
