//! Bias fusion (paper §3): the bias filter's step prediction, the compass
//! fixes it considers, the bridge restarted from the last good window when
//! a disturbance begins, and the bias initialised on a straight line.

use super::HeadingEstimator;
use super::measurement::CompassReading;
use super::output::Stride;
use super::window::{StepRecord, Window};
use crate::angles::{wrap_pi, wrap_two_pi};
use crate::bias::{AzimuthFix, BiasFilter, Considered, initial_bias};
use crate::compass::Horizontal;
use crate::{AzimuthSource, HeadingSettings};

/// A bias measured at rest (eq. 3.5).
#[derive(Debug, Clone, Copy)]
pub(super) struct RestBias {
    pub(super) t_ns: u64,
    pub(super) bias_radps: f64,
    pub(super) sigma_radps: f64,
}

/// The bias filter and what its updates left.
#[derive(Debug, Clone, Copy)]
pub(super) struct BiasFusion {
    pub(super) filter: BiasFilter,
    /// What a bridge restart or a realignment moved the gyro azimuth by,
    /// rad, still to apply to the window's mean.
    pub(super) restart_offset_rad: f64,
    pub(super) last_bias_update_ns: Option<u64>,
    pub(super) last_rest: Option<RestBias>,
    /// The compasses the filter's azimuth came from (its alignment, its
    /// updates, a realignment), each with its share of it: a calibration
    /// learnt later moves the filter by what it moves them. The filter
    /// stays in the compass's frame: a GNSS course comes into it with what
    /// the calibration does not know of the frame in its sigma.
    pub(super) anchors: Anchors,
    /// How well that compass frame is known, rad: what the calibration
    /// still leaves open at the anchors' fields (as of the last window),
    /// by their shares.
    pub(super) frame_sigma_rad: f64,
}

/// Most compass fields a filter's azimuth is remembered to rest on: the
/// smallest share of one more joins the field nearest to it (the fields
/// of one straight are alike).
const ANCHORS: usize = 4;

/// The raw horizontal fields of the compass fixes the filter's azimuth
/// rests on, each with its share of it, together in [0, 1]: an alignment
/// on a compass makes one whole, an update with gain K takes K of every
/// older one's share and gives it to its own field, and a GNSS course,
/// which knows true north and not the compass's frame, takes K of every
/// share away. A new calibration moves the filter by each share of what
/// it moves that field's azimuth: a filter that courses have already put
/// right is not moved again, and one fix taken while turning (its field
/// averaged around the arc, inside the ellipse, where a small change of
/// the hard iron turns the azimuth a lot) moves it by its own gain's
/// worth, not as if the whole azimuth rested on it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Anchors {
    fields: [Option<(Horizontal, f64)>; ANCHORS],
}

impl Anchors {
    /// The whole azimuth rests on the compass whose raw field is `raw`.
    fn only(raw: Horizontal) -> Self {
        let mut anchors = Self::default();
        anchors.fields[0] = Some((raw, 1.0));
        anchors
    }

    /// Every share scaled by `factor`.
    fn scale(&mut self, factor: f64) {
        for (_, share) in self.fields.iter_mut().flatten() {
            *share *= factor;
        }
    }

    /// An update with gain `k` on the compass whose raw field is `raw`.
    fn add(&mut self, raw: Horizontal, k: f64) {
        if !(k > 0.0 && k <= 1.0) {
            return;
        }
        self.scale(1.0 - k);
        if let Some(free) = self.fields.iter_mut().find(|f| f.is_none()) {
            *free = Some((raw, k));
            return;
        }
        // Full: of the remembered fields and the new one, the smallest
        // share joins the field nearest to it.
        let share = |f: &Option<(Horizontal, f64)>| f.map_or(0.0, |(_, s)| s);
        let Some((smallest, least)) = self
            .fields
            .iter()
            .enumerate()
            .map(|(i, f)| (i, share(f)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return;
        };
        let (joining, joining_share) = if k <= least {
            (raw, k)
        } else {
            match self
                .fields
                .get_mut(smallest)
                .and_then(|slot| slot.replace((raw, k)))
            {
                Some(freed) => freed,
                None => return,
            }
        };
        let distance = |h: &Horizontal| (h.hx_ut - joining.hx_ut).hypot(h.hy_ut - joining.hy_ut);
        let nearest = self
            .fields
            .iter_mut()
            .flatten()
            .min_by(|a, b| distance(&a.0).total_cmp(&distance(&b.0)));
        if let Some((_, share)) = nearest {
            *share += joining_share;
        }
    }

    /// Σ share · `f(field)`.
    pub(super) fn weighed(&self, f: impl Fn(Horizontal) -> f64) -> f64 {
        self.fields
            .iter()
            .flatten()
            .map(|&(raw, s)| s * f(raw))
            .sum()
    }
}

impl BiasFusion {
    /// A bias measured at rest at `t_ns` (eq. 3.5) goes into the filter.
    pub(super) fn observe_rest(&mut self, t_ns: u64, bias_radps: f64, sigma_radps: f64) {
        self.filter.observe_bias(bias_radps, sigma_radps);
        self.last_rest = Some(RestBias {
            t_ns,
            bias_radps,
            sigma_radps,
        });
        self.last_bias_update_ns = Some(t_ns);
    }

    pub(super) fn new(settings: &HeadingSettings) -> Self {
        Self {
            filter: BiasFilter::new(settings.bias),
            restart_offset_rad: 0.0,
            last_bias_update_ns: None,
            last_rest: None,
            anchors: Anchors::default(),
            frame_sigma_rad: 0.0,
        }
    }

    /// The filter's azimuth was set on the compass whose raw field is `raw`.
    pub(super) fn anchor_on_compass(&mut self, raw: Horizontal) {
        self.anchors = Anchors::only(raw);
    }

    /// A compass update moved the azimuth from `before_rad` for an
    /// innovation `innovation_rad`: the update's gain K of the azimuth
    /// rests on that compass now.
    pub(super) fn updated_on_compass(
        &mut self,
        raw: Horizontal,
        before_rad: f64,
        innovation_rad: f64,
    ) {
        let k = self.gain(before_rad, innovation_rad);
        self.anchors.add(raw, k);
    }

    /// A GNSS course update moved the azimuth from `before_rad` for an
    /// innovation `innovation_rad`: its gain K of what rested on the
    /// compass frame rests on true north now.
    pub(super) fn updated_on_course(&mut self, before_rad: f64, innovation_rad: f64) {
        let k = self.gain(before_rad, innovation_rad);
        self.anchors.scale(1.0 - k);
    }

    /// An update moved the azimuth from `before_rad` to the filter's now
    /// for an innovation `innovation_rad`: its gain, in [0, 1].
    fn gain(&self, before_rad: f64, innovation_rad: f64) -> f64 {
        if !(innovation_rad.abs() >= 1e-9) {
            return 0.0;
        }
        let moved = crate::angles::wrap_pi(self.filter.azimuth() - before_rad);
        let k = moved / innovation_rad;
        if k.is_finite() {
            k.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// A compass sigma without its residual (and what the calibration does not
/// know yet), which the bias filter carries as the compass deviation
/// (correlated from fix to fix), not as fix noise.
fn white_sigma(sigma_rad: f64, residual_rad: f64) -> f64 {
    (sigma_rad * sigma_rad - residual_rad * residual_rad)
        .max(0.0)
        .sqrt()
}

impl HeadingEstimator {
    /// The frame's sigma, after the anchors or the calibration changed.
    pub(super) fn refresh_frame_sigma(&mut self) {
        let calibration = &self.calibration;
        self.fusion.frame_sigma_rad = self
            .fusion
            .anchors
            .weighed(|raw| calibration.sigma_rad(raw));
    }

    /// True when the bias filter fuses the compass (the fused source).
    pub(super) fn fusing(&self) -> bool {
        self.settings.azimuth_source == AzimuthSource::Fused
    }

    pub(super) fn since_bias_update_s(&self, t_ns: u64) -> f64 {
        self.fusion
            .last_bias_update_ns
            .map_or(f64::INFINITY, |u| t_ns.saturating_sub(u) as f64 * 1e-9)
    }

    /// The bias filter's prediction over the window (since the previous
    /// one ended), unless the compass alone is in use.
    pub(super) fn predict_bias(&mut self, t_ns: u64, w: &Window, previous: Option<StepRecord>) {
        let duration = previous.map_or(w.seconds_s, |p| t_ns.saturating_sub(p.t_ns) as f64 * 1e-9);
        if self.settings.azimuth_source != AzimuthSource::Compass {
            self.fusion.filter.predict_step(duration);
        }
    }

    /// A clean window's compass offered to the bias filter, over the stride
    /// when there is one.
    pub(super) fn fuse_compass(
        &mut self,
        t_ns: u64,
        reading: CompassReading,
        stride: Option<Stride>,
        gyro_mean: f64,
        rms_ut: f64,
    ) {
        let (c_stride, g_stride) = stride.map_or((reading.azimuth_rad, gyro_mean), |s| {
            (s.compass_rad, s.gyro_rad)
        });
        let fix = self.compass_fix(t_ns, reading, c_stride, rms_ut);
        let threshold = self.requalify_threshold();
        let quarantined = self.quarantined(t_ns);
        let before = self.fusion.filter.azimuth();
        let considered =
            self.consider_compass(fix, c_stride, g_stride, quarantined.is_some(), threshold);
        self.requalify(quarantined, considered);
        match considered {
            Considered::Updated(outcome) => {
                self.fusion.last_bias_update_ns = Some(t_ns);
                self.fusion
                    .updated_on_compass(reading.raw, before, outcome.innovation_rad);
                self.stats.compass_updates += 1;
                self.gate.refused = Default::default();
            }
            Considered::Rejected { innovation_rad } => {
                if self.on_refused(t_ns, innovation_rad, fix.sigma_rad) {
                    self.fusion.anchor_on_compass(reading.raw);
                }
            }
            Considered::NotDue => {}
        }
    }

    /// The fix of a clean window. A field whose magnitude wanders by `rms`
    /// below the threshold may turn by as much: atan(rms / H) joins the
    /// compass's sigma (the fixes of a hand-held unit in a building are not
    /// the clean ones of a belt outdoors). The residual and the deflection
    /// are in the filter's deviation, not in the fix's sigma.
    fn compass_fix(
        &self,
        t_ns: u64,
        reading: CompassReading,
        azimuth_rad: f64,
        rms_ut: f64,
    ) -> AzimuthFix {
        let horizontal = self.calibration.current.apply(reading.raw).norm().max(1.0);
        let wander = (rms_ut / horizontal).atan();
        AzimuthFix {
            azimuth_rad,
            sigma_rad: white_sigma(
                reading.sigma_rad,
                self.settings
                    .compass_residual_deg
                    .to_radians()
                    .hypot(reading.calibration_sigma_rad),
            )
            .hypot(wander),
            t_ns,
        }
    }

    /// At rest, an azimuth-only update. A requalifying compass (Kalman)
    /// within the threshold corrects the azimuth only too: a bias learned
    /// from a fix that may still be disturbed, over the long baseline of a
    /// bridge, would carry its error into every bridge after it; beyond
    /// the threshold it is gated by it.
    fn consider_compass(
        &mut self,
        fix: AzimuthFix,
        c_stride: f64,
        g_stride: f64,
        quarantined: bool,
        threshold: f64,
    ) -> Considered {
        let kalman = self.settings.bias.method == crate::BiasMethod::Kalman;
        let filter = &mut self.fusion.filter;
        if self.standstill.still() {
            filter.consider_at_rest(fix, g_stride)
        } else if quarantined && kalman {
            let innovation = wrap_pi(c_stride - g_stride - filter.deviation());
            if innovation.abs() > threshold {
                filter.consider_gated(fix, g_stride, Some(threshold))
            } else {
                filter.consider_at_rest(fix, g_stride)
            }
        } else {
            filter.consider_gated(fix, g_stride, quarantined.then_some(threshold))
        }
    }

    /// A disturbance just began. The detection looks at the last windows,
    /// so the compass may already have pulled the filter for a few of them:
    /// the bias filter restarts from its state at the end of the last good
    /// window and carries on with the gyroscope alone (paper §3.1: from the
    /// last good azimuth). A bias measured at rest since then owes nothing
    /// to the compass: it applies first, so that the bridge integrates with
    /// it.
    pub(super) fn restart_bridge(&mut self) {
        let back = self
            .settings
            .disturbance
            .window_steps
            .max(self.settings.disturbance.rate_window_steps);
        // The current window is not in the history yet: `back - 1` back is
        // the oldest window of the detection, one more is the last good one.
        let Some(good) = self.windows.history.back(back.saturating_sub(1)) else {
            return;
        };
        let mut filter = good.filter;
        if let Some(rest) = self.fusion.last_rest
            && rest.t_ns > good.t_ns
        {
            filter.observe_bias(rest.bias_radps, rest.sigma_radps);
        }
        let m = &self.motion;
        filter.propagate_block(
            m.raw_integral_rad - good.raw_integral_rad,
            m.seconds_s - good.seconds_s,
            m.samples.saturating_sub(good.samples) as f64,
        );
        filter.predict_step(m.seconds_s - good.seconds_s);
        self.fusion.restart_offset_rad = wrap_pi(filter.azimuth() - self.fusion.filter.azimuth());
        self.fusion.filter = filter;
        // What the fixes since then gave the compass frame goes with them.
        self.fusion.anchors = good.anchors;
    }

    /// The window's mean gyro azimuth, moved by a bridge restart (when the
    /// filter fuses).
    pub(super) fn window_gyro_after_restart(&mut self, gyro_mean: f64) -> f64 {
        if !self.fusing() {
            return gyro_mean;
        }
        let moved = wrap_two_pi(gyro_mean + self.fusion.restart_offset_rad);
        self.fusion.restart_offset_rad = 0.0;
        moved
    }

    /// Eq. (3.5) on a straight line: while the bias is still unknown, a few
    /// steps walked straight (the compass steady) give the mean raw rate
    /// over the whole stretch, less the compass's own change over it. One
    /// window alone would not do: a hand-held or pocketed unit sways by
    /// tens of degrees within a step, so one window's mean rate is off by
    /// degrees per second. The sigma is what the compass can tell over the
    /// stretch (its spread, at least the residual, at both ends).
    pub(super) fn straight_line_initialisation(&mut self, w: &Window, compass: Option<f64>) {
        if self.fusion.filter.bias_known() || self.gate.disturbed || w.seconds_s <= 0.0 {
            return;
        }
        let Some(now) = compass else {
            return;
        };
        let Some((start, spread)) = self.straight_stretch(now) else {
            return;
        };
        let m = &self.motion;
        let seconds = m.seconds_s - start.seconds_s;
        let turned = start.compass_rad.map_or(0.0, |c| wrap_pi(now - c));
        let rate = (m.raw_integral_rad - start.raw_integral_rad - turned) / seconds;
        if spread < 3f64.to_radians() && seconds > 0.0 && rate.is_finite() {
            let samples = m.samples.saturating_sub(start.samples);
            let (b, sigma) = initial_bias(
                rate,
                samples,
                self.settings.bias.gyro_noise_dps.to_radians(),
            );
            let compass = std::f64::consts::SQRT_2
                * spread.max(self.settings.compass_residual_deg.to_radians())
                / seconds;
            self.fusion
                .filter
                .initialise_bias(b, sigma.hypot(compass).max(0.2f64.to_radians()));
            self.fusion.last_bias_update_ns = Some(w.start_ns);
            self.stats.bias_initialisations += 1;
        }
    }

    /// The oldest of the last windows, all with a compass, and the
    /// compass's largest distance from `now` over them, rad.
    fn straight_stretch(&self, now: f64) -> Option<(StepRecord, f64)> {
        const STEPS: usize = 6;
        let mut spread: f64 = 0.0;
        let mut oldest = None;
        for k in 0..STEPS {
            match self.windows.history.back(k) {
                Some(r) if r.compass_rad.is_some() => {
                    spread = spread.max(r.compass_rad.map_or(0.0, |c| wrap_pi(c - now).abs()));
                    oldest = Some(r);
                }
                _ => return None,
            }
        }
        Some((oldest?, spread))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn field(hx_ut: f64, hy_ut: f64) -> Horizontal {
        Horizontal { hx_ut, hy_ut }
    }

    /// What a calibration moves each field's azimuth by: only the field
    /// `moved` turns, by 10°.
    fn turns_only(moved: Horizontal) -> impl Fn(Horizontal) -> f64 {
        move |raw| {
            if raw == moved {
                10f64.to_radians()
            } else {
                0.0
            }
        }
    }

    #[test]
    fn a_fix_moves_the_filter_by_its_gain_not_as_if_all_rested_on_it() {
        let straight = field(20.0, 0.0);
        let turning = field(8.0, 6.0);
        let mut anchors = Anchors::only(straight);
        anchors.add(turning, 0.1);
        // A new calibration turning the turning window's azimuth by 10°
        // moves the filter by its tenth of the azimuth.
        assert_relative_eq!(
            anchors.weighed(turns_only(turning)),
            1f64.to_radians(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            anchors.weighed(turns_only(straight)),
            9f64.to_radians(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn a_course_takes_its_gain_off_every_compass() {
        let mut anchors = Anchors::only(field(20.0, 0.0));
        anchors.add(field(0.0, 20.0), 0.5);
        anchors.scale(1.0 - 0.4);
        assert_relative_eq!(anchors.weighed(|_| 1.0), 0.6, epsilon = 1e-12);
    }

    #[test]
    fn a_fix_smaller_than_every_share_joins_its_nearest_field() {
        let near = field(0.0, 20.0);
        let mut anchors = Anchors::only(field(20.0, 0.0));
        for raw in [near, field(-20.0, 0.0), field(0.0, -20.0)] {
            anchors.add(raw, 0.25);
        }
        let before = anchors.weighed(turns_only(near));
        anchors.add(field(1.0, 19.0), 0.01);
        assert_relative_eq!(
            anchors.weighed(turns_only(near)),
            before * 0.99 + 0.01 * 10f64.to_radians(),
            epsilon = 1e-12
        );
        // Neither a NaN nor a negative gain changes anything.
        let kept = anchors;
        anchors.add(near, f64::NAN);
        anchors.add(near, -0.5);
        assert_eq!(anchors, kept);
    }

    #[test]
    fn fixes_beyond_the_slots_join_the_nearest_field_and_keep_their_share() {
        let first = field(20.0, 0.0);
        let mut anchors = Anchors::only(first);
        let mut rest_on_first = 1.0;
        for k in 0..3 {
            anchors.add(field(-20.0, f64::from(k)), 0.2);
            rest_on_first *= 0.8;
        }
        // Full: the next fix frees the smallest share, which joins the
        // field nearest to it; nothing is lost.
        let before = anchors.weighed(|_| 1.0);
        anchors.add(field(-20.0, 3.0), 0.2);
        assert_relative_eq!(
            anchors.weighed(|_| 1.0),
            before * 0.8 + 0.2,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            anchors.weighed(turns_only(first)),
            rest_on_first * 0.8 * 10f64.to_radians(),
            epsilon = 1e-12
        );
    }
}
