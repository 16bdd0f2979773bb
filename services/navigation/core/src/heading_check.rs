//! The heading's sigma checked against the fixes.
//!
//! A heading wrong by more than it says (a compass that believes an
//! unknown hard iron, a deviation it does not know of) turns the dead
//! reckoning, and the filter, told that the error is small, lets the
//! track run off across the fixes: it takes their disagreement for the
//! receiver's slowly varying error, or rejects them. The fixes can see it:
//! over a minute (`heading_check_window_s`), the path walked along the
//! heading's own azimuths is the fixes' path turned by the heading's
//! error. The rotation that best maps one onto the other (a 2-D Procrustes
//! fit of a rotation and a scale on centred paths, so the receiver's
//! common offset and the step scale drop out) measures that error, with a
//! sigma from the fixes' scatter about the fitted path (their accuracy at
//! least), the path's extent and how many independent receiver errors the
//! window holds.
//!
//! Beyond what the heading's sigma and its own allow, the heading is
//! doubted: the filter's azimuth error gets the variance the rotation
//! shows as its floor, so the fixes correct it through the cross-track
//! drift it makes. Once the heading agrees again the doubt decays with a
//! time constant of one window, and is dropped when it is within the
//! heading's own sigma.

use crate::GnssSettings;
use heapless::HistoryBuf;

/// Pairs kept; a pair is taken at most every `window / CAPACITY`.
const CAPACITY: usize = 128;

/// A path that spreads less than this (RMS about its centre, m) holds no
/// rotation worth measuring (a walker standing, or pacing on the spot).
const MIN_EXTENT_M: f64 = 10.0;

/// Fewest pairs a rotation is fitted on.
const MIN_PAIRS: usize = 8;

/// Where the walker was at a fix, by the fix and by the heading's path.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pair {
    t_ns: u64,
    fix: (f64, f64),
    path: (f64, f64),
    /// Distance walked along the path so far, m.
    walked_m: f64,
    hacc_m2: f64,
    /// The heading's variance on the steps before it, rad².
    heading_var: f64,
}

/// The path walked along the heading's own azimuths: what the dead
/// reckoning would be with no correction from the fixes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct HeadingPath {
    /// East, m.
    pub east_m: f64,
    /// North, m.
    pub north_m: f64,
    /// Modelled distance along it, m.
    pub walked_m: f64,
    /// The heading's variance on the last step, rad².
    pub heading_var: f64,
}

impl HeadingPath {
    /// One step of `length_m` along the heading's `azimuth_rad`, known to
    /// `sigma_rad`.
    pub fn step(&mut self, length_m: f64, azimuth_rad: f64, sigma_rad: f64) {
        let (s, c) = azimuth_rad.sin_cos();
        self.east_m += length_m * s;
        self.north_m += length_m * c;
        self.walked_m += length_m.abs();
        self.heading_var = sigma_rad * sigma_rad;
    }

    /// A step taken back (a pivot found on the spot).
    pub fn undo(&mut self, east_m: f64, north_m: f64) {
        self.east_m -= east_m;
        self.north_m -= north_m;
        self.walked_m -= east_m.hypot(north_m);
    }
}

/// The rotation from the heading's path to the fixes'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rotation {
    /// What to add to the heading's azimuths, rad.
    pub correction_rad: f64,
    /// Its 1-sigma from the fixes, rad.
    pub sigma_rad: f64,
    /// The heading's mean variance over the window, rad².
    pub heading_var: f64,
}

impl Rotation {
    /// The rotation is beyond what the heading and the fit allow.
    fn beyond(&self, gate_chi2: f64) -> bool {
        self.correction_rad * self.correction_rad
            > gate_chi2 * (self.heading_var + self.sigma_rad * self.sigma_rad)
    }
}

/// The check's state between fixes.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct HeadingCheck {
    /// The latest pairs, oldest first (a fixed ring: no allocation).
    pairs: HistoryBuf<Pair, CAPACITY>,
    /// The variance the heading is doubted with, rad² (0: none).
    doubt_rad2: f64,
}

impl HeadingCheck {
    /// A fix placed at `fix` (east, north, m) with accuracy `hacc_m`, the
    /// heading's path at `path`. Returns the variance the heading is
    /// doubted with from now on, rad² (0: it is believed).
    pub fn fix(
        &mut self,
        g: &GnssSettings,
        t_ns: u64,
        fix: (f64, f64),
        hacc_m: f64,
        path: &HeadingPath,
    ) -> f64 {
        let window_s = g.heading_check_window_s;
        let since_s = self
            .pairs
            .recent()
            .map_or(f64::INFINITY, |p| t_ns.saturating_sub(p.t_ns) as f64 * 1e-9);
        if since_s < window_s / CAPACITY as f64 {
            return self.doubt_rad2;
        }
        self.pairs.write(Pair {
            t_ns,
            fix,
            path: (path.east_m, path.north_m),
            walked_m: path.walked_m,
            hacc_m2: hacc_m * hacc_m,
            heading_var: path.heading_var,
        });
        // Once what is left of the doubt is within the heading's own
        // sigma, the heading is believed again (after a first fix, or a
        // long outage, nothing is left).
        let faded = if since_s.is_finite() {
            self.doubt_rad2 * (-since_s / window_s).exp()
        } else {
            0.0
        };
        let faded = if faded > path.heading_var { faded } else { 0.0 };
        self.doubt_rad2 = match self.rotation(g, t_ns) {
            Some(r) if r.beyond(g.heading_check_gate_chi2) => r.correction_rad * r.correction_rad,
            _ => faded,
        };
        self.doubt_rad2
    }

    /// The heading is doubted (by more than its own sigma).
    pub fn doubted(&self) -> bool {
        self.doubt_rad2 > 0.0
    }

    /// The pairs within the window before `t_ns`, oldest first.
    fn recent(&self, t_ns: u64, window_s: f64) -> impl Iterator<Item = &Pair> + Clone {
        self.pairs
            .oldest_ordered()
            .filter(move |p| t_ns.saturating_sub(p.t_ns) as f64 * 1e-9 <= window_s)
    }

    /// The rotation fitted over the window before `t_ns`; None when the
    /// window holds too few pairs or too little of a path.
    pub fn rotation(&self, g: &GnssSettings, t_ns: u64) -> Option<Rotation> {
        let pairs = self.recent(t_ns, g.heading_check_window_s);
        let (mut n, mut fix, mut path) = (0usize, (0.0, 0.0), (0.0, 0.0));
        let (mut hacc_m2, mut heading_var) = (0.0, 0.0);
        let (mut first, mut last) = (None::<&Pair>, None::<&Pair>);
        for p in pairs.clone() {
            n += 1;
            fix = (fix.0 + p.fix.0, fix.1 + p.fix.1);
            path = (path.0 + p.path.0, path.1 + p.path.1);
            hacc_m2 += p.hacc_m2;
            heading_var += p.heading_var;
            first = first.or(Some(p));
            last = Some(p);
        }
        let (first, last) = (first?, last?);
        if n < MIN_PAIRS {
            return None;
        }
        let count = n as f64;
        let (fix, path) = (
            (fix.0 / count, fix.1 / count),
            (path.0 / count, path.1 / count),
        );
        let centred = |p: &Pair| {
            (
                (p.path.0 - path.0, p.path.1 - path.1),
                (p.fix.0 - fix.0, p.fix.1 - fix.1),
            )
        };
        let (mut spread, mut dot, mut cross, mut fixes) = (0.0, 0.0, 0.0, 0.0);
        for ((pe, pn), (fe, f_n)) in pairs.map(centred) {
            spread += pe * pe + pn * pn;
            dot += pe * fe + pn * f_n;
            cross += pe * f_n - pn * fe;
            fixes += fe * fe + f_n * f_n;
        }
        if spread < count * MIN_EXTENT_M * MIN_EXTENT_M {
            return None;
        }
        // What the fit of a rotation and a scale leaves: the fixes' own
        // scatter about the fitted path. A heading error turns the whole
        // path and leaves the receiver's noise (a step scale error is
        // fitted away); a multipath burst pulls a stretch of fixes aside,
        // turns the fit a little, and leaves itself.
        // The fitted path's spread: the path's, times the scale squared.
        let fitted = (dot * dot + cross * cross) / spread;
        if !(fitted > 0.0) {
            return None;
        }
        let residual = (fixes - fitted).max(0.0);
        // A receiver's error changes little within its correlation time
        // or distance: the window holds that many independent errors.
        let span_s = last.t_ns.saturating_sub(first.t_ns) as f64 * 1e-9;
        // (The distance as the fixes measure it: the path's, scaled.)
        let span_m = (last.walked_m - first.walked_m) * (fitted / spread).sqrt();
        let independent = (span_s / g.correlation_s)
            .max(span_m / g.correlation_m)
            .clamp(1.0, count);
        // Per axis: half of each fix's horizontal variance, or what the
        // fit left when that is more (2 axes; offset, turn and scale fitted).
        let axis_var = (hacc_m2 / count / 2.0).max(residual / (2.0 * count - 4.0));
        // Turning the path counter-clockwise lowers its azimuths.
        Some(Rotation {
            correction_rad: -cross.atan2(dot),
            sigma_rad: (axis_var * count / (independent * fitted)).sqrt(),
            heading_var: heading_var / count,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn settings() -> GnssSettings {
        GnssSettings::default()
    }

    /// Walks an L (60 m north, 60 m east) at 1.4 m/s with a fix a second;
    /// the heading's azimuths are off by `error_deg` and claim `sigma_deg`.
    fn walk_an_l(error_deg: f64, sigma_deg: f64) -> (HeadingCheck, f64) {
        walk_an_l_with_steps(error_deg, sigma_deg, 1.4)
    }

    /// The same, the step model saying `model_m` for each 1.4 m walked.
    fn walk_an_l_with_steps(error_deg: f64, sigma_deg: f64, model_m: f64) -> (HeadingCheck, f64) {
        let g = settings();
        let mut check = HeadingCheck::default();
        let mut path = HeadingPath::default();
        let (mut e, mut n, mut doubt) = (0.0, 0.0, 0.0);
        for k in 1..=86u64 {
            let azimuth = if k <= 43 { 0.0f64 } else { 90.0 };
            e += 1.4 * azimuth.to_radians().sin();
            n += 1.4 * azimuth.to_radians().cos();
            path.step(
                model_m,
                (azimuth + error_deg).to_radians(),
                sigma_deg.to_radians(),
            );
            doubt = check.fix(&g, k * 1_000_000_000, (e + 3.0, n - 2.0), 3.0, &path);
        }
        (check, doubt)
    }

    #[test]
    fn the_rotation_from_the_heading_path_to_the_fixes_is_the_heading_error() {
        let (check, _) = walk_an_l(20.0, 2.0);
        let r = check.rotation(&settings(), 86_000_000_000).unwrap();
        assert_abs_diff_eq!(r.correction_rad.to_degrees(), -20.0, epsilon = 1e-9);
        assert!(
            r.sigma_rad.to_degrees() < 5.0,
            "{}",
            r.sigma_rad.to_degrees()
        );
    }

    #[test]
    fn a_heading_off_by_more_than_it_says_is_doubted_by_what_the_fixes_show() {
        let (check, doubt) = walk_an_l(20.0, 2.0);
        assert!(check.doubted());
        assert_abs_diff_eq!(doubt.sqrt().to_degrees(), 20.0, epsilon = 1e-6);
        // The same error, owned by its sigma: believed.
        let (check, doubt) = walk_an_l(20.0, 15.0);
        assert_eq!(doubt, 0.0);
        assert!(!check.doubted());
        let (_, doubt) = walk_an_l(1.0, 2.0);
        assert_eq!(doubt, 0.0);
    }

    #[test]
    fn a_step_model_a_sixth_long_does_not_hide_the_rotation() {
        let (check, doubt) = walk_an_l_with_steps(20.0, 2.0, 1.4 * 7.0 / 6.0);
        let r = check.rotation(&settings(), 86_000_000_000).unwrap();
        assert_abs_diff_eq!(r.correction_rad.to_degrees(), -20.0, epsilon = 1e-9);
        // The scale is fitted, not left in the scatter.
        let (same, _) = walk_an_l(20.0, 2.0);
        let exact = same.rotation(&settings(), 86_000_000_000).unwrap();
        assert_abs_diff_eq!(r.sigma_rad, exact.sigma_rad, epsilon = 1e-9);
        assert_abs_diff_eq!(doubt.sqrt().to_degrees(), 20.0, epsilon = 1e-6);
    }

    #[test]
    fn standing_still_measures_nothing() {
        let g = settings();
        let mut check = HeadingCheck::default();
        let path = HeadingPath::default();
        for k in 1..=100u64 {
            let wobble = (k as f64).sin();
            check.fix(&g, k * 1_000_000_000, (wobble, -wobble), 3.0, &path);
        }
        assert!(check.rotation(&g, 100_000_000_000).is_none());
    }
}
