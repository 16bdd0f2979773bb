//! The exponential method, eqs. (3.14)-(3.19): an exponentially weighted
//! bias, φ* corrected by (1−α) of the drift, its error covariance
//! propagated exactly through the update.

use super::{AzimuthFix, BiasSettings, Prior, Track};
use crate::angles::wrap_two_pi;

/// Covariance of (azimuth error, bias error), (rad, rad/s).
type Covariance = [[f64; 2]; 2];

/// The exponential method's own state.
#[derive(Debug, Clone, Copy)]
pub(super) struct ExponentialBias {
    /// Covariance right after the last update, propagated exactly through
    /// (3.14)-(3.16).
    c: Covariance,
    /// Mean update interval (ΔT in 3.18/3.19), s.
    dt_update_s: f64,
}

impl ExponentialBias {
    pub(super) fn new(settings: &BiasSettings, prior: Prior) -> Self {
        Self {
            c: [
                [prior.azimuth_sigma_rad * prior.azimuth_sigma_rad, 0.0],
                [0.0, prior.bias_sigma_radps * prior.bias_sigma_radps],
            ],
            dt_update_s: settings.update_interval_s,
        }
    }

    pub(super) fn sigma_bias(&self) -> f64 {
        self.c[1][1].max(0.0).sqrt()
    }

    /// The covariance `tau` seconds (`m` samples, `dt_mean_s` apart when
    /// there are none) after the last update: e grows by −β·τ and the
    /// angular random walk.
    fn covariance_after(&self, tau: f64, m: f64, dt_mean_s: f64, sigma_rate: f64) -> Covariance {
        let [[c00, c01], [_, c11]] = self.c;
        let dt = if m > 0.0 { tau / m } else { dt_mean_s };
        [
            [
                c00 - 2.0 * tau * c01 + tau * tau * c11 + m * dt * dt * sigma_rate.powi(2),
                c01 - tau * c11,
            ],
            [c01 - tau * c11, c11],
        ]
    }

    /// σ(φ*), rad, `m` samples of `dt_s` after the last update.
    pub(super) fn sigma_azimuth(&self, m: f64, dt_s: f64, sigma_rate: f64) -> f64 {
        self.covariance_after(m * dt_s, m, dt_s, sigma_rate)[0][0]
            .max(0.0)
            .sqrt()
    }

    /// The bias initialised to `sigma_bias0_radps`.
    pub(super) fn initialise_bias(&mut self, sigma_bias0_radps: f64) {
        self.c[1][1] = sigma_bias0_radps * sigma_bias0_radps;
        self.c[0][1] = 0.0;
        self.c[1][0] = 0.0;
    }

    /// The bias observed, weighted by `weight`, now known to `sigma_bias0_radps`.
    pub(super) fn observe_bias(&mut self, weight: f64, sigma_bias0_radps: f64) {
        self.c[1][1] = sigma_bias0_radps * sigma_bias0_radps;
        self.c[0][1] *= 1.0 - weight;
        self.c[1][0] = self.c[0][1];
    }

    pub(super) fn align(&mut self, fix: &AzimuthFix) {
        self.c[0][0] = fix.sigma_rad * fix.sigma_rad;
        self.c[0][1] = 0.0;
        self.c[1][0] = 0.0;
    }

    /// (3.14): b* = (1−α)·b_{j+1} + α·b*_j with b_{j+1} = b*_j + Δb; (3.16):
    /// φ* corrected by (1−α) of the drift. The covariance by the law of
    /// variance propagation through (3.14) and (3.16): e⁺ = α·e⁻ + (1−α)·n,
    /// β⁺ = β + (1−α)(e⁻ − n)/ΔT, with e⁻ the azimuth error before the
    /// update and n the fix error.
    pub(super) fn update(
        &mut self,
        settings: &BiasSettings,
        track: &mut Track,
        fix: &AzimuthFix,
        innovation: f64,
        interval: f64,
        sigma_rate: f64,
    ) {
        let alpha = settings.exponential_alpha;
        let delta_b = -innovation / interval;
        let [[c00, c01], [_, c11]] = self.covariance_after(
            interval,
            track.samples_since_update,
            track.dt_mean_s,
            sigma_rate,
        );
        let a = (1.0 - alpha) / interval;
        let (h0, h1) = (1.0 - alpha, -(1.0 - alpha) / interval);
        let r = fix.sigma_rad * fix.sigma_rad;
        let n01 = alpha * (a * c00 + c01) + h0 * h1 * r;
        self.c = [
            [alpha * alpha * c00 + h0 * h0 * r, n01],
            [n01, a * a * c00 + 2.0 * a * c01 + c11 + h1 * h1 * r],
        ];
        track.bias_radps += (1.0 - alpha) * delta_b;
        track.azimuth_rad = wrap_two_pi(track.azimuth_rad + (1.0 - alpha) * innovation);
        track.updates = track.updates.saturating_add(1);
        self.dt_update_s = if track.updates == 1 {
            interval
        } else {
            0.7 * self.dt_update_s + 0.3 * interval
        };
    }
}
