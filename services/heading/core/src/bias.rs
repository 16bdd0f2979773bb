//! Gyro bias estimation from the compass, paper §3.2-§3.5: initialisation
//! (3.5), and three update methods with their error propagation —
//! unweighted (3.6)-(3.13), exponential (3.14)-(3.19) and a step-indexed
//! Kalman filter with a first-order Gauss-Markov bias (3.20).
//!
//! The Kalman filter also carries the compass's deviation: the part of a
//! compass fix's error that the next fix shares (a calibration residual
//! that depends on the heading, a building's field that depends on where
//! the walker is, a tilt error that lasts as long as the attitude filter's
//! memory). Taken as white noise, such an error is read as a bias: a
//! compass that reads 5° high on one heading and 5° low on the next, walked
//! around a room in 20 s, "shows" a gyro bias of 0.5 °/s. As a first-order
//! Gauss-Markov state that decorrelates with time and with the heading
//! turned through, it is told apart from the bias (which turns with
//! nothing) by the filter itself.
//!
//! Its bias is a turn-on offset, held, plus the Markov wander of (3.20)
//! about it: a bias estimate held through a long bridge is as uncertain as
//! the offset was plus what the wander did since, never less (a Markov
//! covariance alone would shrink to the wander's stationary sigma in a few
//! correlation times, and the filter would be sure of a bias it had not
//! seen for minutes).
//!
//! Conventions: the true yaw rate is the measured one minus the bias,
//! ω̌ = ω − b (3.2); azimuths are clockwise, radians; biases rad/s. Every
//! filter carries the gyro azimuth φ* (integrated with its bias estimate
//! and corrected at updates) and reports σ(φ*) and σ(b).

mod exponential;
mod kalman;
mod unweighted;

use crate::angles::{wrap_pi, wrap_two_pi};
use exponential::ExponentialBias;
use kalman::KalmanBias;
use nalgebra::RowVector4;
use unweighted::UnweightedBias;

/// Which update method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum BiasMethod {
    /// The compass taken as true at each update, eqs. (3.6)-(3.13).
    Unweighted,
    /// Exponentially weighted bias, eqs. (3.14)-(3.19).
    Exponential,
    /// Kalman filter on (azimuth, bias), Gauss-Markov bias, per step, eq. (3.20).
    #[default]
    Kalman,
}

/// Bias estimation settings, in human units.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct BiasSettings {
    /// Update method.
    pub method: BiasMethod,
    /// Unweighted and exponential: least time between two updates, s (ΔT).
    pub update_interval_s: f64,
    /// Exponential: weight of the previous bias, α in (3.14).
    pub exponential_alpha: f64,
    /// Kalman: a, the bias's share of the driving noise (3.20).
    pub kalman_a: f64,
    /// Kalman: spectral density of the driving noise, °²/s.
    pub kalman_driving_noise_deg2ps: f64,
    /// Kalman: correlation time of the Gauss-Markov bias (1/β), s.
    pub kalman_correlation_time_s: f64,
    /// Kalman: correlation time of the compass deviation, s: how long the
    /// field's local error and the attitude's last on a straight walk.
    pub kalman_deviation_correlation_s: f64,
    /// Kalman: turn after which the compass deviation is a new one,
    /// degrees (a calibration residual's deviation curve changes over
    /// about a radian of heading).
    pub kalman_deviation_turn_deg: f64,
    /// Kalman: update when the predicted azimuth sigma exceeds this, degrees.
    pub kalman_update_threshold_deg: f64,
    /// Kalman: least prediction noise added per step, °², so that the gain
    /// never reaches zero and new measurements are never ignored.
    pub kalman_noise_floor_deg2: f64,
    /// Kalman: consecutive gated-out fixes that agree with each other
    /// (innovations spread less than 6°) after which the filter, not the
    /// compass, is taken to be wrong, and the next fix is accepted; 0 never
    /// (a steady disturbance also agrees with itself: the filter then waits
    /// until its own sigma passes the update threshold).
    pub kalman_max_rejections: u32,
    /// Largest plausible bias, °/s: an update that would imply more is an
    /// outlier (a disturbed fix over a short baseline), not a bias.
    pub max_bias_dps: f64,
    /// Initial bias sigma before any initialisation, °/s (default 3: a
    /// third of `max_bias_dps`, the largest bias the filter accepts; the
    /// paper uses 100, i.e. unknown, and relies on a standstill first —
    /// without one, compass fixes over short baselines would set the bias
    /// to their noise over the baseline, degrees per second).
    pub initial_bias_sigma_dps: f64,
    /// Initial azimuth sigma, degrees (paper: 3).
    pub initial_azimuth_sigma_deg: f64,
    /// Noise of one gyro rate sample, °/s (σ_ω).
    pub gyro_noise_dps: f64,
    /// 1-sigma of the gyroscope's scale factor, %: a turn of θ leaves the
    /// gyro azimuth that much of θ off (a U-turn at 1 %: 1.8°).
    pub gyro_scale_pct: f64,
}

impl Default for BiasSettings {
    fn default() -> Self {
        Self {
            method: BiasMethod::Kalman,
            update_interval_s: 20.0,
            exponential_alpha: 0.7,
            kalman_a: 0.05,
            kalman_driving_noise_deg2ps: 0.05,
            kalman_correlation_time_s: 60.0,
            kalman_deviation_correlation_s: 20.0,
            kalman_deviation_turn_deg: 60.0,
            kalman_update_threshold_deg: 4.0,
            kalman_noise_floor_deg2: 0.001,
            kalman_max_rejections: 0,
            max_bias_dps: 10.0,
            initial_bias_sigma_dps: 3.0,
            initial_azimuth_sigma_deg: 3.0,
            gyro_noise_dps: 0.1,
            gyro_scale_pct: 1.0,
        }
    }
}

impl BiasSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        use crate::SettingsError::OutOfRange;
        crate::check_positive_at_most(&[
            (
                self.update_interval_s,
                "bias.update_interval_s",
                3600.0,
                "0..3600 s (above 0)",
            ),
            (
                self.kalman_correlation_time_s,
                "bias.kalman_correlation_time_s",
                86_400.0,
                "0..86400 s (above 0)",
            ),
            (
                self.kalman_deviation_correlation_s,
                "bias.kalman_deviation_correlation_s",
                86_400.0,
                "0..86400 s (above 0)",
            ),
        ])?;
        let positive = [
            (
                self.kalman_driving_noise_deg2ps,
                "bias.kalman_driving_noise_deg2ps",
            ),
            (
                self.kalman_correlation_time_s,
                "bias.kalman_correlation_time_s",
            ),
            (
                self.kalman_deviation_correlation_s,
                "bias.kalman_deviation_correlation_s",
            ),
            (
                self.kalman_deviation_turn_deg,
                "bias.kalman_deviation_turn_deg",
            ),
            (
                self.kalman_update_threshold_deg,
                "bias.kalman_update_threshold_deg",
            ),
            (self.kalman_noise_floor_deg2, "bias.kalman_noise_floor_deg2"),
            (self.initial_bias_sigma_dps, "bias.initial_bias_sigma_dps"),
            (
                self.initial_azimuth_sigma_deg,
                "bias.initial_azimuth_sigma_deg",
            ),
            (self.gyro_noise_dps, "bias.gyro_noise_dps"),
            (self.max_bias_dps, "bias.max_bias_dps"),
        ];
        for (value, name) in positive {
            if !(value > 0.0 && value.is_finite()) {
                return Err(OutOfRange(name, "> 0"));
            }
        }
        if !(0.0..1.0).contains(&self.exponential_alpha) {
            return Err(OutOfRange("bias.exponential_alpha", "0 <= alpha < 1"));
        }
        if !(0.0..=1.0).contains(&self.kalman_a) {
            return Err(OutOfRange("bias.kalman_a", "0..1"));
        }
        if !(0.0..=20.0).contains(&self.gyro_scale_pct) {
            return Err(OutOfRange("bias.gyro_scale_pct", "0..20"));
        }
        Ok(())
    }
}

/// Stationary variance of the Kalman filter's bias wander, (rad/s)²:
/// a²q/2β for the driving noise q of (3.20) and β = 1/correlation time.
fn wander_variance(settings: &BiasSettings) -> f64 {
    let q = settings
        .kalman_driving_noise_deg2ps
        .to_radians()
        .to_radians();
    settings.kalman_a.powi(2) * q * settings.kalman_correlation_time_s / 2.0
}

/// Eq. (3.5): bias from a period without rotation: the mean measured rate
/// (φ_end − φ_begin over ΔT, with φ integrated from the raw rate), and its
/// sigma σ_ω/√n.
pub fn initial_bias(mean_rate_radps: f64, samples: u64, rate_noise_radps: f64) -> (f64, f64) {
    let n = samples.max(1) as f64;
    (mean_rate_radps, rate_noise_radps / n.sqrt())
}

/// Eq. (3.12): variance of the unweighted bias after an update over ΔT with
/// n rate samples: 2σ_c²/ΔT² + σ_ω²/n.
pub fn unweighted_bias_variance(
    sigma_compass: f64,
    dt_update_s: f64,
    n: f64,
    sigma_rate: f64,
) -> f64 {
    2.0 * sigma_compass.powi(2) / dt_update_s.powi(2) + sigma_rate.powi(2) / n.max(1.0)
}

/// Eq. (3.13): variance of the gyro azimuth m samples of Δt after an
/// unweighted update: σ_c² + m·Δt²·σ_ω² + m²·Δt²·σ_b².
pub fn unweighted_azimuth_variance(
    sigma_compass: f64,
    m: f64,
    dt_s: f64,
    sigma_rate: f64,
    sigma_bias: f64,
) -> f64 {
    sigma_compass.powi(2)
        + m * dt_s.powi(2) * sigma_rate.powi(2)
        + (m * dt_s).powi(2) * sigma_bias.powi(2)
}

/// Σ_{i=lo}^{hi} x^i.
fn power_sum(x: f64, lo: u32, hi: u32) -> f64 {
    (lo..=hi)
        .map(|i| x.powi(i32::try_from(i).unwrap_or(i32::MAX)))
        .sum()
}

/// Eq. (3.18): variance of the exponential bias after j updates spaced ΔT:
/// 2(1−α)²/ΔT² · Σ_{i=0}^{j+1}(−α)^i · σ_c² + α^{2j}·σ_b0². The alternating
/// sum is the telescoping of consecutive compass values, each shared by two
/// successive unweighted estimates.
pub fn exponential_bias_variance(
    alpha: f64,
    j: u32,
    dt_update_s: f64,
    sigma_compass: f64,
    sigma_bias0: f64,
) -> f64 {
    let alternating = power_sum(-alpha, 0, j + 1);
    2.0 * (1.0 - alpha).powi(2) / dt_update_s.powi(2) * alternating * sigma_compass.powi(2)
        + alpha.powi(2 * i32::try_from(j).unwrap_or(i32::MAX)) * sigma_bias0.powi(2)
}

/// Eq. (3.19): variance of the exponential gyro azimuth m samples of Δt
/// after the j-th update:
/// σ_b0²(ΔT²(Σ_{i=1}^{j} α^i)² + m²Δt²α^j) + σ_c²(2Σ_{i=1}^{2j}(−α)^i + 1
/// \+ 2m²Δt²(1−α)²/ΔT² · Σ_{i=0}^{j+1}(−α)^i). The angular random walk
/// m·Δt²·σ_ω² of (3.13) is added, as (3.19) leaves the rate noise out.
#[allow(clippy::too_many_arguments)]
pub fn exponential_azimuth_variance(
    alpha: f64,
    j: u32,
    m: f64,
    dt_s: f64,
    dt_update_s: f64,
    sigma_compass: f64,
    sigma_bias0: f64,
    sigma_rate: f64,
) -> f64 {
    let sum_alpha = power_sum(alpha, 1, j);
    let ji = i32::try_from(j).unwrap_or(i32::MAX);
    let bias0 = sigma_bias0.powi(2)
        * (dt_update_s.powi(2) * sum_alpha.powi(2) + (m * dt_s).powi(2) * alpha.powi(ji));
    let compass = sigma_compass.powi(2)
        * (2.0 * power_sum(-alpha, 1, 2 * j)
            + 1.0
            + 2.0 * (m * dt_s).powi(2) * (1.0 - alpha).powi(2) / dt_update_s.powi(2)
                * power_sum(-alpha, 0, j + 1));
    (bias0 + compass).max(0.0) + m * dt_s.powi(2) * sigma_rate.powi(2)
}

/// An azimuth measurement for a bias update (compass or GNSS course).
/// Offered with [`BiasFilter::consider`] it is a compass's, sharing the
/// compass deviation; with [`BiasFilter::consider_course`] it is not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AzimuthFix {
    /// The measured azimuth, rad.
    pub azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub sigma_rad: f64,
    /// When, ns.
    pub t_ns: u64,
}

/// Where a fix comes from, for the Kalman filter: what its error shares
/// with the next fix's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    /// A compass: φ + d + noise.
    Compass,
    /// A GNSS course: φ + noise.
    Course,
}

impl Source {
    /// The measurement row over the Kalman state (φ, o, w, d).
    fn h(self) -> RowVector4<f64> {
        match self {
            Source::Compass => RowVector4::new(1.0, 0.0, 0.0, 1.0),
            Source::Course => RowVector4::new(1.0, 0.0, 0.0, 0.0),
        }
    }
}

/// What an update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateOutcome {
    /// Azimuth innovation (measurement − prediction), rad.
    pub innovation_rad: f64,
    /// Bias change, rad/s.
    pub bias_change_radps: f64,
}

/// What [`BiasFilter::consider`] did with a fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Considered {
    /// The filter did not want an update now.
    NotDue,
    /// The fix disagreed beyond the gate and was left out.
    Rejected {
        /// Its innovation, rad.
        innovation_rad: f64,
    },
    /// The filter updated.
    Updated(UpdateOutcome),
}

/// What every method carries: the gyro azimuth φ*, the bias b and the
/// bookkeeping of the updates.
#[derive(Debug, Clone, Copy)]
struct Track {
    /// Gyro azimuth φ*, rad.
    azimuth_rad: f64,
    /// Bias b (b* for the exponential filter), rad/s; for the Kalman
    /// filter the offset o plus the wander w.
    bias_radps: f64,
    /// Updates since initialisation (j).
    updates: u32,
    /// Time of the last update, ns.
    last_update_ns: Option<u64>,
    /// Rate samples since the last update (m) and their mean interval.
    samples_since_update: f64,
    dt_mean_s: f64,
    initialised: bool,
    aligned: bool,
}

/// What is known before any measurement: the sigmas of the azimuth (rad)
/// and of the bias (rad/s).
#[derive(Debug, Clone, Copy)]
struct Prior {
    azimuth_sigma_rad: f64,
    bias_sigma_radps: f64,
}

/// The method in use, with its own state.
#[derive(Debug, Clone, Copy)]
enum Method {
    Unweighted(UnweightedBias),
    Exponential(ExponentialBias),
    Kalman(KalmanBias),
}

/// The bias filter: one of the three methods behind one interface.
#[derive(Debug, Clone, Copy)]
pub struct BiasFilter {
    settings: BiasSettings,
    track: Track,
    method: Method,
}

impl BiasFilter {
    /// A filter with `settings`, azimuth unknown until the first alignment.
    pub fn new(settings: BiasSettings) -> Self {
        let prior = Prior {
            azimuth_sigma_rad: settings.initial_azimuth_sigma_deg.to_radians(),
            bias_sigma_radps: settings.initial_bias_sigma_dps.to_radians(),
        };
        let method = match settings.method {
            BiasMethod::Unweighted => Method::Unweighted(UnweightedBias::new(prior)),
            BiasMethod::Exponential => Method::Exponential(ExponentialBias::new(&settings, prior)),
            BiasMethod::Kalman => Method::Kalman(KalmanBias::new(&settings, prior)),
        };
        Self {
            settings,
            track: Track {
                azimuth_rad: 0.0,
                bias_radps: 0.0,
                updates: 0,
                last_update_ns: None,
                samples_since_update: 0.0,
                dt_mean_s: 0.01,
                initialised: false,
                aligned: false,
            },
            method,
        }
    }

    /// The compass fixes share an error of 1-sigma `sigma_rad`, correlated
    /// from one fix to the next (the Kalman filter's deviation state).
    pub fn set_systematic_sigma(&mut self, sigma_rad: f64) {
        if sigma_rad.is_finite()
            && let Method::Kalman(k) = &mut self.method
        {
            k.set_systematic_sigma(sigma_rad.max(0.0));
        }
    }

    /// The method.
    pub fn method(&self) -> BiasMethod {
        self.settings.method
    }

    /// The gyro azimuth φ*, rad in [0, 2π).
    pub fn azimuth(&self) -> f64 {
        wrap_two_pi(self.track.azimuth_rad)
    }

    /// The bias estimate, rad/s.
    pub fn bias(&self) -> f64 {
        self.track.bias_radps
    }

    /// True once the bias was initialised (3.5) or updated.
    pub fn bias_known(&self) -> bool {
        self.track.initialised || self.track.updates > 0
    }

    /// True once the azimuth was aligned to an absolute azimuth.
    pub fn aligned(&self) -> bool {
        self.track.aligned
    }

    /// Updates since the last initialisation (j).
    pub fn updates(&self) -> u32 {
        self.track.updates
    }

    /// Time of the last update, ns.
    pub fn last_update_ns(&self) -> Option<u64> {
        self.track.last_update_ns
    }

    /// Seconds since the last update (or since alignment), at `t_ns`.
    pub fn since_update_s(&self, t_ns: u64) -> f64 {
        self.track
            .last_update_ns
            .map_or(f64::INFINITY, |t| t_ns.saturating_sub(t) as f64 * 1e-9)
    }

    fn sigma_rate(&self) -> f64 {
        self.settings.gyro_noise_dps.to_radians()
    }

    /// σ(b), rad/s, by the method's propagation.
    pub fn sigma_bias(&self) -> f64 {
        match &self.method {
            Method::Kalman(k) => k.sigma_bias(),
            Method::Unweighted(u) => u.sigma_bias(),
            Method::Exponential(e) => e.sigma_bias(),
        }
    }

    /// σ(φ*), rad, by the method's propagation: the Kalman covariance, or
    /// from the last fix's whole sigma for the other two.
    pub fn sigma_azimuth(&self) -> f64 {
        let (m, dt) = (self.track.samples_since_update, self.track.dt_mean_s);
        match &self.method {
            Method::Kalman(k) => k.sigma_azimuth(),
            Method::Unweighted(u) => u.sigma_azimuth(m, dt, self.sigma_rate()),
            Method::Exponential(e) => e.sigma_azimuth(m, dt, self.sigma_rate()),
        }
    }

    /// Sets the bias from a period without rotation (3.5): every method
    /// starts its bias history afresh from it.
    pub fn initialise_bias(&mut self, bias_radps: f64, sigma_radps: f64) {
        if !(bias_radps.is_finite() && sigma_radps.is_finite()) {
            return;
        }
        self.track.bias_radps = bias_radps;
        let sigma_bias0 = sigma_radps.max(1e-9);
        match &mut self.method {
            Method::Kalman(k) => k.initialise_bias(&self.settings, sigma_bias0),
            Method::Unweighted(u) => u.set_bias_sigma(sigma_bias0),
            Method::Exponential(e) => e.initialise_bias(sigma_bias0),
        }
        self.track.updates = 0;
        self.track.initialised = true;
    }

    /// A direct measurement of the bias (at rest, eq. 3.5) with its sigma:
    /// the Kalman filter fuses it as a measurement of its bias state; the
    /// other methods weigh it against their current bias by inverse
    /// variance. Before any bias is known it initialises.
    pub fn observe_bias(&mut self, bias_radps: f64, sigma_radps: f64) {
        if !(bias_radps.is_finite() && sigma_radps > 0.0) {
            return;
        }
        if !self.bias_known() {
            self.initialise_bias(bias_radps, sigma_radps);
            return;
        }
        let r = sigma_radps * sigma_radps;
        if let Method::Kalman(k) = &mut self.method {
            k.observe_bias(&mut self.track, bias_radps, r);
            return;
        }
        let current = self.sigma_bias().max(1e-9).powi(2);
        let weight = current / (current + r);
        self.track.bias_radps += weight * (bias_radps - self.track.bias_radps);
        let sigma_bias0 = (current * r / (current + r)).sqrt();
        match &mut self.method {
            Method::Unweighted(u) => u.set_bias_sigma(sigma_bias0),
            Method::Exponential(e) => e.observe_bias(weight, sigma_bias0),
            Method::Kalman(_) => {}
        }
        self.track.updates = 0;
    }

    /// Sets the azimuth (first alignment, or re-anchoring to the last good
    /// compass value when a disturbance begins), keeping the bias.
    /// The fix is a compass's: the Kalman filter's deviation starts afresh
    /// (zero, with its prior sigma), and φ* is off by it.
    pub fn align(&mut self, fix: AzimuthFix) {
        self.track.azimuth_rad = fix.azimuth_rad;
        match &mut self.method {
            Method::Kalman(k) => k.align(&fix),
            Method::Unweighted(u) => u.align(&fix),
            Method::Exponential(e) => e.align(&fix),
        }
        self.track.samples_since_update = 0.0;
        self.track.aligned = true;
        // The unweighted and exponential estimates measure drift from here.
        self.track.last_update_ns = Some(fix.t_ns);
    }

    /// The compass's frame moved by `delta_rad` (a calibration learnt while
    /// walking changed): the azimuth moves along, its sigma stays (what the
    /// frame itself does not know is the calibration's sigma).
    pub fn shift_azimuth(&mut self, delta_rad: f64) {
        if delta_rad.is_finite() {
            self.track.azimuth_rad = wrap_two_pi(self.track.azimuth_rad + delta_rad);
        }
    }

    /// Integrates one raw yaw-rate sample (rad/s) over `dt_s`.
    pub fn propagate(&mut self, yaw_rate_radps: f64, dt_s: f64) {
        let sigma_rate = self.sigma_rate();
        let t = &mut self.track;
        let turn = (yaw_rate_radps - t.bias_radps) * dt_s;
        t.azimuth_rad = wrap_two_pi(t.azimuth_rad + turn);
        t.samples_since_update += 1.0;
        t.dt_mean_s = 0.99 * t.dt_mean_s + 0.01 * dt_s;
        if let Method::Kalman(k) = &mut self.method {
            k.propagate(turn, dt_s, sigma_rate);
        }
    }

    /// Kalman prediction over one step of `step_s` seconds (k → k+1 in
    /// (3.20)); nothing for the other methods.
    pub fn predict_step(&mut self, step_s: f64) {
        if let Method::Kalman(k) = &mut self.method {
            k.predict_step(&self.settings, &mut self.track, step_s);
        }
    }

    /// Integrates a block of raw yaw rate: `integral_rad` = ∫ω dt over
    /// `seconds` in `samples` samples (re-propagating a restored state).
    pub fn propagate_block(&mut self, integral_rad: f64, seconds: f64, samples: f64) {
        let sigma_rate = self.sigma_rate();
        let t = &mut self.track;
        let turn = integral_rad - t.bias_radps * seconds;
        t.azimuth_rad = wrap_two_pi(t.azimuth_rad + turn);
        t.samples_since_update += samples;
        if let Method::Kalman(k) = &mut self.method {
            k.propagate_block(turn, seconds, samples, sigma_rate);
        }
    }

    /// Offers a compass azimuth; the method decides.
    ///
    /// - Unweighted and exponential: an update once `update_interval_s` has
    ///   passed since the last one (ΔT of 3.8-3.19), the compass taken as it is.
    /// - Kalman: an update whenever the innovation stays within the
    ///   threshold (4°, paper) or 3 innovation sigmas, whichever is larger —
    ///   so while the bias is unknown and the predicted sigma large, every
    ///   fix counts (the paper's frequent early updates); a fix beyond it is
    ///   a disturbance the detection missed and is left out.
    pub fn consider(&mut self, fix: AzimuthFix, gyro_reference_rad: f64) -> Considered {
        self.consider_from(fix, gyro_reference_rad, None, Source::Compass)
    }

    /// [`BiasFilter::consider`] for an azimuth that does not share the
    /// compass's deviation (a GNSS course).
    pub fn consider_course(&mut self, fix: AzimuthFix, gyro_reference_rad: f64) -> Considered {
        self.consider_from(fix, gyro_reference_rad, None, Source::Course)
    }

    /// [`BiasFilter::consider`] with an explicit innovation gate (rad) for
    /// the Kalman filter instead of its statistical one (a compass that has
    /// to requalify after a disturbance).
    pub fn consider_gated(
        &mut self,
        fix: AzimuthFix,
        gyro_reference_rad: f64,
        gate_rad: Option<f64>,
    ) -> Considered {
        self.consider_from(fix, gyro_reference_rad, gate_rad, Source::Compass)
    }

    /// An explicit gate first, then the method's; an update that would
    /// imply more than the largest plausible bias is undone and rejected.
    fn consider_from(
        &mut self,
        fix: AzimuthFix,
        gyro_reference_rad: f64,
        gate_rad: Option<f64>,
        source: Source,
    ) -> Considered {
        if !self.track.aligned {
            return Considered::NotDue;
        }
        let innovation = self.innovation(&fix, gyro_reference_rad, source);
        if let Some(gate) = gate_rad
            && innovation.abs() > gate
        {
            return Considered::Rejected {
                innovation_rad: innovation,
            };
        }
        let before = *self;
        let considered = self.consider_unchecked(fix, gyro_reference_rad, source);
        if let Considered::Updated(outcome) = considered
            && self.track.bias_radps.abs() > self.settings.max_bias_dps.to_radians()
        {
            *self = before;
            return Considered::Rejected {
                innovation_rad: outcome.innovation_rad,
            };
        }
        considered
    }

    /// An azimuth-only update at rest, where the bias comes from the rest
    /// measurement and a compass fix over a short baseline would only feed
    /// its noise into the bias: the Kalman filter corrects φ* (and the
    /// deviation) alone; the other methods wait for the walk.
    pub fn consider_at_rest(&mut self, fix: AzimuthFix, gyro_reference_rad: f64) -> Considered {
        if !self.track.aligned {
            return Considered::NotDue;
        }
        let innovation = self.innovation(&fix, gyro_reference_rad, Source::Compass);
        let Method::Kalman(k) = &mut self.method else {
            return Considered::NotDue;
        };
        if !k.admits_at_rest(&self.settings, &fix, innovation) {
            return Considered::Rejected {
                innovation_rad: innovation,
            };
        }
        k.update_azimuth(&mut self.track, &fix, innovation);
        Considered::Updated(UpdateOutcome {
            innovation_rad: innovation,
            bias_change_radps: 0.0,
        })
    }

    fn consider_unchecked(
        &mut self,
        fix: AzimuthFix,
        gyro_reference_rad: f64,
        source: Source,
    ) -> Considered {
        let innovation = self.innovation(&fix, gyro_reference_rad, source);
        let due = match &mut self.method {
            Method::Kalman(k) => k.admits(&self.settings, &fix, innovation, source),
            Method::Unweighted(_) | Method::Exponential(_) => {
                self.since_update_s(fix.t_ns) >= self.settings.update_interval_s
            }
        };
        match (due, self.settings.method) {
            (true, _) => Considered::Updated(self.update_from(fix, gyro_reference_rad, source)),
            (false, BiasMethod::Kalman) => Considered::Rejected {
                innovation_rad: innovation,
            },
            (false, _) => Considered::NotDue,
        }
    }

    /// The Kalman filter's compass deviation, rad (0 for the other methods):
    /// what it expects a compass fix to read above φ*.
    pub fn deviation(&self) -> f64 {
        match &self.method {
            Method::Kalman(k) => k.deviation_rad,
            _ => 0.0,
        }
    }

    /// Measurement less its prediction: φ* (averaged as the fix is, in
    /// `gyro_reference_rad`), plus the deviation for a Kalman compass fix.
    fn innovation(&self, fix: &AzimuthFix, gyro_reference_rad: f64, source: Source) -> f64 {
        let deviation = match source {
            Source::Compass => self.deviation(),
            Source::Course => 0.0,
        };
        wrap_pi(fix.azimuth_rad - gyro_reference_rad - deviation)
    }

    /// Updates with a compass azimuth. `gyro_reference_rad` is the gyro
    /// azimuth to compare it with (φ* averaged over the same samples as the
    /// fix); the difference is applied to φ*.
    pub fn update(&mut self, fix: AzimuthFix, gyro_reference_rad: f64) -> UpdateOutcome {
        self.update_from(fix, gyro_reference_rad, Source::Compass)
    }

    fn update_from(
        &mut self,
        fix: AzimuthFix,
        gyro_reference_rad: f64,
        source: Source,
    ) -> UpdateOutcome {
        let innovation = self.innovation(&fix, gyro_reference_rad, source);
        let interval = self.since_update_s(fix.t_ns).max(1e-3);
        let bias_before = self.track.bias_radps;
        let sigma_rate = self.sigma_rate();
        let track = &mut self.track;
        match &mut self.method {
            Method::Unweighted(u) => u.update(track, &fix, innovation, interval, sigma_rate),
            Method::Exponential(e) => {
                e.update(
                    &self.settings,
                    track,
                    &fix,
                    innovation,
                    interval,
                    sigma_rate,
                );
            }
            Method::Kalman(k) => k.update(track, &fix, innovation, source),
        }
        track.samples_since_update = 0.0;
        track.last_update_ns = Some(fix.t_ns);
        track.aligned = true;
        UpdateOutcome {
            innovation_rad: innovation,
            bias_change_radps: track.bias_radps - bias_before,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::SeedableRng;
    use rand_distr::Distribution;

    #[test]
    fn eq_3_5_is_the_mean_rate_with_its_standard_error() {
        let (b, s) = initial_bias(0.01, 400, 0.002);
        assert_eq!(b, 0.01);
        assert_relative_eq!(s, 0.0001);
    }

    #[test]
    fn eq_3_13_at_the_update_is_the_compass_variance() {
        assert_relative_eq!(
            unweighted_azimuth_variance(0.05, 0.0, 0.01, 0.002, 0.001),
            0.0025
        );
        // Grows with the square of the time once the bias term dominates.
        let v1 = unweighted_azimuth_variance(0.0, 1000.0, 0.01, 0.0, 0.001);
        let v2 = unweighted_azimuth_variance(0.0, 2000.0, 0.01, 0.0, 0.001);
        assert_relative_eq!(v2 / v1, 4.0);
    }

    #[test]
    fn eq_3_18_with_alpha_zero_is_the_unweighted_eq_3_12() {
        let v = exponential_bias_variance(0.0, 5, 20.0, 0.05, 1.0);
        assert_relative_eq!(
            v,
            unweighted_bias_variance(0.05, 20.0, 1e12, 0.0),
            max_relative = 1e-9
        );
    }

    #[test]
    fn eq_3_18_forgets_the_initial_bias_sigma() {
        let early = exponential_bias_variance(0.7, 1, 20.0, 0.05, 0.1);
        let late = exponential_bias_variance(0.7, 40, 20.0, 0.05, 0.1);
        assert!(late < early);
        // Steady state: 2(1−α)²σ_c²/(ΔT²(1+α)).
        let steady = 2.0 * 0.09 * 0.0025 / (400.0 * 1.7);
        assert_relative_eq!(late, steady, max_relative = 1e-6);
    }

    #[test]
    fn kalman_leaves_out_a_fix_beyond_the_gate_but_takes_it_when_it_needs_one() {
        let mut f = BiasFilter::new(BiasSettings::default());
        let fix = |a: f64, t: u64| AzimuthFix {
            azimuth_rad: a,
            sigma_rad: 2f64.to_radians(),
            t_ns: t,
        };
        f.align(fix(0.0, 0));
        f.initialise_bias(0.0, 0.001);
        for k in 1..50u64 {
            f.predict_step(0.5);
            f.consider(fix(0.0, k * 500_000_000), f.azimuth());
        }
        let outlier = f.consider(fix(10f64.to_radians(), 50 * 500_000_000), f.azimuth());
        assert!(
            matches!(outlier, Considered::Rejected { .. }),
            "{outlier:?}"
        );
        // Without fixes for long, the sigma passes the threshold: then it must update.
        for _ in 0..2000 {
            f.predict_step(0.5);
        }
        assert!(f.sigma_azimuth() > 4f64.to_radians());
        let late = f.consider(fix(10f64.to_radians(), 3000 * 500_000_000), f.azimuth());
        assert!(matches!(late, Considered::Updated(_)), "{late:?}");
    }

    #[test]
    fn kalman_gain_never_reaches_zero_thanks_to_the_noise_floor() {
        let settings = BiasSettings {
            kalman_driving_noise_deg2ps: 1e-12,
            ..BiasSettings::default()
        };
        let mut f = BiasFilter::new(settings);
        f.align(AzimuthFix {
            azimuth_rad: 0.0,
            sigma_rad: 0.05,
            t_ns: 0,
        });
        for k in 0..10_000u64 {
            f.predict_step(0.5);
            if k % 10 == 0 {
                let _ = f.update(
                    AzimuthFix {
                        azimuth_rad: 0.0,
                        sigma_rad: 0.05,
                        t_ns: k * 500_000_000,
                    },
                    f.azimuth(),
                );
            }
        }
        let floor = settings.kalman_noise_floor_deg2.to_radians().to_radians();
        let Method::Kalman(k) = f.method else {
            panic!("not the Kalman filter");
        };
        assert!(k.p.m11 >= floor, "P_φφ {} under the floor {floor}", k.p.m11);
    }

    #[test]
    fn a_u_turn_leaves_the_azimuth_as_uncertain_as_the_gyros_scale_factor() {
        // Turns of four steps of 0.5 s each, without a fix.
        let sigma_after = |turns: &[f64]| {
            let mut f = BiasFilter::new(BiasSettings::default());
            f.align(AzimuthFix {
                azimuth_rad: 0.0,
                sigma_rad: 0.01,
                t_ns: 0,
            });
            for turn_rad in turns {
                for _ in 0..4 {
                    for _ in 0..50 {
                        f.propagate(turn_rad / 2.0, 0.01);
                    }
                    f.predict_step(0.5);
                }
            }
            f.sigma_azimuth()
        };
        let added = |turns: &[f64]| {
            let straight = sigma_after(&vec![0.0; turns.len()]);
            (sigma_after(turns).powi(2) - straight.powi(2))
                .sqrt()
                .to_degrees()
        };
        let pi = core::f64::consts::PI;
        // 1 % of 180°, whatever the steps it took.
        let u_turn = added(&[pi]);
        assert!((u_turn - 1.8).abs() < 0.05, "{u_turn}°");
        // Out and back, out again: never more than 1 % of the widest.
        let to_and_fro = added(&[pi, -pi, pi]);
        assert!((to_and_fro - 1.8).abs() < 0.05, "{to_and_fro}°");
    }

    #[test]
    fn kalman_forced_updates_are_frequent_while_the_bias_is_unknown_then_rare() {
        // The paper's prior: a bias wholly unknown (100 °/s).
        let mut f = BiasFilter::new(BiasSettings {
            initial_bias_sigma_dps: 100.0,
            ..BiasSettings::default()
        });
        f.align(AzimuthFix {
            azimuth_rad: 0.0,
            sigma_rad: 3f64.to_radians(),
            t_ns: 0,
        });
        let mut update_times = Vec::new();
        for k in 1..2000u64 {
            for _ in 0..55 {
                f.propagate(0.0, 0.01);
            }
            f.predict_step(0.55);
            let t = k * 550_000_000;
            let sigma_before = f.sigma_azimuth();
            let c = f.consider(
                AzimuthFix {
                    azimuth_rad: 0.0,
                    sigma_rad: 3f64.to_radians(),
                    t_ns: t,
                },
                f.azimuth(),
            );
            if matches!(c, Considered::Updated(_)) && sigma_before > 4f64.to_radians() {
                update_times.push(k);
            }
        }
        // With every fix accepted the azimuth sigma never needs a forced
        // update after the first few; without fixes (next test) it would.
        assert!(!update_times.is_empty(), "{update_times:?}");
        assert!(update_times.iter().all(|k| *k < 20), "{update_times:?}");
    }

    #[test]
    fn a_held_bias_grows_as_uncertain_as_its_offset_and_wander_never_surer() {
        let settings = BiasSettings::default();
        let mut f = BiasFilter::new(settings);
        f.align(AzimuthFix {
            azimuth_rad: 0.0,
            sigma_rad: 0.05,
            t_ns: 0,
        });
        let sigma0 = 0.2f64.to_radians();
        f.initialise_bias(0.01, sigma0);
        let mut last = f.sigma_bias();
        assert_relative_eq!(last, sigma0, max_relative = 1e-9);
        // Ten correlation times without a fix.
        for _ in 0..1200 {
            f.predict_step(0.5);
            assert!(f.sigma_bias() >= last * (1.0 - 1e-12), "σ(b) shrank");
            last = f.sigma_bias();
        }
        // Var(o) + what the wander may have done since: 2σ_w²(1 − e^{−βt}).
        let w = wander_variance(&settings);
        assert_relative_eq!(last.powi(2), sigma0.powi(2) + 2.0 * w, max_relative = 1e-3);
        // The offset is held: the estimate is not pulled to zero.
        assert_eq!(f.bias(), 0.01);
    }

    /// A walk round and round a room (10 °/s) with a gyro without bias and
    /// a compass whose calibration residual reads 5°·sin ψ high, plus 1° of
    /// white noise: the RMS bias error of the filter over the second half
    /// of 10 minutes.
    fn bias_error_round_a_room(settings: BiasSettings) -> f64 {
        let mut f = BiasFilter::new(settings);
        let residual = 5f64.to_radians();
        f.set_systematic_sigma(residual);
        let white = 1f64.to_radians();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let mut gaussian = || -> f64 { rand_distr::StandardNormal.sample(&mut rng) };
        let (rate, step_s, per_step) = (10f64.to_radians(), 0.6, 60);
        let mut truth = 0.0f64;
        f.align(AzimuthFix {
            azimuth_rad: 0.0,
            sigma_rad: white,
            t_ns: 0,
        });
        let mut squares = (0.0, 0);
        for k in 1..=1000u64 {
            for _ in 0..per_step {
                truth += rate * step_s / f64::from(per_step);
                f.propagate(rate, step_s / f64::from(per_step));
            }
            f.predict_step(step_s);
            let reference = f.azimuth();
            let _ = f.consider(
                AzimuthFix {
                    azimuth_rad: wrap_two_pi(truth + residual * truth.sin() + white * gaussian()),
                    sigma_rad: white,
                    t_ns: k * 600_000_000,
                },
                reference,
            );
            if k > 500 {
                squares = (squares.0 + f.bias().powi(2), squares.1 + 1);
            }
        }
        (squares.0 / f64::from(squares.1)).sqrt()
    }

    #[test]
    fn a_heading_dependent_compass_error_is_not_read_as_a_gyro_bias() {
        let modelled = bias_error_round_a_room(BiasSettings::default());
        // The same filter with the deviation taken as white noise (it
        // decorrelates within a millisecond): what a filter without the
        // deviation state does with the same error budget.
        let white = bias_error_round_a_room(BiasSettings {
            kalman_deviation_correlation_s: 1e-3,
            ..BiasSettings::default()
        });
        let (modelled, white) = (modelled.to_degrees(), white.to_degrees());
        // Measured: 0.005 °/s against 0.017 °/s.
        assert!(
            modelled < 0.01,
            "bias error {modelled:.4} °/s with the deviation state"
        );
        assert!(
            white > 2.0 * modelled,
            "white {white:.4} °/s against modelled {modelled:.4} °/s"
        );
    }
}
