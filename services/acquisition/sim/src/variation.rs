//! A unit, a walker and a GNSS receiver drawn per seed: what makes two
//! seeds two different people with two different devices, not the same
//! device with other noise.
//!
//! Drawn from streams of their own ([`Stream::Unit`], [`Stream::Walker`],
//! [`Stream::Receiver`]), so the other subsystems' numbers stay as they
//! were; every value is drawn whatever the ranges (a zero range draws 0),
//! so changing one range never shifts another's draw.

use crate::SimError;
use crate::rng::{Rng, Stream, stream};
use crate::settings::{SimSettings, URBAN_CROSSINGS, in_range};

/// Step length at the usual walking speed per metre of body height (the
/// common anthropometric rule, ≈ 0.41-0.42 for adults).
pub const STEP_LENGTH_PER_HEIGHT: f64 = 0.415;

/// How much the unit, the walker and the receiver vary from seed to seed.
/// Each value is drawn uniformly; `±x` ranges are centred on the ideal
/// (0, or 1 for scale factors), `[min, max]` ranges are absolute.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct UnitVariation {
    /// Draw the unit, the walker and the receiver from the seed. The drawn
    /// values replace `mag.hard_iron_ut`, `mag.soft_iron`,
    /// `mag.misalignment_deg`, `mounting.pitch_deg` and `roll_deg`, the
    /// gyro's turn-on bias and scale factors (`gyro.turn_on_bias_std_dps`,
    /// `gyro.scale_factor_std_pct`), `gait.cadence_hz`, the centre of the
    /// leg speeds, `gait.leg_length_m`, `gait.pendulum_k`,
    /// `gait.step_asymmetry_pct`,
    /// `route.urban_crossing_waits_s`, and `gnss.open_sky_sigma_m`,
    /// `urban_sigma_m`, `correlation_time_s`, `multipath_per_min` and
    /// `multipath_error_m`;
    /// false uses those settings as they are. Default true.
    pub enabled: bool,
    /// Hard iron, each axis uniform in ±this, µT. Default 20.
    pub hard_iron_ut: f64,
    /// Soft iron, each diagonal term 1 + uniform in ±this, %. Default 8.
    pub soft_iron_scale_pct: f64,
    /// Soft iron, each cross term uniform in ±this (the matrix is
    /// symmetric), %. Default 3.
    pub soft_iron_cross_pct: f64,
    /// Mounting pitch and roll, each uniform in ±this, degrees. Default 5.
    pub mounting_deg: f64,
    /// Magnetometer axes against the IMU's: roll, pitch and yaw each
    /// uniform in ±this, degrees. Default 2.
    pub mag_misalignment_deg: f64,
    /// Gyro turn-on bias, each axis uniform in ±this, °/s. Default 0.5.
    pub gyro_turn_on_bias_dps: f64,
    /// Gyro scale-factor error, each axis uniform in ±this, % (the
    /// cross-axis terms stay as `gyro.cross_axis_std_pct` draws them). Default 1.
    pub gyro_scale_factor_pct: f64,
    /// Height of the walker, [min, max], m. The usual speed is
    /// 0.415·height·cadence (step length 0.415·height); the legs' speeds
    /// spread around it by the width of `gait.speed_min_mps`..`speed_max_mps`.
    /// Default [1.55, 1.95].
    pub walker_height_m: [f64; 2],
    /// Cadence of the walker at the usual speed, [min, max], steps per
    /// second. Default [1.65, 2.0].
    pub walker_cadence_hz: [f64; 2],
    /// Leg length of the walker per body height, [min, max] (`gait.leg_length_m`
    /// is this times the height). Default [0.50, 0.56].
    pub walker_leg_length_per_height: [f64; 2],
    /// The walker's step length over the pendulum's chord, [min, max]
    /// (`gait.pendulum_k`: how a person's double support lengthens the
    /// step). Default [1.1, 1.4].
    pub walker_pendulum_k: [f64; 2],
    /// Share of the urban walk's street crossings where the walker waits
    /// (`route.urban_crossing_waits_s`), each crossing drawn on its own. Default 0.5.
    pub walker_crossing_stop_share: f64,
    /// How long a wait at a crossing lasts, [min, max], s. Default [5, 30].
    pub walker_crossing_wait_s: [f64; 2],
    /// Left/right difference of the walker's steps, [min, max], %
    /// (`gait.step_asymmetry_pct`; healthy adults: a few %). Default [0, 6].
    pub walker_step_asymmetry_pct: [f64; 2],
    /// GNSS horizontal RMS of the correlated error under open sky, [min, max], m. Default [1.5, 3].
    pub gnss_open_sky_sigma_m: [f64; 2],
    /// GNSS horizontal RMS of the correlated error in streets, [min, max], m. Default [3, 6].
    pub gnss_urban_sigma_m: [f64; 2],
    /// GNSS correlation time of the position error, [min, max], s. Default [15, 60].
    pub gnss_correlation_time_s: [f64; 2],
    /// GNSS multipath bursts per minute in streets, [min, max]. Default [0, 1].
    pub gnss_multipath_per_min: [f64; 2],
    /// GNSS multipath bursts' largest peak error, [min, max], m. Default [6, 20].
    pub gnss_multipath_error_m: [f64; 2],
}

impl Default for UnitVariation {
    fn default() -> Self {
        Self {
            enabled: true,
            hard_iron_ut: 20.0,
            soft_iron_scale_pct: 8.0,
            soft_iron_cross_pct: 3.0,
            mounting_deg: 5.0,
            mag_misalignment_deg: 2.0,
            gyro_turn_on_bias_dps: 0.5,
            gyro_scale_factor_pct: 1.0,
            walker_height_m: [1.55, 1.95],
            walker_cadence_hz: [1.65, 2.0],
            walker_leg_length_per_height: [0.50, 0.56],
            walker_pendulum_k: [1.1, 1.4],
            walker_crossing_stop_share: 0.5,
            walker_crossing_wait_s: [5.0, 30.0],
            walker_step_asymmetry_pct: [0.0, 6.0],
            gnss_open_sky_sigma_m: [1.5, 3.0],
            gnss_urban_sigma_m: [3.0, 6.0],
            gnss_correlation_time_s: [15.0, 60.0],
            gnss_multipath_per_min: [0.0, 1.0],
            gnss_multipath_error_m: [6.0, 20.0],
        }
    }
}

/// The sensor unit drawn for one seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnUnit {
    /// Hard iron, body frame, µT.
    pub hard_iron_ut: [f64; 3],
    /// Soft iron, rows (symmetric).
    pub soft_iron: [[f64; 3]; 3],
    /// Mounting pitch (nose up positive), degrees.
    pub mounting_pitch_deg: f64,
    /// Mounting roll (right side down positive), degrees.
    pub mounting_roll_deg: f64,
    /// Magnetometer axes against the body axes, (roll, pitch, yaw) degrees.
    pub mag_misalignment_deg: [f64; 3],
    /// Gyro turn-on bias, °/s.
    pub gyro_turn_on_bias_dps: [f64; 3],
    /// Gyro scale-factor error per axis, %.
    pub gyro_scale_factor_pct: [f64; 3],
}

/// The walker drawn for one seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnWalker {
    /// Body height, m.
    pub height_m: f64,
    /// Cadence at the usual speed, steps per second.
    pub cadence_hz: f64,
    /// Usual speed (the centre of the leg speeds), m/s.
    pub speed_mps: f64,
    /// Leg length, m.
    pub leg_length_m: f64,
    /// Step length over the pendulum's chord.
    pub pendulum_k: f64,
    /// Waits at the urban walk's street crossings, s (0: walked through).
    pub crossing_waits_s: [f64; URBAN_CROSSINGS],
    /// Left/right difference of the steps, %.
    pub step_asymmetry_pct: f64,
}

/// The GNSS receiver drawn for one seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnReceiver {
    /// Horizontal RMS of the correlated error under open sky, m.
    pub open_sky_sigma_m: f64,
    /// Horizontal RMS of the correlated error in streets, m.
    pub urban_sigma_m: f64,
    /// Correlation time of the position error, s.
    pub correlation_time_s: f64,
    /// Multipath bursts per minute in streets.
    pub multipath_per_min: f64,
    /// Multipath bursts' largest peak error, m.
    pub multipath_error_m: f64,
}

/// Everything drawn for one seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drawn {
    /// The sensor unit.
    pub unit: DrawnUnit,
    /// The walker.
    pub walker: DrawnWalker,
    /// The GNSS receiver.
    pub receiver: DrawnReceiver,
}

/// Uniform in ±half.
fn symmetric(rng: &mut Rng, half: f64) -> f64 {
    rng.uniform(-half, half)
}

/// Uniform in [min, max].
fn between(rng: &mut Rng, [min, max]: [f64; 2]) -> f64 {
    rng.uniform(min, max)
}

impl UnitVariation {
    /// The unit, walker and receiver of `seed` (whether or not `enabled`).
    pub fn draw(&self, seed: u64) -> Drawn {
        Drawn {
            unit: self.draw_unit(&mut stream(seed, Stream::Unit)),
            walker: self.draw_walker(&mut stream(seed, Stream::Walker)),
            receiver: self.draw_receiver(&mut stream(seed, Stream::Receiver)),
        }
    }

    fn draw_unit(&self, rng: &mut Rng) -> DrawnUnit {
        let mut axes = |half: f64| [(); 3].map(|()| symmetric(rng, half));
        let hard_iron_ut = axes(self.hard_iron_ut);
        let scale = axes(self.soft_iron_scale_pct / 100.0);
        // (xy, xz, yz)
        let [xy, xz, yz] = axes(self.soft_iron_cross_pct / 100.0);
        let [sx, sy, sz] = scale.map(|s| 1.0 + s);
        let mag_misalignment_deg = axes(self.mag_misalignment_deg);
        let gyro_turn_on_bias_dps = axes(self.gyro_turn_on_bias_dps);
        let gyro_scale_factor_pct = axes(self.gyro_scale_factor_pct);
        let [mounting_pitch_deg, mounting_roll_deg, _] = axes(self.mounting_deg);
        DrawnUnit {
            hard_iron_ut,
            soft_iron: [[sx, xy, xz], [xy, sy, yz], [xz, yz, sz]],
            mounting_pitch_deg,
            mounting_roll_deg,
            mag_misalignment_deg,
            gyro_turn_on_bias_dps,
            gyro_scale_factor_pct,
        }
    }

    fn draw_walker(&self, rng: &mut Rng) -> DrawnWalker {
        let height_m = between(rng, self.walker_height_m);
        let cadence_hz = between(rng, self.walker_cadence_hz);
        let leg_per_height = between(rng, self.walker_leg_length_per_height);
        let pendulum_k = between(rng, self.walker_pendulum_k);
        let crossing_waits_s = [(); URBAN_CROSSINGS].map(|()| {
            let stops = rng.uniform(0.0, 1.0) < self.walker_crossing_stop_share;
            let wait = between(rng, self.walker_crossing_wait_s);
            if stops { wait } else { 0.0 }
        });
        let step_asymmetry_pct = between(rng, self.walker_step_asymmetry_pct);
        DrawnWalker {
            height_m,
            cadence_hz,
            speed_mps: STEP_LENGTH_PER_HEIGHT * height_m * cadence_hz,
            leg_length_m: leg_per_height * height_m,
            pendulum_k,
            crossing_waits_s,
            step_asymmetry_pct,
        }
    }

    fn draw_receiver(&self, rng: &mut Rng) -> DrawnReceiver {
        DrawnReceiver {
            open_sky_sigma_m: between(rng, self.gnss_open_sky_sigma_m),
            urban_sigma_m: between(rng, self.gnss_urban_sigma_m),
            correlation_time_s: between(rng, self.gnss_correlation_time_s),
            multipath_per_min: between(rng, self.gnss_multipath_per_min),
            multipath_error_m: between(rng, self.gnss_multipath_error_m),
        }
    }

    /// Rejects ranges no unit could have (negative widths, min above max,
    /// a soft iron that could be singular), naming the field.
    pub(crate) fn validate(&self) -> Result<(), SimError> {
        in_range("variation.hard_iron_ut", self.hard_iron_ut, 0.0, 200.0)?;
        in_range(
            "variation.soft_iron_scale_pct",
            self.soft_iron_scale_pct,
            0.0,
            30.0,
        )?;
        in_range(
            "variation.soft_iron_cross_pct",
            self.soft_iron_cross_pct,
            0.0,
            10.0,
        )?;
        in_range("variation.mounting_deg", self.mounting_deg, 0.0, 30.0)?;
        in_range(
            "variation.mag_misalignment_deg",
            self.mag_misalignment_deg,
            0.0,
            10.0,
        )?;
        in_range(
            "variation.gyro_turn_on_bias_dps",
            self.gyro_turn_on_bias_dps,
            0.0,
            10.0,
        )?;
        in_range(
            "variation.gyro_scale_factor_pct",
            self.gyro_scale_factor_pct,
            0.0,
            10.0,
        )?;
        ordered("variation.walker_height_m", self.walker_height_m, 1.0, 2.3)?;
        ordered(
            "variation.walker_cadence_hz",
            self.walker_cadence_hz,
            1.0,
            3.0,
        )?;
        ordered(
            "variation.walker_leg_length_per_height",
            self.walker_leg_length_per_height,
            0.4,
            0.65,
        )?;
        ordered(
            "variation.walker_pendulum_k",
            self.walker_pendulum_k,
            0.8,
            2.0,
        )?;
        in_range(
            "variation.walker_crossing_stop_share",
            self.walker_crossing_stop_share,
            0.0,
            1.0,
        )?;
        ordered(
            "variation.walker_crossing_wait_s",
            self.walker_crossing_wait_s,
            0.0,
            600.0,
        )?;
        ordered(
            "variation.walker_step_asymmetry_pct",
            self.walker_step_asymmetry_pct,
            0.0,
            20.0,
        )?;
        ordered(
            "variation.gnss_open_sky_sigma_m",
            self.gnss_open_sky_sigma_m,
            0.0,
            100.0,
        )?;
        ordered(
            "variation.gnss_urban_sigma_m",
            self.gnss_urban_sigma_m,
            0.0,
            200.0,
        )?;
        ordered(
            "variation.gnss_correlation_time_s",
            self.gnss_correlation_time_s,
            1.0,
            1e6,
        )?;
        ordered(
            "variation.gnss_multipath_per_min",
            self.gnss_multipath_per_min,
            0.0,
            10.0,
        )?;
        ordered(
            "variation.gnss_multipath_error_m",
            self.gnss_multipath_error_m,
            0.0,
            200.0,
        )
    }
}

/// Checks a `[min, max]` range: both inside `[lo, hi]`, min ≤ max.
fn ordered(name: &'static str, [min, max]: [f64; 2], lo: f64, hi: f64) -> Result<(), SimError> {
    in_range(name, min, lo, hi)?;
    in_range(name, max, lo, hi)?;
    if min <= max {
        Ok(())
    } else {
        Err(SimError::InvalidSetting {
            name,
            reason: format!("[{min}, {max}]: the minimum is above the maximum"),
        })
    }
}

impl Drawn {
    /// `settings` with the drawn values in place of the fixed ones (the
    /// gyro's turn-on bias and scale factors are drawn by the gyro itself,
    /// see [`DrawnUnit::gyro_turn_on_bias_dps`]; the simulator puts them in).
    pub(crate) fn apply(&self, settings: &SimSettings) -> SimSettings {
        let mut s = settings.clone();
        let unit = &self.unit;
        s.mag.hard_iron_ut = unit.hard_iron_ut;
        s.mag.soft_iron = unit.soft_iron;
        s.mag.misalignment_deg = unit.mag_misalignment_deg;
        s.mounting.pitch_deg = unit.mounting_pitch_deg;
        s.mounting.roll_deg = unit.mounting_roll_deg;
        let half_spread = 0.5 * (s.gait.speed_max_mps - s.gait.speed_min_mps);
        s.gait.cadence_hz = self.walker.cadence_hz;
        s.gait.speed_min_mps = self.walker.speed_mps - half_spread;
        s.gait.speed_max_mps = self.walker.speed_mps + half_spread;
        s.gait.leg_length_m = self.walker.leg_length_m;
        s.gait.pendulum_k = self.walker.pendulum_k;
        s.route.urban_crossing_waits_s = self.walker.crossing_waits_s;
        s.gait.step_asymmetry_pct = self.walker.step_asymmetry_pct;
        s.gnss.open_sky_sigma_m = self.receiver.open_sky_sigma_m;
        s.gnss.urban_sigma_m = self.receiver.urban_sigma_m;
        s.gnss.correlation_time_s = self.receiver.correlation_time_s;
        s.gnss.multipath_per_min = self.receiver.multipath_per_min;
        s.gnss.multipath_error_m = self.receiver.multipath_error_m;
        s
    }

    /// The `# key: value` lines a recording of this run carries, so that a
    /// calibration can be compared with the truth offline.
    pub(crate) fn metadata(&self) -> Vec<(String, String)> {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.6}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let u = &self.unit;
        let soft: Vec<f64> = u.soft_iron.iter().flatten().copied().collect();
        let w = &self.walker;
        let r = &self.receiver;
        [
            ("true_hard_iron_ut", list(&u.hard_iron_ut)),
            ("true_soft_iron", list(&soft)),
            ("true_mounting_pitch_deg", list(&[u.mounting_pitch_deg])),
            ("true_mounting_roll_deg", list(&[u.mounting_roll_deg])),
            ("true_mag_misalignment_deg", list(&u.mag_misalignment_deg)),
            ("true_gyro_turn_on_bias_dps", list(&u.gyro_turn_on_bias_dps)),
            ("true_gyro_scale_factor_pct", list(&u.gyro_scale_factor_pct)),
            ("walker_height_m", list(&[w.height_m])),
            ("walker_cadence_hz", list(&[w.cadence_hz])),
            ("walker_speed_mps", list(&[w.speed_mps])),
            ("walker_leg_length_m", list(&[w.leg_length_m])),
            ("walker_pendulum_k", list(&[w.pendulum_k])),
            ("walker_crossing_waits_s", list(&w.crossing_waits_s)),
            ("walker_step_asymmetry_pct", list(&[w.step_asymmetry_pct])),
            ("gnss_open_sky_sigma_m", list(&[r.open_sky_sigma_m])),
            ("gnss_urban_sigma_m", list(&[r.urban_sigma_m])),
            ("gnss_correlation_time_s", list(&[r.correlation_time_s])),
            ("gnss_multipath_per_min", list(&[r.multipath_per_min])),
            ("gnss_multipath_error_m", list(&[r.multipath_error_m])),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    fn within(value: f64, half: f64) -> bool {
        value.abs() <= half
    }

    #[test]
    fn two_hundred_seeds_stay_inside_the_stated_ranges() {
        let v = UnitVariation::default();
        for seed in 0..200 {
            let Drawn {
                unit: u,
                walker: w,
                receiver: r,
            } = v.draw(seed);
            assert!(u.hard_iron_ut.iter().all(|&h| within(h, 20.0)), "{u:?}");
            for (i, row) in u.soft_iron.iter().enumerate() {
                for (j, &s) in row.iter().enumerate() {
                    if i == j {
                        assert!(within(s - 1.0, 0.08), "{u:?}");
                    } else {
                        assert!(within(s, 0.03), "{u:?}");
                        assert_eq!(s, u.soft_iron[j][i], "symmetric");
                    }
                }
            }
            assert!(within(u.mounting_pitch_deg, 5.0) && within(u.mounting_roll_deg, 5.0));
            assert!(u.mag_misalignment_deg.iter().all(|&a| within(a, 2.0)));
            assert!(u.gyro_turn_on_bias_dps.iter().all(|&b| within(b, 0.5)));
            assert!(u.gyro_scale_factor_pct.iter().all(|&k| within(k, 1.0)));
            assert!((1.55..=1.95).contains(&w.height_m), "{w:?}");
            assert!((1.65..=2.0).contains(&w.cadence_hz), "{w:?}");
            // an adult's usual walking speed
            assert!((1.0..=1.7).contains(&w.speed_mps), "{w:?}");
            assert!((1.5..=3.0).contains(&r.open_sky_sigma_m), "{r:?}");
            assert!((3.0..=6.0).contains(&r.urban_sigma_m), "{r:?}");
            assert!((15.0..=60.0).contains(&r.correlation_time_s), "{r:?}");
        }
    }

    #[test]
    fn the_ranges_are_used_not_just_respected() {
        // Over 200 seeds each value comes near both ends of its range.
        let v = UnitVariation::default();
        let draws: Vec<Drawn> = (0..200).map(|s| v.draw(s)).collect();
        let span = |f: &dyn Fn(&Drawn) -> f64| {
            let (lo, hi) = draws
                .iter()
                .map(f)
                .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
            hi - lo
        };
        assert!(span(&|d| d.unit.hard_iron_ut[0]) > 36.0);
        assert!(span(&|d| d.unit.hard_iron_ut[2]) > 36.0);
        assert!(span(&|d| d.unit.soft_iron[1][1]) > 0.14);
        assert!(span(&|d| d.unit.soft_iron[0][2]) > 0.05);
        assert!(span(&|d| d.unit.mounting_roll_deg) > 9.0);
        assert!(span(&|d| d.unit.gyro_turn_on_bias_dps[2]) > 0.9);
        assert!(span(&|d| d.walker.height_m) > 0.35);
        assert!(span(&|d| d.receiver.correlation_time_s) > 40.0);
    }

    #[test]
    fn every_seed_is_its_own_unit_and_the_same_seed_the_same_unit() {
        let v = UnitVariation::default();
        let draws: Vec<Drawn> = (0..200).map(|s| v.draw(s)).collect();
        for (i, a) in draws.iter().enumerate() {
            for b in draws.get(i + 1..).unwrap() {
                assert_ne!(a.unit.hard_iron_ut, b.unit.hard_iron_ut);
                assert_ne!(a.walker, b.walker);
                assert_ne!(a.receiver, b.receiver);
            }
        }
        assert_eq!(v.draw(17), v.draw(17));
    }

    #[test]
    fn a_range_changed_shifts_no_other_draw() {
        let v = UnitVariation::default();
        let narrow = UnitVariation {
            hard_iron_ut: 0.0,
            walker_height_m: [1.7, 1.7],
            ..v.clone()
        };
        let (a, b) = (v.draw(5), narrow.draw(5));
        assert_eq!(b.unit.hard_iron_ut, [0.0; 3]);
        assert_eq!(a.unit.soft_iron, b.unit.soft_iron);
        assert_eq!(a.unit.gyro_turn_on_bias_dps, b.unit.gyro_turn_on_bias_dps);
        assert_eq!(a.walker.cadence_hz, b.walker.cadence_hz);
        assert_eq!(a.receiver, b.receiver);
    }

    #[test]
    fn applied_values_replace_the_fixed_settings() {
        let settings = SimSettings::default();
        let drawn = settings.variation.draw(3);
        let s = drawn.apply(&settings);
        assert_eq!(s.mag.hard_iron_ut, drawn.unit.hard_iron_ut);
        assert_eq!(s.mag.soft_iron, drawn.unit.soft_iron);
        assert_eq!(s.mag.misalignment_deg, drawn.unit.mag_misalignment_deg);
        assert_eq!(s.mounting.pitch_deg, drawn.unit.mounting_pitch_deg);
        assert_eq!(s.mounting.roll_deg, drawn.unit.mounting_roll_deg);
        assert_eq!(s.gait.cadence_hz, drawn.walker.cadence_hz);
        let centre = 0.5 * (s.gait.speed_min_mps + s.gait.speed_max_mps);
        assert!((centre - drawn.walker.speed_mps).abs() < 1e-12);
        let width = s.gait.speed_max_mps - s.gait.speed_min_mps;
        let fixed = settings.gait.speed_max_mps - settings.gait.speed_min_mps;
        assert!((width - fixed).abs() < 1e-12);
        assert_eq!(s.gnss.urban_sigma_m, drawn.receiver.urban_sigma_m);
        assert!(s.validate().is_ok());
    }

    #[test]
    fn bad_ranges_are_refused_by_name() {
        let bad = UnitVariation {
            walker_cadence_hz: [2.0, 1.7],
            ..UnitVariation::default()
        };
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("variation.walker_cadence_hz"), "{err}");
        let bad = UnitVariation {
            hard_iron_ut: -1.0,
            ..UnitVariation::default()
        };
        assert!(bad.validate().is_err());
    }
}
