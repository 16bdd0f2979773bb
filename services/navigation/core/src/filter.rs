//! The horizontal position filter: a Kalman filter advanced per step (the
//! factual approach) and updated by GNSS fixes.
//!
//! State: east, north (m), the step model's scale (1 = the model as is),
//! the azimuth error of walk (rad), and the two components of the GNSS
//! receiver's slowly varying error (m). The azimuth and the GNSS errors
//! are first-order Gauss-Markov: a compass deviation or an undetected
//! disturbance persists over many steps, and a receiver's error over tens
//! of seconds, so neither averages out step by step or fix by fix. Their
//! stationary variances follow what the heading (σ of each step) and the
//! receiver (hacc of each fix) report.

#![allow(
    clippy::indexing_slicing,
    reason = "every index is one of the state constants below, < 6, into 6-state types"
)]

use nalgebra::{SMatrix, SVector};

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;
type M26 = SMatrix<f64, 2, 6>;
type M2 = SMatrix<f64, 2, 2>;

/// Index of east in the state.
const E: usize = 0;
/// Index of north.
const N: usize = 1;
/// Index of the step scale.
const SCALE: usize = 2;
/// Index of the azimuth error.
const AZ: usize = 3;
/// Index of the GNSS east error.
const BE: usize = 4;
/// Index of the GNSS north error.
const BN: usize = 5;

/// A turn this large decorrelates the azimuth error (by cos of the turn), rad (30°).
const TURN_DECORRELATION_RAD: f64 = 0.523_598_775_598_298_8;

/// Outcome of a position measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Update {
    /// Fused; the squared Mahalanobis distance of the innovation.
    Accepted(f64),
    /// Rejected by the gate; its squared Mahalanobis distance.
    Rejected(f64),
}

/// A share per horizontal axis (0..1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisShare {
    /// East.
    pub east: f64,
    /// North.
    pub north: f64,
}

/// The horizontal filter.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionFilter {
    x: V6,
    p: M6,
    /// Stationary variance of the azimuth error: the heading's σ², or the
    /// doubt the fixes cast on it when larger.
    azimuth_level: f64,
    /// The heading's σ² on the last step.
    heading_var: f64,
    /// The variance the fixes doubt the heading with (0: none).
    heading_doubt: f64,
    /// Stationary variance of the GNSS error per axis.
    gnss_level: f64,
    /// Azimuth at which the azimuth error last decorrelated by turning.
    turn_reference_rad: Option<f64>,
    /// Of a displacement made before the last accepted fix, the share per
    /// axis (east, north) that fix left in the position: 1 − K.
    kept_by_last_fix: AxisShare,
}

impl PositionFilter {
    /// At the origin, the scale known to `scale_sigma` (fraction).
    pub fn new(scale_sigma: f64) -> Self {
        let mut x = V6::zeros();
        x[SCALE] = 1.0;
        let mut p = M6::zeros();
        p[(SCALE, SCALE)] = scale_sigma * scale_sigma;
        Self {
            x,
            p,
            azimuth_level: 0.0,
            heading_var: 0.0,
            heading_doubt: 0.0,
            gnss_level: 0.0,
            turn_reference_rad: None,
            kept_by_last_fix: AxisShare {
                east: 1.0,
                north: 1.0,
            },
        }
    }

    /// Of a displacement made before the last accepted fix, the share per
    /// axis (east, north) that the fix left in the position (1 − K; 0: the
    /// fix placed the position, 1: it did not move it).
    pub fn kept_by_last_fix(&self) -> AxisShare {
        self.kept_by_last_fix
    }

    /// East, north, m.
    pub fn position(&self) -> (f64, f64) {
        (self.x[E], self.x[N])
    }

    /// Variances east, north and their covariance, m².
    pub fn position_covariance(&self) -> (f64, f64, f64) {
        (self.p[(E, E)], self.p[(N, N)], self.p[(E, N)])
    }

    /// Step scale and its 1-sigma.
    pub fn scale(&self) -> (f64, f64) {
        (self.x[SCALE], self.p[(SCALE, SCALE)].max(0.0).sqrt())
    }

    /// Estimated azimuth error (to add to the heading's azimuth) and its 1-sigma, rad.
    pub fn azimuth_correction(&self) -> (f64, f64) {
        (self.x[AZ], self.p[(AZ, AZ)].max(0.0).sqrt())
    }

    fn symmetrise(&mut self) {
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    /// Multiplies state `i`, and its covariances with the others, by `f`.
    fn scale_state(&mut self, i: usize, f: f64) {
        self.x[i] *= f;
        for k in (0..6).filter(|&k| k != i) {
            self.p[(i, k)] *= f;
            self.p[(k, i)] *= f;
        }
    }

    /// Gauss-Markov decay of state `i` by `phi` towards the stationary
    /// variance `level`.
    fn decay(&mut self, i: usize, phi: f64, level: f64) {
        self.scale_state(i, phi);
        self.p[(i, i)] = phi * phi * self.p[(i, i)] + (1.0 - phi * phi) * level;
    }

    /// Brings the variance of state `i` to a new stationary `level`: a
    /// larger one adds fresh error, a smaller one means the source is
    /// better now and its old error is partly gone.
    fn relevel(&mut self, i: usize, level: f64) {
        let var = self.p[(i, i)];
        if level < var && var > 0.0 {
            self.scale_state(i, (level / var).sqrt());
        }
        self.p[(i, i)] = level;
    }

    /// Time passes: `dt_s` since the previous event. The azimuth error
    /// decorrelates with `azimuth_tau_s`, the GNSS error with `gnss_tau_s`.
    pub fn elapse(&mut self, dt_s: f64, azimuth_tau_s: f64, gnss_tau_s: f64) {
        if !(dt_s > 0.0) || !dt_s.is_finite() {
            return;
        }
        let phi_a = (-dt_s / azimuth_tau_s).exp();
        let phi_g = (-dt_s / gnss_tau_s).exp();
        self.decay(AZ, phi_a, self.azimuth_level);
        self.decay(BE, phi_g, self.gnss_level);
        self.decay(BN, phi_g, self.gnss_level);
        self.symmetrise();
    }

    /// The receiver's slowly varying error decorrelates over
    /// `correlation_m` of distance: `distance_m` walked since the last call.
    pub fn walked(&mut self, distance_m: f64, correlation_m: f64) {
        if !(distance_m > 0.0 && correlation_m > 0.0) {
            return;
        }
        let phi = (-distance_m / correlation_m).exp();
        self.decay(BE, phi, self.gnss_level);
        self.decay(BN, phi, self.gnss_level);
        self.symmetrise();
    }

    /// A step of modelled length `length_m` along the measured azimuth
    /// `azimuth_rad` whose 1-sigma is `sigma_azimuth_rad`; the random part
    /// of its length has 1-sigma `random_sigma` (fraction). Returns the
    /// step's length after scale and the azimuth used.
    ///
    /// The azimuth error's variance follows the heading's σ, or the doubt
    /// the fixes cast on it ([`Self::doubt_heading`]). The doubt comes from
    /// the heading's own path against the fixes, not from this state:
    /// learning the level from the state feeds back on itself (a larger
    /// level lets fix noise into the state, whose square raises the level).
    pub fn step(
        &mut self,
        length_m: f64,
        azimuth_rad: f64,
        sigma_azimuth_rad: f64,
        random_sigma: f64,
    ) -> (f64, f64) {
        // A compass deviation depends on the azimuth: after a turn of Δ the
        // error keeps a correlation of cos Δ with the one before.
        let reference = *self.turn_reference_rad.get_or_insert(azimuth_rad);
        let turned = (azimuth_rad - reference + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        if turned.abs() >= TURN_DECORRELATION_RAD {
            self.decay(AZ, turned.cos().max(0.0), self.azimuth_level);
            self.turn_reference_rad = Some(azimuth_rad);
        }
        self.heading_var = sigma_azimuth_rad * sigma_azimuth_rad;
        self.follow_azimuth_level();
        let alpha = azimuth_rad + self.x[AZ];
        let (s, c) = alpha.sin_cos();
        let length = self.x[SCALE] * length_m;
        self.x[E] += length * s;
        self.x[N] += length * c;
        let mut f = M6::identity();
        f[(E, SCALE)] = length_m * s;
        f[(N, SCALE)] = length_m * c;
        f[(E, AZ)] = length * c;
        f[(N, AZ)] = -length * s;
        let q = (random_sigma * length).powi(2);
        self.p = f * self.p * f.transpose();
        self.p[(E, E)] += q * s * s;
        self.p[(N, N)] += q * c * c;
        self.p[(E, N)] += q * s * c;
        self.p[(N, E)] += q * s * c;
        self.symmetrise();
        (length, alpha)
    }

    /// The fixes doubt the heading: its error has the variance
    /// `variance_rad2` where the heading's σ says less (0: believed). The
    /// azimuth error's level follows at once, so the fix that raised the
    /// doubt can already correct it.
    pub fn doubt_heading(&mut self, variance_rad2: f64) {
        self.heading_doubt = if variance_rad2.is_finite() {
            variance_rad2.max(0.0)
        } else {
            0.0
        };
        self.follow_azimuth_level();
    }

    /// The azimuth error's stationary variance follows the heading's σ²
    /// and the doubt on it, whichever is larger.
    fn follow_azimuth_level(&mut self) {
        let level = self.heading_var.max(self.heading_doubt);
        if (level - self.azimuth_level).abs() > 1e-15 {
            self.azimuth_level = level;
            self.relevel(AZ, level);
        }
    }

    /// A GNSS position `z` (east, north, m) whose error has 1-sigma
    /// `correlated_sigma_m` per axis in its slowly varying part and
    /// `white_sigma_m` in its white part; rejected when the squared
    /// Mahalanobis distance of the innovation exceeds `gate_chi2`.
    pub fn gnss(
        &mut self,
        z: (f64, f64),
        correlated_sigma_m: f64,
        white_sigma_m: f64,
        gate_chi2: f64,
    ) -> Update {
        let level = correlated_sigma_m * correlated_sigma_m;
        if level > self.gnss_level {
            // New error sources (a worse sky): the error may be larger now.
            let add = level - self.gnss_level;
            self.p[(BE, BE)] += add;
            self.p[(BN, BN)] += add;
        }
        self.gnss_level = level;
        let mut h = M26::zeros();
        h[(0, E)] = 1.0;
        h[(1, N)] = 1.0;
        h[(0, BE)] = 1.0;
        h[(1, BN)] = 1.0;
        let r = M2::identity() * (white_sigma_m * white_sigma_m);
        let y = SVector::<f64, 2>::new(z.0, z.1) - h * self.x;
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            return Update::Rejected(f64::INFINITY);
        };
        let d2 = y.dot(&(s_inv * y));
        if !d2.is_finite() || d2 > gate_chi2 {
            return Update::Rejected(d2);
        }
        let k = self.p * h.transpose() * s_inv;
        self.kept_by_last_fix = AxisShare {
            east: (1.0 - k[(E, 0)]).clamp(0.0, 1.0),
            north: (1.0 - k[(N, 1)]).clamp(0.0, 1.0),
        };
        self.x += k * y;
        let i_kh = M6::identity() - k * h;
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        self.symmetrise();
        Update::Accepted(d2)
    }

    /// How far the scale has moved from its prior `(mean, sigma)`, as a
    /// χ²(1) statistic: were the model right, the estimate's departure from
    /// the prior would have the variance the fixes took off it (σ0² − σ²).
    /// None while they have taught almost nothing (a tenth of σ0²).
    pub fn scale_departure(&self, prior: (f64, f64)) -> Option<f64> {
        let (scale, sigma) = self.scale();
        let taught = prior.1 * prior.1 - sigma * sigma;
        (taught > 0.1 * prior.1 * prior.1).then(|| (scale - prior.0).powi(2) / taught)
    }

    /// Back to the prior scale `(mean, sigma)`, uncorrelated with the rest:
    /// what the fixes taught of it is dropped.
    pub fn reset_scale(&mut self, prior: (f64, f64)) {
        self.forget(&[SCALE], prior.1 * prior.1);
        self.x[SCALE] = prior.0;
        self.p[(SCALE, SCALE)] = prior.1 * prior.1;
    }

    /// Forgets the position (after fixes kept disagreeing with it): its
    /// variance becomes at least `variance_m2` per axis, uncorrelated.
    pub fn inflate_position(&mut self, variance_m2: f64) {
        self.forget(&[E, N], variance_m2);
    }

    /// Forgets what the filter knew of the receiver's slowly varying error:
    /// its variance becomes at least `variance_m2` per axis, uncorrelated
    /// with the rest (the position keeps its own).
    pub fn inflate_gnss_error(&mut self, variance_m2: f64) {
        self.forget(&[BE, BN], variance_m2);
    }

    /// States `states` become uncorrelated with everything, each with a
    /// variance of at least `variance_m2`.
    fn forget(&mut self, states: &[usize], variance_m2: f64) {
        for &i in states {
            let var = self.p[(i, i)].max(variance_m2);
            for k in 0..6 {
                self.p[(i, k)] = 0.0;
                self.p[(k, i)] = 0.0;
            }
            self.p[(i, i)] = var;
        }
    }

    /// Restarts at position `(east, north)` with variances `var_m2`, the
    /// scale known as `(scale, sigma)`; nothing else correlated.
    pub fn resume(&mut self, position: (f64, f64), var_m2: (f64, f64), scale: (f64, f64)) {
        self.x = V6::zeros();
        self.x[E] = position.0;
        self.x[N] = position.1;
        self.x[SCALE] = scale.0;
        self.p = M6::zeros();
        self.p[(E, E)] = var_m2.0;
        self.p[(N, N)] = var_m2.1;
        self.p[(SCALE, SCALE)] = scale.1.max(0.0).powi(2);
        self.p[(BE, BE)] = self.gnss_level;
        self.p[(BN, BN)] = self.gnss_level;
        self.turn_reference_rad = None;
    }

    /// Moves the origin: adds `(de, dn)` to the position (a reference
    /// point set from the first fix) with `variance_m2` more per axis.
    pub fn shift(&mut self, de: f64, dn: f64, variance_m2: f64) {
        self.x[E] += de;
        self.x[N] += dn;
        self.p[(E, E)] += variance_m2;
        self.p[(N, N)] += variance_m2;
    }

    /// All variances are finite and non-negative (a guard against a
    /// corrupted state; the navigator resets the filter otherwise).
    pub fn is_healthy(&self) -> bool {
        self.x.iter().all(|v| v.is_finite())
            && self.p.iter().all(|v| v.is_finite())
            && self.p.diagonal().iter().all(|&v| v >= 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn independent_azimuth_errors_grow_with_the_root_of_the_steps() {
        // With a correlation time far below the step interval every step's
        // azimuth error is new: 100 steps of 0.75 m north, 3° each.
        let mut f = PositionFilter::new(1e-9);
        for _ in 0..100 {
            f.elapse(0.5, 1e-6, 30.0);
            f.step(0.75, 0.0, 3f64.to_radians(), 0.0);
        }
        let (ve, _, _) = f.position_covariance();
        assert_abs_diff_eq!(ve.sqrt(), 10.0 * 0.75 * 3f64.to_radians(), epsilon = 1e-6);
    }

    #[test]
    fn a_persistent_azimuth_error_grows_with_the_steps() {
        let mut f = PositionFilter::new(1e-9);
        for _ in 0..100 {
            f.elapse(0.5, 1e9, 30.0);
            f.step(0.75, 0.0, 3f64.to_radians(), 0.0);
        }
        let (ve, _, _) = f.position_covariance();
        assert_abs_diff_eq!(ve.sqrt(), 100.0 * 0.75 * 3f64.to_radians(), epsilon = 1e-3);
    }

    #[test]
    fn a_scale_error_grows_along_the_track_and_cancels_on_the_way_back() {
        let mut f = PositionFilter::new(0.05);
        for _ in 0..100 {
            f.step(1.0, 0.0, 0.0, 0.0);
        }
        let (_, vn, _) = f.position_covariance();
        assert_abs_diff_eq!(vn.sqrt(), 5.0, epsilon = 1e-9);
        for _ in 0..100 {
            f.step(1.0, std::f64::consts::PI, 0.0, 0.0);
        }
        let (_, vn, _) = f.position_covariance();
        assert!(vn.sqrt() < 1e-6, "{}", vn.sqrt());
    }

    #[test]
    fn a_fix_pulls_the_position_and_shrinks_its_sigma() {
        let mut f = PositionFilter::new(0.05);
        for _ in 0..200 {
            f.elapse(0.5, 60.0, 30.0);
            f.step(0.75, 0.0, 3f64.to_radians(), 0.05);
        }
        let before = f.position_covariance();
        let (_, n0) = f.position();
        let result = f.gnss((0.0, n0 + 3.0), 1.4, 0.35, 16.0);
        assert!(matches!(result, Update::Accepted(_)), "{result:?}");
        let after = f.position_covariance();
        assert!(after.0 < before.0 && after.1 < before.1);
        assert!(f.position().1 > n0);
        // A fix 500 m away is an outlier.
        let far = f.gnss((500.0, n0), 1.4, 0.35, 16.0);
        assert!(matches!(far, Update::Rejected(_)), "{far:?}");
        assert!(f.is_healthy());
    }

    #[test]
    fn gnss_recovers_the_step_scale() {
        // The walker's steps are 10 % longer than the model says.
        let mut f = PositionFilter::new(0.08);
        let mut truth = 0.0;
        for k in 0..600 {
            f.elapse(0.55, 60.0, 30.0);
            f.step(0.7, 0.0, 2f64.to_radians(), 0.03);
            truth += 0.77;
            if k % 2 == 0 {
                f.gnss((0.0, truth), 0.2, 0.3, 16.0);
            }
        }
        let (scale, sigma) = f.scale();
        assert!((scale - 1.1).abs() < 0.01, "{scale} ± {sigma}");
        assert!(sigma < 0.01);
    }
}
