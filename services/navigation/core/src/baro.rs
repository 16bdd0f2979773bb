//! Barometric altitude: pressure to height (ISA), a small Kalman filter on
//! height and vertical speed that smooths the noise and rejects spikes,
//! the calibration at a known point (the start, a landmark) or by GNSS
//! heights, the floor with hysteresis, and the time since calibration that
//! the altimetric reliability and the height's sigma grow with.

use crate::{SettingsError, check_each, named, positive};

/// Barometer settings (`[navigation.baro]`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct BaroSettings {
    /// Use the barometer (default true).
    pub enabled: bool,
    /// 1-sigma of one height from the pressure, m (default 0.3: 3.6 Pa).
    pub noise_m: f64,
    /// 1-sigma of the vertical acceleration the filter allows, m/s² (default 0.3).
    pub accel_sigma_mps2: f64,
    /// Drift of the absolute height from atmospheric change, m per hour (default 3).
    pub drift_m_per_h: f64,
    /// A height further than this many sigmas from the prediction is a spike (default 5).
    pub spike_sigmas: f64,
    /// After this many seconds of rejected heights in a row, the filter
    /// restarts on the new level (default 3).
    pub restart_after_s: f64,
    /// The calibration stays reliable this long, s (Table 2 time logic; default 900).
    pub calibration_valid_s: f64,
    /// Height of one floor, m (default 3.0).
    pub floor_height_m: f64,
    /// A vertical speed above this while walking marks steps on stairs, m/s (default 0.12).
    pub stairs_speed_mps: f64,
}

impl Default for BaroSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            noise_m: 0.3,
            accel_sigma_mps2: 0.3,
            drift_m_per_h: 3.0,
            spike_sigmas: 5.0,
            restart_after_s: 3.0,
            calibration_valid_s: 900.0,
            floor_height_m: 3.0,
            stairs_speed_mps: 0.12,
        }
    }
}

impl BaroSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        check_each(
            &named!(self, "baro.": noise_m, accel_sigma_mps2, spike_sigmas, restart_after_s,
                calibration_valid_s, floor_height_m, stairs_speed_mps),
            positive,
            "> 0",
        )?;
        check_each(
            &named!(self, "baro.": restart_after_s),
            |v| v <= 3600.0,
            "0..3600 s (above 0)",
        )?;
        check_each(
            &named!(self, "baro.": calibration_valid_s),
            |v| v <= 86_400.0,
            "0..86400 s (above 0)",
        )?;
        if !(self.drift_m_per_h >= 0.0 && self.drift_m_per_h < 1000.0) {
            return Err(OutOfRange("baro.drift_m_per_h", "0..1000"));
        }
        Ok(())
    }
}

/// Height of the ISA standard atmosphere at `pressure_pa`, m.
pub fn isa_height_m(pressure_pa: f64) -> f64 {
    44_330.77 * (1.0 - (pressure_pa / 101_325.0).powf(0.190_263))
}

/// What a pressure sample did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaroOutcome {
    /// Fused.
    Accepted,
    /// Invalid or a spike: not used.
    Rejected,
    /// The first sample, or a restart on a new level after persistent rejections.
    Started,
}

/// The barometric altimeter.
#[derive(Debug, Clone, PartialEq)]
pub struct Altimeter {
    settings: BaroSettings,
    /// Height (ISA, uncalibrated), vertical speed.
    h: f64,
    v: f64,
    p: [[f64; 2]; 2],
    last_t_ns: Option<u64>,
    rejected_since_ns: Option<u64>,
    /// Up of the ISA height zero: up = h + up_offset.
    up_offset: f64,
    offset_var: f64,
    calibrated_ns: Option<u64>,
    floor: i32,
}

impl Altimeter {
    /// An altimeter with `settings`.
    pub fn new(settings: BaroSettings) -> Self {
        Self {
            settings,
            h: 0.0,
            v: 0.0,
            p: [[0.0; 2]; 2],
            last_t_ns: None,
            rejected_since_ns: None,
            up_offset: 0.0,
            offset_var: 0.0,
            calibrated_ns: None,
            floor: 0,
        }
    }

    /// A height is known (at least one pressure fused).
    pub fn is_running(&self) -> bool {
        self.last_t_ns.is_some()
    }

    fn predict(&mut self, t_ns: u64) {
        let Some(last) = self.last_t_ns else {
            return;
        };
        let dt = (t_ns.saturating_sub(last) as f64 * 1e-9).min(60.0);
        if dt <= 0.0 {
            return;
        }
        self.h += self.v * dt;
        let q = self.settings.accel_sigma_mps2.powi(2);
        let [[a, b], [_, d]] = self.p;
        let a2 = a + 2.0 * dt * b + dt * dt * d + q * dt.powi(4) / 4.0;
        let b2 = b + dt * d + q * dt.powi(3) / 2.0;
        let d2 = d + q * dt * dt;
        self.p = [[a2, b2], [b2, d2]];
        // A random walk that reaches drift_m_per_h after an hour.
        self.offset_var += self.settings.drift_m_per_h.powi(2) * dt / 3600.0;
        self.last_t_ns = Some(t_ns);
    }

    fn start(&mut self, t_ns: u64, h: f64) {
        let up_before = self.is_running().then_some(self.h + self.up_offset);
        self.h = h;
        self.v = 0.0;
        let r = self.settings.noise_m.powi(2);
        self.p = [[r, 0.0], [0.0, 0.25]];
        self.last_t_ns = Some(t_ns);
        self.rejected_since_ns = None;
        match up_before {
            // First sample: the start is up = 0.
            None => {
                self.up_offset = -h;
                self.calibrated_ns = Some(t_ns);
            }
            // A restart keeps the up it had: the level shift is not a climb.
            Some(up) => self.up_offset = up - h,
        }
    }

    /// A pressure at `t_ns`; `flagged_invalid` when acquisition marked it.
    pub fn on_pressure(
        &mut self,
        t_ns: u64,
        pressure_pa: f64,
        flagged_invalid: bool,
    ) -> BaroOutcome {
        if !self.settings.enabled
            || flagged_invalid
            || !pressure_pa.is_finite()
            || !(30_000.0..=115_000.0).contains(&pressure_pa)
        {
            return BaroOutcome::Rejected;
        }
        if self.last_t_ns.is_some_and(|last| t_ns < last) {
            return BaroOutcome::Rejected;
        }
        let z = isa_height_m(pressure_pa);
        if !self.is_running() {
            self.start(t_ns, z);
            return BaroOutcome::Started;
        }
        self.predict(t_ns);
        let r = self.settings.noise_m.powi(2);
        let [[a, b], [_, d]] = self.p;
        let s = a + r;
        let y = z - self.h;
        if y * y > self.settings.spike_sigmas.powi(2) * s {
            let since = *self.rejected_since_ns.get_or_insert(t_ns);
            let restart_ns = (self.settings.restart_after_s * 1e9) as u64;
            if t_ns.saturating_sub(since) >= restart_ns {
                self.start(t_ns, z);
                return BaroOutcome::Started;
            }
            return BaroOutcome::Rejected;
        }
        self.rejected_since_ns = None;
        let (k0, k1) = (a / s, b / s);
        self.h += k0 * y;
        self.v += k1 * y;
        self.p = [
            [(1.0 - k0) * a, (1.0 - k0) * b],
            [(1.0 - k0) * b, d - k1 * b],
        ];
        BaroOutcome::Accepted
    }

    /// Up from the start, m, with its 1-sigma; None before the first pressure.
    pub fn up(&self) -> Option<(f64, f64)> {
        self.is_running().then(|| {
            (
                self.h + self.up_offset,
                (self.p[0][0] + self.offset_var).max(0.0).sqrt(),
            )
        })
    }

    /// Vertical speed, m/s.
    pub fn vertical_speed_mps(&self) -> f64 {
        if self.is_running() { self.v } else { 0.0 }
    }

    /// The walker is on stairs (vertical speed above the threshold).
    pub fn on_stairs(&self) -> bool {
        self.vertical_speed_mps().abs() > self.settings.stairs_speed_mps
    }

    /// A known up (m from the start, 1-sigma `sigma_m`) at `t_ns`: a
    /// landmark, or the start. Resets the time since calibration.
    pub fn calibrate(&mut self, t_ns: u64, up_m: f64, sigma_m: f64) {
        if !self.is_running() || !up_m.is_finite() {
            return;
        }
        self.up_offset = up_m - self.h;
        self.offset_var = sigma_m.max(0.0).powi(2);
        self.calibrated_ns = Some(t_ns);
    }

    /// A GNSS up (m from the start, 1-sigma `sigma_m`, already inflated
    /// for its time correlation): weighted into the calibration; gated at
    /// `gate_chi2`. True when used.
    pub fn gnss_up(&mut self, t_ns: u64, up_m: f64, sigma_m: f64, gate_chi2: f64) -> bool {
        if !self.is_running() || !up_m.is_finite() || !(sigma_m > 0.0) {
            return false;
        }
        let r = sigma_m * sigma_m;
        let s = self.offset_var + self.p[0][0] + r;
        let y = up_m - (self.h + self.up_offset);
        if y * y > gate_chi2 * s {
            return false;
        }
        let k = self.offset_var / s;
        self.up_offset += k * y;
        self.offset_var *= 1.0 - k;
        // GNSS heights bound the drift: the calibration is recent again
        // once they pin it to better than a floor's worth.
        if self.offset_var.sqrt() < 0.5 * self.settings.floor_height_m {
            self.calibrated_ns = Some(t_ns);
        }
        true
    }

    /// Seconds since the last calibration at `t_ns` (None: never).
    pub fn since_calibration_s(&self, t_ns: u64) -> Option<f64> {
        self.calibrated_ns
            .map(|c| t_ns.saturating_sub(c) as f64 * 1e-9)
    }

    /// The calibration is within its validity interval at `t_ns`.
    pub fn calibration_valid(&self, t_ns: u64) -> bool {
        self.since_calibration_s(t_ns)
            .is_some_and(|s| s <= self.settings.calibration_valid_s)
    }

    /// Updates and returns the floor (0 at the start), with a hysteresis
    /// of 20 % of a floor; the bool is true when it changed.
    pub fn floor(&mut self) -> (i32, bool) {
        let Some((up, _)) = self.up() else {
            return (self.floor, false);
        };
        let level = up / self.settings.floor_height_m;
        let before = self.floor;
        if (level - f64::from(self.floor)).abs() > 0.7 {
            let rounded = level.round();
            if rounded.abs() < 1e6 {
                self.floor = rounded as i32;
            }
        }
        (self.floor, self.floor != before)
    }
}

/// A height known at a point, up of the reference, m.
#[derive(Debug, Clone, Copy, PartialEq)]
struct KnownUp {
    up_m: f64,
    sigma_m: f64,
}

/// The navigator's barometer step: the altimeter, and the height a
/// restarted navigator calibrates it to at its first pressure.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BaroAiding {
    /// The altimeter (steps read its height, floor and stairs; fixes
    /// calibrate it).
    pub altimeter: Altimeter,
    /// Up to calibrate the barometer to at its first pressure (a resume).
    resume_up: Option<KnownUp>,
}

impl BaroAiding {
    /// An altimeter with `settings`, nothing to resume.
    pub fn new(settings: BaroSettings) -> Self {
        Self {
            altimeter: Altimeter::new(settings),
            resume_up: None,
        }
    }

    /// A pressure sample; once one is used, a pending resume height
    /// calibrates the altimeter.
    pub fn on_pressure(&mut self, t_ns: u64, pa: f64, invalid: bool) -> BaroOutcome {
        let outcome = self.altimeter.on_pressure(t_ns, pa, invalid);
        if outcome != BaroOutcome::Rejected
            && let Some(known) = self.resume_up.take()
        {
            self.altimeter.calibrate(t_ns, known.up_m, known.sigma_m);
        }
        outcome
    }

    /// A predecessor's up (m, NaN: none), to calibrate to at the first
    /// pressure; known to 1 m.
    pub fn resume_at(&mut self, up_m: f64) {
        self.resume_up = up_m.is_finite().then_some(KnownUp { up_m, sigma_m: 1.0 });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pressure at height `h` in the ISA.
    fn pressure(h: f64) -> f64 {
        101_325.0 * (1.0 - h / 44_330.77).powf(1.0 / 0.190_263)
    }

    fn feed(a: &mut Altimeter, t0: f64, t1: f64, h: impl Fn(f64) -> f64) {
        let mut t = t0;
        while t < t1 {
            a.on_pressure((t * 1e9) as u64, pressure(h(t)), false);
            t += 0.04;
        }
    }

    #[test]
    fn isa_round_trips() {
        for h in [-100.0, 0.0, 400.0, 2000.0] {
            assert!((isa_height_m(pressure(h)) - h).abs() < 1e-6);
        }
    }

    #[test]
    fn climbing_a_floor_is_seen_and_counted() {
        let mut a = Altimeter::new(BaroSettings::default());
        feed(&mut a, 0.0, 10.0, |_| 400.0);
        assert!(a.up().unwrap().0.abs() < 0.05);
        assert_eq!(a.floor(), (0, false));
        // 3.06 m of stairs in 12 s, then level again.
        feed(&mut a, 10.0, 22.0, |t| 400.0 + 0.255 * (t - 10.0));
        assert!(a.on_stairs(), "{}", a.vertical_speed_mps());
        feed(&mut a, 22.0, 30.0, |_| 403.06);
        assert!(!a.on_stairs());
        let (up, sigma) = a.up().unwrap();
        assert!((up - 3.06).abs() < 0.1, "{up}");
        assert!(sigma < 0.3);
        assert_eq!(a.floor(), (1, true));
        assert_eq!(a.floor(), (1, false));
    }

    #[test]
    fn a_pressure_spike_is_rejected_and_a_lasting_shift_restarts_without_a_climb() {
        let mut a = Altimeter::new(BaroSettings::default());
        feed(&mut a, 0.0, 5.0, |_| 400.0);
        assert_eq!(
            a.on_pressure(5_000_000_000, pressure(400.0) - 500.0, false),
            BaroOutcome::Rejected
        );
        assert_eq!(
            a.on_pressure(5_040_000_000, f64::NAN, false),
            BaroOutcome::Rejected
        );
        assert_eq!(
            a.on_pressure(5_080_000_000, pressure(400.0), true),
            BaroOutcome::Rejected
        );
        assert!(a.up().unwrap().0.abs() < 0.1);
        // The level shifts by 40 m for good (a sensor glitch): after the
        // restart delay the filter follows, keeping the up it had.
        feed(&mut a, 5.12, 12.0, |_| 440.0);
        let (up, _) = a.up().unwrap();
        assert!(up.abs() < 0.5, "{up}");
    }

    #[test]
    fn the_calibration_ages_and_a_known_point_renews_it() {
        let mut a = Altimeter::new(BaroSettings::default());
        feed(&mut a, 0.0, 1.0, |_| 400.0);
        assert!(a.calibration_valid(800_000_000_000));
        assert!(!a.calibration_valid(1_000_000_000_000));
        a.calibrate(950_000_000_000, 2.0, 0.1);
        assert!(a.calibration_valid(1_000_000_000_000));
        assert!((a.up().unwrap().0 - 2.0).abs() < 1e-9);
    }
}
