//! The step-indexed Kalman filter, eq. (3.20), on (φ, o, w, d): the gyro
//! azimuth, the bias's turn-on offset (held), its first-order Gauss-Markov
//! wander, and the compass deviation (see the parent module).

use super::{AzimuthFix, BiasSettings, Prior, Source, Track, wander_variance};
use crate::angles::wrap_two_pi;
use nalgebra::{Matrix4, RowVector4, Vector4};

/// Innovations of the consecutive gated-out fixes.
#[derive(Debug, Clone, Copy, Default)]
struct Rejections {
    count: u32,
    low_rad: f64,
    high_rad: f64,
}

/// The Kalman filter's own state.
#[derive(Debug, Clone, Copy)]
pub(super) struct KalmanBias {
    /// The wander w, rad/s (the bias b is o + w).
    wander_radps: f64,
    /// The compass deviation d (compass = φ + d + noise), rad.
    pub(super) deviation_rad: f64,
    /// Covariance of (φ, o, w, d) (rad, rad/s, rad/s, rad); `m23` is row 2,
    /// column 3 (nalgebra's names).
    pub(super) p: Matrix4<f64>,
    /// Yaw turned (raw rate less bias) since the last prediction, rad.
    turned_rad: f64,
    /// Yaw turned since the last fix, rad, and the most it was away from
    /// where it was then: the gyro's scale-factor error is its share of
    /// the net turn (one error over a turn bridged without a fix, not an
    /// independent one per step), at most of the widest.
    turned_since_fix_rad: f64,
    widest_since_fix_rad: f64,
    rejected: Rejections,
    /// Sigma of the compass deviation, rad: the part of a fix's error that
    /// the next fix shares (the stationary sigma of the deviation state).
    systematic_rad: f64,
}

impl KalmanBias {
    pub(super) fn new(settings: &BiasSettings, prior: Prior) -> Self {
        Self {
            wander_radps: 0.0,
            deviation_rad: 0.0,
            p: Matrix4::from_diagonal(&Vector4::new(
                prior.azimuth_sigma_rad * prior.azimuth_sigma_rad,
                prior.bias_sigma_radps * prior.bias_sigma_radps,
                wander_variance(settings),
                0.0,
            )),
            turned_rad: 0.0,
            turned_since_fix_rad: 0.0,
            widest_since_fix_rad: 0.0,
            rejected: Rejections::default(),
            systematic_rad: 0.0,
        }
    }

    /// A fix: the turn before it no longer counts.
    fn forget_turn(&mut self) {
        self.turned_since_fix_rad = 0.0;
        self.widest_since_fix_rad = 0.0;
    }

    pub(super) fn set_systematic_sigma(&mut self, sigma_rad: f64) {
        self.systematic_rad = sigma_rad;
    }

    /// σ(o + w), rad/s.
    pub(super) fn sigma_bias(&self) -> f64 {
        (self.p.m22 + 2.0 * self.p.m23 + self.p.m33).max(0.0).sqrt()
    }

    /// σ(φ*), rad: the covariance holds the deviation it could not tell
    /// from the azimuth.
    pub(super) fn sigma_azimuth(&self) -> f64 {
        self.p.m11.max(0.0).sqrt()
    }

    /// The sum o + w is known to σ, its split not: Var(o) = σ² + σ_w²,
    /// Cov(o, w) = −σ_w², Var(w) = σ_w².
    pub(super) fn initialise_bias(&mut self, settings: &BiasSettings, sigma_bias0_radps: f64) {
        self.wander_radps = 0.0;
        let (b, w) = (sigma_bias0_radps.powi(2), wander_variance(settings));
        for k in [1, 2] {
            self.p.fill_row(k, 0.0);
            self.p.fill_column(k, 0.0);
        }
        self.p.m22 = b + w;
        self.p.m23 = -w;
        self.p.m32 = -w;
        self.p.m33 = w;
    }

    /// A direct measurement of the bias state, variance `r`.
    pub(super) fn observe_bias(&mut self, track: &mut Track, bias_radps: f64, r: f64) {
        let innovation = bias_radps - track.bias_radps;
        let h = RowVector4::new(0.0, 1.0, 1.0, 0.0);
        let k = self.gain(&h, r);
        self.correct(track, &h, &k, innovation, r);
    }

    /// Errors of (φ, d) after φ := φ + d + n and d := 0: (d + n, −d).
    pub(super) fn align(&mut self, fix: &AzimuthFix) {
        let d = self.systematic_rad * self.systematic_rad;
        self.deviation_rad = 0.0;
        self.forget_turn();
        for k in [0, 3] {
            self.p.fill_row(k, 0.0);
            self.p.fill_column(k, 0.0);
        }
        self.p.m11 = fix.sigma_rad * fix.sigma_rad + d;
        self.p.m14 = -d;
        self.p.m41 = -d;
        self.p.m44 = d;
    }

    /// One rate sample of `dt_s` turned by `turn_rad`: its angular random walk.
    pub(super) fn propagate(&mut self, turn_rad: f64, dt_s: f64, sigma_rate: f64) {
        self.turned_rad += turn_rad;
        self.p.m11 += dt_s * dt_s * sigma_rate.powi(2);
    }

    /// A block of `samples` rate samples over `seconds` turned by `turn_rad`.
    pub(super) fn propagate_block(
        &mut self,
        turn_rad: f64,
        seconds: f64,
        samples: f64,
        sigma_rate: f64,
    ) {
        self.turned_rad += turn_rad;
        if samples > 0.0 {
            let dt = seconds / samples;
            self.p.m11 += samples * dt * dt * sigma_rate.powi(2);
        }
    }

    /// Prediction over one step of `step_s` seconds (k → k+1 in (3.20)):
    /// φ turns by −(o + w)·T, the offset holds, the wander decays by e^{−βT}
    /// and the deviation by ρ = e^{−T/τ_d − |Δψ|/ψ_d} (the time and the net
    /// turn of the step). Q: q·T·[[1, a], [a, ·]] on (φ, w) as in (3.20), at
    /// least the noise floor on the azimuth, the wander's σ_w²(1 − e^{−2βT})
    /// and the deviation's σ_d²(1 − ρ²); on the azimuth, what the step adds
    /// to the scale factor's error over the turn since the last fix.
    pub(super) fn predict_step(&mut self, settings: &BiasSettings, track: &mut Track, step_s: f64) {
        let turned = core::mem::take(&mut self.turned_rad);
        self.turned_since_fix_rad += turned;
        if !(step_s > 0.0) {
            return;
        }
        let t = step_s.min(5.0);
        let decay = (-t / settings.kalman_correlation_time_s).exp();
        let rho = (-t / settings.kalman_deviation_correlation_s
            - turned.abs() / settings.kalman_deviation_turn_deg.to_radians())
        .exp();
        #[rustfmt::skip]
        let phi = Matrix4::new(
            1.0, -t,  -t,    0.0,
            0.0, 1.0, 0.0,   0.0,
            0.0, 0.0, decay, 0.0,
            0.0, 0.0, 0.0,   rho,
        );
        track.bias_radps -= (1.0 - decay) * self.wander_radps;
        self.wander_radps *= decay;
        self.deviation_rad *= rho;
        let q = settings
            .kalman_driving_noise_deg2ps
            .to_radians()
            .to_radians()
            * t;
        let a = settings.kalman_a;
        let floor = settings.kalman_noise_floor_deg2.to_radians().to_radians();
        let w = wander_variance(settings) * (1.0 - decay * decay);
        let d = self.systematic_rad.powi(2) * (1.0 - rho * rho);
        // A turn back takes some of the error back; not modelled (no state
        // holds the scale factor), so it adds nothing.
        let widest = self
            .widest_since_fix_rad
            .max(self.turned_since_fix_rad.abs());
        let scale = (settings.gyro_scale_pct / 100.0).powi(2)
            * (widest.powi(2) - self.widest_since_fix_rad.powi(2));
        self.widest_since_fix_rad = widest;
        #[rustfmt::skip]
        let noise = Matrix4::new(
            q.max(floor) + scale, 0.0, a * q, 0.0,
            0.0,          0.0, 0.0,   0.0,
            a * q,        0.0, w,     0.0,
            0.0,          0.0, 0.0,   d,
        );
        self.p = phi * self.p * phi.transpose() + noise;
    }

    /// An update whenever the innovation stays within the threshold (4°,
    /// paper) or 3 innovation sigmas, whichever is larger: while the bias
    /// is unknown and the predicted sigma large, every fix counts (the
    /// paper's frequent early updates); a fix 3 sigmas off is a disturbance
    /// the detection missed and is left out. After enough consistent
    /// refusals the filter, not the compass, is taken to have drifted (or
    /// started wrong): the fix is accepted, with the disagreement as its
    /// own uncertainty. True when the fix is to be taken.
    pub(super) fn admits(
        &mut self,
        settings: &BiasSettings,
        fix: &AzimuthFix,
        innovation: f64,
        source: Source,
    ) -> bool {
        let threshold = settings.kalman_update_threshold_deg.to_radians();
        let s = self.innovation_variance(&source.h(), fix.sigma_rad.powi(2));
        let gate = threshold.max(3.0 * s.sqrt());
        let Rejections {
            count,
            low_rad: low,
            high_rad: high,
        } = self.rejected;
        let consistent = settings.kalman_max_rejections > 0
            && count >= settings.kalman_max_rejections
            && innovation.max(high) - innovation.min(low) < 6f64.to_radians();
        if consistent {
            self.p.m11 += innovation * innovation;
        }
        if innovation.abs() <= gate || consistent {
            self.rejected = Rejections::default();
            true
        } else {
            self.rejected = if count == 0 {
                Rejections {
                    count: 1,
                    low_rad: innovation,
                    high_rad: innovation,
                }
            } else {
                Rejections {
                    count: count + 1,
                    low_rad: low.min(innovation),
                    high_rad: high.max(innovation),
                }
            };
            false
        }
    }

    /// The gate of an azimuth-only update at rest; true when the fix is to
    /// be taken.
    pub(super) fn admits_at_rest(
        &self,
        settings: &BiasSettings,
        fix: &AzimuthFix,
        innovation: f64,
    ) -> bool {
        let r = fix.sigma_rad * fix.sigma_rad;
        let h = Source::Compass.h();
        let threshold = settings.kalman_update_threshold_deg.to_radians();
        let gate = threshold.max(3.0 * self.innovation_variance(&h, r).sqrt());
        !(innovation.abs() > gate && self.sigma_azimuth() <= threshold)
    }

    /// Corrects φ* (and the deviation) alone.
    pub(super) fn update_azimuth(&mut self, track: &mut Track, fix: &AzimuthFix, innovation: f64) {
        let r = fix.sigma_rad * fix.sigma_rad;
        let h = Source::Compass.h();
        let mut k = self.gain(&h, r);
        k.y = 0.0;
        k.z = 0.0;
        self.correct(track, &h, &k, innovation, r);
        self.forget_turn();
    }

    /// The full update with a fix from `source`.
    pub(super) fn update(
        &mut self,
        track: &mut Track,
        fix: &AzimuthFix,
        innovation: f64,
        source: Source,
    ) {
        let r = fix.sigma_rad * fix.sigma_rad;
        let h = source.h();
        let k = self.gain(&h, r);
        self.correct(track, &h, &k, innovation, r);
        self.forget_turn();
        track.updates = track.updates.saturating_add(1);
    }

    /// H P Hᵀ + r.
    fn innovation_variance(&self, h: &RowVector4<f64>, r: f64) -> f64 {
        (h * self.p).dot(h) + r
    }

    /// The Kalman gain P Hᵀ / (H P Hᵀ + r).
    fn gain(&self, h: &RowVector4<f64>, r: f64) -> Vector4<f64> {
        self.p * h.transpose() / self.innovation_variance(h, r)
    }

    /// Applies gain `k` to `innovation`; Joseph form, which keeps P
    /// symmetric and positive for any gain (also one with a state held).
    fn correct(
        &mut self,
        track: &mut Track,
        h: &RowVector4<f64>,
        k: &Vector4<f64>,
        innovation: f64,
        r: f64,
    ) {
        track.azimuth_rad = wrap_two_pi(track.azimuth_rad + k.x * innovation);
        track.bias_radps += (k.y + k.z) * innovation;
        self.wander_radps += k.z * innovation;
        self.deviation_rad += k.w * innovation;
        let a = Matrix4::identity() - k * h;
        let p = a * self.p * a.transpose() + k * k.transpose() * r;
        self.p = (p + p.transpose()) * 0.5;
    }
}
