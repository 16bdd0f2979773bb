//! The unweighted method, eqs. (3.6)-(3.13): the compass taken as true at
//! each update, the drift since the last one read as the bias change.

use super::{AzimuthFix, Prior, Track, unweighted_azimuth_variance, unweighted_bias_variance};
use crate::angles::wrap_two_pi;

/// The unweighted method's own state.
#[derive(Debug, Clone, Copy)]
pub(super) struct UnweightedBias {
    /// Sigma of the bias right after initialisation or the last update, rad/s.
    sigma_bias0_radps: f64,
    /// Sigma of the measurement of the last update, rad.
    sigma_last_fix_rad: f64,
}

impl UnweightedBias {
    pub(super) fn new(prior: Prior) -> Self {
        Self {
            sigma_bias0_radps: prior.bias_sigma_radps,
            sigma_last_fix_rad: prior.azimuth_sigma_rad,
        }
    }

    /// σ(b), rad/s: eq. (3.12) at the last update.
    pub(super) fn sigma_bias(&self) -> f64 {
        self.sigma_bias0_radps
    }

    /// σ(φ*), rad: eq. (3.13), `m` samples of `dt_s` after the last update,
    /// from the last fix's whole sigma.
    pub(super) fn sigma_azimuth(&self, m: f64, dt_s: f64, sigma_rate: f64) -> f64 {
        unweighted_azimuth_variance(
            self.sigma_last_fix_rad,
            m,
            dt_s,
            sigma_rate,
            self.sigma_bias0_radps,
        )
        .sqrt()
    }

    /// The bias is now known to `sigma_radps` (initialised or observed).
    pub(super) fn set_bias_sigma(&mut self, sigma_radps: f64) {
        self.sigma_bias0_radps = sigma_radps;
    }

    pub(super) fn align(&mut self, fix: &AzimuthFix) {
        self.sigma_last_fix_rad = fix.sigma_rad;
    }

    /// (3.8): the drift accumulated since the last update is the mean bias
    /// change times ΔT; (3.9): φ* back onto the compass.
    pub(super) fn update(
        &mut self,
        track: &mut Track,
        fix: &AzimuthFix,
        innovation: f64,
        interval: f64,
        sigma_rate: f64,
    ) {
        let delta_b = -innovation / interval;
        track.bias_radps += delta_b;
        self.sigma_bias0_radps = unweighted_bias_variance(
            fix.sigma_rad,
            interval,
            track.samples_since_update.max(1.0),
            sigma_rate,
        )
        .sqrt();
        track.initialised = true;
        track.azimuth_rad = wrap_two_pi(track.azimuth_rad + innovation);
        track.updates = track.updates.saturating_add(1);
        self.sigma_last_fix_rad = fix.sigma_rad;
    }
}
