//! GNSS-course aiding: the course over ground as a bias-filter fix while
//! the compass is disturbed, and the unit's misalignment against the
//! walking direction learnt from it on straight walking.

use super::HeadingEstimator;
use crate::CourseInput;
use crate::angles::{wrap_pi, wrap_two_pi};
use crate::bias::{AzimuthFix, Considered};

/// GNSS course minus the unit's compass azimuth, averaged on straight
/// walking (Welford).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Misalignment {
    samples: u32,
    mean_rad: f64,
    m2_rad2: f64,
}

impl Misalignment {
    pub(super) fn add(&mut self, x_rad: f64) {
        self.samples += 1;
        let d = x_rad - self.mean_rad;
        self.mean_rad += d / f64::from(self.samples);
        self.m2_rad2 += d * (x_rad - self.mean_rad);
    }

    /// The estimate once it is both well sampled and significant, rad.
    pub(super) fn applied(&self, min_samples: u32) -> f64 {
        if self.samples < min_samples.max(2) {
            return 0.0;
        }
        let n = f64::from(self.samples);
        let standard_error = (self.m2_rad2 / (n - 1.0)).max(0.0).sqrt() / n.sqrt();
        if self.mean_rad.abs() > 2.0 * standard_error {
            self.mean_rad
        } else {
            0.0
        }
    }
}

/// The GNSS course in use.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct CourseAiding {
    /// The latest usable course.
    pub(super) latest: Option<CourseInput>,
    pub(super) misalignment: Misalignment,
    /// The last bias update was the course's.
    pub(super) last_update_from_gnss: bool,
}

impl HeadingEstimator {
    /// A GNSS course over ground (used at the next steps).
    pub fn on_course(&mut self, course: CourseInput) {
        let g = &self.settings.gnss;
        if g.enabled && course.course_rad.is_finite() && course.speed_mps >= g.min_speed_mps {
            self.course.latest = Some(course);
        }
    }

    /// The misalignment of the unit against the walking direction estimated
    /// from GNSS course and applied, rad.
    pub fn misalignment_rad(&self) -> f64 {
        if self.settings.gnss.estimate_misalignment {
            self.course
                .misalignment
                .applied(self.settings.gnss.misalignment_min_samples)
        } else {
            0.0
        }
    }

    pub(super) fn course_sigma(&self, course: &CourseInput) -> f64 {
        let g = &self.settings.gnss;
        (g.speed_sigma_mps / course.speed_mps.max(0.1)).max(g.min_course_sigma_deg.to_radians())
    }

    pub(super) fn recent_course(&self, t_ns: u64, within_s: f64) -> Option<CourseInput> {
        self.course
            .latest
            .filter(|c| t_ns.abs_diff(c.t_ns) as f64 * 1e-9 <= within_s)
    }

    /// A clean compass window on a straight line (`turned_rad` since the
    /// last window) against a recent course: one more misalignment sample.
    pub(super) fn learn_misalignment(&mut self, t_ns: u64, compass_rad: f64, turned_rad: f64) {
        // While the calibration is learnt, compass − course is its error,
        // not the unit's misalignment.
        if let Some(course) = self.recent_course(t_ns, 1.0)
            && turned_rad.abs() < 2f64.to_radians()
            && self.calibration.status.phase == crate::CalibrationPhase::Calibrated
        {
            self.course
                .misalignment
                .add(wrap_pi(compass_rad - course.course_rad));
        }
    }

    /// The compass is disturbed: the GNSS course keeps the gyro honest. Only
    /// the Kalman filter weighs a fix: the other methods take it as truth,
    /// and a course at walking speed is too noisy for that.
    pub(super) fn fuse_course(&mut self, t_ns: u64, gyro_reference_rad: f64) {
        if self.fusion.filter.method() != crate::BiasMethod::Kalman {
            return;
        }
        let Some(course) = self.recent_course(t_ns, 1.0) else {
            return;
        };
        let sigma = self.course_sigma(&course);
        let fix = AzimuthFix {
            azimuth_rad: wrap_two_pi(course.course_rad + self.misalignment_rad()),
            sigma_rad: sigma,
            t_ns,
        };
        if let Considered::Updated(_) = self.fusion.filter.consider_course(fix, gyro_reference_rad)
        {
            self.course.last_update_from_gnss = true;
            self.fusion.last_bias_update_ns = Some(t_ns);
            self.stats.gnss_updates += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn misalignment_applies_only_when_significant() {
        let mut m = Misalignment::default();
        for k in 0..40 {
            m.add(if k % 2 == 0 { 0.01 } else { -0.01 });
        }
        assert_eq!(m.applied(30), 0.0);
        let mut m = Misalignment::default();
        for k in 0..40 {
            m.add(0.05 + if k % 2 == 0 { 0.01 } else { -0.01 });
        }
        assert!((m.applied(30) - 0.05).abs() < 1e-9);
    }
}
