//! The compass gate: the disturbance verdict of a window and what the
//! compass may do after one. A compass must requalify after a disturbance
//! (quarantine); a steady compass the gates keep refusing sets the gyro
//! azimuth back on it (realignment after refusals); a new calibration
//! from a turn on the spot realigns the gyro azimuth on the next clean
//! window (the walk's own calibration moves the filter with it instead).

use super::HeadingEstimator;
use super::measurement::CompassReading;
use super::window::StepRecord;
use crate::HeadingSettings;
use crate::angles::{wrap_pi, wrap_two_pi};
use crate::bias::{AzimuthFix, Considered};
use crate::compass::Horizontal;
use crate::disturbance::{DisturbanceDetector, Verdict};

/// Windows in a row a compass must agree with the bridged gyro to requalify.
const REQUALIFY_WINDOWS: u32 = 3;

/// Clean compass windows refused in a row.
const REALIGN_AFTER_REFUSALS: u32 = 10;

/// A compass requalifying after a disturbance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Quarantine {
    /// Since when, ns.
    pub(super) since_ns: u64,
    /// Windows in a row within the update threshold of the bridged gyro.
    pub(super) agreeing_windows: u32,
}

impl Quarantine {
    /// What the quarantine becomes after a fix was considered: over once
    /// enough updates in a row agreed, started over by a refusal.
    fn after(quarantined: Option<Quarantine>, considered: Considered) -> Option<Quarantine> {
        let q = quarantined?;
        match considered {
            Considered::Updated(_) if q.agreeing_windows + 1 >= REQUALIFY_WINDOWS => None,
            Considered::Updated(_) => Some(Quarantine {
                agreeing_windows: q.agreeing_windows + 1,
                ..q
            }),
            _ => Some(Quarantine {
                agreeing_windows: 0,
                ..q
            }),
        }
    }
}

/// Consecutive refused fixes of a steady field: their innovations, rad.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Refused {
    count: u32,
    first_rad: f64,
    low_rad: f64,
    high_rad: f64,
    sum_rad: f64,
    sigma_sum_rad: f64,
}

impl Refused {
    /// Adds one refusal (innovations relative to the first, so they do not
    /// wrap); true once enough of them agree within what the compass's own
    /// sigma explains (3σ on average). One that does not agree starts the
    /// series over.
    fn add(&mut self, innovation_rad: f64, sigma_rad: f64) -> bool {
        if self.count == 0 {
            self.first_rad = innovation_rad;
        }
        let d = wrap_pi(innovation_rad - self.first_rad);
        if self.count == 0 {
            (self.low_rad, self.high_rad) = (d, d);
        }
        self.count += 1;
        self.low_rad = self.low_rad.min(d);
        self.high_rad = self.high_rad.max(d);
        self.sum_rad += d;
        self.sigma_sum_rad += sigma_rad;
        let agree = 3.0 * self.sigma_sum_rad / f64::from(self.count);
        if self.spread() > agree.max(6f64.to_radians()) {
            *self = Refused::default();
            self.add(innovation_rad, sigma_rad);
            return false;
        }
        self.count >= REALIGN_AFTER_REFUSALS
    }

    fn spread(&self) -> f64 {
        self.high_rad - self.low_rad
    }

    fn mean(&self) -> f64 {
        wrap_pi(self.first_rad + self.sum_rad / f64::from(self.count.max(1)))
    }
}

/// The share of the places walked through whose field was judged
/// disturbed, which weighs what a disturbance below the detection's
/// thresholds could do to the compass. The evidence is about the last 20
/// windows (exponentially forgotten), and only those walked:
/// a turn on the spot or a standstill shows one place however long it
/// lasts, and a world-fixed field looks clean from any single spot. Before
/// any evidence it is not "clean": Laplace's rule (a uniform prior, one
/// disturbed and one clean window imagined) starts it at one half, and
/// even a long clean walk leaves a little of it.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct DisturbedShare {
    /// Σ of the forgotten weights of the windows seen.
    window_weight: f64,
    /// Σ of those of the disturbed ones.
    disturbed_weight: f64,
}

impl DisturbedShare {
    /// Weight a window keeps per window that follows (a memory of about
    /// 20 windows).
    const KEEP: f64 = 0.95;

    /// One walked window and its verdict.
    pub(super) fn observe(&mut self, disturbed: bool) {
        self.window_weight = Self::KEEP * self.window_weight + 1.0;
        self.disturbed_weight =
            Self::KEEP * self.disturbed_weight + if disturbed { 1.0 } else { 0.0 };
    }

    /// The share, (disturbed + 1) / (windows + 2).
    pub(super) fn share(&self) -> f64 {
        (self.disturbed_weight + 1.0) / (self.window_weight + 2.0)
    }
}

/// The disturbance test and what the compass may do.
#[derive(Debug, Clone)]
pub(super) struct CompassGate {
    pub(super) disturbance: DisturbanceDetector,
    /// The last window was judged disturbed (or had no compass).
    pub(super) disturbed: bool,
    /// How disturbed the places walked through were.
    pub(super) disturbed_share: DisturbedShare,
    /// Largest deflection of a steady field whose magnitude is off, rad (0: on).
    pub(super) field_deflection_rad: f64,
    /// Horizontal intensity of the Earth's field here, µT, when known.
    pub(super) expected_horizontal_ut: Option<f64>,
    pub(super) quarantine: Option<Quarantine>,
    /// A new calibration from a turn: the gyro azimuth goes onto the next
    /// clean compass.
    pub(super) realign: bool,
    pub(super) refused: Refused,
}

impl CompassGate {
    pub(super) fn new(settings: &HeadingSettings) -> Self {
        Self {
            disturbance: DisturbanceDetector::new(settings.disturbance),
            disturbed: false,
            disturbed_share: DisturbedShare::default(),
            field_deflection_rad: 0.0,
            expected_horizontal_ut: None,
            quarantine: None,
            realign: false,
            refused: Refused::default(),
        }
    }

    /// Disturbed, or in use with a magnitude off (still disturbed).
    pub(super) fn flagged(&self) -> bool {
        self.disturbed || self.field_deflection_rad > 0.0
    }
}

/// The verdict on a window.
#[derive(Debug, Clone, Copy)]
pub(super) struct Judged {
    pub(super) verdict: Verdict,
    /// The window before was judged disturbed.
    pub(super) was_disturbed: bool,
}

impl HeadingEstimator {
    /// The disturbance verdict on a window, from the compass's and the
    /// gyro's rotation since the previous one; sets the filter's compass
    /// deviation and whether the compass is disturbed. A field that is
    /// steady (RMS) and turns with the gyroscope (rate) but whose magnitude
    /// is not the Earth's (most buildings) is a compass with an unknown
    /// deflection, not no compass: it stays in use with the deflection in
    /// its sigma; held out for good, the gyro would have to bridge a whole
    /// walk.
    ///
    /// `on_the_spot`: the window was taken standing or turning in place.
    pub(super) fn judge_window(
        &mut self,
        compass: Option<CompassReading>,
        pure_mean: f64,
        previous: Option<StepRecord>,
        on_the_spot: bool,
    ) -> Judged {
        let (dc, dg) = match (previous, compass) {
            (Some(p), Some(c)) => (
                p.compass_rad.map_or(0.0, |pc| wrap_pi(c.azimuth_rad - pc)),
                wrap_pi(pure_mean - p.pure_rad),
            ),
            _ => (0.0, 0.0),
        };
        let verdict = self.gate.disturbance.on_step(dc, dg);
        if !on_the_spot {
            self.gate.disturbed_share.observe(verdict.disturbed);
        }
        let was_disturbed = self.gate.disturbed;
        let magnitude_only = verdict.by_norm && !verdict.by_rms && !verdict.by_rate;
        self.gate.field_deflection_rad = match compass {
            Some(c) if verdict.by_norm => self.field_deflection(c.raw, &verdict),
            _ => 0.0,
        };
        self.set_compass_deviation(compass);
        self.gate.disturbed = (verdict.disturbed && !magnitude_only) || compass.is_none();
        if self.gate.disturbed {
            self.stats.disturbed_windows += 1;
        }
        Judged {
            verdict,
            was_disturbed,
        }
    }

    /// A disturbance that changes the horizontal intensity H by d is at
    /// least d strong in the horizontal plane, where it turns the field by
    /// asin(d/H); the vertical part of a disturbance (steel floors shield
    /// mostly that) does not turn the compass. At least the compass's
    /// residual: the test did fire.
    fn field_deflection(&self, raw: Horizontal, verdict: &Verdict) -> f64 {
        let h = self.calibration.current.apply(raw).norm().max(1.0);
        let deviation = self
            .gate
            .expected_horizontal_ut
            .map_or(verdict.norm_deviation_ut, |expected| (h - expected).abs());
        (deviation / h)
            .min(1.0)
            .asin()
            .max(self.settings.compass_residual_deg.to_radians())
    }

    /// What the fixes share from one to the next is the compass deviation
    /// the Kalman filter carries (correlated, so that it is not read as a
    /// bias), not noise of each fix: the calibration residual, what the
    /// detection missed (likelier in a mostly disturbed stretch), and a
    /// steady field's deflection, a bound within which any angle is as
    /// likely, so its sigma is bound/√3.
    fn set_compass_deviation(&mut self, compass: Option<CompassReading>) {
        let residual = self.settings.compass_residual_deg.to_radians();
        let missed = compass.map_or(0.0, |c| self.missed_disturbance_rad(c.raw));
        self.fusion.filter.set_systematic_sigma(
            residual
                .hypot(self.gate.disturbed_share.share() * missed)
                .hypot(self.gate.field_deflection_rad / 3f64.sqrt()),
        );
    }

    /// Largest compass error of a disturbance below the detection
    /// thresholds: atan(threshold / horizontal field), rad.
    fn missed_disturbance_rad(&self, raw: Horizontal) -> f64 {
        let d = &self.settings.disturbance;
        (d.rms_threshold_ut.max(d.norm_threshold_ut)
            / self.calibration.current.apply(raw).norm().max(1.0))
        .atan()
    }

    /// A disturbed window: when the disturbance just began the bridge
    /// restarts from the last good window; the compass will have to
    /// requalify, also on a walk that starts disturbed (aligned on a
    /// disturbed compass).
    pub(super) fn on_disturbed_window(&mut self, t_ns: u64, was_disturbed: bool) {
        if self.fusing() && self.fusion.filter.aligned() && self.gate.disturbed {
            if !was_disturbed {
                self.restart_bridge();
            }
            if self.gate.quarantine.is_none() {
                self.gate.quarantine = Some(Quarantine {
                    since_ns: t_ns,
                    agreeing_windows: 0,
                });
            }
        }
    }

    /// After a new calibration, the first clean window sets the gyro
    /// azimuth on its compass: this window's compass only, the previous
    /// one used the old calibration.
    pub(super) fn realign_on_new_calibration(
        &mut self,
        t_ns: u64,
        compass: Option<CompassReading>,
        gyro_mean: f64,
    ) {
        if let Some(c) = compass
            && !self.gate.disturbed
            && self.gate.realign
            && self.fusing()
        {
            self.gate.realign = false;
            let fix = AzimuthFix {
                azimuth_rad: c.azimuth_rad,
                sigma_rad: c.sigma_rad,
                t_ns,
            };
            let shift = wrap_pi(c.azimuth_rad - gyro_mean);
            let filter = &mut self.fusion.filter;
            filter.align(AzimuthFix {
                azimuth_rad: wrap_two_pi(filter.azimuth() + shift),
                ..fix
            });
            self.fusion.restart_offset_rad += shift;
            self.fusion.anchor_on_compass(c.raw);
        }
    }

    /// The agreement a requalifying compass must show: the update
    /// threshold, or what the bridged gyro itself may be off by (2σ) when
    /// that is more (a hand-held unit's gyro bridging a turn with a bias
    /// still uncertain cannot agree within the threshold with the right
    /// compass either).
    pub(super) fn requalify_threshold(&self) -> f64 {
        self.settings
            .bias
            .kalman_update_threshold_deg
            .to_radians()
            .max(2.0 * self.fusion.filter.sigma_azimuth())
    }

    /// The quarantine, while it lasts: the field is stable again but may be
    /// stably wrong (the paper resumes the compass here), so until it
    /// agrees with the bridged gyro for a few windows, or the bridge is as
    /// long as a gyro can be trusted, the statistical gate does not apply.
    pub(super) fn quarantined(&self, t_ns: u64) -> Option<Quarantine> {
        self.gate
            .quarantine
            .filter(|q| t_ns.saturating_sub(q.since_ns) as f64 * 1e-9 < self.settings.max_bridge_s)
    }

    /// A fix considered during a quarantine counts towards requalifying.
    pub(super) fn requalify(&mut self, quarantined: Option<Quarantine>, considered: Considered) {
        self.gate.quarantine = Quarantine::after(quarantined, considered);
    }

    /// A clean compass fix was refused. Only a disagreement the bridged
    /// gyro's own uncertainty can explain (3σ) counts: a gyro known to a
    /// few degrees is right against a field that is steadily, but wrongly,
    /// deflected. A steady field the gates kept refusing, window after
    /// window, with one and the same innovation, means the gyro azimuth is
    /// off (aligned during a disturbance, or bridged too long), not the
    /// compass: it is set back on the compass; the bias stays.
    /// True when the gyro azimuth was set back on the compass.
    pub(super) fn on_refused(
        &mut self,
        t_ns: u64,
        innovation_rad: f64,
        fix_sigma_rad: f64,
    ) -> bool {
        self.stats.rejected_fixes += 1;
        let due = self.gate.refused.add(innovation_rad, fix_sigma_rad);
        let refused = self.gate.refused;
        if due && refused.mean().abs() <= 3.0 * self.fusion.filter.sigma_azimuth() {
            let sigma = fix_sigma_rad.hypot(refused.spread());
            let filter = &mut self.fusion.filter;
            filter.align(AzimuthFix {
                azimuth_rad: wrap_two_pi(filter.azimuth() + filter.deviation() + refused.mean()),
                sigma_rad: sigma,
                t_ns,
            });
            self.gate.quarantine = None;
            self.gate.refused = Refused::default();
            self.fusion.last_bias_update_ns = Some(t_ns);
            self.stats.realignments += 1;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::DisturbedShare;
    use approx::assert_relative_eq;

    #[test]
    fn nothing_walked_is_not_a_clean_place() {
        assert_relative_eq!(DisturbedShare::default().share(), 0.5);
    }

    #[test]
    fn the_share_follows_the_places_walked_and_never_reaches_zero() {
        let mut share = DisturbedShare::default();
        for _ in 0..200 {
            share.observe(false);
        }
        // 20 windows remembered, 1 imagined disturbed of 22.
        assert_relative_eq!(share.share(), 1.0 / 22.0, max_relative = 1e-3);
        for _ in 0..200 {
            share.observe(true);
        }
        assert_relative_eq!(share.share(), 21.0 / 22.0, max_relative = 1e-3);
        // Half of the windows disturbed: a half.
        let mut mixed = DisturbedShare::default();
        for k in 0..400 {
            mixed.observe(k % 2 == 0);
        }
        assert_relative_eq!(mixed.share(), 0.5, max_relative = 0.05);
    }
}
